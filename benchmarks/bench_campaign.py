"""Benchmark: campaign throughput on 1 and 2 local workers, overhead per case against
``uavcosim run`` of the same case alone, and worker memory over many cases.

Usage::

    python benchmarks/bench_campaign.py [--cases 40] [--stop-time 10] [--step 0.001]
        [--controller qanftc] [--rss-cases 500] [--rss-stop-time 0.5]
        [--recycle-after 100] [--leak-check] [--out FILE]

0. **The machine's ceiling**: a fixed pure-Python workload alone and twice side by side
   (interleaved, 3 rounds): the 2-to-1 ratio two CPU-bound processes can reach here.
1. **Throughput**: one campaign of ``--cases`` single-rotor cases (one rotor, LOE U[0.2, 0.7]
   at a time inside the run) on a LocalCluster of 1 worker, then of 2; cases per minute over
   the whole call (cluster start-up included) and over the flying alone (from the moment the
   cluster is up), and the 2-to-1 ratio.
2. **Overhead**: the first cases flown alone through ``uavcosim run``'s own function in this
   (warm) process, time series CSV included, figures off; and three of them through the
   command line in a fresh process. The overhead is the 1-worker campaign's time per case
   over the warm alone time, minus one.
3. **Memory**: ``--rss-cases`` short cases on 2 workers, recycled after ``--recycle-after``
   cases; each row carries its worker's RSS after the case. With ``--leak-check`` the same
   campaign also runs without recycling, which shows the growth pythonfmu's per-flight leak
   causes.

Prints the numbers and writes them to a JSON file.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestration.app.run import RunRequest, run  # noqa: E402
from orchestration.campaign.api import run_campaign  # noqa: E402
from orchestration.campaign.spec import parse_spec  # noqa: E402
from orchestration.registry import CONTROLLERS  # noqa: E402


def spec(n: int, stop: float, step: float, controller: str, seed: int = 1):
    """A single-rotor campaign of ``n`` cases over ``[0, stop]`` s."""
    data = {
        "name": f"bench-{n}",
        "controllers": [controller],
        "step": step,
        "stop_time": stop,
        "n": n,
        "seed": seed,
        "dimensions": {
            "rotor_set": ["single"],
            "loe": {"uniform": [0.2, 0.7]},
            "fault_time": {"uniform": [0.1 * stop, 0.9 * stop]},
        },
    }
    return parse_spec(data, "<benchmark>")


def campaign(s, workers: int, fmu_dir: Path, recycle: int | None, scratch: Path) -> dict:
    """One campaign: wall time, the time after the cluster is up, and its rows."""
    out = scratch / f"c{workers}-{time.monotonic_ns()}"
    marks: dict[str, float] = {}

    def note(msg: str) -> None:
        if msg.startswith("engine:"):
            marks["up"] = time.perf_counter()

    t0 = time.perf_counter()
    done = run_campaign(
        s, out, workers=workers, progress=False, fmu_dir=fmu_dir, recycle_after=recycle, note=note
    )
    end = time.perf_counter()
    t = done.table
    shutil.rmtree(out)
    return {
        "workers": workers,
        "cases": len(t),
        "errors": int((t["outcome"] == "error").sum()),
        "wall_s": end - t0,
        "flying_s": end - marks.get("up", t0),
        "cases_per_min": 60 * len(t) / (end - t0),
        "cases_per_min_flying": 60 * len(t) / (end - marks.get("up", t0)),
        "task_s_mean": float(t["wall_time"].mean()),
        "table": t,
    }


def alone(s, fmu_dir: Path, scratch: Path, count: int) -> dict:
    """The first ``count`` cases flown alone: warm ``run()`` and three CLI processes."""
    from orchestration.campaign.cases import make_cases, write_cases

    cases = make_cases(s)[:count]
    write_cases(cases, scratch / "alone")
    times = []
    for c in cases:
        req = RunRequest(
            fmu_dir=fmu_dir,
            scenario=str(scratch / "alone" / "cases" / f"{c.case_id}.toml"),
            controller=s.controllers[0],
            step=s.step,
            stop_time=s.stop_time,
            out=scratch / "alone" / c.case_id,
            plots=False,
        )
        t0 = time.perf_counter()
        run(req)
        times.append(time.perf_counter() - t0)
    cli = []
    for c in cases[:3]:
        cmd = [sys.executable, "-m", "orchestration.cli", "run", "--no-plots", "--fmu-dir"]
        cmd += [str(fmu_dir), "--scenario", str(scratch / "alone" / "cases" / f"{c.case_id}.toml")]
        cmd += ["--controller", s.controllers[0], "--step", repr(s.step), "--stop-time"]
        cmd += [repr(s.stop_time), "--out", str(scratch / "alone" / f"cli-{c.case_id}")]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        cli.append(time.perf_counter() - t0)
    return {
        "cases": count,
        "warm_s_mean": sum(times) / len(times),
        "cli_s_mean": sum(cli) / len(cli),
    }


# a fixed pure-Python workload (no numpy, no I/O): what one core does with the interpreter
_WORKLOAD = (
    "import time\n"
    "t0 = time.perf_counter()\n"
    "x = 0.0\n"
    "for i in range(12_000_000):\n"
    "    x = (x + i * 1e-9) * 0.999999\n"
    "print(time.perf_counter() - t0)\n"
)


def machine_scaling(rounds: int = 3) -> dict:
    """How this machine runs two CPU-bound processes at once: the same workload alone and
    twice side by side; ``scaling`` = 2 x (alone time / side-by-side time), the ceiling of
    any 2-to-1 worker ratio here (2.0 on two free cores; less on shared or SMT cores)."""

    def fly(k: int) -> list[float]:
        procs = [
            subprocess.Popen([sys.executable, "-c", _WORKLOAD], stdout=subprocess.PIPE, text=True)
            for _ in range(k)
        ]
        return [float(p.communicate()[0]) for p in procs]

    alone_s, pair_s = [], []
    for _ in range(rounds):  # interleaved, so that a change of load hits both
        alone_s += fly(1)
        pair_s += fly(2)
    a, b = sorted(alone_s)[len(alone_s) // 2], sorted(pair_s)[len(pair_s) // 2]
    return {"alone_s": a, "side_by_side_s": b, "scaling": 2.0 * a / b}


def rss(table) -> dict:
    """Worker memory from the rows: per process its first and last RSS [MB]."""
    by = table.sort_values("worker_cases").groupby("worker_pid")["worker_rss_mb"]
    first, last = by.first(), by.last()
    base = float(first.min())
    return {
        "processes": int(table["worker_pid"].nunique()),
        "rss_first_mb": base,
        "rss_max_mb": float(table["worker_rss_mb"].max()),
        "growth_mb": float(table["worker_rss_mb"].max()) - base,
        "growth_per_case_mb": float(((last - first) / by.count().clip(lower=2).sub(1)).mean()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=40, help="cases of the throughput runs")
    ap.add_argument("--stop-time", type=float, default=10.0, help="[s] of a throughput case")
    ap.add_argument("--step", type=float, default=0.001, help="[s] communication step")
    ap.add_argument("--controller", default="qanftc", choices=sorted(CONTROLLERS))
    ap.add_argument("--alone", type=int, default=5, help="cases flown alone for the overhead")
    ap.add_argument("--rss-cases", type=int, default=500, help="cases of the memory run")
    ap.add_argument("--rss-stop-time", type=float, default=0.5, help="[s] of a memory case")
    ap.add_argument("--recycle-after", type=int, default=None, help="[the engine's default]")
    ap.add_argument("--leak-check", action="store_true", help="memory run without recycling too")
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_campaign.json"))
    args = ap.parse_args()

    from orchestration.campaign.defaults import DEFAULT_RECYCLE_AFTER

    recycle = args.recycle_after or DEFAULT_RECYCLE_AFTER
    fmu_dir = Path(args.fmu_dir)
    s = spec(args.cases, args.stop_time, args.step, args.controller)
    scratch = Path(tempfile.mkdtemp(prefix="uavcosim-bench-"))
    try:
        machine = machine_scaling()
        one = campaign(s, 1, fmu_dir, recycle, scratch)  # builds what is missing first
        two = campaign(s, 2, fmu_dir, recycle, scratch)
        solo = alone(s, fmu_dir, scratch, min(args.alone, args.cases))
        r = spec(args.rss_cases, args.rss_stop_time, args.step, args.controller, seed=2)
        mem = {"recycled": rss(campaign(r, 2, fmu_dir, recycle, scratch)["table"])}
        if args.leak_check:
            mem["not_recycled"] = rss(campaign(r, 2, fmu_dir, None, scratch)["table"])
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    per_case = one["wall_s"] / one["cases"]
    per_case_flying = one["flying_s"] / one["cases"]
    result = {
        "spec": {"cases": args.cases, "stop_time": args.stop_time, "step": args.step},
        "controller": args.controller,
        "throughput": {
            k: {x: v for x, v in d.items() if x != "table"} for k, d in (("1", one), ("2", two))
        },
        "speedup_2_over_1": two["cases_per_min"] / one["cases_per_min"],
        "speedup_2_over_1_flying": two["cases_per_min_flying"] / one["cases_per_min_flying"],
        "machine_scaling": machine,
        "alone": solo,
        "overhead_per_case": per_case / solo["warm_s_mean"] - 1,
        "overhead_per_case_flying": per_case_flying / solo["warm_s_mean"] - 1,
        "memory": {
            "cases": args.rss_cases,
            "stop_time": args.rss_stop_time,
            "recycle_after": recycle,
            **mem,
        },
        "machine": platform.platform(),
        "python": sys.version.split()[0],
    }
    for k in ("1", "2"):
        d = result["throughput"][k]
        print(
            f"{k} worker(s): {d['cases_per_min']:.1f} cases/min overall "
            f"({d['wall_s']:.1f} s), {d['cases_per_min_flying']:.1f} cases/min once the "
            f"cluster is up; {d['errors']} error rows"
        )
    print(
        f"2 / 1 workers: {result['speedup_2_over_1']:.2f}x overall, "
        f"{result['speedup_2_over_1_flying']:.2f}x once up (goal >= 1.8x)"
    )
    print(
        f"this machine, two CPU-bound processes side by side: {machine['scaling']:.2f}x one "
        f"alone ({machine['alone_s']:.2f} s alone, {machine['side_by_side_s']:.2f} s side by "
        "side): the ceiling of the 2 / 1 ratio here"
    )
    over, over_up = 100 * result["overhead_per_case"], 100 * result["overhead_per_case_flying"]
    print(
        f"alone: {solo['warm_s_mean']:.2f} s per case in a warm process, "
        f"{solo['cli_s_mean']:.2f} s through the command line; campaign on 1 worker: "
        f"{per_case:.2f} s per case ({per_case_flying:.2f} s once up): overhead "
        f"{over:+.1f} % ({over_up:+.1f} % once up; goal <= 10 %)"
    )
    for k, m in mem.items():
        print(
            f"memory over {args.rss_cases} cases, {k}: {m['processes']} worker processes, RSS "
            f"{m['rss_first_mb']:.0f} -> max {m['rss_max_mb']:.0f} MB, growth "
            f"{m['growth_mb']:.1f} MB ({m['growth_per_case_mb']:.3f} MB per case in a process; "
            "goal <= 50 MB)"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
