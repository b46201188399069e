"""Tracking verdict, partial segments of short runs, and the provenance in summary.json."""

from __future__ import annotations

import hashlib
import json
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from orchestration.errors import UavCosimError
from orchestration.uav.verdict import TrackingRules, tracking_verdict

ROOT = Path(__file__).resolve().parent.parent


def _metrics(segments, events, t_end=70.0):
    return {
        "data": {"t_end": t_end},
        "end_of_segment": {"segments": segments},
        "recovery": {"events": events},
    }


def _seg(ts, te, x=0.01, psi=0.01, partial=False):
    return {
        "t_start": ts,
        "t_end": te,
        "partial": partial,
        "mean": {"x": x, "y": 0.0, "z": 0.0, "psi": psi},
    }


def _ev(t, rec, window_end, at_end=False):
    return {"time": t, "label": "fault", "band": 0.1, "recovery_time": rec,
            "window_end": window_end, "window_at_data_end": at_end}  # fmt: skip


COMPLETED = {"status": "completed"}


def test_a_run_within_every_threshold_is_met():
    m = _metrics([_seg(0, 10), _seg(10, 70)], [_ev(25, 3.0, 40)])
    v = tracking_verdict(COMPLETED, m)
    assert v["status"] == "met" and v["failed"] == [] and v["not_scored"] == []
    assert v["rules"] == {"eos_pos": 0.1, "eos_psi": 0.05, "recovery": 5.0}


@pytest.mark.parametrize(
    "segments, events, fragment",
    [
        ([_seg(0, 10, x=0.1)], [], "segment 0-10 s: mean |e_x| 0.1 m >= 0.1 m"),
        ([_seg(0, 10, psi=0.06)], [], "mean |e_psi| 0.06 rad >= 0.05 rad"),
        ([_seg(0, 70)], [_ev(25, None, 40)], "event at 25 s (fault): not back in the 0.1 m band"),
        ([_seg(0, 70)], [_ev(25, 5.2, 40)], "back in the band after 5.2 s > 5 s"),
    ],
)
def test_each_missed_item_is_named(segments, events, fragment):
    v = tracking_verdict(COMPLETED, _metrics(segments, events))
    assert v["status"] == "missed" and any(fragment in item for item in v["failed"]), v


def test_partial_segments_and_cut_windows_are_not_scored():
    m = _metrics([_seg(0, 10), _seg(10, 10, x=3.0, partial=True)], [_ev(8, None, 10, True)], 10)
    v = tracking_verdict(COMPLETED, m)
    assert v["status"] == "met" and len(v["not_scored"]) == 2
    # a window the data cut after more than the recovery time is scored (and missed)
    m = _metrics([_seg(0, 20)], [_ev(8, None, 20, True)], 20)
    assert tracking_verdict(COMPLETED, m)["status"] == "missed"


def test_a_flight_that_did_not_complete_misses_and_rules_are_checked():
    v = tracking_verdict({"status": "crashed"}, _metrics([_seg(0, 70)], []))
    assert v["status"] == "missed" and "did not complete (crashed)" in v["failed"][0]
    v = tracking_verdict(
        COMPLETED, _metrics([_seg(0, 70, x=0.08)], []), TrackingRules(eos_pos=0.05)
    )
    assert v["status"] == "missed" and v["rules"]["eos_pos"] == 0.05
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(UavCosimError, match="eos_psi"):
            TrackingRules(eos_psi=bad)


# -- the paper's flights (in-process: the same law code as the FMUs) --------------------
@pytest.fixture(scope="module")
def paper_flights():
    from orchestration.app.realistic import in_process_system
    from orchestration.engine.master import simulate
    from orchestration.uav.tracks import PAPER

    out = {}
    for c in ("QANFTC", "SOSMC", "PID"):
        system = in_process_system(c, "paper", 0.001, track=PAPER)
        out[c] = (system, simulate(system))
    return out


@pytest.mark.integration
def test_paper_verdicts(paper_flights):
    """The QANFTC and the PID track the paper's scenario; the SOSMC completes but misses
    (it never re-enters the band after an event and ends about 1.9 m off in x)."""
    from orchestration.results import run_metrics

    verdict = {
        c: tracking_verdict(r.outcome.to_dict(), run_metrics(r.data, s))
        for c, (s, r) in paper_flights.items()
    }
    assert verdict["QANFTC"]["status"] == "met" and verdict["PID"]["status"] == "met"
    sosmc = verdict["SOSMC"]
    assert paper_flights["SOSMC"][1].outcome.status == "completed"
    assert sosmc["status"] == "missed"
    assert sum("not back in the 0.1 m band" in f for f in sosmc["failed"]) == 5
    assert any(f.startswith("segment 50-70 s: mean |e_x| 1.9") for f in sosmc["failed"])


