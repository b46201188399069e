"""Peer benchmark: the paper scenario through the master, the CLI, fmpy, libcosim and ecos.

Usage: ``python benchmarks/bench_peers.py [--stop-time 10] [--step 0.001] [--rounds 3]
[--variants A,B] [--growth-rounds 2] [--long] [--no-growth] [--profile] [--fmu-dir DIR]
[--out FILE]``

One ``uavcosim export`` (FMUs, ``system.ssp``, the fmpy container FMU) feeds every
variant; each variant runs in a fresh subprocess, round-robin over ``--rounds`` rounds:

``in_process``   the components imported from the FMUs, without FMI (``--engine in-process``)
``fmi_gs``       the FMI master, Gauss-Seidel, rows kept in memory (no file)
``fmi_jacobi``   the FMI master, Jacobi, rows kept in memory (no file)
``cli_run``      ``uavcosim run`` with its default recording (parquet, no plots)
``cli_run_inprocess``  the same with ``--engine in-process``
``container``    the fmpy container FMU under ``fmpy.simulate_fmu``
``libcosim``     libcosim's fixed-step algorithm on ``system.ssp`` (libcosimpy)
``ecos``         ecos on ``system.ssp`` (ecospy's Python API); unavailable when it cannot start

The time per macro step [us] is the simulation loop only (no loading, instantiation or
result writing); the process wall time [s] is reported beside it. Growth measurements
(FMI master against the stop time and the step, ``uavcosim run`` against the recorded
variables) use ``--growth-rounds``. The final plant state of every variant is checked
against the master's run of the same algorithm. Writes JSON (``--out``) and a PNG beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from components.plant_fmu.ports import STATES  # noqa: E402

PLANT = [f"plant.{s}" for s in STATES]
VARIANTS = (
    "in_process", "fmi_gs", "fmi_jacobi", "cli_run", "cli_run_inprocess", "container",
    "libcosim", "ecos",
)  # fmt: skip
LABELS = {
    "in_process": "in-process (no FMI)",
    "fmi_gs": "FMI master, Gauss-Seidel",
    "fmi_jacobi": "FMI master, Jacobi",
    "cli_run": "uavcosim run (default recording)",
    "cli_run_inprocess": "uavcosim run --engine in-process",
    "container": "fmpy container FMU",
    "libcosim": "libcosim (libcosimpy)",
    "ecos": "ecos (ecospy)",
}
# variant -> (reference run, tolerance on the final plant state; 0.0 = bitwise). The
# tolerances are those the test suite states: tests/test_master.py (in-process = FMUs),
# tests/test_interop.py (container = master Gauss-Seidel; libcosim vs Jacobi < 1e-9; ecos
# vs Jacobi <= 5.0001e-7, the 6 decimals of its CSV; here read in full precision).
CHECKS = {
    "in_process": ("fmi_gs", 0.0),
    "cli_run": ("fmi_gs", 0.0),
    "cli_run_inprocess": ("fmi_gs", 0.0),
    "container": ("fmi_gs", 0.0),
    "libcosim": ("fmi_jacobi", 1e-9),
    "ecos": ("fmi_jacobi", 5.0001e-7),
}
RESULT_MARK = "BENCH_PEERS_RESULT "
WALL_LINE = re.compile(r"wall time: ([\d.]+) s for (\d+) steps \(([\d.]+) us per macro step\)")
RECORD_SETTINGS = {"plant.*": ["--record", "plant.*"], "default": [], "all": ["--record", "all"]}
GOALS = {
    "cli_run_us_per_step_max": 100.0,
    "cli_run_inprocess_us_per_step_max": 40.0,  # 25x real time at 1 ms
    "fmi_layer_us_per_step_max": 40.0,
    "speedup_over_peers_min": 5.0,
}


# == workers (one variant, in a fresh process) ==========================================
def _system(export_dir: Path, algorithm: str, step: float, stop: float):
    from orchestration.scenario import get_scenario, standard_system

    fmus = export_dir / "fmus"
    return standard_system(
        fmus / "QANFTC.fmu",
        fmus,
        get_scenario("paper"),
        step=step,
        stop_time=stop,
        algorithm=algorithm,
    )


def _final(values: dict[str, float], t: float) -> dict[str, Any]:
    return {"final_time": float(t), "final_state": {c: float(values[c]) for c in PLANT}}


def work_master(a: argparse.Namespace, in_proc: bool, algorithm: str) -> dict[str, Any]:
    """The master on the FMUs (or the components imported from them, the in-process
    engine); loop time from ``RunResult``."""
    from orchestration.engine.inprocess import in_process_engine
    from orchestration.engine.master import simulate

    system = _system(Path(a.export_dir), algorithm, a.step, a.stop_time)
    r = simulate(in_process_engine(system) if in_proc else system)
    last = r.data.iloc[-1]
    return {"loop_s": r.wall_time, "steps": r.steps, **_final(last, last["time"])}


def work_container(a: argparse.Namespace) -> dict[str, Any]:
    """``fmpy.simulate_fmu`` on the container; loop timed between the first and last step."""
    from fmpy import simulate_fmu

    stamps: list[float] = []

    def step_finished(_t: float, _recorder: Any) -> bool:
        stamps.append(time.perf_counter())
        return True

    res = simulate_fmu(
        str(Path(a.export_dir) / "closed_loop.fmu"),
        stop_time=a.stop_time,
        output_interval=a.step,
        output=PLANT,
        step_finished=step_finished,
    )
    n = len(stamps)
    loop = (stamps[-1] - stamps[0]) * n / max(n - 1, 1)
    return {"loop_s": loop, "steps": n, **_final(res[-1], res["time"][-1])}


def work_libcosim(a: argparse.Namespace) -> dict[str, Any]:
    """``run_libcosim`` on the exported SSP; its loop time is ``simulate_until``'s."""
    try:
        import libcosimpy  # noqa: F401

        from orchestration.interop import run_libcosim
    except (ImportError, OSError) as e:
        return {"unavailable": f"libcosimpy cannot be imported: {e}"}
    df = run_libcosim(Path(a.export_dir) / "system.ssp", a.step, a.stop_time)
    last = df.iloc[-1]
    return {"loop_s": df.attrs["wall_time"], "steps": len(df) - 1, **_final(last, last["time"])}


