"""Set-point schedule of the paper's Table 3 as a pure component, optionally shaped.

A schedule is a list of rows ``[t, x_ref, y_ref, z_ref, psi_ref]`` ([s], [m], [m], [m],
[rad]); each row holds from its time until the next row's time. It is passed to the FMU
as a JSON String parameter ``schedule``. A row at time ``t_i`` is active from the first
communication point ``t >= t_i - 1e-9 s`` (the tick clock gives ``t = k h`` in floating
point, which may fall a few ulp short of ``t_i``).

Shaping (String parameter ``shaping``)
--------------------------------------
``"step"`` (default, the paper): the outputs are the active row's set-points (stateless).

``"smooth"`` (realistic track): the outputs are the position of a rate- and
acceleration-limited tracker of the active row, advanced once per communication step
``h`` as explicit states (position ``p`` and velocity ``v``). Horizontal ``(x, y)`` is one
2D vector, so the horizontal speed *norm* stays within ``v_max_xy``; ``z`` and ``psi`` are
two independent 1D trackers. Per step, with goal ``g``, error ``e = g - p``, ``d = |e|``,
``n = e / d``, the group's limits ``v_max`` and ``a``, and ``dv = a h``:

* (S1) braking speed ``s = min(v_max, sqrt(2 a (d - h (v . n) / 2)) - dv / 2)`` (0 if
  negative): the discrete stopping distance of a speed ``w`` braked at ``a`` with the
  trapezoid rule is at most ``w^2 / (2 a) + a h^2 / 8``, so from ``s`` the tracker stops
  before the goal; braking at ``a`` keeps that bound, hence no overshoot from rest;
* (S2) velocity ``v+ = v + clip(s n - v, dv)``, the change clipped in norm to ``a h``;
  ``v+`` lies between ``v`` and ``s n``, so ``|v+| <= v_max``;
* (S3) position by the trapezoid rule ``p+ = p + h (v + v+) / 2``;
* (S4) landing: once the two-step velocity ``v1 = e / h - v / 2`` is admissible
  (``|v1| <= min(dv, v_max)`` and ``|v1 - v| <= dv``) the tracker takes ``v+ = v1``,
  which leaves ``e+ = h v1 / 2``, and at the next step sets ``p = g``, ``v = 0``: the
  last two steps land on the goal (the snap is a rounding error, no tolerance), the
  output then holds the set-point exactly and the group goes idle until the next row.

For a constant ``h`` the outputs satisfy ``|p(t+h) - p(t)| / h <= v_max`` and
``|p(t+h) - 2 p(t) + p(t-h)| / h^2 <= a`` (the second difference is
``(v_{k+1} - v_{k-1}) / (2 h)``). A row change during a move retargets from the current
position and velocity (the output stays continuous). The yaw goal is, at each row change,
the angle ``psi_i + 2 pi k`` nearest to the current yaw (the shortest way, no 2 pi jump in
the output); it is ``psi_i`` itself whenever the yaw is within pi of ``psi_i`` (always so
for Table 3). The row active at ``t0`` is the initial state: no move at the start, unless
``start`` puts the reference elsewhere at ``t0`` (the vehicle's position), from where it
moves to that row like after a change. A move
of length ``L`` from rest takes ``T = L / v_max + v_max / a`` if ``L >= v_max^2 / a``
(trapezoid), else ``T = 2 sqrt(L / a)`` (triangle), to within a few steps (S5).

Default limits: speeds 2 m/s horizontal, 1 m/s vertical, 0.5 rad/s yaw (the realistic
track's choice); accelerations 1 m/s^2 horizontal, the usual default of autopilot position
controllers (ArduPilot's horizontal position controller), a tilt of atan(1 / 9.81) = 5.8
deg, far inside the controllers' tilt limits (0.5 rad PID, 30 deg QANFTC); 0.5 m/s^2
vertical, 5 % of the hover thrust of the 1.87 kg airframe (Table 1), which keeps thrust
margin for the rotor losses of Table 4 and the payload drop; 0.5 rad/s^2 yaw, which needs
``Iz a = 1.1 N m`` on the heavy yaw inertia of Table 1 (``Iz = 2.2 kg m^2``), about the
1 N m disturbance torque of Table 4, on the weakest (drag-torque) axis. The tracker
assumes a constant communication step (the co-simulation's fixed ``h``).
"""

