"""Metrics and plots on synthetic runs with analytic answers (orchestration.metrics/plots)."""

from __future__ import annotations

import inspect
import json
import math

import numpy as np
import pandas as pd
import pytest

from components.plant_fmu.ports import STATES
from orchestration import metrics as M
from orchestration import plots as P

PAPER_EVENTS = [
    (25.0, "rotors 1, 3 LOE"),
    (40.0, "payload drop"),
    (50.0, "rotors 2, 4 LOE"),
    (50.0, "torques 1 N m"),
]


# --------------------------------------------------------------------------- builders
def grid(T: float, h: float) -> np.ndarray:
    """t = k h, as the master records it."""
    return np.arange(int(round(T / h)) + 1) * h


def paper_reference(t: np.ndarray) -> dict[str, np.ndarray]:
    """Table 3 set-points."""
    x = np.select([t < 10, t < 20, t < 30, t < 40, t < 50], [6, 3, 3, 6, 6], 6.0)
    y = np.select([t < 10, t < 20, t < 30, t < 40, t < 50], [6, 6, 3, 3, 6], 6.0)
    return {"x": x, "y": y, "z": np.where(t < 50, 6.0, 0.0), "psi": np.where(t < 50, 0.5, 0.0)}


def make_df(t, ref, plant=None, **extra) -> pd.DataFrame:
    """Result table; plant axes default to perfect tracking, other states to 0."""
    plant = dict(plant or {})
    cols = {"time": t}
    for a in M.AXES:
        cols[f"reference.{a}_ref"] = np.broadcast_to(np.asarray(ref[a], float), t.shape).copy()
    for s in STATES:
        if s in plant:
            cols[f"plant.{s}"] = np.asarray(plant[s], float)
        elif s in M.AXES:
            cols[f"plant.{s}"] = cols[f"reference.{s}_ref"].copy()
        else:
            cols[f"plant.{s}"] = np.zeros_like(t)
    cols.update({k.replace("__", "."): np.asarray(v, float) for k, v in extra.items()})
    return pd.DataFrame(cols)


def second_order(t, t0, y0, r, zeta, wn):
    """Underdamped unit-gain step response from y0 to r starting at t0 (at rest)."""
    s = np.clip(t - t0, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    env = np.exp(-zeta * wn * s)
    return r - (r - y0) * env * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * s))


def full_run(t, seed=0) -> pd.DataFrame:
    """A paper-like run with every column group (for the summary and the plots)."""
    rng = np.random.default_rng(seed)
    ref = paper_reference(t)
    plant = {}
    for a, zeta, wn in (("x", 0.7, 1.5), ("y", 0.7, 1.5), ("z", 0.8, 3.0), ("psi", 0.9, 4.0)):
        y = np.zeros_like(t)
        r = ref[a]
        starts = np.concatenate(([0], np.flatnonzero(np.diff(r)) + 1))
        prev = 0.0
        for i0 in starts:
            seg = t >= t[i0]
            y[seg] = second_order(t[seg], t[i0], prev, r[i0], zeta, wn)
            prev = r[i0]
        plant[a] = y
    plant["x"] = plant["x"] + np.where(t >= 25, 0.3 * np.exp(-(t - 25) / 0.5), 0.0)
    plant["phi"] = 0.02 * np.sin(t)
    plant["theta"] = -0.02 * np.sin(t)
    extra = {}
    for i in range(1, 5):
        extra[f"controller__u{i}"] = 18.0 * (i == 1) + rng.normal(0, 0.5, t.size)
        extra[f"controller__F{i}_cmd"] = (
            4.6 + np.where(t >= 50, -7.0, 0.0) + rng.normal(0, 0.2, t.size)
        )
        extra[f"injector__F{i}"] = extra[f"controller__F{i}_cmd"] * np.where(t >= 25, 0.75, 1.0)
    extra["controller__phi_ref"] = 0.03 * np.sin(t)
    extra["controller__theta_ref"] = -0.03 * np.sin(t)
    extra["controller__diag__eta1_x"] = np.sqrt(t)
    return make_df(t, ref, plant, **extra)


