"""Performance metrics of one co-simulation run (pure functions on the result DataFrame).

A result is a :class:`pandas.DataFrame` with a column ``time`` [s] on a uniform grid
``t = t0 + k h`` and columns ``instance.variable``:

* ``reference.x_ref, y_ref, z_ref`` [m], ``reference.psi_ref`` [rad] (piecewise constant,
  paper Table 3);
* ``plant.x, y, z`` [m], ``plant.psi`` [rad] (and the other states);
* ``controller.u1 .. u3`` [N], ``controller.u4`` [N m], ``controller.F1_cmd .. F4_cmd`` [N],
  optional ``controller.diag.*`` (adaptive estimates);
* ``injector.F1 .. F4`` [N] (effective rotor thrusts).

Conventions shared by every function (the exact definitions are in each docstring):

* tracking error ``e = plant - reference``; the yaw error is wrapped to ``[-pi, pi)``;
* a *segment* is a maximal run of rows with the same reference (any of ``x_ref, y_ref,
  z_ref, psi_ref`` changing starts a new one); it covers ``[t_start, t_end)``, the last one
  ``[t_start, t_last]``;
* reductions ignore NaN samples (a diverged run keeps the metrics of its finite part;
  :func:`summarize` reports the first non-finite time); an empty reduction gives NaN;
* time integrals use the zero-order-hold rule ``sum_k f(t_k) h`` over ``t_k < t_last``,
  exact for the co-simulation's piecewise-constant signals.

Every function is vectorised numpy; :func:`summarize` of 200 000 rows takes well under 1 s.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from components.plant_fmu.ports import APPLIED_THRUSTS, STATES

from .errors import MetricsError
from .util import to_jsonable

__all__ = [
    "MetricsError",
    "AXES",
    "POSITION_AXES",
    "normalise_events",
    "tracking_errors",
    "segments",
    "end_of_segment_errors",
    "tracking_metrics",
    "step_metrics",
    "recovery_times",
    "control_effort",
    "thrust_extremes",
    "diagnostic_extremes",
    "summarize",
    "to_jsonable",
]

AXES = ("x", "y", "z", "psi")
POSITION_AXES = ("x", "y", "z")
REF_COLUMNS = {a: f"reference.{a}_ref" for a in AXES}
PLANT_COLUMNS = {a: f"plant.{a}" for a in AXES}
CONTROL_COLUMNS = tuple(f"controller.u{i}" for i in range(1, 5))
THRUST_COLUMNS = tuple(f"injector.F{i}" for i in range(1, 5))
APPLIED_COLUMNS = tuple(f"plant.{n}" for n in APPLIED_THRUSTS)
ALLOCATION_CLIP_COLUMN = "controller.diag.alloc_clip"
COMMAND_COLUMNS = tuple(f"controller.F{i}_cmd" for i in range(1, 5))
DIAG_MARKER = ".diag."

_REF_ATOL = 1e-9  # a reference "changes" when it moves by more than this


# --------------------------------------------------------------------------- helpers
def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to ``[-pi, pi)``."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def _col(df: pd.DataFrame, name: str) -> np.ndarray:
    if name not in df.columns:
        raise MetricsError(
            f"result table has no column {name!r} "
            f"(columns: {', '.join(map(str, df.columns[:12]))}"
            f"{', ...' if len(df.columns) > 12 else ''})"
        )
    return df[name].to_numpy(dtype=float)


def _time(df: pd.DataFrame) -> np.ndarray:
    t = _col(df, "time")
    if t.size < 2:
        raise MetricsError(f"result table needs at least 2 rows, has {t.size}")
    return t


def _step_of(t: np.ndarray) -> float:
    """Communication step h [s] of a uniform time grid.

    The mean step ``(t_last - t0) / (n - 1)`` (free of per-row rounding) when it agrees
    with the median step to 1e-6, else the median step.
    """
    h_med = float(np.median(np.diff(t)))
    if not h_med > 0.0:
        raise MetricsError(f"time column is not increasing (median step {h_med!r} s)")
    h_mean = float((t[-1] - t[0]) / (t.size - 1))
    return h_mean if abs(h_mean - h_med) <= 1e-6 * h_med else h_med


def _tol(h: float) -> float:
    """Tolerance [s] for comparing grid times that went through float arithmetic."""
    return 1e-6 * h


def _nanmax(a: np.ndarray) -> float:
    if a.size == 0 or np.all(np.isnan(a)):
        return math.nan
    return float(np.nanmax(a))


def _nanmean(a: np.ndarray) -> float:
    if a.size == 0 or np.all(np.isnan(a)):
        return math.nan
    return float(np.nanmean(a))


def _nanmin(a: np.ndarray) -> float:
    if a.size == 0 or np.all(np.isnan(a)):
        return math.nan
    return float(np.nanmin(a))


def _seg_max(a: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """NaN-ignoring maximum of ``a`` over the index segments that begin at ``starts``.

    A segment with no non-NaN sample gives NaN.
    """
    finite = np.add.reduceat((~np.isnan(a)).astype(np.intp), starts)
    r = np.maximum.reduceat(np.where(np.isnan(a), -np.inf, a), starts)
    r[finite == 0] = np.nan
    return r


def _seg_sum(a: np.ndarray, starts: np.ndarray) -> np.ndarray:
    return np.add.reduceat(np.where(np.isnan(a), 0.0, a), starts)


def _seg_mean(a: np.ndarray, starts: np.ndarray) -> np.ndarray:
    finite = ~np.isnan(a)
    n = np.add.reduceat(finite.astype(float), starts)
    s = np.add.reduceat(np.where(finite, a, 0.0), starts)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.where(n > 0, n, 1.0), np.nan)


def _references(df: pd.DataFrame) -> np.ndarray:
    """Reference array, shape (n, 4), columns in ``AXES`` order."""
    return np.column_stack([_col(df, REF_COLUMNS[a]) for a in AXES])


def _segment_starts(df: pd.DataFrame) -> np.ndarray:
    """Row indices where a segment starts (0 first), ascending."""
    ref = _references(df)
    d = np.abs(np.diff(ref, axis=0))
    changed = np.any(d > _REF_ATOL, axis=1)
    return np.concatenate(([0], np.flatnonzero(changed) + 1)).astype(np.intp)


def tracking_errors(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """Tracking errors ``e = plant - reference`` of x, y, z [m] and psi [rad].

    Parameters
    ----------
    df : pandas.DataFrame
        Result table with ``reference.*_ref`` and ``plant.{x,y,z,psi}`` columns.

    Returns
    -------
    dict of str to numpy.ndarray
        ``{"x", "y", "z", "psi"}``, each of shape (n,); the yaw error is wrapped to
        ``[-pi, pi)``.
    """
    e = {a: _col(df, PLANT_COLUMNS[a]) - _col(df, REF_COLUMNS[a]) for a in AXES}
    e["psi"] = _wrap(e["psi"])
    return e


class _Normalised(list):
    """The list :func:`normalise_events` returns; given back to it, it is returned as is."""


def normalise_events(events: Any) -> list[tuple[float, str]]:
    """Bring an event list to ``[(time [s], label), ...]``, sorted, one entry per time.

    Parameters
    ----------
    events : None, sequence or mapping
        Accepted items: a number ``t``; a pair ``(t, label)``; a mapping with ``"time"`` or
        ``"t"`` and optionally ``"label"`` / ``"name"`` / ``"description"``; an object with
        a ``time`` (or ``t``) attribute and optionally ``label``. A mapping
        ``{label: t}`` is accepted too. Several entries at the same time (within 1e-9 s)
        are merged, their labels joined with ``" + "``.

    Returns
    -------
    list of (float, str)
        Event times [s] ascending with their labels (``"t=25 s"`` when none was given).
    """
    if events is None:
        return []
    if type(events) is _Normalised:  # already normalised (summarize passes its list on)
        return _Normalised(events)
    if isinstance(events, Mapping):
        items: Iterable[Any] = [(t, lab) for lab, t in events.items()]
    else:
        items = events
    out: list[tuple[float, str]] = []
    for ev in items:
        label = None
        t: Any
        if type(ev) is tuple and len(ev) == 2:  # (t, label), the common case, first
            t, label = ev
        elif isinstance(ev, numbers.Real):
            t = ev
        elif isinstance(ev, Mapping):
            t = ev.get("time", ev.get("t"))
            label = ev.get("label", ev.get("name", ev.get("description")))
        elif isinstance(ev, (tuple, list)) and len(ev) >= 1:
            t = ev[0]
            label = ev[1] if len(ev) > 1 else None
        elif hasattr(ev, "time") or hasattr(ev, "t"):
            t = getattr(ev, "time", getattr(ev, "t", None))
            label = getattr(ev, "label", getattr(ev, "name", None))
        else:
            raise MetricsError(f"cannot read an event time from {ev!r}")
        try:
            tf = float(t)
        except (TypeError, ValueError):
            raise MetricsError(f"event {ev!r} has no numeric time") from None
        if not math.isfinite(tf):
            raise MetricsError(f"event {ev!r} has a non-finite time")
        out.append((tf, str(label) if label is not None else f"t={tf:g} s"))
    out.sort(key=lambda e: e[0])
    return _merge_close(out)


def _merge_close(out: list[tuple[float, str]]) -> list[tuple[float, str]]:
    """Merge the sorted ``(t, label)`` within 1e-9 s of a group's first time (labels once,
    in order, joined with `` + ``)."""
    groups: list[tuple[float, list[str]]] = []  # time, its distinct labels in order
    parts: set[str] = set()  # the " + " parts of the last group's labels
    for t, lab in out:
        if groups and abs(t - groups[-1][0]) <= 1e-9:
            labels = groups[-1][1]
            if not parts:
                parts.update(labels[0].split(" + "))
            if lab not in parts:
                labels.append(lab)
                parts.update(lab.split(" + "))
        else:
            groups.append((t, [lab]))
            parts.clear()
    return _Normalised((t, " + ".join(labels)) for t, labels in groups)


# --------------------------------------------------------------------------- segments
def segments(df: pd.DataFrame) -> list[tuple[float, float]]:
    """Reference segments (paper Table 3) detected from the data.

    A new segment starts at every row whose reference (any of ``x_ref, y_ref, z_ref,
    psi_ref``) differs from the previous row's by more than 1e-9.

    Parameters
    ----------
    df : pandas.DataFrame
        Result table with ``time`` [s] and ``reference.*_ref``.

    Returns
    -------
    list of (float, float)
        ``(t_start, t_end)`` [s] per segment: ``t_start`` is the time of the first row with
        the new reference, ``t_end`` the next segment's ``t_start`` (the segment covers
        ``[t_start, t_end)``), and for the last segment the last time (covered inclusive).
        For the paper's scenario over 0-70 s: (0, 10), (10, 20), ..., (50, 70).
    """
    t = _time(df)
    starts = _segment_starts(df)
    ends = np.append(t[starts[1:]], t[-1])
    return [(float(a), float(b)) for a, b in zip(t[starts], ends)]


def _segment_index_ranges(df: pd.DataFrame) -> list[tuple[int, int]]:
    """Row index ranges ``[i0, i1)`` of the segments (the last one ends at ``n``)."""
    starts = _segment_starts(df)
    ends = np.append(starts[1:], len(df))
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def end_of_segment_errors(
    df: pd.DataFrame, window: float = 1.0, last_segment_cut: bool = False
) -> list[dict[str, Any]]:
    """Largest tracking error at the end of each reference segment.

    Definition: for a segment ``[t_start, t_end)`` the rows with
    ``t_end - window <= t < t_end`` (the last segment: ``t_last - window <= t <= t_last``;
    a segment shorter than ``window`` is used whole) give ``max |e_a|`` for each axis
    ``a`` in x, y, z [m] and psi [rad] (wrapped), and ``pos = max(|e_x|, |e_y|, |e_z|)``.

    Parameters
    ----------
    df : pandas.DataFrame
        Result table (``time``, ``reference.*_ref``, ``plant.{x,y,z,psi}``).
    window : float, default 1.0
        Length [s] of the evaluation window at the end of each segment.
    last_segment_cut : bool, default False
        The data end before the last segment does (a later set-point is scheduled): that
        segment never reached its end and is marked ``partial``.

    Returns
    -------
    list of dict
        Per segment: ``t_start``, ``t_end``, ``window_start`` [s], and ``x``, ``y``, ``z``,
        ``pos`` [m], ``psi`` [rad]; ``mean`` holds the same keys for the mean of ``|e_a|``
        over the window (``pos`` = the largest of the three position means), the figure
        that sensor noise does not inflate; ``partial`` is True for a segment shorter
        than ``window`` or cut by the end of the data (``last_segment_cut``), which the
        headline leaves out.
    """
    if not window > 0:
        raise MetricsError(f"end-of-segment window must be positive, got {window!r} s")
    t = _time(df)
    tol = _tol(_step_of(t))
    e = tracking_errors(df)
    absx = {a: np.abs(e[a]) for a in AXES}
    rows: list[dict[str, Any]] = []
    for (i0, i1), (ts, te) in zip(_segment_index_ranges(df), segments(df)):
        seg_t = t[i0:i1]
        w0 = max(te - window, ts)
        j0 = i0 + int(np.searchsorted(seg_t, w0 - tol, side="left"))
        row: dict[str, Any] = {
            "t_start": ts,
            "t_end": te,
            "window_start": float(t[j0]),
            "partial": bool(te - ts < window - tol),
        }
        for a in AXES:
            row[a] = _nanmax(absx[a][j0:i1])
        row["pos"] = _nanmax(np.array([row["x"], row["y"], row["z"]]))
        mean = {a: _nanmean(absx[a][j0:i1]) for a in AXES}
        mean["pos"] = _nanmax(np.array([mean["x"], mean["y"], mean["z"]]))
        row["mean"] = mean
        rows.append(row)
    if last_segment_cut and rows:
        rows[-1]["partial"] = True
    return rows


# --------------------------------------------------------------------------- tracking
def tracking_metrics(df: pd.DataFrame) -> dict[str, Any]:
    """RMSE and largest absolute error of x, y, z [m] and psi [rad], overall and per segment.

    Definition: ``rmse_a = sqrt(mean_k e_a(t_k)^2)`` and ``max_abs_a = max_k |e_a(t_k)|``
    over all rows (overall) or over the rows of one segment ``[t_start, t_end)``; on the
    uniform grid the sample mean is the time mean. Yaw error wrapped to ``[-pi, pi)``.

    Parameters
    ----------
    df : pandas.DataFrame
        Result table (``time``, ``reference.*_ref``, ``plant.{x,y,z,psi}``).

    Returns
    -------
    dict
        ``{"overall": {axis: {"rmse", "max_abs"}}, "segments": [{"t_start", "t_end",
        axis: {"rmse", "max_abs"}}, ...]}`` with axis in x, y, z, psi.
    """
    e = tracking_errors(df)
    starts = _segment_starts(df)
    seg_list = segments(df)
    overall: dict[str, dict[str, float]] = {}
    per_seg: list[dict[str, Any]] = [{"t_start": ts, "t_end": te} for ts, te in seg_list]
    for a in AXES:
        sq = e[a] ** 2
        ab = np.abs(e[a])
        overall[a] = {"rmse": math.sqrt(_seg_mean(sq, np.array([0]))[0]), "max_abs": _nanmax(ab)}
        rm = np.sqrt(_seg_mean(sq, starts))
        mx = _seg_max(ab, starts)
        for k, seg in enumerate(per_seg):
            seg[a] = {"rmse": float(rm[k]), "max_abs": float(mx[k])}
    return {"overall": overall, "segments": per_seg}


# --------------------------------------------------------------------------- steps
def _window_end_indices(t: np.ndarray, t0: np.ndarray, stops: np.ndarray, tol: float) -> np.ndarray:
    """Exclusive row index of the first stop time strictly after each ``t0 + tol`` (else
    ``n``); ``stops`` sorted ascending."""
    j = np.searchsorted(stops, t0 + tol, side="right")
    if not len(stops):
        return np.full(len(t0), len(t), dtype=np.intp)
    later = stops[np.minimum(j, len(stops) - 1)]
    return np.where(j < len(stops), np.searchsorted(t, later - tol, side="left"), len(t))


def _window_end_index(t: np.ndarray, t0: float, stops: np.ndarray, tol: float) -> int:
    """Exclusive row index of the first stop time strictly after ``t0`` (else ``n``);
    ``stops`` sorted ascending."""
    return int(_window_end_indices(t, np.array([t0], dtype=float), stops, tol)[0])


def _window_first(a: np.ndarray, i0: np.ndarray, i1: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The first index ``j`` in each window ``[i0[k], i1[k])`` with ``a[j] == v[k]`` (-1:
    none), as :func:`numpy.nanargmax` finds the peak a window's ``v`` is the maximum of."""
    lengths = i1 - i0
    total = int(lengths.sum())
    if total > 4 * (len(a) + len(i0)):  # windows overlapping a lot: one at a time
        return np.array(
            [i + int(np.argmax(a[i:k] == x)) if np.any(a[i:k] == x) else -1
             for i, k, x in zip(i0.tolist(), i1.tolist(), v.tolist())],
            dtype=np.intp,
        )  # fmt: skip
    starts = np.cumsum(lengths) - lengths  # each window's offset in the concatenation
    rows = np.arange(total) - np.repeat(starts - i0, lengths)
    hits = np.flatnonzero(a[rows] == np.repeat(v, lengths))  # NaN equals nothing
    if not len(hits):
        return np.full(len(i0), -1, dtype=np.intp)
    first = hits[np.minimum(np.searchsorted(hits, starts), len(hits) - 1)]
    found = (first >= starts) & (first < starts + lengths)
    return np.where(found, rows[first], -1)


