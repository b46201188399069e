"""The results folder of one run: the time series (``timeseries.parquet``, or
``timeseries.csv`` with ``columns.json``; :mod:`.recording`), ``summary.json``, PNG figures,
and for a scenario of more than ``LONG_LIST`` events its event list (``events.json``) and
per-event recovery table (``recovery.parquet``) beside ``summary.json``."""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import platform
import sys
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from .engine.observers import COLUMNS_FILE
from .provenance import provenance, utc_now
from .system import System
from .uav.verdict import TrackingRules, tracking_verdict
from .util import LONG_LIST, json_text, sha256_file, to_jsonable

if TYPE_CHECKING:
    from .engine.master import RunResult

PACKAGES = ("uavcosim", "fmpy", "pythonfmu", "numpy", "pandas", "pyarrow", "matplotlib")
RESULTS_ROOT = Path("results")  # parent of the run folders made when no --out is given
EVENTS_FILE = "events.json"  # a long scenario's event list, the injector's ``events`` text
RECOVERY_FILE = "recovery.parquet"  # a long scenario's per-event recovery rows


def new_run_path(root: Path | str, label: str, taken: Callable[[Path], bool] = Path.exists) -> Path:
    """A free path ``root/<timestamp>-<label>`` (``-2``, ... while ``taken``), not created."""
    root = Path(root)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in label)
    base = root / f"{stamp}-{safe}"
    path, i = base, 1
    while taken(path):
        i += 1
        path = Path(f"{base}-{i}")
    return path


def new_run_dir(root: Path | str, label: str) -> Path:
    """Create and return a new folder ``root/<timestamp>-<label>`` (``-2``, ... if taken)."""
    path = new_run_path(root, label)
    path.mkdir(parents=True)
    return path


def versions() -> dict[str, str]:
    """Python, platform and the versions of the packages a run depends on."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def event_list(system: System) -> list[tuple[float, str]]:
    """(time, label) of the scenario events, for metrics and figure marks."""
    sc = system.meta.get("scenario")
    if not sc:
        return []
    from components.fault_fmu.injector import parse_events

    if system.scenario is not None:
        resolved = system.scenario.resolved
    else:
        resolved = parse_events(sc.get("events", []), sc.get("seed", 0))
    labels: dict[float, dict[str, None]] = {}  # time -> its distinct labels, in order
    rotors = {f"rotor{i}": f"R{i}" for i in range(1, 5)}
    for e in resolved:
        tg, a, v = e["target"], e["action"], e["value"]
        r = rotors.get(tg)
        if r is not None:
            lab = f"{r} -{100 * v:.0f}%" if a == "loss" else f"{r} bias {v:+g} N"
        elif tg == "mass":
            lab = f"m = {v:g} kg" if a == "set" else f"m {v:+g} kg"
        else:
            lab = "disturbance"
        at = labels.get(e["time"])
        if at is None:
            labels[e["time"]] = {lab: None}
        else:
            at[lab] = None
    return [(t, ", ".join(v)) for t, v in sorted(labels.items())]


def thrust_limit(system: System) -> float | None:
    """The plant's rotor thrust limit [N] when it clips (``limit_thrust``), else ``None``."""
    from components.plant_fmu.quadrotor import PlantParams

    plant = system.instances.get(system.outcome.instance)
    if plant is None or not plant.parameters.get("limit_thrust", PlantParams.limit_thrust):
        return None
    return float(plant.parameters.get("F_max", PlantParams.F_max))


def schedule_times(system: System) -> list[float] | None:
    """The set-point times [s] of the system's reference schedule (None: no reference)."""
    from components.reference_fmu.schedule import ReferenceParams, parse_schedule

    ref = system.instances.get("reference")
    if ref is None:
        return None
    return [
        r[0] for r in parse_schedule(ref.parameters.get("schedule", ReferenceParams().schedule))
    ]


def last_segment_cut(df: pd.DataFrame, system: System) -> bool:
    """Whether the data end before the reference's last segment does: a later set-point
    is scheduled, so the run (a stop time, a crash, an interrupt) cut that segment."""
    times = schedule_times(system)
    if not times or not len(df):
        return False
    end = float(df["time"].iloc[-1])
    return any(t > end + 0.5 * system.step for t in times)


