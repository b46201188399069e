"""The result row of one (case, controller): its columns, their types, how they are filled.

The schema is the contract of ``cases.parquet`` (``docs/campaigns.md`` lists every column
with its unit). Missing numbers are NaN, missing text ``""``; ``recovery_max`` is NaN
unless the run recovered after every event (never infinite).
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from ..metrics import AXES, POSITION_AXES, tracking_errors
from ..results import run_metrics, setpoint_frame
from ..util import to_jsonable
from .sampling import VALUE_COLUMNS

if TYPE_CHECKING:
    import pandas as pd

    from ..engine.master import RunResult
    from ..system import System

_F, _S, _I, _B = pa.float64(), pa.string(), pa.int64(), pa.bool_()
SCHEMA = pa.schema(
    [
        ("case_id", _S),
        ("controller", _S),
        ("rotor_set", _S),
        ("n_faulty", _I),
        *[(c, _F) for c in VALUE_COLUMNS],
        ("outcome", _S),
        ("survived", _B),
        ("crash_time", _F),
        ("crash_reason", _S),
        ("error", _S),
        *[(f"eos_{a}", _F) for a in AXES],
        *[(f"rmse_{a}", _F) for a in AXES],
        ("max_error", _F),
        ("recovery_max", _F),
        ("recovery_times", _S),
        ("thrust_min", _F),
        ("thrust_max", _F),
        ("time_saturated", _F),
        ("wall_time", _F),
        ("worker", _S),
        ("step", _F),
        ("track", _S),
        ("seed", _I),
        # beyond the contract
        ("stop_time", _F),
        ("algorithm", _S),
        ("end_time", _F),
        ("steps", _I),
        ("sim_time", _F),
        ("n_events", _I),
        ("n_recovered", _I),
        ("event_peak_max", _F),
        ("time_allocation_clipped", _F),
        ("metrics_error", _S),
        ("scenario_file", _S),
        ("timeseries", _S),
        ("worker_pid", _I),
        ("worker_cases", _I),
        ("worker_rss_mb", _F),
    ]
)
COLUMNS = tuple(SCHEMA.names)
_DEFAULTS = {pa.float64(): math.nan, pa.string(): "", pa.int64(): -1, pa.bool_(): False}


def complete(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` with every schema column, in schema order, missing ones at their blank."""
    out = {}
    for f in SCHEMA:
        v = row.get(f.name)
        if v is None or (f.type == pa.string() and not isinstance(v, str)):
            v = _DEFAULTS[f.type] if v is None else str(v)
        elif f.type == pa.float64():
            v = float(v)
        elif f.type == pa.int64():
            v = int(v)
        out[f.name] = v
    out["survived"] = out["outcome"] == "completed"
    return out


def outcome_columns(result: RunResult, system: System) -> dict[str, Any]:
    """Outcome, crash time and reason, error text, end time and steps of a finished run."""
    o = result.outcome
    end = system.start_time + result.steps * system.step
    return {
        "outcome": o.status,
        "crash_time": o.time if o.status == "crashed" else math.nan,
        "crash_reason": o.reason if o.status == "crashed" else "",
        "error": o.reason if o.status == "error" else "",
        "end_time": o.time if o.time is not None else end,
        "steps": result.steps,
        "sim_time": result.wall_time,
    }


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def _nanmax(values: Any) -> float:
    a = np.asarray(values, dtype=float)
    return float(np.nanmax(a)) if np.isfinite(a).any() else math.nan


def metric_columns(df: pd.DataFrame, system: System) -> dict[str, Any]:
    """The metric columns: the metrics of ``uavcosim run`` (:func:`run_metrics`) and the
    largest position error norm ``max_k ||p(t_k) - p_ref(t_k)||_2`` [m]."""
    m = run_metrics(df, system)
    head = m["headline"]
    eos = m["end_of_segment"]["segments"]
    tracking = m["tracking"]["overall"]
    events = m["recovery"]["events"]
    rec = [e["recovery_time"] for e in events]
    e = tracking_errors(setpoint_frame(df, system))
    norm = np.sqrt(sum(e[a] ** 2 for a in POSITION_AXES))
    thrust_min = head.get("thrust_applied_min", head.get("thrust_effective_min"))
    thrust_max = head.get("thrust_applied_max", head.get("thrust_effective_max"))
    return {
        **{f"eos_{a}": _nanmax([_num(s[a]) for s in eos]) for a in AXES},
        **{f"rmse_{a}": _num(tracking[a]["rmse"]) for a in AXES},
        "max_error": _nanmax(norm),
        "recovery_max": max(rec) if rec and all(r is not None for r in rec) else math.nan,
        "recovery_times": json.dumps(
            to_jsonable(
                [{"time": ev["time"], "recovery_time": ev["recovery_time"]} for ev in events]
            )
        ),
        "n_events": len(events),
        "n_recovered": sum(r is not None for r in rec),
        "event_peak_max": _num(head.get("event_peak_inf_max")),
        "thrust_min": _num(thrust_min),
        "thrust_max": _num(thrust_max),
        "time_saturated": _num(head.get("time_saturated")),
        "time_allocation_clipped": _num(head.get("time_allocation_clipped")),
    }