def work_ecos(a: argparse.Namespace) -> dict[str, Any]:
    """ecospy's ``EcosSimulation`` on the SSP, ``n`` steps of ``step``; ``step(n)`` timed."""
    try:
        from ecospy import EcosLib, EcosSimulation
    except ImportError as e:
        return {"unavailable": f"ecospy is not installed: {e}"}
    except OSError as e:  # ecospy loads libecosc at import: needs Debian's libtbb12
        return {"unavailable": f"the ecos runtime cannot start (libtbb12?): {e}"}
    EcosLib.set_log_level("warn")
    sim = EcosSimulation(a.step, ssp_path=str(Path(a.export_dir) / "system.ssp"))
    if not sim.init(0, "default"):
        return {"unavailable": f"ecos init failed: {EcosLib.get_last_error()}"}
    n = round(a.stop_time / a.step)
    t0 = time.perf_counter()
    sim.step(n)
    loop = time.perf_counter() - t0
    state = {c: sim.get_real(c.replace(".", "::")) for c in PLANT}
    out = {"loop_s": loop, "steps": n, **_final(state, sim.get_time())}
    sim.terminate()
    sim.free()
    return {**out, "ecos_version": repr(EcosLib.version())}


def work_profile(a: argparse.Namespace) -> dict[str, Any]:
    """cProfile of the FMI master (Gauss-Seidel) over ``--stop-time``; top entries."""
    import cProfile
    import io
    import pstats

    from orchestration.engine.master import simulate

    system = _system(Path(a.export_dir), "gauss-seidel", a.step, a.stop_time)
    prof = cProfile.Profile()
    prof.enable()
    r = simulate(system)
    prof.disable()
    text = io.StringIO()
    st = pstats.Stats(prof, stream=text).sort_stats("tottime")
    st.print_stats(25)
    return {"loop_s": r.wall_time, "steps": r.steps, "profile": text.getvalue()}