# --------------------------------------------------------------------------- segments
def test_segments_paper_schedule():
    t = grid(70.0, 0.01)
    df = make_df(t, paper_reference(t))
    seg = M.segments(df)
    assert np.allclose(seg, [(0, 10), (10, 20), (20, 30), (30, 40), (40, 50), (50, 70)])


def test_segments_detected_from_data_not_assumed():
    t = grid(10.0, 0.01)
    ref = {
        "x": np.where(t < 3.37, 1.0, 2.0),
        "y": 0.0,
        "z": 1.0,
        "psi": np.where(t < 7.0, 0.0, 0.2),
    }
    assert np.allclose(M.segments(make_df(t, ref)), [(0, 3.37), (3.37, 7.0), (7.0, 10.0)])
    const = {"x": 1.0, "y": 0.0, "z": 1.0, "psi": 0.0}
    assert np.allclose(M.segments(make_df(t, const)), [(0, 10.0)])


def test_missing_column_is_named():
    t = grid(1.0, 0.1)
    df = make_df(t, {"x": 0.0, "y": 0.0, "z": 0.0, "psi": 0.0}).drop(columns="plant.z")
    with pytest.raises(M.MetricsError, match="plant.z"):
        M.tracking_metrics(df)


# --------------------------------------------------------------------------- tracking
def test_tracking_rmse_constant_and_sine_errors():
    h = 0.001
    t = grid(70.0, h)
    ref = paper_reference(t)
    a = 0.3
    plant = {
        "x": ref["x"] + 0.2,  # constant error
        "y": ref["y"] + a * np.sin(2 * np.pi * t / 0.5),  # whole periods per segment
        "psi": ref["psi"] + 2 * np.pi + 0.05,
    }  # wraps to 0.05 rad
    m = M.tracking_metrics(make_df(t, ref, plant))
    ov = m["overall"]
    assert ov["x"]["rmse"] == pytest.approx(0.2, rel=1e-12)
    assert ov["x"]["max_abs"] == pytest.approx(0.2, rel=1e-12)
    assert ov["y"]["rmse"] == pytest.approx(a / math.sqrt(2), rel=1e-3)
    assert ov["y"]["max_abs"] == pytest.approx(a, rel=1e-6)
    assert ov["z"]["rmse"] == 0.0 and ov["z"]["max_abs"] == 0.0
    assert ov["psi"]["rmse"] == pytest.approx(0.05, rel=1e-9)
    assert len(m["segments"]) == 6
    for seg in m["segments"]:
        assert seg["x"]["rmse"] == pytest.approx(0.2, rel=1e-12)
        assert seg["y"]["rmse"] == pytest.approx(a / math.sqrt(2), rel=1e-3)
        assert seg["psi"]["max_abs"] == pytest.approx(0.05, rel=1e-9)


def test_tracking_per_segment_values_differ():
    t = grid(70.0, 0.01)
    ref = paper_reference(t)
    k = np.searchsorted([10, 20, 30, 40, 50], t, side="right")  # segment number 0..5
    m = M.tracking_metrics(make_df(t, ref, {"z": ref["z"] - 0.1 * k}))
    assert [s["z"]["rmse"] for s in m["segments"]] == pytest.approx([0.1 * i for i in range(6)])
    assert m["overall"]["z"]["max_abs"] == pytest.approx(0.5)