from __future__ import annotations

import bisect
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from ..common.component import TIME_EPS, Component, param
from .ports import REFERENCE_OUTPUTS, REFERENCE_UNITS

# Table 3: [t, x_d, y_d, z_d, psi_d]; phi_d and theta_d of Table 3 come from the controller.
TABLE3 = (
    (0.0, 6.0, 6.0, 6.0, 0.5),
    (10.0, 3.0, 6.0, 6.0, 0.5),
    (20.0, 3.0, 3.0, 6.0, 0.5),
    (30.0, 6.0, 3.0, 6.0, 0.5),
    (40.0, 6.0, 6.0, 6.0, 0.5),
    (50.0, 6.0, 6.0, 0.0, 0.0),
)


def parse_schedule(text_or_rows, where: str = "schedule") -> list[tuple[float, ...]]:
    """Validate a schedule (JSON text or a list of rows) and return it sorted by time.

    Raises ``ValueError`` naming ``where`` and the row for any malformed entry.
    """
    rows = json.loads(text_or_rows) if isinstance(text_or_rows, str) else text_or_rows
    if not isinstance(rows, (list, tuple)) or not rows:
        raise ValueError(f"{where}: expected a non-empty list of [t, x, y, z, psi] rows")
    out = []
    for i, row in enumerate(rows):
        if isinstance(row, dict):
            try:
                row = [row["t"], row["x"], row["y"], row["z"], row.get("psi", 0.0)]
            except KeyError as e:
                raise ValueError(
                    f"{where}[{i}]: missing key {e.args[0]!r} (need t, x, y, z and optionally psi)"
                ) from None
        if not isinstance(row, (list, tuple)) or len(row) != 5:
            raise ValueError(f"{where}[{i}]: expected [t, x, y, z, psi], got {row!r}")
        try:
            vals = tuple(float(v) for v in row)
        except (TypeError, ValueError):
            raise ValueError(f"{where}[{i}]: non-numeric value in {row!r}") from None
        except OverflowError:  # an integer beyond the float range
            raise ValueError(f"{where}[{i}]: non-finite value in {str(row)[:80]}") from None
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{where}[{i}]: non-finite value in {row!r}")
        out.append(vals)
    out.sort(key=lambda r: r[0])
    times = [r[0] for r in out]
    if len(set(times)) != len(times):
        raise ValueError(f"{where}: two rows share the same time")
    return out


SHAPINGS = ("step", "smooth")
_MOVING, _LANDING, _IDLE = 0, 1, 2  # phase of a tracker group (S1-S3, S4, holding)


@dataclass(frozen=True)
class ReferenceParams:
    """Reference parameters: the schedule as JSON (default: paper Table 3) and its shaping."""

    schedule: str = param(
        json.dumps([list(r) for r in TABLE3]),
        "",
        "set-point rows [t, x_ref, y_ref, z_ref, psi_ref] as JSON (Table 3)",
    )
    shaping: str = param(
        "step",
        "",
        "set-point shaping: 'step' (paper Table 3) or 'smooth' "
        "(rate- and acceleration-limited tracker, S1-S4)",
    )
    v_max_xy: float = param(
        2.0, "m/s", "smooth: largest horizontal speed norm (realistic-track choice)"
    )
    v_max_z: float = param(1.0, "m/s", "smooth: largest vertical speed (realistic-track choice)")
    v_max_psi: float = param(0.5, "rad/s", "smooth: largest yaw rate (realistic-track choice)")
    a_max_xy: float = param(
        1.0,
        "m/s2",
        "smooth: largest horizontal acceleration norm (autopilot default; 5.8 deg tilt)",
    )
    a_max_z: float = param(
        0.5, "m/s2", "smooth: largest vertical acceleration (5 % of hover thrust, Table 1)"
    )
    a_max_psi: float = param(
        0.5, "rad/s2", "smooth: largest yaw acceleration (Iz a = 1.1 N m, Table 1)"
    )
    start: tuple = param(
        (math.nan,) * 4,
        ("m", "m", "m", "rad"),
        "smooth: where the shaped reference starts at t0 (NaN: the first row's set-point; "
        "the realistic track starts it where the vehicle stands)",
        names=("x", "y", "z", "psi"),
    )


