"""QANFTC: the adaptive RBF-NN fault-tolerant controller of the paper, section IV.

The law, per channel ``j`` in the paper's order ``(z, phi, theta, psi, x, y)``:

* tracking error ``e_j`` (eq. 13) and filtered error ``s_j = de_j + c_j e_j`` (eq. 14);
* control (eq. 15): ``u_a = G(X) [-F_hat - eta_hat T(s) - K E(s)]`` with
  ``G = diag(1/g_z, 1, 1, 1, 1/u_a1, 1/u_a1)``, ``g_z = cos(phi) cos(theta)``,
  ``T(s) = (e^{4s} - 1)/(e^{4s} + 1) = tanh(2 s)`` and ``E(s) = s/(e^{4s} + 1)``;
* RBF network (eq. 17, 18), one per channel: ``F_hat_j = W_j . h_j(x_ej)``,
  ``x_ej = [e_j, de_j]``, ``h_ji = exp(-|x_ej - lambda_i|^2 / (2 beta_i^2))``;
* update laws (eq. 16, 19), integrated from zero as controller states:
  ``dW_j/dt = h_j s_j / gamma_j``, ``d(eta1_j)/dt = |s_j| / gamma_eta_j``,
  ``d(eps_j)/dt = s_j / gamma_eps_j``; ``eta_j = eta1_j + eta2_j``, ``eta2_j = rho_j |eps_j|``.

The outputs of the bracket are in the units of ``M`` times an acceleration (eq. 21,
``M = diag(m, 1/b1, 1/b2, 1/b3, m, m)``): ``u1`` [N] (total thrust), ``u2 = F1 - F3`` and
``u3 = F4 - F2`` [N] (thrust differences, see ``components.common.airframe``), ``u4`` [N m],
and the x/y brackets are forces [N] which ``1/u_a1`` turns into the unit-thrust direction
``(u_x, u_y)`` of eq. (11). That direction is turned into the roll and pitch references by
``tilt_from_virtual``; their rates come from a ``FilteredDerivative``. Rotor thrusts follow
from eq. (3) inverted (``allocate``).

**Saturation** (parameter ``F_max``, default inf = off, the paper's law bit for bit). With a
finite ``F_max`` the thrusts come from the saturation-aware allocation of ``allocation.py``
(every rotor in ``[0, F_max]``, collective floor ``u1_min_frac m g``), the divisor ``u_a1`` of
the x/y rows is the collective the rotors can deliver (``SaturatingAllocator.collective``),
and the update laws (16), (19) have an anti-windup: *directional freezing*, the conditional
integration of PID anti-windup (K. J. Astrom and T. Hagglund, *Advanced PID Control*, ISA,
2006, ch. 3) applied to the adaptive integrators. The updates of ``W_j`` and ``eta1_j`` move
the bracket of channel ``j`` towards ``-sign(s_j)`` (``dF_hat = |h|^2 s/gamma dt``; ``eta1``
only grows and scales ``-eta T(s)``), and so does ``eps_j`` while ``|eps_j|`` grows. So the
three updates of channel ``j`` are skipped for a step in which the channel is clipped and its
excess (demand - achieved) has the sign of ``-s_j``, i.e. adaptation would drive it deeper
into saturation; they run when the excess has the sign of ``s_j`` (the estimates may unwind).
Clipped means: z by the collective (``u1``), phi, theta, psi by ``u2, u3, u4`` of the
allocation, x and y by the tilt limit (excess ``u_x``, ``u_y`` beyond ``sin(max_tilt)``).
Nothing clipped: exactly the law above.

Two configurations (parameter ``configuration``):

* ``"paper"``: the most literal defensible reading (Table 2 gains, one-sided ``E(s)``,
  ``T(s) = tanh(2 s)``, no additions);
* ``"robust"`` (default): the paper's law plus four departures, each one parameter:
  ``c_xy`` (outer-loop gain ``c_x = c_y``, time-scale separation, default 1 1/s),
  ``kappa`` (a boundary layer scaled to the switching gain,
  ``T_j(s) = tanh(s / Phi_j)``, ``Phi_j = max(1/2, eta_j bhat_j / (kappa c_j))``,
  default 4) and ``u1_floor_frac`` (in ``G = 1/u_a1`` of the x, y rows, ``u_a1`` is not
  taken below ``u1_floor_frac * m g``, default 1: the tilt is computed with at least the
  nominal hover thrust) and ``fault_trim`` (a fault-accommodating reference governor,
  default 0.5: in quasi-steady flight the roll/pitch trim ``max(|u2|, |u3|) / (m g / 4)``
  is low-passed, and once it exceeds ``fault_trim``, the signature of a rotor that lost
  about a third of its effectiveness, the reference prefilter is switched on at
  ``FAULT_OMEGA`` for the rest of the flight, so later set-point steps are flown gently
  and the cross-coupling through the weak rotor stays small). A fifth departure,
  ``prefilter_omega`` (a critically damped second-order reference prefilter), is
  available but off in both configurations.

A departure parameter whose value is NaN means "as the configuration says"; any other value
overrides the configuration (``0`` switches that departure off). See ``docs/qanftc.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from ..common.airframe import Airframe, allocate
from ..common.component import param
from .allocation import CLIP_U1, CLIP_U2, CLIP_U3, CLIP_U4
from .contract import (
    ALLOC_DIAG_DESCRIPTIONS,
    ALLOC_DIAG_UNITS,
    ALLOC_DIAGNOSTICS,
    ControllerComponent,
    FilteredDerivative,
    f_max_param,
    make_allocator,
    tilt_from_virtual,
    u1_min_frac_param,
)

CHANNELS = ("z", "phi", "theta", "psi", "x", "y")
"""Channel order of the paper's vectors ``s``, ``u_a`` and Table 2 (eq. 14, 15)."""
Z, PHI, THETA, PSI, X, Y = range(6)
NEURONS = ("1", "2", "3", "4", "5")
CONFIGURATIONS = ("robust", "paper")
_NAN = float("nan")
_AF = Airframe()

