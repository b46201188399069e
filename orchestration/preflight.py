"""Checks of a whole system before anything runs or is written (exit status 2).

:func:`check_system` refuses, each time with one line naming the file or ``<command
line>``, the instance and the parameter, what would otherwise fail inside an FMU or late
in a run:

- every parameter value is a parameter of that instance's FMU, of its declared type
  (``Real``: a number; ``Integer``: an integer within the FMI 2.0 range, 32-bit; ``Boolean``:
  true or false; ``String``: any value, JSON-encoded unless a string) and within the
  ``min``/``max`` its ``modelDescription.xml`` declares;
- the parameters of one of the project's own FMUs (same model name and parameters as a
  model of :mod:`orchestration.registry`) build its pure component, so that the
  component's own validation runs here rather than at FMU initialization (the QANFTC's
  ``configuration``, the plant's ``max_substep``, the injector's events and mass, ...),
  unless they are a scenario file's injector parameters, checked as the file was loaded;
- every FMU can run on this host (:func:`orchestration.modeldesc.check_runnable`: a
  binary for this platform, no corrupt member, a PythonFMU's slave module present);
- the recorder's table (rows x columns of float64) fits in half of this machine's memory.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from .errors import SystemFileError
from .modeldesc import FMI2_INTEGER_RANGE, check_runnable, read_cosim_description
from .registry import MODELS
from .system import System
from .util import short_repr as _short

if TYPE_CHECKING:
    from components.common.component import Component

RECORD_MEMORY_FRACTION = 0.5  # of the physical memory the recorder's table may take


def check_system(system: System, record_every: int = 1) -> None:
    """Refuse ``system`` (one line) if a parameter is off its FMU's declared type or range,
    a project component refuses its parameters, or the recording would not fit in memory.

    Parameters
    ----------
    system : System
        The system as it will run, ``--param`` overrides applied.
    record_every : int
        Record one row every ``record_every`` steps (for the memory estimate).

    Raises
    ------
    SystemFileError
        One line naming the source, the instance and the parameter (an ``InputFileError``
        for an FMU file that cannot be an FMU).
    """
    columns = 1  # time
    for name, inst in system.instances.items():
        where = f"{system.source}: instances.{name}"
        if inst.component is not None:
            _check_component(inst.component, inst.parameters, where)
            columns += len(inst.component.OUTPUTS)
            continue
        if inst.fmu is None:
            raise SystemFileError(f"{where}: neither an FMU nor a component")
        md = read_cosim_description(inst.fmu, f"{where}.fmu", SystemFileError)
        check_runnable(inst.fmu, md, f"{where}.fmu", SystemFileError)
        variables = {v.name: v for v in md.modelVariables}
        for pname, value in inst.parameters.items():
            _check_value(variables.get(pname), value, f"{where}.parameters.{pname}", name, pname)
        component = _project_component(md)
        if component is not None and not _checked_already(system, name):
            _check_component(component, inst.parameters, where)
        columns += sum(v.causality == "output" for v in md.modelVariables)
    check_memory(system, columns, record_every)


def _checked_already(system: System, name: str) -> bool:
    """Whether instance ``name`` is the injector of a scenario file's events, exactly as
    :func:`orchestration.scenario.load_scenario` checked them (parsing 200,000 events
    again would cost a second here)."""
    sc = system.scenario
    return (
        sc is not None
        and sc.checked
        and name == "injector"
        and system.instances[name].parameters == sc.injector_parameters()
    )


def _project_component(md) -> type[Component] | None:
    """The pure component behind one of the project's FMUs (None for any other FMU)."""
    from components.common.component import flat_parameters

    model = MODELS.get(md.modelName)
    if model is None:
        return None
    cls: type[Component] = model.component_class()
    ours = {row[0] for row in flat_parameters(cls.Params)}
    theirs = {v.name for v in md.modelVariables if v.causality == "parameter"}
    return cls if ours == theirs else None


def _check_component(cls: type[Component], values: dict[str, Any], where: str) -> None:
    from components.common.component import params_from_flat

    try:
        cls.check_params(params_from_flat(cls.Params, values))
    except (KeyError, ValueError, TypeError) as e:
        detail = e.args[0] if isinstance(e, KeyError) and e.args else e
        raise SystemFileError(f"{where}.parameters: {detail}") from None


def _check_value(v, value: Any, where: str, instance: str, pname: str) -> None:
    """``value`` for the FMU variable ``v`` (fmpy's ScalarVariable, None: no such one)."""
    if v is None:
        raise SystemFileError(f"{where}: the FMU of {instance!r} has no variable {pname!r}")
    if v.causality != "parameter":
        raise SystemFileError(f"{where}: {pname!r} is an {v.causality}, not a parameter")
    if v.type == "Real":
        number = _real(value, where)
    elif v.type in ("Integer", "Enumeration"):
        number = _integer(value, where)
    elif v.type == "Boolean":
        if not isinstance(value, bool):
            raise SystemFileError(f"{where}: a Boolean parameter, got {_short(value)}")
        return
    else:  # String: a non-string value is passed as its JSON text
        return
    lo, hi = _bound(v.min, where), _bound(v.max, where)
    if (lo is not None and number < lo) or (hi is not None and number > hi):
        raise SystemFileError(
            f"{where}: {_short(value)} is outside the declared range "
            f"[{v.min if lo is not None else '-inf'}, {v.max if hi is not None else 'inf'}]"
        )


def _real(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise SystemFileError(f"{where}: a Real parameter, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise SystemFileError(f"{where}: a Real parameter, got {_short(value)}") from None


def _integer(value: Any, where: str) -> int:
    lo, hi = FMI2_INTEGER_RANGE
    if isinstance(value, bool):
        raise SystemFileError(f"{where}: an Integer parameter, got {value!r}")
    if isinstance(value, int):
        n = value
    else:
        try:
            f = float(value)
        except (TypeError, ValueError, OverflowError):
            raise SystemFileError(f"{where}: an Integer parameter, got {_short(value)}") from None
        if not f.is_integer():
            raise SystemFileError(f"{where}: an Integer parameter, got {_short(value)}")
        n = int(f)
    if not lo <= n <= hi:
        raise SystemFileError(
            f"{where}: {_short(value)} does not fit an FMI Integer (32 bits: [{lo}, {hi}])"
        )
    return n


def _bound(text: Any, where: str) -> float | None:
    if text is None or text == "":
        return None
    try:
        return float(text)
    except (TypeError, ValueError):
        return None  # a malformed bound is fmpy's validation's business, not a refusal


def physical_memory() -> int | None:
    """This machine's physical memory [bytes] (None where the OS does not say)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(system: System, columns: int, record_every: int = 1) -> None:
    """Refuse a run whose recorded table (``n_steps / record_every + 2`` rows of
    ``columns`` float64, preallocated by the recorder) would take more than
    ``RECORD_MEMORY_FRACTION`` of the physical memory."""
    rows = system.n_steps // max(int(record_every), 1) + 2
    need = rows * columns * 8
    total = physical_memory()
    if total is None or need <= RECORD_MEMORY_FRACTION * total:
        return
    raise SystemFileError(
        f"{system.source}: experiment: recording {rows} rows x {columns} columns takes "
        f"{need / 2**30:.3g} GiB, more than {RECORD_MEMORY_FRACTION:g} of this machine's "
        f"{total / 2**30:.3g} GiB: use a larger step or a shorter stop time"
    )
