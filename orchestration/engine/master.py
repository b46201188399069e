"""The master: runs a system on a fixed communication step on an integer tick clock.

Call order for every run: create units -> check ports -> instantiate -> set parameters
-> initialize (setup, enter/exit initialization) -> algorithm initialization -> ticks ->
terminate -> free -> unload (always, in ``finally``). Time is ``t_k = t0 + k h``, never
accumulated. At every tick the algorithm (:mod:`.algorithms`) reads the outputs at
``t_k``, the observers (:mod:`.observers`) see the row, and, unless a monitor ended the
run or ``k`` is the last tick, the algorithm steps every unit to ``t_(k+1)``.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import FmuCallError, UavCosimError
from .algorithms import Algorithm, make_algorithm
from .observers import (
    TIME,
    TIME_INFO,
    FiniteGuard,
    Observer,
    Outcome,
    Output,
    Progress,
    Recorder,
    RecordingError,
    RunInfo,
    TimeseriesWriter,
)
from .units import Unit, make_units
from .watchdog import StepTimeout, Watchdog

if TYPE_CHECKING:
    import pandas as pd

    from ..system import System

__all__ = ["Outcome", "Output", "RunResult", "describe_columns", "simulate"]


@dataclass
class RunResult:
    """What a run produced: its outcome and every recorded row."""

    outcome: Outcome
    data: pd.DataFrame  # columns "time" and "instance.variable", one row per recorded tick
    columns: list[str]
    order: list[str]  # the instances in the order the algorithm evaluates them
    algorithm: str
    wall_time: float  # [s] of the stepping loop
    steps: int  # the last tick reached
    output: Output | None = None  # the time-series file written (its columns), if any
    rows_written: int = 0  # rows in that file
    messages: dict[str, list[str]] = field(default_factory=dict)  # instance -> FMU log


def describe_columns(system: System) -> dict[str, dict[str, str]]:
    """Column -> ``{"unit", "description"}`` of a run of ``system``, in row order: ``time``
    [s], then every output of every instance in declaration order, as the FMU's model
    description (or the component's ``UNITS``/``DESCRIPTIONS``) declares it (a unit given
    only through the variable's ``declaredType`` is taken from that type)."""
    from ..modeldesc import read_cosim_description

    out = {TIME: dict(TIME_INFO)}
    for name, inst in system.instances.items():
        if inst.component is not None:
            cls = inst.component
            for o in cls.OUTPUTS:
                out[f"{name}.{o}"] = {
                    "unit": cls.UNITS.get(o) or "",
                    "description": cls.DESCRIPTIONS.get(o) or "",
                }
            continue
        if inst.fmu is None:
            raise UavCosimError(f"instance {name!r}: neither an FMU nor a component")
        md = read_cosim_description(inst.fmu, f"instance {name!r}")
        for v in md.modelVariables:
            if v.causality == "output":
                unit = v.unit or getattr(v.declaredType, "unit", None)
                out[f"{name}.{v.name}"] = {
                    "unit": unit or "",
                    "description": v.description or "",
                }
    return out


def simulate(
    system: System,
    csv_path: Path | str | None = None,
    progress: Callable[[int, int], None] | None = None,
    record_every: int = 1,
    observers: Sequence[Observer] = (),
    step_timeout: float | None = None,
    step_timeout_exit: bool | None = None,
    output: Output | None = None,
) -> RunResult:
    """Run ``system``; stream rows to the ``output`` file; return a :class:`RunResult`.

    Parameters
    ----------
    system : System
        A validated system; its ``outcome`` rules supply the run's crash monitor.
    csv_path : path-like, optional
        Shorthand for ``output=Output(csv_path, "csv", every=record_every)``: every column
        of the rows kept in memory, as CSV.
    progress : callable, optional
        ``progress(k, n_steps)``, about 200 times per run and once at its end.
    record_every : int
        Keep every ``record_every``-th tick in ``RunResult.data`` (the last row is always
        kept).
    observers : sequence of Observer
        Extra observers, called after the recorder, the finiteness guard and the monitor.
    step_timeout : float, optional
        Wall time [s] a tick may take before the run ends with an ``error`` outcome
        (:class:`.watchdog.Watchdog`, in any thread). None: no watchdog.
    step_timeout_exit : bool, optional
        End the process when a call stays blocked in native code past the timeout and its
        grace; None: only when the master runs in the main thread.
    output : Output, optional
        The time-series file: its format, columns and row interval (independent of
        ``record_every``); its metadata default to :func:`describe_columns`.

    A crash verdict or an FMU failure ends the run early with the outcome recorded and
    every row computed so far kept (in the file, closed and valid, and in
    ``RunResult.data``). Errors in the system description raise before anything runs.
    """
    if csv_path is not None:
        if output is not None:
            raise UavCosimError("simulate: give csv_path or output, not both")
        output = Output(Path(csv_path), "csv", every=record_every)
    recorder, writer, watchers = _watchers(
        system, record_every, output, progress, observers, step_timeout, step_timeout_exit
    )
    units = make_units(system)
    started: list[Unit] = []
    try:
        if writer is not None and writer.output.metadata is None:
            writer.output = replace(writer.output, metadata=describe_columns(system))
        system.check_ports({n: u.describe() for n, u in units.items()})
        algorithm = make_algorithm(system, units)
        names = list(system.instances)
        columns = [TIME] + [f"{n}.{o}" for n in names for o in units[n].outputs]
        for n in names:
            units[n].instantiate()
            started.append(units[n])
        for n in names:
            units[n].set_parameters(system.instances[n].parameters)
        for n in names:
            units[n].initialize(system.start_time, system.stop_time)
        info = RunInfo(columns, system.n_steps, system.start_time, system.step, units)
        for w in watchers:
            w.start(info)
        outcome, steps, wall = _run(system, algorithm, names, watchers)
    finally:
        for u in reversed(started):
            u.terminate()
        for u in reversed(started):
            u.free()
        for u in units.values():
            u.unload()
        for w in watchers:
            if isinstance(w, Watchdog):
                w.close()
        units.close()
        if writer is not None:
            writer.close()
    return RunResult(
        outcome=outcome,
        data=recorder.frame(),
        columns=columns,
        order=algorithm.order,
        algorithm=algorithm.name,
        wall_time=wall,
        steps=steps,
        output=replace(writer.output, columns=tuple(writer.columns)) if writer else None,
        rows_written=writer.rows if writer is not None else 0,
        messages={n: list(u.messages) for n, u in units.items()},
    )


def _watchers(
    system: System,
    record_every: int,
    output: Output | None,
    progress: Callable[[int, int], None] | None,
    observers: Sequence[Observer],
    step_timeout: float | None,
    step_timeout_exit: bool | None,
) -> tuple[Recorder, TimeseriesWriter | None, list[Observer]]:
    """The recorder, the file writer and every observer of a run, in calling order."""
    if not isinstance(record_every, int) or isinstance(record_every, bool) or record_every < 1:
        raise UavCosimError(f"record_every must be a positive integer, got {record_every!r}")
    recorder = Recorder(every=record_every)
    writer = TimeseriesWriter(output) if output is not None else None
    watchers: list[Observer] = [recorder, *([writer] if writer else [])]
    watchers += [FiniteGuard(), system.outcome.monitor()]
    if progress is not None:
        watchers.append(Progress(progress))
    watchers.extend(observers)
    if step_timeout is not None:
        flush = writer.close if writer is not None else None
        watchers.append(Watchdog(step_timeout, flush=flush, hard_exit=step_timeout_exit))
    return recorder, writer, watchers


def _run(
    system: System, algorithm: Algorithm, names: list[str], watchers: list[Observer]
) -> tuple[Outcome, int, float]:
    """The ticks: (outcome, last tick, wall time [s]); observers are finished here."""
    t0, h, n_steps = system.start_time, system.step, system.n_steps
    outcome = Outcome()
    k, row = 0, None
    wall0 = _time.perf_counter()
    try:
        algorithm.initialize()
        for k in range(n_steps + 1):
            t = t0 + k * h
            outs = algorithm.read()
            row = [t]
            for n in names:
                row.extend(outs[n])
            verdict = None
            for w in watchers:
                verdict = w.observe(k, t, row)
                if verdict is not None:  # the first verdict ends the run at this tick
                    break
            if verdict is not None:
                outcome = verdict
                break
            if k == n_steps:
                break
            row = None  # the row is complete only once the step to t_(k+1) succeeds
            algorithm.step(t, h)
    except FmuCallError as e:
        outcome = Outcome("error", e.time, str(e))
    except StepTimeout as e:  # the alarm came outside a unit call
        outcome = Outcome("error", t0 + k * h, f"{e} (t={t0 + k * h:.6g} s)")
    except RecordingError as e:  # the file, not the flight, failed: the data is kept
        outcome = Outcome("error", t0 + k * h, str(e))
    wall = _time.perf_counter() - wall0
    for w in watchers:
        try:
            w.finish(outcome, k, row)
        except RecordingError as e:  # the last rows could not be written
            if outcome.status != "error":
                flown = outcome.status + (f": {outcome.reason}" if outcome.reason else "")
                outcome.status, outcome.time = "error", t0 + k * h
                outcome.reason = f"{e} (the flight itself ended {flown})"
    return outcome, k, wall
