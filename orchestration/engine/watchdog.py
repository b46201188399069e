"""A watchdog for unit calls that never return, and a stop on SIGINT/SIGTERM.

Both are observers (:mod:`.observers`). The stop needs the main thread (Python runs signal
handlers there only); elsewhere it does nothing. The watchdog works in any thread.

**Watchdog.** A thread notes the wall time of every tick. When no tick has come for
``timeout`` seconds it raises :class:`StepTimeout` in the thread that runs the master: in
the main thread by sending it ``SIGALRM`` (whose handler raises), in any other thread (a
Dask worker's, for instance) as an asynchronous exception (``PyThreadState_SetAsyncExc``).
A pythonfmu FMU runs its slave in this process's interpreter, so the exception surfaces
inside the blocked call: the FMU returns ``fmi2Fatal`` and the master records an ``error``
outcome naming the instance, the call and the time, with every row computed so far.
Limits: an asynchronous exception waits for the thread's next Python instruction, so it
does not cut a ``time.sleep`` short as the signal does; a call blocked in native code that
never returns to the interpreter cannot be interrupted at all. After a further ``grace``
seconds the thread flushes the recorded rows, prints one line, removes the run's
temporary folders and ends the process with status 1 (``os._exit``: no summary is
written); with ``hard_exit=False`` (the default outside the main thread) it only prints.

**Stop.** SIGINT and SIGTERM set a flag; the run ends at the next tick with outcome
``interrupted`` (its time and the signal), every row kept, every unit freed. A second
SIGINT aborts at once: it removes the run's temporary folders and ends the process with
``128 + SIGINT`` (``os._exit``).
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from ..errors import UavCosimError
from .observers import Outcome, RunInfo

DEFAULT_STEP_TIMEOUT = 60.0
"""Default wall time [s] a tick may take before the watchdog ends the run."""
DEFAULT_GRACE = 10.0
"""Wall time [s] after the alarm before the watchdog ends a process stuck in native code."""


class StepTimeout(UavCosimError):
    """No tick within the watchdog's timeout (raised in the master's thread)."""

    def __init__(self, message: str = "no step finished within the step timeout"):
        super().__init__(message)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _temp_dirs(run: RunInfo | None) -> list[str]:
    units: Any = run.units if run is not None else None
    dirs = getattr(units, "temp_dirs", None)
    return list(dirs()) if callable(dirs) else []


class Watchdog:
    """Ends a run whose tick takes longer than ``timeout`` [s] (module doc)."""

    def __init__(
        self,
        timeout: float = DEFAULT_STEP_TIMEOUT,
        grace: float = DEFAULT_GRACE,
        flush: Callable[[], None] | None = None,
        hard_exit: bool | None = None,
    ):
        if not timeout > 0.0:
            raise UavCosimError(f"step timeout must be > 0 s, got {timeout!r}")
        self.timeout = float(timeout)
        self.grace = float(grace)
        self.flush = flush
        self.hard_exit = hard_exit  # None: only when the master runs in the main thread
        self.fired = False
        self._last = time.monotonic()
        self._stop = threading.Event()
        self._lock = threading.Lock()  # no alarm once close() has begun
        self._thread: threading.Thread | None = None
        self._target: int | None = None  # the master's thread, if not the main thread
        self._old: Any = None
        self._run: RunInfo | None = None

    def start(self, run: RunInfo) -> None:
        self._run = run
        self._last = time.monotonic()
        if _main_thread():
            self._old = signal.signal(signal.SIGALRM, self._alarm)
        else:
            self._target = threading.get_ident()
        if self.hard_exit is None:
            self.hard_exit = self._target is None
        self._thread = threading.Thread(target=self._watch, name="uavcosim-watchdog", daemon=True)
        self._thread.start()

    def _alarm(self, signum: int, frame: Any) -> None:
        raise StepTimeout(f"no step finished within the step timeout of {self.timeout:g} s")

    def _watch(self) -> None:
        main = threading.main_thread().ident
        poll = min(1.0, self.timeout / 4.0)
        while not self._stop.wait(poll):
            idle = time.monotonic() - self._last
            if not self.fired and idle > self.timeout:
                with self._lock:
                    if self._stop.is_set():
                        return
                    self.fired = True
                    if self._target is not None:
                        _raise_in(self._target, StepTimeout)
                    elif main is not None:
                        signal.pthread_kill(main, signal.SIGALRM)
            elif self.fired and idle > self.timeout + self.grace:
                self._hard_stop()
                return

    def _hard_stop(self) -> None:
        if not self.hard_exit:
            sys.stderr.write(
                f"uavcosim: a unit call blocked in native code for more than "
                f"{self.timeout + self.grace:g} s; its thread cannot be stopped\n"
            )
            sys.stderr.flush()
            return
        if self.flush is not None:
            try:
                self.flush()
            except Exception:  # noqa: BLE001 - the process ends whatever the flush says
                pass
        for d in _temp_dirs(self._run):
            shutil.rmtree(d, ignore_errors=True)
        sys.stderr.write(
            f"uavcosim: a unit call blocked in native code for more than "
            f"{self.timeout + self.grace:g} s; rows so far are flushed, no summary written\n"
        )
        sys.stderr.flush()
        os._exit(1)

    def observe(self, k: int, t: float, row: list[float]) -> None:
        self._last = time.monotonic()

    def finish(self, outcome: Outcome, k: int, row: list[float] | None) -> None:
        self.close()
        if self.fired and outcome.status == "error":
            outcome.reason = f"step timeout ({self.timeout:g} s) exceeded: {outcome.reason}"

    def close(self) -> None:
        """Stop the thread and restore the SIGALRM handler (idempotent)."""
        with self._lock:
            self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._old is not None:
            signal.signal(signal.SIGALRM, self._old)
            self._old = None


def _raise_in(thread_id: int, exc: type[BaseException]) -> None:
    """Raise ``exc`` in the thread ``thread_id`` at its next Python instruction."""
    import ctypes

    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id), ctypes.py_object(exc))


class SignalStop:
    """Ends a run at the next tick on SIGINT or SIGTERM; a second SIGINT aborts (module doc).

    Install with ``with SignalStop() as stop:`` around the run (main thread only; elsewhere
    it does nothing) and pass it to the master as an observer.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}
        self._run: RunInfo | None = None

    def __enter__(self) -> SignalStop:
        if _main_thread():
            for s in self.SIGNALS:
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, old in self._old.items():
            signal.signal(s, old)
        self._old.clear()

    @property
    def exit_status(self) -> int | None:
        """``128 + signal`` once a signal arrived, else None."""
        return None if self.signum is None else 128 + self.signum

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None and signum == signal.SIGINT:
            for d in _temp_dirs(self._run):
                shutil.rmtree(d, ignore_errors=True)
            os.write(2, b"uavcosim: interrupted again, aborting\n")
            os._exit(128 + signum)
        if self.signum is None:
            self.signum = signum

    def start(self, run: RunInfo) -> None:
        self._run = run

    def observe(self, k: int, t: float, row: list[float]) -> Outcome | None:
        if self.signum is None:
            return None
        name = signal.Signals(self.signum).name
        return Outcome("interrupted", t, f"{name} received", {"signal": name})

    def finish(self, outcome: Outcome, k: int, row: list[float] | None) -> None:
        self._run = None