def setpoint_frame(df: pd.DataFrame, system: System) -> pd.DataFrame:
    """``df`` with the reference columns holding the schedule's set-points.

    With shaped references (the reference's ``shaping`` is not ``step``) the recorded
    ``reference.*_ref`` move smoothly between set-points; tracking metrics are judged
    against the set-points themselves (each row of the schedule holds from its time
    ``t_i``, from the first tick ``t >= t_i - TIME_EPS``), so the segments are the
    schedule's. Step references are returned as they are.
    """
    from components.common.component import TIME_EPS
    from components.reference_fmu.ports import REFERENCE_OUTPUTS
    from components.reference_fmu.schedule import ReferenceParams, parse_schedule

    ref = system.instances.get("reference")
    if ref is None or ref.parameters.get("shaping", "step") == "step":
        return df
    rows = np.array(parse_schedule(ref.parameters.get("schedule", ReferenceParams().schedule)))
    t = df["time"].to_numpy()
    i = np.clip(np.searchsorted(rows[:, 0], t + TIME_EPS, side="right") - 1, 0, None)
    out = df.copy()
    for j, name in enumerate(REFERENCE_OUTPUTS, start=1):
        col = f"reference.{name}"
        if col in out.columns:
            out[col] = rows[i, j]
    return out


def run_metrics(df: pd.DataFrame, system: System) -> dict[str, Any]:
    """The metrics of a run of ``system`` (:func:`orchestration.metrics.summarize`): against
    the set-points, with the plant's thrust limit, recovery against a shaped reference."""
    from . import metrics

    # an event at the last row or after it (a stop time or an interrupt) has no response
    end = float(df["time"].iloc[-1]) - 0.5 * system.step if len(df) else system.start_time
    events = [(t, lab) for t, lab in event_list(system) if t < end]
    judged = setpoint_frame(df, system)
    return metrics.summarize(
        judged,
        events,
        f_max=thrust_limit(system),
        recovery_frame=None if judged is df else df,
        last_segment_cut=last_segment_cut(df, system),
    )


def _files(result: RunResult) -> dict[str, str]:
    """The files of a run folder the summary names: the time series (and the CSV's
    column file) when one was written, the summary."""
    files: dict[str, str] = {}
    if result.output is not None:
        files["timeseries"] = result.output.path.name
        if result.output.format == "csv":
            files["columns"] = COLUMNS_FILE
    files["summary"] = "summary.json"
    return files


def write_summary(
    result: RunResult,
    system: System,
    out_dir: Path,
    extra: dict[str, Any] | None = None,
    plots: bool = True,
    rules: TrackingRules | None = None,
    command: list[str] | None = None,
    started: str | None = None,
    source: Path | str | None = None,
    controller_file: Path | str | None = None,
) -> dict[str, Any]:
    """Compute the metrics and the tracking verdict (``rules``, :mod:`.uav.verdict`), draw
    the figures and write ``summary.json``; return it. ``command`` (default ``sys.argv``),
    ``started`` (UTC), ``source`` (system, SSP or scenario file) and ``controller_file``
    (a controller file the controller FMU was built from) go to its provenance.

    The metrics and figures use ``result.data`` (every row the master kept), whatever the
    time-series file records; ``rows`` counts the rows of that file (of ``result.data``
    when the run wrote none) and ``timeseries`` describes it."""

    df = result.data
    summary: dict[str, Any] = {
        "outcome": result.outcome.to_dict(),
        "system": system.name,
        "algorithm": result.algorithm,
        "order": result.order,
        "steps": result.steps,
        "rows": int(result.rows_written if result.output is not None else len(df)),
        "wall_time_s": result.wall_time,
        "us_per_macro_step": 1e6 * result.wall_time / max(result.steps, 1),
    }
    track = system.meta.get("track")
    if isinstance(track, dict) and "name" in track:
        summary["track"] = track["name"]
    try:
        summary["metrics"] = run_metrics(df, system)
    except Exception as e:  # noqa: BLE001 - metrics must never lose a run's data
        summary["metrics"] = {"error": f"{type(e).__name__}: {e}"}
    summary["tracking"] = tracking_verdict(summary["outcome"], summary["metrics"], rules)
    summary["configuration"] = system.to_dict()
    summary["fmu_sha256"] = {
        n: sha256_file(i.fmu)
        for n, i in system.instances.items()
        if i.fmu is not None and Path(i.fmu).exists()
    }
    summary["versions"] = versions()
    summary["provenance"] = provenance(
        system,
        list(sys.argv) if command is None else command,
        started,
        utc_now(),
        source,
        controller_file,
    )
    summary["fmu_messages"] = {n: m[-20:] for n, m in result.messages.items() if m}
    if extra:
        summary.update(extra)
    figures = []
    if plots and len(df) > 1:
        from . import plots as _plots

        try:
            events = [(t, lab) for t, lab in event_list(system) if t <= system.stop_time]
            title = f"{system.name} - {result.outcome.status}"
            figures = [
                str(Path(p).name) for p in _plots.plot_run(df, out_dir, events=events, title=title)
            ]
        except Exception as e:  # noqa: BLE001 - figures must never lose a run's data
            summary["figures_error"] = f"{type(e).__name__}: {e}"
    summary["figures"] = figures
    summary["files"] = _files(result)
    if result.output is not None:
        o = result.output
        summary["timeseries"] = {
            "file": o.path.name,
            "format": o.format,
            "rows": result.rows_written,
            "output_interval_s": o.every * system.step,
            "columns": list(o.columns or ()),
        }
    text = system.scenario.events_text if system.scenario is not None else None
    on_disk, sidecars = detach_event_tables(summary, out_dir, text)
    summary["files"].update(sidecars)
    if sidecars:
        on_disk["files"] = summary["files"]
    (out_dir / "summary.json").write_text(json_text(to_jsonable(on_disk)) + "\n")
    return summary


