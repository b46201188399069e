"""What a run writes to its time-series file: which variables, how often, in which format.

The file holds ``time`` [s] and the recorded outputs ``instance.variable`` as float64
columns, one row every output interval (a whole number of communication steps) plus the
run's last row. The metrics, the tracking verdict and the figures are computed from every
step of every output, kept in memory, whatever is recorded.

``--record`` patterns (repeatable; each value may also be a comma-separated list):

- a variable ``instance.variable`` (``reference.x_ref``);
- a glob (:func:`fnmatch.fnmatchcase`: ``*`` any text, dots included; ``?`` one
  character; ``[...]`` a set): ``plant.*``, ``controller.diag.*``, ``plant.F?_applied``;
- ``all``: every output of every instance.

Given patterns replace the default; ``time`` is always recorded. The default records every
output except the ones matching :data:`NOT_RECORDED_BY_DEFAULT`: the plant's states,
applied thrusts and ground contact, the references, the controller's commands, the
disturbances and the mass (and a sensor's measurements), without the controller's
diagnostics and the injector's effective thrusts.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path
from typing import TYPE_CHECKING

from .engine.observers import DEFAULT_FORMAT, TIME, TIMESERIES_FORMATS, Output
from .errors import UavCosimError

if TYPE_CHECKING:
    from .system import System

RECORD_ALL = "all"  # the --record value for every output of every instance
NOT_RECORDED_BY_DEFAULT = (
    "controller.diag.*",  # the controller's internal states and adaptive terms
    "injector.F?",  # effective rotor thrusts (commands after the faults), before the plant
)
TIMESERIES_STEM = "timeseries"  # the file is timeseries.parquet or timeseries.csv
STEP_TOLERANCE = 1e-9  # relative: an output interval within this of N steps is N steps


@dataclass(frozen=True)
class Recording:
    """The checked recording of one run.

    Attributes
    ----------
    columns : tuple of str
        The recorded columns, ``time`` first, in the master's row order.
    every : int
        Steps between two rows (the output interval is ``every * step``).
    interval : float
        The output interval [s].
    format : str
        One of :data:`~orchestration.engine.observers.TIMESERIES_FORMATS`.
    metadata : dict
        Column -> ``{"unit", "description"}`` of every column of the run.
    """

    columns: tuple[str, ...]
    every: int
    interval: float
    format: str
    metadata: dict[str, dict[str, str]]

    @property
    def file_name(self) -> str:
        """``timeseries.parquet`` or ``timeseries.csv``."""
        return f"{TIMESERIES_STEM}.{self.format}"

    def output(self, folder: Path) -> Output:
        """The master's :class:`~orchestration.engine.observers.Output` into ``folder``."""
        return Output(folder / self.file_name, self.format, self.columns, self.every, self.metadata)


def split_patterns(values: str | Iterable[str]) -> list[str]:
    """The patterns of ``--record`` values: each split at commas, blanks dropped."""
    items = [values] if isinstance(values, str) else list(values)
    return [p.strip() for v in items for p in v.split(",") if p.strip()]


def record_columns(columns: Sequence[str], patterns: Sequence[str] | None = None) -> list[str]:
    """The columns of ``columns`` that ``patterns`` record (module doc), ``time`` first, in
    the order of ``columns``; None: the default.

    Raises
    ------
    UavCosimError
        A pattern that matches no column, or no pattern at all (one line, naming it).
    """
    if patterns is None:
        return [
            c
            for c in columns
            if c == TIME or not any(fnmatchcase(c, p) for p in NOT_RECORDED_BY_DEFAULT)
        ]
    if not patterns:
        raise UavCosimError("--record: no variable given")
    keep = {TIME}
    for p in patterns:
        hit = set(columns) if p == RECORD_ALL else {c for c in columns if fnmatchcase(c, p)}
        if not hit:
            instances = dict.fromkeys(c.split(".", 1)[0] for c in columns if c != TIME)
            raise UavCosimError(
                f"--record {p}: matches no variable of this system (instance.variable of "
                f"{', '.join(instances)}; `uavcosim info` lists the outputs)"
            )
        keep |= hit
    return [c for c in columns if c in keep]


def output_every(interval: float | None, step: float) -> int:
    """Steps per output interval: ``interval`` [s] must be a whole number of ``step`` [s];
    None: every step."""
    if interval is None:
        return 1
    n = interval / step
    every = round(n)
    if not (interval > 0 and every >= 1 and abs(n - every) <= STEP_TOLERANCE * n):
        raise UavCosimError(
            f"--output-interval {interval:g}: not a whole number of steps of {step:g} s"
        )
    return every


def plan_recording(
    system: System,
    record: Sequence[str] | None = None,
    output_interval: float | None = None,
    record_every: int | None = None,
    fmt: str = DEFAULT_FORMAT,
) -> Recording:
    """The recording of a run of ``system``, checked before anything runs.

    Parameters
    ----------
    system : System
        The system as it will run.
    record : sequence of str, optional
        ``--record`` values (comma-separated lists allowed); None: the default.
    output_interval : float, optional
        [s] between rows, a whole number of steps; None: every step.
    record_every : int, optional
        The deprecated ``--record-every``: one row every N steps (excludes
        ``output_interval``).
    fmt : str
        ``parquet`` or ``csv``.

    Raises
    ------
    UavCosimError
        One line: an unknown variable or a glob matching none, an interval that is not a
        whole number of steps, both intervals, an unknown format.
    """
    from .engine.master import describe_columns

    if fmt not in TIMESERIES_FORMATS:
        raise UavCosimError(f"--format {fmt}: expected {' or '.join(TIMESERIES_FORMATS)}")
    if record_every is not None:
        if output_interval is not None:
            raise UavCosimError(
                "--record-every and --output-interval: give one (--record-every is deprecated)"
            )
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise UavCosimError(f"--record-every {record_every}: expected a positive integer")
        every = record_every
    else:
        every = output_every(output_interval, system.step)
    metadata = describe_columns(system)
    patterns = None if record is None else split_patterns(record)
    columns = record_columns(list(metadata), patterns)
    return Recording(tuple(columns), every, every * system.step, fmt, metadata)
