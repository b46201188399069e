"""Command line: argument parsing and printing; the work is in :mod:`orchestration.app`.

Subcommands:

``build``      build and validate the FMUs, or the FMU of a controller file (``.py``);
``new``        write a controller file to start from (``new controller NAME``);
``run``        fly one closed loop (scenario + controller, a system file or an SSP);
``validate``   fmpy validation and the port-contract check of FMU files;
``compare``    fly several controllers on one scenario, one report (MD + HTML);
``export``     FMUs, an SSP archive and a container FMU for other tools;
``host-env``   the environment a non-Python FMI host needs (shell lines);
``reproduce``  regenerate a study's figures and numbers;
``campaign``   fly many sampled fault cases per controller on Dask, one table and report.

Exit status: 0 the command did its job (a run that ends in a vehicle crash is a result,
reported in the summary); 1 an FMU failed during a run, or validation found problems;
2 a user error (bad file, unknown name, bad number), printed as one line; 130 (SIGINT) or
143 (SIGTERM) interrupted (a run stops at the next step and writes its results).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from .app.reproduce import STUDIES
from .engine.inprocess import DEFAULT_ENGINE, ENGINES
from .engine.watchdog import DEFAULT_STEP_TIMEOUT
from .errors import UavCosimError
from .registry import CONTROLLERS, DEFAULT_CONTROLLER, available_models
from .system import ALGORITHMS, DEFAULT_ALGORITHM, DEFAULT_STEP, DEFAULT_STOP_TIME, System
from .uav.tracks import DEFAULT_TRACK, TRACKS
from .uav.verdict import EOS_POS, EOS_PSI, RECOVERY, TrackingRules

MAX_LISTED = 10  # event times printed in one summary line (all are in summary.json)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a positive number of seconds, got {text!r}"
        ) from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _param(text: str) -> tuple[str, str, object]:
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise argparse.ArgumentTypeError(f"expected INSTANCE.NAME=VALUE, got {text!r}")
    key, raw = text.split("=", 1)
    inst, name = key.split(".", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return inst, name, value


class Progress:
    """Progress of a run on stderr: a tqdm bar (simulated seconds, rate as a real-time
    factor, ETA) on a terminal; plain lines every 10 % with an ETA otherwise."""

    def __init__(self, label: str, stop_time: float, t0: float, h: float):
        self.label, self.stop, self.t0, self.h = label, stop_time, t0, h
        self.start = time.perf_counter()
        self.last_decile = -1
        self.bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=stop_time - t0,
                desc=label,
                unit="s",
                unit_scale=False,
                bar_format="{desc} {percentage:5.1f}%|{bar:30}| t={n:.2f}/{total:g} s "
                "[{elapsed}<{remaining}, {rate_fmt}]",
                file=sys.stderr,
                leave=True,
                dynamic_ncols=True,
            )

    def __call__(self, k: int, n: int) -> None:
        frac = k / max(n, 1)
        sim = k * self.h
        if self.bar is not None:
            self.bar.update(sim - self.bar.n)
            if k >= n:
                self.bar.close()
            return
        dec = int(10 * frac)
        if dec > self.last_decile:
            self.last_decile = dec
            el = time.perf_counter() - self.start
            eta = el * (1 - frac) / frac if frac > 0 else math.nan
            sys.stderr.write(
                f"{self.label}: {100 * frac:3.0f}%  t={self.t0 + sim:.2f}/{self.stop:g} s  "
                f"({el:.1f} s, ETA {eta:.0f} s)\n"
            )
            sys.stderr.flush()


def _note(msg: str) -> None:
    sys.stderr.write(msg + "\n")
    sys.stderr.flush()


# -- commands -------------------------------------------------------------------------
def cmd_build(args: argparse.Namespace) -> int:
    from .app.own_controller import build_controller, is_controller_file
    from .build import build_fmu

    models = args.models or available_models()
    for m in models:
        t = time.perf_counter()
        if is_controller_file(m):
            path = build_controller(Path(m), Path(args.out))
            checked = "validated: 0 problems, contract: 0 differences"
        else:
            path = build_fmu(m, args.out)
            checked = "validated: 0 problems"
        print(f"built {path}  ({checked}, {time.perf_counter() - t:.1f} s)")
    return 0


def cmd_new(args: argparse.Namespace) -> int:
    from .app.own_controller import new_controller

    paths = new_controller(args.name, Path(args.dir), overwrite=args.overwrite)
    for path in paths:
        print(f"wrote {path}")
    print(f"next: uavcosim run --scenario nominal --controller {paths[0]}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from .app.run import RunRequest, run

    if args.record_every is not None and not args.quiet:
        _note("uavcosim run: --record-every is deprecated: use --output-interval (N x --step)")
    req = RunRequest(
        fmu_dir=Path(args.fmu_dir),
        system_file=Path(args.system) if args.system else None,
        scenario=args.scenario,
        controller=args.controller,
        step=args.step,
        stop_time=args.stop_time,
        algorithm=args.algorithm,
        engine=args.engine,
        track=args.track,
        params=args.param or [],
        out=Path(args.out) if args.out else None,
        overwrite=args.overwrite,
        record=args.record,
        output_interval=args.output_interval,
        record_every=args.record_every,
        timeseries_format=args.format,
        plots=not args.no_plots,
        step_timeout=args.step_timeout,
        tracking=TrackingRules(args.tracking_eos, args.tracking_psi, args.tracking_recovery),
        command=["uavcosim", *args.argv],
    )

    def start(system: System, out_dir: Path) -> Progress | None:
        if args.quiet:
            return None
        _note(
            f"running {system.name}: {system.algorithm}, h = {system.step:g} s, "
            f"0-{system.stop_time:g} s -> {out_dir}"
        )
        return Progress("simulating", system.stop_time, system.start_time, system.step)

    done = run(req, start=start, note=None if args.quiet else _note)
    if args.quiet:
        print(
            f"outcome: {done.summary['outcome']['status']}, tracking: "
            f"{done.summary.get('tracking', {}).get('status')}; results: {done.out_dir}"
        )
    else:
        _print_summary(done.summary, done.out_dir)
    if args.verbose:
        for inst, msgs in done.result.messages.items():
            for m in msgs:
                print(f"[{inst}] {' '.join(m.split())}")
    return done.exit_status


def _num(v: Any, fmt: str) -> str:
    return "n/a" if v is None else format(v, fmt)


def _print_headline(m: dict[str, Any]) -> None:
    head = m.get("headline")
    if not isinstance(head, dict):
        return
    print(
        f"worst end-of-segment |error|: position "
        f"{_num(head.get('end_of_segment_pos_max'), '.4f')} m, psi "
        f"{_num(head.get('end_of_segment_psi_max'), '.4f')} rad"
    )
    evs = (m.get("recovery") or {}).get("events") or []
    if evs:
        missed = [e for e in evs if e.get("recovery_time") is None]
        if missed:
            shown = ", ".join(f"{e['time']:g} s" for e in missed[:MAX_LISTED])
            more = f" and {len(missed) - MAX_LISTED} more" if len(missed) > MAX_LISTED else ""
            print(f"recovered into the 0.1 m band after every event: no (not after {shown}{more})")
        else:
            print(
                f"recovered into the 0.1 m band after every event: yes (longest "
                f"{_num(head.get('recovery_time_max'), '.2f')} s)"
            )
    print(
        f"effective rotor thrust: min {_num(head.get('thrust_effective_min'), '.2f')} N, "
        f"max {_num(head.get('thrust_effective_max'), '.2f')} N"
    )
    if head.get("thrust_applied_min") is not None:
        clipped = head.get("time_allocation_clipped")
        print(
            f"applied rotor thrust: min {_num(head.get('thrust_applied_min'), '.2f')} N, "
            f"max {_num(head.get('thrust_applied_max'), '.2f')} N"
            + (f" (allocation clipped {clipped:.2f} s)" if clipped is not None else "")
        )


def _print_summary(summary: dict, out_dir: Path) -> None:
    o = summary["outcome"]
    line = f"outcome: {o['status']}"
    if o["status"] != "completed":
        line += f" at t = {o['time']:.3f} s: {o['reason']}"
    print(line)
    v = summary.get("tracking")
    if isinstance(v, dict):
        r = v.get("rules", {})
        print(
            f"tracking: {v['status']} (end of segment < {r.get('eos_pos')} m, "
            f"{r.get('eos_psi')} rad; recovery <= {r.get('recovery')} s)"
        )
        for item in v.get("failed", [])[:8]:
            print(f"  missed: {item}")
        if len(v.get("failed", [])) > 8:
            print(f"  ... and {len(v['failed']) - 8} more (summary.json)")
        for item in v.get("not_scored", []):
            print(f"  not scored: {item}")
    tds = o.get("touchdowns")
    if tds:
        fastest = max(tds, key=lambda td: td["speed"])
        print(
            f"touchdowns: {len(tds)}, fastest {fastest['speed']:.2f} m/s at "
            f"{fastest['time']:.2f} s (tilt {fastest['tilt']:.3f} rad)"
        )
    print(
        f"wall time: {summary['wall_time_s']:.1f} s for {summary['steps']} steps "
        f"({summary['us_per_macro_step']:.0f} us per macro step)"
    )
    m = summary.get("metrics", {})
    if isinstance(m, dict):
        _print_headline(m)
    tr = m.get("tracking", {}).get("overall") if isinstance(m, dict) else None
    if isinstance(tr, dict):
        print(
            "RMSE: "
            + ", ".join(
                f"{ax} {tr[ax]['rmse']:.3f}"
                for ax in ("x", "y", "z", "psi")
                if isinstance(tr.get(ax), dict) and tr[ax].get("rmse") is not None
            )
        )
    print(f"results: {out_dir}")


def cmd_validate(args: argparse.Namespace) -> int:
    from .app.validate import check_fmus, project_fmus
    from .build import DEFAULT_FMU_DIR

    paths = [Path(p) for p in args.fmus] or project_fmus(DEFAULT_FMU_DIR, note=_note)
    bad = 0
    for c in check_fmus(paths):
        bad += not c.ok
        print(
            f"{c.path}: model {c.model}, role {c.role}: "
            f"{'OK' if c.ok else 'PROBLEMS'} (fmpy: {len(c.problems)} problem(s), "
            f"contract: {len(c.diff)} difference(s))"
        )
        for line in c.problems:
            print(f"  fmpy: {line}")
        for line in c.diff:
            print(f"  contract: {line}")
    return 1 if bad else 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .app.compare import compare
    from .results import RESULTS_ROOT, new_run_dir

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    out = (
        Path(args.out)
        if args.out
        else new_run_dir(RESULTS_ROOT, f"compare-{Path(args.scenario).stem}")
    )
    md, htm = compare(
        args.scenario,
        controllers,
        out,
        Path(args.fmu_dir),
        step=args.step,
        stop_time=args.stop_time,
        algorithm=args.algorithm,
        workers=args.workers,
        progress=_note,
        track=args.track,
        engine=args.engine,
    )
    print(f"report: {md}\nreport: {htm}")
    for line in (out / "report.md").read_text().splitlines():
        if line.startswith("- **"):
            print(line[2:].replace("**", ""))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .app.export import export

    out = Path(args.out)
    system = export(
        args.controller,
        args.scenario,
        out,
        Path(args.fmu_dir),
        step=args.step,
        stop_time=args.stop_time,
        algorithm=args.algorithm,
        note=_note,
        track=args.track,
    )
    print(f"exported {system.name} to {out}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from .app.info import describe, format_info

    d = describe(args.target, Path(args.fmu_dir), note=_note)
    print(json.dumps(d, indent=1, default=str) if args.json else format_info(d))
    return 0


def cmd_host_env(args: argparse.Namespace) -> int:
    from .interop import host_env

    print(host_env()["shell"])
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .app.reproduce import reproduce

    report = reproduce(
        args.study,
        Path(args.out) if args.out else Path("docs/results") / args.study,
        Path(args.fmu_dir),
        quick=args.quick,
        workers=args.workers,
        progress=_note,
        track=args.track,
    )
    print(f"report: {report}")
    return 0


def cmd_campaign(args: argparse.Namespace) -> int:
    from .campaign.api import run_campaign
    from .campaign.spec import load_spec

    overrides = {"n": args.n, "seed": args.seed, "step": args.step, "stop_time": args.stop_time}
    overrides["step_timeout"] = args.step_timeout
    overrides["engine"] = args.engine
    if args.controllers:
        overrides["controllers"] = [c.strip() for c in args.controllers.split(",") if c.strip()]
    done = run_campaign(
        load_spec(args.spec, overrides),
        Path(args.out),
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        keep_timeseries=args.keep_timeseries,
        progress=not args.no_progress,
        fmu_dir=Path(args.fmu_dir),
        recycle_after=args.recycle_after,
        note=_note,
    )
    t = done.table
    print(f"flew {done.ran} runs in {done.wall_time:.1f} s ({done.skipped} finished before)")
    for c in done.spec.controllers:
        n = t[t["controller"] == c]["outcome"].value_counts()
        print(f"{c}: " + ", ".join(f"{n.get(k, 0)} {k}" for k in ("completed", "crashed", "error")))
    print(f"results: {done.out / 'cases.parquet'}")
    try:
        from .campaign.report import write_report
    except ModuleNotFoundError as e:
        if e.name != "orchestration.campaign.report":
            raise
        print("report: not available")
    else:
        print(f"report: {write_report(t, done.out, done.spec_info)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``uavcosim`` parser with every subcommand."""
    from .build import DEFAULT_FMU_DIR
    from .scenario import BUILTIN_SCENARIOS

    scenarios = " | ".join(BUILTIN_SCENARIOS)
    step_help = f"communication step [s] [{DEFAULT_STEP:g}]"
    track_help = (
        f"{' | '.join(TRACKS)} [{DEFAULT_TRACK}]: the paper reproduction, or real "
        "rotors, motor lag, ground, sensor noise and smooth references"
    )
    engine_help = (
        f"{' | '.join(ENGINES)} [{DEFAULT_ENGINE}]: the FMUs through FMI, or the components "
        "they ship run in this process without FMI (the project's FMUs only)"
    )
    p = _Parser(
        prog="uavcosim",
        description="Fault-tolerant quadrotor control as an FMI 2.0 "
        "co-simulation (QANFTC / SOSMC / PID).",
    )
    from .provenance import version

    p.add_argument("--version", action="version", version=f"uavcosim {version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    b = sub.add_parser("build", help="build and validate the FMUs")
    b.add_argument("--out", default=str(DEFAULT_FMU_DIR), help="output folder [build/fmus]")
    b.add_argument(
        "models",
        nargs="*",
        help="FMU models, or controller files FILE.py (contract-checked) (default: all models)",
    )
    b.set_defaults(func=cmd_build)

    nw = sub.add_parser("new", help="write a controller file to start from, with a README")
    nw.add_argument("kind", choices=("controller",), help="what to write")
    nw.add_argument("name", help="module name, a Python identifier: writes NAME.py, README.md")
    nw.add_argument("--dir", default=".", help="folder to write into [the current folder]")
    nw.add_argument("--overwrite", action="store_true", help="replace existing files")
    nw.set_defaults(func=cmd_new)

    r = sub.add_parser("run", help="run a closed-loop co-simulation")
    r.add_argument(
        "--controller",
        help=f"{' | '.join(sorted(CONTROLLERS))} | PATH.fmu | FILE.py [{DEFAULT_CONTROLLER}]",
    )
    r.add_argument("--scenario", help=f"{scenarios} | FILE [paper]")
    r.add_argument(
        "--system",
        help="a system file (TOML/JSON) or an SSP (.ssp/.ssd) instead of controller+scenario",
    )
    r.add_argument("--step", type=_positive_float, help=step_help)
    r.add_argument(
        "--stop-time", type=_positive_float, help=f"stop time [s] [{DEFAULT_STOP_TIME:g}]"
    )
    r.add_argument(
        "--algorithm", choices=ALGORITHMS, help=f"master algorithm [{DEFAULT_ALGORITHM}]"
    )
    r.add_argument("--engine", choices=ENGINES, default=DEFAULT_ENGINE, help=engine_help)
    r.add_argument("--track", choices=tuple(TRACKS), help=track_help)
    r.add_argument("--out", help="results folder [a new folder under results/]")
    r.add_argument(
        "--overwrite", action="store_true", help="replace an existing non-empty --out folder"
    )
    r.add_argument(
        "--step-timeout",
        type=_positive_float,
        default=DEFAULT_STEP_TIMEOUT,
        help=f"end the run when one step takes longer [s] [{DEFAULT_STEP_TIMEOUT:g}]",
    )
    r.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="where FMUs are built")
    r.add_argument(
        "--param",
        action="append",
        type=_param,
        metavar="INSTANCE.NAME=VALUE",
        help="set an FMU parameter (repeatable)",
    )
    from .engine.observers import DEFAULT_FORMAT, TIMESERIES_FORMATS
    from .recording import NOT_RECORDED_BY_DEFAULT, RECORD_ALL

    r.add_argument(
        "--record",
        action="append",
        metavar="VARS",
        help=f"variables to write to the time series: names, globs (plant.*) or {RECORD_ALL}; "
        "repeatable or comma-separated [every output but "
        f"{', '.join(NOT_RECORDED_BY_DEFAULT)}]",
    )
    r.add_argument(
        "--format",
        choices=TIMESERIES_FORMATS,
        default=DEFAULT_FORMAT,
        help=f"time-series file: parquet (units in its schema) or csv (+ columns.json) "
        f"[{DEFAULT_FORMAT}]",
    )
    every = r.add_mutually_exclusive_group()
    every.add_argument(
        "--output-interval",
        type=_positive_float,
        metavar="S",
        help="time between rows of the time series [s], a whole number of steps [the step]",
    )
    every.add_argument(
        "--record-every",
        type=_positive_int,
        metavar="N",
        help="deprecated, use --output-interval: one row every N steps",
    )
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    loud = r.add_mutually_exclusive_group()
    loud.add_argument(
        "-q", "--quiet", action="store_true", help="print one line: outcome and folder"
    )
    loud.add_argument("-v", "--verbose", action="store_true", help="also print the FMU logs")
    r.add_argument(
        "--tracking-eos",
        type=_positive_float,
        default=EOS_POS,
        help=f"tracking verdict: end-of-segment bound on the mean |error| [m] [{EOS_POS:g}]",
    )
    r.add_argument(
        "--tracking-psi",
        type=_positive_float,
        default=EOS_PSI,
        help=f"tracking verdict: end-of-segment bound in psi [rad] [{EOS_PSI:g}]",
    )
    r.add_argument(
        "--tracking-recovery",
        type=_positive_float,
        default=RECOVERY,
        help=f"tracking verdict: time to re-enter the band after an event [s] [{RECOVERY:g}]",
    )
    r.set_defaults(func=cmd_run)

    c = sub.add_parser("compare", help="fly several controllers on one scenario; one report")
    c.add_argument("--scenario", default="paper", help=f"{scenarios} | FILE")
    c.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help=f"comma-separated names, FMU paths or controller files [{','.join(CONTROLLERS)}]",
    )
    c.add_argument(
        "--step", type=_positive_float, default=DEFAULT_STEP, help="communication step [s]"
    )
    c.add_argument(
        "--stop-time",
        type=_positive_float,
        help=f"stop time [s] [scenario's, {DEFAULT_STOP_TIME:g}]",
    )
    c.add_argument("--algorithm", choices=ALGORITHMS, default=DEFAULT_ALGORITHM)
    c.add_argument("--engine", choices=ENGINES, default=DEFAULT_ENGINE, help=engine_help)
    c.add_argument("--track", choices=tuple(TRACKS), default=DEFAULT_TRACK, help=track_help)
    c.add_argument("--out", help="report folder [a new folder under results/]")
    c.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="where FMUs are built")
    c.add_argument("--workers", type=_positive_int, help="parallel processes [CPU count]")
    c.set_defaults(func=cmd_compare)

    e = sub.add_parser("export", help="FMUs, an SSP archive and a container FMU for other tools")
    e.add_argument(
        "--controller",
        default=DEFAULT_CONTROLLER,
        help=f"{' | '.join(CONTROLLERS)} | PATH.fmu | FILE.py [{DEFAULT_CONTROLLER}]",
    )
    e.add_argument("--scenario", default="paper", help=f"{scenarios} | FILE")
    e.add_argument(
        "--step", type=_positive_float, default=DEFAULT_STEP, help="communication step [s]"
    )
    e.add_argument(
        "--stop-time", type=_positive_float, help=f"stop time [s] [{DEFAULT_STOP_TIME:g}]"
    )
    e.add_argument(
        "--algorithm",
        choices=ALGORITHMS,
        default=DEFAULT_ALGORITHM,
        help=f"algorithm recorded in the SSP annotation [{DEFAULT_ALGORITHM}]",
    )
    e.add_argument("--track", choices=tuple(TRACKS), default=DEFAULT_TRACK, help=track_help)
    e.add_argument("--out", required=True, help="output folder")
    e.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="where FMUs are built")
    e.set_defaults(func=cmd_export)

    inf = sub.add_parser("info", help="ports and parameters of an FMU or a project model")
    inf.add_argument("target", help="an FMU file, a model (QANFTC, ...) or a controller key")
    inf.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="where FMUs are built")
    inf.add_argument("--json", action="store_true", help="print JSON instead of a listing")
    inf.set_defaults(func=cmd_info)

    he = sub.add_parser("host-env", help="environment a non-Python FMI host needs (shell)")
    he.set_defaults(func=cmd_host_env)

    rp = sub.add_parser("reproduce", help="regenerate a study's figures and numbers")
    rp.add_argument("study", choices=STUDIES, help="which study")
    rp.add_argument("--out", help="output folder [docs/results/<study>]")
    rp.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="where FMUs are built")
    rp.add_argument(
        "--quick", action="store_true", help="only the 1 ms and 10 ms paper(-feasible) runs"
    )
    rp.add_argument("--workers", type=_positive_int, help="parallel processes [CPU count]")
    rp.add_argument("--track", choices=tuple(TRACKS), default=DEFAULT_TRACK, help=track_help)
    rp.set_defaults(func=cmd_reproduce)

    from .campaign.defaults import DEFAULT_RECYCLE_AFTER
    from .campaign.spec import builtin_specs

    ca = sub.add_parser("campaign", help="many sampled fault cases per controller, on Dask")
    ca.add_argument("--spec", required=True, help=f"{' | '.join(builtin_specs())} | FILE")
    ca.add_argument("--out", required=True, help="campaign folder (empty, or --resume)")
    where = ca.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, help="local worker processes [CPUs]")
    where.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://...)")
    ca.add_argument("--resume", action="store_true", help="continue the campaign in --out")
    ca.add_argument(
        "--keep-timeseries", action="store_true", help="also keep each run's time series"
    )
    ca.add_argument("--n", type=_positive_int, help="number of cases [the spec's]")
    ca.add_argument("--seed", type=int, help="campaign seed [the spec's]")
    ca.add_argument("--step", type=_positive_float, help="communication step [s] [the spec's]")
    ca.add_argument("--stop-time", type=_positive_float, help="stop time [s] [the spec's]")
    ca.add_argument("--engine", choices=ENGINES, help=f"{engine_help}; [the spec's]")
    ca.add_argument("--controllers", help="comma-separated names or FMU paths [the spec's]")
    ca.add_argument(
        "--step-timeout",
        type=_positive_float,
        help="[s] wall time one step may take on a worker [the spec's]",
    )
    ca.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="where FMUs are built")
    ca.add_argument(
        "--recycle-after",
        type=_positive_int,
        default=DEFAULT_RECYCLE_AFTER,
        help=f"replace a worker process after N cases [{DEFAULT_RECYCLE_AFTER}]",
    )
    ca.add_argument("--no-progress", action="store_true", help="no progress bar")
    ca.set_defaults(func=cmd_campaign)

    v = sub.add_parser("validate", help="fmpy validation and port-contract check of FMUs")
    v.add_argument("fmus", nargs="*", help="FMU files (default: every project FMU, built)")
    v.set_defaults(func=cmd_validate)
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv``, run the subcommand; the exit status (see the module doc)."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        return int(args.func(args))
    except UavCosimError as e:
        sys.stderr.write(f"uavcosim {args.command}: error: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("uavcosim: interrupted\n")
        return 130
    except OSError as e:  # a full disk or a vanished folder while writing results
        where = f": {e.filename}" if e.filename else ""
        reason = e.strerror or e
        sys.stderr.write(f"uavcosim {args.command}: error: cannot write{where}: {reason}\n")
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