def _check_params(p: ReferenceParams) -> None:
    """Raise ``ValueError`` for an unknown shaping or a limit that is not finite and > 0."""
    if p.shaping not in SHAPINGS:
        raise ValueError(f"shaping: {p.shaping!r} is not one of {SHAPINGS}")
    for name in ("v_max_xy", "v_max_z", "v_max_psi", "a_max_xy", "a_max_z", "a_max_psi"):
        v = getattr(p, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"{name}: expected a finite limit > 0, got {v!r}")
    for axis, v in zip(("x", "y", "z", "psi"), p.start):
        if math.isinf(v):
            raise ValueError(f"start_{axis}: expected a finite value or NaN, got {v!r}")


def _brake_speed(d: float, v_along: float, a: float, h: float) -> float:
    """Braking speed (S1) without the ``v_max`` cap [unit/s]; 0 when none is left."""
    r = d - 0.5 * h * v_along
    if r <= 0.0:
        return 0.0
    s = math.sqrt(2.0 * a * r) - 0.5 * a * h
    return s if s > 0.0 else 0.0


def step_1d(
    p: float, v: float, g: float, v_max: float, a: float, h: float
) -> tuple[float, float, int]:
    """One step of the 1D tracker (S1-S4) towards ``g``: ``(p+, v+, phase)``.

    ``phase`` is ``_LANDING`` when the step took the two-step velocity of (S4) (the next
    step is the landing ``p = g``, ``v = 0``), else ``_MOVING``.
    """
    dv = a * h
    e = g - p
    v1 = e / h - 0.5 * v
    if abs(v1) <= min(dv, v_max) and abs(v1 - v) <= dv:
        return p + 0.5 * h * (v + v1), v1, _LANDING
    if e >= 0.0:
        vn = min(v_max, _brake_speed(e, v, a, h))
    else:
        vn = -min(v_max, _brake_speed(-e, -v, a, h))
    if vn > v + dv:
        vn = v + dv
    elif vn < v - dv:
        vn = v - dv
    return p + 0.5 * h * (v + vn), vn, _MOVING


def step_2d(
    px: float,
    py: float,
    vx: float,
    vy: float,
    gx: float,
    gy: float,
    v_max: float,
    a: float,
    h: float,
) -> tuple[float, float, float, float, int]:
    """One step of the 2D tracker (S1-S4) towards ``(gx, gy)``: ``(px+, py+, vx+, vy+, phase)``.

    The speed and the velocity change are limited in norm (see :func:`step_1d`).
    """
    dv = a * h
    ex, ey = gx - px, gy - py
    v1x, v1y = ex / h - 0.5 * vx, ey / h - 0.5 * vy
    if math.hypot(v1x, v1y) <= min(dv, v_max) and math.hypot(v1x - vx, v1y - vy) <= dv:
        return px + 0.5 * h * (vx + v1x), py + 0.5 * h * (vy + v1y), v1x, v1y, _LANDING
    d = math.hypot(ex, ey)
    if d > 0.0:
        nx, ny = ex / d, ey / d
        s = min(v_max, _brake_speed(d, vx * nx + vy * ny, a, h))
        wx, wy = s * nx - vx, s * ny - vy
    else:  # passing through the goal too fast to land: brake
        wx, wy = -vx, -vy
    w = math.hypot(wx, wy)
    if w > dv:
        wx, wy = wx * (dv / w), wy * (dv / w)
    vnx, vny = vx + wx, vy + wy
    return px + 0.5 * h * (vx + vnx), py + 0.5 * h * (vy + vny), vnx, vny, _MOVING


