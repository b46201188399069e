"""The campaign report: ``report.html``, ``report.md`` and PNG figures in one folder.

:func:`write_report` reads a campaign table (one row per case and controller, the columns of
``cases.parquet``) and writes:

- a header with the campaign's spec (name, track, step, N, seed, controllers, sampler);
- the survival rate per controller with its Wilson 95 % interval (table and bar chart) and
  the error envelope of the survivors (table and the distribution of the maximum error);
- survival and max-error heatmaps per controller over (LOE of rotor a, fault time), over
  (LOE of rotor a, LOE of rotor b) for two-rotor cases and over (gust magnitude, gust
  direction), each drawn when both columns were sampled with at least two distinct values
  (grid-sampled values keep a cell each; continuous ones fall into at most
  ``sqrt(cases / 5)`` cells per axis, 3 to 10, between round numbers, about five cases a
  cell; one colour scale for all controllers; the max-error map shows the largest
  ``max_error`` [m] among the survivors of a cell, crashes being in the survival map);
- the worst cases per controller with the command that re-runs each;
- the cases one controller survives and another does not, per ordered pair, side by side
  (the complete lists also in ``disagreements.csv``);
- the error rows with their messages.

Only ``case_id``, ``controller``, ``outcome`` and ``survived`` are required; any other
column may be missing or all NaN, and the part of the report that needs it is left out
(a heatmap left out says why).
``"error"`` rows (the infrastructure failed to fly the case) are excluded from the survival
statistics, the heatmaps, the worst cases and the disagreements, and listed on their own.
A case listed twice for one controller (a resumed campaign) counts once, by its last row.
The HTML is self-contained apart from the PNGs beside it (relative links).
"""

from __future__ import annotations

import csv
import html
import math
import re
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, PercentFormatter

from ..plots import DPI, _colours
from .stats import error_mask, require_columns, survival_table, survived_flags

__all__ = ["REQUIRED_COLUMNS", "write_report", "disagreements", "rerun_command"]

REQUIRED_COLUMNS = ("case_id", "controller", "outcome", "survived")
WORST_PER_CONTROLLER = 10
MAX_LISTED = 50
ERROR_CHARS = 1200  # an error message longer than this is shown as its head and tail
MIN_BINS, MAX_BINS, CASES_PER_BIN = 3, 10, 5
_ROUND_STEPS = [1, 1.5, 2, 2.5, 5, 10]

# sampled case parameters: column -> (header name, unit or None for text)
PARAMS: dict[str, tuple[str, str | None]] = {
    "rotor_set": ("rotor set", None),
    "loe_a": ("LOE a", "-"),
    "loe_b": ("LOE b", "-"),
    "bias": ("bias", "N"),
    "fault_time": ("fault time", "s"),
    "gust_magnitude": ("gust", "N"),
    "gust_direction": ("gust dir.", "rad"),
    "gust_start": ("gust start", "s"),
    "gust_duration": ("gust dur.", "s"),
    "drop_mass": ("drop mass", "kg"),
    "drop_time": ("drop time", "s"),
}
_NUMERIC = tuple(c for c, (_, u) in PARAMS.items() if u) + (
    "n_faulty",
    "crash_time",
    "eos_x",
    "eos_y",
    "eos_z",
    "eos_psi",
    "rmse_x",
    "rmse_y",
    "rmse_z",
    "rmse_psi",
    "max_error",
    "recovery_max",
    "thrust_min",
    "thrust_max",
    "time_saturated",
    "wall_time",
)
_TEXT = ("rotor_set", "crash_reason", "error", "worker")
_ALIVE, _ERR, _EOS = "_report_alive", "_report_error", "_report_eos"


@dataclass(frozen=True)
class _Heat:
    """One heatmap pair: file stem, x and y columns with their axis labels, title."""

    stem: str
    x: str
    y: str
    xlabel: str
    ylabel: str
    title: str


HEATMAPS = (
    _Heat(
        "loe_fault_time",
        "loe_a",
        "fault_time",
        "LOE of rotor a [-]",
        "fault time [s]",
        "rotor-fault cases over (LOE of rotor a, fault time)",
    ),
    _Heat(
        "loe_a_loe_b",
        "loe_a",
        "loe_b",
        "LOE of rotor a [-]",
        "LOE of rotor b [-]",
        "two-rotor cases over (LOE of rotor a, LOE of rotor b)",
    ),
    _Heat(
        "gust",
        "gust_magnitude",
        "gust_direction",
        "gust magnitude [N]",
        "gust direction [rad]",
        "gust cases over (gust magnitude, gust direction)",
    ),
)
FIGURE_FILES = ("survival.png", "max_error_cdf.png") + tuple(
    f"heat_{kind}_{h.stem}.png" for h in HEATMAPS for kind in ("survival", "max_error")
)


# --------------------------------------------------------------------------- the table
def _missing(v: Any) -> bool:
    if v is None or v is pd.NA:
        return True
    try:
        return bool(isinstance(v, float) and math.isnan(v))
    except TypeError:
        return False