# The value each departure takes in each configuration (NaN in the parameter: use these).
# The value that switches a departure off (the paper's law) is the "paper" entry.
DEPARTURE_DEFAULTS = {
    "robust": {
        "c_xy": 1.0,
        "kappa": 4.0,
        "u1_floor_frac": 1.0,
        "prefilter_omega": 0.0,
        "fault_trim": 0.5,
    },
    "paper": {
        "c_xy": 0.0,
        "kappa": 0.0,
        "u1_floor_frac": 0.0,
        "prefilter_omega": 0.0,
        "fault_trim": 0.0,
    },
}
DEPARTURES = tuple(DEPARTURE_DEFAULTS["robust"])
U1_GUARD = 1e-3
"""Smallest divisor [N] in ``G = 1/u_a1`` (both configurations): only the direction of
``(u_x, u_y)`` matters once the tilt limit is active, so this is a pure division guard."""
# Fault-accommodating reference governor (departure ``fault_trim``, docs/qanftc.md):
FAULT_OMEGA = 1.5
"""[rad/s] prefilter frequency the governor switches on (the measured prefilter value)."""
FAULT_TAU = 0.5
"""[s] time constant of the low-pass of the roll/pitch trim."""
FAULT_TAU_STEP = 0.1
"""[s] time constant of the fast low-pass of the same trim that a set-point step consults:
above ``fault_trim``, the step is taken through the prefilter (the governor latches)."""
FAULT_GATE = (0.05, 0.02, 0.05)
"""Quasi-steady gate: |position error| [m], |tilt error| [rad], |p|, |q| [rad/s] below these."""
PHI_MIN = 0.5
"""Smallest boundary-layer width [channel s units]: ``tanh(s/0.5)`` is the paper's T(s)."""

CHANNEL_S_UNITS = ("m/s", "rad/s", "rad/s", "rad/s", "m/s", "m/s")
CHANNEL_U_UNITS = ("N", "N", "N", "N.m", "N", "N")