def test_end_of_segment_window_edges():
    h = 0.01
    t = grid(70.0, h)
    ref = paper_reference(t)
    ends = np.array([10, 20, 30, 40, 50, 70.0])
    k = np.searchsorted([10, 20, 30, 40, 50], t, side="right")
    ex = np.full_like(t, 0.5)
    te = ends[k]
    in_window = t >= te - 1.0 - 1e-9
    ex[in_window] = 0.01 * (k[in_window] + 1)
    ey = np.zeros_like(t)
    ey[np.isclose(t, te - 1.0 - h)] = 9.0  # one sample before the window: excluded
    ey[np.isclose(t, te - 1.0)] = 0.02  # first sample of the window: included
    epsi = np.where(in_window, 2 * np.pi - 0.03, 0.0)  # wraps to -0.03 rad
    df = make_df(t, ref, {"x": ref["x"] + ex, "y": ref["y"] + ey, "psi": ref["psi"] + epsi})
    rows = M.end_of_segment_errors(df, window=1.0)
    assert [r["t_end"] for r in rows] == pytest.approx(list(ends))
    assert [r["x"] for r in rows] == pytest.approx([0.01 * (i + 1) for i in range(6)])
    assert [r["y"] for r in rows] == pytest.approx([0.02] * 6)
    assert [r["psi"] for r in rows] == pytest.approx([0.03] * 6, rel=1e-9)
    assert [r["pos"] for r in rows] == pytest.approx([max(0.01 * (i + 1), 0.02) for i in range(6)])
    assert rows[0]["window_start"] == pytest.approx(9.0)


# --------------------------------------------------------------------------- steps
def test_step_first_order_settling_is_analytic():
    h, tau = 0.001, 0.7
    t = grid(20.0, h)
    ref = {"x": np.where(t < 10, 6.0, 3.0), "y": 0.0, "z": 1.0, "psi": 0.0}
    x = np.where(t < 10, 6.0, 3.0 + 3.0 * np.exp(-(t - 10) / tau))
    steps = M.step_metrics(make_df(t, ref, {"x": x}))
    assert len(steps) == 1  # only x steps (the others start on target)
    s = steps[0]
    assert s["axis"] == "x"
    assert (s["t_step"], s["from"], s["to"], s["size"]) == pytest.approx((10.0, 6.0, 3.0, -3.0))
    assert s["overshoot_pct"] == 0.0 and s["peak_time"] is None
    assert s["settling_time_rel"] == pytest.approx(tau * math.log(50), abs=h)  # 2 % of 3 m
    assert s["settling_time_abs"] == pytest.approx(tau * math.log(30), abs=h)  # 0.1 m


@pytest.mark.parametrize("zeta", [0.2, 0.45, 0.7])
def test_step_second_order_overshoot_is_analytic(zeta):
    h, wn = 0.001, 2.0
    t = grid(30.0, h)
    ref = {"x": 0.0, "y": 0.0, "z": np.where(t < 10, 6.0, 2.0), "psi": 0.0}
    z = np.where(t < 10, 6.0, second_order(t, 10.0, 6.0, 2.0, zeta, wn))  # downward step
    (s,) = M.step_metrics(make_df(t, ref, {"z": z}))
    mp = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert s["overshoot_pct"] == pytest.approx(mp, rel=1e-5)
    assert s["peak_time"] == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), abs=h)
    # settling: an independent check of the definition on a 10x finer analytic grid
    for key, band in (("settling_time_rel", 0.02 * 4.0), ("settling_time_abs", 0.1)):
        ts = s[key]
        fine = np.arange(10.0 + ts, 30.0, h / 10)
        dev = np.abs(second_order(fine, 10.0, 6.0, 2.0, zeta, wn) - 2.0)
        assert dev.max() <= band * (1 + 1e-3)
        before = abs(second_order(np.array([10.0 + ts - h]), 10.0, 6.0, 2.0, zeta, wn)[0] - 2.0)
        assert before > band
        # and the textbook envelope bound
        assert ts <= math.log(4.0 / (band * math.sqrt(1 - zeta**2))) / (zeta * wn) + h


