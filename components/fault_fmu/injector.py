"""Fault and disturbance injector: eq. (12) per rotor, Table 4, payload change.

Driven by an **event list**; each event is a mapping with keys

``time``   [s] when it starts (a number, or ``{"uniform": [lo, hi]}`` drawn with ``seed``);
``target`` ``rotor1`` .. ``rotor4``, ``d_x``, ``d_y``, ``d_z`` [N], ``d_phi``, ``d_theta``,
           ``d_psi`` [N m] or ``mass`` [kg];
``action`` for a rotor: ``loss`` (loss of effectiveness g, 0 <= g < 1) or ``bias``
           (b [N]); for a disturbance or the mass: ``set`` (replace) or ``add`` (superpose);
``value``  a number, or ``{"uniform": [lo, hi]}`` drawn with ``seed``;
``until``  optional end time [s]; the event stops acting there.

Eq. (12) per rotor thrust: ``F_i = (1 - g_i) F_cmd_i + b_i`` where, over the events active
at ``t`` (``time <= t < until``), ``1 - g_i`` is the product of ``(1 - g)`` of the loss events
(faults accumulate as they arrive) and ``b_i`` the sum of the biases. Disturbances and the
mass start from 0 and ``mass0`` and apply their active ``set``/``add`` events in time order.
An event at ``t_e`` acts from the first communication point ``t >= t_e - 1e-9 s``.
Random values are resolved once, in list order, with ``random.Random(seed)``.
"""

from __future__ import annotations

import bisect
import itertools
import json
import math
import operator
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..common.airframe import Airframe
from ..common.component import TIME_EPS, Component, param
from ..controller_fmu.ports import COMMAND_UNITS, COMMANDS
from ..plant_fmu.ports import DISTURBANCES, PLANT_INPUTS, PLANT_UNITS

ROTORS = ("rotor1", "rotor2", "rotor3", "rotor4")
TARGETS = ROTORS + DISTURBANCES + ("mass",)
ACTIONS = {
    **{r: ("loss", "bias") for r in ROTORS},
    **{d: ("set", "add") for d in DISTURBANCES},
    "mass": ("set", "add"),
}
INJECTOR_INPUTS = COMMANDS
INJECTOR_OUTPUTS = PLANT_INPUTS  # effective thrusts, disturbances, mass: what the plant takes


def _ev(t, target, action, value, until=None):
    e = {"time": t, "target": target, "action": action, "value": value}
    if until is not None:
        e["until"] = until
    return e


def paper_events() -> list[dict]:
    """The paper's scenario (section V): Table 4, payload drop at 40 s, faults at 25/50 s."""
    return [
        _ev(15.0, "d_y", "set", 1.0),
        _ev(15.0, "d_z", "set", 1.0),
        _ev(20.0, "d_x", "set", 1.0),
        _ev(20.0, "d_y", "set", 0.0),
        _ev(25.0, "rotor1", "loss", 0.25),
        _ev(25.0, "rotor3", "loss", 0.30),
        _ev(40.0, "mass", "set", 1.1),
        _ev(50.0, "d_y", "set", 1.0),
        _ev(50.0, "d_phi", "set", 1.0),
        _ev(50.0, "d_theta", "set", 1.0),
        _ev(50.0, "d_psi", "set", 1.0),
        _ev(50.0, "rotor2", "loss", 0.40),
        _ev(50.0, "rotor4", "loss", 0.40),
    ]


def _number(v: Any, rng: random.Random, where: str) -> float:
    if isinstance(v, dict):
        if (
            set(v) != {"uniform"}
            or not isinstance(v["uniform"], (list, tuple))
            or len(v["uniform"]) != 2
        ):
            raise ValueError(
                f'{where}: a random value is written {{"uniform": [lo, hi]}}, got {v!r}'
            )
        lo, hi = (_number(x, rng, where) for x in v["uniform"])
        if hi < lo:
            raise ValueError(f"{where}: uniform bounds out of order {v['uniform']!r}")
        return rng.uniform(lo, hi)
    if isinstance(v, bool):
        raise ValueError(f"{where}: expected a number, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected a number, got {_short(v)}") from None
    except OverflowError:  # an integer beyond the float range
        raise ValueError(f"{where}: value must be finite, got {_short(v)}") from None
    if not math.isfinite(f):
        raise ValueError(f"{where}: value must be finite, got {v!r}")
    return f


