"""``benchmarks/bench_peers.py`` runs end to end on a short horizon and writes its outputs.

No timing is asserted: only that every variant is present in the JSON (measured, or with
the reason it is unavailable), that the trajectory checks ran, and that the chart exists.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "bench_peers.py"
VARIANTS = (
    "in_process", "fmi_gs", "fmi_jacobi", "cli_run", "cli_run_inprocess", "container",
    "libcosim", "ecos",
)  # fmt: skip


def test_bench_peers_writes_json_with_every_variant_and_a_chart(fmu_dir, tmp_path):
    out = tmp_path / "bench_peers.json"
    cmd = [sys.executable, str(SCRIPT), "--stop-time", "0.2", "--rounds", "1", "--no-growth"]
    cmd += ["--fmu-dir", str(fmu_dir), "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    result = json.loads(out.read_text())
    assert set(result["variants"]) == set(VARIANTS)
    for name, v in result["variants"].items():
        if v["available"]:
            assert v["median_us"] > 0 and v["min_us"] <= v["median_us"] <= v["max_us"], name
            assert v["rt_factor"] > 0 and v["steps"] == 200, name
        else:
            assert v["unavailable"], name
    for name in ("in_process", "fmi_gs", "fmi_jacobi", "cli_run", "cli_run_inprocess"):
        assert result["variants"][name]["available"], result["variants"][name]
    assert result["variants"]["container"]["available"], result["variants"]["container"]
    for name in ("in_process", "cli_run", "cli_run_inprocess", "container"):  # bitwise, GS
        assert result["checks"][name]["passed"], result["checks"][name]
    for name in ("libcosim", "ecos"):
        c = result["checks"][name]
        assert c["passed"] if c["checked"] else not result["variants"][name]["available"], c
    assert "growth" not in result
    png = out.with_suffix(".png")
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