def _prepare(table: pd.DataFrame, what: str) -> tuple[pd.DataFrame, list[str]]:
    """A clean copy: required columns checked, optional ones added as NaN or ``""``,
    numbers coerced to float, one row per (case, controller), flags for survival and error."""
    require_columns(table, REQUIRED_COLUMNS, what)
    t = table.copy()
    t["case_id"] = [str(v) for v in t["case_id"]]
    t["controller"] = [str(v) for v in t["controller"]]
    notes = []
    before = len(t)
    t = t.drop_duplicates(["case_id", "controller"], keep="last").reset_index(drop=True)
    if len(t) < before:
        notes.append(
            f"{before - len(t)} repeated (case, controller) rows dropped; the last one counts."
        )
    for c in _NUMERIC:
        t[c] = pd.to_numeric(t[c], errors="coerce").astype(float) if c in t else math.nan
    for c in _TEXT:
        t[c] = ["" if _missing(v) else str(v) for v in t[c]] if c in t else ""
    t[_ALIVE] = survived_flags(t)
    t[_ERR] = error_mask(t)
    t[_EOS] = t[["eos_x", "eos_y", "eos_z"]].abs().max(axis=1, skipna=True)
    return t, notes


def _controllers(t: pd.DataFrame) -> list[str]:
    return [str(c) for c in pd.unique(t["controller"])]


def _sampled(t: pd.DataFrame) -> list[str]:
    """The case parameters that vary or at least were set in this campaign."""
    out = []
    for c, (_, unit) in PARAMS.items():
        col = t[c]
        if (col.astype(str).str.len() > 0).any() if unit is None else col.notna().any():
            out.append(c)
    return out


def _flown(t: pd.DataFrame) -> pd.DataFrame:
    """The rows whose flight ended (survived or lost), error rows left out."""
    return t[~t[_ERR]]


def _pairs(t: pd.DataFrame) -> dict[tuple[str, str], tuple[list[str], int]]:
    """Per ordered pair (a, b): the cases a survives and b does not, and the common cases."""
    flown = _flown(t)
    alive = flown.pivot(index="case_id", columns="controller", values=_ALIVE)
    out = {}
    for a in _controllers(t):
        for b in _controllers(t):
            if a == b:
                continue
            if a in alive and b in alive:
                both = alive[[a, b]].dropna()
                won = both.index[both[a].astype(bool) & ~both[b].astype(bool)]
                out[(a, b)] = (sorted(str(c) for c in won), len(both))
            else:
                out[(a, b)] = ([], 0)
    return out


def disagreements(table: pd.DataFrame) -> dict[tuple[str, str], list[str]]:
    """The cases where one controller survives and another does not.

    Parameters
    ----------
    table : pandas.DataFrame
        Campaign table (``case_id``, ``controller``, ``outcome``, ``survived``).

    Returns
    -------
    dict of (str, str) to list of str
        For every ordered pair ``(a, b)`` of distinct controllers, the sorted case ids that
        ``a`` survives and ``b`` does not, among the cases both flew (error rows excluded).

    Raises
    ------
    MetricsError
        A missing required column.
    """
    t, _ = _prepare(table, "disagreements")
    return {k: v[0] for k, v in _pairs(t).items()}


def rerun_command(
    case_id: str, controller: str, spec_info: Mapping[str, Any], out_dir: Path
) -> str:
    """The shell command that re-runs one case with one controller.

    ``spec_info["rerun"][case_id]`` is a command template whose ``{controller}`` is replaced
    by the (shell-quoted) controller. Without one, the command is built from
    ``spec_info["out"]`` (default ``out_dir``), ``"track"``, ``"step"`` [s] and
    ``"stop_time"`` [s]: ``uavcosim run --scenario OUT/cases/<case_id>.toml --controller ...``.
    """
    templates = spec_info.get("rerun")
    if isinstance(templates, Mapping) and str(case_id) in templates:
        return str(templates[str(case_id)]).replace("{controller}", shlex.quote(controller))
    out = Path(str(spec_info.get("out") or out_dir))
    parts = ["uavcosim", "run", "--scenario", shlex.quote(str(out / "cases" / f"{case_id}.toml"))]
    parts += ["--controller", shlex.quote(controller)]
    for key, option in (("track", "--track"), ("step", "--step"), ("stop_time", "--stop-time")):
        v = spec_info.get(key)
        if v is not None and str(v) != "":
            parts += [option, shlex.quote(str(v))]
    return " ".join(parts)


