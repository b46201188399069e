"""Reproduction runs: the QANFTC flight requirements, measured through the built FMUs.

``uavcosim reproduce qanftc [--out DIR] [--quick]`` runs the paper scenario with the
``robust`` and ``paper`` configurations at several communication steps, a 200 s run for
boundedness and the extra fault scenarios, in parallel processes (see
:mod:`orchestration.app.fanout`), and writes ``report.md``, ``results.json`` and the
paper-style figures (Figs. 1-3, angles, rotor thrusts) into DIR.

Requirement definitions (used by the tests too):

* end of segment: max ``|error|`` over the last second before each reference change and
  over the last second of the run: < 0.1 m in x, y, z and < 0.05 rad in psi;
* recovery: after each event, the time at which ``max(|e_x|, |e_y|, |e_z|)`` re-enters the
  0.1 m band and stays there until the next event or reference change
  (:func:`orchestration.metrics.recovery_times`): <= 5 s;
* boundedness (200 s run, references held after 70 s): every adaptive estimate's max
  ``|value|`` over the last 50 s <= 1.5 x its ``|value|`` at 70 s, and the peak ``|u2|``,
  ``|u3|`` over the last 50 s <= 1.5 x their peak over the 50 s before 70 s.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UavCosimError
from ..registry import CONTROLLERS, LOOP_MODELS, REALISTIC_LOOP_MODELS, get_model
from ..system import DEFAULT_STEP, DEFAULT_STOP_TIME
from ..uav.tracks import DEFAULT_TRACK, get_track
from ..uav.verdict import BAND, EOS_POS, EOS_PSI
from ..uav.verdict import RECOVERY as RECOVERY_LIMIT
from .fanout import Finished, Job, fan_out

GROWTH_LIMIT = 1.5  # largest growth ratio of the adaptive estimates over the long runs
ESTIMATE_PREFIXES = ("eta1_", "eps_", "W_norm_", "eta_")
SCHEDULE_END = DEFAULT_STOP_TIME  # [s] end of the Table 3 schedule; references held after
LONG_STOP = 200.0  # [s] stop time of the boundedness runs
QANFTC_MODEL = CONTROLLERS["qanftc"]
STUDIES = ("qanftc", "realistic")


@dataclass
class RunSpec:
    """One reproduction flight (the standard closed loop of a scenario)."""

    label: str
    scenario: str
    step: float  # communication step [s]
    stop_time: float = SCHEDULE_END  # [s]
    controller: str = QANFTC_MODEL  # registered controller model
    parameters: dict[str, Any] = field(default_factory=dict)
    events: tuple[float, ...] | None = None  # None: the scenario's event times
    figures: bool = False
    in_process: bool = False  # same components without FMI (tests)
    track: str = DEFAULT_TRACK


def flight_check(df, events=(25.0, 40.0, 50.0)) -> dict[str, Any]:
    """End-of-segment and recovery figures of one run, with pass/fail per requirement."""
    from .. import metrics

    eos = metrics.end_of_segment_errors(df)
    worst = {ax: max(s[ax] for s in eos) for ax in ("x", "y", "z", "psi")}
    rec = metrics.recovery_times(df, list(events), band=BAND) if events else []
    recovery = {f"{e['time']:g}": e["recovery_time"] for e in rec}
    ok_eos = all(worst[a] < EOS_POS for a in "xyz") and worst["psi"] < EOS_PSI
    ok_rec = all(v is not None and v <= RECOVERY_LIMIT for v in recovery.values())
    return {
        "end_of_segment_worst": worst,
        "end_of_segment": eos,
        "recovery": recovery,
        "eos_ok": ok_eos,
        "recovery_ok": ok_rec,
    }


def boundedness(df, t_ref: float = SCHEDULE_END, window: float = 50.0) -> dict[str, Any]:
    """Growth ratios of the adaptive estimates and of peak |u2|, |u3| (see module doc)."""
    t = df["time"].to_numpy()
    last = t >= t[-1] - window
    before = (t >= t_ref - window) & (t <= t_ref + 1e-9)
    i_ref = int(np.argmin(np.abs(t - t_ref)))
    ratios: dict[str, float] = {}
    for col in df.columns:
        name = col.split("diag.", 1)[-1] if "diag." in col else None
        if name is None or not name.startswith(ESTIMATE_PREFIXES):
            continue
        v = np.abs(df[col].to_numpy())
        ref = v[i_ref]
        ratios[name] = (
            float(v[last].max() / ref)
            if ref > 1e-12
            else (0.0 if v[last].max() <= 1e-12 else math.inf)
        )
    for u in ("u2", "u3"):
        v = np.abs(df[f"controller.{u}"].to_numpy())
        ratios[f"peak_{u}"] = float(v[last].max() / max(v[before].max(), 1e-12))
    worst = max(ratios, key=lambda k: ratios[k]) if ratios else None
    return {
        "ratios": ratios,
        "worst": worst,
        "worst_ratio": ratios[worst] if worst is not None else None,
        "ok": all(r <= GROWTH_LIMIT for r in ratios.values()),
    }


def _run_one(spec: RunSpec, fmu_dir: str, out_dir: str) -> dict[str, Any]:
    """Fly ``spec``; its outcome, requirement figures, RMSE, effort and thrust extremes.

    Parameters
    ----------
    spec : RunSpec
        The flight.
    fmu_dir : str
        Where the FMUs are built.
    out_dir : str
        Where a decimated figure frame ``<label>.pkl`` goes (``spec.figures`` only).

    Returns
    -------
    dict
        JSON-ready figures of the run (``frame`` names the pickled frame, if any).
    """
    from .. import metrics
    from ..engine.master import simulate
    from ..scenario import get_scenario, standard_system

    fmu_dir_p = Path(fmu_dir)
    sc = get_scenario(spec.scenario)
    system = standard_system(
        fmu_dir_p / get_model(spec.controller).fmu_file,
        fmu_dir_p,
        sc,
        step=spec.step,
        stop_time=spec.stop_time,
        controller_parameters=spec.parameters,
        track=spec.track,
    )
    if spec.in_process:
        from ..build import in_process

        system = in_process(system)
    t0 = time.perf_counter()
    r = simulate(system)
    wall = time.perf_counter() - t0
    df = r.data
    events = (
        spec.events
        if spec.events is not None
        else tuple(e for e in sc.event_times() if e < min(spec.stop_time, SCHEDULE_END))
    )
    out: dict[str, Any] = {
        "label": spec.label,
        "scenario": spec.scenario,
        "step": spec.step,
        "stop_time": spec.stop_time,
        "parameters": spec.parameters,
        "outcome": r.outcome.to_dict(),
        "wall_time_s": wall,
    }
    scheduled = df[df["time"] <= SCHEDULE_END + 1e-9]
    if r.outcome.status == "completed":
        out.update(flight_check(scheduled, events))
        if spec.stop_time > SCHEDULE_END:
            out["boundedness"] = boundedness(df)
    if r.outcome.status == "completed":
        tr = metrics.tracking_metrics(scheduled)["overall"]
        out["rmse"] = {a: tr[a]["rmse"] for a in ("x", "y", "z", "psi")}
        eff = metrics.control_effort(scheduled, spec.step)["overall"]
        out["effort"] = {u: eff[u]["integral_u2"] for u in ("u1", "u2", "u3", "u4")}
    thr = metrics.thrust_extremes(df)
    out["min_rotor_thrust"] = thr["effective"]["min"] if thr.get("effective") else None
    out["peak_u1"] = float(np.abs(df["controller.u1"]).max())
    if spec.figures:
        step = max(1, int(round(0.01 / spec.step)))
        small = scheduled.iloc[::step].reset_index(drop=True)
        path = Path(out_dir) / f"{spec.label}.pkl"
        small.to_pickle(path)
        out["frame"] = str(path)
    return out


PAPER_EVENTS = (25.0, 40.0, 50.0)  # the events the recovery requirement names
# the two 1 ms paper-scenario runs drawn in the figures, and their legends
FIGURE_EVENTS = [(25.0, "R1 -25%, R3 -30%"), (40.0, "m = 1.1 kg"), (50.0, "R2 -40%, R4 -40%")]


def _ms(h: float) -> str:
    """A step in milliseconds for labels: ``0.001`` -> ``"1"``."""
    return f"{h * 1000:g}"


FIGURE_LEGENDS = {
    f"robust-{_ms(DEFAULT_STEP)}ms-{LONG_STOP:g}s": "QANFTC robust",
    f"paper-{_ms(DEFAULT_STEP)}ms": "QANFTC paper",
}


def qanftc_specs(quick: bool = False) -> list[RunSpec]:
    """The QANFTC study: robust and paper configurations over steps and scenarios.

    Parameters
    ----------
    quick : bool
        Only the 1 ms and 10 ms paper-scenario runs.

    Returns
    -------
    list of RunSpec
        The figure runs first.
    """
    paper_cfg = {"configuration": "paper"}
    h1 = DEFAULT_STEP

    def paper(kind: str, h: float, long: bool = False, **kw: Any) -> RunSpec:
        label = f"{kind}-{_ms(h)}ms" + (f"-{LONG_STOP:g}s" if long else "")
        if long:
            kw["stop_time"] = LONG_STOP
        return RunSpec(label, "paper", h, events=PAPER_EVENTS, **kw)

    specs = [
        paper("robust", h1, long=True, figures=True),
        paper("paper", h1, parameters=paper_cfg, figures=True),
        paper("robust", 0.010, long=True),
        paper("paper", 0.010, parameters=paper_cfg),
    ]
    if quick:
        return specs
    specs += [paper("robust", 0.002, long=True), paper("robust", 0.005), paper("robust", 0.020)]
    specs += [paper("paper", h, parameters=paper_cfg) for h in (0.002, 0.005, 0.020)]
    for sc in ("rotor-loss", "bias", "gust"):
        for h in (h1, 0.010):
            specs.append(RunSpec(f"robust-{sc}-{_ms(h)}ms", sc, h))
    prefilter = {"prefilter_omega": 1.5}  # the optional departure, for comparison
    specs += [
        RunSpec(
            f"robust+prefilter-rotor-loss-{_ms(0.010)}ms", "rotor-loss", 0.010, parameters=prefilter
        ),
        paper("robust+prefilter", 0.010, parameters=prefilter),
    ]
    return specs


def _fmt(v: Any, nd: int = 4) -> str:
    """A table cell: ``-`` for missing, ``inf``, fixed-point floats."""
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "inf"
    return f"{v:.{nd}f}" if isinstance(v, float) else str(v)


def _row(r: dict[str, Any]) -> str:
    """One run's line of the report table."""
    o = r["outcome"]
    status = (
        o["status"] if o["status"] == "completed" else f"**{o['status']} at {o['time']:.2f} s**"
    )
    w = r.get("end_of_segment_worst") or {}
    rec = r.get("recovery") or {}
    rec_s = " / ".join(f"{k}: {_fmt(v, 2)}" for k, v in rec.items()) or "-"
    ok = "yes" if r.get("eos_ok") and r.get("recovery_ok") else "no"
    b = r.get("boundedness")
    growth = f"{b['worst']} {b['worst_ratio']:.2f} ({'ok' if b['ok'] else 'FAIL'})" if b else "-"
    rm = r.get("rmse") or {}
    eff = r.get("effort") or {}
    rmse = " / ".join(_fmt(rm.get(a), 3) for a in ("x", "y", "z", "psi")) if rm else "-"
    effort = " / ".join(f"{eff[u]:.3g}" for u in ("u1", "u2", "u3", "u4")) if eff else "-"
    return (
        f"| {r['label']} | {r['scenario']} | {r['step'] * 1000:g} ms | {status} | "
        f"{_fmt(w.get('x'))} | {_fmt(w.get('y'))} | {_fmt(w.get('z'))} | "
        f"{_fmt(w.get('psi'))} | {rec_s} | {ok} | {growth} | {rmse} | {effort} | "
        f"{_fmt(r.get('min_rotor_thrust'), 1)} | {_fmt(r.get('peak_u1'), 1)} | "
        f"{r['wall_time_s']:.1f} s |"
    )


