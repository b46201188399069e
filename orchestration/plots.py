"""Figures of co-simulation runs, written as PNG files (matplotlib Agg, never a screen).

Every ``plot_*`` function takes ``runs``: one result :class:`pandas.DataFrame` (see
:mod:`orchestration.metrics` for the columns) or a mapping ``{label: DataFrame}`` whose runs
are overlaid, one colour per run (QANFTC blue, SOSMC red, PID green, others from the
``tab10`` cycle), so that a comparison report reuses the same functions. Event times are
drawn as grey dashed vertical lines tagged E1, E2, ... with their key under the figure;
legends sit outside the traces; the control and thrust figures zoom on the bulk of their
signals when rare spikes would flatten them, and mark the clipped extremes. Each line is
reduced to at most ``max_points`` points by a min/max decimation that keeps the envelope of
chattering signals.

The figures follow the paper: :func:`plot_positions` is Fig. 1 (x, y, z vs reference),
:func:`plot_controls` is Fig. 2 (u1..u4), :func:`plot_trajectory_3d` is Fig. 3 (3D path
with the Table 3 set-points); :func:`plot_angles` and :func:`plot_thrusts` add the attitude
and the rotor thrusts. :func:`plot_run` writes the five figures of one run
(``positions.png`` ...); :func:`figure_set` writes the same five as a report's paper-style
set (``fig1_positions.png`` ..., with captions). Figures are built on
:class:`matplotlib.figure.Figure` with an Agg canvas, so the global pyplot state and any
interactive backend are never touched.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import blended_transform_factory

from .errors import PlotError
from .metrics import normalise_events

__all__ = [
    "PlotError",
    "plot_positions",
    "plot_angles",
    "plot_controls",
    "plot_thrusts",
    "plot_trajectory_3d",
    "plot_run",
    "figure_set",
    "as_runs",
]

MAX_POINTS = 5000
SINGLE_LABEL = "simulated"
DPI = 120
_KNOWN_COLOURS = (("qanftc", "tab:blue"), ("sosmc", "tab:red"), ("pid", "tab:green"))
_CYCLE = (
    "tab:blue",
    "tab:red",
    "tab:green",
    "tab:orange",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:gray",
)
_REF_STYLE = dict(color="black", ls="--", lw=1.0, label="reference")


# --------------------------------------------------------------------------- helpers
def as_runs(runs: pd.DataFrame | Mapping[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """Normalise ``runs`` to an ordered ``{label: DataFrame}``.

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run (labelled ``"simulated"``) or several labelled runs.

    Returns
    -------
    dict of str to pandas.DataFrame
    """
    if isinstance(runs, pd.DataFrame):
        return {SINGLE_LABEL: runs}
    if isinstance(runs, Mapping) and runs:
        out = {}
        for k, v in runs.items():
            if not isinstance(v, pd.DataFrame):
                raise PlotError(f"run {k!r} is a {type(v).__name__}, not a DataFrame")
            out[str(k)] = v
        return out
    raise PlotError(f"runs must be a DataFrame or a non-empty mapping of them, got {runs!r}")


def _colours(labels: Sequence[str]) -> dict[str, str]:
    """One colour per run: known controller names keep theirs, others take free ones."""
    out: dict[str, str] = {}
    for lab in labels:
        for key, c in _KNOWN_COLOURS:
            if key in lab.lower() and c not in out.values():
                out[lab] = c
                break
    free = [c for c in _CYCLE if c not in out.values()]
    for i, lab in enumerate(lab for lab in labels if lab not in out):
        out[lab] = free[i % len(free)] if free else _CYCLE[i % len(_CYCLE)]
    return out


def _decimate(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Keep the min and max sample of each of ``max_points // 2`` buckets (and both ends).

    Unlike a plain stride this keeps the envelope of chattering signals.
    """
    n = y.size
    if n <= max_points:
        return t, y
    nb = max(1, max_points // 2)
    m = -(-n // nb)
    Y = np.concatenate([y, np.full(nb * m - n, np.nan)]).reshape(nb, m)
    nan = np.isnan(Y)
    lo = np.where(nan, np.inf, Y).argmin(axis=1)
    hi = np.where(nan, -np.inf, Y).argmax(axis=1)
    base = np.arange(nb) * m
    idx = np.unique(np.concatenate([base + lo, base + hi, [0, n - 1]]))
    idx = idx[idx < n]
    return t[idx], y[idx]


def _get(df: pd.DataFrame, col: str) -> np.ndarray | None:
    return df[col].to_numpy(dtype=float) if col in df.columns else None


def _line(ax, df: pd.DataFrame, col: str, max_points: int, **kw) -> bool:
    y = _get(df, col)
    if y is None:
        return False
    t, y = _decimate(df["time"].to_numpy(dtype=float), y, max_points)
    ax.plot(t, y, **kw)
    return True


EVENT_TAGS_MAX = 40
"""Events tagged and listed one by one in a figure; above, one line collection per axis."""


def _draw_events(axes: Sequence[Any], events: list[tuple[float, str]]) -> None:
    """Dashed vertical lines on every axis, tagged ``E1``, ``E2``, ... above the top one;
    the key (tag, time, label) sits under the figure, off the traces. Beyond
    ``EVENT_TAGS_MAX`` events, thin untagged lines (one artist per axis) and a one-line key."""
    if len(events) > EVENT_TAGS_MAX:
        times = np.array([te for te, _ in events], dtype=float)
        for ax in axes:
            tr = blended_transform_factory(ax.transData, ax.transAxes)
            ax.vlines(times, 0.0, 1.0, transform=tr, color="0.6", lw=0.3, zorder=0)
        if axes:
            axes[0].get_figure().supxlabel(
                f"{len(events)} events from {times.min():g} s to {times.max():g} s "
                "(too many to tag; the event table is in summary.json)",
                fontsize=7,
                color="0.25",
            )
        return
    for ax in axes:
        for te, _ in events:
            ax.axvline(te, color="0.45", ls="--", lw=0.8, zorder=0)
    if not (axes and events):
        return
    top = axes[0]
    tr = blended_transform_factory(top.transData, top.transAxes)
    for i, (te, _lab) in enumerate(events, start=1):
        top.text(te, 1.01, f"E{i}", transform=tr, ha="center", va="bottom", fontsize=7,
                 color="0.25", clip_on=False)  # fmt: skip
    items = [f"E{i} {te:g} s: {lab}" for i, (te, lab) in enumerate(events, start=1)]
    lines, cur = [], ""
    for it in items:  # the key under the figure, wrapped
        if cur and len(cur) + len(it) > 140:
            lines.append(cur)
            cur = ""
        cur = f"{cur}    {it}" if cur else it
    lines.append(cur)
    top.get_figure().supxlabel("\n".join(lines), fontsize=7, color="0.25")


def _outside_legend(ax) -> None:
    """The axis legend, if any, outside the plot area on the right (never over a trace)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7,
                  frameon=False)  # fmt: skip


ROBUST_PERCENTILES = (0.5, 99.5)
"""Percentiles [%] of a signal that set the y-range of the control and thrust figures."""
ROBUST_SPAN_RATIO = 1.6
"""Clip the y-range when the full range is more than this many times the robust one."""


def _robust_ylim(ax, values: Sequence[np.ndarray], unit: str) -> None:
    """Zoom ``ax`` on the bulk of ``values`` when rare spikes would flatten it; mark the
    clipped extremes with triangles at the edge and write their peak values."""
    finite = [v[np.isfinite(v)] for v in values]
    allv = np.concatenate(finite) if finite else np.array([])
    if allv.size < 10:
        return
    lo, hi = np.percentile(allv, ROBUST_PERCENTILES)
    vmin, vmax = float(allv.min()), float(allv.max())
    span = max(hi - lo, 1e-9)
    if (vmax - vmin) <= ROBUST_SPAN_RATIO * span:
        return
    pad = 0.25 * span
    y0, y1 = lo - pad, hi + pad
    ax.set_ylim(y0, y1)
    notes = []
    if vmax > y1:
        notes.append(f"max {vmax:.4g} {unit}")
    if vmin < y0:
        notes.append(f"min {vmin:.4g} {unit}")
    for line in list(ax.get_lines()):
        t, y = line.get_xdata(), line.get_ydata()
        if len(t) != len(y) or not len(y):
            continue
        t, y = np.asarray(t, float), np.asarray(y, float)
        for mask, edge, marker in ((y > y1, y1, "^"), (y < y0, y0, "v")):
            if mask.any():
                tt = t[mask][:: max(1, int(mask.sum()) // 40)]
                ax.plot(tt, np.full(tt.shape, edge), ls="", marker=marker, ms=4,
                        color=line.get_color(), clip_on=False, zorder=6)  # fmt: skip
    ax.text(0.005, 0.02, "clipped view: " + ", ".join(notes), transform=ax.transAxes,
            fontsize=6.5, color="0.3", va="bottom",
            bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.8", alpha=0.85))  # fmt: skip


def _new_figure(nrows: int, height: float, title: str | None, sharex: bool = True):
    fig = Figure(figsize=(10.0, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    if title:
        fig.suptitle(title)
    return fig, list(axes)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _finish_time_axes(axes, events, t_max: float | None) -> None:
    _draw_events(axes, events)
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
    if t_max is not None:
        axes[-1].set_xlim(left=min(0.0, axes[-1].get_xlim()[0]), right=t_max)
    axes[-1].set_xlabel("time [s]")


def _t_max(runs: Mapping[str, pd.DataFrame]) -> float | None:
    ends = [float(df["time"].iloc[-1]) for df in runs.values() if len(df)]
    return max(ends) if ends else None


def _stacked(
    runs,
    path,
    rows,
    events,
    title,
    max_points,
    ref_cols=None,
    height_per_row=2.3,
    dashed=None,
    zero_line=False,
    robust=False,
) -> Path:
    """Shared body of the time-series figures.

    ``rows`` is a list of ``(column suffix, y label)``; ``ref_cols`` maps a row index to a
    reference column drawn once (black dashed); ``dashed`` maps a row index to a per-run
    column drawn dotted in the run's colour (commanded thrusts, attitude references);
    ``zero_line`` draws a thin line at 0; ``robust`` zooms each axis on the bulk of its
    signals and marks the clipped spikes (:func:`_robust_ylim`).
    """
    runs = as_runs(runs)
    events = normalise_events(events)
    colours = _colours(list(runs))
    fig, axes = _new_figure(len(rows), height_per_row * len(rows) + 0.6, title)
    drawn = 0
    t_end = _t_max(runs)
    alpha = 0.85 if len(runs) > 1 else 1.0
    for i, (ax, (col, ylabel)) in enumerate(zip(axes, rows)):
        if zero_line:
            ax.axhline(0.0, color="0.2", lw=0.6, zorder=1)
        if ref_cols and i in ref_cols:
            first = next((df for df in runs.values() if ref_cols[i] in df.columns), None)
            if first is not None:
                _line(ax, first, ref_cols[i], max_points, **_REF_STYLE)
        for lab, df in runs.items():
            c = colours[lab]
            if _line(ax, df, col, max_points, color=c, lw=0.9, label=lab, alpha=alpha):
                drawn += 1
                if t_end is not None and df["time"].iloc[-1] < t_end - 1e-9:
                    # a run that stopped early (crash): mark where it ended
                    y_end = df[col].to_numpy(dtype=float)[-1]
                    ax.plot(df["time"].iloc[-1], y_end, marker="x", color=c, ms=8, mew=2)
            if dashed and i in dashed:
                _line(
                    ax,
                    df,
                    dashed[i][0],
                    max_points,
                    color=c,
                    lw=0.8,
                    ls=":",
                    alpha=alpha,
                    label=dashed[i][1] if len(runs) == 1 else f"{lab} {dashed[i][1]}",
                )
        ax.set_ylabel(ylabel)
        if robust:
            cols = [col] + ([dashed[i][0]] if dashed and i in dashed else [])
            vals = [df[c].to_numpy(dtype=float) for df in runs.values() for c in cols if c in df]
            unit = ylabel[ylabel.find("[") + 1 : ylabel.find("]")] if "[" in ylabel else ""
            _robust_ylim(ax, vals, unit)
        _outside_legend(ax)
    if drawn == 0:
        raise PlotError(
            f"no run has any of the columns {[r[0] for r in rows]} (figure {Path(path).name})"
        )
    _finish_time_axes(axes, events, t_end)
    return _save(fig, path)


# --------------------------------------------------------------------------- figures
def plot_positions(
    runs,
    path: str | Path,
    events: Any = None,
    title: str | None = None,
    *,
    max_points: int = MAX_POINTS,
) -> Path:
    """x, y, z [m] against the reference, three stacked axes (paper Fig. 1).

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run or labelled runs to overlay (``plant.x, y, z``; ``reference.*_ref``).
    path : str or pathlib.Path
        PNG file to write (parent folders are created).
    events : optional
        Event list (see :func:`orchestration.metrics.normalise_events`).
    title : str, optional
        Figure title.
    max_points : int, default 5000
        Largest number of points per line.

    Returns
    -------
    pathlib.Path
        The written file. A run that ends before the others is marked with an ``x``.
    """
    rows = [("plant.x", "x [m]"), ("plant.y", "y [m]"), ("plant.z", "z [m]")]
    refs = {0: "reference.x_ref", 1: "reference.y_ref", 2: "reference.z_ref"}
    return _stacked(
        runs, path, rows, events, title or "Positions vs reference", max_points, ref_cols=refs
    )


def plot_angles(
    runs,
    path: str | Path,
    events: Any = None,
    title: str | None = None,
    *,
    max_points: int = MAX_POINTS,
) -> Path:
    """phi, theta, psi [rad] with their references, three stacked axes.

    ``phi_ref`` and ``theta_ref`` come from each run's controller (dotted, run colour);
    ``psi_ref`` from the reference (black dashed).

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run or labelled runs (``plant.phi, theta, psi``, ``controller.phi_ref,
        theta_ref``, ``reference.psi_ref``).
    path : str or pathlib.Path
        PNG file to write.
    events : optional
        Event list.
    title : str, optional
        Figure title.
    max_points : int, default 5000
        Largest number of points per line.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    rows = [("plant.phi", "phi [rad]"), ("plant.theta", "theta [rad]"), ("plant.psi", "psi [rad]")]
    dashed = {0: ("controller.phi_ref", "phi_ref"), 1: ("controller.theta_ref", "theta_ref")}
    return _stacked(
        runs,
        path,
        rows,
        events,
        title or "Attitude",
        max_points,
        ref_cols={2: "reference.psi_ref"},
        dashed=dashed,
    )


def plot_controls(
    runs,
    path: str | Path,
    events: Any = None,
    title: str | None = None,
    *,
    max_points: int = MAX_POINTS,
) -> Path:
    """Virtual controls u1, u2, u3 [N] and u4 [N m], four stacked axes (paper Fig. 2).

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run or labelled runs (``controller.u1 .. u4``).
    path : str or pathlib.Path
        PNG file to write.
    events : optional
        Event list.
    title : str, optional
        Figure title.
    max_points : int, default 5000
        Largest number of points per line (min/max decimation keeps chattering visible).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    rows = [
        ("controller.u1", "u1 [N]"),
        ("controller.u2", "u2 [N]"),
        ("controller.u3", "u3 [N]"),
        ("controller.u4", "u4 [N m]"),
    ]
    return _stacked(
        runs,
        path,
        rows,
        events,
        title or "Control signals",
        max_points,
        height_per_row=2.0,
        robust=True,
    )


def plot_thrusts(
    runs,
    path: str | Path,
    events: Any = None,
    title: str | None = None,
    *,
    max_points: int = MAX_POINTS,
) -> Path:
    """Rotor thrusts F1..F4 [N]: applied (solid: the plant's ``F*_applied`` when it has
    them, else the injector's effective thrust) and commanded (dotted).

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run or labelled runs (``injector.F1 .. F4``, ``controller.F1_cmd .. F4_cmd``).
    path : str or pathlib.Path
        PNG file to write.
    events : optional
        Event list.
    title : str, optional
        Figure title.
    max_points : int, default 5000
        Largest number of points per line.

    Returns
    -------
    pathlib.Path
        The written file. A thin line marks 0 N (negative thrust is not physical).
    """
    runs = as_runs(runs)
    source = (
        "plant.F{}_applied"
        if any("plant.F1_applied" in df.columns for df in runs.values())
        else "injector.F{}"
    )
    rows = [(source.format(i), f"F{i} [N]") for i in range(1, 5)]
    dashed: dict[int, tuple[str, str]] | None = {
        i - 1: (f"controller.F{i}_cmd", f"F{i}_cmd") for i in range(1, 5)
    }
    if not any(c in df.columns for df in runs.values() for c, _ in rows):
        # a recording without the injector: plot the commands alone
        rows = [(f"controller.F{i}_cmd", f"F{i}_cmd [N]") for i in range(1, 5)]
        dashed = None
    return _stacked(
        runs,
        path,
        rows,
        events,
        title or "Rotor thrusts (solid: applied, dotted: commanded)",
        max_points,
        dashed=dashed,
        height_per_row=2.0,
        zero_line=True,
        robust=True,
    )


SETPOINT_HOLD = 0.5
"""Shortest time [s] a reference value must hold to count as a set-point in the 3D figure
(a shaped reference moves between set-points: its samples in motion are not set-points)."""


def _setpoints(df: pd.DataFrame) -> list[tuple[tuple[float, float, float], list[int]]]:
    """Distinct (x_ref, y_ref, z_ref) set-points in order, with their segment numbers: the
    reference values held for at least ``SETPOINT_HOLD`` seconds."""
    cols = ["reference.x_ref", "reference.y_ref", "reference.z_ref"]
    if not all(c in df.columns for c in cols) or not len(df):
        return []
    r = df[cols].to_numpy(dtype=float)
    t = df["time"].to_numpy(dtype=float)
    change = np.concatenate(([True], np.any(np.abs(np.diff(r, axis=0)) > 1e-9, axis=1)))
    starts = np.flatnonzero(change)
    ends = np.append(t[starts[1:]], t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0))
    held = starts[(ends - t[starts]) >= SETPOINT_HOLD - 1e-9]
    out: list[tuple[tuple[float, float, float], list[int]]] = []
    for k, row in enumerate(r[held], start=1):
        p = (float(row[0]), float(row[1]), float(row[2]))
        for q, segs in out:
            if np.allclose(q, p):
                segs.append(k)
                break
        else:
            out.append((p, [k]))
    return out


def plot_trajectory_3d(
    runs,
    path: str | Path,
    events: Any = None,
    title: str | None = None,
    *,
    max_points: int = MAX_POINTS,
    layout: str = "overlay",
) -> Path:
    """3D path (x, y, z) [m] with the reference set-points marked (paper Fig. 3).

    Set-points are black stars labelled with their segment numbers; each run's start is a
    circle, its end a square, and its position at each event time a small triangle.

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run or labelled runs (``plant.x, y, z``, ``reference.*_ref``).
    path : str or pathlib.Path
        PNG file to write.
    events : optional
        Event list.
    title : str, optional
        Figure title.
    max_points : int, default 5000
        Largest number of points per path (uniform stride).
    layout : {"overlay", "panels"}, default "overlay"
        One axes with all runs, or one axes per run side by side ((a), (b), ... as in
        Fig. 3).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    if layout not in ("overlay", "panels"):
        raise PlotError(f"layout must be 'overlay' or 'panels', got {layout!r}")
    runs = as_runs(runs)
    events = normalise_events(events)
    colours = _colours(list(runs))
    cols = ("plant.x", "plant.y", "plant.z")
    usable = {k: df for k, df in runs.items() if all(c in df.columns for c in cols)}
    if not usable:
        raise PlotError(f"no run has the columns {list(cols)} (figure {Path(path).name})")
    groups = [usable] if layout == "overlay" else [{k: v} for k, v in usable.items()]
    fig = Figure(figsize=(7.5 * len(groups) if len(groups) > 1 else 8.0, 7.0), layout="constrained")
    FigureCanvasAgg(fig)
    if title:
        fig.suptitle(title)
    # the runs of a comparison share one schedule: take it from the longest (a crashed run
    # ends before the last set-points)
    setpoints = _setpoints(max(runs.values(), key=len))
    for gi, group in enumerate(groups):
        # manual z-order (matplotlib's depth sort hides the markers under the stars)
        ax = fig.add_subplot(1, len(groups), gi + 1, projection="3d", computed_zorder=False)
        for p, segs in setpoints:
            ax.scatter(*p, marker="*", s=110, color="0.15", depthshade=False, zorder=2)
            ax.text(
                p[0],
                p[1],
                p[2],
                "  SP " + ",".join(map(str, segs)) + f" ({p[0]:g}, {p[1]:g}, {p[2]:g})",
                fontsize=7,
            )
        for lab, df in group.items():
            c = colours[lab]
            xyz = df[list(cols)].to_numpy(dtype=float)
            step = max(1, -(-len(xyz) // max_points))
            sub = xyz[::step]
            if len(xyz) and (len(xyz) - 1) % step:
                sub = np.vstack([sub, xyz[-1]])
            ax.plot(sub[:, 0], sub[:, 1], sub[:, 2], color=c, lw=1.0, label=lab, zorder=3)
            fin = xyz[np.all(np.isfinite(xyz), axis=1)]
            mk = dict(color=c, edgecolor="black", linewidths=0.8, depthshade=False, zorder=7)
            if len(fin):
                ax.scatter(*fin[0], marker="o", s=55, **mk)
                ax.scatter(*fin[-1], marker="s", s=70, **mk)
            t = df["time"].to_numpy(dtype=float)
            for te, _lab in events:
                k = int(np.searchsorted(t, te - 1e-9))
                if k < len(t) and np.all(np.isfinite(xyz[k])):
                    ax.scatter(*xyz[k], marker="^", s=50, **mk)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        if layout == "panels":
            ax.set_title(f"({chr(ord('a') + gi)}) {next(iter(group))}")
        handles, labels = ax.get_legend_handles_labels()
        handles += [
            Line2D([], [], marker="*", color="0.15", ls="", ms=10),
            Line2D([], [], marker="o", color="0.6", mec="black", ls=""),
            Line2D([], [], marker="s", color="0.6", mec="black", ls=""),
        ]
        labels += ["set-point", "start", "end"]
        if events:
            handles.append(Line2D([], [], marker="^", color="0.6", mec="black", ls=""))
            labels.append("at events " + ", ".join(f"{te:g}" for te, _ in events) + " s")
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.0, 1.0), fontsize=7,
                  framealpha=0.9)  # fmt: skip
    return _save(fig, path)


@dataclass(frozen=True)
class _Figure:
    """One figure of the set, under its two namings (:func:`plot_run`, :func:`figure_set`)."""

    draw: Callable[..., Path]
    run_title: str  # plot_run: title after the run's prefix; file ``<key>.png``
    paper_file: str  # figure_set: file stem
    caption: str  # figure_set: caption in reports
    paper_title: str  # figure_set: default figure title
    paper_kwargs: dict[str, Any] = field(default_factory=dict)


_FIGURES: dict[str, _Figure] = {
    "positions": _Figure(
        plot_positions,
        "positions vs reference",
        "fig1_positions",
        "Fig. 1: positions vs reference",
        "Fig. 1: x, y, z",
    ),
    "angles": _Figure(plot_angles, "attitude", "angles", "Angles", "Angles"),
    "controls": _Figure(
        plot_controls,
        "control signals u1..u4",
        "fig2_controls",
        "Fig. 2: control signals",
        "Fig. 2: u1..u4",
    ),
    "thrusts": _Figure(
        plot_thrusts,
        "rotor thrusts (solid: applied, dotted: commanded)",
        "thrusts",
        "Rotor thrusts",
        "Rotor thrusts",
    ),
    "trajectory_3d": _Figure(
        plot_trajectory_3d,
        "3D trajectory",
        "fig3_trajectory_3d",
        "Fig. 3: 3D trajectories",
        "Fig. 3: 3D trajectory",
        {"layout": "panels"},
    ),
}
RUN_FIGURES = ("positions", "angles", "controls", "thrusts", "trajectory_3d")
PAPER_FIGURES = ("positions", "controls", "trajectory_3d", "angles", "thrusts")


def figure_set(
    runs,
    out_dir: str | Path,
    events: Any = None,
    *,
    titles: Mapping[str, str] | None = None,
    max_points: int = MAX_POINTS,
) -> list[tuple[str, Path]]:
    """The paper-style figure set of a report, runs overlaid.

    Files, in this order: ``fig1_positions.png`` (Fig. 1), ``fig2_controls.png`` (Fig. 2),
    ``fig3_trajectory_3d.png`` (Fig. 3, one 3D panel per run), ``angles.png``,
    ``thrusts.png``.

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run or labelled runs.
    out_dir : str or pathlib.Path
        Folder to write into (created).
    events : optional
        Event list (see :func:`orchestration.metrics.normalise_events`).
    titles : mapping of str to str, optional
        Figure titles replacing the defaults, keyed by ``positions``, ``controls``,
        ``trajectory_3d``, ``angles``, ``thrusts``.
    max_points : int, default 5000
        Largest number of points per line.

    Returns
    -------
    list of (str, pathlib.Path)
        ``(caption, file)`` per figure, in the order above.

    Raises
    ------
    PlotError
        A figure whose columns no run recorded.
    """
    out_dir = Path(out_dir)
    titles = titles or {}
    out = []
    for key in PAPER_FIGURES:
        f = _FIGURES[key]
        path = f.draw(
            runs,
            out_dir / f"{f.paper_file}.png",
            events=events,
            title=titles.get(key, f.paper_title),
            max_points=max_points,
            **f.paper_kwargs,
        )
        out.append((f.caption, path))
    return out


def plot_run(
    runs,
    out_dir: str | Path,
    events: Any = None,
    title: str | None = None,
    *,
    max_points: int = MAX_POINTS,
) -> dict[str, Path]:
    """Write every figure of one run (or an overlay of several) into ``out_dir``.

    Files: ``positions.png``, ``angles.png``, ``controls.png``, ``thrusts.png``,
    ``trajectory_3d.png``. A figure whose columns no run recorded is skipped.

    Parameters
    ----------
    runs : pandas.DataFrame or mapping of str to pandas.DataFrame
        One run or labelled runs.
    out_dir : str or pathlib.Path
        Folder to write into (created).
    events : optional
        Event list.
    title : str, optional
        Prefix of every figure title.
    max_points : int, default 5000
        Largest number of points per line.

    Returns
    -------
    dict of str to pathlib.Path
        ``{"positions": path, ...}`` for the figures written.
    """
    out_dir = Path(out_dir)
    pre = f"{title}: " if title else ""
    written = {}
    for key in RUN_FIGURES:
        f = _FIGURES[key]
        try:
            written[key] = f.draw(
                runs, out_dir / f"{key}.png", events, pre + f.run_title, max_points=max_points
            )
        except PlotError:
            continue
    return written
