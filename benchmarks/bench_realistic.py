"""Benchmark: the realistic track's requirement figures and their spread over noise draws.

Usage: ``python benchmarks/bench_realistic.py [--controllers qanftc,pid,sosmc]
[--steps 0.001,0.01] [--draws 10] [--draw-step 0.01] [--engine in-process|fmi]
[--fmu-dir DIR] [--workers N] [--out FILE]``

Flies each controller on ``paper-feasible`` in the realistic track at each step with the
track's own sensor seed, and judges the requirements of ``uavcosim reproduce realistic``
(``orchestration/app/realistic.py``): it completes, the applied thrust stays in
``[0, F_max]``, the mean end-of-segment errors are below 0.1 m and 0.05 rad, every event is
recovered within 5 s, every touchdown is at or below 1 m/s. Every figure is printed beside
its verdict. Then it flies the QANFTC on ``--draws`` other sensor seeds (1 .. N) at
``--draw-step`` and reports how many complete and how many meet every requirement, with
Wilson 95 % intervals.

``in-process`` (the default) flies the components without FMI, which gives the FMU flights
bit for bit (``tests/test_engine_inprocess.py``); ``fmi`` builds the five FMUs into
``--fmu-dir`` if needed and flies them through the master. Writes JSON (``--out``). Exit
status 1 when the QANFTC misses a requirement on the track's seed, else 0.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestration.app.fanout import Finished, Job, fan_out  # noqa: E402
from orchestration.app.realistic import Flight, cell, fly, judge_in_process  # noqa: E402
from orchestration.campaign.stats import wilson_interval  # noqa: E402
from orchestration.registry import CONTROLLERS, get_model  # noqa: E402

SCENARIO = "paper-feasible"
ENGINES = ("in-process", "fmi")


def _in_process(flight: Flight) -> dict[str, Any]:
    """One judged flight without FMI (a fan-out job)."""
    r = judge_in_process(
        flight.controller, flight.scenario, flight.step, sensor_seed=flight.sensor_seed
    )
    return {
        "label": flight.label,
        "controller": flight.controller,
        "step": flight.step,
        "sensor_seed": flight.sensor_seed,
        **r,
    }


def _through_fmus(flight: Flight, fmu_dir: str) -> dict[str, Any]:
    """One judged flight through the FMUs (a fan-out job); its summary goes to a temporary
    folder that is removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="bench_realistic_") as tmp:
        r = fly(flight, fmu_dir, tmp)
    r.pop("frame", None)
    return r


def _cell(v: Any, nd: int = 3) -> str:
    return cell(v, nd, verdicts=("met", "MISSED"))


def _line(r: dict[str, Any]) -> str:
    o, c, w = r["outcome"], r["checks"], r["eos_mean_worst"]
    status = "completed" if c["completed"] else f"{o['status']} at {o.get('time', 0.0):.2f} s"
    rec = " / ".join(f"{k}: {_cell(v, 2)}" for k, v in r["recovery"].items()) or "-"
    tds = [t["speed"] for t in r["touchdowns"]]
    lo, hi = r["thrust_applied"]
    seed = "track" if r["sensor_seed"] is None else str(r["sensor_seed"])
    return (
        f"{get_model(r['controller']).key:7s} {r['step'] * 1000:4g} ms  seed {seed:5s}  "
        f"{status:24s} thrust {_cell(lo, 2)}..{_cell(hi, 2)} N ({_cell(c['thrust_in_limits'])})  "
        f"EoS x/y/z {_cell(w['x'])}/{_cell(w['y'])}/{_cell(w['z'])} m psi {_cell(w['psi'])} rad "
        f"({_cell(c['eos_mean'])})  recovery [s] {rec} ({_cell(c['recovery'])})  "
        f"touchdown max {_cell(max(tds) if tds else None, 2)} m/s ({_cell(c['touchdown'])})  "
        f"{'ALL MET' if r['all_met'] else 'not all met'}  [{r['wall_time_s']:.1f} s]"
    )


