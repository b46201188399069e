"""System structure: instances, connections, experiment settings; loaded and validated.

File format (TOML or JSON, same structure; see ``docs/formats.md``)::

    name = "paper-pid"
    [experiment]
    step = 0.001            # communication step h [s], > 0
    stop_time = 70.0        # [s], a whole number of steps after start_time
    start_time = 0.0
    algorithm = "gauss-seidel"   # or "jacobi"
    [outcome]               # crash detection (optional; defaults shown in docs)
    ground_tolerance = 0.2
    [instances.plant]
    fmu = "build/fmus/QuadrotorPlant.fmu"   # relative to the file
    parameters = { limit_thrust = false }
    [[connections]]
    from = "injector.F1"
    to = "plant.F1"

Structural checks happen when the file is loaded (keys, types, numbers); port checks
(names exist, causality output -> input, types and units agree, one source per input,
every input of the plant and the controller connected) happen against the FMUs' model
descriptions in :meth:`System.check_ports`. Every message names the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import SystemFileError
from .inputs import check_fmu, load_document
from .uav.outcome import OutcomeRules
from .util import short_repr as _short

if TYPE_CHECKING:
    from components.common.component import Component

    from .scenario import Scenario

ALGORITHMS = ("gauss-seidel", "jacobi")
DEFAULT_STEP = 0.001  # [s] communication step h of the paper runs
DEFAULT_STOP_TIME = 70.0  # [s] end of the paper's Table 3 schedule
DEFAULT_START_TIME = 0.0  # [s]
DEFAULT_ALGORITHM = "gauss-seidel"
REQUIRED_CONNECTED = ("plant", "controller")
MAX_STEPS = 10**8  # communication steps of one run (70 s at 1 ms is 7e4)


def _finite_number(v: Any, inf: bool = False) -> bool:
    """A number (no bool) that is finite (with ``inf``: not NaN), as a float can hold it."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        f = float(v)
    except OverflowError:  # an integer beyond the float range
        return False
    return not math.isnan(f) if inf else math.isfinite(f)


@dataclass
class Instance:
    name: str
    fmu: Path | None = None
    component: type[Component] | None = None  # in-process pure component instead of an FMU
    parameters: dict[str, Any] = field(default_factory=dict)
    require_all_inputs: bool | None = None  # default: True for plant and controller


