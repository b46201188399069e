"""Scenarios (references + fault/disturbance event list) and the standard closed loop.

A scenario file (TOML or JSON; see ``docs/formats.md``)::

    name = "gust"
    description = "2 N gust on x between 30 and 32 s"
    seed = 0                      # for {uniform = [lo, hi]} times/values
    mass0 = 1.87                  # [kg], mass before any mass event (default: Table 1)
    references = [[0, 6, 6, 6, 0.5], [50, 6, 6, 0, 0]]   # optional, default Table 3
    [[events]]
    time = 30.0
    until = 32.0
    target = "d_x"
    action = "add"
    value = 2.0
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from components.common.airframe import Airframe
from components.controller_fmu.ports import COMMANDS
from components.fault_fmu.injector import check_events, paper_events, parse_events
from components.plant_fmu.ports import PLANT_INPUTS, STATES
from components.reference_fmu.ports import REFERENCE_OUTPUTS
from components.reference_fmu.schedule import TABLE3, parse_schedule
from components.sensor_fmu.ports import SENSOR_INPUTS, SENSOR_OUTPUTS

from .errors import SystemFileError, UavCosimError
from .inputs import load_document
from .modeldesc import FMI2_INTEGER_RANGE
from .registry import INJECTOR_MODEL, MODELS, PLANT_MODEL, REFERENCE_MODEL, SENSOR_MODEL
from .system import DEFAULT_ALGORITHM, DEFAULT_STEP, DEFAULT_STOP_TIME, Connection, Instance, System
from .uav.feasibility import feasible_events
from .uav.tracks import DEFAULT_TRACK, Track, get_track
from .util import short_repr as _short


@dataclass
class Scenario:
    """References and events of one flight."""

    name: str
    description: str = ""
    events: list[dict] = field(default_factory=list)
    references: list[list[float]] = field(default_factory=lambda: [list(r) for r in TABLE3])
    seed: int = 0
    mass0: float = Airframe.m  # [kg] Table 1
    stop_time: float | None = None
    source: str = "<built-in>"
    checked: bool = field(default=False, repr=False, compare=False)
    """Whether :func:`load_scenario` has checked the events as the injector would."""

    @cached_property
    def events_text(self) -> str:
        """The event list as the injector's ``events`` parameter (JSON), made once."""
        return json.dumps(self.events)

    @cached_property
    def resolved(self) -> list[dict]:
        """The events with their random entries drawn with the seed (``parse_events``)."""
        return parse_events(self.events, self.seed)

    def injector_parameters(self) -> dict[str, Any]:
        return {
            "events": self.events_text,
            "seed": int(self.seed),
            "mass0": float(self.mass0),
        }

    def reference_parameters(self) -> dict[str, Any]:
        return {"schedule": json.dumps(self.references)}

    def event_times(self) -> list[float]:
        """Start times of the resolved events (random times drawn with the seed)."""
        return sorted({e["time"] for e in self.resolved})

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "mass0": self.mass0,
            "references": self.references,
            "events": self.events,
            "stop_time": self.stop_time,
            "source": self.source,
        }


def _builtin() -> dict[str, Scenario]:
    return {
        "paper": Scenario(
            "paper",
            "Mushage section V: Table 3 references, Table 4 disturbances, payload "
            "drop 1.87 -> 1.1 kg at 40 s, rotors 1/3 lose 25/30 % at 25 s, rotors 2/4 lose "
            "40 % at 50 s",
            events=paper_events(),
        ),
        "nominal": Scenario(
            "nominal", "Table 3 references; no fault, no disturbance, no payload drop"
        ),
        "rotor-loss": Scenario(
            "rotor-loss",
            "Table 3 references; rotor 1 loses 50 % at a seeded random time in [20, 40] s",
            seed=7,
            events=[
                {
                    "time": {"uniform": [20.0, 40.0]},
                    "target": "rotor1",
                    "action": "loss",
                    "value": 0.5,
                }
            ],
        ),
        "bias": Scenario(
            "bias",
            "Table 3 references; rotor 2 thrust bias of -0.5 N from 30 s",
            events=[{"time": 30.0, "target": "rotor2", "action": "bias", "value": -0.5}],
        ),
        "paper-feasible": Scenario(
            "paper-feasible",
            "the paper's scenario with each window's disturbances scaled to what the faulted "
            "airframe can hold within [0, F_max] with 10 % headroom (docs/realistic.md)",
            events=feasible_events(paper_events(), DEFAULT_STOP_TIME)[0],
        ),
        "gust": Scenario(
            "gust",
            "Table 3 references; a 2 N gust along x from 30 to 32 s",
            events=[{"time": 30.0, "until": 32.0, "target": "d_x", "action": "add", "value": 2.0}],
        ),
    }


BUILTIN_SCENARIOS = tuple(_builtin())