def _short(v: Any, limit: int = 60) -> str:
    """``repr(v)`` cut to ``limit`` characters, for one-line messages."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


_EVENT_KEYS = frozenset({"time", "target", "action", "value", "until"})
_REQUIRED_KEYS = frozenset({"time", "target", "action", "value"})


def parse_events(text_or_list, seed: int = 0, where: str = "events") -> list[dict]:
    """Validate an event list and resolve its random entries.

    Returns events with float ``time``, ``value`` and ``until`` (``inf`` when absent).
    Errors raise ``ValueError`` naming ``where``, the index and the key.
    """
    events = json.loads(text_or_list) if isinstance(text_or_list, str) else text_or_list
    if not isinstance(events, (list, tuple)):
        raise ValueError(f"{where}: expected a list of events")
    rng = random.Random(int(seed))
    out = []
    for i, e in enumerate(events):
        if not isinstance(e, dict):
            raise ValueError(
                f"{where}[{i}]: an event is a table/object with time, target, action, value"
            )
        keys = e.keys()
        if not keys <= _EVENT_KEYS:
            extra = set(e) - _EVENT_KEYS
            raise ValueError(f"{where}[{i}]: unknown key(s) {sorted(map(str, extra))}")
        if not _REQUIRED_KEYS <= keys:
            missing = next(k for k in ("time", "target", "action", "value") if k not in e)
            raise ValueError(f"{where}[{i}]: missing key {missing!r}")
        target, action = e["target"], e["action"]
        actions = ACTIONS.get(target) if isinstance(target, str) else None
        if actions is None:
            raise ValueError(
                f"{where}[{i}].target: unknown target {_short(target)}; one of {list(TARGETS)}"
            )
        if action not in actions:
            raise ValueError(
                f"{where}[{i}].action: {_short(action)} is not an action of {target!r}; "
                f"one of {list(actions)}"
            )
        # plain finite floats directly (most events); anything else, in list order
        # (random draws), through _number
        t, value, until = e["time"], e["value"], e.get("until", math.inf)
        if not (type(t) is float and t - t == 0.0):
            t = _number(t, rng, f"{where}[{i}].time")
        if not (type(value) is float and value - value == 0.0):
            value = _number(value, rng, f"{where}[{i}].value")
        if not (type(until) is float and until - until == 0.0) and "until" in keys:
            until = _number(until, rng, f"{where}[{i}].until")
        if t < 0 or until <= t or action == "loss" or target == "mass":
            _check_event(f"{where}[{i}]", t, until, target, action, value)
        out.append({"time": t, "target": target, "action": action, "value": value, "until": until})
    return out


def _check_event(w: str, t: float, until: float, target: str, action: str, value: float) -> None:
    if t < 0:
        raise ValueError(f"{w}.time: must be >= 0, got {t}")
    if until <= t:
        raise ValueError(f"{w}.until: must be after time ({until} <= {t})")
    if action == "loss" and not 0.0 <= value < 1.0:
        raise ValueError(f"{w}.value: a loss of effectiveness is in [0, 1), got {value}")
    if target == "mass" and action == "set" and not value > 0:
        raise ValueError(f"{w}.value: mass must be positive, got {value}")


# The 15 channels of the injector's state: per rotor the loss product and the bias sum, each
# disturbance, the mass. An event acts on exactly one of them.
_LOSS, _SUM, _SET_ADD = 0, 1, 2
_KINDS = (_LOSS,) * 4 + (_SUM,) * 4 + (_SET_ADD,) * (len(DISTURBANCES) + 1)
_NAMES = tuple(f"{r} effectiveness" for r in ROTORS) + tuple(f"{r} bias" for r in ROTORS)
_NAMES += DISTURBANCES + ("mass",)
_MASS = len(_KINDS) - 1


def _channel_index() -> dict[tuple[str, str], int]:
    """The channel of each (target, action)."""
    out = {}
    for target, actions in ACTIONS.items():
        for action in actions:
            if target in ROTORS:
                out[target, action] = ROTORS.index(target) + (0 if action == "loss" else 4)
            else:
                out[target, action] = 8 + DISTURBANCES.index(target) if target != "mass" else _MASS
    return out


_CHANNEL_OF = _channel_index()


def event_table(events: Sequence[dict], mass0: float) -> tuple[list[float], np.ndarray]:
    """The breakpoints and the injector's state in force from each of them.

    Parameters
    ----------
    events : sequence of dict
        Resolved events (:func:`parse_events`).
    mass0 : float
        Mass [kg] before any mass event.

    Returns
    -------
    (list of float, numpy.ndarray)
        The sorted breakpoints (0, every start and every finite end) and, one row per
        breakpoint, the 15 values effectiveness[4], bias[4] [N], disturbances[6] [N, N m],
        mass [kg] over the events with ``time <= t < until``, applied in time order (ties:
        list order).

    Raises
    ------
    ValueError
        The events make the mass non-positive or a value non-finite at a breakpoint (the
        earliest one).

    Notes
    -----
    Each channel is swept over its own events: it keeps the active ones in application
    order with its running fold (:func:`_sweep`), so that a start costs one operation
    and an end refolds only the events after it that follow the channel's last ``set``.
    Every value is therefore the same floating-point fold, bit for bit, as applying all
    the active events in order, at a cost of O(N log N) plus, per ending event, the later
    events of its channel still active then (folded in C). The channels' values are then
    laid out on the common breakpoints in one vectorised step.
    """
    if not (mass0 > 0 and math.isfinite(mass0)):
        raise ValueError(f"mass0 must be a finite positive mass, got {mass0!r} kg")
    base = [1.0] * 4 + [0.0] * (4 + len(DISTURBANCES)) + [float(mass0)]
    times = np.array([e["time"] for e in events], dtype=float)
    order = np.argsort(times, kind="stable")  # application order: list order on ties
    chan = np.array([_CHANNEL_OF[e["target"], e["action"]] for e in events], dtype=int)[order]
    values = np.array([e["value"] for e in events], dtype=float)[order]
    until = np.array([e["until"] for e in events], dtype=float)[order]
    is_set = np.array([e["action"] == "set" for e in events], dtype=bool)[order]
    is_loss = np.array([e["action"] == "loss" for e in events], dtype=bool)[order]
    ops = np.where(is_loss, 1.0 - values, values)  # a loss multiplies by 1 - g
    times = times[order]
    swept = []
    for c in range(len(_KINDS)):
        i = np.flatnonzero(chan == c)
        swept.append(_sweep(c, times[i], until[i], ops[i], is_set[i], base[c]))
    failures = [f for _, _, f in swept if f is not None]
    if failures:
        raise ValueError(min(failures)[2])
    at = np.unique(np.concatenate([[0.0], *(pts for pts, _, _ in swept)]))
    state = np.empty((len(at), len(base)))
    for c, (pts, vals, _) in enumerate(swept):
        i = np.searchsorted(pts, at, side="right") - 1  # the channel's last change
        state[:, c] = np.asarray(vals + [base[c]])[i]  # i = -1, before the first: base
    return at.tolist(), state


def _sweep(
    c: int, times: np.ndarray, until: np.ndarray, operands: np.ndarray, is_set: np.ndarray,
    base: float,
) -> tuple[np.ndarray, list[float], tuple[float, int, str] | None]:  # fmt: skip
    """Channel ``c`` over its own events (in application order: start ``times`` ascending,
    ends ``until`` [s], ``operands``, ``is_set``): its breakpoints, its value from each, and
    the first failure ``(time, channel, message)`` if any.

    The channel keeps its active events in application order (``ranks``, with their
    operands ``ops``: ``1 - g`` of a loss, which the fold multiplies; the value of a bias
    or an ``add``, which it adds; the value of a ``set``, from which it restarts). Its value
    is the fold from the last active ``set`` (at position ``q``; from ``base`` if none) over
    the events after it; ``tail`` keeps the fold after each of those, so that a start costs
    one operation and an end refolds (in C) only the events after it (from offset
    ``dirty`` of ``tail``). Written as one loop with local state, since it runs once per
    breakpoint of every channel (400,000 times for 200,000 events).
    """
    step = operator.mul if _KINDS[c] == _LOSS else operator.add
    finite = np.flatnonzero(np.isfinite(until))
    ending_at = finite[np.argsort(until[finite], kind="stable")]  # ties: application order
    points = np.unique(np.concatenate([times, until[ending_at]]))
    n_ended = np.searchsorted(until[ending_at], points, side="right").tolist()
    n_started = np.searchsorted(times, points, side="right").tolist()
    ending, set_of, op_of = ending_at.tolist(), is_set.tolist(), operands.tolist()
    ranks: list[int] = []  # active events' ranks in ``events``, ascending
    ops: list[float] = []
    sets: list[int] = []  # ranks of the active ``set`` events, ascending
    q = -1  # position of the last active ``set`` in ``ranks`` (-1: none)
    tail: list[float] = []
    dirty: int | None = None  # first offset of ``tail`` to refold (None: valid)
    values: list[float] = []
    started = ended = 0
    bisect_left = bisect.bisect_left
    for tb, end_hi, start_hi in zip(points.tolist(), n_ended, n_started):
        for r in ending[ended:end_hi]:
            pos = bisect_left(ranks, r)
            del ranks[pos], ops[pos]
            if pos < q:  # before the last ``set``: the value does not change
                q -= 1
                if set_of[r]:
                    del sets[bisect_left(sets, r)]
            elif pos == q:  # the last ``set`` itself: the fold restarts from the one before
                sets.pop()
                q = bisect_left(ranks, sets[-1]) if sets else -1
                dirty = 0
            else:
                off = pos - q - 1
                if dirty is None or off < dirty:
                    dirty = off
        ended = end_hi
        for r in range(started, start_hi):
            op = op_of[r]
            ranks.append(r)
            ops.append(op)
            if set_of[r]:
                sets.append(r)
                q = len(ranks) - 1
                tail, dirty = [], None
            elif dirty is None:
                tail.append(step(tail[-1] if tail else (ops[q] if q >= 0 else base), op))
        started = start_hi
        if dirty is not None:
            del tail[dirty:]
            x = tail[-1] if tail else (ops[q] if q >= 0 else base)
            tail.extend(
                itertools.islice(
                    itertools.accumulate(ops[q + 1 + dirty :], step, initial=x), 1, None
                )
            )
            dirty = None
        v = tail[-1] if tail else (ops[q] if q >= 0 else base)
        if not (v - v == 0.0 and (c != _MASS or v > 0)):
            what = f"mass non-positive ({v} kg)" if c == _MASS and v - v == 0.0 else None
            what = what or f"{_NAMES[c]} non-finite"
            return points, values, (tb, c, f"events make the {what} at t={tb} s")
        values.append(v)
    return points, values, None


def check_events(events: Sequence[dict], mass0: float) -> None:
    """Refuse what :func:`event_table` would refuse, without building the whole table.

    The mass is walked over the mass events alone (it changes at their breakpoints only);
    the other channels are built only when their values could overflow a float.

    Raises
    ------
    ValueError
        The same message as :func:`event_table`.
    """
    event_table([e for e in events if e["target"] == "mass"], mass0)
    if sum(abs(e["value"]) for e in events) > 1e300:  # a sum could pass the float range
        event_table(events, mass0)


def _require_mass0(mass0: float) -> None:
    if not (mass0 > 0 and math.isfinite(mass0)):
        raise ValueError(f"parameter 'mass0' must be finite and positive, got {mass0}")


@dataclass(frozen=True)
class InjectorParams:
    """Injector parameters: the event list (JSON), its seed and the initial mass."""

    events: str = param(
        json.dumps(paper_events()),
        "",
        "event list as JSON (default: the paper's scenario, section V)",
    )
    seed: int = param(0, "", "seed of the random times/values in the event list")
    mass0: float = param(Airframe.m, "kg", "mass before any mass event (Table 1)")


class FaultInjector(Component):
    """Command thrusts in; effective thrusts, disturbances and mass out (eq. 12)."""

    INPUTS = INJECTOR_INPUTS
    OUTPUTS = INJECTOR_OUTPUTS
    UNITS = {**COMMAND_UNITS, **{o: PLANT_UNITS[o] for o in INJECTOR_OUTPUTS}}
    DEPENDS = {f"F{i}": (f"F{i}_cmd",) for i in range(1, 5)}
    DESCRIPTIONS = {
        **{f"F{i}_cmd": f"thrust command of rotor {i}" for i in range(1, 5)},
        **{f"F{i}": f"effective thrust of rotor {i}, eq. (12)" for i in range(1, 5)},
        "d_x": "force disturbance x (Table 4)",
        "d_y": "force disturbance y",
        "d_z": "force disturbance z",
        "d_phi": "torque disturbance roll",
        "d_theta": "torque disturbance pitch",
        "d_psi": "torque disturbance yaw",
        "mass": "current mass (payload drop)",
    }
    Params = InjectorParams

    def __init__(self, params: InjectorParams | None = None, t0: float = 0.0):
        super().__init__(params, t0)
        _require_mass0(self.p.mass0)
        self.events = parse_events(self.p.events, self.p.seed)
        self._build_table()

    @classmethod
    def check_params(cls, params: InjectorParams) -> None:
        """What building the injector checks, without building its event table."""
        _require_mass0(params.mass0)
        check_events(parse_events(params.events, params.seed), params.mass0)

    def _build_table(self) -> None:
        """Precompute the piecewise-constant effect of the events between breakpoints."""
        self.breaks, self.table = event_table(self.events, self.p.mass0)
        self._last = -2  # the breakpoint whose row ``_state`` holds
        self._state: list[float] = []

    def _row(self, t: float) -> list[float]:
        i = bisect.bisect_right(self.breaks, t + TIME_EPS) - 1
        if i != self._last:  # the state changes at breakpoints only: one conversion each
            self._last, self._state = i, self.table[max(i, 0)].tolist()
        return self._state

    def active(self, t: float) -> tuple:
        """``(effectiveness[4], bias[4], disturbances[6] + mass)`` in force at ``t``."""
        r = self._row(t)
        return tuple(r[0:4]), tuple(r[4:8]), tuple(r[8:])

    def evaluate(self, t: float, u: Sequence[float]) -> list[float]:
        r = self._row(t)
        return [r[i] * u[i] + r[4 + i] for i in range(4)] + r[8:]

    def advance(self, t: float, h: float, u: Sequence[float]) -> None:
        """Stateless between events: the table depends on time only."""

    def event_times(self) -> list[float]:
        """Distinct times [s] at which an event starts."""
        return sorted({e["time"] for e in self.events})