@dataclass(frozen=True)
class Connection:
    src: str
    src_var: str
    dst: str
    dst_var: str

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass
class System:
    """A validated system description."""

    name: str
    instances: dict[str, Instance]
    connections: list[Connection]
    step: float = DEFAULT_STEP
    stop_time: float = DEFAULT_STOP_TIME
    start_time: float = DEFAULT_START_TIME
    algorithm: str = DEFAULT_ALGORITHM
    outcome: OutcomeRules = field(default_factory=OutcomeRules)
    source: str = "<system>"
    meta: dict[str, Any] = field(default_factory=dict)
    scenario: Scenario | None = field(default=None, repr=False, compare=False)
    """The scenario this system flies (:func:`orchestration.scenario.standard_system`), for
    its drawn events and its ``events`` text; ``meta["scenario"]`` describes it."""

    def __post_init__(self):
        self.check_experiment()

    # -- checks -------------------------------------------------------------------------
    def _err(self, key: str, msg: str) -> SystemFileError:
        return SystemFileError(f"{self.source}: {key}: {msg}")

    def check_experiment(self) -> None:
        """Structural checks: experiment numbers, algorithm, instances, connections."""
        self._check_times()
        if self.algorithm not in ALGORITHMS:
            raise self._err(
                "experiment.algorithm",
                f"unknown algorithm {self.algorithm!r}; one of {list(ALGORITHMS)}",
            )
        if not self.instances:
            raise self._err("instances", "no instance defined")
        self._check_connection_ends()
        self._check_outcome()

    def _check_times(self) -> None:
        for key in ("step", "stop_time", "start_time"):
            v = getattr(self, key)
            if not _finite_number(v):
                raise self._err(f"experiment.{key}", f"expected a finite number, got {_short(v)}")
        if not self.step > 0:
            raise self._err("experiment.step", f"must be positive, got {self.step}")
        if not self.stop_time > self.start_time:
            raise self._err(
                "experiment.stop_time",
                f"must be after start_time ({self.stop_time} <= {self.start_time})",
            )
        n = (self.stop_time - self.start_time) / self.step
        if n > MAX_STEPS:
            raise self._err(
                "experiment.step",
                f"{self.step:g} s from {self.start_time:g} to {self.stop_time:g} s is "
                f"{n:.3g} steps, more than the limit of {MAX_STEPS:.0e}",
            )
        if abs(n - round(n)) > 1e-6:
            raise self._err(
                "experiment.stop_time",
                f"{self.stop_time} s is not a whole number of {self.step} s steps "
                f"after {self.start_time} s",
            )

    def _check_outcome(self) -> None:
        """The crash rules' numbers: no NaN (it would switch a rule off), positive bounds."""
        oc = self.outcome
        for key in ("ground_tolerance", "takeoff_height", "position_bound"):
            v = getattr(oc, key)
            if not _finite_number(v, inf=True):
                raise self._err(f"outcome.{key}", f"expected a number, got {_short(v)}")
        for key in ("position_bound", "touchdown_speed_max", "touchdown_tilt_max"):
            v = getattr(oc, key)
            if not _finite_number(v, inf=True) or not v > 0:
                raise self._err(f"outcome.{key}", f"must be a positive number, got {_short(v)}")
        if not isinstance(oc.instance, str):
            raise self._err("outcome.instance", f"expected an instance name, got {oc.instance!r}")

    def _check_connection_ends(self) -> None:
        seen = set()
        for c in self.connections:
            for inst, key in ((c.src, "from"), (c.dst, "to")):
                if inst not in self.instances:
                    raise self._err(
                        f"connections[{str(c)}].{key}",
                        f"unknown instance {inst!r}; known: {sorted(self.instances)}",
                    )
            if (c.dst, c.dst_var) in seen:
                raise self._err(
                    f"connections[{str(c)}]", f"input {c.dst}.{c.dst_var} has more than one source"
                )
            seen.add((c.dst, c.dst_var))

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start_time) / self.step))

    def check_ports(self, described: dict[str, dict[str, dict[str, Any]]]) -> None:
        """Check the connections and parameters against ``instance -> variable -> attributes``
        (the shape of :func:`orchestration.modeldesc.describe_variables`)."""
        for c in self.connections:
            self._check_connection(c, described)
        self._check_required_inputs(described)
        self._check_parameters(described)

    def _check_connection(
        self, c: Connection, described: dict[str, dict[str, dict[str, Any]]]
    ) -> None:
        src = described[c.src].get(c.src_var)
        dst = described[c.dst].get(c.dst_var)
        where = f"connections[{str(c)}]"
        if src is None:
            raise self._err(where, f"instance {c.src!r} has no variable {c.src_var!r}")
        if dst is None:
            raise self._err(where, f"instance {c.dst!r} has no variable {c.dst_var!r}")
        if src["causality"] != "output":
            raise self._err(where, f"{c.src}.{c.src_var} is an {src['causality']}, not an output")
        if dst["causality"] != "input":
            raise self._err(where, f"{c.dst}.{c.dst_var} is an {dst['causality']}, not an input")
        if src["type"] != dst["type"]:
            raise self._err(where, f"type mismatch: {src['type']} -> {dst['type']}")
        if src["type"] != "Real":
            raise self._err(where, f"only Real connections are supported, got {src['type']}")
        su, du = src.get("unit"), dst.get("unit")
        if su and du and su != du:
            raise self._err(where, f"unit mismatch: {su!r} -> {du!r}")

    def _check_required_inputs(self, described: dict[str, dict[str, dict[str, Any]]]) -> None:
        connected = {(c.dst, c.dst_var) for c in self.connections}
        for name, inst in self.instances.items():
            need = inst.require_all_inputs
            if need is None:
                need = name in REQUIRED_CONNECTED
            if not need:
                continue
            missing = [
                v
                for v, a in described[name].items()
                if a["causality"] == "input" and (name, v) not in connected
            ]
            if missing:
                raise self._err(
                    f"instances.{name}", f"input(s) not connected: {', '.join(missing)}"
                )

    def _check_parameters(self, described: dict[str, dict[str, dict[str, Any]]]) -> None:
        for name, inst in self.instances.items():
            for p in inst.parameters:
                a = described[name].get(p)
                if a is None:
                    raise self._err(
                        f"instances.{name}.parameters.{p}",
                        f"the FMU of {name!r} has no variable {p!r}",
                    )
                if a["causality"] != "parameter":
                    raise self._err(
                        f"instances.{name}.parameters.{p}",
                        f"{p!r} is an {a['causality']}, not a parameter",
                    )

    # -- serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "experiment": {
                "step": self.step,
                "stop_time": self.stop_time,
                "start_time": self.start_time,
                "algorithm": self.algorithm,
            },
            "outcome": {k: getattr(self.outcome, k) for k in OutcomeRules.__dataclass_fields__},
            "instances": {
                n: {
                    **({"fmu": str(i.fmu)} if i.fmu else {}),
                    **(
                        {"component": f"{i.component.__module__}.{i.component.__name__}"}
                        if i.component
                        else {}
                    ),
                    "parameters": dict(i.parameters),
                }
                for n, i in self.instances.items()
            },
            "connections": [
                {"from": f"{c.src}.{c.src_var}", "to": f"{c.dst}.{c.dst_var}"}
                for c in self.connections
            ],
            **({"meta": self.meta} if self.meta else {}),
        }


# -- loading ------------------------------------------------------------------------------
def _read(path: Path) -> dict[str, Any]:
    return load_document(path, "system file")