WORKERS: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "in_process": lambda a: work_master(a, True, "gauss-seidel"),
    "fmi_gs": lambda a: work_master(a, False, "gauss-seidel"),
    "fmi_jacobi": lambda a: work_master(a, False, "jacobi"),
    "container": work_container,
    "libcosim": work_libcosim,
    "ecos": work_ecos,
    "profile": work_profile,
}


def worker_main(a: argparse.Namespace) -> int:
    out = WORKERS[a.worker](a)
    print(RESULT_MARK + json.dumps(out), flush=True)
    return 0


# == the driver ==========================================================================
def _python() -> str:
    return sys.executable


def run_worker(a: argparse.Namespace, variant: str, step: float, stop: float) -> dict[str, Any]:
    """Run ``variant`` in a fresh interpreter; add its process wall time [s]."""
    cmd = [_python(), str(Path(__file__).resolve()), "--worker", variant]
    cmd += ["--export-dir", str(a.export_dir), "--step", repr(step), "--stop-time", repr(stop)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    lines = [x for x in p.stdout.splitlines() if x.startswith(RESULT_MARK)]
    if p.returncode != 0 or not lines:
        tail = (p.stderr.strip() or p.stdout.strip())[-400:]
        return {"unavailable": f"failed (exit {p.returncode}): {tail}", "process_s": wall}
    return {**json.loads(lines[-1][len(RESULT_MARK) :]), "process_s": wall}


def run_cli(
    a: argparse.Namespace, stop: float, record: list[str], tmp: Path, tag: str
) -> dict[str, Any]:
    """``uavcosim run`` in a subprocess; the loop time from its "wall time" line."""
    import pandas as pd

    out = tmp / f"run-{tag}"
    cmd = [_python(), "-m", "orchestration.cli", "run", "--scenario", "paper"]
    cmd += ["--controller", "qanftc", "--stop-time", repr(stop), "--step", repr(a.step)]
    cmd += ["--no-plots", "--out", str(out), "--overwrite", "--fmu-dir", str(a.fmu_dir), *record]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    m = WALL_LINE.search(p.stdout)
    if p.returncode != 0 or m is None:
        tail = (p.stderr.strip() or p.stdout.strip())[-400:]
        return {"unavailable": f"failed (exit {p.returncode}): {tail}", "process_s": wall}
    steps = int(m.group(2))
    res: dict[str, Any] = {
        "loop_s": float(m.group(3)) * 1e-6 * steps,
        "printed_wall_s": float(m.group(1)),
        "printed_us_per_step": float(m.group(3)),
        "steps": steps,
        "process_s": wall,
    }
    ts = pd.read_parquet(out / "timeseries.parquet")
    res["recorded_columns"] = len(ts.columns)
    if set(PLANT) <= set(ts.columns):
        last = ts.iloc[-1]
        res.update(_final(last, last["time"]))
    return res


def us(r: dict[str, Any]) -> float:
    return 1e6 * r["loop_s"] / max(r["steps"], 1)


def _variants(text: str) -> tuple[str, ...]:
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    unknown = [v for v in names if v not in VARIANTS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown variant(s) {unknown}; one of {VARIANTS}")
    return names


def say(msg: str) -> None:
    print(msg, flush=True)


def summarize(runs: list[dict[str, Any]], step: float) -> dict[str, Any]:
    """Median, min and max [us per macro step] and the real-time factor over ``runs``."""
    ok = [r for r in runs if "unavailable" not in r]
    if not ok:
        return {"available": False, "unavailable": runs[0]["unavailable"] if runs else "not run"}
    u = [us(r) for r in ok]
    med = statistics.median(u)
    out: dict[str, Any] = {
        "available": True,
        "rounds": len(ok),
        "us_per_step": u,
        "median_us": med,
        "min_us": min(u),
        "max_us": max(u),
        "rt_factor": step / (med * 1e-6),
        "process_s": [r["process_s"] for r in ok],
        "median_process_s": statistics.median(r["process_s"] for r in ok),
        "steps": ok[0]["steps"],
    }
    for key in ("final_time", "final_state", "recorded_columns", "ecos_version"):
        if key in ok[0]:
            out[key] = ok[0][key]
    finals = [json.dumps(r.get("final_state")) for r in ok]
    out["rounds_bitwise_equal"] = len(set(finals)) == 1
    return out


def peers(a: argparse.Namespace, tmp: Path) -> dict[str, dict[str, Any]]:
    """Every variant, round-robin over ``a.rounds`` rounds."""
    runs: dict[str, list[dict[str, Any]]] = {v: [] for v in VARIANTS}
    for v in set(VARIANTS) - set(a.variants):
        runs[v].append({"unavailable": "not selected (--variants)", "process_s": 0.0})
    for k in range(a.rounds):
        for v in VARIANTS:
            if runs[v] and "unavailable" in runs[v][0] and (k > 0 or v not in a.variants):
                continue  # unavailable in round 1 (or not selected): do not retry
            if v in ("cli_run", "cli_run_inprocess"):
                engine = ["--engine", "in-process"] if v == "cli_run_inprocess" else []
                r = run_cli(a, a.stop_time, engine, tmp, v)
            else:
                r = run_worker(a, v, a.step, a.stop_time)
            runs[v].append(r)
            shown = f"{us(r):8.1f} us/step" if "unavailable" not in r else r["unavailable"][:120]
            say(f"[round {k + 1}/{a.rounds}] {v:>10}: {shown} ({r['process_s']:.1f} s process)")
    out = {v: {"label": LABELS[v], **summarize(runs[v], a.step)} for v in VARIANTS}
    for s in out.values():
        if s["available"]:
            for ref in ("in_process", "libcosim"):
                if out[ref]["available"]:
                    s[f"ratio_to_{ref}"] = s["median_us"] / out[ref]["median_us"]
    return out


def checks(res: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Final plant state of each variant vs its reference run (bitwise or within a tolerance)."""
    out = {}
    for v, (ref, tol) in CHECKS.items():
        a, b = res[v], res[ref]
        if not (a["available"] and b["available"] and "final_state" in a and "final_state" in b):
            out[v] = {"reference": ref, "checked": False, "reason": "no data"}
            continue
        diff = max(abs(a["final_state"][c] - b["final_state"][c]) for c in PLANT)
        out[v] = {
            "reference": ref,
            "checked": True,
            "mode": "bitwise" if tol == 0.0 else f"atol {tol:g}",
            "max_abs_diff": diff,
            "time_diff_s": a["final_time"] - b["final_time"],
            "passed": diff <= tol,
        }
    a, b = res["fmi_jacobi"], res["fmi_gs"]
    if a["available"] and b["available"]:  # not a reproduction: a different algorithm
        diff = max(abs(a["final_state"][c] - b["final_state"][c]) for c in PLANT)
        out["fmi_jacobi"] = {"reference": "fmi_gs", "checked": False, "max_abs_diff": diff}
    return out


def growth(a: argparse.Namespace, tmp: Path) -> dict[str, list[dict[str, Any]]]:
    """FMI master (GS) vs stop time and step; ``uavcosim run`` vs recorded variables."""
    stops = [10.0, 70.0] + ([700.0] if a.long else [])
    jobs: list[tuple[str, str, Callable[[], dict[str, Any]]]] = []
    for s in stops:
        jobs.append(("stop_time", f"{s:g}", lambda s=s: run_worker(a, "fmi_gs", a.step, s)))
    for h in (0.001, 0.002, 0.010):
        jobs.append(("step", f"{h:g}", lambda h=h: run_worker(a, "fmi_gs", h, a.stop_time)))
    for name, flags in RECORD_SETTINGS.items():
        jobs.append(
            ("record", name, lambda f=flags, n=name: run_cli(a, a.stop_time, f, tmp, "rec"))
        )
    runs: dict[tuple[str, str], list[dict[str, Any]]] = {(g, k): [] for g, k, _ in jobs}
    for k in range(a.growth_rounds):
        for g, key, job in jobs:
            r = job()
            runs[(g, key)].append(r)
            shown = f"{us(r):8.1f} us/step" if "unavailable" not in r else r["unavailable"][:120]
            say(f"[growth {k + 1}/{a.growth_rounds}] {g}={key}: {shown}")
    out: dict[str, list[dict[str, Any]]] = {"stop_time": [], "step": [], "record": []}
    for (g, key), rs in runs.items():
        step = float(key) if g == "step" else a.step
        s = summarize(rs, step)
        s.pop("final_state", None)
        out[g].append({"value": key, **s})
    return out


def goals(res: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The measured figures against the performance goals (not a claim: numbers)."""
    med = {v: s["median_us"] for v, s in res.items() if s["available"]}
    out: dict[str, Any] = {"targets": GOALS}
    if "cli_run" in med:
        out["cli_run_us_per_step"] = med["cli_run"]
        out["cli_run_met"] = med["cli_run"] <= GOALS["cli_run_us_per_step_max"]
    if "cli_run_inprocess" in med:
        out["cli_run_inprocess_us_per_step"] = med["cli_run_inprocess"]
        out["cli_run_inprocess_met"] = (
            med["cli_run_inprocess"] <= GOALS["cli_run_inprocess_us_per_step_max"]
        )
    if "fmi_gs" in med and "in_process" in med:
        layer = med["fmi_gs"] - med["in_process"]
        out["fmi_layer_us_per_step"] = layer
        out["fmi_layer_met"] = layer <= GOALS["fmi_layer_us_per_step_max"]
    for ours in ("fmi_gs", "cli_run"):
        for peer in ("libcosim", "ecos"):
            if ours in med and peer in med:
                x = med[peer] / med[ours]
                out[f"speedup_{ours}_over_{peer}"] = x
                out[f"speedup_{ours}_over_{peer}_met"] = x >= GOALS["speedup_over_peers_min"]
    return out


def chart(result: dict[str, Any], path: Path) -> None:
    """Bar chart: peers (median, min-max whiskers) and, if measured, the growth series."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = result["variants"]
    names = [v for v in VARIANTS if res[v]["available"]]
    g = result.get("growth")
    fig, axes = plt.subplots(1, 2 if g else 1, figsize=(12 if g else 7, 4.2), squeeze=False)
    ax = axes[0][0]
    med = [res[v]["median_us"] for v in names]
    err = [
        [m - res[v]["min_us"] for v, m in zip(names, med)],
        [res[v]["max_us"] - m for v, m in zip(names, med)],
    ]
    ax.barh([LABELS[v] for v in names], med, xerr=err, color="tab:blue", capsize=3)
    for i, m in enumerate(med):
        ax.text(m, i, f" {m:.0f}", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("microseconds per macro step (median, min-max)")
    ax.set_title(f"paper scenario, {result['step'] * 1e3:g} ms, {result['stop_time']:g} s")
    if g:
        ax2 = axes[0][1]
        labels, vals = [], []
        for key, unit in (("stop_time", "s"), ("step", "s"), ("record", "")):
            for row in g[key]:
                if row["available"]:
                    who = "run --record" if key == "record" else "FMI GS"
                    labels.append(f"{who} {key}={row['value']}{unit}")
                    vals.append(row["median_us"])
        ax2.barh(labels, vals, color="tab:orange")
        ax2.invert_yaxis()
        ax2.set_xlabel("microseconds per macro step (median)")
        ax2.set_title("growth")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def export(a: argparse.Namespace, tmp: Path) -> Path:
    """One ``uavcosim export`` of the paper scenario with the QANFTC into ``tmp/export``."""
    out = tmp / "export"
    cmd = [_python(), "-m", "orchestration.cli", "export", "--controller", "qanftc"]
    cmd += ["--scenario", "paper", "--step", repr(a.step), "--stop-time", repr(a.stop_time)]
    cmd += ["--out", str(out), "--fmu-dir", str(a.fmu_dir)]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return out


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("fmpy", "pythonfmu", "libcosimpy", "ecospy", "numpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def print_table(result: dict[str, Any]) -> None:
    say(
        f"{'variant':>34} {'median us':>10} {'min':>8} {'max':>8} {'RT x':>7} "
        f"{'/in-proc':>8} {'/libcosim':>9} {'process s':>9}"
    )
    for v in VARIANTS:
        s = result["variants"][v]
        if not s["available"]:
            say(f"{LABELS[v]:>34} unavailable: {s['unavailable'][:100]}")
            continue
        ri = s.get("ratio_to_in_process", float("nan"))
        rl = s.get("ratio_to_libcosim", float("nan"))
        say(
            f"{LABELS[v]:>34} {s['median_us']:10.1f} {s['min_us']:8.1f} {s['max_us']:8.1f} "
            f"{s['rt_factor']:7.2f} {ri:8.2f} {rl:9.3f} {s['median_process_s']:9.2f}"
        )
    for v, c in result["checks"].items():
        say(f"check {v} vs {c['reference']}: {json.dumps(c)}")


def driver(a: argparse.Namespace) -> int:
    from orchestration.build import available_models, ensure_fmus

    t_start = time.perf_counter()
    ensure_fmus(available_models(), Path(a.fmu_dir), progress=lambda m: say(f"build: {m}"))
    with tempfile.TemporaryDirectory(prefix="bench_peers-") as d:
        tmp = Path(d)
        say("exporting the paper scenario (QANFTC) ...")
        a.export_dir = export(a, tmp)
        res = peers(a, tmp)
        result: dict[str, Any] = {
            "date": time.strftime("%Y-%m-%d"),
            "machine": platform.platform(),
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "versions": versions(),
            "scenario": "paper",
            "controller": "QANFTC",
            "step": a.step,
            "stop_time": a.stop_time,
            "rounds": a.rounds,
            "variants": res,
            "checks": checks(res),
            "goals": goals(res),
        }
        if not a.no_growth:
            result["growth"] = growth(a, tmp)
        if a.profile:
            p = run_worker(a, "profile", a.step, a.profile_time)
            result["profile"] = {"stop_time": a.profile_time, **p}
    result["total_s"] = time.perf_counter() - t_start
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    chart(result, out.with_suffix(".png"))
    print_table(result)
    if a.profile and "profile" in result["profile"]:
        say(result["profile"]["profile"])
    say(f"written {out} and {out.with_suffix('.png')} ({result['total_s']:.0f} s)")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=0.001, help="communication step [s]")
    ap.add_argument("--stop-time", type=float, default=10.0, help="[s] of simulated time")
    ap.add_argument("--rounds", type=int, default=3, help="round-robin rounds of every variant")
    ap.add_argument("--growth-rounds", type=int, default=2, help="rounds of the growth runs")
    ap.add_argument("--long", action="store_true", help="add the 700 s stop time to growth")
    ap.add_argument("--no-growth", action="store_true", help="skip the growth measurements")
    ap.add_argument("--profile", action="store_true", help="cProfile an FMI master run")
    ap.add_argument("--profile-time", type=float, default=2.0, help="[s] of the profiled run")
    ap.add_argument(
        "--variants",
        type=_variants,
        default=VARIANTS,
        help=f"comma-separated variants to time [all: {','.join(VARIANTS)}]",
    )
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_peers.json"))
    ap.add_argument("--worker", choices=sorted(WORKERS), help=argparse.SUPPRESS)
    ap.add_argument("--export-dir", help=argparse.SUPPRESS)
    a = ap.parse_args()
    return worker_main(a) if a.worker else driver(a)


if __name__ == "__main__":
    sys.exit(main())
