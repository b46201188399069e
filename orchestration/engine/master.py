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
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import FmuCallError, UavCosimError
from .algorithms import Algorithm, make_algorithm
from .observers import FiniteGuard, Observer, Outcome, Progress, Recorder, RunInfo
from .units import Unit, make_units
from .watchdog import StepTimeout, Watchdog

if TYPE_CHECKING:
    import pandas as pd

    from ..system import System

__all__ = ["Outcome", "RunResult", "simulate"]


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
    csv_path: Path | None = None
    messages: dict[str, list[str]] = field(default_factory=dict)  # instance -> FMU log


def simulate(
    system: System,
    csv_path: Path | str | None = None,
    progress: Callable[[int, int], None] | None = None,
    record_every: int = 1,
    observers: Sequence[Observer] = (),
    step_timeout: float | None = None,
    step_timeout_exit: bool | None = None,
) -> RunResult:
    """Run ``system``; stream the outputs to ``csv_path``; return a :class:`RunResult`.

    Parameters
    ----------
    system : System
        A validated system; its ``outcome`` rules supply the run's crash monitor.
    csv_path : path-like, optional
        Where the recorder streams the rows (CSV, chunks of 5000 rows).
    progress : callable, optional
        ``progress(k, n_steps)``, about 200 times per run and once at its end.
    record_every : int
        Record every ``record_every``-th tick (the last row is always kept).
    observers : sequence of Observer
        Extra observers, called after the recorder, the finiteness guard and the monitor.
    step_timeout : float, optional
        Wall time [s] a tick may take before the run ends with an ``error`` outcome
        (:class:`.watchdog.Watchdog`, in any thread). None: no watchdog.
    step_timeout_exit : bool, optional
        End the process when a call stays blocked in native code past the timeout and its
        grace; None: only when the master runs in the main thread.

    A crash verdict or an FMU failure ends the run early with the outcome recorded and
    every row computed so far kept (in the CSV and in ``RunResult.data``). Errors in the
    system description raise before anything runs.
    """
    if not isinstance(record_every, int) or isinstance(record_every, bool) or record_every < 1:
        raise UavCosimError(f"record_every must be a positive integer, got {record_every!r}")
    csv = Path(csv_path) if csv_path is not None else None
    recorder = Recorder(csv, every=record_every)
    watchers: list[Observer] = [recorder, FiniteGuard(), system.outcome.monitor()]
    if progress is not None:
        watchers.append(Progress(progress))
    watchers.extend(observers)
    if step_timeout is not None:
        watchers.append(Watchdog(step_timeout, flush=recorder.flush, hard_exit=step_timeout_exit))
    units = make_units(system)
    started: list[Unit] = []
    try:
        system.check_ports({n: u.describe() for n, u in units.items()})
        algorithm = make_algorithm(system, units)
        names = list(system.instances)
        columns = ["time"] + [f"{n}.{o}" for n in names for o in units[n].outputs]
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
        recorder.close()
    return RunResult(
        outcome=outcome,
        data=recorder.frame(),
        columns=columns,
        order=algorithm.order,
        algorithm=algorithm.name,
        wall_time=wall,
        steps=steps,
        csv_path=csv,
        messages={n: list(u.messages) for n, u in units.items()},
    )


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
    wall = _time.perf_counter() - wall0
    for w in watchers:
        w.finish(outcome, k, row)
    return outcome, k, wall
