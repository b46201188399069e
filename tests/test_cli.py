"""The command line as a user runs it: end to end through the built FMUs, and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from components.reference_fmu.schedule import TABLE3
from orchestration.cli import main


def eos_errors(df: pd.DataFrame, window=1.0):
    """Max |error| over the last second of every Table 3 segment (oracle: Table 3)."""
    t = df["time"].to_numpy()
    ends = [r[0] for r in TABLE3[1:]] + [t[-1] + 1e-9]
    starts = [r[0] for r in TABLE3]
    out = []
    for (_t0, x, y, z, _psi), t_end in zip(TABLE3, ends):
        sel = (t >= t_end - window - 1e-9) & (t < t_end)
        out.append(
            [
                np.max(np.abs(df[f"plant.{a}"].to_numpy()[sel] - r))
                for a, r in (("x", x), ("y", y), ("z", z))
            ]
        )
    assert len(out) == len(starts)
    return np.array(out)


@pytest.mark.integration
def test_pid_flies_nominal_through_the_built_fmus(fmu_dir, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "--controller",
            "pid",
            "--scenario",
            "nominal",
            "--out",
            str(out),
            "--fmu-dir",
            str(fmu_dir),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "outcome: completed" in printed and str(out) in printed
    for f in (
        "timeseries.parquet",
        "summary.json",
        "positions.png",
        "angles.png",
        "controls.png",
        "thrusts.png",
        "trajectory_3d.png",
    ):
        assert (out / f).exists() and (out / f).stat().st_size > 0, f
    df = pd.read_parquet(out / "timeseries.parquet")
    assert len(df) == 70001 and df["time"].iloc[-1] == pytest.approx(70.0)
    err = eos_errors(df)
    assert err.max() < 0.3, err
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"]["status"] == "completed"
    assert set(s["fmu_sha256"]) == {"reference", "controller", "injector", "plant"}
    assert s["versions"]["fmpy"] and s["configuration"]["experiment"]["step"] == 0.001
    assert s["metrics"]["headline"]["end_of_segment_pos_max"] == pytest.approx(err.max(), rel=1e-6)


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "orchestration.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize(
    "args,msg",
    [
        (["run", "--step", "abc"], "argument --step: expected a positive number of seconds"),
        (["run", "--step", "-0.001"], "argument --step: expected a positive number"),
        (["run", "--controller", "lqr"], "unknown controller 'lqr'"),
        (["run", "--scenario", "nowhere.toml"], "unknown scenario 'nowhere.toml'"),
        (["run", "--system", "missing.toml"], "missing.toml: file not found"),
        (["run", "--algorithm", "rk4"], "invalid choice: 'rk4'"),
    ],
)
def test_user_errors_exit_2_with_one_line(args, msg):
    r = run_cli(*args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_malformed_scenario_file_is_named(tmp_path, capsys, fmu_dir):
    sc = tmp_path / "bad.toml"
    sc.write_text('[[events]]\ntime = 1\ntarget = "rotor1"\naction = "loss"\nvalue = 3\n')
    assert main(["run", "--scenario", str(sc), "--fmu-dir", str(fmu_dir)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(sc) in err and "events[0].value" in err and len(err.splitlines()) == 1


def test_incompatible_controller_fmu_is_refused_with_a_diff(mock_fmus, fmu_dir, capsys):
    code = main(["run", "--controller", str(mock_fmus["Pass"]), "--fmu-dir", str(fmu_dir)])
    assert code == 2
    err = capsys.readouterr().err
    assert "does not honour the controller port contract" in err
    assert "missing   input  x [m]" in err and "extra     input  u" in err


def test_validate_reports_every_fmu(fmu_dir, capsys):
    paths = sorted(str(p) for p in fmu_dir.glob("*.fmu"))
    assert main(["validate", *paths]) == 0
    out = capsys.readouterr().out
    assert out.count(": OK (fmpy: 0 problem(s), contract: 0 difference(s))") == len(paths)


def test_validate_flags_a_non_conforming_fmu(mock_fmus, capsys):
    assert main(["validate", str(mock_fmus["Pass"])]) == 1
    assert "PROBLEMS" in capsys.readouterr().out


@pytest.mark.integration
def test_build_one_model(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path), "Reference"]) == 0
    assert (tmp_path / "Reference.fmu").exists()
    assert "validated: 0 problems" in capsys.readouterr().out


def test_run_with_a_system_file_and_crash_outcome(fall_system, tmp_path, capsys):
    """A system file with zero thrust: the vehicle falls, the run records a crash."""
    sysf = fall_system
    out = tmp_path / "run"
    assert main(["run", "--system", str(sysf), "--out", str(out), "--no-plots"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"]["status"] == "crashed" and "ground impact" in s["outcome"]["reason"]
    df = pd.read_parquet(out / "timeseries.parquet")
    # free fall from 2 m: z crosses -0.2 m after about sqrt(2*2.2/9.81) = 0.67 s
    assert s["outcome"]["time"] == pytest.approx(df["time"].iloc[-1])
    assert 0.6 < s["outcome"]["time"] < 0.75