def test_step_take_off_from_initial_state_and_yaw_step():
    h = 0.001
    t = grid(20.0, h)
    ref = {"x": 0.0, "y": 0.0, "z": 6.0, "psi": np.where(t < 10, 0.5, 0.0)}
    z = 6.0 * (1 - np.exp(-t / 0.5))
    psi = np.where(t < 10, 0.5 * (1 - np.exp(-t / 0.2)), 0.5 * np.exp(-(t - 10) / 0.2))
    steps = M.step_metrics(make_df(t, ref, {"z": z, "psi": psi}))
    got = {(s["t_step"], s["axis"]): s for s in steps}
    assert set(got) == {(0.0, "z"), (0.0, "psi"), (10.0, "psi")}
    assert got[(0.0, "z")]["from"] == 0.0 and got[(0.0, "z")]["size"] == 6.0
    assert got[(0.0, "z")]["settling_time_rel"] == pytest.approx(0.5 * math.log(50), abs=h)
    assert got[(10.0, "psi")]["size"] == pytest.approx(-0.5)
    assert got[(10.0, "psi")]["settling_time_rel"] == pytest.approx(0.2 * math.log(50), abs=h)
    assert got[(10.0, "psi")]["settling_time_abs"] == pytest.approx(0.2 * math.log(5), abs=h)


def test_step_window_closed_by_event_and_unsettled_is_none():
    h, tau = 0.001, 0.5
    t = grid(20.0, h)
    ref = {"x": np.where(t < 10, 0.0, 1.0), "y": 0.0, "z": 0.0, "psi": 0.0}
    x = np.where(t < 10, 0.0, 1 - np.exp(-(t - 10) / tau))
    x = x + np.where(t >= 15, 0.5, 0.0)  # a fault at 15 s never recovered
    df = make_df(t, ref, {"x": x})
    (no_ev,) = M.step_metrics(df)
    assert no_ev["settling_time_rel"] is None and no_ev["settling_time_abs"] is None
    assert no_ev["overshoot_pct"] == pytest.approx(50.0, rel=1e-3)
    (ev,) = M.step_metrics(df, events=[15.0])
    assert ev["window_end"] == pytest.approx(15.0)
    assert ev["settling_time_rel"] == pytest.approx(tau * math.log(50), abs=h)
    assert ev["overshoot_pct"] == 0.0


# --------------------------------------------------------------------------- recovery
def test_recovery_times_known_reentry():
    h, tau = 0.001, 0.8
    t = grid(70.0, h)
    ref = paper_reference(t)
    ex = np.where((t >= 25) & (t < 30), 0.5 * np.exp(-(t - 25) / tau), 0.0)  # re-enters
    ey = np.where((t >= 25.5) & (t < 26.0), -0.15, 0.0)  # y leaves later, shorter
    ez = np.where(t >= 50, 0.3, 0.0)  # never recovers after 50 s
    df = make_df(t, ref, {"x": ref["x"] + ex, "y": ref["y"] + ey, "z": ref["z"] + ez})
    rec = M.recovery_times(df, PAPER_EVENTS, band=0.1)
    assert [r["time"] for r in rec] == [25.0, 40.0, 50.0]
    assert rec[2]["label"] == "rotors 2, 4 LOE + torques 1 N m"
    r25, r40, r50 = rec
    assert r25["window_end"] == pytest.approx(30.0)
    assert r25["recovery_time"] == pytest.approx(tau * math.log(5), abs=h)  # 0.5 e^-s/tau = 0.1
    assert r25["peak_abs"]["x"] == pytest.approx(0.5)
    assert r25["peak_abs"]["y"] == pytest.approx(0.15)
    assert r25["peak_inf"] == pytest.approx(0.5)
    assert r25["peak_time"] == pytest.approx(25.0)
    assert r25["left_band"] and r25["recovered"]
    assert r40["recovery_time"] == 0.0 and not r40["left_band"] and r40["recovered"]
    assert r40["window_end"] == pytest.approx(50.0)
    assert r50["recovery_time"] is None and not r50["recovered"]
    assert r50["peak_abs"]["z"] == pytest.approx(0.3)
    assert r50["window_end"] == pytest.approx(70.0)