# --------------------------------------------------------------------------- formatting
def _num(v: Any, nd: int = 3) -> str:
    """A number with ``nd`` significant digits; ``–`` when missing."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return "–" if _missing(v) else str(v)
    if math.isnan(f):
        return "–"
    if math.isinf(f):
        return "inf" if f > 0 else "-inf"
    return f"{f:.{nd}g}"


def _pct(v: float) -> str:
    return "–" if math.isnan(v) else f"{100.0 * v:.2f}"


def _head(col: str) -> str:
    name, unit = PARAMS[col]
    return f"{name} [{unit}]" if unit else name


def _param_cells(row: pd.Series, cols: Sequence[str]) -> list[str]:
    return [str(row[c]) if PARAMS[c][1] is None else _num(row[c]) for c in cols]


def _shorten(text: str, limit: int = ERROR_CHARS) -> str:
    """At most ``limit`` characters: the head and the tail, where a traceback ends."""
    if len(text) <= limit:
        return text
    return text[: limit // 3] + f" […{len(text) - limit} characters…] " + text[-2 * limit // 3 :]


def _spec_value(v: Any) -> str:
    if isinstance(v, Mapping):
        return ", ".join(f"{k}={_spec_value(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple, set)):
        return ", ".join(_spec_value(x) for x in v)
    return _num(v, 6) if isinstance(v, float) else str(v)


# --------------------------------------------------------------------------- the document
@dataclass
class _Table:
    head: list[str]
    rows: list[list[str]]
    id: str = ""
    code: frozenset[int] = frozenset()  # columns shown as code (commands, messages)


@dataclass
class _Doc:
    """A report as blocks (heading, paragraph, table, figure), rendered to HTML and MD."""

    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append((f"h{level}", text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, table: _Table) -> None:
        self.blocks.append(("table", table))

    def figure(self, file: str, caption: str) -> None:
        self.blocks.append(("figure", (file, caption)))


_NUMBER = re.compile(r"^([-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?|–|-?inf)$")
_CSS = (
    "body{font-family:sans-serif;max-width:1250px;margin:2em auto;padding:0 1em;color:#222}"
    "h1{font-size:1.6em}h2{margin-top:1.8em;border-bottom:1px solid #ccc}h3{margin-top:1.2em}"
    ".wrap{overflow-x:auto;margin-bottom:1.2em}"
    "table{border-collapse:collapse;font-size:12px}"
    "td,th{border:1px solid #bbb;padding:3px 6px;text-align:left;vertical-align:top}"
    "th{background:#eee}td.n{text-align:right;white-space:nowrap}"
    "td.c{font-family:monospace;font-size:11px;overflow-wrap:anywhere;white-space:pre-wrap;"
    "min-width:26em}"
    "figure{margin:0.5em 0 1.5em}figcaption{font-size:13px;color:#444;max-width:1000px}"
    "img{max-width:100%;border:1px solid #ddd}p{max-width:1000px}"
)


def _html_table(t: _Table) -> str:
    ident = f" id='{html.escape(t.id)}'" if t.id else ""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.head)
    rows = []
    for row in t.rows:
        cells = []
        for i, c in enumerate(row):
            cls = "c" if i in t.code else ("n" if _NUMBER.match(c) else "")
            attr = f" class='{cls}'" if cls else ""
            cells.append(f"<td{attr}>{html.escape(c)}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return (
        f"<div class='wrap'><table{ident}><thead><tr>{head}</tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table></div>"
    )


def _render_html(doc: _Doc, title: str) -> str:
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>"
    ]
    for kind, x in doc.blocks:
        if kind == "table":
            parts.append(_html_table(x))
        elif kind == "figure":
            file, cap = x
            parts.append(
                f"<figure><img src='{html.escape(file)}' alt='{html.escape(cap)}'>"
                f"<figcaption>{html.escape(cap)}</figcaption></figure>"
            )
        else:
            parts.append(f"<{kind}>{html.escape(x)}</{kind}>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _md_cell(c: str, code: bool) -> str:
    c = " ".join(c.split()).replace("|", "\\|")
    return f"`{c}`" if code and c else c


def _render_md(doc: _Doc, title: str) -> str:
    lines = [f"# {title}", ""]
    for kind, x in doc.blocks:
        if kind == "table":
            lines += ["| " + " | ".join(_md_cell(c, False) for c in x.head) + " |"]
            lines += ["|" + "---|" * len(x.head)]
            for row in x.rows:
                cells = [_md_cell(c, i in x.code) for i, c in enumerate(row)]
                lines.append("| " + " | ".join(cells) + " |")
        elif kind == "figure":
            lines += [f"![{Path(x[0]).stem}]({x[0]})", "", f"*{x[1]}*"]
        else:
            lines.append("#" * int(kind[1]) + " " + x if kind[0] == "h" else x)
        lines.append("")
    return "\n".join(lines)


# --------------------------------------------------------------------------- figures
def _new_figure(width: float, height: float, title: str) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(title)
    return fig


def _plot_survival(surv: pd.DataFrame, path: Path) -> None:
    """Bar chart of the survival rate [%] per controller with Wilson error bars."""
    names = list(surv["controller"])
    colours = _colours(names)
    fig = _new_figure(
        max(5.0, 1.3 * len(names) + 2.5),
        4.2,
        "Survival per controller (error bars: Wilson 95 % interval)",
    )
    ax = fig.subplots()
    x = np.arange(len(names))
    rate = surv["rate"].to_numpy(dtype=float)
    flown = ~np.isnan(rate)
    lo, hi = surv["lo"].to_numpy(dtype=float), surv["hi"].to_numpy(dtype=float)
    ax.bar(
        x[flown],
        100 * rate[flown],
        width=0.6,
        color=[colours[n] for n, f in zip(names, flown) if f],
    )
    err = 100 * np.vstack([rate - lo, hi - rate])[:, flown]
    ax.errorbar(x[flown], 100 * rate[flown], yerr=err, fmt="none", ecolor="black", capsize=6)
    for i, r in surv.iterrows():
        label = f"{r['survived']}/{r['n']}" if r["n"] else "no flight"
        ax.text(i, 100 * float(r["hi"]) + 1.5, label, ha="center", va="bottom", fontsize=9)
    ticks = [
        f"{n}\n({e} error row{'s' if e > 1 else ''})" if e else n
        for n, e in zip(names, surv["errors"])
    ]
    ax.set_xticks(x, ticks)
    ax.set_xlim(-0.7, len(names) - 0.3)
    ax.set_ylim(0, 112)
    ax.set_ylabel("survival [%]")
    ax.grid(True, axis="y", lw=0.4, alpha=0.6)
    fig.savefig(path, dpi=DPI)


def _plot_error_cdf(t: pd.DataFrame, path: Path) -> bool:
    """Empirical distribution of ``max_error`` [m] of the surviving cases, per controller."""
    ok = t[~t[_ERR] & t[_ALIVE] & np.isfinite(t["max_error"])]
    if ok.empty:
        return False
    fig = _new_figure(7.5, 4.2, "Maximum position error of the surviving cases")
    ax = fig.subplots()
    colours = _colours(_controllers(t))
    for c in _controllers(t):
        v = np.sort(ok.loc[ok["controller"] == c, "max_error"].to_numpy(dtype=float))
        if v.size:
            frac = np.arange(1, v.size + 1) / v.size
            ax.step(v, 100 * frac, where="post", color=colours[c], label=f"{c} ({v.size})")
    pos = ok["max_error"][ok["max_error"] > 0]
    if len(pos) and pos.max() / pos.min() > 30:
        ax.set_xscale("log")
    ax.set_xlabel("max position error over the run [m]")
    ax.set_ylabel("surviving cases at or below [%]")
    ax.set_ylim(0, 102)
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(title="controller (survivors)", fontsize=8)
    fig.savefig(path, dpi=DPI)
    return True


@dataclass(frozen=True)
class _Bins:
    """Cells along one axis: edges (len k+1), cell of each value (-1: none), grid or bins."""

    edges: np.ndarray
    index: np.ndarray
    grid: bool


def _bins(values: np.ndarray, n_bins: int) -> _Bins:
    """Grid values keep one cell each; more distinct values than ``n_bins`` fall into at
    most ``n_bins`` cells of equal width between round numbers."""
    uniq = np.unique(values)
    if uniq.size <= n_bins:
        gaps = np.diff(uniq)
        pad = gaps.min() / 2 if gaps.size else 0.5
        mids = (uniq[1:] + uniq[:-1]) / 2
        edges = np.concatenate([[uniq[0] - pad], mids, [uniq[-1] + pad]])
        return _Bins(edges, np.searchsorted(uniq, values), True)
    lo, hi = float(uniq[0]), float(uniq[-1])
    edges = np.asarray(MaxNLocator(nbins=n_bins, steps=_ROUND_STEPS).tick_values(lo, hi))
    first = int(np.searchsorted(edges, lo, side="right")) - 1
    last = int(np.searchsorted(edges, hi, side="left"))
    edges = edges[max(first, 0) : last + 1]
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, edges.size - 2)
    return _Bins(edges, index, False)


def _grid(
    sub: pd.DataFrame, bx: _Bins, by: _Bins, mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flights, survivors and the largest survivor ``max_error`` [m] per cell (x, y)."""
    shape = (bx.edges.size - 1, by.edges.size - 1)
    n, k = np.zeros(shape, int), np.zeros(shape, int)
    worst = np.full(shape, np.nan)
    alive = sub[_ALIVE].to_numpy(bool)
    err = sub["max_error"].to_numpy(float)
    for i, j, a, e in zip(bx.index[mask], by.index[mask], alive[mask], err[mask]):
        n[i, j] += 1
        if a:
            k[i, j] += 1
            if np.isfinite(e) and not e <= worst[i, j]:
                worst[i, j] = e
    return n, k, worst