@pytest.mark.integration
@pytest.mark.parametrize("stop", [10.0, 25.0, 70.0])
def test_short_runs_score_only_whole_segments(paper_flights, stop):
    """A run stopped at ``stop`` records the first rows of the full run bit for bit, so its
    headline must be the worst of the full run's segments that end by ``stop``."""
    from orchestration.results import run_metrics

    system, full = paper_flights["QANFTC"]
    t = full.data["time"].to_numpy()
    short = full.data[t <= stop + 1e-9].reset_index(drop=True)
    system.stop_time = stop
    try:
        m = run_metrics(short, system)
    finally:
        system.stop_time = 70.0
    m_full = run_metrics(full.data, system)
    whole = [s for s in m_full["end_of_segment"]["segments"] if s["t_end"] <= stop]
    expected = max(s["pos"] for s in whole)
    assert m["headline"]["end_of_segment_pos_max"] == pytest.approx(expected, rel=0, abs=0)
    # the segment the stop time cut (before its next set-point) is partial, not scored
    partial = m["headline"]["end_of_segment_partial"]
    assert partial == {10.0: [10.0], 25.0: [20.0], 70.0: []}[stop]
    # events at or after the last row are not scored: none at 25 s when the run stops there
    assert [e["time"] for e in m["recovery"]["events"]] == [
        x for x in (15.0, 20.0, 25.0, 40.0, 50.0) if x < stop
    ]
    assert np.isfinite(m["headline"]["end_of_segment_pos_max"])


# -- provenance, through the command line --------------------------------------------
@pytest.mark.integration
def test_summary_provenance_is_present_and_true(fmu_dir, tmp_path):
    from orchestration.cli import main

    scenario = tmp_path / "hover.toml"
    scenario.write_text('name = "hover"\nreferences = [[0, 0, 0, 1, 0]]\n')
    out = tmp_path / "run"
    argv = ["run", "--fmu-dir", str(fmu_dir), "--scenario", str(scenario), "--step", "0.01",
            "--stop-time", "0.5", "--no-plots", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    p = s["provenance"]
    assert p["command"] == ["uavcosim", *argv]
    assert p["uavcosim_version"] == metadata.version("uavcosim")
    if (ROOT / ".git").exists():
        head = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
        )
        assert p["git"]["commit"] == head.stdout.strip()
    assert p["started_utc"] < p["ended_utc"] and p["ended_utc"].endswith("Z")
    assert p["source"]["sha256"] == hashlib.sha256(scenario.read_bytes()).hexdigest()
    ctrl = p["parameters"]["controller"]
    assert ctrl["configuration"] == "robust" and ctrl["c_x"] == 5.0  # defaults, none set
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / "QANFTC.fmu"))
    declared = {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert set(ctrl) == declared
    assert s["tracking"]["status"] in ("met", "missed") and "rules" in s["tracking"]


def test_a_controller_file_is_named_in_the_provenance(fmu_dir, tmp_path):
    """``--controller FILE.py``: the summary names the file and its SHA-256 (the FMU's own
    hash is in ``fmu_sha256``); a project controller has no such entry."""
    from orchestration.cli import main

    assert main(["new", "controller", "my_pd", "--dir", str(tmp_path / "ctrl")]) == 0
    src = tmp_path / "ctrl" / "my_pd.py"
    runs = {}
    for label, controller in (("file", str(src)), ("project", "pid")):
        out = tmp_path / label
        argv = ["run", "--fmu-dir", str(fmu_dir), "--scenario", "nominal", "--step", "0.01",
                "--stop-time", "0.3", "--no-plots", "--controller", controller,
                "--out", str(out)]  # fmt: skip
        assert main(argv) == 0
        runs[label] = json.loads((out / "summary.json").read_text())["provenance"]
    cf = runs["file"]["controller_file"]
    assert cf["path"] == str(src.resolve())
    assert cf["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert "controller_file" not in runs["project"]
