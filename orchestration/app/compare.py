"""``uavcosim compare``: several controllers on one scenario, one report (MD + HTML).

Each controller flies the same system (only the controller FMU differs) in its own
process when more than one core is free (pythonfmu FMUs share one interpreter per
process, so processes are what scales). The report has paper-style figures with the
controllers overlaid (Fig. 1 positions, Fig. 2 u1..u4, Fig. 3 3D trajectories, plus angles
and rotor thrusts, event times marked), metric tables overall and per Table 3 segment, and a
generated verdict line per controller.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..engine.inprocess import DEFAULT_ENGINE, archive_component, in_process_engine
from ..errors import UavCosimError
from ..system import DEFAULT_ALGORITHM, DEFAULT_STEP
from ..uav.tracks import DEFAULT_TRACK
from .controllers import controller_variables, prepare_loop, resolve_controller
from .fanout import Finished, Job, fan_out, worker_count

AXES = ("x", "y", "z", "psi")


def _run_controller(
    label: str,
    ctrl_path: str,
    scenario: str,
    fmu_dir: str,
    step: float,
    stop_time: float | None,
    algorithm: str,
    out_dir: str,
    track: str = DEFAULT_TRACK,
    ctrl_vars: list[str] | None = None,
    engine: str = DEFAULT_ENGINE,
) -> dict[str, Any]:
    """One controller's flight (a fan-out job): its summary and a figure frame.

    Writes the time series (``timeseries.parquet``, the default recording of
    :mod:`..recording`) and ``summary.json`` into ``out_dir`` and a frame decimated to
    10 ms, ``figure_data.pkl``, whose path is returned under ``frame``.
    """
    from ..engine.master import simulate
    from ..recording import plan_recording
    from ..results import write_summary
    from ..scenario import get_scenario, standard_system

    sc = get_scenario(scenario)
    system = standard_system(
        Path(ctrl_path),
        Path(fmu_dir),
        sc,
        step=step,
        stop_time=stop_time,
        algorithm=algorithm,
        name=f"{sc.name}-{label}",
        track=track,
        controller_variables=set(ctrl_vars) if ctrl_vars is not None else None,
    )
    if engine == "in-process":
        system = in_process_engine(system)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = simulate(system, output=plan_recording(system).output(out))
    summary = write_summary(r, system, out, plots=False, extra={"engine": engine})
    every = max(1, int(round(0.01 / step)))
    frame = out / "figure_data.pkl"
    r.data.iloc[::every].reset_index(drop=True).to_pickle(frame)
    return {"label": label, "summary": summary, "frame": str(frame)}


def _get(d: Any, *keys: str | int, default: Any = None) -> Any:
    """``d[k1][k2]...`` through dicts and lists; ``default`` where a key is missing."""
    for k in keys:
        if isinstance(d, dict):
            d = d.get(k)
        elif isinstance(d, list) and isinstance(k, int) and -len(d) <= k < len(d):
            d = d[k]
        else:
            return default
        if d is None:
            return default
    return d


def _num(v: Any, nd: int = 3) -> str:
    """A table cell: ``n/a`` for missing or non-finite, yes/no, fixed or exponent form."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        a = abs(v)
        if a != 0 and (a >= 1e5 or a < 10**-nd):
            return f"{v:.{nd}e}"
        return f"{v:.{nd}f}"
    return str(v)


# -- tables --------------------------------------------------------------------------------
AXIS_UNITS = {"x": "m", "y": "m", "z": "m", "psi": "rad"}
U_UNITS = {"u1": "N", "u2": "N", "u3": "N", "u4": "N m"}


def _recovery_cell(m: dict) -> str:
    evs = _get(m, "recovery", "events", default=[]) or []
    missed = sum(1 for e in evs if e.get("recovery_time") is None)
    if missed:
        return f"not recovered after {missed} of {len(evs)} events"
    return _num(_get(m, "headline", "recovery_time_max"), 2) if evs else "no events"


