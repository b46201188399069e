"""The project's error types: every message names the file, key, component or time."""

from __future__ import annotations


class UavCosimError(Exception):
    """A user-facing error (bad file, unknown name, bad number, failed FMU call).

    The CLI prints it as one line and exits with status 2.
    """


class SystemFileError(UavCosimError):
    """A malformed system description or scenario file."""


class InputFileError(SystemFileError):
    """A file refused before it is parsed: missing, not a regular file (a directory, a
    FIFO, a device), over a size or nesting limit, or an archive that is no FMU or a zip
    bomb (the limits are in :mod:`orchestration.inputs`)."""


class FmuCallError(UavCosimError):
    """An FMU call failed; carries the instance, the time and the FMU's own messages."""

    def __init__(
        self,
        instance: str,
        function: str,
        time: float,
        status: int,
        messages: list[str] | None = None,
    ):
        self.instance = instance
        self.function = function
        self.time = time
        self.status = status
        self.messages = list(messages or [])
        label = {1: "warning", 2: "discard", 3: "error", 4: "fatal"}.get(status, str(status))
        detail = " | ".join(" ".join(m.split()) for m in self.messages if m.strip())
        super().__init__(
            f"instance {instance!r}: {function} failed ({label}) at t={time:.6g} s"
            + (f": {detail}" if detail else "")
        )


class MetricsError(UavCosimError, ValueError):
    """A result table cannot be evaluated (missing column, too few rows, bad event)."""


class PlotError(UavCosimError, ValueError):
    """A figure cannot be drawn (no run carries the columns it needs)."""