def test_recovery_is_max_over_axes_and_window_ends_at_segment_change():
    h = 0.001
    t = grid(40.0, h)
    ref = paper_reference(t)
    ex = np.where((t >= 22) & (t < 23), 0.4, 0.0)
    ey = np.where((t >= 22) & (t < 24.25), -0.2, 0.0)  # the later axis decides
    ez = np.where((t >= 26) & (t < 30.5), 0.2, 0.0)  # still out when x_ref steps at 30
    df = make_df(t, ref, {"x": ref["x"] + ex, "y": ref["y"] + ey, "z": ref["z"] + ez})
    r22, r26 = M.recovery_times(df, [22.0, 26.0])
    assert r22["window_end"] == pytest.approx(26.0)  # closed by the next event
    assert r22["recovery_time"] == pytest.approx(2.25, abs=h)
    assert r22["peak_norm"] == pytest.approx(math.hypot(0.4, 0.2))
    assert r26["window_end"] == pytest.approx(30.0)  # closed by the segment change
    assert r26["recovery_time"] is None


def test_recovery_nan_counts_as_outside_and_event_after_data():
    h = 0.01
    t = grid(10.0, h)
    ref = {"x": 1.0, "y": 1.0, "z": 1.0, "psi": 0.0}
    x = np.where(t >= 8.0, np.nan, 1.0)
    r5, r12 = M.recovery_times(make_df(t, ref, {"x": x}), [5.0, 12.0])
    assert r5["recovery_time"] is None and r5["left_band"]
    assert r12["window_end"] is None and r12["recovered"] is False


# --------------------------------------------------------------------------- effort
def test_control_effort_triangle_wave():
    h, A, period, T = 0.001, 2.5, 0.5, 20.0
    t = grid(T, h)
    tri = A * (4 * np.abs(((t / period - 0.25) % 1.0) - 0.5) - 1)  # -A..A, vertices on grid
    ref = {"x": np.where(t < 10, 0.0, 1.0), "y": 0.0, "z": 0.0, "psi": 0.0}
    u4 = np.where(t < 10, 1.0, 3.0)  # one jump of 2 at 10 s
    df = make_df(
        t,
        ref,
        controller__u1=np.full_like(t, 7.0),
        controller__u2=tri,
        controller__u3=np.zeros_like(t),
        controller__u4=u4,
    )
    eff = M.control_effort(df, h)
    o = eff["overall"]
    n_periods = T / period
    assert o["u2"]["total_variation"] == pytest.approx(4 * A * n_periods, rel=1e-9)
    assert o["u2"]["peak_abs"] == pytest.approx(A, rel=1e-12)
    assert o["u2"]["integral_u2"] == pytest.approx(A**2 * T / 3, rel=1e-3)
    assert o["u2"]["tv_rate"] == pytest.approx(4 * A / period, rel=1e-9)
    assert o["u1"]["integral_u2"] == pytest.approx(49.0 * T, rel=1e-9)  # ZOH: exact
    assert o["u1"]["total_variation"] == 0.0
    assert o["u3"]["integral_u2"] == 0.0 and o["u3"]["peak_abs"] == 0.0
    s0, s1 = eff["segments"]
    assert (s0["u4"]["total_variation"], s1["u4"]["total_variation"]) == (0.0, 2.0)
    assert s0["u4"]["integral_u2"] == pytest.approx(10.0, rel=1e-9)
    assert s1["u4"]["integral_u2"] == pytest.approx(90.0, rel=1e-9)
    for k in ("integral_u2", "total_variation"):
        assert s0["u2"][k] + s1["u2"][k] == pytest.approx(o["u2"][k], rel=1e-12)
    assert M.control_effort(df)["h"] == pytest.approx(h, rel=1e-9)  # inferred


