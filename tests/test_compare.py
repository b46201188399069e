"""The SOSMC tracks the nominal scenario; compare writes both reports, every cell filled."""

from __future__ import annotations

import re

import pandas as pd
import pytest

from orchestration.cli import main

pytestmark = pytest.mark.integration


def test_sosmc_tracks_nominal_through_the_fmus(fmu_dir, tmp_path):
    from test_cli import eos_errors

    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--controller",
                "sosmc",
                "--scenario",
                "nominal",
                "--out",
                str(out),
                "--fmu-dir",
                str(fmu_dir),
                "--no-plots",
            ]
        )
        == 0
    )
    err = eos_errors(pd.read_parquet(out / "timeseries.parquet"))
    assert err.max() < 0.2, err


def test_compare_writes_both_reports_with_every_metric_filled(fmu_dir, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert (
        main(
            [
                "compare",
                "--scenario",
                "nominal",
                "--controllers",
                "qanftc,sosmc,pid",
                "--out",
                str(out),
                "--fmu-dir",
                str(fmu_dir),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert printed.count("completed") >= 3
    md = (out / "report.md").read_text()
    htm = (out / "report.html").read_text()
    for name in ("QANFTC", "SOSMC", "PID"):
        assert f"- **{name}**: completed; best: " in md and "worst: " in md
    tables = [t for t in md.split("\n\n") if t.startswith("| ")]
    # outcome, tracking, effort, thrust, per segment (2), steps, events
    assert len(tables) == 8
    unitless = {
        "controller",
        "outcome",
        "tracking",
        "segment",
        "axis",
        "event",
        "with a reference step",
    }
    for t in tables:
        lines = t.strip().splitlines()
        head = [c.strip() for c in lines[0].strip("|").split("|")]
        assert all("[" in h or h in unitless for h in head), head  # every figure has a unit
        assert len(head) <= 13  # split by topic: no table runs off the page
        for line in lines[2:]:
            cells = [c.strip() for c in line.strip("|").split("|")]
            assert len(cells) == len(head)
            assert all(c and c != "n/a" for c in cells), line
    overall = tables[0].splitlines()
    assert len(overall) == 2 + 3
    for fig in ("fig1_positions", "fig2_controls", "fig3_trajectory_3d", "angles", "thrusts"):
        assert (out / f"{fig}.png").stat().st_size > 10_000
        assert f"({fig}.png)" in md
    assert htm.count("<table>") == 8 and htm.count("data:image/png;base64,") == 5
    assert re.search(r"<li><b>SOSMC</b>: completed", htm)
    for name in ("QANFTC", "SOSMC", "PID"):
        assert (out / name / "summary.json").exists() and (
            out / name / "timeseries.parquet"
        ).exists()


def test_compare_refuses_an_incompatible_controller(mock_fmus, fmu_dir, tmp_path, capsys):
    code = main(
        [
            "compare",
            "--controllers",
            f"qanftc,{mock_fmus['Pass']}",
            "--out",
            str(tmp_path / "c"),
            "--fmu-dir",
            str(fmu_dir),
        ]
    )
    assert code == 2
    assert "does not honour the controller port contract" in capsys.readouterr().err