def _text_colour(rgba: Sequence[float]) -> str:
    return "white" if 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] < 0.5 else "black"


def _axes_ticks(ax: Any, bx: _Bins, by: _Bins, spec: _Heat) -> None:
    """Grid values at the cell centres, bin edges otherwise; limits, labels, background."""
    for b, setter, rot in ((bx, ax.set_xticks, 45), (by, ax.set_yticks, 0)):
        ticks = (b.edges[1:] + b.edges[:-1]) / 2 if b.grid else b.edges
        setter(ticks, [f"{v:.3g}" for v in ticks], rotation=rot, fontsize=8)
    ax.set_xlim(bx.edges[0], bx.edges[-1])
    ax.set_ylim(by.edges[0], by.edges[-1])
    ax.set_xlabel(spec.xlabel)
    ax.set_ylabel(spec.ylabel)
    ax.set_facecolor("0.93")


@dataclass
class _Panel:
    """One controller's heatmap: cell values (x, y; NaN: no colour), texts, title."""

    values: np.ndarray
    texts: list[list[str]]
    title: str


# heatmap layout [in]: panel size, margins for tick labels and axis labels, colour bar
_PANEL_W, _PANEL_H, _GAP_W, _GAP_H = 3.6, 3.2, 0.95, 1.35
_LEFT, _BOTTOM, _TOP, _BAR = 0.85, 0.95, 0.75, 1.2


