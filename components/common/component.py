"""The pure component protocol shared by FMU slaves and the in-process composer.

A component is a small state machine with named real inputs and outputs:

* ``evaluate(t, u)`` returns the outputs at time ``t`` [s] from the internal state at
  ``t`` and the inputs ``u`` (direct feedthrough where ``DEPENDS`` says so); it must not
  change the state, so it can be called any number of times;
* ``advance(t, h, u)`` moves the internal state from ``t`` to ``t + h`` with the inputs
  held at ``u`` over the step (zero-order hold, the co-simulation convention).

Parameters come as one frozen dataclass per component (``Params``); each field carries
``unit`` and ``description`` metadata, and tuple fields carry ``names`` so that every
element becomes its own scalar FMU parameter (``c_z``, ``c_phi``, ...).
"""

from __future__ import annotations

import abc
import dataclasses
import json
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

# [s] an event or schedule row at t_i is active from the first tick t >= t_i - TIME_EPS:
# the tick clock gives t = k h in floating point, which may fall a few ulp short of t_i
TIME_EPS = 1e-9


def param(
    default: Any,
    unit: str | Sequence[str] = "",
    description: str = "",
    names: Sequence[str] | None = None,
):
    """A dataclass field for a component parameter.

    Parameters
    ----------
    default : float, int, bool, str or tuple
        Default value (from the paper where one exists).
    unit : str or sequence of str
        SI unit string written into the FMU (``""`` for dimensionless); for a tuple
        parameter with ``names``, either one unit for all elements or one per element.
    description : str
        One line, with the paper's table or equation.
    names : sequence of str, optional
        For a tuple default: the suffix of each element's FMU parameter name.
    """
    meta: dict[str, Any] = {"unit": unit, "description": description}
    if names is not None:
        names = tuple(names)
        if not isinstance(default, tuple) or len(default) != len(names):
            raise ValueError("a tuple parameter needs one name per element")
        meta["names"] = names
    if not isinstance(unit, str):
        meta["unit"] = tuple(unit)
        if names is None or len(meta["unit"]) != len(names):
            raise ValueError("per-element units need a tuple parameter with one name each")
    if isinstance(default, (tuple, list, dict)):
        frozen = tuple(default) if not isinstance(default, dict) else default
        return dataclasses.field(default_factory=lambda: frozen, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def flat_parameters(params_cls: type) -> list[tuple[str, str, int | None, Any, str, str]]:
    """List the scalar FMU parameters of a parameter dataclass.

    Returns
    -------
    list of (fmu_name, field_name, index or None, default, unit, description)
    """
    rows: list[tuple[str, str, int | None, Any, str, str]] = []
    defaults = params_cls()
    for f in dataclasses.fields(params_cls):
        value = getattr(defaults, f.name)
        unit = f.metadata.get("unit", "")
        desc = f.metadata.get("description", "")
        names = f.metadata.get("names")
        if names is not None:
            units = unit if isinstance(unit, tuple) else (unit,) * len(names)
            for i, (suffix, v) in enumerate(zip(names, value)):
                rows.append((f"{f.name}_{suffix}", f.name, i, v, units[i], f"{desc} ({suffix})"))
        else:
            rows.append((f.name, f.name, None, value, unit, desc))
    return rows


def params_from_flat(params_cls: type, values: Mapping[str, Any]):
    """Build a parameter dataclass from flat FMU parameter values.

    Unknown names raise ``KeyError`` naming the parameter.
    """
    rows = {r[0]: r for r in flat_parameters(params_cls)}
    unknown = [k for k in values if k not in rows]
    if unknown:
        raise KeyError(
            f"unknown parameter(s) {unknown} for {params_cls.__name__}; known: {sorted(rows)}"
        )
    defaults = params_cls()
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(params_cls):
        v = getattr(defaults, f.name)
        kwargs[f.name] = list(v) if isinstance(v, tuple) else v
    for name, value in values.items():
        _, field_name, index, default, _, _ = rows[name]
        value = _coerce(value, default, name)
        if index is None:
            kwargs[field_name] = value
        else:
            kwargs[field_name][index] = value
    for k, v in kwargs.items():
        if isinstance(v, list):
            kwargs[k] = tuple(v)
    return params_cls(**kwargs)


def _coerce(value: Any, default: Any, name: str):
    if isinstance(default, bool):
        if isinstance(value, str):
            if value.lower() in ("true", "1"):
                return True
            if value.lower() in ("false", "0"):
                return False
            raise ValueError(f"parameter {name!r}: {value!r} is not a boolean")
        return bool(value)
    if isinstance(default, int):
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name!r}: {value!r} is not an integer") from None
        if f != int(f):
            raise ValueError(f"parameter {name!r}: {value!r} is not an integer")
        return int(f)
    if isinstance(default, float):
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name!r}: {value!r} is not a number") from None
    if isinstance(default, str):
        if not isinstance(value, str):
            return json.dumps(value)
        return value
    return value


class Component(abc.ABC):
    """Base class of a pure component (see the module docstring).

    Subclasses set ``INPUTS``, ``OUTPUTS``, ``UNITS`` (port units), ``DEPENDS``
    (output name -> tuple of input names it depends on directly; an output missing from
    ``DEPENDS`` depends on no input) and ``Params``.
    """

    INPUTS: ClassVar[tuple[str, ...]] = ()
    OUTPUTS: ClassVar[tuple[str, ...]] = ()
    UNITS: ClassVar[dict[str, str]] = {}
    DEPENDS: ClassVar[dict[str, tuple[str, ...]]] = {}
    DESCRIPTIONS: ClassVar[dict[str, str]] = {}
    INPUT_START: ClassVar[dict[str, float]] = {}
    Params: ClassVar[type]

    def __init__(self, params=None, t0: float = 0.0):
        self.p = params if params is not None else self.Params()
        self.t0 = float(t0)

    @abc.abstractmethod
    def evaluate(self, t: float, u: Sequence[float]) -> list[float]:
        """Outputs at ``t`` from the state at ``t`` and inputs ``u`` (no state change)."""

    @abc.abstractmethod
    def advance(self, t: float, h: float, u: Sequence[float]) -> None:
        """Move the state from ``t`` to ``t + h`` with inputs held at ``u``."""

    @classmethod
    def check_params(cls, params) -> None:
        """Raise ``ValueError`` if ``params`` cannot build this component (the same
        message as building it). By default the component is built once, at ``t0 = 0``;
        a component whose construction is costly overrides this with a cheaper check."""
        cls(params)

    @classmethod
    def default_inputs(cls, params) -> list[float]:
        """Input start values for ``params`` (0 unless ``INPUT_START`` says otherwise)."""
        return [float(cls.INPUT_START.get(n, 0.0)) for n in cls.INPUTS]
