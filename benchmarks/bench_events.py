"""Benchmark: the cost of a large fault/disturbance event table, load + run.

Usage: ``python benchmarks/bench_events.py [--sizes 1000,8000,50000,200000] [--stop-time 10]
[--controller qanftc] [--plots] [--out FILE]``

For each size N it writes a seeded scenario of N events (JSON; start times uniform over the
flight, every target and action, each event lasting 1-20 ms, small values so that the
vehicle keeps flying), then times ``uavcosim run --scenario FILE --stop-time 10`` as a
user runs it (a fresh process: loading and checking the scenario, building the injector's
event table inside the FMU, the flight, the metrics and ``summary.json``; figures only with
``--plots``). A second, in-process pass splits the same work into its stages. It prints the
wall and CPU times (user + system of that process: the steadier figure on a shared
machine), the growth exponent ``d log(time) / d log(N)`` of the CPU time between
consecutive sizes, over all of them, and of the cost above the smallest size (1: linear;
2: quadratic), and the flight without any event for reference.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from components.fault_fmu.injector import ACTIONS, TARGETS  # noqa: E402
from orchestration.build import DEFAULT_FMU_DIR, ensure_fmus  # noqa: E402
from orchestration.registry import CONTROLLERS, LOOP_MODELS, MODELS  # noqa: E402


def scenario(n: int, stop_time: float, seed: int = 1) -> dict:
    """A scenario of ``n`` short events spread over ``[0, stop_time)``."""
    rng = random.Random(seed)
    events = []
    for _ in range(n):
        target = rng.choice(TARGETS)
        action = rng.choice(ACTIONS[target])
        t = round(rng.uniform(0.0, stop_time), 4)
        if action == "loss":
            value = round(rng.uniform(0.0, 0.05), 4)
        elif target == "mass":
            value = (
                round(rng.uniform(1.5, 2.0), 3)
                if action == "set"
                else round(rng.uniform(-0.01, 0.01), 4)
            )
        else:
            value = round(rng.uniform(-0.05, 0.05), 4)
        until = round(t + rng.uniform(0.001, 0.02), 4)
        events.append(
            {"time": t, "until": until, "target": target, "action": action, "value": value}
        )
    return {"name": f"events-{n}", "events": events}


def cli_run(args: list[str]) -> tuple[float, float]:
    """Wall and CPU time [s] (user + system) of one ``uavcosim`` command in a fresh process
    (raises on failure)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "orchestration.cli", *args], capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"uavcosim {' '.join(args)} failed ({r.returncode}): {r.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def stages(path: Path, fmu_dir: Path, model: str, stop_time: float, out: Path) -> dict:
    """In-process wall times [s] of the stages of one run of the scenario file ``path``."""
    from orchestration.engine.master import simulate
    from orchestration.results import write_summary
    from orchestration.scenario import load_scenario, standard_system

    t0 = time.perf_counter()
    sc = load_scenario(path)
    t1 = time.perf_counter()
    system = standard_system(fmu_dir / MODELS[model].fmu_file, fmu_dir, sc, stop_time=stop_time)
    result = simulate(system)
    t2 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    write_summary(result, system, out, plots=False)
    t3 = time.perf_counter()
    return {
        "load_s": t1 - t0,
        "simulate_s": t2 - t1,
        "loop_s": result.wall_time,
        "summary_s": t3 - t2,
        "outcome": result.outcome.status,
    }


def exponent(sizes: list[int], times: list[float]) -> float:
    """Least-squares slope of log(time) over log(N)."""
    xs, ys = [math.log(n) for n in sizes], [math.log(t) for t in times]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,8000,50000,200000")
    ap.add_argument("--stop-time", type=float, default=10.0)
    ap.add_argument("--controller", default="qanftc", choices=sorted(CONTROLLERS))
    ap.add_argument("--fmu-dir", default=str(ROOT / DEFAULT_FMU_DIR))
    ap.add_argument("--plots", action="store_true", help="draw the figures too")
    ap.add_argument("--no-stages", action="store_true", help="skip the in-process breakdown")
    ap.add_argument("--out", help="write the numbers to this JSON file")
    args = ap.parse_args()

    sizes = [int(s) for s in args.sizes.split(",")]
    model = CONTROLLERS[args.controller]
    fmu_dir = Path(args.fmu_dir)
    ensure_fmus([*LOOP_MODELS, model], fmu_dir, progress=lambda m: print(m, file=sys.stderr))
    rows = []
    with tempfile.TemporaryDirectory(prefix="uavcosim_bench_events_") as tmp:
        common = ["--controller", args.controller, "--stop-time", f"{args.stop_time:g}"]
        common += ["--fmu-dir", str(fmu_dir)] + ([] if args.plots else ["--no-plots"])
        base, base_cpu = cli_run(
            ["run", "--scenario", "nominal", "--out", f"{tmp}/nominal", *common]
        )
        print(f"no events: {base:.2f} s, CPU {base_cpu:.2f} s (the flight alone)")
        for n in sizes:
            path = Path(tmp, f"events-{n}.json")
            path.write_text(json.dumps(scenario(n, args.stop_time), separators=(",", ":")))
            wall, cpu = cli_run(
                ["run", "--scenario", str(path), "--out", f"{tmp}/run-{n}", *common]
            )
            row = {"events": n, "file_mb": path.stat().st_size / 2**20}
            row.update({"cli_s": wall, "cli_cpu_s": cpu})
            if not args.no_stages:
                row.update(stages(path, fmu_dir, model, args.stop_time, Path(tmp, f"st-{n}")))
            rows.append(row)
            detail = "".join(
                f", {k[:-2]} {row[k]:.2f} s"
                for k in ("load_s", "simulate_s", "summary_s")
                if k in row
            )
            print(
                f"{n:>7} events ({row['file_mb']:.1f} MB): {wall:.2f} s, CPU {cpu:.2f} s{detail}",
                flush=True,
            )
    cpu_times = [r["cli_cpu_s"] for r in rows]
    for a, b in zip(rows, rows[1:]):
        k = math.log(b["cli_cpu_s"] / a["cli_cpu_s"]) / math.log(b["events"] / a["events"])
        print(f"growth {a['events']} -> {b['events']}: exponent {k:.2f} (CPU time)")
    if len(rows) > 1:
        print(f"growth exponent overall: {exponent(sizes, cpu_times):.2f} (CPU time)")
    if len(rows) > 2:  # the cost the events add: above the smallest size's run
        over = [t - cpu_times[0] for t in cpu_times[1:]]
        if min(over) > 0:
            print(
                f"growth exponent of the cost above {sizes[0]} events: "
                f"{exponent(sizes[1:], over):.2f} (CPU time)"
            )
    if args.out:
        result = {"no_events_s": base, "no_events_cpu_s": base_cpu, "runs": rows}
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
