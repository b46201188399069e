"""Results folders (atomic, exclusive), SIGINT/SIGTERM stops and the step watchdog."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from orchestration.app.folders import (
    LOCK_NAME,
    ResultsFolder,
    ResultsFolderError,
    check_out,
    partial_of,
)
from orchestration.engine.master import simulate
from orchestration.engine.observers import RunInfo
from orchestration.engine.watchdog import SignalStop, Watchdog
from orchestration.errors import UavCosimError
from orchestration.system import Connection, Instance, System


def _digest(folder: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.iterdir())
        if p.is_file()
    }


# -- results folders ----------------------------------------------------------------
def test_a_committed_folder_replaces_nothing_until_it_is_complete(tmp_path):
    out = tmp_path / "run"
    with ResultsFolder(out) as f:
        assert f.path == partial_of(out) and f.path.is_dir() and not out.exists()
        (f.path / "a.txt").write_text("first")
        f.commit()
    assert (out / "a.txt").read_text() == "first"
    assert not partial_of(out).exists() and not (out / LOCK_NAME).exists()
    with pytest.raises(ResultsFolderError, match="not empty"):
        ResultsFolder(out).__enter__()
    with ResultsFolder(out, overwrite=True) as f:
        (f.path / "b.txt").write_text("second")
        assert (out / "a.txt").read_text() == "first"  # the old result stays until commit
        f.commit()
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]


def test_a_folder_left_without_commit_is_removed(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError), ResultsFolder(out) as f:
        (f.path / "x").write_text("x")
        raise RuntimeError("failed before the first step")
    assert not out.exists() and not partial_of(out).exists()


def test_two_writers_never_share_a_folder(tmp_path):
    out = tmp_path / "run"
    with ResultsFolder(out):
        with pytest.raises(ResultsFolderError, match="another run is writing"):
            check_out(out)
        with pytest.raises(ResultsFolderError, match="another run is writing"):
            ResultsFolder(out, overwrite=True).__enter__()


def test_a_stale_partial_is_reported_and_replaced_only_with_overwrite(tmp_path):
    out = tmp_path / "run"
    partial_of(out).mkdir()
    (partial_of(out) / "timeseries.csv").write_text("time\n0\n")
    with pytest.raises(ResultsFolderError, match="did not finish"):
        check_out(out)
    with ResultsFolder(out, overwrite=True) as f:
        assert not (f.path / "timeseries.csv").exists()
        f.commit()
    assert out.is_dir()


def test_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ResultsFolderError, match="not a folder"):
        check_out(f)
    assert issubclass(ResultsFolderError, UavCosimError)


# -- engine: watchdog and signal stop (mock FMUs) ------------------------------------
def _chain(mock_fmus, hang_at: float = -1.0, stop: float = 2.0) -> System:
    inst = {
        "clock": Instance("clock", fmu=mock_fmus["Clock"]),
        "p": Instance("p", fmu=mock_fmus["Pass"], parameters={"hang_at": hang_at}),
    }
    return System("chain", inst, [Connection("clock", "y", "p", "u")], step=0.1, stop_time=stop)


def test_the_watchdog_ends_a_blocked_step_and_keeps_the_rows(mock_fmus, tmp_path):
    csv = tmp_path / "ts.csv"
    r = simulate(_chain(mock_fmus, hang_at=0.3), csv_path=csv, step_timeout=1.0)
    assert r.outcome.status == "error"
    assert "step timeout (1 s) exceeded" in r.outcome.reason
    assert "'p'" in r.outcome.reason and "fmi2DoStep" in r.outcome.reason
    # the clock reads 0.3 after the step from 0.2; the pass FMU blocks in the next step
    assert r.outcome.time == pytest.approx(0.3)
    assert list(r.data["time"]) == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert len(csv.read_text().splitlines()) == 1 + 4
    assert signal.getsignal(signal.SIGALRM) is signal.SIG_DFL  # handler restored


def test_the_watchdog_ends_a_blocked_step_in_a_worker_thread(mock_fmus):
    """Off the main thread (a Dask worker's task thread) the alarm is an asynchronous
    exception in the master's thread: same outcome, same rows, no process exit."""
    box: dict = {}

    def fly() -> None:
        box["r"] = simulate(_chain(mock_fmus, hang_at=0.3), step_timeout=1.0)

    th = threading.Thread(target=fly)
    th.start()
    th.join(timeout=60)
    assert not th.is_alive()
    r = box["r"]
    assert r.outcome.status == "error"
    assert "step timeout (1 s) exceeded" in r.outcome.reason and "fmi2DoStep" in r.outcome.reason
    assert r.outcome.time == pytest.approx(0.3)
    assert list(r.data["time"]) == pytest.approx([0.0, 0.1, 0.2, 0.3])
    # the thread goes on healthy: a later run in it completes
    th = threading.Thread(target=lambda: box.update(r2=simulate(_chain(mock_fmus), step_timeout=5)))
    th.start()
    th.join(timeout=60)
    assert box["r2"].outcome.status == "completed"


def test_no_watchdog_alarm_on_a_healthy_run(mock_fmus):
    r = simulate(_chain(mock_fmus), step_timeout=5.0)
    assert r.outcome.status == "completed" and len(r.data) == 21


def test_the_watchdog_refuses_a_non_positive_timeout():
    with pytest.raises(UavCosimError, match="step timeout"):
        Watchdog(0.0)


class _KillAt:
    def __init__(self, k: int, signum: int):
        self.k, self.signum = k, signum

    def start(self, run: RunInfo) -> None:
        pass

    def observe(self, k: int, t: float, row: list[float]) -> None:
        if k == self.k:
            os.kill(os.getpid(), self.signum)

    def finish(self, outcome, k, row) -> None:
        pass


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_run_at_the_next_tick(mock_fmus, signum):
    before = signal.getsignal(signum)
    with SignalStop() as stop:
        r = simulate(_chain(mock_fmus), observers=[_KillAt(5, signum), stop])
    assert signal.getsignal(signum) is before
    assert r.outcome.status == "interrupted"
    assert r.outcome.details["signal"] == signal.Signals(signum).name
    assert r.outcome.time == pytest.approx(0.5)  # the tick at which the signal arrived
    assert len(r.data) == 6 and stop.exit_status == 128 + signum


# -- the CLI, as a user runs it --------------------------------------------------------
def _cli(args, env, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "orchestration.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


@pytest.fixture
def private_tmp(tmp_path):
    d = tmp_path / "tmp"
    d.mkdir()
    return d, {**os.environ, "TMPDIR": str(d)}


def _file_rows(path: Path) -> int:
    """Rows of a time-series file (a Parquet file must be complete, footer and all)."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).num_rows
    return len(path.read_text().splitlines()) - 1


@pytest.mark.parametrize(
    "signum,fmt",
    [(signal.SIGTERM, "parquet"), (signal.SIGINT, "parquet"), (signal.SIGTERM, "csv")],
)
def test_cli_run_interrupted_writes_its_results(fmu_dir, tmp_path, private_tmp, signum, fmt):
    tmp, env = private_tmp
    out = tmp_path / "run"
    args = ["run", "--fmu-dir", str(fmu_dir), "--out", str(out), "--no-plots", "--format", fmt]
    p = _cli([*args, "--step", "0.01", "--stop-time", "600"], env)
    series = partial_of(out) / f"timeseries.{fmt}"
    deadline = time.monotonic() + 120
    while not (series.exists() and series.stat().st_size > 0) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    p.send_signal(signum)
    printed, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signum, err
    assert "Traceback" not in err and "outcome: interrupted" in printed + err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"]["status"] == "interrupted"
    rows = _file_rows(out / f"timeseries.{fmt}")
    assert rows == summary["rows"] == summary["steps"] + 1 >= 2  # every row computed is on disk
    assert not partial_of(out).exists() and list(tmp.iterdir()) == []


def test_cli_run_refuses_an_existing_result_and_leaves_it_untouched(fmu_dir, tmp_path, private_tmp):
    tmp, env = private_tmp
    out = tmp_path / "run"
    args = ["run", "--fmu-dir", str(fmu_dir), "--out", str(out), "--no-plots"]
    first = _cli([*args, "--step", "0.01", "--stop-time", "0.5"], env)
    first.communicate(timeout=300)
    assert first.returncode == 0
    kept = _digest(out)
    second = _cli([*args, "--step", "0.01", "--stop-time", "0.3"], env)
    _, err = second.communicate(timeout=300)
    assert second.returncode == 2
    assert err.strip().count("\n") == 0 and "--overwrite" in err and "Traceback" not in err
    assert _digest(out) == kept and list(tmp.iterdir()) == []
    third = _cli([*args, "--step", "0.01", "--stop-time", "0.3", "--overwrite"], env)
    third.communicate(timeout=300)
    assert third.returncode == 0 and _digest(out) != kept
