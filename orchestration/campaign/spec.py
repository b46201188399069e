"""Campaign spec files (TOML): what to fly, on which track, and what to sample.

A spec (every key is described with its default in ``docs/campaigns.md``)::

    name = "single-rotor"
    controllers = ["qanftc", "sosmc", "pid"]   # what ``run --controller`` takes
    track = "paper"
    base_scenario = "nominal"                  # built-in name or scenario file
    replace_faults = true                      # sampled faults replace the base's
    step = 0.001                               # [s]
    stop_time = 70.0                           # [s]
    sampler = "monte-carlo"                    # grid | monte-carlo | lhs
    n = 300
    seed = 1
    [dimensions]
    rotor_set = ["single"]                     # single | adjacent | opposite | "1+3" ...
    loe = { uniform = [0.2, 0.7] }             # [-] per faulty rotor
    fault_time = { uniform = [10.0, 60.0] }    # [s]

A dimension is a number (fixed), ``{uniform = [lo, hi]}`` (Monte Carlo and Latin
hypercube), ``{values = [...]}`` or ``{linspace = [lo, hi, n]}`` (every sampler; the grid
takes each value, the others draw among them). Every error is one line naming the file and
the key, raised as :class:`~.errors.CampaignSpecError`.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..engine.inprocess import DEFAULT_ENGINE, ENGINES
from ..engine.watchdog import DEFAULT_STEP_TIMEOUT
from ..registry import CONTROLLERS
from ..scenario import BUILTIN_SCENARIOS, Scenario, get_scenario
from ..system import ALGORITHMS, DEFAULT_ALGORITHM, DEFAULT_STEP, DEFAULT_STOP_TIME
from ..uav.tracks import DEFAULT_TRACK, TRACKS
from .defaults import (
    DEFAULT_BASE_SCENARIO,
    DEFAULT_CONTROLLERS,
    DEFAULT_N,
    DEFAULT_REPLACE_FAULTS,
    DEFAULT_SAMPLER,
    DEFAULT_SEED,
    DEFAULT_TIMESERIES_INTERVAL,
    LOE_MAX,
    ROTOR_CLASSES,
    SAMPLERS,
    SPECS_DIR,
)
from .errors import CampaignSpecError

# the sampled dimensions, in sampling order: name -> (unit, what it is)
DIMENSIONS: dict[str, tuple[str, str]] = {
    "rotor_set": ("-", "the faulty rotors: one, two adjacent or two opposite"),
    "loe": ("-", "loss of effectiveness of each faulty rotor (of rotor a)"),
    "loe_b": ("-", "loss of effectiveness of the second faulty rotor [default: as loe]"),
    "bias": ("N", "thrust bias added to each faulty rotor"),
    "fault_time": ("s", "when the rotor faults start"),
    "gust_magnitude": ("N", "horizontal gust force"),
    "gust_direction": ("rad", "gust direction from +x towards +y"),
    "gust_start": ("s", "when the gust starts"),
    "gust_duration": ("s", "how long the gust blows"),
    "drop_mass": ("kg", "payload mass dropped"),
    "drop_time": ("s", "when the payload drops"),
}
NEEDS = {  # a dimension -> the dimensions it needs beside it
    "rotor_set": ("fault_time",),
    "loe": ("rotor_set",),
    "loe_b": ("loe",),
    "bias": ("rotor_set",),
    "fault_time": ("rotor_set",),
    "gust_magnitude": ("gust_start", "gust_duration"),
    "gust_direction": ("gust_magnitude",),
    "gust_start": ("gust_magnitude",),
    "gust_duration": ("gust_magnitude",),
    "drop_mass": ("drop_time",),
    "drop_time": ("drop_mass",),
}
TOP_KEYS = (
    "name",
    "description",
    "controllers",
    "track",
    "base_scenario",
    "replace_faults",
    "step",
    "stop_time",
    "algorithm",
    "sampler",
    "n",
    "seed",
    "timeseries_interval",
    "step_timeout",
    "engine",
    "dimensions",
)


@dataclass(frozen=True)
class Dist:
    """One numeric dimension: ``fixed`` (one value), ``uniform`` (``values = (lo, hi)``)
    or ``values`` (a finite set, drawn with equal weights)."""

    kind: str
    values: tuple[float, ...]

    def at(self, u: float) -> float:
        """The value at the unit coordinate ``u`` in [0, 1)."""
        if self.kind == "uniform":
            lo, hi = self.values
            return lo + u * (hi - lo)
        return self.values[min(int(u * len(self.values)), len(self.values) - 1)]

    def span(self) -> tuple[float, float]:
        return min(self.values), max(self.values)

    def to_dict(self) -> Any:
        if self.kind == "fixed":
            return self.values[0]
        return {self.kind: list(self.values)}


@dataclass(frozen=True)
class RotorSets:
    """The faulty rotor sets a campaign draws from (each with equal weight)."""

    sets: tuple[tuple[int, ...], ...]
    written: tuple[str, ...]

    def at(self, u: float) -> tuple[int, ...]:
        return self.sets[min(int(u * len(self.sets)), len(self.sets) - 1)]

    def to_dict(self) -> Any:
        return list(self.written)


Dimension = Dist | RotorSets


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign spec (see the module docstring and ``docs/campaigns.md``)."""

    name: str
    source: str
    controllers: tuple[str, ...]
    base: Scenario
    dimensions: dict[str, Dimension]
    description: str = ""
    track: str = DEFAULT_TRACK
    base_scenario: str = DEFAULT_BASE_SCENARIO
    replace_faults: bool = DEFAULT_REPLACE_FAULTS
    step: float = DEFAULT_STEP  # [s]
    stop_time: float = DEFAULT_STOP_TIME  # [s]
    algorithm: str = DEFAULT_ALGORITHM
    sampler: str = DEFAULT_SAMPLER
    n: int = DEFAULT_N
    seed: int = DEFAULT_SEED
    timeseries_interval: float = DEFAULT_TIMESERIES_INTERVAL  # [s]
    step_timeout: float = DEFAULT_STEP_TIMEOUT  # [s] wall time a step may take on a worker
    engine: str = DEFAULT_ENGINE  # fmi | in-process (orchestration/engine/inprocess.py)

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (the base scenario's content included)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "controllers": list(self.controllers),
            "track": self.track,
            "base_scenario": self.base_scenario,
            "base": {
                k: v for k, v in self.base.to_dict().items() if k not in ("source", "description")
            },
            "replace_faults": self.replace_faults,
            "step": self.step,
            "stop_time": self.stop_time,
            "algorithm": self.algorithm,
            "sampler": self.sampler,
            "n": self.n,
            "seed": self.seed,
            "timeseries_interval": self.timeseries_interval,
            "step_timeout": self.step_timeout,
            "engine": self.engine,
            "dimensions": {k: d.to_dict() for k, d in self.dimensions.items()},
        }

    def cases_key(self) -> dict[str, Any]:
        """What defines the cases: everything but the controllers, the text, the file, the
        step timeout and the engine (both engines fly a case bit for bit alike)."""
        d = self.to_dict()
        for k in ("controllers", "description", "source", "step_timeout", "engine"):
            d.pop(k)
        return d