@dataclass(frozen=True)
class QANFTCParams:
    """QANFTC parameters: Table 2 gains per channel, RBF shape, nominal Table 1 values.

    Per-channel tuples are ordered ``(z, phi, theta, psi, x, y)`` and become the scalar FMU
    parameters ``c_z, c_phi, ...``. The centres are called ``lam`` because ``lambda`` is a
    Python keyword (FMU names ``lam_1 .. lam_5``).
    """

    configuration: str = param(
        "robust", "", "'robust' (paper law + departures) or 'paper' (literal)"
    )
    K: tuple = param((5.0,) * 6, "", "gain K_j of the E(s) term, eq. (15), Table 2", names=CHANNELS)
    c: tuple = param(
        (5.0,) * 6, "1/s", "filtered-error gain c_j, eq. (14), Table 2", names=CHANNELS
    )
    rho: tuple = param(
        (2.5,) * 6, "", "eta2 = rho |eps_hat|, eq. (16), Table 2 (rho > 1)", names=CHANNELS
    )
    gamma: tuple = param(
        (0.35,) * 6,
        "",
        "Gamma of the RBF weight law dW/dt = h s / gamma, eq. (19), Table 2",
        names=CHANNELS,
    )
    gamma_eta: tuple = param(
        (0.035,) * 6,
        "",
        "Gamma_eta of d(eta1)/dt = |s| / gamma_eta, eq. (16), Table 2",
        names=CHANNELS,
    )
    gamma_eps: tuple = param(
        (0.035,) * 6,
        "",
        "Gamma_eps of d(eps)/dt = s / gamma_eps, eq. (16), Table 2",
        names=CHANNELS,
    )
    lam: tuple = param(
        (0.1,) * 5,
        "",
        "RBF centre lambda_i (both inputs [e, de]), eq. (18), Table 2",
        names=NEURONS,
    )
    beta: tuple = param((0.5,) * 5, "", "RBF width beta_i, eq. (18), Table 2", names=NEURONS)
    # Nominal airframe (Table 1): the law itself is model-free; these enter only the
    # allocation (b, k), the robust boundary layer's input gains (m, l, Ix, Iy, Iz, C) and
    # the robust thrust floor (m, g).
    m: float = param(
        _AF.m, "kg", "nominal mass (Table 1; the controller never sees the payload drop)"
    )
    l: float = param(_AF.l, "m", "nominal arm length (Table 1)")
    Ix: float = param(_AF.Ix, "kg.m2", "nominal inertia about e_x (Table 1)")
    Iy: float = param(_AF.Iy, "kg.m2", "nominal inertia about e_y (Table 1)")
    Iz: float = param(_AF.Iz, "kg.m2", "nominal inertia about e_z (Table 1)")
    C: float = param(_AF.C, "1", "nominal yaw torque coefficient (Table 1)")
    g: float = param(_AF.g, "m/s2", "gravity (Table 1; scales the robust thrust floor only)")
    b: float = param(_AF.b, "N.s2", "nominal thrust coefficient, allocation eq. (3)")
    k: float = param(_AF.k, "N.m.s2", "nominal drag-torque coefficient, allocation eq. (3)")
    # Needed by any implementation (the paper gives no value): same in both configurations.
    max_tilt: float = param(
        math.radians(30.0),
        "rad",
        "direction-preserving tilt limit on (u_x, u_y) (not in the paper)",
    )
    tau_d: float = param(
        0.02,
        "s",
        "time constant of the filtered derivative of phi_ref, "
        "theta_ref (not in the paper; 0.05 s costs the x/y loop its phase "
        "margin after the payload drop)",
    )
    gz_floor: float = param(
        0.1, "", "lower bound of g_z = cos(phi)cos(theta) in G (not in the paper)"
    )
    tau_tilt: float = param(
        0.0,
        "s",
        "time constant of a first-order low-pass on phi_ref, theta_ref ahead of the "
        "attitude loop and of their filtered derivative (not in the paper; 0: off)",
    )
    tilt_rate_max: float = param(
        0.0,
        "rad/s",
        "slew-rate limit on phi_ref, theta_ref from eq. (11), ahead of the tilt low-pass "
        "and the filtered derivative (not in the paper; 0: off)",
    )
    # Departures (NaN: as the configuration says; 0: off, i.e. the paper's law).
    c_xy: float = param(
        _NAN,
        "1/s",
        "departure: outer-loop gain replacing c_x and c_y "
        "(NaN: robust 1, paper c_x/c_y; 0: use c_x, c_y)",
    )
    kappa: float = param(
        _NAN,
        "",
        "departure: boundary layer Phi_j = max(0.5, eta_j "
        "bhat_j/(kappa c_j)) (NaN: robust 4, paper off; 0: off)",
    )
    u1_floor_frac: float = param(
        _NAN,
        "",
        "departure: lower bound of u_a1 in G = 1/u_a1 "
        "(x, y rows) as a fraction of the nominal weight m g "
        "(NaN: robust 1, paper 0)",
    )
    prefilter_omega: float = param(
        _NAN,
        "rad/s",
        "departure: natural frequency of a critically "
        "damped reference prefilter (NaN: off in both; 0: off)",
    )
    fault_trim: float = param(
        _NAN,
        "",
        "departure: fault-accommodating reference governor, latch threshold on the "
        "quasi-steady roll/pitch trim max(|u2|, |u3|) / (m g / 4); on latch the reference "
        "prefilter (1.5 rad/s) is switched on (NaN: robust 0.5, paper off; 0: off)",
    )
    # Realistic track (off by default, both configurations): rotor limits and anti-windup.
    F_max: float = f_max_param()
    u1_min_frac: float = u1_min_frac_param()

    def __post_init__(self):
        if self.configuration not in CONFIGURATIONS:
            raise ValueError(
                f"QANFTC parameter 'configuration': {self.configuration!r} is not one "
                f"of {CONFIGURATIONS}"
            )
        for name in ("K", "c", "rho", "gamma", "gamma_eta", "gamma_eps"):
            v = getattr(self, name)
            if len(v) != 6:
                raise ValueError(f"QANFTC parameter {name!r} needs 6 values {CHANNELS}, got {v!r}")
        for name in ("c", "gamma", "gamma_eta", "gamma_eps"):
            for ch, v in zip(CHANNELS, getattr(self, name)):
                if not v > 0.0:
                    raise ValueError(f"QANFTC parameter '{name}_{ch}' must be > 0, got {v!r}")
        if len(self.lam) != len(self.beta) or not all(b > 0.0 for b in self.beta):
            raise ValueError("QANFTC parameters 'lam' and 'beta' need equal lengths and beta_i > 0")
        if not (self.tau_tilt >= 0.0 and math.isfinite(self.tau_tilt)):
            raise ValueError(f"QANFTC parameter 'tau_tilt' must be >= 0, got {self.tau_tilt!r}")
        if not (self.tilt_rate_max >= 0.0 and math.isfinite(self.tilt_rate_max)):
            raise ValueError(
                f"QANFTC parameter 'tilt_rate_max' must be >= 0, got {self.tilt_rate_max!r}"
            )
        for name in DEPARTURES:
            v = getattr(self, name)
            if not (math.isnan(v) or v >= 0.0):
                raise ValueError(f"QANFTC parameter {name!r} must be NaN or >= 0, got {v!r}")

    def departure(self, name: str) -> float:
        """The value in force of departure ``name`` (NaN resolved by the configuration)."""
        v = getattr(self, name)
        return DEPARTURE_DEFAULTS[self.configuration][name] if math.isnan(v) else float(v)

    def effective_c(self) -> tuple:
        """Filtered-error gains in force, ``c`` with ``c_x = c_y = c_xy`` if that is on [1/s]."""
        cxy = self.departure("c_xy")
        if cxy > 0.0:
            return tuple(self.c[:4]) + (cxy, cxy)
        return tuple(self.c)

    def input_gains(self) -> tuple:
        """Nominal input gains ``bhat_j`` of the bracket of eq. (15), from eq. (21) ``M^-1``.

        ``(1/m, l/Ix, l/Iy, C/Iz, 1/m, 1/m)``, units 1/kg or 1/(kg m) as the channel needs.
        """
        return (
            1.0 / self.m,
            self.l / self.Ix,
            self.l / self.Iy,
            self.C / self.Iz,
            1.0 / self.m,
            1.0 / self.m,
        )