def _panel_axes(fig: Figure, n: int) -> tuple[list[Any], Any]:
    """``n`` heatmap axes, three per row, and the colour bar's axes, placed in inches.

    A fixed layout: the constrained layout engine would cost more than the drawing."""
    ncol = min(3, n)
    nrow = -(-n // ncol)
    w = _LEFT + ncol * _PANEL_W + (ncol - 1) * _GAP_W + _BAR
    h = _BOTTOM + nrow * _PANEL_H + (nrow - 1) * _GAP_H + _TOP
    fig.set_size_inches(w, h)
    axes = []
    for k in range(n):
        row, col = divmod(k, ncol)
        x0 = _LEFT + col * (_PANEL_W + _GAP_W)
        y0 = h - _TOP - (row + 1) * _PANEL_H - row * _GAP_H
        axes.append(fig.add_axes((x0 / w, y0 / h, _PANEL_W / w, _PANEL_H / h)))
    y0 = h - _TOP - nrow * _PANEL_H - (nrow - 1) * _GAP_H
    bar = fig.add_axes(((w - _BAR + 0.25) / w, y0 / h, 0.16 / w, (h - _TOP - y0) / h))
    return axes, bar


def _draw_heat(
    panels: list[_Panel],
    bx: _Bins,
    by: _Bins,
    spec: _Heat,
    colour: tuple[str, Normalize, str, Any],
    title: str,
    path: Path,
) -> None:
    """Panels side by side (three per row) on one colour scale ``(cmap, norm, label, fmt)``."""
    cmap, norm, label, fmt = colour
    fig = Figure()
    FigureCanvasAgg(fig)
    axes, bar = _panel_axes(fig, len(panels))
    fig.suptitle(title, y=1 - 0.12 / fig.get_figheight(), va="top")
    cx, cy = (bx.edges[1:] + bx.edges[:-1]) / 2, (by.edges[1:] + by.edges[:-1]) / 2
    fs = 8.5 if cx.size * cy.size <= 36 else 7.0
    mesh = None
    for ax, panel in zip(axes, panels):
        v = np.ma.masked_invalid(panel.values)
        mesh = ax.pcolormesh(bx.edges, by.edges, v.T, cmap=cmap, norm=norm)
        for i, j in np.ndindex(panel.values.shape):
            text, val = panel.texts[i][j], panel.values[i, j]
            if text:
                c = _text_colour(mesh.cmap(norm(val))) if np.isfinite(val) else "black"
                ax.text(cx[i], cy[j], text, ha="center", va="center", fontsize=fs, color=c)
        _axes_ticks(ax, bx, by, spec)
        ax.set_title(panel.title, fontsize=10)
    if mesh is not None:
        fig.colorbar(mesh, cax=bar, label=label, format=fmt)
    fig.savefig(path, dpi=DPI)


def _error_norm(worsts: Sequence[np.ndarray]) -> Normalize | None:
    """One scale for all controllers: logarithmic when the values span over 30x."""
    v = np.concatenate([w.ravel() for w in worsts])
    v = v[np.isfinite(v)]
    if not v.size:
        return None
    lo, hi = float(v.min()), float(v.max())
    if lo > 0 and hi / lo > 30:
        return LogNorm(lo, hi)
    return Normalize(lo, hi if hi > lo else lo + max(abs(lo), 1.0) * 1e-3)


_Grid = tuple[np.ndarray, np.ndarray, np.ndarray]


def _survival_panels(names: list[str], grids: list[_Grid]) -> list[_Panel]:
    out = []
    for name, (n, k, _) in zip(names, grids):
        rate = np.where(n > 0, k / np.maximum(n, 1), np.nan)
        texts = [
            [f"{r:.0%}\n{a}/{b}" if b else "" for r, a, b in zip(*cols)] for cols in zip(rate, k, n)
        ]
        title = f"{name}: {int(k.sum())}/{int(n.sum())} survived"
        out.append(_Panel(rate, texts, title))
    return out


def _error_panels(names: list[str], grids: list[_Grid]) -> list[_Panel]:
    out = []
    for name, (n, _, worst) in zip(names, grids):
        texts = [
            [f"{w:.2g}" if np.isfinite(w) else ("none\nsurvived" if m else "") for w, m in z]
            for z in (zip(wr, nr) for wr, nr in zip(worst, n))
        ]
        out.append(_Panel(worst, texts, name))
    return out


def _heatmap_pair(
    t: pd.DataFrame, spec: _Heat, out_dir: Path
) -> tuple[list[tuple[str, str]], str | None]:
    """Draw the survival and max-error heatmaps of ``spec``; figures and a skip note."""
    sub = _flown(t)
    sub = sub[np.isfinite(sub[spec.x]) & np.isfinite(sub[spec.y])]
    xs, ys = sub[spec.x].to_numpy(float), sub[spec.y].to_numpy(float)
    for col, v in ((spec.x, xs), (spec.y, ys)):
        if np.unique(v).size < 2:
            return [], f"Not drawn: {spec.title} ({col} has fewer than 2 distinct values)."
    n_cases = sub["case_id"].nunique()
    n_bins = int(np.clip(math.isqrt(n_cases // CASES_PER_BIN), MIN_BINS, MAX_BINS))
    bx, by = _bins(xs, n_bins), _bins(ys, n_bins)
    names = _controllers(t)
    grids = [_grid(sub, bx, by, (sub["controller"] == c).to_numpy()) for c in names]
    file = f"heat_survival_{spec.stem}.png"
    colour: tuple[str, Normalize, str, Any]
    colour = ("RdYlGn", Normalize(0.0, 1.0), "survival [%]", PercentFormatter(1.0))
    title = f"Survival, {spec.title}"
    _draw_heat(_survival_panels(names, grids), bx, by, spec, colour, title, out_dir / file)
    figs = [
        (
            file,
            f"Survival per cell, {spec.title} (error rows excluded). Colour: survival [%] "
            "on one scale for all controllers; text: rate and survivors/flights; grey: no case.",
        )
    ]
    norm = _error_norm([g[2] for g in grids])
    if norm is None:
        return figs, f"No max-error heatmap for {spec.title}: no survivor has a max_error."
    file = f"heat_max_error_{spec.stem}.png"
    colour = ("viridis", norm, "largest max error of the survivors [m]", None)
    title = f"Largest max error of the survivors, {spec.title}"
    _draw_heat(_error_panels(names, grids), bx, by, spec, colour, title, out_dir / file)
    figs.append(
        (
            file,
            f"Largest max position error [m] among the cases that survived, per cell, "
            f"{spec.title}; one colour scale for all controllers. Crashed cases are in the "
            "survival map; grey: no case.",
        )
    )
    return figs, None


# --------------------------------------------------------------------------- sections
_SPEC_KEYS = (
    ("name", "name"),
    ("track", "track"),
    ("scenario", "base scenario"),
    ("step", "step [s]"),
    ("stop_time", "stop time [s]"),
    ("N", "N [cases]"),
    ("seed", "seed"),
    ("controllers", "controllers"),
    ("sampler", "sampler"),
    ("out", "campaign folder"),
)
_SPEC_HIDDEN = ("rerun",)


def _header(doc: _Doc, t: pd.DataFrame, spec_info: Mapping[str, Any], notes: list[str]) -> None:
    rows = [[label, _spec_value(spec_info[k])] for k, label in _SPEC_KEYS if k in spec_info]
    known = {k for k, _ in _SPEC_KEYS} | set(_SPEC_HIDDEN)
    rows += [[str(k), _spec_value(v)] for k, v in spec_info.items() if k not in known]
    if "controllers" not in spec_info:
        rows.append(["controllers", ", ".join(_controllers(t)) or "–"])
    rows.append(["cases in the table [cases]", str(t["case_id"].nunique())])
    rows.append(["rows in the table [rows]", str(len(t))])
    doc.h(2, "Campaign")
    doc.table(_Table(["item", "value"], rows, "spec"))
    for n in notes:
        doc.p(n)


def _survival(doc: _Doc, t: pd.DataFrame, surv: pd.DataFrame, out_dir: Path) -> None:
    doc.h(2, "Survival per controller")
    if surv.empty:
        doc.p("The table has no rows: nothing was flown.")
        return
    doc.p(
        "A case survives when its flight completes without a crash. Error rows (the case could"
        " not be flown) are counted apart and excluded from the flights. Interval: Wilson "
        "score, 95 %."
    )
    rows = [
        [
            str(r["controller"]),
            str(r["n"]),
            str(r["survived"]),
            str(r["n"] - r["survived"]),
            str(r["errors"]),
            _pct(r["rate"]),
            _pct(r["lo"]) if r["n"] else "–",
            _pct(r["hi"]) if r["n"] else "–",
        ]
        for _, r in surv.iterrows()
    ]
    head = ["controller", "flights [cases]", "survived [cases]", "lost [cases]"]
    head += ["error rows [cases]", "survival [%]", "Wilson 95 % low [%]", "Wilson 95 % high [%]"]
    doc.table(_Table(head, rows, "survival"))
    _plot_survival(surv, out_dir / "survival.png")
    doc.figure("survival.png", "Survival [%] per controller; error bars: Wilson 95 % interval.")
    _envelope(doc, t)
    if _plot_error_cdf(t, out_dir / "max_error_cdf.png"):
        doc.figure(
            "max_error_cdf.png",
            "Distribution of the max position error [m] over the run, surviving cases only.",
        )


def _stat(v: pd.Series, how: str) -> str:
    if how == "unrecovered":  # recovery_max is NaN when an event was never recovered
        return str(int(v.isna().sum()))
    v = v[np.isfinite(v)]
    if v.empty:
        return "–"
    return _num(
        {"median": v.median(), "p95": v.quantile(0.95), "max": v.max(), "min": v.min()}[how]
    )


_ENVELOPE = (
    ("max_error", "median", "max error, median [m]"),
    ("max_error", "p95", "max error, 95th pct. [m]"),
    ("max_error", "max", "max error, worst [m]"),
    (_EOS, "max", "end-of-segment error, worst [m]"),
    ("eos_psi", "max", "end-of-segment psi error, worst [rad]"),
    ("recovery_max", "max", "recovery time, worst [s]"),
    ("recovery_max", "unrecovered", "never recovered [cases]"),
    ("thrust_min", "min", "thrust, min [N]"),
    ("thrust_max", "max", "thrust, max [N]"),
    ("time_saturated", "median", "time saturated, median [s]"),
    ("wall_time", "median", "wall time, median [s]"),
)


def _envelope(doc: _Doc, t: pd.DataFrame) -> None:
    ok = t[~t[_ERR] & t[_ALIVE]]
    cols = [e for e in _ENVELOPE if np.isfinite(ok[e[0]]).any()]
    if not cols:
        return
    doc.h(3, "Error envelope of the surviving cases")
    doc.p(
        "Over the surviving cases of each controller: max error is the largest position error"
        " norm of a run, end-of-segment errors the worst over the segments (x, y, z: the "
        "largest of the three), recovery the slowest recovered event; never recovered counts "
        "the survivors with an event that was never recovered (no recovery_max)."
    )
    rows = []
    for c in _controllers(t):
        mine = ok[ok["controller"] == c]
        rows.append(
            [c, str(len(mine))]
            + [
                _stat(mine[col].abs() if col == "eos_psi" else mine[col], how)
                for col, how, _ in cols
            ]
        )
    doc.table(_Table(["controller", "survivors [cases]"] + [e[2] for e in cols], rows, "envelope"))


def _heatmaps(doc: _Doc, t: pd.DataFrame, out_dir: Path) -> None:
    doc.h(2, "Survival and max-error heatmaps")
    for spec in HEATMAPS:
        figs, note = _heatmap_pair(t, spec, out_dir)
        for file, cap in figs:
            doc.figure(file, cap)
        if note:
            doc.p(note)


def _worst(
    doc: _Doc, t: pd.DataFrame, spec_info: Mapping[str, Any], out_dir: Path, count: int
) -> None:
    doc.h(2, "Worst cases per controller")
    doc.p(
        f"Up to {count} per controller: lost cases first, earliest crash first, then the "
        "largest max position error and end-of-segment error; each with its re-run command."
    )
    params = _sampled(t)
    head = ["case", "outcome", "crash time [s]", "crash reason", "max error [m]"]
    head += ["worst end-of-segment error [m]"] + [_head(c) for c in params] + ["re-run command"]
    for i, c in enumerate(_controllers(t)):
        mine = _flown(t[t["controller"] == c])
        lost = mine[~mine[_ALIVE]].sort_values("crash_time", na_position="last")
        kept = mine[mine[_ALIVE]].sort_values(
            ["max_error", _EOS], ascending=False, na_position="last"
        )
        top = pd.concat([lost, kept]).head(count)
        doc.h(3, f"{c} ({len(lost)} lost of {len(mine)} flights)")
        if top.empty:
            doc.p("No flight of this controller ended (error rows only).")
            continue
        rows = [
            [r["case_id"], str(r["outcome"]), _num(r["crash_time"]), r["crash_reason"]]
            + [_num(r["max_error"]), _num(r[_EOS])]
            + _param_cells(r, params)
            + [rerun_command(r["case_id"], c, spec_info, out_dir)]
            for _, r in top.iterrows()
        ]
        doc.table(_Table(head, rows, f"worst-{i}", frozenset({len(head) - 1})))


def _disagreement_rows(
    t: pd.DataFrame, a: str, b: str, cases: list[str], params: list[str]
) -> list[list[str]]:
    flown = _flown(t).set_index(["case_id", "controller"])
    rows = []
    for case in cases:
        ra, rb = flown.loc[(case, a)], flown.loc[(case, b)]
        rows.append(
            [case]
            + _param_cells(ra, params)
            + [_num(ra["max_error"]), str(rb["outcome"]), _num(rb["crash_time"])]
            + [rb["crash_reason"], _num(rb["max_error"])]
        )
    return rows


def _disagreements(doc: _Doc, t: pd.DataFrame, out_dir: Path, max_listed: int) -> None:
    doc.h(2, "Cases one controller survives and another does not")
    names = _controllers(t)
    if len(names) < 2:
        doc.p("One controller only: nothing to compare.")
        return
    pairs = _pairs(t)
    rows = [[a, b, str(len(v[0])), str(v[1])] for (a, b), v in pairs.items()]
    head = ["survives", "does not survive", "such cases [cases]", "flown by both [cases]"]
    doc.table(_Table(head, rows, "pairs"))
    with (out_dir / "disagreements.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["survives", "does_not_survive", "case_id"])
        w.writerows([a, b, case] for (a, b), v in pairs.items() for case in v[0])
    doc.p("The complete lists: disagreements.csv.")
    params = _sampled(t)
    for (a, b), (cases, _) in pairs.items():
        if not cases:
            continue
        doc.h(3, f"{a} survives, {b} does not: {len(cases)} cases")
        head = ["case"] + [_head(c) for c in params] + [f"{a}: max error [m]"]
        head += [f"{b}: outcome", f"{b}: crash time [s]", f"{b}: crash reason"]
        head += [f"{b}: max error [m]"]
        ident = f"disagree-{names.index(a)}-{names.index(b)}"
        shown = _disagreement_rows(t, a, b, cases[:max_listed], params)
        doc.table(_Table(head, shown, ident))
        if len(cases) > max_listed:
            doc.p(f"… and {len(cases) - max_listed} more (in disagreements.csv).")


def _errors(doc: _Doc, t: pd.DataFrame, max_listed: int) -> None:
    err = t[t[_ERR]]
    doc.h(2, "Error rows")
    if err.empty:
        doc.p("None: every case was flown.")
        return
    doc.p(f"{len(err)} rows could not be flown; they are left out of every statistic above.")
    rows = [
        [r["case_id"], r["controller"], _shorten(r["error"]) or "(no message)", r["worker"]]
        + [_num(r["wall_time"])]
        for _, r in err.head(max_listed).iterrows()
    ]
    head = ["case", "controller", "error", "worker", "wall time [s]"]
    doc.table(_Table(head, rows, "errors", frozenset({2})))
    if len(err) > max_listed:
        doc.p(f"… and {len(err) - max_listed} more.")


def write_report(
    table: pd.DataFrame,
    out_dir: Path,
    spec_info: Mapping[str, Any],
    *,
    worst: int = WORST_PER_CONTROLLER,
    max_listed: int = MAX_LISTED,
) -> Path:
    """Write ``report.html``, ``report.md``, the PNG figures and ``disagreements.csv``.

    Parameters
    ----------
    table : pandas.DataFrame
        Campaign table, one row per (case, controller) (the columns of ``cases.parquet``);
        ``case_id``, ``controller``, ``outcome`` and ``survived`` are required.
    out_dir : pathlib.Path
        Folder to write into (created); figures of an earlier report there are replaced.
    spec_info : mapping
        The campaign for the header (``name``, ``track``, ``step`` [s], ``stop_time`` [s],
        ``N``, ``seed``, ``controllers``, ``sampler``, any other scalar) and the re-run
        commands: ``rerun`` maps a case id to a command template with ``{controller}``;
        without it ``out``, ``track``, ``step`` and ``stop_time`` build one (see
        :func:`rerun_command`).
    worst : int, default 10
        Worst cases listed per controller.
    max_listed : int, default 50
        Largest number of cases listed per controller pair and of error rows.

    Returns
    -------
    pathlib.Path
        ``out_dir / "report.html"``.

    Raises
    ------
    MetricsError
        A required column is missing.
    """
    spec_info = dict(spec_info or {})
    t, notes = _prepare(table, "campaign report")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for f in FIGURE_FILES + ("disagreements.csv",):
        (out_dir / f).unlink(missing_ok=True)
    surv = survival_table(t)
    doc = _Doc()
    _header(doc, t, spec_info, notes)
    _survival(doc, t, surv, out_dir)
    if not t.empty:
        _heatmaps(doc, t, out_dir)
        _worst(doc, t, spec_info, out_dir, worst)
        _disagreements(doc, t, out_dir, max_listed)
        _errors(doc, t, max_listed)
    title = f"Campaign report: {spec_info.get('name') or out_dir.name}"
    (out_dir / "report.md").write_text(_render_md(doc, title), encoding="utf-8")
    path = out_dir / "report.html"
    path.write_text(_render_html(doc, title), encoding="utf-8")
    return path
