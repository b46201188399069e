"""Atomic, exclusive results folders.

A run writes into ``<out>.partial/`` and renames it to ``<out>`` when it ends, whatever
its outcome, so a folder named ``<out>`` is always a finished result. The ``.partial``
folder is created exclusively and holds an ``fcntl`` lock for the whole run, so two
writers never share one folder: the second is refused, and a ``.partial`` left by a run
that died (its lock is free) is reported, never taken over silently. An existing
non-empty ``<out>`` is refused unless ``overwrite`` is given; it is then replaced only
once the new result is complete. A run that fails before its first step removes its
``.partial`` folder, so it leaves nothing that looks like a result.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path
from types import TracebackType
from typing import IO

from ..errors import UavCosimError

PARTIAL_SUFFIX = ".partial"
"""Suffix of the folder a run writes into before it is renamed to its final name."""
LOCK_NAME = ".lock"
"""Lock file inside the ``.partial`` folder, held (``flock``) while the run writes."""


class ResultsFolderError(UavCosimError):
    """The results folder cannot be used: it exists, is locked, or is not writable."""


def partial_of(out: Path) -> Path:
    """The ``.partial`` folder of the results folder ``out``."""
    return out.with_name(out.name + PARTIAL_SUFFIX)


def new_run_path(root: Path | str, label: str) -> Path:
    """A free path ``root/<timestamp>-<label>`` (``-2``, ... if it or its ``.partial``
    is taken), not created."""
    from ..results import new_run_path as free_path

    return free_path(root, label, lambda p: p.exists() or partial_of(p).exists())


def _is_nonempty_dir(p: Path) -> bool:
    return p.is_dir() and any(p.iterdir())


def _lock_is_held(partial: Path) -> bool:
    """Whether a live process holds the lock of ``partial`` (False: stale or no lock)."""
    try:
        fh = open(partial / LOCK_NAME, "a")
    except OSError:
        return False
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        fh.close()
    return False


def check_out(out: Path, overwrite: bool = False) -> None:
    """Refuse ``out`` before anything runs: a file, a non-empty folder (unless
    ``overwrite``), a ``.partial`` in use or left by a run that died, an unwritable parent.

    Raises
    ------
    ResultsFolderError
        One line naming the folder.
    """
    if out.exists() and not out.is_dir():
        raise ResultsFolderError(f"--out {out}: exists and is not a folder")
    if _is_nonempty_dir(out) and not overwrite:
        raise ResultsFolderError(
            f"--out {out}: the folder exists and is not empty (give --overwrite to replace it)"
        )
    partial = partial_of(out)
    if partial.exists():
        if _lock_is_held(partial):
            raise ResultsFolderError(f"--out {out}: another run is writing it ({partial})")
        if not overwrite:
            raise ResultsFolderError(
                f"--out {out}: {partial} was left by a run that did not finish; "
                "remove it, or give --overwrite"
            )
    parent = out.parent if str(out.parent) else Path(".")
    probe = parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ResultsFolderError(f"--out {out}: cannot create folders in {probe}")


class ResultsFolder:
    """The ``.partial`` folder of one run, locked while it is written (module doc).

    Use as a context manager: ``path`` is where the run writes; :meth:`commit` renames it
    to ``out`` (replacing an old ``out`` only with ``overwrite``). Leaving the block
    without :meth:`commit` removes the partial folder.
    """

    def __init__(self, out: Path, overwrite: bool = False):
        self.out = Path(out)
        self.overwrite = overwrite
        self.path = partial_of(self.out)
        self._lock: IO[str] | None = None
        self.committed = False

    def __enter__(self) -> ResultsFolder:
        check_out(self.out, self.overwrite)
        if self.path.exists():  # stale, and overwrite was given (check_out)
            shutil.rmtree(self.path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.mkdir()
        except FileExistsError:
            raise ResultsFolderError(
                f"--out {self.out}: another run is writing it ({self.path})"
            ) from None
        except OSError as e:
            raise ResultsFolderError(f"--out {self.out}: {e.strerror or e}") from None
        self._lock = open(self.path / LOCK_NAME, "w")  # held for the run
        fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return self

    def commit(self) -> Path:
        """Rename the partial folder to ``out`` (the old ``out`` goes only after)."""
        old = None
        if self.out.exists():
            if _is_nonempty_dir(self.out) and not self.overwrite:
                raise ResultsFolderError(
                    f"--out {self.out}: created by someone else during the run; "
                    f"the result stays in {self.path}"
                )
            old = self.out.with_name(f"{self.out.name}.old-{os.getpid()}")
            os.replace(self.out, old)
        self._release()
        (self.path / LOCK_NAME).unlink(missing_ok=True)
        os.replace(self.path, self.out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self.committed = True
        return self.out

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing releases the flock
            self._lock = None

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._release()
        if not self.committed:
            shutil.rmtree(self.path, ignore_errors=True)