def _figures(results: list[dict[str, Any]], out: Path) -> list[Path]:
    """The figure set of the runs that kept a frame (the frames are then deleted)."""
    import pandas as pd

    from .. import plots

    frames = {}
    for r in results:
        if r.get("frame"):
            frames[r["label"]] = pd.read_pickle(r.pop("frame"))
            Path(out / f"{r['label']}.pkl").unlink(missing_ok=True)
    if not frames:
        return []
    runs = {FIGURE_LEGENDS.get(k, k): v for k, v in frames.items()}
    detail = f"(paper scenario, {_ms(DEFAULT_STEP)} ms)"
    titles = {"positions": f"Fig. 1: x, y, z {detail}", "controls": f"Fig. 2: u1..u4 {detail}"}
    return [path for _, path in plots.figure_set(runs, out, FIGURE_EVENTS, titles=titles)]


def write_report(results: list[dict[str, Any]], out: Path, title: str) -> Path:
    """Write ``report.md``, ``results.json`` and the figures into ``out``.

    Parameters
    ----------
    results : list of dict
        :func:`_run_one` results in report order (``frame`` entries are consumed).
    out : pathlib.Path
        Output folder.
    title : str
        Report title.

    Returns
    -------
    pathlib.Path
        ``report.md``.
    """
    figs = _figures(results, out)
    lines = [
        f"# {title}",
        "",
        "Generated by `uavcosim reproduce qanftc` through the built FMUs (Gauss-Seidel, "
        "plant RK4 sub-steps of 1 ms). Requirements: end-of-segment |error| < 0.1 m "
        "(x, y, z) and < 0.05 rad (psi); recovery into the 0.1 m band <= 5 s after each "
        "event; 200 s growth ratios <= 1.5 (definitions in "
        "`orchestration/app/reproduce.py`).",
        "",
        "| run | scenario | step | outcome | EoS x [m] | EoS y [m] | EoS z [m] "
        "| EoS psi [rad] "
        "| recovery after event [s] | meets EoS + recovery | worst 200 s growth | "
        "RMSE x / y / z [m] / psi [rad] (0-70 s) | effort int u1^2 / u2^2 / u3^2 / u4^2 | "
        "min rotor thrust [N] | peak u1 [N] | wall |",
        "|" + "---|" * 16,
    ]
    lines += [_row(r) for r in results]
    lines += [
        "",
        "Recovery is measured from the event to the re-entry into the band; at 40 s "
        "and 50 s a reference step coincides with the event, so those times include the "
        "step response. `-` means the run did not complete or the value does not apply.",
        "",
    ]
    for f in figs:
        lines.append(f"![{f.stem}]({f.name})")
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    return report


