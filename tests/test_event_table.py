"""The injector's event table and the per-event metrics stay bit for bit what the direct
definitions give, on random event lists (the oracles below apply every active event at
every breakpoint, and scan every window, as the definitions read)."""

from __future__ import annotations

import json
import math
import random

import numpy as np
import pandas as pd
import pytest

from components.fault_fmu.injector import (
    ACTIONS,
    ROTORS,
    FaultInjector,
    InjectorParams,
    check_events,
    event_table,
    parse_events,
)
from components.plant_fmu.ports import DISTURBANCES
from orchestration import metrics

TARGETS = list(ROTORS) + list(DISTURBANCES) + ["mass"]


def direct_state(events: list[dict], t: float, mass0: float) -> tuple:
    """The state at ``t``: every event with ``time <= t < until``, in time order (ties: list
    order), applied to the initial state (``docs/formats.md``)."""
    eff, bias = [1.0] * 4, [0.0] * 4
    d = dict.fromkeys(DISTURBANCES, 0.0)
    mass = mass0
    for e in sorted(events, key=lambda e: e["time"]):
        if not e["time"] <= t < e["until"]:
            continue
        tg, a, v = e["target"], e["action"], e["value"]
        if tg in ROTORS:
            i = ROTORS.index(tg)
            if a == "loss":
                eff[i] *= 1.0 - v
            else:
                bias[i] += v
        elif tg == "mass":
            mass = v if a == "set" else mass + v
        else:
            d[tg] = v if a == "set" else d[tg] + v
    return tuple(eff), tuple(bias), tuple(d[k] for k in DISTURBANCES) + (mass,)


def random_events(
    rng: random.Random, n: int, grid: float | None, targets: list[str] = TARGETS
) -> list[dict]:
    out = []
    for _ in range(n):
        tg = rng.choice(targets)
        a = rng.choice(ACTIONS[tg])
        t = rng.uniform(0.0, 5.0)
        if grid:
            t = round(t / grid) * grid  # many ties and shared ends
        if a == "loss":
            v = rng.uniform(0.0, 0.3)
        elif tg == "mass":
            v = rng.uniform(1.0, 2.0) if a == "set" else rng.uniform(-0.01, 0.05)
        else:
            v = rng.uniform(-1.0, 1.0)
        e = {"time": t, "target": tg, "action": a, "value": v}
        if rng.random() < 0.6:
            e["until"] = t + (rng.choice([0.5, 1.0]) if grid else rng.uniform(1e-3, 2.0))
        out.append(e)
    return out


@pytest.mark.parametrize("seed", range(16))
def test_the_table_is_the_direct_fold_bit_for_bit(seed):
    rng = random.Random(seed)
    # half the lists crowd one rotor, one disturbance and the mass: long overlapping folds
    targets = TARGETS if seed % 2 else ["rotor2", "d_x", "mass"]
    raw = random_events(rng, rng.randrange(0, 160), rng.choice([None, 0.5, 0.25]), targets)
    events = parse_events(raw)
    breaks, table = event_table(events, 1.87)
    assert breaks == sorted(
        {0.0} | {e["time"] for e in events} | {e["until"] for e in events if e["until"] < 1e9}
    )
    for tb, row in zip(breaks, table.tolist()):
        eff, bias, rest = direct_state(events, tb, 1.87)
        assert row == [*eff, *bias, *rest], tb  # floats: exact equality
    injector = FaultInjector(InjectorParams(events=json.dumps(raw), mass0=1.87))
    for t in np.linspace(0.0, 7.0, 97):  # from the start time on
        eff, bias, rest = injector.active(float(t))
        assert (eff, bias, rest) == direct_state(events, float(t) + 1e-9, 1.87)


def test_the_table_refuses_a_mass_that_a_later_event_makes_non_positive():
    events = parse_events(
        [
            {"time": 1.0, "target": "mass", "action": "set", "value": 0.5},
            {"time": 2.0, "until": 3.0, "target": "mass", "action": "add", "value": -0.6},
        ]
    )
    with pytest.raises(ValueError, match=r"mass non-positive \(-0.09\d* kg\) at t=2.0 s"):
        event_table(events, 1.87)
    with pytest.raises(ValueError, match="mass0 must be a finite positive mass"):
        event_table([], math.inf)


