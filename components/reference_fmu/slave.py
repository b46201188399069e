"""FMU slave ``Reference``: a thin adapter over :mod:`.schedule` (Table 3)."""
from ..common.fmi_slave import ComponentSlave
from .schedule import ReferenceSchedule


class Reference(ComponentSlave):
    """Piecewise-constant set-points x, y, z, psi (default: paper Table 3)."""

    component_cls = ReferenceSchedule
    description = "Set-point schedule (Table 3 by default)"
