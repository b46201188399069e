"""Cases: each sampled point becomes a scenario file that ``uavcosim run`` re-runs exactly.

A case's events are the base scenario's events (their random entries resolved with the
base scenario's seed) followed by the sampled ones:

* rotor faults at ``fault_time``: a ``loss`` event per faulty rotor (``loe_a`` for the
  lower-numbered rotor, ``loe_b`` for the other) and a ``bias`` event per faulty rotor;
* a gust: ``add`` events on ``d_x`` and ``d_y`` of ``magnitude * (cos, sin)(direction)``
  [N] from ``gust_start`` until ``gust_start + gust_duration``, on top of any disturbance
  of the base scenario;
* a payload drop: an ``add`` event of ``-drop_mass`` [kg] on ``mass`` at ``drop_time``.

With ``replace_faults = true`` (the default) the base scenario's rotor events are left out
when the spec samples a rotor fault, and its mass events when it samples a payload drop;
with ``false`` every base event stays (losses of one rotor then compose, eq. 12).
"""

from __future__ import annotations

import json
import math
import shlex
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from components.fault_fmu.injector import FaultInjector, InjectorParams, parse_events

from .defaults import CASES_DIR, DEFAULT_GUST_DIRECTION
from .errors import CampaignSpecError
from .sampling import VALUE_COLUMNS, case_seed, draw
from .spec import CampaignSpec


@dataclass(frozen=True)
class Case:
    """One sampled case: its id, seed, sampled values, event list and scenario file text."""

    case_id: str
    index: int
    seed: int
    values: dict[str, Any]  # "rotors" and the value columns (NaN: not sampled)
    events: list[dict[str, Any]] = field(default_factory=list)
    text: str = ""  # the scenario file (TOML)

    @property
    def rotor_set(self) -> str:
        """``"2"``, ``"1+3"``; ``""`` without a rotor fault."""
        return "+".join(str(r) for r in self.values["rotors"])

    def columns(self) -> dict[str, Any]:
        """The case's columns of a result row (sampled parameters and seed)."""
        return {
            "case_id": self.case_id,
            "rotor_set": self.rotor_set,
            "n_faulty": len(self.values["rotors"]),
            **{c: float(self.values[c]) for c in VALUE_COLUMNS},
            "seed": self.seed,
        }


def case_ids(n: int) -> list[str]:
    """``c0000``, ``c0001``, ... (at least four digits)."""
    width = max(4, len(str(n - 1)))
    return [f"c{i:0{width}d}" for i in range(n)]


def make_cases(spec: CampaignSpec) -> list[Case]:
    """Every case of ``spec``, its events checked by the injector itself.

    Raises
    ------
    CampaignSpecError
        A case whose events the injector refuses (e.g. a mass that becomes <= 0).
    """
    base = _base_events(spec)
    values = draw(spec)
    cases = []
    for i, (cid, v) in enumerate(zip(case_ids(len(values)), values)):
        seed = case_seed(spec.seed, i)
        events = base + sampled_events(v)
        try:
            FaultInjector(
                InjectorParams(events=json.dumps(events), seed=seed, mass0=spec.base.mass0)
            )
        except ValueError as e:
            raise CampaignSpecError(f"{spec.source}: dimensions: case {cid}: {e}") from None
        case = Case(cid, i, seed, v, events)
        cases.append(replace(case, text=scenario_toml(spec, case)))
    return cases


def _base_events(spec: CampaignSpec) -> list[dict[str, Any]]:
    """The base scenario's events, resolved, minus those the sampled ones replace."""
    drop: set[str] = set()
    if spec.replace_faults and "rotor_set" in spec.dimensions:
        drop |= {"rotor1", "rotor2", "rotor3", "rotor4"}
    if spec.replace_faults and "drop_mass" in spec.dimensions:
        drop.add("mass")
    out = []
    for e in parse_events(spec.base.events, spec.base.seed):
        if e["target"] in drop:
            continue
        ev = {k: e[k] for k in ("time", "target", "action", "value")}
        if math.isfinite(e["until"]):
            ev["until"] = e["until"]
        out.append(ev)
    return out