def _summary(draws: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(draws)
    done = sum(r["checks"]["completed"] for r in draws)
    met = sum(r["all_met"] for r in draws)
    return {
        "draws": n,
        "completed": done,
        "completed_wilson95": wilson_interval(done, n),
        "all_met": met,
        "all_met_wilson95": wilson_interval(met, n),
        "crashed": [
            {"seed": r["sensor_seed"], "time": r["outcome"].get("time")}
            for r in draws
            if not r["checks"]["completed"]
        ],
    }


def _list(text: str, kind: type) -> list:
    try:
        out = [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list: {text!r}") from None
    if not out:
        raise argparse.ArgumentTypeError("empty list")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--controllers",
        type=lambda t: _list(t, str),
        default=["qanftc", "pid", "sosmc"],
        help="comma-separated controllers [qanftc,pid,sosmc]",
    )
    ap.add_argument(
        "--steps", type=lambda t: _list(t, float), default=[0.001, 0.01], help="[s] [0.001,0.01]"
    )
    ap.add_argument("--draws", type=int, default=10, help="other sensor seeds 1..N [10]")
    ap.add_argument("--draw-step", type=float, default=0.01, help="[s] of the draws [0.01]")
    ap.add_argument("--engine", choices=ENGINES, default="in-process")
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("--workers", type=int, help="parallel processes [CPU count]")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_realistic.json"))
    a = ap.parse_args()
    unknown = [k for k in a.controllers if k not in CONTROLLERS]
    if unknown or a.draws < 0 or not all(h > 0.0 for h in a.steps + [a.draw_step]):
        bad = f"unknown controller {unknown[0]!r}" if unknown else "steps must be > 0, draws >= 0"
        print(f"bench_realistic: {bad}", file=sys.stderr)
        return 2
    qanftc = CONTROLLERS["qanftc"]
    plan = [Flight(CONTROLLERS[k], SCENARIO, h) for h in a.steps for k in a.controllers]
    plan += [Flight(qanftc, SCENARIO, a.draw_step, sensor_seed=k) for k in range(1, a.draws + 1)]
    if a.engine == "fmi":
        from orchestration.build import ensure_fmus
        from orchestration.registry import REALISTIC_LOOP_MODELS

        models = list(REALISTIC_LOOP_MODELS) + list(dict.fromkeys(f.controller for f in plan))
        ensure_fmus(models, Path(a.fmu_dir), progress=print)
        jobs = [Job(_through_fmus, (f, a.fmu_dir)) for f in plan]
    else:
        jobs = [Job(_in_process, (f,)) for f in plan]

    def progress(done: Finished[dict[str, Any]]) -> None:
        print(f"[{done.done}/{done.total}] {done.result['label']}", flush=True)

    t0 = time.perf_counter()
    results = fan_out(jobs, a.workers, progress)
    total = time.perf_counter() - t0
    track = [r for r in results if r["sensor_seed"] is None]
    draws = [r for r in results if r["sensor_seed"] is not None]
    print(f"\n{SCENARIO}, realistic track, engine {a.engine}: the track's sensor seed")
    for r in track:
        print("  " + _line(r))
    summary = _summary(draws) if draws else None
    if draws:
        print(f"\nQANFTC, {a.draw_step * 1000:g} ms, sensor seeds 1..{a.draws}:")
        for r in draws:
            print("  " + _line(r))
        lo, hi = summary["completed_wilson95"]
        mlo, mhi = summary["all_met_wilson95"]
        print(
            f"  completed {summary['completed']}/{summary['draws']} "
            f"(Wilson 95 %: {100 * lo:.1f} to {100 * hi:.1f} %), every requirement met "
            f"{summary['all_met']}/{summary['draws']} ({100 * mlo:.1f} to {100 * mhi:.1f} %)"
        )
    check = all(r["all_met"] for r in track if r["controller"] == qanftc)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "date": time.strftime("%Y-%m-%d"),
                "machine": platform.platform(),
                "cpus": os.cpu_count(),
                "engine": a.engine,
                "scenario": SCENARIO,
                "flights": results,
                "draws": summary,
                "qanftc_track_seed_all_met": check,
                "total_s": total,
            },
            indent=2,
            default=str,
        )
        + "\n"
    )
    verdict = "met" if check else "MISSED"
    print(f"\nQANFTC requirements on the track's seed: {verdict}; written {out} ({total:.0f} s)")
    return 0 if check else 1


if __name__ == "__main__":
    sys.exit(main())