def reproduce(
    which: str,
    out: Path,
    fmu_dir: Path,
    quick: bool = False,
    workers: int | None = None,
    progress: Callable[[str], None] = print,
    track: str = DEFAULT_TRACK,
) -> Path:
    """Run a study's flights in parallel processes and write its report.

    Parameters
    ----------
    which : str
        The study: ``qanftc`` (the paper track) or ``realistic`` (the realistic track,
        :mod:`orchestration.app.realistic`).
    out : pathlib.Path
        Output folder (created).
    fmu_dir : pathlib.Path
        Where the FMUs are built (missing or stale ones are built first).
    quick : bool
        Only the 1 ms and 10 ms paper-scenario runs.
    workers : int, optional
        Parallel processes (default: CPU count, capped at the number of runs).
    progress : callable
        Receives one line per finished run.
    track : str
        The track the ``qanftc`` study flies (the ``realistic`` study has its own).

    Returns
    -------
    pathlib.Path
        ``report.md``.
    """
    from ..build import ensure_fmus

    if which == "realistic":
        from .realistic import reproduce_realistic

        return reproduce_realistic(out, fmu_dir, quick, workers, progress)
    if which != "qanftc":
        raise UavCosimError(f"reproduce: unknown study {which!r}; known: {', '.join(STUDIES)}")
    specs = [replace(s, track=track) for s in qanftc_specs(quick)]
    controllers = list(dict.fromkeys(s.controller for s in specs))
    loop = REALISTIC_LOOP_MODELS if get_track(track).sensor else LOOP_MODELS
    ensure_fmus(list(loop) + controllers, fmu_dir, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [Job(_run_one, (s, str(fmu_dir), str(out))) for s in specs]

    def report(done: Finished[dict[str, Any]]) -> None:
        r = done.result
        progress(
            f"[{done.done}/{done.total}] {r['label']}: {r['outcome']['status']} "
            f"({r['wall_time_s']:.1f} s, {done.elapsed:.0f} s elapsed)"
        )

    ordered = fan_out(jobs, workers, report)
    title = "QANFTC reproduction: robust and paper configurations"
    if track != DEFAULT_TRACK:
        title += f" ({track} track)"
    return write_report(ordered, out, title)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: uavcosim reproduce qanftc")
