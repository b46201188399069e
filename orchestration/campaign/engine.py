"""The Dask engine: a cluster, the FMUs shipped once, one task per (case, controller).

By default a ``LocalCluster`` of single-threaded worker processes (pythonfmu FMUs share one
interpreter per process, so threads would give nothing); with ``scheduler`` the client joins
an existing cluster. The master keeps a bounded window of tasks submitted ahead of the
workers and hands every finished row to a callback at once, in completion order.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .defaults import (
    CONNECT_TIMEOUT,
    IN_FLIGHT_PER_THREAD,
    LOST_WORKER_TIMEOUT,
    MIN_IN_FLIGHT,
    REFRESH,
    WORKER_SATURATION,
    WORKER_WAIT,
)
from .errors import CampaignError
from .progress import CampaignProgress
from .rows import complete
from .worker import CaseTask, FmuShipment, run_case_task

OnRow = Callable[[dict[str, Any], bytes | None], None]


@contextmanager
def cluster_client(
    workers: int, scheduler: str | None, scratch: Path | None = None
) -> Iterator[Any]:
    """A ``distributed.Client``: of a new LocalCluster of ``workers`` single-threaded
    processes (scratch space in ``scratch``), or connected to ``scheduler``.

    Raises
    ------
    CampaignError
        The scheduler cannot be reached or offers no worker in time.
    """
    import dask
    from distributed import Client, LocalCluster

    cluster = None
    config: dict[str, Any] = {
        "distributed.scheduler.worker-saturation": WORKER_SATURATION,
        # a recycled worker is replaced by its Nanny; the cluster must not give up on it
        "distributed.deploy.lost-worker-timeout": LOST_WORKER_TIMEOUT,
    }
    if scratch:  # the scheduler's and the nannies' scratch space too
        config["temporary-directory"] = str(scratch)
    with dask.config.set(config if not scheduler else {}):
        if scheduler:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as e:
                raise CampaignError(f"--scheduler {scheduler}: cannot connect: {e}") from None
        else:
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                local_directory=str(scratch) if scratch else None,
                silence_logs=logging.CRITICAL,  # recycled workers make the Nanny log errors
            )
            client = Client(cluster)
        try:
            if scheduler:
                try:
                    client.wait_for_workers(1, timeout=WORKER_WAIT)
                except TimeoutError:
                    raise CampaignError(
                        f"--scheduler {scheduler}: no worker joined within {WORKER_WAIT:g} s"
                    ) from None
            yield client
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def dashboard_link(client: Any) -> str | None:
    """The scheduler's dashboard address, or ``None`` when it serves none."""
    try:
        link = client.dashboard_link
    except (KeyError, AttributeError, OSError):
        return None
    return link or None


def ship(client: Any, shipment: FmuShipment) -> None:
    """Register the FMU shipment on every worker (and on those that join later).

    Raises
    ------
    CampaignError
        A worker could not write or verify the FMUs.
    """
    try:
        client.register_plugin(shipment)
    except CampaignError:
        raise
    except Exception as e:  # noqa: BLE001 - whatever a worker raised, the campaign stops here
        raise CampaignError(f"shipping the FMUs to the workers failed: {e}") from None


def unship(client: Any, shipment: FmuShipment) -> None:
    """Remove the shipment (and its worker folders) from a cluster that outlives us."""
    try:
        client.unregister_worker_plugin(shipment.name)
    except Exception:  # noqa: BLE001 - best effort on a cluster we do not own
        pass


def _failed(task: CaseTask, e: BaseException) -> dict[str, Any]:
    """The row of a task that never returned one (its worker died, it was lost)."""
    return complete(
        {
            **task.columns,
            "case_id": task.case_id,
            "controller": task.controller,
            "outcome": "error",
            "error": f"{type(e).__name__}: {e}",
        }
    )


def _threads(client: Any) -> int:
    return max(1, sum(client.nthreads().values()))


def _running(client: Any, prefix: str) -> int:
    return sum(
        1 for keys in client.processing().values() for k in keys if str(k).startswith(prefix)
    )


def run_tasks(
    client: Any,
    tasks: list[CaseTask],
    plugin: str,
    on_row: OnRow,
    progress: CampaignProgress | None = None,
) -> None:
    """Run every task; ``on_row(row, timeseries)`` as each one ends (never raises for a
    case: a task that fails or is lost becomes an ``error`` row)."""
    from distributed import wait

    todo = deque(tasks)
    flying: dict[Any, CaseTask] = {}
    threads = _threads(client)

    def submit() -> None:
        while todo and len(flying) < max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * threads):
            t = todo.popleft()
            flying[client.submit(run_case_task, t, plugin, key=t.key, pure=False)] = t

    try:
        submit()
        while flying:
            try:
                done = wait(list(flying), timeout=REFRESH, return_when="FIRST_COMPLETED").done
            except TimeoutError:
                done = set()
            for fut in done:
                task = flying.pop(fut)
                try:
                    row, ts = fut.result()
                except Exception as e:  # noqa: BLE001 - a lost task is an error row
                    row, ts = _failed(task, e), None
                fut.release()
                on_row(row, ts)
            threads = _threads(client)
            if progress is not None:
                progress.set_running(_running(client, plugin))
            submit()
    finally:
        for fut in flying:
            fut.cancel()