def T_switch(s: float) -> float:
    """Smooth switching function of eq. (15): ``T(s) = (e^{4s} - 1)/(e^{4s} + 1)``.

    Evaluated as ``tanh(2 s)`` (identical, and free of overflow). Dimensionless.
    """
    return math.tanh(2.0 * s)


def E_oneside(s: float) -> float:
    """One-sided gain function of eq. (15): ``E(s) = s / (e^{4s} + 1)`` [units of s].

    ``E(s) -> s`` for ``s -> -inf``, ``E(0) = 0`` with slope 1/2, ``E(s) -> 0`` for
    ``s -> +inf``. Written with ``e^{-4s}`` for ``s > 0`` so that it cannot overflow.
    """
    if s > 0.0:
        a = math.exp(-4.0 * s)
        return s * a / (1.0 + a)
    return s / (math.exp(4.0 * s) + 1.0)


def rbf_activations(e: float, de: float, lam: Sequence[float], beta: Sequence[float]) -> list:
    """Gaussian activations of eq. (18) for the input ``x_e = [e, de]`` (eq. 17).

    Each centre ``lambda_i`` is a scalar of Table 2 and is read as the point
    ``[lambda_i, lambda_i]`` of the 2-D input space; ``beta_i`` is the width.

    Returns
    -------
    list of float, shape (m,)
        ``h_i = exp(-((e - lambda_i)^2 + (de - lambda_i)^2) / (2 beta_i^2))``.
    """
    # products, not ** 2: a diverging state gives inf -> h = 0 instead of OverflowError
    return [
        math.exp(-((e - li) * (e - li) + (de - li) * (de - li)) / (2.0 * bi * bi))
        for li, bi in zip(lam, beta)
    ]


def boundary_width(eta: float, bhat: float, kappa: float, c: float) -> float:
    """Boundary-layer width of the robust ``T_j(s) = tanh(s / Phi_j)`` (departure ``kappa``).

    ``Phi_j = max(1/2, eta_j bhat_j / (kappa c_j))`` (Slotine and Li 1991, sec. 7.2, the
    ``Phi = k / lambda`` balance): the linear gain ``eta bhat / Phi`` of the switching term
    is capped at ``kappa c_j``; with ``kappa = 0`` this returns 1/2, the paper's ``tanh(2 s)``.
    """
    if kappa > 0.0:
        w = eta * bhat / (kappa * c)
        return w if w > PHI_MIN else PHI_MIN
    return PHI_MIN


def critically_damped_step(r: float, y: float, v: float, omega: float, h: float) -> tuple:
    """Exact step of the prefilter ``y'' = omega^2 (r - y) - 2 omega y'`` with ``r`` held.

    Returns the position and rate ``(y, v)`` after ``h`` [s]: with ``e = y - r``,
    ``e(t) = (e0 + (v0 + omega e0) t) exp(-omega t)`` and
    ``v(t) = (v0 - omega (v0 + omega e0) t) exp(-omega t)``.
    """
    e0 = y - r
    bb = v + omega * e0
    a = math.exp(-omega * h)
    return r + (e0 + bb * h) * a, (v - omega * bb * h) * a