def get_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario file (TOML/JSON)."""
    builtins = _builtin()
    if isinstance(name_or_path, str) and name_or_path in builtins:
        return builtins[name_or_path]
    path = Path(name_or_path)
    if not path.exists():
        raise UavCosimError(
            f"unknown scenario {str(name_or_path)!r}: not a built-in "
            f"({', '.join(builtins)}) and no such file"
        )
    return load_scenario(path)


def load_scenario(path: Path) -> Scenario:
    """Load and validate a scenario file (TOML or JSON, ``docs/formats.md``).

    Everything the injector would refuse is refused here, naming the file and the key:
    unknown keys, a seed outside the FMU's Integer range, a non-finite or non-positive
    ``mass0``, a bad event, events that make the mass non-positive at some time (found by
    walking the mass events as the injector applies them, ``check_events``), a bad
    reference schedule.

    Raises
    ------
    SystemFileError
        One line naming the file and the key (an ``InputFileError`` for a file refused
        before it is parsed: not a regular file, too large, nested too deep).
    """
    src = str(path)
    data = load_document(path, "scenario file")
    known = {"name", "description", "seed", "mass0", "references", "events", "stop_time"}
    extra = set(data) - known
    if extra:
        raise SystemFileError(f"{src}: unknown key(s) {sorted(extra)}; known: {sorted(known)}")
    seed = data.get("seed", 0)
    lo, hi = FMI2_INTEGER_RANGE
    if isinstance(seed, bool) or not isinstance(seed, int) or not lo <= seed <= hi:
        raise SystemFileError(
            f"{src}: seed: expected an integer in [{lo}, {hi}] (the injector's FMI Integer "
            f"parameter), got {_short(seed)}"
        )
    mass0 = data.get("mass0", Airframe.m)
    if not _positive_number(mass0):
        raise SystemFileError(
            f"{src}: mass0: expected a finite positive number, got {_short(mass0)}"
        )
    stop = data.get("stop_time")
    if stop is not None and not _positive_number(stop):
        raise SystemFileError(
            f"{src}: stop_time: expected a finite positive number, got {_short(stop)}"
        )
    events = data.get("events", [])
    try:
        resolved = parse_events(events, seed, where=f"{src}: events")
        refs = data.get("references", [list(r) for r in TABLE3])
        refs = [list(r) for r in parse_schedule(refs, where=f"{src}: references")]
    except ValueError as e:
        raise SystemFileError(str(e)) from None
    try:
        check_events(resolved, float(mass0))
    except ValueError as e:
        raise SystemFileError(f"{src}: events: {e}") from None
    scenario = Scenario(
        name=str(data.get("name", path.stem)),
        description=str(data.get("description", "")),
        events=events,
        references=refs,
        seed=seed,
        mass0=float(mass0),
        stop_time=float(stop) if stop is not None else None,
        source=src,
        checked=True,
    )
    scenario.__dict__["resolved"] = resolved  # the cached_property, drawn once
    return scenario


def _positive_number(v: Any) -> bool:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(v) and v > 0
    except OverflowError:  # an integer beyond the float range
        return False


def standard_connections(sensor: bool = False) -> list[Connection]:
    """reference -> controller <- plant (or <- sensor <- plant); controller -> injector ->
    plant."""
    conns = [Connection("reference", r, "controller", r) for r in REFERENCE_OUTPUTS]
    if sensor:
        conns += [Connection("plant", s, "sensor", i) for s, i in zip(STATES, SENSOR_INPUTS)]
        conns += [Connection("sensor", s, "controller", s) for s in SENSOR_OUTPUTS]
    else:
        conns += [Connection("plant", s, "controller", s) for s in STATES]
    conns += [Connection("controller", c, "injector", c) for c in COMMANDS]
    conns += [Connection("injector", v, "plant", v) for v in PLANT_INPUTS]
    return conns


def standard_system(
    controller_fmu: Path,
    fmu_dir: Path,
    scenario: Scenario,
    step: float = DEFAULT_STEP,
    stop_time: float | None = None,
    algorithm: str = DEFAULT_ALGORITHM,
    controller_parameters: dict | None = None,
    plant_parameters: dict | None = None,
    name: str | None = None,
    track: Track | str = DEFAULT_TRACK,
    controller_variables: set[str] | None = None,
) -> System:
    """The closed loop for one scenario on one track.

    Four instances (reference, controller, injector, plant) on the ``paper`` track; the
    ``realistic`` track adds the sensor between the plant and the controller and sets the
    parameters it lists (``orchestration/uav/tracks.py``). ``controller_parameters`` and
    ``plant_parameters`` are applied over the track's values. ``controller_variables``
    (the variables of a user's controller FMU) limits the track's controller parameters to
    those the FMU declares: a foreign controller brings its own saturation handling.
    """
    tr = get_track(track) if isinstance(track, str) else track
    fmu_dir = Path(fmu_dir)
    ctrl_model = Path(controller_fmu).stem if controller_variables is None else None
    stop = stop_time if stop_time is not None else (scenario.stop_time or DEFAULT_STOP_TIME)

    def fmu(model: str) -> Path:
        return fmu_dir / MODELS[model].fmu_file

    instances = {
        "reference": Instance(
            "reference",
            fmu=fmu(REFERENCE_MODEL),
            parameters={**scenario.reference_parameters(), **tr.parameters_of("reference")},
        ),
        "controller": Instance(
            "controller",
            fmu=Path(controller_fmu),
            parameters={
                **{
                    k: v
                    for k, v in tr.controller_parameters(ctrl_model).items()
                    if controller_variables is None or k in controller_variables
                },
                **(controller_parameters or {}),
            },
        ),
        "injector": Instance(
            "injector",
            fmu=fmu(INJECTOR_MODEL),
            parameters={**scenario.injector_parameters(), **tr.parameters_of("injector")},
        ),
        "plant": Instance(
            "plant",
            fmu=fmu(PLANT_MODEL),
            parameters={**tr.parameters_of("plant"), **(plant_parameters or {})},
        ),
    }
    if tr.sensor:
        instances["sensor"] = Instance(
            "sensor", fmu=fmu(SENSOR_MODEL), parameters=tr.parameters_of("sensor")
        )
    meta: dict[str, Any] = {"scenario": scenario.to_dict(), "track": tr.to_dict()}
    return System(
        name=name or f"{scenario.name}-{Path(controller_fmu).stem}",
        instances=instances,
        connections=standard_connections(sensor=tr.sensor),
        step=step,
        stop_time=stop,
        algorithm=algorithm,
        source="<command line>",
        meta=meta,
        scenario=scenario,
    )
