"""TemplateController: a cascaded PD controller honouring the uavcosim controller contract.

Written by ``uavcosim new controller template_controller``; it builds and flies as it is::

    uavcosim build template_controller.py           # -> build/fmus/TemplateController.fmu
    uavcosim run --scenario nominal --controller template_controller.py

**What to edit.** ``evaluate`` is the law: it gets the 16 inputs in contract order (the
plant's 12 states, then ``x_ref, y_ref, z_ref, psi_ref``) and returns the 10 contract
outputs (``F1_cmd .. F4_cmd`` [N], ``u1 .. u3`` [N], ``u4`` [N m], ``phi_ref, theta_ref``
[rad]) followed by one value per name in ``DIAGNOSTICS`` (outputs ``diag.<name>``). It must
not change the state; ``advance`` moves the state (integrators, filters) from ``t`` to
``t + h`` with the inputs held. Parameters are the fields of ``TemplateControllerParams``,
each ``param(default, unit, description)``; every one becomes an FMU parameter, settable
with ``--param controller.<name>=<value>`` (a tuple with ``names``: ``kp_pos_x``, ...).
Import from ``components`` (``from components... import ...``), the standard library or
installed packages; the build ships the ``components`` modules you import.

**The law** (the airframe of Table 1, ``components/common/airframe.py``):

1. position PD: ``a_j = kp_j (j_ref - j) - kd_j v_j`` [m/s2] for ``j`` in x, y, z, with
   ``a_z >= 0.5 - g`` (so that ``u1 > 0``);
2. thrust and direction: ``u1 = m (g + a_z) / max(cos(phi) cos(theta), cos_min)``, the
   desired tilt from ``(m a_x / u1, m a_y / u1)`` (``tilt_from_virtual``, limited to
   ``max_tilt``);
3. attitude PD: ``u2 = Ix/l (kp_phi (phi_ref - phi) - kd_phi p)``, ``u3`` alike with
   ``Iy``, ``theta``, ``q``, and ``u4 = Iz/C (kp_psi wrap(psi_ref - psi) - kd_psi r)``;
4. eq. (3) inverted: ``F1_cmd .. F4_cmd = allocate(u1, u2, u3, u4)``.

It has no state and no integral action: it holds the nominal mass only (a payload drop or a
rotor fault leaves an offset); add integrators in ``advance`` for that.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from components.common.airframe import Airframe, allocate
from components.common.component import param
from components.controller_fmu.contract import ControllerComponent, tilt_from_virtual, wrap_angle

_XYZ = ("x", "y", "z")
_ATT = ("phi", "theta", "psi")


@dataclass(frozen=True)
class TemplateControllerParams(Airframe):
    """The nominal airframe (Table 1: ``m``, ``l``, ``Ix``, ... ``C``) and the gains."""

    kp_pos: tuple = param((2.25, 2.25, 9.0), "1/s2", "position gain, a = kp e - kd v", names=_XYZ)
    kd_pos: tuple = param((3.0, 3.0, 6.0), "1/s", "velocity damping gain", names=_XYZ)
    kp_att: tuple = param((36.0, 36.0, 4.0), "1/s2", "attitude gain", names=_ATT)
    kd_att: tuple = param((12.0, 12.0, 4.0), "1/s", "Euler-rate damping gain", names=_ATT)
    max_tilt: float = param(0.5, "rad", "largest desired tilt (direction-preserving limit)")
    cos_min: float = param(0.5, "1", "lower bound on cos(phi) cos(theta) in the u1 formula")


class TemplateController(ControllerComponent):
    """Cascaded PD: position PD -> thrust and tilt -> attitude PD -> eq. (3) inverted."""

    Params = TemplateControllerParams
    DIAGNOSTICS = ("a_x", "a_y", "a_z")  # extra outputs diag.a_x, ... (may be empty)
    DIAG_UNITS = {"a_x": "m/s2", "a_y": "m/s2", "a_z": "m/s2"}
    DIAG_DESCRIPTIONS = {f"diag.a_{j}": f"desired acceleration along {j}" for j in _XYZ}

    def __init__(self, params: TemplateControllerParams | None = None, t0: float = 0.0):
        super().__init__(params, t0)
        p = self.p
        if not 0.0 < p.max_tilt < 0.5 * math.pi:  # a ValueError names the parameter
            raise ValueError(f"parameter 'max_tilt' must be in (0, pi/2), got {p.max_tilt}")

    def evaluate(self, t: float, u: Sequence[float]) -> list[float]:
        """The 10 contract outputs, then ``diag.a_x, a_y, a_z`` [m/s2], at ``t`` [s]."""
        p = self.p
        x, y, z, vx, vy, vz, phi, theta, psi, pr, qr, rr, x_ref, y_ref, z_ref, psi_ref = u[:16]
        (kpx, kpy, kpz), (kdx, kdy, kdz) = p.kp_pos, p.kd_pos
        ax = kpx * (x_ref - x) - kdx * vx  # desired acceleration [m/s2]
        ay = kpy * (y_ref - y) - kdy * vy
        az = max(kpz * (z_ref - z) - kdz * vz, 0.5 - p.g)  # u1 stays positive
        u1 = p.m * (p.g + az) / max(math.cos(phi) * math.cos(theta), p.cos_min)
        phi_ref, theta_ref = tilt_from_virtual(p.m * ax / u1, p.m * ay / u1, psi, p.max_tilt)
        (kpp, kpt, kps), (kdp, kdt, kds) = p.kp_att, p.kd_att
        u2 = p.Ix / p.l * (kpp * (phi_ref - phi) - kdp * pr)
        u3 = p.Iy / p.l * (kpt * (theta_ref - theta) - kdt * qr)
        u4 = p.Iz / p.C * (kps * wrap_angle(psi_ref - psi) - kds * rr)
        return [*allocate(u1, u2, u3, u4, p), u1, u2, u3, u4, phi_ref, theta_ref, ax, ay, az]

    def advance(self, t: float, h: float, u: Sequence[float]) -> None:
        """Move the state from ``t`` to ``t + h`` [s], inputs ``u`` held (no state here)."""