def test_thrust_extremes_and_negative_time():
    h = 0.001
    t = grid(10.0, h)
    ref = {"x": 0.0, "y": 0.0, "z": 0.0, "psi": 0.0}
    f1 = np.sin(2 * np.pi * t / 4.0)  # min -1 at 3 s, max 1 at 1 s, < 0 on (2,4), (6,8)
    cols = {f"injector__F{i}": f1 * i for i in range(1, 5)}
    cols.update({f"controller__F{i}_cmd": f1 + 5 for i in range(1, 5)})
    th = M.thrust_extremes(make_df(t, ref, **cols))
    e = th["effective"]
    assert e["F1"]["min"] == pytest.approx(-1.0) and e["F1"]["t_min"] == pytest.approx(3.0)
    assert e["F1"]["max"] == pytest.approx(1.0) and e["F1"]["t_max"] == pytest.approx(1.0)
    assert e["F1"]["time_negative"] == pytest.approx(4.0, abs=2 * h)
    assert (e["min"], e["max"]) == pytest.approx((-4.0, 4.0))
    assert th["commanded"]["min"] == pytest.approx(4.0)
    assert th["commanded"]["F2_cmd"]["time_negative"] == 0.0


# --------------------------------------------------------------------------- summary
def test_normalise_events_formats():
    class Ev:
        def __init__(self, time, label):
            self.time, self.label = time, label

    got = M.normalise_events([50, (25, "a"), {"time": 40, "label": "b"}, Ev(50, "c"), {"t": 25.0}])
    assert got == [(25.0, "a + t=25 s"), (40.0, "b"), (50.0, "t=50 s + c")]
    assert M.normalise_events({"drop": 40}) == [(40.0, "drop")]
    assert M.normalise_events(None) == []
    with pytest.raises(M.MetricsError):
        M.normalise_events(["soon"])


def test_summarize_is_json_and_complete():
    t = grid(70.0, 0.001)
    df = full_run(t)
    s = M.summarize(df, PAPER_EVENTS)
    text = json.dumps(s, allow_nan=False)
    assert json.loads(text) == s
    assert set(s) == {
        "data",
        "events",
        "segments",
        "headline",
        "end_of_segment",
        "tracking",
        "steps",
        "recovery",
        "control_effort",
        "thrust",
        "diagnostics",
    }
    assert s["data"]["rows"] == t.size and s["data"]["h"] == pytest.approx(0.001)
    assert len(s["segments"]) == 6 and s["segments"][5]["reference"]["z"] == 0.0
    assert [e["time"] for e in s["events"]] == [25.0, 40.0, 50.0]
    assert s["recovery"]["events"][0]["recovery_time"] == pytest.approx(0.5 * math.log(3), abs=2e-3)
    assert s["headline"]["all_recovered"] is True
    assert s["headline"]["thrust_effective_min"] < 0
    assert s["diagnostics"]["controller.diag.eta1_x"]["final"] == pytest.approx(math.sqrt(70))
    assert {st["axis"] for st in s["steps"]["steps"]} == {"x", "y", "z", "psi"}


def test_summarize_nan_tail_and_missing_optional_groups():
    t = grid(30.0, 0.01)
    df = full_run(t).drop(
        columns=[c for c in full_run(t[:2]).columns if c.startswith(("controller.", "injector."))]
    )
    df.loc[df["time"] >= 27.0, "plant.z"] = np.nan
    s = M.summarize(df, [25.0])
    json.dumps(s, allow_nan=False)
    assert s["data"]["first_nonfinite_time"] == pytest.approx(27.0)
    assert s["control_effort"] is None and s["diagnostics"] is None
    assert s["thrust"] == {"effective": None, "commanded": None}
    assert s["recovery"]["events"][0]["recovered"] is False
    assert s["tracking"]["overall"]["z"]["max_abs"] is not None  # finite part still counted


