"""6-DOF quadrotor dynamics, paper eq. (1)-(8), Table 1, integrated with fixed-step RK4.

State ``x = [x, y, z, vx, vy, vz, phi, theta, psi, p, q, r]`` (SI units; ``p, q, r`` are
the Euler-angle rates, as in eq. 9). Inputs ``[F1, F2, F3, F4, d_x, d_y, d_z, d_phi,
d_theta, d_psi, mass]``: effective rotor thrusts [N], force disturbances [N] entering as
``d/m``, torque disturbances [N m] entering as ``d/I``, and the current mass [kg].

Realistic-track options, all off by default; with all off, ``advance`` runs exactly the
floating-point operations of the plain RK4 plant, so the paper's flights are unchanged.

* Motor lag (``tau_motor > 0``): four motor states ``F_i`` [N] with

  ``dF_i/dt = (F_target_i - F_i) / tau_motor``                                    (R1)

  where ``F_target_i`` is the rotor input, clipped to ``[0, F_max]`` when ``limit_thrust``
  is on; (R1) is integrated in the same RK4 sub-steps as eq. (1) (a 16-state RK4; the motor
  block is decoupled from the body), and eq. (1) sees the motor states. The lag acts on
  thrust rather than on rotor speed (``dOmega/dt = (Omega_c - Omega)/tau``, ``F = b Omega^2``)
  because thrust is what the controllers, the injector and the limits speak, and because a
  negative thrust (the paper's scenario needs it, ``docs/model.md`` row 8) has no real rotor
  speed. To first order the two are the same: linearising ``F = b Omega^2`` about an operating
  speed gives ``dF = 2 b Omega dOmega``, so small thrust changes obey (R1) with the same time
  constant; they differ at second order (a speed lag started from rest raises thrust as
  ``(1 - exp(-t/tau))^2``, slower at first). With lag the sub-step is at most
  ``min(max_substep, tau_motor)`` so that RK4 stays monotone on (R1).
* Ground contact (``ground``): the plane ``z = 0``. A sub-step that ends with ``z < 0`` is a
  touchdown: the crossing fraction ``theta`` of the sub-step solves ``z_H(theta) = 0`` for the
  cubic Hermite interpolant ``z_H`` of ``z`` through both ends with slopes ``vz`` (R2);
  ``x, y, phi, theta, psi`` are interpolated the same way and the reported speed is
  ``|dz_H/dt|`` at the crossing. The vehicle then rests: ``z = 0``, velocities and rates 0,
  position and attitude held, while the net vertical acceleration of eq. (1) at rest,
  ``-g + (cos(phi) cos(theta) u1 + d_z) / m``, is not positive (R3); the first sub-step
  where it is positive is integrated freely (lift-off). A start with ``z0 <= 0`` is a rest,
  not a touchdown (``z`` set to 0, velocities and rates to 0).

Outputs: the 12 states, the thrusts acting on the body (the motor states with lag; without
lag the clipped input held over the step that ended at the output time, 0 before the first
step), then ``on_ground``, ``touchdowns`` and the last touchdown's time, speed and tilt
``max(|phi|, |theta|)``. None is direct feedthrough.

Every reading of an ambiguous or inconsistent equation is listed in ``docs/model.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from ..common.airframe import Airframe, mix, residual_rotor_speed
from ..common.component import Component, param
from .ports import APPLIED_THRUSTS, PLANT_INPUTS, PLANT_OUTPUTS, PLANT_UNITS, STATES

Thrusts = Sequence[float]
# (position, velocity) index pairs of the state: the interpolated pairs at a touchdown
_PAIRS = ((0, 3), (1, 4), (6, 9), (7, 10), (8, 11))
_AT_REST_ZERO = (2, 3, 4, 5, 9, 10, 11)  # z, velocities, rates: 0 while resting
_NO_GROUND = (0.0, 0.0, 0.0, 0.0, 0.0)  # on_ground, touchdowns, time, speed, tilt


@dataclass(frozen=True)
class PlantParams(Airframe):
    """Plant parameters: Table 1 plus integration, limits, the initial state and the
    realistic-track options (motor lag, ground; off by default, as in the paper)."""

    max_substep: float = param(0.001, "s", "largest RK4 sub-step inside one communication step")
    limit_thrust: bool = param(False, "", "clip each rotor thrust to [0, F_max] (off: paper)")
    F_max: float = param(15.0, "N", "largest rotor thrust when limit_thrust is on")
    x0: tuple = param((0.0,) * 12, "", "initial state (paper: all zero)", names=STATES)
    tau_motor: float = param(
        0.0, "s", "motor time constant on thrust, eq. (R1) (0: no lag, the paper's ideal actuators)"
    )
    F0: tuple = param(
        (0.0,) * 4,
        "N",
        "initial motor thrusts with motor lag (default: "
        "motors at rest, the paper's start at z = 0)",
        names=("1", "2", "3", "4"),
    )
    ground: bool = param(
        False, "", "ground contact at z = 0, eq. (R2)-(R3) (off: the paper has no ground)"
    )


class Dynamics:
    """Right-hand side of eq. (1) with constants precomputed from the parameters."""

    __slots__ = (
        "af",
        "g",
        "Ix",
        "Iy",
        "Iz",
        "a1",
        "a2",
        "a3",
        "a4",
        "a5",
        "a6",
        "a7",
        "a8",
        "b1",
        "b2",
        "b3",
        "k1",
        "k2",
        "k3",
        "limit",
        "F_max",
    )

    def __init__(self, p: Airframe):
        self.af = p
        self.g = p.g
        self.Ix, self.Iy, self.Iz = p.Ix, p.Iy, p.Iz
        self.a1 = (p.Iy - p.Iz) / p.Ix  # eq. (1) roll row, q r term
        self.a2 = p.Jr / p.Ix  # gyroscopic, q Omega_r
        self.a3 = -p.k4 * p.l / p.Ix  # drag, -k4 l p / Ix (eq. 1)
        self.a4 = (p.Iz - p.Ix) / p.Iy  # pitch row, p r term
        self.a5 = -p.Jr / p.Iy  # gyroscopic, -p Omega_r
        self.a6 = -p.k5 * p.l / p.Iy  # drag, -k5 l q / Iy (eq. 1)
        self.a7 = (p.Ix - p.Iy) / p.Iz  # yaw row, p q term (divided by Iz)
        self.a8 = -p.k6 / p.Iz  # drag, -k6 r / Iz
        self.b1 = p.l / p.Ix
        self.b2 = p.l / p.Iy
        self.b3 = p.C / p.Iz
        self.k1, self.k2, self.k3 = p.k1, p.k2, p.k3
        self.limit = bool(getattr(p, "limit_thrust", False))
        self.F_max = float(getattr(p, "F_max", math.inf))

    def thrusts(self, F: Sequence[float]) -> tuple[float, float, float, float]:
        """Rotor thrusts after the optional limits ``0 <= F_i <= F_max`` [N]."""
        if not self.limit:
            return F[0], F[1], F[2], F[3]
        fm = self.F_max
        return tuple(min(max(f, 0.0), fm) for f in F[:4])  # type: ignore[return-value]

    def rhs(
        self,
        s: Sequence[float],
        u1: float,
        u2: float,
        u3: float,
        u4: float,
        om_r: float,
        inp: Sequence[float],
    ) -> list[float]:
        """Eq. (1): ``dx/dt`` from the mixed inputs ``u1..u4`` (eq. 3), the residual rotor
        speed ``om_r`` [rad/s] and the disturbances and mass of ``inp``."""
        m = inp[10]
        vx, vy, vz, phi, th, psi, p, q, r = s[3:12]
        cphi, sphi = math.cos(phi), math.sin(phi)
        cth, sth = math.cos(th), math.sin(th)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        inv_m = 1.0 / m
        ax = (-self.k1 * vx + (cphi * sth * cpsi + sphi * spsi) * u1 + inp[4]) * inv_m
        ay = (-self.k2 * vy + (cphi * sth * spsi - sphi * cpsi) * u1 + inp[5]) * inv_m
        az = -self.g + (-self.k3 * vz + cphi * cth * u1 + inp[6]) * inv_m
        pd = self.a1 * q * r + self.a2 * q * om_r + self.a3 * p + self.b1 * u2 + inp[7] / self.Ix
        qd = self.a4 * p * r + self.a5 * p * om_r + self.a6 * q + self.b2 * u3 + inp[8] / self.Iy
        rd = self.a7 * p * q + self.a8 * r + self.b3 * u4 + inp[9] / self.Iz
        return [vx, vy, vz, ax, ay, az, p, q, r, pd, qd, rd]

    def deriv_thrust(self, s: Sequence[float], F: Thrusts, inp: Sequence[float]) -> list[float]:
        """``dx/dt`` of eq. (1) with the rotor thrusts ``F`` [N] acting (no limits applied)."""
        F1, F2, F3, F4 = F
        u1, u2, u3, u4 = mix(F1, F2, F3, F4, self.af)
        return self.rhs(s, u1, u2, u3, u4, residual_rotor_speed(F1, F2, F3, F4, self.af.b), inp)

    def deriv(self, s: Sequence[float], inp: Sequence[float]) -> list[float]:
        """``dx/dt`` for state ``s`` and inputs ``inp`` (see the module docstring)."""
        return self.deriv_thrust(s, self.thrusts(inp), inp)

    def rk4(self, s: Sequence[float], inp: Sequence[float], h: float) -> list[float]:
        """One classical RK4 step of length ``h`` [s] with inputs held constant."""
        F1, F2, F3, F4 = self.thrusts(inp)
        u1, u2, u3, u4 = mix(F1, F2, F3, F4, self.af)  # held: mixed once per step
        om_r = residual_rotor_speed(F1, F2, F3, F4, self.af.b)
        f = self.rhs
        k1 = f(s, u1, u2, u3, u4, om_r, inp)
        h2 = 0.5 * h
        k2 = f([a + h2 * b for a, b in zip(s, k1)], u1, u2, u3, u4, om_r, inp)
        k3 = f([a + h2 * b for a, b in zip(s, k2)], u1, u2, u3, u4, om_r, inp)
        k4 = f([a + h * b for a, b in zip(s, k3)], u1, u2, u3, u4, om_r, inp)
        h6 = h / 6.0
        return [
            a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)
        ]

    def motor_rk4(
        self, Fm: Thrusts, Ft: Thrusts, h: float, rate: float
    ) -> tuple[tuple[Thrusts, Thrusts, Thrusts, Thrusts], list[float]]:
        """One RK4 step of (R1), ``rate = 1/tau_motor`` [1/s], targets ``Ft`` held.

        Returns the motor thrusts at the four RK4 stages (what eq. (1) sees in
        :meth:`rk4_stages`) and at the end of the step, the latter clipped to
        ``[0, F_max]`` when the limits are on (a no-op but for rounding).
        """
        h2 = 0.5 * h
        k1 = [rate * (ft - f) for ft, f in zip(Ft, Fm)]
        Fb = [f + h2 * k for f, k in zip(Fm, k1)]
        k2 = [rate * (ft - f) for ft, f in zip(Ft, Fb)]
        Fc = [f + h2 * k for f, k in zip(Fm, k2)]
        k3 = [rate * (ft - f) for ft, f in zip(Ft, Fc)]
        Fd = [f + h * k for f, k in zip(Fm, k3)]
        k4 = [rate * (ft - f) for ft, f in zip(Ft, Fd)]
        h6 = h / 6.0
        Fn = [
            f + h6 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
            for f, c1, c2, c3, c4 in zip(Fm, k1, k2, k3, k4)
        ]
        if self.limit:
            fm = self.F_max
            Fn = [min(max(f, 0.0), fm) for f in Fn]
        return (Fm, Fb, Fc, Fd), Fn

    def rk4_stages(
        self, s: Sequence[float], stages: Sequence[Thrusts], inp: Sequence[float], h: float
    ) -> list[float]:
        """The body block of one RK4 step of eq. (1) with (R1): stage ``i`` sees the motor
        thrusts ``stages[i]`` from :meth:`motor_rk4`."""
        f = self.deriv_thrust
        h2 = 0.5 * h
        k1 = f(s, stages[0], inp)
        k2 = f([a + h2 * b for a, b in zip(s, k1)], stages[1], inp)
        k3 = f([a + h2 * b for a, b in zip(s, k2)], stages[2], inp)
        k4 = f([a + h * b for a, b in zip(s, k3)], stages[3], inp)
        h6 = h / 6.0
        return [
            a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)
        ]


def state_derivative(t: float, x: Sequence[float], u: Sequence[float], p: Airframe) -> list[float]:
    """Eq. (1): ``dx/dt`` at time ``t`` [s] (time-invariant) for state ``x``, inputs ``u``."""
    return Dynamics(p).deriv(x, u)


def substeps(h: float, max_substep: float) -> int:
    """Number of equal RK4 sub-steps so that none is longer than ``max_substep``."""
    if not (h > 0.0 and max_substep > 0.0):
        raise ValueError(f"step sizes must be positive (h={h}, max_substep={max_substep})")
    return max(1, math.ceil(h / max_substep - 1e-9))


def hermite(y0: float, m0: float, y1: float, m1: float, th: float) -> tuple[float, float]:
    """Cubic Hermite interpolant on ``[0, 1]`` and its slope at ``th``.

    ``y0, y1`` are the end values, ``m0, m1`` the end slopes per unit ``th`` (the time
    derivative times the sub-step length). Returns ``(y(th), dy/dth)``.
    """
    t2 = th * th
    t3 = t2 * th
    y = (
        (2.0 * t3 - 3.0 * t2 + 1.0) * y0
        + (t3 - 2.0 * t2 + th) * m0
        + (3.0 * t2 - 2.0 * t3) * y1
        + (t3 - t2) * m1
    )
    dy = (
        (6.0 * t2 - 6.0 * th) * (y0 - y1)
        + (3.0 * t2 - 4.0 * th + 1.0) * m0
        + (3.0 * t2 - 2.0 * th) * m1
    )
    return y, dy


def crossing(z0: float, m0: float, z1: float, m1: float) -> float:
    """Fraction ``th`` in ``[0, 1]`` where the Hermite interpolant of ``z`` is 0, eq. (R2).

    Needs ``z0 >= 0 > z1`` (a bracketed sign change); bisection to full double precision.
    """
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if hermite(z0, m0, z1, m1, mid)[0] >= 0.0:
            lo = mid
        else:
            hi = mid
    return lo


class QuadrotorModel(Component):
    """The plant as a pure component: outputs its state, integrates eq. (1) by RK4, with
    optional motor lag (R1) and ground contact (R2)-(R3)."""

    INPUTS = PLANT_INPUTS
    OUTPUTS = PLANT_OUTPUTS
    UNITS = PLANT_UNITS
    # no direct feedthrough: every output is an integrated or held state
    DEPENDS: ClassVar[dict[str, tuple[str, ...]]] = {}
    DESCRIPTIONS = {
        "x": "position x (earth frame)",
        "y": "position y",
        "z": "altitude z (up)",
        "vx": "velocity dx/dt",
        "vy": "velocity dy/dt",
        "vz": "velocity dz/dt",
        "phi": "roll angle",
        "theta": "pitch angle",
        "psi": "yaw angle",
        "p": "roll rate dphi/dt",
        "q": "pitch rate dtheta/dt",
        "r": "yaw rate dpsi/dt",
        **{
            a: f"thrust of rotor {i} acting on the body (after limits and motor lag)"
            for i, a in enumerate(APPLIED_THRUSTS, start=1)
        },
        "on_ground": "1 while resting on the ground z = 0, else 0",
        "touchdowns": "number of touchdowns so far (a start on the ground is none)",
        "touchdown_time": "time of the last touchdown (0 before any)",
        "touchdown_speed": "|vz| at the last touchdown (0 before any)",
        "touchdown_tilt": "max(|phi|, |theta|) at the last touchdown (0 before any)",
        "F1": "effective thrust of rotor 1",
        "F2": "effective thrust of rotor 2",
        "F3": "effective thrust of rotor 3",
        "F4": "effective thrust of rotor 4",
        "d_x": "force disturbance along x",
        "d_y": "force disturbance along y",
        "d_z": "force disturbance along z",
        "d_phi": "torque disturbance about x",
        "d_theta": "torque disturbance about y",
        "d_psi": "torque disturbance about z",
        "mass": "current total mass",
    }
    Params = PlantParams

    def __init__(self, params: PlantParams | None = None, t0: float = 0.0):
        super().__init__(params, t0)
        p = self.p
        self.dyn = Dynamics(p)
        self.state = [float(v) for v in p.x0]
        tau = float(p.tau_motor)
        if not tau >= 0.0:
            raise ValueError(f"tau_motor must be >= 0 s, got {p.tau_motor!r}")
        if not (p.max_substep > 0.0 and math.isfinite(p.max_substep)):
            raise ValueError(f"max_substep must be finite and > 0 s, got {p.max_substep!r}")
        self.lag = tau > 0.0
        self.ground = bool(p.ground)
        self.plain = not (self.lag or self.ground)  # the paper's path
        self.max_substep = min(p.max_substep, tau) if self.lag else p.max_substep
        self.rate = 1.0 / tau if self.lag else 0.0
        self.motor = [float(f) for f in p.F0] if self.lag else [0.0] * 4
        if self.lag and p.limit_thrust and not all(0.0 <= f <= p.F_max for f in self.motor):
            raise ValueError(
                f"initial motor thrusts F0 = {p.F0} outside [0, F_max = {p.F_max}]"
                " N with limit_thrust on"
            )
        self.applied: Thrusts = tuple(self.motor)
        self.resting = False
        self.touchdowns = 0
        self.last_touchdown = (0.0, 0.0, 0.0)  # time [s], speed [m/s], tilt [rad]
        self.ground_out: tuple[float, ...] = _NO_GROUND
        if self.ground and self.state[2] <= 0.0:
            self.state = self._rest(self.state)
            self.resting = True
            self._update_ground_out()

    @classmethod
    def default_inputs(cls, params) -> list[float]:
        """Defaults when unconnected: zero thrust and disturbances, the nominal mass."""
        return [0.0] * 10 + [params.m]

    def evaluate(self, t: float, u: Sequence[float]) -> list[float]:
        return [*self.state, *self.applied, *self.ground_out]

    def advance(self, t: float, h: float, u: Sequence[float]) -> None:
        if not u[10] > 0.0:
            raise ValueError(f"input 'mass' must be positive, got {u[10]!r} at t={t:.6g} s")
        n = substeps(h, self.max_substep)
        dt = h / n
        if not self.plain:
            self._advance_realistic(t, dt, n, u)
            return
        s = self.state
        for _ in range(n):
            s = self.dyn.rk4(s, u, dt)
        self.state = s
        self.applied = self.dyn.thrusts(u)

    # -- realistic track ------------------------------------------------------------------
    def _advance_realistic(self, t: float, dt: float, n: int, u: Sequence[float]) -> None:
        """``n`` sub-steps of ``dt`` [s] with motor lag (R1) and/or ground contact (R2, R3)."""
        dyn = self.dyn
        target = dyn.thrusts(u)
        s = self.state
        Fm: Thrusts = self.motor
        stages: Sequence[Thrusts] = (target,) * 4
        Fn: Thrusts = target
        for i in range(n):
            if self.lag:
                stages, Fn = dyn.motor_rk4(Fm, target, dt, self.rate)
            if not (self.resting and dyn.deriv_thrust(s, stages[0], u)[5] <= 0.0):  # (R3)
                self.resting = False
                s_new = dyn.rk4_stages(s, stages, u, dt) if self.lag else dyn.rk4(s, u, dt)
                if self.ground and s_new[2] < 0.0:
                    s_new = self._touch_down(s, s_new, t + i * dt, dt)
                s = s_new
            Fm = Fn
        self.state = s
        if self.lag:
            self.motor = list(Fm)
        self.applied = tuple(Fm) if self.lag else target
        if self.ground:
            self._update_ground_out()

    @staticmethod
    def _rest(s: Sequence[float]) -> list[float]:
        """The resting state over ``s``: on ``z = 0``, velocities and rates 0, x, y and the
        attitude kept."""
        rest = list(s)
        for j in _AT_REST_ZERO:
            rest[j] = 0.0
        return rest

    def _touch_down(
        self, s0: Sequence[float], s1: Sequence[float], t: float, dt: float
    ) -> list[float]:
        """Touchdown inside the sub-step ``[t, t + dt]`` from ``s0`` (``z >= 0``) to ``s1``
        (``z < 0``): record the crossing (R2) and return the resting state there."""
        th = crossing(s0[2], s0[5] * dt, s1[2], s1[5] * dt)
        at = list(s1)
        for i, j in _PAIRS:
            at[i] = hermite(s0[i], s0[j] * dt, s1[i], s1[j] * dt, th)[0]
        speed = abs(hermite(s0[2], s0[5] * dt, s1[2], s1[5] * dt, th)[1] / dt)
        self.touchdowns += 1
        self.last_touchdown = (t + th * dt, speed, max(abs(at[6]), abs(at[7])))
        self.resting = True
        return self._rest(at)

    def _update_ground_out(self) -> None:
        self.ground_out = (
            1.0 if self.resting else 0.0,
            float(self.touchdowns),
            *self.last_touchdown,
        )