def _at(tree: Any, path: tuple[str, ...]) -> Any:
    """``tree[path[0]][path[1]]...``, or None where a key is missing."""
    for key in path:
        if not isinstance(tree, dict) or key not in tree:
            return None
        tree = tree[key]
    return tree


def _with(tree: dict, path: tuple[str, ...], value: Any) -> dict:
    """A copy of ``tree`` with ``path`` set to ``value`` (only the dicts on the path are
    copied)."""
    out = dict(tree)
    out[path[0]] = value if len(path) == 1 else _with(tree[path[0]], path[1:], value)
    return out


def detach_event_tables(
    summary: dict[str, Any], out_dir: Path, events_text: str | None = None
) -> tuple[dict[str, Any], dict[str, str]]:
    """The summary as ``summary.json`` holds it, and the files written beside it.

    A scenario of more than ``LONG_LIST`` events keeps its per-event data out of
    ``summary.json`` (``summary`` itself is not changed):

    - ``events.json``: the injector's ``events`` parameter text, verbatim. The scenario's
      event list (``configuration.meta.scenario.events``) and every instance parameter
      ``events`` holding that text (in ``configuration`` and ``provenance``) become
      ``{"file": "events.json", "events": N, "sha256": ...}`` (of the file's text without
      its final newline). ``events_text`` is that text when known
      (``Scenario.events_text``), else it is made again;
    - ``recovery.parquet``: the rows of ``metrics.recovery.events``, one per (merged) event,
      ``peak_abs`` as a struct column; it and ``metrics.events`` (the same times and labels)
      become ``{"file": "recovery.parquet", "rows": N}``.
    """
    disk, files = summary, {}
    scenario_path = ("configuration", "meta", "scenario", "events")
    events = _at(summary, scenario_path)
    if isinstance(events, list) and len(events) > LONG_LIST:
        text = json.dumps(events) if events_text is None else events_text
        (out_dir / EVENTS_FILE).write_text(text + "\n", encoding="utf-8")
        ref = {
            "file": EVENTS_FILE,
            "events": len(events),
            "sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
        }
        disk = _with(disk, scenario_path, ref)
        for root in (("configuration", "instances"), ("provenance", "parameters")):
            for name, inst in (_at(summary, root) or {}).items():
                params = inst.get("parameters", inst) if root[0] == "configuration" else inst
                if isinstance(params, dict) and params.get("events") == text:
                    sub = ("parameters", "events") if root[0] == "configuration" else ("events",)
                    disk = _with(disk, (*root, name, *sub), ref)
        files["events"] = EVENTS_FILE
    recovery_path = ("metrics", "recovery", "events")
    rows = _at(summary, recovery_path)
    if isinstance(rows, list) and len(rows) > LONG_LIST:
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            table = pa.Table.from_pylist(rows)
        except (pa.ArrowException, TypeError, ValueError):  # not one table: stays inline
            return disk, files
        pq.write_table(table, out_dir / RECOVERY_FILE, compression="zstd")
        ref = {"file": RECOVERY_FILE, "rows": len(rows)}
        disk = _with(disk, recovery_path, ref)
        marks = _at(summary, ("metrics", "events"))
        if (
            isinstance(marks, list)
            and len(marks) == len(rows)
            and all(
                m["time"] == r["time"] and m["label"] == r["label"] for m, r in zip(marks, rows)
            )
        ):
            disk = _with(disk, ("metrics", "events"), ref)
        files["recovery"] = RECOVERY_FILE
    return disk, files