def outcome_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Outcome, tracking verdict and the headline figures, one row per controller."""
    head = ["controller", "outcome", "crash time [s]", "tracking", "worst EoS pos [m]"]
    head += ["worst EoS psi [rad]", "max recovery [s]"]
    rows = []
    for r in results:
        s = r["summary"]
        m = s.get("metrics", {})
        o = s["outcome"]
        v = s.get("tracking") or {}
        failed = len(v.get("failed", []))
        verdict = v.get("status", "n/a") + (f" ({failed} items)" if failed else "")
        row = [r["label"], o["status"], _num(o["time"], 2) if o["status"] != "completed" else "-"]
        row += [verdict, _num(_get(m, "headline", "end_of_segment_pos_max"), 4)]
        row += [_num(_get(m, "headline", "end_of_segment_psi_max"), 4), _recovery_cell(m)]
        rows.append(row)
    return head, rows


def tracking_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """RMSE and largest |error| over the whole run, per axis with its unit."""
    head = ["controller"] + [f"RMSE {a} [{u}]" for a, u in AXIS_UNITS.items()]
    head += [f"max abs e_{a} [{u}]" for a, u in AXIS_UNITS.items()]
    rows = []
    for r in results:
        m = r["summary"].get("metrics", {})
        row = [r["label"]] + [_num(_get(m, "tracking", "overall", a, "rmse")) for a in AXES]
        row += [_num(_get(m, "tracking", "overall", a, "max_abs")) for a in AXES]
        rows.append(row)
    return head, rows


def effort_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Control effort: the integral of u_i^2, the peak |u_i| and the total variation."""
    head = ["controller"] + [f"int {u}^2 dt [{v}^2 s]" for u, v in U_UNITS.items()]
    head += [f"peak abs {u} [{v}]" for u, v in U_UNITS.items()]
    head += [f"TV {u} [{v}]" for u, v in U_UNITS.items()]
    rows = []
    for r in results:
        m = r["summary"].get("metrics", {})
        row = [r["label"]]
        for key in ("integral_u2", "peak_abs", "total_variation"):
            row += [_num(_get(m, "control_effort", "overall", u, key), 1) for u in U_UNITS]
        rows.append(row)
    return head, rows


