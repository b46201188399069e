"""Soak: K consecutive short flights in one process, and the resident memory they leave.

Usage: ``python benchmarks/soak_memory.py [--runs 2000] [--every 100] [--units fmi|in-process]
[--controller qanftc] [--scenario paper] [--step 0.01] [--stop-time 1] [--fmu-dir DIR]
[--out FILE.json]``

Every run is a full ``simulate`` of the standard closed loop through the FMUs (fmpy +
pythonfmu, the units the CLI uses) or, with ``--units in-process``, of the same components
without FMI (which tells the FMI layer's share of any growth from the rest). Each run
streams its rows to a Parquet time series in a temporary folder, as ``uavcosim run`` does. The RSS
(``/proc/self/statm``) is sampled after the first run and every ``--every`` runs, with the
live Python objects, ``sys.path`` and the pooled FMU instances.

Reported (printed, and written as JSON with a PNG of the curve beside it): the RSS curve,
the growth from the first run to the last (the target: <= 20 MB over 2000 runs),
and the growth per run fitted by least squares over the samples from run ``--every`` on.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestration.build import ensure_fmus, in_process  # noqa: E402
from orchestration.engine.master import simulate  # noqa: E402
from orchestration.engine.units import pooled_instances  # noqa: E402
from orchestration.recording import plan_recording  # noqa: E402
from orchestration.registry import CONTROLLERS, LOOP_MODELS, MODELS  # noqa: E402
from orchestration.scenario import get_scenario, standard_system  # noqa: E402

TARGET_MB = 20.0  # the project's target: RSS growth over TARGET_RUNS runs
TARGET_RUNS = 2000


def rss_mb() -> float:
    """Resident set size of this process [MB]."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def fit_slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of ``ys`` over ``xs`` (0 for fewer than two points)."""
    n = len(xs)
    if n < 2:
        return 0.0
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else 0.0


def sample(run: int, t0: float) -> dict:
    gc.collect()
    return {
        "run": run,
        "rss_mb": round(rss_mb(), 3),
        "wall_s": round(time.perf_counter() - t0, 2),
        "python_objects": len(gc.get_objects()),
        "sys_path_entries": len(sys.path),
        "pooled_fmu_instances": pooled_instances(),
    }


def plot(curve: list[dict], title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot([c["run"] for c in curve], [c["rss_mb"] for c in curve], "o-")
    ax.set_xlabel("run")
    ax.set_ylabel("RSS [MB]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=TARGET_RUNS, help="consecutive runs K [2000]")
    ap.add_argument("--every", type=int, default=100, help="sample the RSS every N runs [100]")
    ap.add_argument("--units", choices=("fmi", "in-process"), default="fmi")
    ap.add_argument("--controller", default="qanftc", choices=sorted(CONTROLLERS))
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--step", type=float, default=0.01)
    ap.add_argument("--stop-time", type=float, default=1.0)
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "soak_memory.json"))
    args = ap.parse_args()
    if args.runs < 1 or args.every < 1:
        ap.error("--runs and --every must be positive")

    model = CONTROLLERS[args.controller]
    fmu_dir = Path(args.fmu_dir)
    ensure_fmus([*LOOP_MODELS, model], fmu_dir, progress=lambda m: print(m, file=sys.stderr))
    system = standard_system(
        fmu_dir / MODELS[model].fmu_file,
        fmu_dir,
        get_scenario(args.scenario),
        step=args.step,
        stop_time=args.stop_time,
    )
    if args.units == "in-process":
        system = in_process(system)

    curve = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="uavcosim_soak_") as tmp:
        output = plan_recording(system).output(Path(tmp))  # as `uavcosim run` writes it
        for k in range(1, args.runs + 1):
            r = simulate(system, output=output)
            if r.outcome.status == "error":
                print(f"run {k}: {r.outcome}", file=sys.stderr)
                return 1
            if k == 1 or k % args.every == 0 or k == args.runs:
                curve.append(sample(k, t0))
                c = curve[-1]
                print(
                    f"run {k:5d}: RSS {c['rss_mb']:8.2f} MB  objects {c['python_objects']:7d}  "
                    f"sys.path {c['sys_path_entries']:3d}  pooled {c['pooled_fmu_instances']}  "
                    f"({c['wall_s']:.0f} s)",
                    flush=True,
                )

    base = curve[0]["rss_mb"]
    tail = [c for c in curve if c["run"] >= args.every] or curve
    slope = fit_slope([c["run"] for c in tail], [c["rss_mb"] for c in tail])
    growth = curve[-1]["rss_mb"] - base
    per_run = growth / max(args.runs - 1, 1)
    budget = TARGET_MB * (args.runs - 1) / (TARGET_RUNS - 1)
    result = {
        "units": args.units,
        "controller": model,
        "scenario": args.scenario,
        "step": args.step,
        "stop_time": args.stop_time,
        "runs": args.runs,
        "every": args.every,
        "curve": curve,
        "rss_after_first_run_mb": base,
        "rss_after_last_run_mb": curve[-1]["rss_mb"],
        "growth_mb": round(growth, 3),
        "growth_per_run_kb": round(1024 * per_run, 3),
        "fitted_growth_per_run_kb": round(1024 * slope, 3),
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "target": f"<= {TARGET_MB:g} MB over {TARGET_RUNS} runs ({budget:.2f} MB for these runs)",
        "within_target": growth <= budget,
        "wall_time_s": round(time.perf_counter() - t0, 1),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
    print(
        f"growth over {args.runs} runs: {growth:.2f} MB ({1024 * per_run:.2f} kB per run; "
        f"fitted from run {tail[0]['run']}: {1024 * slope:.2f} kB per run); "
        f"target {result['target']}: {'met' if result['within_target'] else 'NOT met'}"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    png = out.with_suffix(".png")
    plot(
        curve,
        f"{args.runs} runs of {args.stop_time:g} s ({args.units}, {model}): "
        f"{growth:+.2f} MB, fit {1024 * slope:.2f} kB/run",
        png,
    )
    print(f"wrote {out} and {png}")
    return 0 if result["within_target"] else 1


if __name__ == "__main__":
    sys.exit(main())
