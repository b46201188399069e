"""An LQR controller for the quadrotor: the linearised hover model, integral action, a tilt limit.

A worked example of a controller kept outside the package (``docs/own-controller.md``);
build and fly it with::

    uavcosim build examples/own_controller/lqr_controller.py
    uavcosim run --scenario nominal --controller examples/own_controller/lqr_controller.py

**Model.** Eq. (1) linearised about hover (``u1 = m g``, level, at rest) in the frame turned
by the measured yaw ``psi`` (there the horizontal axes decouple: ``ax_h = g theta``,
``ay_h = -g phi``), with the drag terms of Table 1::

    d/dt [x_h, y_h, z]     = [vx_h, vy_h, vz]
    d/dt [vx_h, vy_h, vz]  = [g theta, -g phi, du1/m] - [k1, k2, k3]/m [vx_h, vy_h, vz]
    d/dt [phi, theta, psi] = [p, q, r]
    d/dt [p, q, r]         = [l/Ix u2, l/Iy u3, C/Iz u4] - [k4 l/Ix p, k5 l/Iy q, k6/Iz r]
    d/dt [I_x, I_y, I_z, I_psi] = [e_x, e_y, e_z, e_psi]

16 states ``s`` (errors ``e = state - reference``, velocities and angles in the turned frame,
and the integrals of the position and yaw errors) and 4 inputs ``(du1, u2, u3, u4)`` [N, N,
N, N m]. The gain ``K`` minimises ``integral(s' Q s + u' R u) dt`` with diagonal ``Q`` and
``R`` (the parameters ``q_*`` and ``r_*``): ``P`` solves the continuous algebraic Riccati
equation ``A'P + PA - P B R^-1 B' P + Q = 0`` (stable invariant subspace of the Hamiltonian),
``K = R^-1 B' P``.

**Law.** ``u = -K s``, with four nonlinear corrections that leave it unchanged near hover:

- ``u1 = (m g + du1) / max(cos(phi) cos(theta), cos_min)`` (the thrust's vertical part is
  what the model assumed);
- the roll and pitch rows are written ``u2 = -K_phi (phi - phi_ref) - K_p p - ...`` so that
  their translational part becomes a desired tilt ``phi_ref, theta_ref`` [rad] (the outputs
  of the contract), limited in norm to ``max_tilt``: a 3 m set-point step would otherwise
  ask for far more tilt than the linear model allows;
- ``du1 / m`` is limited to ``[a_z_min, a_z_max]`` (a 6 m climb step would ask for 150 N);
- conditional integration: an integral moves only while its error is within ``i_band`` and
  no limit acts on its axis (no wind-up during the set-point steps).

The integrals are the only state; ``advance`` moves them exactly (the error is held over the
step). Every field of ``LQRParams`` is an FMU parameter: ``--param controller.q_pos_x=25``
changes a weight without a rebuild (the gain is solved again when the FMU initialises).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from components.common.airframe import Airframe, allocate
from components.common.component import param
from components.controller_fmu.contract import ControllerComponent, wrap_angle

_XYZ = ("x", "y", "z")
_ATT = ("phi", "theta", "psi")
_U = ("u1", "u2", "u3", "u4")
# the state s: errors of position, velocity, angles, rates, then the four integrals
_N = 16
_TRANSLATIONAL = (0, 1, 2, 3, 4, 5, 12, 13, 14)  # x, y, z, vx, vy, vz, I_x, I_y, I_z


@dataclass(frozen=True)
class LQRParams(Airframe):
    """The nominal airframe (Table 1, the linearisation point) and the LQR weights."""

    q_pos: tuple = param(
        (16.0, 16.0, 16.0), "1/m2", "state weight on the position error", names=_XYZ
    )
    q_vel: tuple = param((2.0, 2.0, 2.0), "s2/m2", "state weight on the velocity", names=_XYZ)
    q_att: tuple = param((4.0, 4.0, 16.0), "1/rad2", "state weight on phi, theta, psi", names=_ATT)
    q_rate: tuple = param(
        (1.0, 1.0, 4.0), "s2/rad2", "state weight on the Euler rates p, q, r", names=_ATT
    )
    q_int: tuple = param(
        (0.5, 0.5, 4.0, 2.0),
        ("1/(m2.s2)", "1/(m2.s2)", "1/(m2.s2)", "1/(rad2.s2)"),
        "state weight on the integral of the error",
        names=("x", "y", "z", "psi"),
    )
    r_u: tuple = param(
        (0.04, 1.0, 1.0, 1.0),
        ("1/N2", "1/N2", "1/N2", "1/(N2.m2)"),
        "input weight on du1, u2, u3, u4",
        names=_U,
    )
    max_tilt: float = param(0.5, "rad", "largest desired tilt (norm of phi_ref, theta_ref)")
    cos_min: float = param(0.5, "1", "lower bound on cos(phi) cos(theta) in the u1 formula")
    a_z_min: float = param(-5.0, "m/s2", "lower limit of du1/m, the vertical acceleration asked")
    a_z_max: float = param(10.0, "m/s2", "upper limit of du1/m")
    i_band: tuple = param(
        (1.0, 1.0, 0.5, 1.0),
        ("m", "m", "m", "rad"),
        "conditional integration: an integral is frozen while |error| exceeds this",
        names=("x", "y", "z", "psi"),
    )


def hover_model(p: Airframe) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the linearised hover model with integrators (module docstring)."""
    A = np.zeros((_N, _N))
    B = np.zeros((_N, 4))
    for i in range(3):
        A[i, 3 + i] = 1.0  # position <- velocity
        A[6 + i, 9 + i] = 1.0  # angle <- rate
    A[12, 0] = A[13, 1] = A[14, 2] = A[15, 8] = 1.0  # integrals <- errors x, y, z, psi
    A[3, 7], A[4, 6] = p.g, -p.g  # ax_h = g theta, ay_h = -g phi
    A[3, 3], A[4, 4], A[5, 5] = -p.k1 / p.m, -p.k2 / p.m, -p.k3 / p.m
    A[9, 9], A[10, 10], A[11, 11] = -p.k4 * p.l / p.Ix, -p.k5 * p.l / p.Iy, -p.k6 / p.Iz
    B[5, 0] = 1.0 / p.m
    B[9, 1], B[10, 2], B[11, 3] = p.l / p.Ix, p.l / p.Iy, p.C / p.Iz
    return A, B


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The LQR gain ``K = R^-1 B' P`` from the stable invariant subspace of the Hamiltonian.

    Raises ValueError when the Hamiltonian has eigenvalues on the imaginary axis (a mode
    neither controlled nor weighted) or the closed loop ``A - B K`` is not stable.
    """
    n = A.shape[0]
    Rinv = np.linalg.inv(R)
    H = np.block([[A, -B @ Rinv @ B.T], [-Q, -A.T]])
    w, V = np.linalg.eig(H)
    stable = V[:, w.real < 0.0]
    if stable.shape[1] != n:
        raise ValueError("LQR: the Hamiltonian has eigenvalues on the imaginary axis")
    P = np.real(stable[n:] @ np.linalg.inv(stable[:n]))
    P = 0.5 * (P + P.T)
    K = Rinv @ B.T @ P
    if not np.all(np.linalg.eigvals(A - B @ K).real < 0.0):
        raise ValueError("LQR: the closed loop A - B K is not stable")
    return K


class LQR(ControllerComponent):
    """LQR with integral action on the linearised hover model (module docstring).

    Diagnostics: the integrals ``I_x, I_y, I_z`` [m s] and ``I_psi`` [rad s] of the errors.
    """

    Params = LQRParams
    DIAGNOSTICS = ("I_x", "I_y", "I_z", "I_psi")
    DIAG_UNITS = {"I_x": "m.s", "I_y": "m.s", "I_z": "m.s", "I_psi": "rad.s"}
    DIAG_DESCRIPTIONS = {
        "diag.I_x": "integral of the x error",
        "diag.I_y": "integral of the y error",
        "diag.I_z": "integral of the z error",
        "diag.I_psi": "integral of the wrapped yaw error",
    }

    def __init__(self, params: LQRParams | None = None, t0: float = 0.0):
        super().__init__(params, t0)
        p = self.p
        if not 0.0 < p.max_tilt < 0.5 * math.pi:
            raise ValueError(f"LQR parameter 'max_tilt' must be in (0, pi/2), got {p.max_tilt}")
        if not -p.g < p.a_z_min < p.a_z_max:
            raise ValueError("LQR parameters need -g < a_z_min < a_z_max (u1 stays positive)")
        weights = p.q_pos + p.q_vel + p.q_att + p.q_rate + p.q_int
        if not (all(q >= 0.0 for q in weights) and all(r > 0.0 for r in p.r_u)):
            raise ValueError("LQR parameters: q_* must be >= 0 and r_u_* > 0")
        A, B = hover_model(p)
        K = lqr_gain(A, B, np.diag(weights), np.diag(p.r_u))
        self.K = [tuple(float(k) for k in row) for row in K]  # plain floats: fast per step
        self.integ = [0.0] * 4  # I_x, I_y [m s] (world frame), I_z [m s], I_psi [rad s]

    def _law(self, u: Sequence[float]) -> tuple[list[float], list[float], tuple[bool, ...]]:
        """Contract outputs and diagnostics, the four integrator inputs, and which of the
        four integrals a limit freezes (x, y: the tilt limit; z: the a_z limits)."""
        p, K, integ = self.p, self.K, self.integ
        (x, y, z, vx, vy, vz, phi, th, psi, pr, qr, rr, x_ref, y_ref, z_ref, psi_ref) = u[:16]
        c, s = math.cos(psi), math.sin(psi)
        ex, ey, epsi = x - x_ref, y - y_ref, wrap_angle(psi - psi_ref)
        state = [
            c * ex + s * ey,
            -s * ex + c * ey,
            z - z_ref,
            c * vx + s * vy,
            -s * vx + c * vy,
            vz,
            phi,
            th,
            epsi,
            pr,
            qr,
            rr,
            c * integ[0] + s * integ[1],
            -s * integ[0] + c * integ[1],
            integ[2],
            integ[3],
        ]
        du = [-sum(k * v for k, v in zip(row, state)) for row in K]
        # roll and pitch rows: their translational part as a desired tilt, limited
        tilt = []
        for row, j in ((K[1], 6), (K[2], 7)):
            tilt.append(-sum(row[i] * state[i] for i in _TRANSLATIONAL) / row[j])
        n = math.hypot(tilt[0], tilt[1])
        limited = n > p.max_tilt
        if limited:
            tilt = [a * p.max_tilt / n for a in tilt]
        phi_d, th_d = tilt
        for r, (row, j) in enumerate(((K[1], 6), (K[2], 7)), start=1):
            rest = sum(row[i] * state[i] for i in range(_N) if i not in _TRANSLATIONAL and i != j)
            du[r] = -row[j] * (state[j] - tilt[r - 1]) - rest
        du1 = min(max(du[0], p.m * p.a_z_min), p.m * p.a_z_max)
        u1 = (p.m * p.g + du1) / max(math.cos(phi) * math.cos(th), p.cos_min)
        u2, u3, u4 = du[1], du[2], du[3]
        out = [*allocate(u1, u2, u3, u4, p), u1, u2, u3, u4, phi_d, th_d, *integ]
        return out, [ex, ey, state[2], epsi], (limited, limited, du1 != du[0], False)

    def evaluate(self, t: float, u: Sequence[float]) -> list[float]:
        """``F1_cmd..F4_cmd`` [N], ``u1..u3`` [N], ``u4`` [N m], ``phi_ref``, ``theta_ref``
        [rad], then ``diag.I_x .. I_psi``, from the 16 inputs in contract order."""
        return self._law(u)[0]

    def advance(self, t: float, h: float, u: Sequence[float]) -> None:
        """Move the integrals from ``t`` to ``t + h`` [s] (inputs held: ``I += h e``)."""
        _, errs, frozen = self._law(u)
        for i, (e, band, stop) in enumerate(zip(errs, self.p.i_band, frozen)):
            if abs(e) <= band and not stop:
                self.integ[i] += h * e
