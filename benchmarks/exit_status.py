"""Exit statuses of N consecutive ``uavcosim run`` processes (short flights).

Usage: ``python benchmarks/exit_status.py [--runs 500] [--jobs 1] [--controller qanftc]
[--scenario paper] [--step 0.01] [--stop-time 2] [--fmu-dir DIR] [--expect 0]
[--env NAME=VALUE ...] [--out FILE.json]``

Every run is a separate CLI process (``python -m orchestration.cli run ...``) with its own
hash seed, writing into a fresh results folder that is removed afterwards; every second run
draws the figures, the others pass ``--no-plots``. A run that completed and wrote its
results must still exit with the expected status (before the exit-time fix in
``orchestration/engine/units.py``, about one run in 60 aborted at interpreter exit with
glibc's "corrupted double-linked list", status 134 = SIGABRT).
Prints and writes (JSON) every run's status, the tally, and the stderr tail of each run
that ended otherwise; exits 0 when every status is the expected one.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestration.build import ensure_fmus  # noqa: E402
from orchestration.registry import CONTROLLERS, LOOP_MODELS  # noqa: E402


def status_name(code: int) -> str:
    """``0``, ``134 (SIGABRT)``, ...: a POSIX shell's view of a return code."""
    if code < 0:
        code = 128 - code  # subprocess reports death by signal N as -N
    if code > 128:
        try:
            return f"{code} ({signal.Signals(code - 128).name})"
        except ValueError:
            pass
    return str(code)


def one_run(i: int, args: argparse.Namespace, tmp: Path, env: dict[str, str]) -> dict:
    out = tmp / f"run{i:05d}"
    plots = i % 2 == 0
    cmd = [
        sys.executable,
        "-m",
        "orchestration.cli",
        "run",
        "--controller",
        args.controller,
        "--scenario",
        args.scenario,
        "--step",
        repr(args.step),
        "--stop-time",
        repr(args.stop_time),
        "--fmu-dir",
        str(args.fmu_dir),
        "--out",
        str(out),
    ] + ([] if plots else ["--no-plots"])
    seed = random.randrange(2**32)
    t = time.perf_counter()
    p = subprocess.run(
        cmd,
        cwd=ROOT,
        env={**env, "PYTHONHASHSEED": str(seed)},
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        errors="replace",
    )
    summary = out / "summary.json"
    record = {
        "run": i,
        "plots": plots,
        "hash_seed": seed,
        "returncode": p.returncode,
        "status": status_name(p.returncode),
        "summary_written": summary.is_file(),
        "wall_s": round(time.perf_counter() - t, 2),
    }
    if p.returncode != args.expect:
        record["stderr_tail"] = p.stderr.splitlines()[-15:]
    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(out.with_name(out.name + ".partial"), ignore_errors=True)
    return record


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=500, help="CLI runs N [500]")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time [1]")
    ap.add_argument("--controller", default="qanftc", choices=sorted(CONTROLLERS))
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--step", type=float, default=0.01)
    ap.add_argument("--stop-time", type=float, default=2.0)
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus")
    ap.add_argument("--expect", type=int, default=0, help="the right exit status [0]")
    ap.add_argument("--env", action="append", default=[], help="NAME=VALUE for every run")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "exit_status.json"))
    args = ap.parse_args()
    if args.runs < 1 or args.jobs < 1:
        ap.error("--runs and --jobs must be positive")
    env = dict(os.environ)
    for item in args.env:
        name, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--env expects NAME=VALUE, got {item!r}")
        env[name] = value

    ensure_fmus(
        [*LOOP_MODELS, CONTROLLERS[args.controller]],
        args.fmu_dir,
        progress=lambda m: print(m, file=sys.stderr),
    )
    t0 = time.perf_counter()
    records: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="uavcosim_exit_") as tmp:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            for rec in pool.map(lambda i: one_run(i, args, Path(tmp), env), range(args.runs)):
                records.append(rec)
                if rec["returncode"] != args.expect:
                    print(f"run {rec['run']}: exit {rec['status']}", file=sys.stderr)
                    for line in rec.get("stderr_tail", []):
                        print(f"    {line}", file=sys.stderr)
                if len(records) % 50 == 0 or len(records) == args.runs:
                    print(f"{len(records)}/{args.runs} runs", file=sys.stderr, flush=True)

    tally = Counter(r["status"] for r in records)
    bad = [r for r in records if r["returncode"] != args.expect]
    result = {
        "runs": args.runs,
        "jobs": args.jobs,
        "command": f"uavcosim run --controller {args.controller} --scenario {args.scenario} "
        f"--step {args.step:g} --stop-time {args.stop_time:g} [--no-plots on odd runs]",
        "expected_status": args.expect,
        "statuses": dict(sorted(tally.items())),
        "unexpected": len(bad),
        "with_plots": dict(Counter(r["status"] for r in records if r["plots"])),
        "without_plots": dict(Counter(r["status"] for r in records if not r["plots"])),
        "summaries_missing": sum(not r["summary_written"] for r in records),
        "failures": bad,
        "every_status": [r["returncode"] for r in records],
        "wall_time_s": round(time.perf_counter() - t0, 1),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"{args.runs} runs: statuses {result['statuses']}; "
        f"{len(bad)} not {args.expect}; wrote {out}"
    )
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
