"""``benchmarks/bench_realistic.py``: the realistic requirement figures in one run.

Oracles: the in-process engine and the FMUs give the same judged figures (the engines are
bit for bit the same flight); the draw summary counts its flights; the QANFTC meets every
requirement on the track's seed at 10 ms (exit 0); bad input is one line and exit 2.
No timing is asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "bench_realistic.py"


def _run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(SCRIPT), *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout)


@pytest.mark.integration
def test_bench_realistic_gives_the_fmu_figures_in_process(fmu_dir, tmp_path):
    common = ["--steps", "0.01", "--controllers", "qanftc", "--draws", "2", "--workers", "2"]
    before = set(Path(tempfile.gettempdir()).glob("bench_realistic_*"))
    got = {}
    for engine in ("in-process", "fmi"):
        out = tmp_path / f"{engine}.json"
        p = _run(*common, "--engine", engine, "--fmu-dir", str(fmu_dir), "--out", str(out))
        assert p.returncode == 0, p.stderr[-2000:]
        got[engine] = json.loads(out.read_text())
    keys = ("label", "outcome", "eos_mean_worst", "recovery", "thrust_applied", "checks")
    flights = {e: [{k: f[k] for k in keys} for f in r["flights"]] for e, r in got.items()}
    assert flights["in-process"] == flights["fmi"]
    r = got["in-process"]
    assert [f["sensor_seed"] for f in r["flights"]] == [None, 1, 2]
    d = r["draws"]
    assert d["draws"] == 2
    assert d["completed"] == sum(f["checks"]["completed"] for f in r["flights"][1:])
    assert d["all_met"] == sum(f["all_met"] for f in r["flights"][1:])
    lo, hi = d["completed_wilson95"]
    assert 0.0 <= lo <= d["completed"] / 2 <= hi <= 1.0
    assert r["qanftc_track_seed_all_met"] and all(r["flights"][0]["checks"].values())
    assert set(Path(tempfile.gettempdir()).glob("bench_realistic_*")) == before  # cleaned up


def test_bench_realistic_refuses_an_unknown_controller_in_one_line(tmp_path):
    p = _run("--controllers", "qanftc,nope", "--out", str(tmp_path / "x.json"), timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == ["bench_realistic: unknown controller 'nope'"]
    assert not (tmp_path / "x.json").exists()