def _window_max(a: np.ndarray, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
    """The largest non-NaN value of each window ``a[i0[k]:i1[k]]`` (NaN if none).

    The windows are non-empty with ``i0`` and ``i1`` ascending, so the one ``reduceat``
    pass over ``[i0_0, i1_0, i0_1, i1_1, ...]`` touches each row a bounded number of times.
    """
    if not len(i0):
        return np.empty(0)
    idx = np.empty(2 * len(i0), dtype=np.intp)
    idx[0::2], idx[1::2] = i0, i1
    return np.fmax.reduceat(np.append(a, np.nan), idx)[0::2]


def _settling(dev: np.ndarray, t: np.ndarray, t0: float, band: float) -> float | None:
    """Time after ``t0`` from which ``|dev| <= band`` holds to the end of the window.

    ``None`` when the last sample is outside the band (not settled within the window);
    ``0.0`` when no sample is outside. NaN samples count as outside.
    """
    outside = ~(np.abs(dev) <= band)
    if not outside.any():
        return 0.0
    k = int(np.flatnonzero(outside)[-1])
    if k == dev.size - 1:
        return None
    return float(t[k + 1] - t0)


def step_metrics(
    df: pd.DataFrame, events: Any = None, band_rel: float = 0.02, band_abs: float = 0.1
) -> list[dict[str, Any]]:
    """Overshoot and settling time of each reference step, per axis that steps.

    Definitions, for a step of axis ``a`` at ``t_s`` (a segment start) from ``r_old`` to
    ``r_new``:

    * step size ``D = r_new - r_old`` (yaw: wrapped). At the first segment ``r_old`` is the
      plant's initial value ``y(t0)`` (the take-off step from rest); an axis steps when
      ``|D| > 1e-9``;
    * evaluation window ``W = [t_s, t_w)``: ``t_w`` is the next segment start or the next
      event strictly after ``t_s``, whichever comes first (the last window ends at
      ``t_last`` inclusive), so that a fault inside a segment is not read as a slow step;
    * deviation ``d(t) = y(t) - r_new`` (yaw wrapped);
    * overshoot [%] ``= 100 * max(0, max_W sign(D) d(t)) / |D|``, i.e. how far the output
      passes the new reference, relative to the step size;
    * settling time [s] into a band ``b``: ``T = t_{k+1} - t_s`` where ``t_k`` is the last
      sample in ``W`` with ``|d| > b``; ``0`` when no sample of ``W`` is outside; ``None``
      when the last sample of ``W`` is outside (not settled within ``W``). Two bands are
      reported: relative ``b = band_rel * |D|`` (2 % by default) and absolute
      ``b = band_abs`` (0.1 m or 0.1 rad by default).

    Parameters
    ----------
    df : pandas.DataFrame
        Result table (``time``, ``reference.*_ref``, ``plant.{x,y,z,psi}``).
    events : optional
        Event list (see :func:`normalise_events`); each event time closes a step window.
    band_rel : float, default 0.02
        Relative settling band, fraction of ``|D|``.
    band_abs : float, default 0.1
        Absolute settling band [m for x, y, z; rad for psi].

    Returns
    -------
    list of dict
        Per step and axis: ``t_step``, ``axis``, ``from``, ``to``, ``size``,
        ``window_end`` [s], ``overshoot_pct``, ``peak_time`` [s after ``t_step``, time of
        the largest ``sign(D) d``; None without overshoot], ``settling_time_rel``,
        ``settling_time_abs`` [s after ``t_step`` or None], ``band_rel``, ``band_abs``.
    """
    t = _time(df)
    tol = _tol(_step_of(t))
    ref = _references(df)
    y = np.column_stack([_col(df, PLANT_COLUMNS[a]) for a in AXES])
    ranges = _segment_index_ranges(df)
    stops = np.sort([t[i0] for i0, _ in ranges[1:]] + [te for te, _ in normalise_events(events)])
    out = []
    for k, (i0, _i1) in enumerate(ranges):
        old = y[0] if k == 0 else ref[i0 - 1]
        new = ref[i0]
        size = new - old
        size[3] = _wrap(size[3])
        j1 = _window_end_index(t, t[i0], stops, tol)
        j1 = max(j1, i0 + 1)
        tw = t[i0:j1]
        for ai, a in enumerate(AXES):
            D = float(size[ai])
            if not abs(D) > _REF_ATOL:
                continue
            dev = y[i0:j1, ai] - new[ai]
            if a == "psi":
                dev = _wrap(dev)
            signed = np.sign(D) * dev
            peak = _nanmax(signed)
            kp = int(np.nanargmax(signed)) if np.isfinite(peak) and peak > 0 else None
            out.append(
                {
                    "t_step": float(t[i0]),
                    "axis": a,
                    "from": float(old[ai]),
                    "to": float(new[ai]),
                    "size": D,
                    "window_end": float(t[j1]) if j1 < len(t) else float(t[-1]),
                    "overshoot_pct": 100.0 * max(0.0, peak) / abs(D)
                    if np.isfinite(peak)
                    else math.nan,
                    "peak_time": float(tw[kp] - t[i0]) if kp is not None else None,
                    "settling_time_rel": _settling(dev, tw, t[i0], band_rel * abs(D)),
                    "settling_time_abs": _settling(dev, tw, t[i0], band_abs),
                    "band_rel": band_rel,
                    "band_abs": band_abs,
                }
            )
    return out


# --------------------------------------------------------------------------- events
def recovery_times(
    df: pd.DataFrame,
    events: Any,
    band: float = 0.1,
    segment_starts: Sequence[float] | None = None,
) -> list[dict[str, Any]]:
    """Peak error after each event and the time to get back into a position band.

    Definitions, for an event at ``t_e``:

    * window ``W = [t_e, t_w)``: ``t_w`` is the next event or the next segment start
      strictly after ``t_e``, whichever comes first; if neither, ``W`` ends at ``t_last``
      inclusive. A segment start at ``t_e`` itself does not close ``W`` (events at 40 s
      and 50 s coincide with reference steps in the paper, and their windows include the
      step transient);
    * ``e_inf(t) = max(|e_x|, |e_y|, |e_z|)`` [m] (NaN counts as outside the band);
    * peaks over ``W``: ``max |e_a|`` per axis (x, y, z [m], psi [rad]), ``max e_inf`` and
      ``max ||e||_2`` (Euclidean position error) [m], and the time of the ``e_inf`` peak;
    * recovery time [s] ``= t_{k+1} - t_e`` where ``t_k`` is the last sample of ``W`` with
      ``e_inf > band``: the error is back inside ``+/- band`` on every axis from then until
      ``t_w``; ``0.0`` if ``e_inf <= band`` over all of ``W`` (it never left); ``None`` if
      the last sample of ``W`` is outside (not recovered before the next event or
      segment change, or the data end). An event after the last row gives ``None``
      everywhere.

    Parameters
    ----------
    df : pandas.DataFrame
        Result table (``time``, ``reference.*_ref``, ``plant.{x,y,z,psi}``).
    events : sequence
        Event list (see :func:`normalise_events`), e.g. ``[(25, "rotors 1, 3 LOE"),
        (40, "payload drop"), (50, "rotors 2, 4 LOE")]`` or ``[25, 40, 50]``.
    band : float, default 0.1
        Half-width [m] of the position band.
    segment_starts : sequence of float, optional
        Segment starts [s] after the first; default: detected from the reference columns.
        Shaped references move between set-points, so their runs pass the set-points'
        times here and the errors are taken against the shaped reference.

    Returns
    -------
    list of dict
        Per event: ``time``, ``label``, ``window_end`` [s], ``peak_abs`` (dict per axis),
        ``peak_inf``, ``peak_norm`` [m], ``peak_time`` [s, absolute], ``left_band`` (bool),
        ``recovery_time`` [s or None], ``recovered`` (bool), ``band`` [m], and
        ``window_at_data_end`` (bool: the window was closed by the end of the data, not by
        a next event or segment start). Plain JSON values: a NaN peak is ``None``.
    """
    if not band > 0:
        raise MetricsError(f"recovery band must be positive, got {band!r} m")
    ev = normalise_events(events)
    t = _time(df)
    tol = _tol(_step_of(t))
    e = tracking_errors(df)
    epos = np.column_stack([e[a] for a in POSITION_AXES])
    einf = np.max(np.abs(epos), axis=1)  # NaN propagates: counts as outside
    enorm = np.sqrt(np.sum(epos**2, axis=1))
    if segment_starts is None:
        segment_starts = [float(t[i0]) for i0, _ in _segment_index_ranges(df)[1:]]
    times = np.array([te for te, _ in ev], dtype=float)
    stops = np.sort(np.array([float(x) for x in segment_starts] + list(times), dtype=float))
    # every window at once: [i0, i1) per event, then one vectorised pass per quantity
    first = np.searchsorted(t, times - tol, side="left")
    has = first < len(t)
    i0s = first[has]
    i1s = np.maximum(_window_end_indices(t, times[has], stops, tol), i0s + 1)
    peak_abs = {a: _finite_or_none(_window_max(np.abs(e[a]), i0s, i1s)) for a in AXES}
    peak_inf = _window_max(einf, i0s, i1s)
    peak_norm = _finite_or_none(_window_max(enorm, i0s, i1s))
    peak_at = _window_first(einf, i0s, i1s, peak_inf).tolist()  # where e_inf peaks first
    outside = ~(einf <= band)  # NaN counts as outside
    last_out = np.maximum.accumulate(np.where(outside, np.arange(len(t)), -1))
    k_out = last_out[i1s - 1] if len(i1s) else i1s  # the last row outside the band
    # per window, as columns: where it ends, where e_inf peaks, when the error is back
    n = len(t)
    ends = t[np.minimum(i1s, n - 1)].tolist()
    at_end = (i1s >= n).tolist()
    finite_peak = np.isfinite(peak_inf)
    peak_inf_l = _finite_or_none(peak_inf)
    peak_time = [float(x) if ok else None for x, ok in zip(t[peak_at].tolist(), finite_peak)]
    left = (k_out >= i0s).tolist()
    # back in the band from the row after the last one outside it (see _settling)
    back = (t[np.minimum(k_out + 1, n - 1)] - times[has]).tolist()
    rec_l = [
        0.0 if not lft else (None if k == i1 - 1 else b)
        for lft, k, i1, b in zip(left, k_out.tolist(), i1s.tolist(), back)
    ]
    out: list[dict[str, Any]] = []
    j = 0
    for (te, label), inside in zip(ev, has.tolist()):
        if not inside:
            out.append(
                {
                    "time": te,
                    "label": label,
                    "band": band,
                    "window_end": None,
                    "peak_abs": {a: None for a in AXES},
                    "peak_inf": None,
                    "peak_norm": None,
                    "peak_time": None,
                    "left_band": None,
                    "recovery_time": None,
                    "recovered": False,
                    "window_at_data_end": True,
                }
            )
            continue
        out.append(
            {
                "time": te,
                "label": label,
                "band": band,
                "window_end": ends[j],
                "window_at_data_end": at_end[j],
                "peak_abs": {a: peak_abs[a][j] for a in AXES},
                "peak_inf": peak_inf_l[j],
                "peak_norm": peak_norm[j],
                "peak_time": peak_time[j],
                "left_band": left[j],
                "recovery_time": rec_l[j],
                "recovered": rec_l[j] is not None,
            }
        )
        j += 1
    return out


def _finite_or_none(values: np.ndarray) -> list[float | None]:
    """``values`` as a list of floats, ``None`` for NaN and infinities (JSON-safe)."""
    return [v if v - v == 0.0 else None for v in values.tolist()]


# --------------------------------------------------------------------------- effort
def control_effort(
    df: pd.DataFrame, h: float | None = None, columns: Sequence[str] = CONTROL_COLUMNS
) -> dict[str, Any]:
    """Control effort, peak and chattering of the virtual controls, overall and per segment.

    Definitions, for each signal ``u`` (``controller.u1 .. u3`` [N], ``u4`` [N m]) on the
    rows ``t_0 .. t_N``:

    * ``integral_u2 = h * sum_{k: t_k < t_last} u_k^2`` [N^2 s or N^2 m^2 s]: the
      zero-order-hold integral of ``u^2 dt`` (exact for piecewise-constant ``u``);
    * ``peak_abs = max_k |u_k|``;
    * ``total_variation = sum_{k>=1} |u_k - u_{k-1}|`` (chattering); ``tv_rate`` = it
      divided by the duration [unit/s].

    Per segment, the integral sums the rows of ``[t_start, t_end)``, and the increment
    ``|u_k - u_{k-1}|`` is counted in the segment of row ``k`` (so the jump answering a
    reference step belongs to the new segment); segment values add up to the overall ones.

    Parameters
    ----------
    df : pandas.DataFrame
        Result table with ``time`` and the columns in ``columns``.
    h : float, optional
        Communication step [s]; default: the median time step of ``df``.
    columns : sequence of str, default ``controller.u1 .. u4``
        Signals to evaluate (keys of the result use the part after the last ``.``).

    Returns
    -------
    dict
        ``{"overall": {name: {"integral_u2", "peak_abs", "total_variation", "tv_rate"}},
        "segments": [{"t_start", "t_end", name: {...}}, ...], "h": h}``.
    """
    t = _time(df)
    if h is None:
        h = _step_of(t)
    h = float(h)
    if not h > 0:
        raise MetricsError(f"step h must be positive, got {h!r} s")
    try:
        starts = _segment_starts(df)
        seg_list = segments(df)
    except MetricsError:  # no reference columns: overall only
        starts, seg_list = np.array([0]), [(float(t[0]), float(t[-1]))]
    durations = [te - ts for ts, te in seg_list]
    duration = float(t[-1] - t[0])
    per_seg: list[dict[str, Any]] = [{"t_start": ts, "t_end": te} for ts, te in seg_list]
    overall: dict[str, dict[str, float]] = {}
    for c in columns:
        name = c.rsplit(".", 1)[-1]
        u = _col(df, c)
        w = u * u
        w[-1] = 0.0  # the last row's hold interval is beyond the data
        d = np.empty_like(u)
        d[0] = 0.0
        d[1:] = np.abs(np.diff(u))
        integ = _seg_sum(w, starts) * h
        peak = _seg_max(np.abs(u), starts)
        tv = _seg_sum(d, starts)
        overall[name] = {
            "integral_u2": float(integ.sum()),
            "peak_abs": _nanmax(np.abs(u)),
            "total_variation": float(tv.sum()),
            "tv_rate": float(tv.sum() / duration) if duration > 0 else math.nan,
        }
        for k, seg in enumerate(per_seg):
            dur = durations[k]
            seg[name] = {
                "integral_u2": float(integ[k]),
                "peak_abs": float(peak[k]),
                "total_variation": float(tv[k]),
                "tv_rate": float(tv[k] / dur) if dur > 0 else math.nan,
            }
    return {"overall": overall, "segments": per_seg, "h": h}


def thrust_extremes(
    df: pd.DataFrame, h: float | None = None, f_max: float | None = None
) -> dict[str, Any]:
    """Smallest and largest rotor thrust: applied (plant), effective (injector) and
    commanded (controller).

    Definitions, per column ``plant.F1_applied .. F4_applied`` (the thrust acting on the
    body), ``injector.F1 .. F4`` (the plant's input after the faults) and
    ``controller.F1_cmd .. F4_cmd`` [N] that is present: ``min``, ``max``, the first times
    they occur ``t_min``, ``t_max`` [s], and ``time_negative = h * #{k: t_k < t_last,
    F_k < 0}`` [s] (time spent with negative thrust, which a real rotor cannot produce).
    The group entries ``min`` and ``max`` are taken over the four rotors. With a limit
    ``f_max`` [N], ``time_saturated = h * #{k: t_k < t_last, some injector F_i,k < 0 or
    > f_max}`` [s]: the time the plant clipped at least one rotor's input; with the
    controller diagnostic ``diag.alloc_clip``, ``time_allocation_clipped`` [s] is the time
    its saturation-aware allocation cut a demand (``alloc_clip != 0``).

    Parameters
    ----------
    df : pandas.DataFrame
        Result table with ``time`` and some of the thrust columns.
    h : float, optional
        Communication step [s]; default: the median time step of ``df``.

    Returns
    -------
    dict
        ``{"applied": {...}, "effective": {"min", "max", "F1": {...}, ...}, "commanded":
        {"min", "max", "F1_cmd": {...}, ...}, "time_saturated"}``; a group without any
        column is ``None`` (``applied`` is absent), and ``time_saturated`` is there only
        with ``f_max``.
    """
    t = _time(df)
    h = _step_of(t) if h is None else float(h)
    out: dict[str, Any] = {}
    groups = (
        ("applied", APPLIED_COLUMNS),
        ("effective", THRUST_COLUMNS),
        ("commanded", COMMAND_COLUMNS),
    )
    for group, cols in groups:
        present = [c for c in cols if c in df.columns]
        if not present:
            if group != "applied":  # a plant without applied-thrust outputs: no entry
                out[group] = None
            continue
        g: dict[str, Any] = {}
        for c in present:
            f = _col(df, c)
            lo, hi = _nanmin(f), _nanmax(f)
            neg = f[:-1] < 0.0
            g[c.rsplit(".", 1)[-1]] = {
                "min": lo,
                "max": hi,
                "t_min": float(t[int(np.nanargmin(f))]) if np.isfinite(lo) else math.nan,
                "t_max": float(t[int(np.nanargmax(f))]) if np.isfinite(hi) else math.nan,
                "time_negative": float(np.count_nonzero(neg) * h),
            }
        rotors = list(g.values())
        g["min"] = _nanmin(np.array([v["min"] for v in rotors]))
        g["max"] = _nanmax(np.array([v["max"] for v in rotors]))
        out[group] = g
    if ALLOCATION_CLIP_COLUMN in df.columns:  # the controller's allocation clipped a demand
        clip = _col(df, ALLOCATION_CLIP_COLUMN)[:-1]
        out["time_allocation_clipped"] = float(np.count_nonzero(clip) * h)
    present = [c for c in THRUST_COLUMNS if c in df.columns]
    if f_max is not None and present:
        f = np.column_stack([_col(df, c) for c in present])[:-1]
        clipped = ((f < 0.0) | (f > f_max)).any(axis=1)
        out["time_saturated"] = float(np.count_nonzero(clipped) * h)
    return out


def diagnostic_extremes(df: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Initial, final and extreme values of the controller diagnostics (adaptive states).

    Parameters
    ----------
    df : pandas.DataFrame
        Result table; every column containing ``.diag.`` (e.g. ``controller.diag.eta1_x``)
        is evaluated.

    Returns
    -------
    dict
        ``{column: {"initial", "final", "min", "max", "max_abs"}}`` in the column's unit;
        ``final`` is the last finite value.
    """
    out = {}
    for c in df.columns:
        if DIAG_MARKER not in str(c):
            continue
        v = df[c].to_numpy(dtype=float)
        fin = v[np.isfinite(v)]
        out[str(c)] = {
            "initial": float(v[0]) if v.size else math.nan,
            "final": float(fin[-1]) if fin.size else math.nan,
            "min": _nanmin(v),
            "max": _nanmax(v),
            "max_abs": _nanmax(np.abs(v)),
        }
    return out


# --------------------------------------------------------------------------- summary
def _data_block(df: pd.DataFrame, t: np.ndarray, h: float) -> dict[str, Any]:
    cols = [f"plant.{s}" for s in STATES if f"plant.{s}" in df.columns]
    bad = ~np.isfinite(df[cols].to_numpy(dtype=float)).all(axis=1) if cols else np.zeros(0, bool)
    k = np.flatnonzero(bad)
    return {
        "t_start": float(t[0]),
        "t_end": float(t[-1]),
        "h": h,
        "rows": int(t.size),
        "first_nonfinite_time": float(t[k[0]]) if k.size else None,
    }


def summarize(
    df: pd.DataFrame,
    events: Any = None,
    *,
    h: float | None = None,
    band: float = 0.1,
    window: float = 1.0,
    band_rel: float = 0.02,
    band_abs: float = 0.1,
    f_max: float | None = None,
    recovery_frame: pd.DataFrame | None = None,
    last_segment_cut: bool = False,
) -> dict[str, Any]:
    """All metrics of one run as a JSON-serialisable dict.

    Parameters
    ----------
    df : pandas.DataFrame
        Result table (see the module docstring). ``time``, ``reference.*_ref`` and
        ``plant.{x,y,z,psi}`` are required; controls, thrusts and diagnostics are
        evaluated when present (their entries are ``None`` otherwise).
    events : optional
        Event list (see :func:`normalise_events`), e.g. ``[25, 40, 50]``.
    h : float, optional
        Communication step [s]; default: the median time step of ``df``.
    band : float, default 0.1
        Recovery band [m] (:func:`recovery_times`).
    window : float, default 1.0
        End-of-segment window [s] (:func:`end_of_segment_errors`).
    band_rel, band_abs : float
        Settling bands of :func:`step_metrics` (fraction of the step; m or rad).
    f_max : float, optional
        Rotor thrust limit [N] of the plant, when it has one (:func:`thrust_extremes`).
    recovery_frame : pandas.DataFrame, optional
        The table whose reference columns the recovery is measured against (shaped
        references), with the segments of ``df`` (the set-points); default ``df``.
    last_segment_cut : bool, default False
        The data end before the last reference segment does (:func:`end_of_segment_errors`).

    Returns
    -------
    dict
        Keys: ``data`` (t_start, t_end, h, rows, first_nonfinite_time), ``events`` (the
        normalised list), ``segments`` (t_start, t_end, reference values), ``headline``
        (worst end-of-segment errors, worst recovery, all_recovered, rotor thrust range,
        peak ``|u_i|``), ``end_of_segment`` (window, per segment), ``tracking``, ``steps``,
        ``recovery``, ``control_effort``, ``thrust``, ``diagnostics``. Leaves are plain
        floats, ints, bools, strings or None (NaN becomes None).
    """
    t = _time(df)
    h = _step_of(t) if h is None else float(h)
    ev = normalise_events(events)
    ref = _references(df)
    seg_rows = []
    for (i0, _), (ts, te) in zip(_segment_index_ranges(df), segments(df)):
        seg_rows.append(
            {
                "t_start": ts,
                "t_end": te,
                "reference": {a: float(ref[i0, j]) for j, a in enumerate(AXES)},
            }
        )
    eos = end_of_segment_errors(df, window, last_segment_cut)
    if recovery_frame is None:
        rec = recovery_times(df, ev, band) if ev else []
    else:
        starts = [ts for ts, _ in segments(df)[1:]]
        rec = recovery_times(recovery_frame, ev, band, starts) if ev else []
    have_u = all(c in df.columns for c in CONTROL_COLUMNS)
    effort = control_effort(df, h) if have_u else None
    thrust = thrust_extremes(df, h, f_max)
    rec_times = [r["recovery_time"] for r in rec]
    scored = [r for r in eos if not r["partial"]]
    headline = {
        "end_of_segment_pos_max": _nanmax(np.array([r["pos"] for r in scored])),
        "end_of_segment_psi_max": _nanmax(np.array([r["psi"] for r in scored])),
        "end_of_segment_mean_pos_max": _nanmax(np.array([r["mean"]["pos"] for r in scored])),
        "end_of_segment_mean_psi_max": _nanmax(np.array([r["mean"]["psi"] for r in scored])),
        "end_of_segment_partial": [r["t_start"] for r in eos if r["partial"]],
        "all_recovered": all(r["recovered"] for r in rec) if rec else None,
        "recovery_time_max": (
            max(rec_times) if rec and all(x is not None for x in rec_times) else None
        ),
        "event_peak_inf_max": (
            _nanmax(np.array([np.nan if r["peak_inf"] is None else r["peak_inf"] for r in rec]))
            if rec
            else None
        ),
        "thrust_effective_min": thrust["effective"]["min"] if thrust["effective"] else None,
        "thrust_effective_max": thrust["effective"]["max"] if thrust["effective"] else None,
        "thrust_applied_min": (thrust.get("applied") or {}).get("min"),
        "thrust_applied_max": (thrust.get("applied") or {}).get("max"),
        "time_saturated": thrust.get("time_saturated"),
        "time_allocation_clipped": thrust.get("time_allocation_clipped"),
        "u_peak_abs": (
            {k: v["peak_abs"] for k, v in effort["overall"].items()} if effort else None
        ),
    }
    summary = {
        "data": _data_block(df, t, h),
        "events": [{"time": te, "label": lab} for te, lab in ev],
        "segments": seg_rows,
        "headline": headline,
        "end_of_segment": {"window": window, "segments": eos},
        "tracking": tracking_metrics(df),
        "steps": {
            "band_rel": band_rel,
            "band_abs": band_abs,
            "steps": step_metrics(df, ev, band_rel, band_abs),
        },
        "recovery": {"band": band},
        "control_effort": effort,
        "thrust": thrust,
        "diagnostics": diagnostic_extremes(df) or None,
    }
    out = to_jsonable(summary)
    out["recovery"]["events"] = rec  # plain JSON values already: one row per event
    return out