def sampled_events(v: dict[str, Any]) -> list[dict[str, Any]]:
    """The events of one case's sampled values (see the module docstring)."""
    events: list[dict[str, Any]] = []
    for i, rotor in enumerate(v["rotors"]):
        loe = v["loe_a"] if i == 0 else v["loe_b"]
        target = f"rotor{rotor}"
        if not math.isnan(loe):
            events.append(_event(v["fault_time"], target, "loss", loe))
        if not math.isnan(v["bias"]):
            events.append(_event(v["fault_time"], target, "bias", v["bias"]))
    if not math.isnan(v["gust_magnitude"]):
        m, start = v["gust_magnitude"], v["gust_start"]
        direction = v["gust_direction"]
        direction = DEFAULT_GUST_DIRECTION if math.isnan(direction) else direction
        until = start + v["gust_duration"]
        events.append(_event(start, "d_x", "add", m * math.cos(direction), until))
        events.append(_event(start, "d_y", "add", m * math.sin(direction), until))
    if not math.isnan(v["drop_mass"]):
        events.append(_event(v["drop_time"], "mass", "add", -v["drop_mass"]))
    return events


def _event(t: float, target: str, action: str, value: float, until: float | None = None):
    e: dict[str, Any] = {"time": t, "target": target, "action": action, "value": value}
    if until is not None:
        e["until"] = until
    return e


# -- the scenario file ---------------------------------------------------------------------
def _toml(v: Any) -> str:
    """A TOML value: floats by ``repr`` (exact round trip), strings JSON-escaped."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def describe(case: Case) -> str:
    """A one-line account of a case's sampled values."""
    v = case.values
    parts = []
    if v["rotors"]:
        what = []
        if not math.isnan(v["loe_a"]):
            loes = [v["loe_a"]] + ([v["loe_b"]] if len(v["rotors"]) == 2 else [])
            what.append("LOE " + "/".join(f"{x:.3g}" for x in loes))
        if not math.isnan(v["bias"]):
            what.append(f"bias {v['bias']:+.3g} N")
        parts.append(f"rotor {case.rotor_set} {', '.join(what)} at {v['fault_time']:.4g} s")
    if not math.isnan(v["gust_magnitude"]):
        parts.append(
            f"gust {v['gust_magnitude']:.3g} N at {v['gust_start']:.4g} s "
            f"for {v['gust_duration']:.3g} s"
        )
    if not math.isnan(v["drop_mass"]):
        parts.append(f"payload -{v['drop_mass']:.3g} kg at {v['drop_time']:.4g} s")
    return "; ".join(parts) or "the base scenario"


def scenario_toml(spec: CampaignSpec, case: Case) -> str:
    """The scenario file of ``case`` (see ``docs/formats.md``)."""
    lines = [
        f"# campaign {spec.name!r}, case {case.case_id}: {describe(case)}",
        f"# base scenario {spec.base_scenario!r}, replace_faults = {_toml(spec.replace_faults)}",
        f"name = {_toml(case.case_id)}",
        f"description = {_toml(f'{spec.name} {case.case_id}: {describe(case)}')}",
        f"seed = {case.seed}",
        f"mass0 = {_toml(float(spec.base.mass0))}",
        f"stop_time = {_toml(float(spec.stop_time))}",
        "references = [",
        *[f"  {_toml([float(x) for x in row])}," for row in spec.base.references],
        "]",
    ]
    for e in case.events:
        lines += ["", "[[events]]"] + [f"{k} = {_toml(val)}" for k, val in e.items()]
    return "\n".join(lines) + "\n"


def case_file(out: Path, case_id: str) -> Path:
    """Where a case's scenario file is saved in a campaign folder."""
    return Path(out) / CASES_DIR / f"{case_id}.toml"


def write_cases(cases: list[Case], out: Path) -> None:
    """Save every case's scenario file (unchanged files are left alone)."""
    (Path(out) / CASES_DIR).mkdir(parents=True, exist_ok=True)
    for c in cases:
        path = case_file(out, c.case_id)
        if not path.exists() or path.read_text(encoding="utf-8") != c.text:
            tmp = path.with_suffix(".toml.tmp")
            tmp.write_text(c.text, encoding="utf-8")
            tmp.replace(path)


def rerun_template(spec: CampaignSpec, out: Path, case_id: str) -> str:
    """The command that re-runs one case alone, ``{controller}`` left as a placeholder."""
    return " ".join(
        [
            "uavcosim run --scenario",
            shlex.quote(str(case_file(out, case_id))),
            "--controller {controller}",
            f"--track {spec.track}",
            f"--step {spec.step!r}",
            f"--stop-time {spec.stop_time!r}",
            f"--algorithm {spec.algorithm}",
        ]
    )
