"""The result store of a campaign folder: a journal of finished rows, ``cases.parquet``.

Each finished (case, controller) is written at once as its own small Parquet file in
``journal/`` (written beside and renamed into place, so a killed master leaves only whole
files), and its time series, when kept, into ``timeseries/<case_id>/<controller>.parquet``.
:meth:`ResultStore.consolidate` merges the journal into ``cases.parquet`` (one row per
(case, controller), the last one written wins), replacing the file atomically, and only then
removes the journal files: at every instant each finished row is in one of the two.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..registry import CONTROLLERS
from .defaults import JOURNAL_DIR, TABLE_FILE, TIMESERIES_DIR
from .rows import COLUMNS, SCHEMA, complete


def controller_slug(label: str) -> str:
    """A file-name-safe name of a controller label (a key, or an FMU's stem and a hash)."""
    if label.lower() in CONTROLLERS:
        return label.lower()
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(label).stem) or "fmu"
    return f"{stem}-{hashlib.sha256(label.encode()).hexdigest()[:8]}"


def _write_atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(tmp)
    os.replace(tmp, path)


class ResultStore:
    """The rows and time series of one campaign folder ``out``."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.table_path = self.out / TABLE_FILE
        self.journal = self.out / JOURNAL_DIR
        for stale in self.journal.glob(".*.tmp"):  # a write cut short by a killed master
            stale.unlink()

    def timeseries_path(self, case_id: str, controller: str) -> Path:
        """Where the time series of (case, controller) is kept, relative to ``out``."""
        return Path(TIMESERIES_DIR) / case_id / f"{controller_slug(controller)}.parquet"

    def append(self, row: dict, timeseries: bytes | None = None) -> None:
        """Write one finished row (and its time series) to disk now."""
        row = complete(row)
        if timeseries is not None:
            rel = self.timeseries_path(row["case_id"], row["controller"])
            (self.out / rel).parent.mkdir(parents=True, exist_ok=True)
            _write_atomic(self.out / rel, lambda p: p.write_bytes(timeseries))
            row["timeseries"] = str(rel)
        name = f"{row['case_id']}__{controller_slug(row['controller'])}.parquet"
        self.journal.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist([row], schema=SCHEMA)
        _write_atomic(self.journal / name, lambda p: pq.write_table(table, p))

    def _journal_files(self) -> list[Path]:
        if not self.journal.is_dir():
            return []
        return sorted(p for p in self.journal.glob("*.parquet") if not p.name.startswith("."))

    def table(self) -> pd.DataFrame:
        """Every finished row so far (``cases.parquet`` and the journal), one per pair."""
        parts = []
        if self.table_path.exists():
            parts.append(pq.read_table(self.table_path))
        parts += [pq.read_table(p) for p in self._journal_files()]
        if not parts:
            return SCHEMA.empty_table().to_pandas()
        # columns added by a later version: the schema's blanks fill them
        tables = [_conform(t) for t in parts]
        df = pa.concat_tables(tables).to_pandas()
        df = df.drop_duplicates(["case_id", "controller"], keep="last")
        return df.reset_index(drop=True)

    def finished(self) -> set[tuple[str, str]]:
        """The (case id, controller) pairs with a row."""
        t = self.table()
        return set(zip(t["case_id"], t["controller"]))

    def consolidate(self, order: list[str] | None = None) -> pd.DataFrame:
        """Merge the journal into ``cases.parquet``; return the table.

        ``order`` lists the controllers in the spec's order: rows are sorted by case id,
        then by it.
        """
        journal = self._journal_files()
        df = self.table()
        if order:
            rank = {c: i for i, c in enumerate(order)}
            df["_rank"] = [rank.get(c, len(rank)) for c in df["controller"]]
            df = df.sort_values(["case_id", "_rank", "controller"], kind="stable")
            df = df.drop(columns="_rank").reset_index(drop=True)
        table = pa.Table.from_pandas(df[list(COLUMNS)], schema=SCHEMA, preserve_index=False)
        _write_atomic(self.table_path, lambda p: pq.write_table(table, p))
        for p in journal:
            p.unlink()
        if self.journal.is_dir() and not any(self.journal.iterdir()):
            self.journal.rmdir()
        return df


def _conform(t: pa.Table) -> pa.Table:
    """``t`` with exactly the schema's columns (missing ones blank)."""
    if t.schema.names == list(COLUMNS):
        return t.cast(SCHEMA)
    rows = [complete(r) for r in t.to_pylist()]
    return pa.Table.from_pylist(rows, schema=SCHEMA)