def thrust_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Rotor thrust range: applied (the plant's, when it reports it) and effective."""
    head = ["controller", "min applied F [N]", "max applied F [N]", "min effective F [N]"]
    head += ["max effective F [N]", "time saturated [s]", "time allocation clipped [s]"]
    rows = []
    for r in results:
        m = r["summary"].get("metrics", {})
        h = _get(m, "headline", default={}) or {}
        rows.append(
            [
                r["label"],
                _num(h.get("thrust_applied_min"), 1),
                _num(h.get("thrust_applied_max"), 1),
                _num(_get(m, "thrust", "effective", "min"), 1),
                _num(_get(m, "thrust", "effective", "max"), 1),
                _num(h.get("time_saturated"), 2)
                if h.get("time_saturated") is not None
                else "no rotor limit",
                _num(h.get("time_allocation_clipped"), 2)
                if h.get("time_allocation_clipped") is not None
                else "no allocation limit",
            ]
        )
    return head, rows


def _per_segment(results: list[dict], cells, n_cells: int) -> list[list[str]]:
    """Rows ``segment, controller, cells(seg, eos)`` for every Table 3 segment."""
    rows = []
    nseg = max(
        len(_get(r["summary"], "metrics", "tracking", "segments", default=[])) for r in results
    )
    for i in range(nseg):
        for r in results:
            m = r["summary"].get("metrics", {})
            seg = _get(m, "tracking", "segments", i)
            eos = _get(m, "end_of_segment", "segments", i) or _get(m, "end_of_segment", i)
            if seg is None:
                rows.append([f"#{i + 1}", r["label"]] + ["n/a (no data)"] * n_cells)
                continue
            rows.append([f"#{i + 1} {seg['t_start']:g}-{seg['t_end']:g} s", r["label"]])
            rows[-1] += cells(seg, eos)
    return rows


def segment_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """RMSE and largest |error| per Table 3 segment."""
    head = ["segment", "controller"] + [f"RMSE {a} [{u}]" for a, u in AXIS_UNITS.items()]
    head += [f"max abs e_{a} [{u}]" for a, u in AXIS_UNITS.items()]

    def cells(seg, eos):
        return [_num(_get(seg, a, "rmse")) for a in AXES] + [
            _num(_get(seg, a, "max_abs")) for a in AXES
        ]

    return head, _per_segment(results, cells, 8)


def end_of_segment_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Largest and mean |error| over the last second of each Table 3 segment."""
    head = ["segment", "controller"] + [f"EoS max {a} [{u}]" for a, u in AXIS_UNITS.items()]
    head += [f"EoS mean {a} [{u}]" for a, u in AXIS_UNITS.items()]

    def cells(seg, eos):
        return [_num(_get(eos, a), 4) for a in AXES] + [_num(_get(eos, "mean", a), 4) for a in AXES]

    return head, _per_segment(results, cells, 8)


def step_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    head = [
        "step at [s]",
        "axis",
        "from -> to [m; rad for psi]",
        "controller",
        "settling 2 % [s]",
        "settling 0.1 [s]",
        "overshoot [%]",
    ]
    keyed: dict[tuple, dict[str, dict]] = {}
    for r in results:
        for st in _get(r["summary"], "metrics", "steps", "steps", default=[]) or []:
            keyed.setdefault((st["t_step"], st["axis"], st["from"], st["to"]), {})[r["label"]] = st
    rows = []
    for (t, ax, a, b), per in sorted(keyed.items()):
        for r in results:
            st = per.get(r["label"])
            rows.append(
                [
                    f"{t:g}",
                    ax,
                    f"{a:g} -> {b:g}",
                    r["label"],
                    _num(_get(st, "settling_time_rel"), 2) if st else "n/a (no data)",
                    _num(_get(st, "settling_time_abs"), 2) if st else "n/a (no data)",
                    _num(_get(st, "overshoot_pct"), 1) if st else "n/a (no data)",
                ]
            )
    return head, rows


def _reference_step_times(results: list[dict]) -> set[float]:
    """Times [s] at which a reference segment starts (the Table 3 steps)."""
    out: set[float] = set()
    for r in results:
        segs = _get(r["summary"], "metrics", "segments", default=[]) or []
        out.update(float(seg["t_start"]) for seg in segs[1:])
    return out


def recovery_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Peak error and recovery after each fault or disturbance event. An event at the time
    of a reference step is marked: its window holds the step's transient too, so its
    figures are not the fault's alone (the steps have their own table)."""
    head = ["event at [s]", "event", "with a reference step", "controller"]
    head += [f"peak abs e_{a} [{u}]" for a, u in AXIS_UNITS.items()]
    head += ["recovery into 0.1 m [s]"]
    rows = []
    steps = _reference_step_times(results)
    evs: dict[float, tuple[str, dict[str, dict]]] = {}
    for r in results:
        for e in _get(r["summary"], "metrics", "recovery", "events", default=[]) or []:
            evs.setdefault(e["time"], (e.get("label", ""), {}))[1][r["label"]] = e
    for t, (label, per) in sorted(evs.items()):
        with_step = "yes" if any(abs(t - ts) < 1e-6 for ts in steps) else "no"
        for r in results:
            e = per.get(r["label"])
            if e is None:
                rows.append([f"{t:g}", label, with_step, r["label"]] + ["n/a (no data)"] * 5)
                continue
            rec = e.get("recovery_time")
            rows.append(
                [f"{t:g}", label, with_step, r["label"]]
                + [_num(_get(e, "peak_abs", a)) for a in AXES]
                + [_num(rec, 2) if rec is not None else "not recovered"]
            )
    return head, rows


VERDICT_METRICS = (
    ("RMSE x", ("tracking", "overall", "x", "rmse"), "m"),
    ("RMSE y", ("tracking", "overall", "y", "rmse"), "m"),
    ("RMSE z", ("tracking", "overall", "z", "rmse"), "m"),
    ("RMSE psi", ("tracking", "overall", "psi", "rmse"), "rad"),
    ("worst end-of-segment error", ("headline", "end_of_segment_pos_max"), "m"),
    ("longest recovery", ("headline", "recovery_time_max"), "s"),
    ("thrust effort int u1^2", ("control_effort", "overall", "u1", "integral_u2"), "N^2 s"),
    ("chattering TV u2", ("control_effort", "overall", "u2", "total_variation"), "N"),
    ("chattering TV u3", ("control_effort", "overall", "u3", "total_variation"), "N"),
    ("peak |u1|", ("control_effort", "overall", "u1", "peak_abs"), "N"),
)


def verdicts(results: list[dict]) -> list[str]:
    """One line per controller: outcome, and its best and worst metric relative to the
    median of all controllers (for a single controller: relative to nothing, so the
    line names its best and worst tracking axis)."""
    lines = []
    values = {
        name: [_get(r["summary"].get("metrics", {}), *path) for r in results]
        for name, path, _ in VERDICT_METRICS
    }
    for i, r in enumerate(results):
        o = r["summary"]["outcome"]
        head = (
            "completed"
            if o["status"] == "completed"
            else f"{o['status']} at t = {o['time']:.2f} s ({o['reason']})"
        )
        ratios = []
        for name, _path, unit in VERDICT_METRICS:
            vals = [v for v in values[name] if isinstance(v, (int, float)) and math.isfinite(v)]
            v = values[name][i]
            if not isinstance(v, (int, float)) or not math.isfinite(v) or len(vals) < 2:
                continue
            med = sorted(vals)[len(vals) // 2]
            ratios.append(((v + 1e-12) / (med + 1e-12), name, v, unit))
        if ratios:
            best, worst = min(ratios), max(ratios)
            lines.append(
                f"**{r['label']}**: {head}; best: {best[1]} {_num(best[2])} {best[3]} "
                f"({best[0]:.2f}x the median); worst: {worst[1]} {_num(worst[2])} "
                f"{worst[3]} ({worst[0]:.2f}x the median)"
            )
        else:
            rm = {
                a: _get(r["summary"].get("metrics", {}), "tracking", "overall", a, "rmse")
                for a in "xyz"
            }
            rm = {a: v for a, v in rm.items() if v is not None}
            if rm:
                b, w = min(rm, key=lambda a: rm[a]), max(rm, key=lambda a: rm[a])
                lines.append(
                    f"**{r['label']}**: {head}; best tracked axis {b} (RMSE "
                    f"{_num(rm[b])} m), worst {w} (RMSE {_num(rm[w])} m)"
                )
            else:
                lines.append(f"**{r['label']}**: {head}")
    return lines


# -- rendering -----------------------------------------------------------------------------
def _md_table(head, rows) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(row) + " |" for row in rows]
    return out


def _html_table(head, rows) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<div class='tw'><table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table></div>"


def _inline(text: str) -> str:
    """``**bold**`` and backticks of the verdict lines as HTML."""
    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


def write_reports(
    results: list[dict], out: Path, title: str, intro: list[str], events: list[tuple[float, str]]
) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` (figures inlined) for ``results`` into ``out``.

    Parameters
    ----------
    results : list of dict
        ``_run_controller`` results in report order.
    out : pathlib.Path
        Report folder; the figure set is written there too.
    title : str
        Report title.
    intro : list of str
        Paragraphs before the verdict.
    events : list of (float, str)
        Event times [s] and labels marked in the figures.

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        ``report.md`` and ``report.html``.
    """
    import pandas as pd

    from .. import plots

    runs = {r["label"]: pd.read_pickle(r["frame"]) for r in results}
    figs = plots.figure_set(runs, out, events)
    sections = [
        ("Outcome and tracking verdict", outcome_table(results)),
        ("Tracking error over the run", tracking_table(results)),
        ("Control effort", effort_table(results)),
        ("Rotor thrust", thrust_table(results)),
        ("Per Table 3 segment: tracking error", segment_table(results)),
        ("Per Table 3 segment: end-of-segment error (last second)", end_of_segment_table(results)),
        ("Reference steps: settling and overshoot", step_table(results)),
        ("Fault and disturbance events: peak error and recovery", recovery_table(results)),
    ]
    verdict = verdicts(results)
    md = [f"# {title}", ""] + intro + ["", "## Verdict", ""] + [f"- {v}" for v in verdict] + [""]
    for name, (head, rows) in sections:
        md += [f"## {name}", ""] + _md_table(head, rows) + [""]
    md += ["## Figures", ""] + [f"![{cap}]({Path(p).name})" for cap, p in figs] + [""]
    md_path = out / "report.md"
    md_path.write_text("\n".join(md) + "\n")

    css = (
        "body{font-family:sans-serif;max-width:1300px;margin:2em auto;padding:0 1em}"
        ".tw{overflow-x:auto;margin-bottom:1.5em}"
        "table{border-collapse:collapse;font-size:12px}"
        "td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}"
        "th{background:#eee}td:first-child,td:nth-child(2){text-align:left}"
        "img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}"
    )
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title><style>{css}</style></head><body><h1>{html.escape(title)}</h1>"
    ]
    parts += [f"<p>{_inline(p)}</p>" for p in intro if p.strip()]
    parts.append(
        "<h2>Verdict</h2><ul>" + "".join(f"<li>{_inline(v)}</li>" for v in verdict) + "</ul>"
    )
    for name, (head, rows) in sections:
        parts.append(f"<h2>{html.escape(name)}</h2>" + _html_table(head, rows))
    parts.append("<h2>Figures</h2>")
    for cap, p in figs:
        data = base64.b64encode(Path(p).read_bytes()).decode()
        parts.append(
            f"<figure><img alt='{html.escape(cap)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{html.escape(cap)}</figcaption></figure>"
        )
    parts.append("</body></html>")
    html_path = out / "report.html"
    html_path.write_text("\n".join(parts))
    return md_path, html_path


def _label_controllers(controllers: list[str], fmu_dir: Path) -> list[tuple[str, Path, str | None]]:
    """``(label, FMU path, model or None)`` per controller; a label listed twice is refused."""
    resolved: list[tuple[str, Path, str | None]] = []
    for c in controllers:
        path, model = resolve_controller(c, fmu_dir)
        label = model or path.stem
        if label in [r[0] for r in resolved]:
            raise UavCosimError(f"compare: controller {c!r} is listed twice")
        resolved.append((label, path, model))
    return resolved


def compare(
    scenario: str,
    controllers: list[str],
    out: Path,
    fmu_dir: Path,
    step: float = DEFAULT_STEP,
    stop_time: float | None = None,
    algorithm: str = DEFAULT_ALGORITHM,
    workers: int | None = None,
    progress: Callable[[str], None] = print,
    track: str = DEFAULT_TRACK,
    engine: str = DEFAULT_ENGINE,
) -> tuple[Path, Path]:
    """Fly every controller on ``scenario`` and write ``report.md`` and ``report.html``.

    Parameters
    ----------
    scenario : str
        Built-in scenario name or scenario file.
    controllers : list of str
        Controller keys or user FMU paths (labels must be distinct).
    out : pathlib.Path
        Report folder (created); each controller's run goes into ``out/<label>``.
    fmu_dir : pathlib.Path
        Where the project's FMUs are built.
    step : float
        Communication step [s].
    stop_time : float, optional
        Stop time [s] (default: the scenario's).
    algorithm : str
        Master algorithm.
    workers : int, optional
        Parallel processes (default: CPU count, capped at the number of controllers).
    progress : callable
        Receives progress lines.
    track : str
        ``paper`` or ``realistic``.
    engine : str
        ``fmi`` or ``in-process`` (:mod:`..engine.inprocess`; every FMU must be the
        project's, checked before any flight).

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        ``report.md`` and ``report.html``.
    """
    from ..results import event_list
    from ..scenario import get_scenario, standard_system

    if not controllers:
        raise UavCosimError("compare: --controllers is empty")
    sc = get_scenario(scenario)
    resolved = _label_controllers(controllers, fmu_dir)
    prepare_loop(
        [(path, model) for _, path, model in resolved],
        fmu_dir,
        "compare:",
        progress=progress,
        track=track,
    )
    if engine == "in-process":  # a foreign controller FMU is refused before any flight
        for label, path, _ in resolved:
            archive_component(path, f"compare: controller {label!r} ({path})")
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        Job(
            _run_controller,
            (
                label,
                str(path),
                scenario,
                str(fmu_dir),
                step,
                stop_time,
                algorithm,
                str(out / label),
                track,
                _sorted_or_none(controller_variables(path, model)),
                engine,
            ),
        )
        for label, path, model in resolved
    ]
    workers = worker_count(len(jobs), workers)

    def report(done: Finished[dict[str, Any]]) -> None:
        r = done.result
        progress(f"{r['label']}: {r['summary']['outcome']['status']} ({done.elapsed:.0f} s)")

    ordered = fan_out(jobs, workers, report)
    system = standard_system(
        resolved[0][1], fmu_dir, sc, step=step, stop_time=stop_time, track=track
    )
    events = event_list(system)
    intro = [
        f"Scenario `{sc.name}`: {sc.description}",
        f"Track `{track}`. Master: {algorithm}, communication step {step:g} s, "
        f"0-{system.stop_time:g} s; "
        f"controllers run in {workers} process(es). Per-controller time series and "
        f"summaries are in the sub-folders.",
        "EoS = end of segment (max |error| over the last second of a Table 3 segment). "
        "Recovery = time from the event until max(|e_x|, |e_y|, |e_z|) is back inside "
        "0.1 m for good (until the next event or reference change). Effort = integral "
        "of u_i^2 dt; TV = total variation sum |delta u_i| (chattering). Definitions in "
        "`orchestration/metrics.py`.",
    ]
    md, htm = write_reports(ordered, out, f"Controller comparison: {sc.name}", intro, events)
    (out / "comparison.json").write_text(
        json.dumps({r["label"]: r["summary"]["outcome"] for r in ordered}, indent=2) + "\n"
    )
    for r in ordered:
        Path(r["frame"]).unlink(missing_ok=True)
    return md, htm


def _sorted_or_none(names: set[str] | None) -> list[str] | None:
    return sorted(names) if names is not None else None
