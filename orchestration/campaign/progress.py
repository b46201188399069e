"""The campaign's progress bar (tqdm, on stderr): done, crashed, failed, running, rate, ETA."""

from __future__ import annotations

import sys
from typing import Any


class CampaignProgress:
    """Counts the finished rows of a campaign and shows them in a tqdm bar.

    Parameters
    ----------
    total : int
        Rows of the whole campaign (cases x controllers).
    done : int
        Rows already finished (a resumed campaign); the rate counts only the new ones.
    enabled : bool
        Draw the bar; the counts are kept either way. On a terminal the bar redraws in
        place; elsewhere (a log file) it writes a line at most every 30 s.
    """

    def __init__(self, total: int, done: int = 0, enabled: bool = True):
        from tqdm import tqdm

        self.crashed = 0
        self.failed = 0
        self.running = 0
        tty = sys.stderr.isatty()
        self.bar: Any = tqdm(
            total=total,
            initial=done,
            desc="campaign",
            unit="run",
            file=sys.stderr,
            disable=not enabled,
            dynamic_ncols=tty,
            mininterval=0.5 if tty else 30.0,
            ascii=not tty,
        )

    def finished(self, outcome: str) -> None:
        """One more row, with its outcome."""
        self.crashed += outcome == "crashed"
        self.failed += outcome == "error"
        self.bar.update(1)
        self._postfix()

    def set_running(self, n: int) -> None:
        """Cases executing right now."""
        if n != self.running:
            self.running = n
            self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix(
            done=self.bar.n,
            crashed=self.crashed,
            failed=self.failed,
            running=self.running,
            refresh=False,  # redrawn by tqdm at its own pace
        )

    def close(self) -> None:
        self.bar.close()