class QANFTC(ControllerComponent):
    """The QANFTC law of eq. (13)-(19) as a pure component (see the module docstring).

    States: per channel the RBF weights ``W_j`` (5), ``eta1_j`` and ``eps_j`` (eq. 16, 19),
    all zero at ``t0``; the filtered-derivative states of ``phi_ref`` and ``theta_ref``; the
    optional reference prefilter. The filters start at their first input (zero initial rate),
    taken at the first ``advance``.
    """

    Params = QANFTCParams
    # Realistic track (15 N rotors, 0.03 s motor lag, sensor noise) on Table 1's heavy
    # airframe: roll/pitch authority ~2.6 rad/s^2. With the robust boundary layer
    # (kappa = 4) each channel settles to a PI on s: s-pole kappa c_j, e-pole c_j, and the
    # RBF term an integral of s with gain ki_j = |h|^2 bhat_j / gamma_j (|h|^2 ~ 5).
    REALISTIC: ClassVar[dict[str, object]] = {
        # attitude: s-pole 4 * 1.875 = 7.5 rad/s, a factor 4.4 inside the 33 rad/s motor
        # lag; a 0.1 rad error asks 1.875 * 7.5 * 0.1 = 1.4 rad/s^2 < 2.6. Chosen over
        # sensor-noise draws at 10 ms (paper-feasible; the track's seed and seeds 1-19 with
        # a slow attitude integral): none of 20 crashed; c = 2 lost 1 of 10 after the
        # payload drop, 1.75 2 of 10 after 60 s; c = 2.5 (gamma 0.35) crashed every draw
        "c_phi": 1.875,
        "c_theta": 1.875,
        # attitude RBF integral ki = |h|^2 bhat / gamma = 5 * 0.17 / 3 = 0.29 1/s, a factor
        # 26 below the s-pole: the attitude trims (rotor faults, torque disturbances) change
        # slowly, and the position integral holds what is left. Table 2's 0.35 (2.5 1/s) fed
        # the sensor noise into the attitude loop: at 10 ms the rotors of the light airframe
        # swung to 0 after the payload drop and 5 of 10 noise draws crashed (gamma 20: the
        # rotor-loss trim leaves 0.107 m at 1 ms)
        "gamma_phi": 3.0,
        "gamma_theta": 3.0,
        # yaw, last in the allocation's priority: s-pole 4 rad/s, ki = 5 * 0.45 / 0.6 = 3.8
        # <= (4 rad/s)^2 / 4, a critically damped integral
        "c_psi": 1.0,
        "gamma_psi": 0.6,
        # altitude: s-pole 8 rad/s against -0.6 g .. +2.2 g of collective; the integral
        # (ki = 5 * 0.53 / 0.5 = 5.3 < 8^2 / 4, overdamped) learns the 18 N hover thrust
        # within seconds (the law has no gravity term)
        "c_z": 2.0,
        "gamma_z": 0.5,
        # position: s-pole 4 * 0.5 = 2 rad/s, a factor 4 below the attitude s-pole
        # (time-scale separation; c_xy = 0.6 diverged, 0.4 left 0.3 m end-of-segment errors)
        "c_xy": 0.5,
        # ki = 5 * 0.53 / 1.4 = 1.9 against (2 rad/s)^2 / 4 = 1: damping 0.73, so the 1 N
        # disturbances are integrated out within a segment (gamma 3: 0.15 m left; 1.5 left
        # the 20 s move 0.11-0.14 m off at 25 s; 1.3-1.35 climbed away after the payload
        # drop at 10 ms)
        "gamma_x": 1.4,
        "gamma_y": 1.4,
        # the one-sided E(s) term adds K bhat for s < 0 only: 1 * 0.53 = 0.5 1/s, kept well
        # below the 2 rad/s s-pole (Table 2's K = 5 would give 2.7 1/s, an asymmetric gain)
        "K_x": 1.0,
        "K_y": 1.0,
        # RBF widths: the network must see the operating errors (metres during moves); with
        # beta = 0.5 it was blind beyond |e_z| ~ 1 m and the hover thrust was never learned
        # (z held 1.5 m low); beta = 2 keeps h > 0.5 up to |e| ~ 2 m
        **{f"beta_{i}": 2.0 for i in range(1, 6)},
        # tilt-reference slew limit 1 rad/s: a reversal of the 0.1 rad a 1 m/s^2 move needs
        # takes 0.2 s, and the rate it asks (through tau_d) stays inside what 2.6 rad/s^2
        # of roll/pitch authority can stop within the move (0.19 rad from 1 rad/s); without
        # it the tilt steps of the reversals kicked u2, u3 into the allocation's airmode.
        # Measured (paper-feasible, 10 ms): 0.8 rad/s slows the 50 s recovery to 6.7 s,
        # 1.2 rad/s leaves the 20 s move out of the band at 25 s
        "tilt_rate_max": 1.0,
        # tilt-reference low-pass at 20 rad/s (10x the position s-pole): the 0.05 m/s GNSS
        # velocity noise makes a ~0.01 rad white tilt reference; without it u2 chattered
        # +-15 N (0.4 rad/s through the 0.02 s derivative) and c_phi = 2 crashed
        "tau_tilt": 0.05,
        # derivative of the (low-passed) tilt reference: 0.1 s, the same noise argument;
        # a feed-forward only, its lag is taken up by the attitude feedback
        "tau_d": 0.1,
        # reference rate for the law (it gets positions only): a 20 rad/s critically damped
        # prefilter of the already smooth reference, 0.1 s lag; without it a 1 m/s descent
        # lags by 1 / c_z and the 50 s event cannot be recovered within 5 s
        "prefilter_omega": 20.0,
    }
    DIAGNOSTICS = (
        tuple(f"s_{c}" for c in CHANNELS)
        + tuple(f"eta1_{c}" for c in CHANNELS)
        + tuple(f"eps_{c}" for c in CHANNELS)
        + tuple(f"eta_{c}" for c in CHANNELS)
        + tuple(f"W_norm_{c}" for c in CHANNELS)
        + tuple(f"Fhat_{c}" for c in CHANNELS)
        + tuple(f"Phi_{c}" for c in CHANNELS)
        + ("u_x", "u_y", "x_ref_f", "y_ref_f", "z_ref_f", "psi_ref_f", "trim_lp", "fault_latched")
        + ALLOC_DIAGNOSTICS
    )
    DIAG_UNITS = dict(
        [(f"s_{c}", u) for c, u in zip(CHANNELS, CHANNEL_S_UNITS)]
        + [
            (f"{n}_{c}", u)
            for n in ("eta1", "eps", "eta", "Fhat")
            for c, u in zip(CHANNELS, CHANNEL_U_UNITS)
        ]
        + [(f"W_norm_{c}", u) for c, u in zip(CHANNELS, CHANNEL_U_UNITS)]
        + [(f"Phi_{c}", u) for c, u in zip(CHANNELS, CHANNEL_S_UNITS)]
        + [
            ("u_x", ""),
            ("u_y", ""),
            ("x_ref_f", "m"),
            ("y_ref_f", "m"),
            ("z_ref_f", "m"),
            ("psi_ref_f", "rad"),
            ("trim_lp", ""),
            ("fault_latched", ""),
        ],
        **ALLOC_DIAG_UNITS,
    )
    DIAG_DESCRIPTIONS = dict(
        [(f"diag.s_{c}", f"filtered error s_{c}, eq. (14)") for c in CHANNELS]
        + [(f"diag.eta1_{c}", f"adaptive eta1_{c}, eq. (16)") for c in CHANNELS]
        + [(f"diag.eps_{c}", f"NN-error estimate eps_{c}, eq. (16)") for c in CHANNELS]
        + [(f"diag.eta_{c}", f"switching gain eta1 + rho|eps| ({c}), eq. (16)") for c in CHANNELS]
        + [
            (f"diag.W_norm_{c}", f"Euclidean norm of the RBF weights ({c}), eq. (19)")
            for c in CHANNELS
        ]
        + [(f"diag.Fhat_{c}", f"RBF output F_hat_{c}, eq. (17)") for c in CHANNELS]
        + [(f"diag.Phi_{c}", f"boundary-layer width of T_{c} (0.5: paper)") for c in CHANNELS]
        + [
            ("diag.u_x", "virtual control u_x (unit-thrust direction), eq. (11), (15)"),
            ("diag.u_y", "virtual control u_y, eq. (11), (15)"),
            ("diag.x_ref_f", "x reference after the optional prefilter"),
            ("diag.y_ref_f", "y reference after the optional prefilter"),
            ("diag.z_ref_f", "z reference after the optional prefilter"),
            ("diag.psi_ref_f", "psi reference after the optional prefilter"),
            ("diag.trim_lp", "low-passed quasi-steady roll/pitch trim of the fault governor"),
            ("diag.fault_latched", "1 once the fault governor latched the prefilter"),
        ],
        **ALLOC_DIAG_DESCRIPTIONS,
    )

    def __init__(self, params: QANFTCParams | None = None, t0: float = 0.0):
        super().__init__(params, t0)
        p = self.p
        self.K = tuple(float(v) for v in p.K)
        self.c = tuple(float(v) for v in p.effective_c())
        self.rho = tuple(float(v) for v in p.rho)
        self.rate_w = tuple(1.0 / v for v in p.gamma)  # learning rates 1/Gamma (eq. 19)
        self.rate_eta = tuple(1.0 / v for v in p.gamma_eta)  # 1/Gamma_eta (eq. 16)
        self.rate_eps = tuple(1.0 / v for v in p.gamma_eps)  # 1/Gamma_eps (eq. 16)
        self.lam = tuple(float(v) for v in p.lam)
        self.beta = tuple(float(v) for v in p.beta)
        self.bhat = p.input_gains()
        self.kappa = p.departure("kappa")
        self.omega_f = p.departure("prefilter_omega")
        self.fault_trim = p.departure("fault_trim")
        self.trim_lp = 0.0  # low-passed quasi-steady roll/pitch trim [-]
        self.trim_fast = 0.0  # the same, low-passed with FAULT_TAU_STEP [-]
        self.sp_prev: tuple[float, ...] | None = None  # set-points of the last advance
        self.fault_latched = False
        self._hover4 = p.m * p.g / 4.0
        self.u1_floor = max(U1_GUARD, p.departure("u1_floor_frac") * p.m * p.g)
        self.af = Airframe(m=p.m, l=p.l, Ix=p.Ix, Iy=p.Iy, Iz=p.Iz, C=p.C, g=p.g, b=p.b, k=p.k)
        self.alloc = make_allocator(p.F_max, p.u1_min_frac, self.af)
        self._sin_tilt = math.sin(p.max_tilt)
        n = len(self.lam)
        self.W = [[0.0] * n for _ in CHANNELS]
        self.eta1 = [0.0] * 6
        self.eps = [0.0] * 6
        self.filt_phi = FilteredDerivative(p.tau_d)
        self.filt_theta = FilteredDerivative(p.tau_d)
        self.tau_tilt = float(p.tau_tilt)
        self.lp_tilt = [0.0, 0.0]  # low-passed phi_ref, theta_ref (tau_tilt > 0 only)
        self.tilt_rate_max = float(p.tilt_rate_max)
        self.tilt_prev = None  # slew-limited phi_ref, theta_ref of the last step
        self.h_prev = 0.0  # the last step [s] (tilt_rate_max > 0 only)
        self.pref = [[0.0, 0.0] for _ in range(4)]  # (value, rate) of x, y, z, psi refs
        self.started = False
        self._cache_key = None
        self._cache = None

    # ------------------------------------------------------------------ law
    def _references(self, u: Sequence[float]) -> list:
        """References ``(value, rate)`` of x, y, z, psi: raw set-points (rate 0) or prefiltered.

        Before the first ``advance`` the prefilter state is read as the measured position
        and velocity (it is set to that at the first ``advance``), so ``evaluate`` needs no
        state change.
        """
        if not self.omega_f > 0.0:
            if self._step_latches(u):  # the step starts from the last set-points
                return [(v, 0.0) for v in self.sp_prev or ()]
            return [(u[12], 0.0), (u[13], 0.0), (u[14], 0.0), (u[15], 0.0)]
        if not self.started:
            return [(u[0], u[3]), (u[1], u[4]), (u[2], u[5]), (u[8], u[11])]
        return [(a, b) for a, b in self.pref]

    def _channel(self, j: int, e: float, de: float):
        """Filtered error (eq. 14) and the bracket of eq. (15) for channel ``j``.

        Returns ``(s, bracket, h, Fhat, eta, Phi)``; ``bracket = -Fhat - eta T(s) - K E(s)``
        in the channel's input units (N, N, N, N m, N, N).
        """
        s = de + self.c[j] * e
        h = rbf_activations(e, de, self.lam, self.beta)
        Wj = self.W[j]
        fhat = 0.0
        for wi, hi in zip(Wj, h):
            fhat += wi * hi
        eps = self.eps[j]
        eta = self.eta1[j] + self.rho[j] * (eps if eps >= 0.0 else -eps)
        phi_w = boundary_width(eta, self.bhat[j], self.kappa, self.c[j])
        bracket = -fhat - eta * math.tanh(s / phi_w) - self.K[j] * E_oneside(s)
        return s, bracket, h, fhat, eta, phi_w

    def _compute(self, u: Sequence[float]):
        """Everything the law computes at one sample: outputs and the update-law inputs."""
        key = tuple(u)
        if key == self._cache_key:
            return self._cache
        if len(key) != 16:
            raise ValueError(f"QANFTC expects 16 inputs {self.INPUTS}, got {len(key)}")
        x, y, z, vx, vy, vz, phi, theta, psi, p, q, r = key[:12]
        refs = self._references(key)
        (xr, dxr), (yr, dyr), (zr, dzr), (psr, dpsr) = refs
        pp = self.p
        chans = [None] * 6
        # altitude, eq. (15) first row: u_a1 = bracket / g_z
        chans[Z] = self._channel(Z, z - zr, vz - dzr)
        gz = math.cos(phi) * math.cos(theta)
        u1 = chans[Z][1] / (gz if gz > pp.gz_floor else pp.gz_floor)
        # x, y virtual controls, eq. (15) last rows: u_x = bracket / u_a1
        chans[X] = self._channel(X, x - xr, vx - dxr)
        chans[Y] = self._channel(Y, y - yr, vy - dyr)
        den = u1 if u1 > self.u1_floor else self.u1_floor
        alloc = self.alloc
        if alloc is not None:
            den = alloc.collective(den)
        ux = chans[X][1] / den
        uy = chans[Y][1] / den
        phi_d, theta_d = tilt_from_virtual(ux, uy, psi, pp.max_tilt)
        if self.tilt_rate_max > 0.0 and self.tilt_prev is not None:
            # slew limit: at most tilt_rate_max * h from the last step's tilt reference
            dm = self.tilt_rate_max * self.h_prev
            p0, t0 = self.tilt_prev
            phi_d = min(max(phi_d, p0 - dm), p0 + dm)
            theta_d = min(max(theta_d, t0 - dm), t0 + dm)
        raw_tilt = (phi_d, theta_d)
        if self.tau_tilt > 0.0 and self.started:
            phi_d, theta_d = self.lp_tilt
        if self.started:
            dphi_d = self.filt_phi.rate(phi_d)
            dtheta_d = self.filt_theta.rate(theta_d)
        else:
            dphi_d = dtheta_d = 0.0
        # attitude, eq. (15) rows 2-4 (G = 1)
        chans[PHI] = self._channel(PHI, phi - phi_d, p - dphi_d)
        chans[THETA] = self._channel(THETA, theta - theta_d, q - dtheta_d)
        epsi = math.remainder(psi - psr, math.tau)
        chans[PSI] = self._channel(PSI, epsi, r - dpsr)
        u2, u3, u4 = chans[PHI][1], chans[THETA][1], chans[PSI][1]
        if alloc is None:
            out = list(allocate(u1, u2, u3, u4, self.af)) + [u1, u2, u3, u4]
            clipped, frozen = 0, None
        else:
            r = alloc(u1, u2, u3, u4)
            out, clipped = list(r[:8]), r[8]
            frozen = self._frozen(chans, (u1, u2, u3, u4), r, ux, uy)
        diag = (
            [c[0] for c in chans]
            + list(self.eta1)
            + list(self.eps)
            + [c[4] for c in chans]
            + [math.sqrt(sum(w * w for w in Wj)) for Wj in self.W]
            + [c[3] for c in chans]
            + [c[5] for c in chans]
            + [ux, uy, xr, yr, zr, psr, self.trim_lp, 1.0 if self.fault_latched else 0.0]
            + [float(clipped), u1, u2, u3, u4]
        )
        out += [phi_d, theta_d] + diag
        res = (out, chans, phi_d, theta_d, frozen, raw_tilt)
        self._cache_key, self._cache = key, res
        return res

    def _frozen(self, chans, demand, r, ux, uy) -> tuple:
        """Channels whose updates are skipped this step (directional freezing, module doc).

        ``demand`` is ``(u1, u2, u3, u4)`` of the law, ``r`` the allocation's result
        (achieved ``r[4:8]``, clip bits ``r[8]``). Channel order ``CHANNELS``.
        """
        clipped = r[8]
        fz = bool(clipped & CLIP_U1) and (demand[0] - r[4]) * chans[Z][0] < 0.0
        fp = bool(clipped & CLIP_U2) and (demand[1] - r[5]) * chans[PHI][0] < 0.0
        ft = bool(clipped & CLIP_U3) and (demand[2] - r[6]) * chans[THETA][0] < 0.0
        fs = bool(clipped & CLIP_U4) and (demand[3] - r[7]) * chans[PSI][0] < 0.0
        tilt = math.hypot(ux, uy) > self._sin_tilt
        fx = tilt and ux * chans[X][0] < 0.0
        fy = tilt and uy * chans[Y][0] < 0.0
        return (fz, fp, ft, fs, fx, fy)

    # ------------------------------------------------------------ protocol
    def evaluate(self, t: float, u: Sequence[float]) -> list:
        """Outputs at ``t``: ``F1_cmd..F4_cmd, u1..u4, phi_ref, theta_ref`` then ``DIAGNOSTICS``.

        Errors (eq. 13), filtered errors (eq. 14), RBF outputs (eq. 17, 18) and the control
        law (eq. 15) from the adaptive states at ``t``; thrusts by eq. (3) inverted (or the
        saturation-aware allocation, ``F_max`` finite). No state changes (the result is
        cached for the ``advance`` that follows).

        Parameters
        ----------
        t : float
            Time [s] (the law is time-invariant).
        u : sequence of float, shape (16,)
            ``CONTROLLER_INPUTS``: the 12 plant states, then ``x_ref, y_ref, z_ref, psi_ref``.
        """
        return list(self._compute(u)[0])

    def advance(self, t: float, h: float, u: Sequence[float]) -> None:
        """Integrate the update laws (16), (19) and the filters from ``t`` to ``t + h`` [s].

        The controller is sampled: ``s_j`` and ``h_j`` are computed from ``u`` at ``t`` and
        held, so the integrals are exact: ``W_j += h h_j s_j / gamma_j``,
        ``eta1_j += h |s_j| / gamma_eta_j``, ``eps_j += h s_j / gamma_eps_j``; with a finite
        ``F_max``, not for the channels frozen by the anti-windup (module docstring).
        """
        if not h > 0.0:
            raise ValueError(f"QANFTC.advance: step must be positive, got h={h!r} at t={t:.6g} s")
        _, chans, phi_d, theta_d, frozen, raw_tilt = self._compute(u)
        if self.tilt_rate_max > 0.0:
            self.tilt_prev = raw_tilt
            self.h_prev = h
        if self._step_latches(u):
            self._latch(self.sp_prev or ())
        elif self.fault_trim > 0.0 and not self.fault_latched:
            self._fault_governor(h, u, chans, phi_d, theta_d)
        self.sp_prev = (u[12], u[13], u[14], u[15])
        for j in range(6):
            if frozen is not None and frozen[j]:
                continue
            s, _, hj, _, _, _ = chans[j]
            gs = h * s * self.rate_w[j]
            Wj = self.W[j]
            for i, hi in enumerate(hj):
                Wj[i] += gs * hi
            self.eta1[j] += h * abs(s) * self.rate_eta[j]
            self.eps[j] += h * s * self.rate_eps[j]
        if self.tau_tilt > 0.0:
            # the low-pass runs on the raw tilt from eq. (11); the attitude loop and the
            # derivative filter see its output (held over the step, as every input)
            if not self.started:
                self.lp_tilt = list(raw_tilt)
            a = math.exp(-h / self.tau_tilt)
            self.lp_tilt = [v + (z - v) * a for z, v in zip(self.lp_tilt, raw_tilt)]
        if not self.started:
            self.filt_phi.z = phi_d
            self.filt_theta.z = theta_d
            if self.omega_f > 0.0:
                self.pref = [[u[0], u[3]], [u[1], u[4]], [u[2], u[5]], [u[8], u[11]]]
            self.started = True
        self.filt_phi.advance(phi_d, h)
        self.filt_theta.advance(theta_d, h)
        if self.omega_f > 0.0:
            for i in range(4):
                yv, vv = self.pref[i]
                self.pref[i] = list(critically_damped_step(u[12 + i], yv, vv, self.omega_f, h))
        self._cache_key = self._cache = None

    def _fault_governor(self, h, u, chans, phi_d, theta_d) -> None:
        """Departure ``fault_trim``: latch the reference prefilter on an asymmetric-thrust trim.

        In quasi-steady flight (position errors, tilt errors and roll/pitch rates inside
        ``FAULT_GATE``) the trim ``max(|u2|, |u3|) / (m g / 4)`` is low-passed (``FAULT_TAU``);
        outside the gate the low-pass holds. Once it exceeds ``fault_trim`` the prefilter
        (``FAULT_OMEGA``, unless one is already on) is switched on for good, starting at
        the set-points in force with zero rate: while the set-points stay constant it
        outputs them exactly, so the latch alone changes no output.
        """
        pos, ang, rate = FAULT_GATE
        if not (
            abs(u[0] - u[12]) < pos
            and abs(u[1] - u[13]) < pos
            and abs(u[2] - u[14]) < pos
            and abs(u[6] - phi_d) < ang
            and abs(u[7] - theta_d) < ang
            and abs(u[9]) < rate
            and abs(u[10]) < rate
        ):
            return
        trim = max(abs(chans[PHI][1]), abs(chans[THETA][1])) / self._hover4
        self.trim_lp = trim + (self.trim_lp - trim) * math.exp(-h / FAULT_TAU)
        self.trim_fast = trim + (self.trim_fast - trim) * math.exp(-h / FAULT_TAU_STEP)
        if self.trim_lp > self.fault_trim:
            self._latch((u[12], u[13], u[14], u[15]))

    def _step_latches(self, u: Sequence[float]) -> bool:
        """Whether the set-points in ``u`` make a step (a change beyond ``FAULT_GATE``'s
        position band or tilt bound, in any axis, since the last ``advance``) while the fast
        trim (``FAULT_TAU_STEP``) is above ``fault_trim``: a fault detected just before a
        step, too recent for the slow low-pass (departure ``fault_trim``)."""
        sp = self.sp_prev
        if sp is None or self.fault_latched or not self.trim_fast > self.fault_trim > 0.0:
            return False
        pos, ang, _ = FAULT_GATE
        return (
            abs(u[12] - sp[0]) > pos
            or abs(u[13] - sp[1]) > pos
            or abs(u[14] - sp[2]) > pos
            or abs(u[15] - sp[3]) > ang
        )

    def _latch(self, start: Sequence[float]) -> None:
        """Latch the fault governor: the prefilter (``FAULT_OMEGA``, unless one is already
        on) from the set-points ``start`` with zero rate, for the rest of the flight."""
        self.fault_latched = True
        if not self.omega_f > 0.0:
            self.omega_f = FAULT_OMEGA
            self.pref = [[v, 0.0] for v in start]