def _endpoint(text: Any, where: str) -> tuple[str, str]:
    if not isinstance(text, str) or text.count(".") < 1:
        raise SystemFileError(f"{where}: expected 'instance.variable', got {text!r}")
    inst, var = text.split(".", 1)
    if not inst or not var:
        raise SystemFileError(f"{where}: expected 'instance.variable', got {text!r}")
    return inst, var


def load_system(path: Path | str, overrides: dict[str, Any] | None = None) -> System:
    """Load and structurally validate a system file (TOML or JSON).

    ``overrides`` replaces keys of the ``[experiment]`` table (``step``, ``stop_time``, ...).
    """
    path = Path(path)
    data = _read(path)
    src = str(path)
    known = {"name", "experiment", "outcome", "instances", "connections", "meta"}
    extra = set(data) - known
    if extra:
        raise SystemFileError(
            f"{src}: unknown top-level key(s) {sorted(extra)}; known: {sorted(known)}"
        )
    exp = {**_experiment(data, src), **(overrides or {})}
    raw_inst = data.get("instances")
    if not isinstance(raw_inst, dict) or not raw_inst:
        raise SystemFileError(f"{src}: instances: expected a table with at least one instance")
    instances = {name: _instance(name, spec, path) for name, spec in raw_inst.items()}
    name = data.get("name", path.stem)
    return System(
        name=str(name),
        instances=instances,
        connections=_connections(data, src),
        step=exp.get("step", DEFAULT_STEP),
        stop_time=exp.get("stop_time", DEFAULT_STOP_TIME),
        start_time=exp.get("start_time", DEFAULT_START_TIME),
        algorithm=exp.get("algorithm", DEFAULT_ALGORITHM),
        outcome=_outcome(data, src, instances),
        source=src,
        meta=data.get("meta", {}),
    )


def _experiment(data: dict[str, Any], src: str) -> dict[str, Any]:
    exp = data.get("experiment", {})
    if not isinstance(exp, dict):
        raise SystemFileError(f"{src}: experiment: expected a table")
    bad = set(exp) - {"step", "stop_time", "start_time", "algorithm"}
    if bad:
        raise SystemFileError(f"{src}: experiment: unknown key(s) {sorted(bad)}")
    return exp


def _outcome(data: dict[str, Any], src: str, instances: dict[str, Instance]) -> OutcomeRules:
    oc = data.get("outcome", {})
    if not isinstance(oc, dict) or set(oc) - set(OutcomeRules.__dataclass_fields__):
        raise SystemFileError(
            f"{src}: outcome: expected a table with keys among "
            f"{sorted(OutcomeRules.__dataclass_fields__)}"
        )
    for k, v in oc.items():
        if k == "instance":
            if not isinstance(v, str) or v not in instances:
                raise SystemFileError(
                    f"{src}: outcome.instance: {v!r} is not an instance of this system; "
                    f"known: {sorted(instances)}"
                )
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SystemFileError(f"{src}: outcome.{k}: expected a number, got {v!r}")
    return OutcomeRules(**oc)


def _instance(name: str, spec: Any, path: Path) -> Instance:
    where = f"{path}: instances.{name}"
    if not isinstance(spec, dict):
        raise SystemFileError(f"{where}: expected a table")
    bad = set(spec) - {"fmu", "parameters", "require_all_inputs"}
    if bad:
        raise SystemFileError(f"{where}: unknown key(s) {sorted(bad)}")
    fmu = spec.get("fmu")
    if not isinstance(fmu, str) or not fmu:
        raise SystemFileError(f"{where}.fmu: expected the path of an FMU file")
    fmu_path = Path(fmu)
    if not fmu_path.is_absolute():
        fmu_path = (path.parent / fmu_path).resolve()
    if not fmu_path.exists():
        raise SystemFileError(f"{where}.fmu: FMU file not found: {fmu_path}")
    check_fmu(fmu_path, f"{where}.fmu")
    params = spec.get("parameters", {})
    if not isinstance(params, dict):
        raise SystemFileError(f"{where}.parameters: expected a table")
    req = spec.get("require_all_inputs")
    if req is not None and not isinstance(req, bool):
        raise SystemFileError(f"{where}.require_all_inputs: expected true or false")
    return Instance(name, fmu=fmu_path, parameters=dict(params), require_all_inputs=req)


def _connections(data: dict[str, Any], src: str) -> list[Connection]:
    raw_conn = data.get("connections", [])
    if not isinstance(raw_conn, list):
        raise SystemFileError(f"{src}: connections: expected a list of {{from, to}} tables")
    conns = []
    for i, c in enumerate(raw_conn):
        where = f"{src}: connections[{i}]"
        if not isinstance(c, dict) or set(c) != {"from", "to"}:
            raise SystemFileError(f"{where}: expected a table with exactly 'from' and 'to'")
        s, sv = _endpoint(c["from"], f"{where}.from")
        d, dv = _endpoint(c["to"], f"{where}.to")
        conns.append(Connection(s, sv, d, dv))
    return conns