class ReferenceSchedule(Component):
    """Set-points of the schedule, as steps or shaped (module docstring, S1-S5).

    Before the first row, the first row holds.
    """

    INPUTS = ()
    OUTPUTS = REFERENCE_OUTPUTS
    UNITS = REFERENCE_UNITS
    DESCRIPTIONS = {
        "x_ref": "reference x (Table 3)",
        "y_ref": "reference y (Table 3)",
        "z_ref": "reference z (Table 3)",
        "psi_ref": "reference yaw (Table 3)",
    }
    DEPENDS: ClassVar[dict[str, tuple[str, ...]]] = {}
    Params = ReferenceParams

    def __init__(self, params: ReferenceParams | None = None, t0: float = 0.0):
        super().__init__(params, t0)
        _check_params(self.p)
        self.rows = parse_schedule(self.p.schedule)
        self.times = [r[0] for r in self.rows]
        self.smooth = self.p.shaping == "smooth"
        if self.smooth:
            self._row = self._active(self.t0)
            row = self.rows[self._row][1:]
            # state of the trackers: position, velocity and goal of each group, and phases
            self.pos = [r if math.isnan(s0) else float(s0) for r, s0 in zip(row, self.p.start)]
            self.vel = [0.0, 0.0, 0.0, 0.0]
            self.goal = list(self.pos)
            self.phase = [_IDLE, _IDLE, _IDLE]  # (x, y), z, psi
            if self.pos != list(row):  # a start off the first set-point: move from there
                self._retarget(self._row)

    def _active(self, t: float) -> int:
        """Index of the row active at ``t`` (the first row before it starts)."""
        i = bisect.bisect_right(self.times, t + TIME_EPS) - 1
        return i if i > 0 else 0

    def evaluate(self, t: float, u: Sequence[float] = ()) -> list[float]:
        if self.smooth:
            return list(self.pos)
        i = bisect.bisect_right(self.times, t + TIME_EPS) - 1
        return list(self.rows[max(i, 0)][1:])

    def advance(self, t: float, h: float, u: Sequence[float] = ()) -> None:
        """Step: stateless. Smooth: move the trackers from ``t`` to ``t + h`` (S1-S4).

        The row active at ``t`` is the goal over the step (zero-order hold).
        """
        if not self.smooth:
            return
        i = self._active(t)
        if i != self._row:
            self._retarget(i)
        phase = self.phase
        if phase[0] == phase[1] == phase[2] == _IDLE:
            return
        pos, vel, goal = self.pos, self.vel, self.goal
        if phase[0] == _LANDING:
            pos[0], pos[1], vel[0], vel[1], phase[0] = goal[0], goal[1], 0.0, 0.0, _IDLE
        elif phase[0] == _MOVING:
            pos[0], pos[1], vel[0], vel[1], phase[0] = step_2d(
                pos[0],
                pos[1],
                vel[0],
                vel[1],
                goal[0],
                goal[1],
                self.p.v_max_xy,
                self.p.a_max_xy,
                h,
            )
        for k, j, v_max, a in (
            (1, 2, self.p.v_max_z, self.p.a_max_z),
            (2, 3, self.p.v_max_psi, self.p.a_max_psi),
        ):
            if phase[k] == _LANDING:
                pos[j], vel[j], phase[k] = goal[j], 0.0, _IDLE
            elif phase[k] == _MOVING:
                pos[j], vel[j], phase[k] = step_1d(pos[j], vel[j], goal[j], v_max, a, h)

    def _retarget(self, i: int) -> None:
        """Make row ``i`` the goal; a group whose goal changes starts moving (S1)."""
        self._row = i
        _, x, y, z, psi = self.rows[i]
        k = round((self.pos[3] - psi) / math.tau)
        psi_goal = psi if k == 0 else psi + k * math.tau  # shortest way (wrap)
        goal, phase = self.goal, self.phase
        if x != goal[0] or y != goal[1]:
            goal[0], goal[1], phase[0] = x, y, _MOVING
        if z != goal[2]:
            goal[2], phase[1] = z, _MOVING
        if psi_goal != goal[3]:
            goal[3], phase[2] = psi_goal, _MOVING

    def change_times(self) -> list[float]:
        """Times [s] at which a set-point changes (segment boundaries)."""
        return self.times[1:]
