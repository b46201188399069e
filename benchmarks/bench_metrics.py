"""Benchmark: the metrics of one run (``metrics.summarize``) on a 200 001-row table.

Usage: ``python benchmarks/bench_metrics.py [--rows 200001] [--rounds 5]``

The table is the paper-like synthetic run of the metric tests (every column group, 70 s).
Reports the median and the spread of the wall time [s] over the rounds; the goal is
under 1 s, so that a summary never costs a noticeable part of a 70 s flight at 1 ms.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestration import metrics as M  # noqa: E402


def _tables():
    spec = importlib.util.spec_from_file_location(
        "_metric_tables", ROOT / "tests" / "test_metrics.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=200_001)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    tables = _tables()
    t = tables.grid(70.0, 70.0 / (args.rows - 1))
    df = tables.full_run(t)
    M.summarize(df.iloc[:1000], tables.PAPER_EVENTS)  # warm-up
    times = []
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        M.summarize(df, tables.PAPER_EVENTS)
        times.append(time.perf_counter() - t0)
    out = {
        "rows": len(df),
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "goal_s": 1.0,
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
