"""What runs on a Dask worker: the FMU shipment (a worker plugin) and one case as a task.

The master builds the FMUs once and registers an :class:`FmuShipment` holding their bytes
and SHA-256. Dask hands the plugin to every worker that joins, restarted ones included;
each writes the FMUs into its own folder keyed by hash, checks every hash, and points the
worker's temporary files (the FMUs unpacked for each flight) into that folder, which Dask
removes with the worker. A case is flown by :func:`run_case` exactly as ``uavcosim run``
flies its scenario file: the same standard loop, the same master, the same metrics.
"""

from __future__ import annotations

import asyncio
import hashlib
import io
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from distributed.diagnostics.plugin import WorkerPlugin

from ..engine.inprocess import DEFAULT_ENGINE
from ..engine.watchdog import DEFAULT_STEP_TIMEOUT
from ..errors import UavCosimError
from .defaults import RELEASE_WAIT
from .errors import CampaignError
from .rows import complete, metric_columns, outcome_columns

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class FmuFile:
    """One FMU shipped to the workers: file name, SHA-256 (hex) and content."""

    name: str
    sha256: str
    data: bytes = field(repr=False)


@dataclass(frozen=True)
class CaseTask:
    """One (case, controller) flight, as shipped to a worker.

    Attributes
    ----------
    key : str
        The Dask key (unique in the campaign).
    case_id, controller : str
        The case and the controller's label as the spec gives it.
    fmu : str
        The controller's key in the shipment.
    model : str or None
        The project model of the controller (``None``: a user's FMU).
    scenario : str
        The case's scenario file (TOML text).
    columns : dict
        The row's case columns (sampled parameters, seed, step, track, files).
    track, algorithm : str
    step, stop_time : float
        Communication step and stop time [s].
    timeseries_every : int
        Keep every n-th row of the time series (0: keep none).
    step_timeout : float
        Wall time [s] a step may take: the flight then ends with an ``error`` outcome; a
        call stuck in native code ends the worker process (the Nanny restarts it).
    engine : str
        ``fmi`` or ``in-process`` (:mod:`..engine.inprocess`).
    """

    key: str
    case_id: str
    controller: str
    fmu: str
    model: str | None
    scenario: str
    columns: dict[str, Any]
    track: str
    algorithm: str
    step: float
    stop_time: float
    timeseries_every: int = 0
    step_timeout: float = DEFAULT_STEP_TIMEOUT
    engine: str = DEFAULT_ENGINE


def _quiet(log_dir: str) -> None:
    """Send this process's stdout and stderr (FMU and library noise) to a log file."""
    path = Path(log_dir) / f"worker-{os.getpid()}.log"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


class FmuShipment(WorkerPlugin):
    """A Dask worker plugin: the campaign's FMUs, written and checked on every worker.

    Parameters
    ----------
    token : str
        The campaign run's token; the plugin is named ``uavcosim-<token>`` and counts the
        tasks whose key starts with it.
    files : dict of str to FmuFile
        Shipment key -> FMU.
    loop : sequence of str
        Keys of the loop FMUs (reference, injector, plant, sensor): they are linked into
        one folder, the ``fmu_dir`` of the standard loop.
    recycle_after : int, optional
        Replace the worker process by a fresh one after this many cases (the Nanny restarts
        it; pythonfmu leaks memory per flight). ``None``: never.
    log_dir : str, optional
        Redirect the worker's output into ``<log_dir>/worker-<pid>.log``.
    """

    idempotent = False

    def __init__(
        self,
        token: str,
        files: dict[str, FmuFile],
        loop: tuple[str, ...],
        recycle_after: int | None = None,
        log_dir: str | None = None,
    ):
        self.name = f"uavcosim-{token}"
        self.files = files
        self.loop = loop
        self.recycle_after = recycle_after
        self.log_dir = log_dir
        self.count = 0

    def setup(self, worker: Any) -> None:
        if self.log_dir:
            _quiet(self.log_dir)
        self.worker = worker
        self.root = Path(worker.local_directory) / self.name
        self.paths: dict[str, Path] = {}
        for key, f in self.files.items():
            path = self.root / "fmus" / f.sha256 / f.name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(f.data)
            got = hashlib.sha256(path.read_bytes()).hexdigest()
            if got != f.sha256:
                raise CampaignError(
                    f"worker {worker.address}: {f.name} arrived with SHA-256 {got}, "
                    f"expected {f.sha256}"
                )
            self.paths[key] = path
        self.loop_dir = self.root / "loop"
        self.loop_dir.mkdir(parents=True, exist_ok=True)
        for key in self.loop:
            target = self.loop_dir / self.files[key].name
            if not target.exists():
                os.link(self.paths[key], target)
        self.work_dir = self.root / "work"
        (self.root / "tmp").mkdir(exist_ok=True)
        self.work_dir.mkdir(exist_ok=True)
        self._tempdir = tempfile.tempdir
        tempfile.tempdir = str(self.root / "tmp")
        self.recycling = False

    def teardown(self, worker: Any) -> None:
        tempfile.tempdir = getattr(self, "_tempdir", None)
        shutil.rmtree(getattr(self, "root", ""), ignore_errors=True)

    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        """Count this campaign's finished cases; recycle the process after ``recycle_after``."""
        if not (isinstance(key, str) and key.startswith(self.name)):
            return
        if start != "executing" or finish not in ("memory", "error"):
            return
        self.count += 1
        if self.recycle_after and self.count >= self.recycle_after and not self.recycling:
            self.recycling = True
            self.worker.loop.add_callback(self._recycle)

    async def _recycle(self) -> None:
        """Stop taking cases, let the master fetch the last results, leave the cluster,
        and have the Nanny replace this process (it gets this plugin again).

        The status is set first (a paused worker would be resumed by its memory monitor);
        the heartbeat stops before the scheduler forgets the worker (a heartbeat that finds
        it gone closes the Nanny too); the scheduler retires it, so the cases it still
        holds go elsewhere without counting as failures; the Nanny then kills and restarts
        the process, as ``Client.restart_workers`` does.
        """
        from distributed.core import Status

        w = self.worker
        w.status = Status.closing_gracefully  # no new task starts here, none is sent here
        deadline = time.monotonic() + RELEASE_WAIT
        while time.monotonic() < deadline and (
            w.state.executing_count or any(str(k).startswith(self.name) for k in w.data)
        ):
            await asyncio.sleep(0.05)
        w.periodic_callbacks["heartbeat"].stop()
        await w.heartbeat()  # after any heartbeat in flight, before the removal
        await w.scheduler.retire_workers(
            workers=[w.address],
            close_workers=False,
            remove=True,
            stimulus_id=f"{self.name}-recycle-{time.time()}",
        )
        reason = f"{self.name}: recycled after {self.count} cases"
        if w.nanny:
            try:
                async with w.rpc(w.nanny) as nanny:
                    await nanny.restart(reason=reason)  # ends this process
            except OSError:  # the Nanny closed the connection as it stopped us
                pass
        else:
            await w.close(reason=reason)


