"""Observers: read-only watchers of a run (recording, progress, outcome monitors).

The master calls every observer in turn: :meth:`Observer.start` once the run's columns
are known, :meth:`Observer.observe` at every tick ``k`` with the row
``[t_k, outputs of every instance in declaration order]``, and :meth:`Observer.finish`
once. An observer that returns an :class:`Outcome` from ``observe`` ends the run at that
tick (a monitor): the row of that tick is the last one of the run, and the observers after
that monitor see it only in ``finish``. Observers never change the units; a monitor may add
entries to ``Outcome.details`` in ``finish``.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Protocol

import numpy as np

from ..errors import UavCosimError

if TYPE_CHECKING:
    import pandas as pd

    from .units import Units

TIME = "time"  # the first column of every row [s]
TIME_INFO = {"unit": "s", "description": "communication point t_k = t0 + k h"}
TIMESERIES_FORMATS = ("parquet", "csv")  # formats of a run's time-series file
DEFAULT_FORMAT = "parquet"
COLUMNS_FILE = "columns.json"  # units and descriptions of a CSV's columns, next to it
CHUNK_ROWS = 10_000  # rows per write to the time-series file (a Parquet row group)
PARQUET_COMPRESSION = "zstd"
PARQUET_LEVEL = 12  # zstd level: a few % smaller files than the default 3, still fast


@dataclass
class Outcome:
    """How a run ended: ``completed``, ``crashed`` (a monitor's verdict) or ``error`` (a
    unit failed); ``time`` [s] and ``reason`` say when and why. ``details`` holds what
    monitors add in their ``finish`` (e.g. the touchdowns of a flight)."""

    status: str = "completed"
    time: float | None = None
    reason: str = ""
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"status": self.status, "time": self.time, "reason": self.reason}
        d.update(self.details)
        return d


@dataclass(frozen=True)
class RunInfo:
    """What observers know of a run before it starts."""

    columns: list[str]  # "time" then "instance.output" in row order
    n_steps: int
    start_time: float  # [s]
    step: float  # [s]
    units: Units  # instance -> unit (for ``outputs``; observers must not call the units)


class Observer(Protocol):
    """A read-only watcher of a run (see the module docstring)."""

    def start(self, run: RunInfo) -> None: ...

    def observe(self, k: int, t: float, row: list[float]) -> Outcome | None: ...

    def finish(self, outcome: Outcome, k: int, row: list[float] | None) -> None: ...


class MonitorRules(Protocol):
    """Crash rules carried by a system description; they make the monitor of a run."""

    def monitor(self) -> Observer: ...


class Recorder:
    """Every ``every``-th row (and the run's last one) of every column, in memory: the
    run's ``RunResult.data``."""

    def __init__(self, every: int = 1):
        self.every = every
        self.columns: list[str] = []
        self.buf = np.empty((1, 1))
        self.n = 0
        self._last_k = -1
        self._n_steps = 0

    def start(self, run: RunInfo) -> None:
        self.columns = run.columns
        self._n_steps = run.n_steps
        self.buf = np.empty((max(run.n_steps // self.every + 2, 1), len(run.columns)))

    def observe(self, k: int, t: float, row: list[float]) -> None:
        if k % self.every == 0 or k == self._n_steps:
            self._add(k, row)

    def finish(self, outcome: Outcome, k: int, row: list[float] | None) -> None:
        """Keep the run's last row (a monitor's verdict) even off the decimation grid."""
        if row is not None and self._last_k != k:
            self._add(k, row)

    def _add(self, k: int, row: list[float]) -> None:
        if self.n == len(self.buf):
            self.buf = np.concatenate([self.buf, np.empty_like(self.buf)])
        self.buf[self.n] = row
        self.n += 1
        self._last_k = k

    def frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.buf[: self.n], columns=self.columns)


@dataclass(frozen=True)
class Output:
    """The time-series file of a run.

    Attributes
    ----------
    path : pathlib.Path
        The file (a CSV also gets :data:`COLUMNS_FILE` next to it).
    format : str
        One of :data:`TIMESERIES_FORMATS`.
    columns : tuple of str, optional
        The columns written, in this order after ``time`` (always first); None: every
        column of the run.
    every : int
        One row every ``every`` ticks, plus the run's last row.
    metadata : mapping, optional
        Column -> ``{"unit": ..., "description": ...}``; ``time`` is in s. None: filled
        by the master from the FMUs' model descriptions.
    """

    path: Path
    format: str = DEFAULT_FORMAT
    columns: tuple[str, ...] | None = None
    every: int = 1
    metadata: Mapping[str, Mapping[str, str]] | None = None


class RecordingError(UavCosimError):
    """The time-series file could not be written (a full disk, a vanished folder): the
    run ends with an ``error`` outcome; what is in memory is kept."""


class TimeseriesWriter:
    """Streams the rows of an :class:`Output` to its file in chunks of ``chunk`` rows (a
    Parquet row group, or CSV lines, each), so that a failed run keeps what it computed.

    :meth:`close` (at the run's end, whatever the outcome, and from the watchdog before it
    ends a stuck process) writes the pending rows and, for Parquet, the footer that makes
    the file readable; it may be called from another thread and more than once. A process
    killed outright leaves a Parquet file without its footer (unreadable) and a CSV without
    its last chunk.
    """

    def __init__(self, output: Output, chunk: int = CHUNK_ROWS):
        if output.format not in TIMESERIES_FORMATS:
            raise UavCosimError(
                f"time-series format {output.format!r}: expected {' or '.join(TIMESERIES_FORMATS)}"
            )
        if not isinstance(output.every, int) or isinstance(output.every, bool) or output.every < 1:
            raise UavCosimError(f"output every must be a positive integer, got {output.every!r}")
        self.output = output
        self.chunk = chunk
        self.columns: list[str] = []
        self.rows = 0  # rows in the file
        self._pick: Callable[[list[float]], Sequence[float]] = _whole_row
        self._buf = np.empty((0, 0))
        self._n = 0  # rows in the buffer, not yet in the file
        self._last_k = -1
        self._n_steps = 0
        self._sink: _ParquetSink | _CsvSink | None = None
        self._lock = threading.Lock()

    def start(self, run: RunInfo) -> None:
        wanted = run.columns if self.output.columns is None else self.output.columns
        names = list(dict.fromkeys([TIME, *wanted]))
        where = {c: i for i, c in enumerate(run.columns)}
        unknown = [c for c in names if c not in where]
        if unknown:
            raise UavCosimError(
                f"{self.output.path}: no column {', '.join(map(repr, unknown))} in this run"
            )
        self.columns = names
        self._n_steps = run.n_steps
        index = [where[c] for c in names]
        if index == list(range(len(run.columns))):
            self._pick = _whole_row
        elif len(index) == 1:  # itemgetter of one index returns the value, not a tuple
            self._pick = _one(index[0])
        else:
            self._pick = itemgetter(*index)
        self._buf = np.empty((self.chunk, len(names)), order="F")  # contiguous columns
        meta = {**(self.output.metadata or {}), TIME: TIME_INFO}
        info = {c: _column_info(meta.get(c)) for c in names}
        self.output.path.parent.mkdir(parents=True, exist_ok=True)
        sink = _ParquetSink if self.output.format == "parquet" else _CsvSink
        self._sink = sink(self.output.path, info)

    def observe(self, k: int, t: float, row: list[float]) -> None:
        if k % self.output.every == 0 or k == self._n_steps:
            self._add(k, row)

    def finish(self, outcome: Outcome, k: int, row: list[float] | None) -> None:
        """Write the run's last row (a monitor's verdict) even off the output grid; close."""
        if row is not None and self._last_k != k:
            self._add(k, row)
        self.close()

    def _add(self, k: int, row: list[float]) -> None:
        self._buf[self._n] = self._pick(row)
        self._n += 1
        self._last_k = k
        if self._n == self.chunk:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows (one row group) to the file.

        Raises
        ------
        RecordingError
            The write failed (once; the file is then closed as far as it can be, and later
            rows are dropped from the file, not from the run's data).
        """
        with self._lock:
            if self._sink is not None and self._n:
                try:
                    self._sink.write(self._buf[: self._n])
                except OSError as e:
                    sink, self._sink, self._n = self._sink, None, 0
                    try:
                        sink.close()
                    except OSError:
                        pass
                    raise RecordingError(
                        f"{self.output.path}: cannot write the time series after "
                        f"{self.rows} rows: {e.strerror or e}"
                    ) from None
                self.rows += self._n
            self._n = 0

    def close(self) -> None:
        """Write the buffered rows and close the file (idempotent)."""
        self.flush()
        with self._lock:
            if self._sink is not None:
                sink, self._sink = self._sink, None
                try:
                    sink.close()
                except OSError as e:
                    raise RecordingError(
                        f"{self.output.path}: cannot close the time series: {e.strerror or e}"
                    ) from None


def _whole_row(row: list[float]) -> list[float]:
    return row


def _one(i: int) -> Callable[[list[float]], Sequence[float]]:
    return lambda row: (row[i],)


def _column_info(meta: Mapping[str, str] | None) -> dict[str, str]:
    meta = meta or {}
    return {"unit": str(meta.get("unit") or ""), "description": str(meta.get("description") or "")}


class _ParquetSink:
    """A Parquet file of float64 columns, each with its unit and description as field
    metadata; zstd over byte-stream-split values (lossless)."""

    def __init__(self, path: Path, info: dict[str, dict[str, str]]):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._pa = pa
        self.schema = pa.schema([pa.field(c, pa.float64(), metadata=m) for c, m in info.items()])
        self._writer = pq.ParquetWriter(
            path,
            self.schema,
            compression=PARQUET_COMPRESSION,
            compression_level=PARQUET_LEVEL,
            use_dictionary=False,
            use_byte_stream_split=True,
        )

    def write(self, block: np.ndarray) -> None:
        pa = self._pa
        arrays = [pa.array(block[:, j]) for j in range(block.shape[1])]
        self._writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema))

    def close(self) -> None:
        self._writer.close()


class _CsvSink:
    """A CSV file (header, ``%.17g``: exact) and :data:`COLUMNS_FILE` next to it."""

    def __init__(self, path: Path, info: dict[str, dict[str, str]]):
        (path.parent / COLUMNS_FILE).write_text(json.dumps(info, indent=1) + "\n")
        self._fh: IO[str] = open(path, "w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(info) + "\n")

    def write(self, block: np.ndarray) -> None:
        np.savetxt(self._fh, block, fmt="%.17g", delimiter=",")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


class Progress:
    """Calls ``callback(k, n_steps)`` about 200 times over a run, and once at its end."""

    def __init__(self, callback: Callable[[int, int], None]):
        self.callback = callback
        self._n = 0
        self._every = 1

    def start(self, run: RunInfo) -> None:
        self._n = run.n_steps
        self._every = max(1, run.n_steps // 200)

    def observe(self, k: int, t: float, row: list[float]) -> None:
        if k % self._every == 0 and k < self._n:
            self.callback(k, self._n)

    def finish(self, outcome: Outcome, k: int, row: list[float] | None) -> None:
        self.callback(min(k, self._n), self._n)


class FiniteGuard:
    """Ends the run as ``crashed`` at the first tick with a NaN or infinite value."""

    def __init__(self) -> None:
        self.columns: list[str] = []

    def start(self, run: RunInfo) -> None:
        self.columns = run.columns

    def observe(self, k: int, t: float, row: list[float]) -> Outcome | None:
        if finite(row):
            return None
        bad = [c for c, v in zip(self.columns, row) if not math.isfinite(v)]
        return Outcome("crashed", t, f"non-finite value in {', '.join(bad[:5])}")

    def finish(self, outcome: Outcome, k: int, row: list[float] | None) -> None:
        pass


def finite(values: Sequence[float]) -> bool:
    """True if every value is finite (one sum, then a per-value check only on failure)."""
    s = sum(values)
    if s - s == 0.0:
        return True
    return all(map(math.isfinite, values))