# -- loading -------------------------------------------------------------------------------
def builtin_specs() -> list[str]:
    """Names of the specs shipped with the package (``--spec NAME``)."""
    return sorted(p.stem for p in SPECS_DIR.glob("*.toml"))


def spec_path(name_or_path: str | Path) -> Path:
    """The file of a built-in spec name, or the given path."""
    text = str(name_or_path)
    if "/" not in text and not text.endswith(".toml") and (SPECS_DIR / f"{text}.toml").exists():
        return SPECS_DIR / f"{text}.toml"
    path = Path(name_or_path)
    if not path.is_file():
        raise CampaignSpecError(
            f"unknown campaign spec {text!r}: not a built-in ({', '.join(builtin_specs())}) "
            "and no such file"
        )
    return path


def load_spec(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> CampaignSpec:
    """Read and validate a spec: a built-in name or a TOML file.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A built-in spec name (``single-rotor``) or the path of a spec file.
    overrides : mapping, optional
        Top-level keys that replace the file's (``n``, ``seed``, ``step``, ``stop_time``,
        ``controllers``), validated like them.

    Returns
    -------
    CampaignSpec

    Raises
    ------
    CampaignSpecError
        One line naming the file and the key.
    """
    path = spec_path(name_or_path)
    src = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise CampaignSpecError(f"{src}: not a valid TOML spec: {e}") from None
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    return parse_spec(data, src, base_dir=path.parent, default_name=path.stem)


def parse_spec(
    data: Mapping[str, Any], src: str, base_dir: Path = Path("."), default_name: str = "campaign"
) -> CampaignSpec:
    """Validate spec ``data`` read from ``src`` (scenario files relative to ``base_dir``)."""
    P = _Checker(src)
    extra = sorted(set(data) - set(TOP_KEYS))
    if extra:
        raise P.err(extra[0], f"unknown key; known: {', '.join(TOP_KEYS)}")
    base_name = P.text(data, "base_scenario", DEFAULT_BASE_SCENARIO)
    base = _base_scenario(P, base_name, base_dir)
    step = P.positive(data, "step", DEFAULT_STEP)
    stop = P.positive(data, "stop_time", base.stop_time or DEFAULT_STOP_TIME)
    if abs(stop / step - round(stop / step)) > 1e-6:
        raise P.err("stop_time", f"{stop} s is not a whole number of {step} s steps")
    sampler = P.choice(data, "sampler", SAMPLERS, DEFAULT_SAMPLER)
    dims = _dimensions(P, data.get("dimensions"), sampler, stop, base.mass0)
    interval = P.positive(data, "timeseries_interval", DEFAULT_TIMESERIES_INTERVAL)
    return CampaignSpec(
        name=P.text(data, "name", default_name),
        description=P.text(data, "description", ""),
        source=src,
        controllers=_controllers(P, data.get("controllers", list(DEFAULT_CONTROLLERS))),
        base=base,
        dimensions=dims,
        track=P.choice(data, "track", tuple(TRACKS), DEFAULT_TRACK),
        base_scenario=base_name,
        replace_faults=P.flag(data, "replace_faults", DEFAULT_REPLACE_FAULTS),
        step=step,
        stop_time=stop,
        algorithm=P.choice(data, "algorithm", ALGORITHMS, DEFAULT_ALGORITHM),
        sampler=sampler,
        n=_case_count(P, data, sampler, dims),
        seed=P.count(data, "seed", DEFAULT_SEED),
        timeseries_interval=interval,
        step_timeout=P.positive(data, "step_timeout", DEFAULT_STEP_TIMEOUT),
        engine=P.choice(data, "engine", ENGINES, DEFAULT_ENGINE),
    )


class _Checker:
    """Typed reads of spec keys; every failure is one line naming the file and the key."""

    def __init__(self, src: str):
        self.src = src

    def err(self, key: str, msg: str) -> CampaignSpecError:
        return CampaignSpecError(f"{self.src}: {key}: {msg}")

    def number(self, v: Any, key: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.err(key, f"expected a finite number, got {v!r}")
        return float(v)

    def positive(self, data: Mapping[str, Any], key: str, default: float) -> float:
        v = self.number(data.get(key, default), key)
        if not v > 0:
            raise self.err(key, f"must be positive, got {v!r}")
        return v

    def count(self, data: Mapping[str, Any], key: str, default: int) -> int:
        v = data.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise self.err(key, f"expected a whole number >= 0, got {v!r}")
        return v

    def text(self, data: Mapping[str, Any], key: str, default: str) -> str:
        v = data.get(key, default)
        if not isinstance(v, str) or (key != "description" and not v):
            raise self.err(key, f"expected a non-empty string, got {v!r}")
        return v

    def flag(self, data: Mapping[str, Any], key: str, default: bool) -> bool:
        v = data.get(key, default)
        if not isinstance(v, bool):
            raise self.err(key, f"expected true or false, got {v!r}")
        return v

    def choice(self, data: Mapping[str, Any], key: str, options: tuple[str, ...], default: str):
        v = data.get(key, default)
        if v not in options:
            raise self.err(key, f"expected one of {', '.join(options)}, got {v!r}")
        return v


def _base_scenario(P: _Checker, name: str, base_dir: Path) -> Scenario:
    from ..errors import UavCosimError

    where: str | Path = name
    if name not in BUILTIN_SCENARIOS:
        path = Path(name)
        where = path if path.is_absolute() else base_dir / path
    try:
        return get_scenario(where)
    except UavCosimError as e:
        raise P.err("base_scenario", str(e)) from None


def _controllers(P: _Checker, value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [c.strip() for c in value.split(",") if c.strip()]
    if not isinstance(value, list) or not value:
        raise P.err("controllers", f"expected a non-empty list of controllers, got {value!r}")
    seen: set[str] = set()
    for i, c in enumerate(value):
        key = f"controllers[{i}]"
        if not isinstance(c, str) or not c:
            raise P.err(key, f"expected a controller name or an FMU path, got {c!r}")
        if c.lower() not in CONTROLLERS:
            if not c.lower().endswith(".fmu"):
                raise P.err(
                    key,
                    f"unknown controller {c!r}; use one of {', '.join(sorted(CONTROLLERS))} "
                    "or the path of an .fmu file",
                )
            if not Path(c).is_file():
                raise P.err(key, f"FMU file not found: {c}")
        norm = c.lower() if c.lower() in CONTROLLERS else str(Path(c).resolve())
        if norm in seen:
            raise P.err(key, f"{c!r} is listed twice")
        seen.add(norm)
    return tuple(value)


def _case_count(P: _Checker, data: Mapping[str, Any], sampler: str, dims: dict) -> int:
    if sampler == "grid":
        size = _grid_size(dims)
        n = data.get("n", size)
        if n != size:
            raise P.err("n", f"the grid of the dimensions has {size} cases, not {n!r}")
        return size
    n = P.count(data, "n", DEFAULT_N)
    if n < 1:
        raise P.err("n", "a campaign needs at least one case")
    return n


def _grid_size(dims: dict[str, Dimension]) -> int:
    """The number of grid points (``loe_b`` multiplies only the two-rotor sets)."""
    others = 1
    for k, d in dims.items():
        if k not in ("rotor_set", "loe_b") and isinstance(d, Dist):
            others *= len(d.values)
    rs = dims.get("rotor_set")
    if not isinstance(rs, RotorSets):
        return others
    lb = dims.get("loe_b", dims.get("loe"))
    nb = len(lb.values) if isinstance(lb, Dist) else 1
    return others * sum(nb if len(s) == 2 else 1 for s in rs.sets)


# -- the dimensions ------------------------------------------------------------------------
def _dimensions(
    P: _Checker, raw: Any, sampler: str, stop: float, mass0: float
) -> dict[str, Dimension]:
    if not isinstance(raw, Mapping) or not raw:
        raise P.err("dimensions", "expected a table with at least one sampled dimension")
    unknown = sorted(set(raw) - set(DIMENSIONS))
    if unknown:
        raise P.err(
            f"dimensions.{unknown[0]}", f"unknown dimension; known: {', '.join(DIMENSIONS)}"
        )
    dims: dict[str, Dimension] = {}
    for name in DIMENSIONS:
        if name not in raw:
            continue
        key = f"dimensions.{name}"
        if name == "rotor_set":
            dims[name] = _rotor_sets(P, raw[name], key)
        else:
            d = _dist(P, raw[name], key, sampler)
            _check_bounds(P, name, d, key, stop, mass0)
            dims[name] = d
    for name in dims:
        for need in NEEDS[name]:
            if need not in dims:
                raise P.err(f"dimensions.{name}", f"needs dimensions.{need} beside it")
    if "rotor_set" in dims and not ({"loe", "bias"} & set(dims)):
        raise P.err("dimensions.rotor_set", "needs dimensions.loe or dimensions.bias beside it")
    return dims


def _dist(P: _Checker, v: Any, key: str, sampler: str) -> Dist:
    if not isinstance(v, Mapping):
        return Dist("fixed", (P.number(v, key),))
    if len(v) != 1 or next(iter(v)) not in ("uniform", "values", "linspace"):
        raise P.err(
            key,
            f"expected a number, {{uniform = [lo, hi]}}, {{values = [...]}} or "
            f"{{linspace = [lo, hi, n]}}, got {dict(v)!r}",
        )
    kind, arg = next(iter(v.items()))
    sub = f"{key}.{kind}"
    if not isinstance(arg, list):
        raise P.err(sub, f"expected a list, got {arg!r}")
    if kind == "uniform":
        if sampler == "grid":
            raise P.err(sub, "the grid sampler takes values or linspace, not uniform")
        if len(arg) != 2:
            raise P.err(sub, f"expected [lo, hi], got {arg!r}")
        lo, hi = (P.number(x, sub) for x in arg)
        if hi < lo:
            raise P.err(sub, f"bounds out of order: {arg!r}")
        return Dist("uniform", (lo, hi))
    if kind == "linspace":
        if len(arg) != 3 or isinstance(arg[2], bool) or not isinstance(arg[2], int) or arg[2] < 1:
            raise P.err(sub, f"expected [lo, hi, n] with a whole n >= 1, got {arg!r}")
        lo, hi = P.number(arg[0], sub), P.number(arg[1], sub)
        n = arg[2]
        pts = [lo] if n == 1 else [lo + (hi - lo) * i / (n - 1) for i in range(n)]
        return Dist("values", tuple(pts))
    if not arg:
        raise P.err(sub, "expected at least one value")
    return Dist("values", tuple(P.number(x, sub) for x in arg))


def _check_bounds(P: _Checker, name: str, d: Dist, key: str, stop: float, mass0: float) -> None:
    lo, hi = d.span()
    if name in ("loe", "loe_b") and not (0.0 <= lo and hi <= LOE_MAX):
        raise P.err(key, f"a loss of effectiveness is in [0, {LOE_MAX}], got [{lo}, {hi}]")
    if name in ("fault_time", "gust_start", "drop_time") and not (0.0 <= lo and hi < stop):
        raise P.err(key, f"a time must be in [0, stop_time = {stop}) s, got [{lo}, {hi}]")
    if name == "gust_magnitude" and lo < 0:
        raise P.err(key, f"a gust magnitude is >= 0 N, got {lo}")
    if name == "gust_duration" and not lo > 0:
        raise P.err(key, f"a gust duration is > 0 s, got {lo}")
    if name == "drop_mass" and not (0.0 < lo and hi < mass0):
        raise P.err(key, f"a dropped mass is in (0, mass0 = {mass0}) kg, got [{lo}, {hi}]")


def _rotor_sets(P: _Checker, v: Any, key: str) -> RotorSets:
    items = [v] if isinstance(v, str) else v
    if not isinstance(items, list) or not items:
        raise P.err(key, f"expected a list of rotor sets, got {v!r}")
    sets: list[tuple[int, ...]] = []
    for i, item in enumerate(items):
        where = f"{key}[{i}]"
        if not isinstance(item, str):
            raise P.err(where, f"expected a string, got {item!r}")
        if item in ROTOR_CLASSES:
            found = list(ROTOR_CLASSES[item])
        else:
            found = [_explicit_set(P, item, where)]
        sets += [s for s in found if s not in sets]
    return RotorSets(tuple(sets), tuple(items))


def _explicit_set(P: _Checker, item: str, where: str) -> tuple[int, ...]:
    parts = item.split("+")
    if not all(p.strip() in ("1", "2", "3", "4") for p in parts) or len(parts) > 2:
        raise P.err(
            where,
            f"expected {', '.join(ROTOR_CLASSES)} or one or two rotors such as '2' or '1+3', "
            f"got {item!r}",
        )
    rotors = tuple(sorted(int(p) for p in parts))
    if len(set(rotors)) != len(rotors):
        raise P.err(where, f"a rotor is listed twice in {item!r}")
    return rotors