def _rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def run_case_task(task: CaseTask, plugin: str) -> tuple[dict[str, Any], bytes | None]:
    """The Dask task of one (case, controller): its complete row and its time series.

    Never raises: a failure of the flight or of this worker becomes the row's ``error``.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {**task.columns, "case_id": task.case_id, "controller": task.controller}
    ts = None
    try:
        from distributed import get_worker

        worker = get_worker()
        if plugin not in worker.plugins:
            raise CampaignError(f"worker {worker.address} has no FMUs: see its log")
        ship: FmuShipment = worker.plugins[plugin]  # type: ignore[assignment]
        row.update(worker=worker.address, worker_cases=ship.count + 1)
        flown, frame = run_case(task, ship.loop_dir, ship.paths[task.fmu], ship.work_dir)
        row.update(flown)
        if frame is not None:
            ts = frame_bytes(frame)
    except Exception as e:  # noqa: BLE001 - a case's failure is its row, never the campaign's
        row.update(outcome="error", error=f"{type(e).__name__}: {e}")
    row.update(wall_time=time.perf_counter() - t0, worker_pid=os.getpid(), worker_rss_mb=_rss_mb())
    return complete(row), ts


def run_case(
    task: CaseTask, loop_dir: Path, controller_fmu: Path, work_dir: Path
) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """Fly one case as ``uavcosim run --scenario FILE --controller ...`` does.

    Parameters
    ----------
    task : CaseTask
        The case and the controller.
    loop_dir : pathlib.Path
        Folder of the loop FMUs (reference, injector, plant, sensor).
    controller_fmu : pathlib.Path
        The controller FMU (named as built: its stem selects the track's preset).
    work_dir : pathlib.Path
        Where the scenario file is written for the flight (removed after reading).

    Returns
    -------
    (dict, pandas.DataFrame or None)
        Outcome and metric columns, and the time series kept every
        ``task.timeseries_every`` rows (with the last row), if asked.
    """
    from ..app.controllers import controller_variables
    from ..engine.inprocess import in_process_engine
    from ..engine.master import simulate
    from ..scenario import load_scenario, standard_system

    path = Path(work_dir) / f"{task.case_id}-{os.getpid()}.toml"
    path.write_text(task.scenario, encoding="utf-8")
    try:
        scenario = load_scenario(path)
    finally:
        path.unlink()
    # the system of orchestration.app.run for a scenario file and a controller
    system = standard_system(
        controller_fmu,
        loop_dir,
        scenario,
        step=task.step,
        stop_time=task.stop_time,
        algorithm=task.algorithm,
        track=task.track,
        controller_variables=controller_variables(controller_fmu, task.model),
    )
    try:
        if task.engine == "in-process":
            system = in_process_engine(system)
        result = simulate(system, step_timeout=task.step_timeout, step_timeout_exit=True)
    except UavCosimError as e:  # the FMUs failed before the first step
        return {"outcome": "error", "error": str(e)}, None
    except Exception as e:  # noqa: BLE001 - fmpy raises plain exceptions for a bad binary
        return {"outcome": "error", "error": f"{type(e).__name__}: {e}"}, None
    row = outcome_columns(result, system)
    try:
        row.update(metric_columns(result.data, system))
    except Exception as e:  # noqa: BLE001 - metrics must never lose a flown case
        row["metrics_error"] = f"{type(e).__name__}: {e}"
    frame = None
    if task.timeseries_every:
        n = len(result.data)
        keep = list(range(0, n, task.timeseries_every))
        if n and keep[-1] != n - 1:
            keep.append(n - 1)
        frame = result.data.iloc[keep].reset_index(drop=True)
    return row, frame


def frame_bytes(frame: pd.DataFrame) -> bytes:
    """A time-series frame as Parquet bytes (zstd)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), buf, compression="zstd")
    return buf.getvalue()
