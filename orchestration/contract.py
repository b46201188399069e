"""Port contracts: what each role's FMU must expose, and a readable diff against it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from components.controller_fmu.contract import (
    CONTRACT_UNITS,
    CONTROLLER_INPUTS,
    CONTROLLER_OUTPUTS,
    DIAG_PREFIX,
)
from components.fault_fmu.injector import FaultInjector
from components.plant_fmu.quadrotor import QuadrotorModel
from components.reference_fmu.schedule import ReferenceSchedule
from components.sensor_fmu.sensor import SensorModel

from .errors import UavCosimError
from .modeldesc import read_description, variable_attributes


@dataclass(frozen=True)
class Port:
    name: str
    causality: str
    unit: str
    type: str = "Real"
    variability: str = "continuous"


def _ports(inputs, outputs, units) -> dict[str, Port]:
    d = {n: Port(n, "input", units.get(n, "")) for n in inputs}
    d.update({n: Port(n, "output", units.get(n, "")) for n in outputs})
    return d


CONTRACTS: dict[str, dict[str, Port]] = {
    "controller": _ports(CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, CONTRACT_UNITS),
    "plant": _ports(QuadrotorModel.INPUTS, QuadrotorModel.OUTPUTS, QuadrotorModel.UNITS),
    "injector": _ports(FaultInjector.INPUTS, FaultInjector.OUTPUTS, FaultInjector.UNITS),
    "reference": _ports((), ReferenceSchedule.OUTPUTS, ReferenceSchedule.UNITS),
    # the 12 states in (as x_true, ...: FMU names are unique) and out, plant units
    "sensor": _ports(SensorModel.INPUTS, SensorModel.OUTPUTS, SensorModel.UNITS),
}


def contract_diff(fmu: Path | str, role: str = "controller", where: str | None = None) -> list[str]:
    """Differences between an FMU's ports and the ``role`` contract (empty: conforms).

    Lines start with ``missing``, ``extra`` or ``mismatch``. Outputs named ``diag.*`` are
    allowed extras for a controller; parameters are never part of the contract. An FMU
    that cannot be read raises a ``UavCosimError`` starting with ``where``.
    """
    md = read_description(fmu, where or f"{role} FMU")
    want = CONTRACTS[role]
    have = {v.name: v for v in md.modelVariables if v.causality in ("input", "output")}
    lines = []
    for name, p in want.items():
        v = have.get(name)
        if v is None:
            lines.append(f"missing   {p.causality:<6} {name} [{p.unit or '-'}]")
            continue
        got = variable_attributes(v.causality, v.type, v.variability, v.unit or "")
        exp = variable_attributes(p.causality, p.type, p.variability, p.unit)
        for key in got:
            if got[key] != exp[key]:
                lines.append(
                    f"mismatch  {name}: {key} is {got[key] or '-'!r}, "
                    f"contract says {exp[key] or '-'!r}"
                )
    for name, v in have.items():
        if name in want:
            continue
        if role == "controller" and v.causality == "output" and name.startswith(DIAG_PREFIX):
            continue
        lines.append(f"extra     {v.causality:<6} {name} [{v.unit or '-'}]")
    return lines


def require_controller_contract(fmu: Path | str, what: str) -> None:
    """Refuse (``UavCosimError`` with the readable diff) a controller FMU off the contract."""
    diff = contract_diff(fmu, "controller", what)
    if diff:
        raise UavCosimError(
            f"{what} {fmu}: the FMU does not honour the controller port "
            "contract: " + "; ".join(diff)
        )