def test_the_table_refuses_values_that_overflow():
    events = parse_events(
        [{"time": 1.0, "target": "d_x", "action": "add", "value": 1.7e308} for _ in range(2)]
    )
    with pytest.raises(ValueError, match="d_x non-finite at t=1.0 s"):
        event_table(events, 1.87)


# -- the per-event metrics against a direct scan of every window -------------------------
def direct_recovery(df: pd.DataFrame, events, band: float) -> list[dict]:
    """Per event, the window [t_e, next event or segment start) scanned row by row."""
    t = df["time"].to_numpy()
    tol = 1e-6 * float((t[-1] - t[0]) / (len(t) - 1))
    err = {
        a: df[f"plant.{a}"].to_numpy() - df[f"reference.{a}_ref"].to_numpy()
        for a in ("x", "y", "z")
    }
    ref = df[[f"reference.{a}_ref" for a in ("x", "y", "z", "psi")]].to_numpy()
    starts = [t[i] for i in range(1, len(t)) if np.any(np.abs(ref[i] - ref[i - 1]) > 1e-9)]
    ev = metrics.normalise_events(events)
    stops = starts + [te for te, _ in ev]
    out = []
    for te, _ in ev:
        rows = [i for i in range(len(t)) if t[i] >= te - tol]
        if not rows:
            out.append(None)
            continue
        later = [s for s in stops if s > te + tol]
        end = min(later) if later else math.inf
        win = [i for i in rows if t[i] < end - tol] or rows[:1]
        # a NaN on any axis makes the row's error NaN (outside the band)
        e_inf = [
            math.nan
            if any(math.isnan(err[a][i]) for a in err)
            else max(abs(err[a][i]) for a in err)
            for i in win
        ]
        peak = max((v for v in e_inf if not math.isnan(v)), default=math.nan)
        bad = [k for k, v in enumerate(e_inf) if not v <= band]
        if not bad:
            rec = 0.0
        elif bad[-1] == len(win) - 1:
            rec = None
        else:
            rec = float(t[win[bad[-1] + 1]] - te)
        first = next((i for i, v in zip(win, e_inf) if v == peak), None)
        out.append((peak, float(t[first]) if first is not None else None, rec))
    return out


@pytest.mark.parametrize("seed", range(8))
def test_recovery_times_equal_a_direct_scan(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 300))
    t = np.arange(n) * 0.01
    df = pd.DataFrame({"time": t})
    for k, a in enumerate(("x", "y", "z", "psi")):
        ref = np.where(t >= 1.0, 1.0 + k, 0.0)
        df[f"reference.{a}_ref"] = ref
        y = ref + rng.normal(0, 0.1, n)
        y[rng.integers(0, n, 2)] = np.nan
        df[f"plant.{a}"] = np.round(y, 1)  # ties in the peak
    times = np.round(rng.uniform(-0.05, n * 0.012, int(rng.integers(1, 60))), 3)
    events = [(float(x), f"e{i % 3}") for i, x in enumerate(times)]
    got = metrics.recovery_times(df, events, 0.1)
    want = direct_recovery(df, events, 0.1)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        if w is None:
            assert g["peak_inf"] is None and g["recovery_time"] is None
            continue
        peak, peak_time, rec = w
        assert g["peak_inf"] == (None if math.isnan(peak) else peak)  # JSON-safe: NaN is None
        assert g["peak_time"] == (peak_time if not math.isnan(peak) else None)
        assert g["recovery_time"] == rec and g["recovered"] == (rec is not None)


def test_merged_events_keep_each_label_once_in_order():
    ev = [(1.0, "a"), (1.0 + 1e-10, "b"), (1.0, "a"), (2.0, "c + d"), (2.0, "d"), (2.0, "e")]
    assert metrics.normalise_events(ev) == [(1.0, "a + b"), (2.0, "c + d + e")]


@pytest.mark.parametrize("seed", range(6))
def test_check_events_refuses_exactly_what_the_table_refuses(seed):
    rng = random.Random(100 + seed)
    raw = random_events(rng, 80, 0.25, ["mass", "d_x", "rotor1"])
    for e in raw:  # mass adds big enough to go negative now and then
        if e["target"] == "mass" and e["action"] == "add":
            e["value"] = rng.uniform(-1.5 if seed % 2 else -0.05, 0.5)
    events = parse_events(raw)
    try:
        event_table(events, 1.87)
        expected = None
    except ValueError as e:
        expected = str(e)
    try:
        check_events(events, 1.87)
        got = None
    except ValueError as e:
        got = str(e)
    assert got == expected
