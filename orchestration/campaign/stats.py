"""Survival statistics of a campaign: the Wilson score interval and a per-controller summary.

A campaign table has one row per (case, controller) with at least the columns
``controller``, ``outcome`` (``"completed"``, ``"crashed"`` or ``"error"``) and ``survived``
(bool). A row whose outcome is ``"error"`` is a case the infrastructure failed to fly (an FMU
call failed, a worker died): it says nothing about the controller, so it is counted apart
and left out of the trials, never counted as a crash.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from statistics import NormalDist
from typing import Any

import numpy as np
import pandas as pd

from ..errors import MetricsError

__all__ = [
    "ERROR_OUTCOME",
    "SURVIVAL_COLUMNS",
    "wilson_interval",
    "survival_table",
    "survived_flags",
    "error_mask",
    "require_columns",
]

ERROR_OUTCOME = "error"
SURVIVAL_COLUMNS = ("controller", "n", "survived", "errors", "rate", "lo", "hi")


def _count(value: Any, name: str) -> int:
    """``value`` as a whole number >= 0 (ints, numpy ints and integral floats)."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise MetricsError(f"{name} must be a whole number >= 0, got {value!r}") from None
    if not math.isfinite(f) or f < 0 or f != math.floor(f):
        raise MetricsError(f"{name} must be a whole number >= 0, got {value!r}")
    return int(f)


def wilson_interval(successes: Any, n: Any, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    With ``p = successes / n`` and ``z`` the standard normal quantile of
    ``(1 + confidence) / 2``::

        centre = (p + z**2 / (2 n)) / (1 + z**2 / n)
        half   = z * sqrt(p (1 - p) / n + z**2 / (4 n**2)) / (1 + z**2 / n)

    the interval is ``(centre - half, centre + half)``. It stays inside [0, 1], is exactly
    0 below when ``successes == 0`` and exactly 1 above when ``successes == n``, and unlike
    the normal (Wald) interval it keeps its coverage near 0 and 1.

    Parameters
    ----------
    successes : int
        Number of successes, ``0 <= successes <= n``.
    n : int
        Number of trials. ``n == 0`` carries no information and returns ``(0.0, 1.0)``.
    confidence : float, default 0.95
        Two-sided confidence level, in (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper bound of the proportion [-].

    Raises
    ------
    MetricsError
        A count that is not a whole number >= 0, ``successes > n``, or a confidence outside
        (0, 1).
    """
    k = _count(successes, "successes")
    m = _count(n, "n")
    if k > m:
        raise MetricsError(f"successes ({k}) exceed the trials n ({m})")
    if not 0.0 < float(confidence) < 1.0:
        raise MetricsError(f"confidence must be in (0, 1), got {confidence!r}")
    if m == 0:
        return 0.0, 1.0
    z = NormalDist().inv_cdf(0.5 + float(confidence) / 2.0)
    p = k / m
    z2 = z * z
    denom = 1.0 + z2 / m
    centre = (p + z2 / (2.0 * m)) / denom
    half = z * math.sqrt(p * (1.0 - p) / m + z2 / (4.0 * m * m)) / denom
    # the bounds are exactly 0 and 1 at the ends; rounding would leave 1e-17 off
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == m else min(1.0, centre + half)
    return lo, hi


def require_columns(table: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    """Raise :class:`MetricsError` naming the first of ``columns`` that ``table`` lacks."""
    if not isinstance(table, pd.DataFrame):
        raise MetricsError(f"{what} needs a pandas DataFrame, got {type(table).__name__}")
    for c in columns:
        if c not in table.columns:
            raise MetricsError(f"{what}: the campaign table has no column {c!r}")


def _truthy(value: Any) -> bool:
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes")
    try:
        return bool(value) and value == value  # NaN is not a survival
    except (TypeError, ValueError):  # pd.NA and the like
        return False


def survived_flags(table: pd.DataFrame) -> np.ndarray:
    """The ``survived`` column as a bool array; missing or unreadable values are False."""
    s = table["survived"]
    if s.dtype == bool:
        return s.to_numpy(dtype=bool)
    return np.array([_truthy(v) for v in s], dtype=bool)


def error_mask(table: pd.DataFrame) -> np.ndarray:
    """True for the rows whose ``outcome`` is ``"error"`` (any case, surrounding blanks)."""
    return np.array([str(v).strip().lower() == ERROR_OUTCOME for v in table["outcome"]], dtype=bool)


def survival_table(df: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Survival per controller with its Wilson interval.

    ``"error"`` rows are counted in ``errors`` and excluded from ``n``: they are cases the
    infrastructure failed to fly, not flights the controller lost. Every other row is a
    trial, a success when ``survived`` is true.

    Parameters
    ----------
    df : pandas.DataFrame
        Campaign table, one row per (case, controller), with the columns ``controller``,
        ``outcome`` and ``survived``; other columns are ignored.
    confidence : float, default 0.95
        Confidence level of the interval.

    Returns
    -------
    pandas.DataFrame
        One row per controller, in order of first appearance, with the columns
        ``controller`` (str), ``n`` (flights that ended, int), ``survived`` (int),
        ``errors`` (int), ``rate`` (``survived / n`` [-], NaN when ``n == 0``), ``lo`` and
        ``hi`` (Wilson bounds [-]; ``(0, 1)`` when ``n == 0``).

    Raises
    ------
    MetricsError
        A missing required column.
    """
    require_columns(df, ("controller", "outcome", "survived"), "survival table")
    controllers = df["controller"].astype(str).to_numpy()
    errors = error_mask(df)
    alive = survived_flags(df)
    rows = []
    for c in pd.unique(controllers):
        mine = controllers == c
        n = int(np.sum(mine & ~errors))
        k = int(np.sum(mine & ~errors & alive))
        lo, hi = wilson_interval(k, n, confidence)
        rate = k / n if n else math.nan
        rows.append((str(c), n, k, int(np.sum(mine & errors)), rate, lo, hi))
    out = pd.DataFrame(rows, columns=list(SURVIVAL_COLUMNS))
    return out.astype(
        {
            "controller": str,
            "n": int,
            "survived": int,
            "errors": int,
            "rate": float,
            "lo": float,
            "hi": float,
        }
    )
