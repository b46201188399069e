"""The tracking verdict of a flight: met or missed against stated thresholds.

A flight that completes has not necessarily tracked. Beside the outcome (completed,
crashed, error, interrupted) every summary carries a verdict over the run's metrics
(:func:`orchestration.metrics.summarize`):

* **end of segment**: for every scored reference segment, the mean ``|e_a|`` over its last
  second (the figure sensor noise does not inflate) below ``eos_pos`` [m] in x, y, z and
  below ``eos_psi`` [rad] in psi. A segment shorter than that window, or one the end of
  the data cut before its next set-point (a stop time, a crash), is not scored;
* **recovery**: after every event, back in the ``band`` [m] within ``recovery`` [s] and
  before the next event or segment change. An event whose window is cut off by the end of
  the data before ``recovery`` seconds, and that is not yet back in the band, is not scored;
* the flight completed (a crash, error or interrupt misses).

``met``: every scored item holds; ``missed``: at least one does not (each is named).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from ..errors import UavCosimError

EOS_POS = 0.1
"""Default end-of-segment bound [m] on the mean |error| in x, y and z."""
EOS_PSI = 0.05
"""Default end-of-segment bound [rad] on the mean |error| in psi."""
RECOVERY = 5.0
"""Default time [s] to get back into the band after an event."""
BAND = 0.1
"""Recovery band [m] (the metrics' default)."""


@dataclass(frozen=True)
class TrackingRules:
    """Thresholds of the verdict (module doc)."""

    eos_pos: float = EOS_POS
    eos_psi: float = EOS_PSI
    recovery: float = RECOVERY

    def __post_init__(self) -> None:
        for name, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UavCosimError(f"tracking threshold {name!r} must be a positive number")


def _eos_items(m: dict[str, Any], rules: TrackingRules) -> tuple[list[str], list[str]]:
    failed, skipped = [], []
    for seg in (m.get("end_of_segment") or {}).get("segments") or []:
        where = f"segment {seg['t_start']:g}-{seg['t_end']:g} s"
        if seg.get("partial"):
            skipped.append(f"{where}: shorter than the end-of-segment window, or cut by the end")
            continue
        mean = seg.get("mean") or {}
        for a, lim, unit in (("x", rules.eos_pos, "m"), ("y", rules.eos_pos, "m")) + (
            ("z", rules.eos_pos, "m"),
            ("psi", rules.eos_psi, "rad"),
        ):
            v = mean.get(a)
            if v is None or not v < lim:
                shown = "n/a" if v is None else f"{v:.3g}"
                failed.append(f"{where}: mean |e_{a}| {shown} {unit} >= {lim:g} {unit}")
    return failed, skipped


def _recovery_items(m: dict[str, Any], rules: TrackingRules) -> tuple[list[str], list[str]]:
    failed, skipped = [], []
    data_end = (m.get("data") or {}).get("t_end")
    for ev in (m.get("recovery") or {}).get("events") or []:
        where = f"event at {ev['time']:g} s ({ev.get('label', '')})".replace(" ()", "")
        rec = ev.get("recovery_time")
        if rec is not None and rec <= rules.recovery:
            continue
        end = ev.get("window_end")
        cut = ev.get("window_at_data_end") and end is not None and data_end is not None
        if rec is None and cut and end - ev["time"] < rules.recovery:
            skipped.append(f"{where}: the data end {end - ev['time']:.3g} s after it")
        elif rec is None:
            failed.append(f"{where}: not back in the {ev.get('band', BAND):g} m band")
        else:
            failed.append(f"{where}: back in the band after {rec:.3g} s > {rules.recovery:g} s")
    return failed, skipped


def tracking_verdict(
    outcome: dict[str, Any], metrics: dict[str, Any] | None, rules: TrackingRules | None = None
) -> dict[str, Any]:
    """The verdict of one run: ``status`` (met, missed), the ``failed`` and ``not_scored``
    items (one line each) and the ``rules`` used."""
    rules = rules or TrackingRules()
    failed: list[str] = []
    skipped: list[str] = []
    if outcome.get("status") != "completed":
        failed.append(f"the flight did not complete ({outcome.get('status')})")
    if not isinstance(metrics, dict) or "error" in metrics:
        failed.append("no metrics")
    else:
        for items in (_eos_items(metrics, rules), _recovery_items(metrics, rules)):
            failed += items[0]
            skipped += items[1]
    return {
        "status": "missed" if failed else "met",
        "failed": failed,
        "not_scored": skipped,
        "rules": asdict(rules),
    }