@pytest.mark.parametrize("module", [M, P])
def test_public_functions_have_numpydoc(module):
    for name in module.__all__:
        obj = getattr(module, name)
        if inspect.isfunction(obj):
            doc = inspect.getdoc(obj) or ""
            assert "Parameters\n----------" in doc, name
            assert "Returns\n-------" in doc, name


# --------------------------------------------------------------------------- plots
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path) -> bool:
    with open(path, "rb") as f:
        head = f.read(8)
    return head == PNG_MAGIC and path.stat().st_size > 10_000


def test_plot_run_single(tmp_path):
    df = full_run(grid(70.0, 0.005))  # 14 001 rows: decimated
    out = P.plot_run(df, tmp_path / "single", PAPER_EVENTS, "QANFTC")
    assert set(out) == {"positions", "angles", "controls", "thrusts", "trajectory_3d"}
    for p in out.values():
        assert p.parent == tmp_path / "single" and _is_png(p)


def test_plot_functions_overlay(tmp_path):
    a = full_run(grid(70.0, 0.01), seed=1)
    b = full_run(grid(70.0, 0.01), seed=2)
    b = b[b["time"] <= 25.3].copy()  # a run that crashed
    b["plant.z"] += 0.5
    runs = {"QANFTC": a, "SOSMC": b}
    for fn in (
        P.plot_positions,
        P.plot_angles,
        P.plot_controls,
        P.plot_thrusts,
        P.plot_trajectory_3d,
    ):
        p = fn(runs, tmp_path / f"{fn.__name__}.png", [25, 40, 50], "overlay")
        assert _is_png(p)
    p = P.plot_trajectory_3d(runs, tmp_path / "panels.png", PAPER_EVENTS, layout="panels")
    assert _is_png(p)
    out = P.plot_run(runs, tmp_path / "cmp", PAPER_EVENTS, "QANFTC vs SOSMC")
    assert len(out) == 5 and all(_is_png(p) for p in out.values())


def test_plot_run_skips_figures_without_columns(tmp_path):
    t = grid(10.0, 0.01)
    df = make_df(t, {"x": 1.0, "y": 1.0, "z": 1.0, "psi": 0.0})
    out = P.plot_run(df, tmp_path, None)
    assert set(out) == {"positions", "angles", "trajectory_3d"}
    with pytest.raises(P.PlotError):
        P.plot_controls(df, tmp_path / "c.png")


def test_decimation_keeps_the_envelope():
    t = grid(100.0, 0.001)
    y = np.sin(2 * np.pi * 37.0 * t) * (1 + t / 100)  # fast chattering, growing
    td, yd = P._decimate(t, y, 5000)
    assert yd.size <= 5002 and td[0] == t[0] and td[-1] == t[-1]
    assert np.all(np.diff(td) > 0)
    assert yd.max() == y.max() and yd.min() == y.min()


def test_robust_y_range_clips_rare_spikes_and_keeps_smooth_signals():
    from matplotlib.figure import Figure

    rng = np.random.default_rng(3)
    t = np.linspace(0, 70, 7001)
    base = 18.0 + rng.normal(0.0, 1.0, t.size)
    spiky = base.copy()
    spiky[[100, 5000]] = [400.0, -180.0]  # two one-sample spikes, as the paper's u1
    for y, clipped in ((spiky, True), (base, False)):
        ax = Figure().subplots()
        ax.plot(t, y)
        P._robust_ylim(ax, [y], "N")
        lo, hi = ax.get_ylim()
        texts = [tx.get_text() for tx in ax.texts]
        if clipped:
            assert lo > 5.0 and hi < 31.0  # the bulk (18 +- 3 sigma) fills the view
            assert texts == ["clipped view: max 400 N, min -180 N"]
            markers = [ln for ln in ax.get_lines() if ln.get_marker() in ("^", "v")]
            assert sorted(ln.get_marker() for ln in markers) == ["^", "v"]
        else:
            assert lo <= y.min() and hi >= y.max() and texts == []
