"""Campaigns on Dask through the built FMUs: rows equal to ``uavcosim run`` of each case
alone (bit for bit), on a LocalCluster and on a scheduler with workers started apart, an
FMU that fails mid-flight, and a master killed and resumed."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestration.app.run import RunRequest, run
from orchestration.campaign.api import run_campaign
from orchestration.cli import main

ROOT = Path(__file__).resolve().parent.parent
DASK = Path(sys.executable).parent / "dask"
SPEC = """
name = "six"
controllers = [{controllers}]
step = 0.01
stop_time = 4.0
n = {n}
seed = 11
timeseries_interval = 0.05
[dimensions]
rotor_set = ["single", "adjacent", "opposite"]
loe = {{ uniform = [0.3, 0.9] }}
fault_time = {{ uniform = [0.5, 3.0] }}
gust_magnitude = {{ uniform = [0.5, 3.0] }}
gust_direction = {{ uniform = [0.0, 6.283] }}
gust_start = {{ uniform = [0.5, 2.0] }}
gust_duration = 1.0
"""
FAIL_AT = 1.0  # [s] the failing controller raises from this time on


def spec_file(tmp_path: Path, controllers: list[str], n: int = 6) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(SPEC.format(controllers=", ".join(json.dumps(c) for c in controllers), n=n))
    return p


def patched_pid(fmu_dir: Path, dst: Path, tag: str, body: str) -> Path:
    """The project's PID FMU with ``do_step`` replaced by ``body`` (a function
    ``_patched_step(self, t, h)`` that may call ``_step``), its package renamed with ``tag``
    so that it never shares modules with the real PID in one process."""
    with zipfile.ZipFile(fmu_dir / "PID.fmu") as zin, zipfile.ZipFile(dst, "w") as zout:
        entry = zin.read("resources/slavemodule.txt").decode().strip()
        pkg = entry.removesuffix("_slave")
        new = pkg.replace("uavcosim_pid_", f"uavcosim_{tag}_")
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "resources/slavemodule.txt":
                data = f"{new}_slave".encode()
            elif info.filename == f"resources/{entry}.py":
                data = (
                    data.decode().replace(pkg, new)
                    + f"\n_step = PID.do_step\n\n{body}\nPID.do_step = _patched_step\n"
                ).encode()
            zout.writestr(info.filename.replace(pkg, new), data)
    return dst


@pytest.fixture(scope="module")
def failing_fmu(fmu_dir, tmp_path_factory) -> Path:
    """The PID FMU whose slave raises in ``do_step`` from ``FAIL_AT`` on."""
    body = (
        "def _patched_step(self, t, h):\n"
        f"    if t >= {FAIL_AT}:\n"
        "        raise RuntimeError(f'injected failure at t = {t}')\n"
        "    return _step(self, t, h)\n"
    )
    return patched_pid(
        fmu_dir, tmp_path_factory.mktemp("failing") / "FailingPID.fmu", "failingpid", body
    )


def alone(out: Path, case_id: str, controller: str, fmu_dir: Path, tmp: Path):
    """The case flown alone through ``uavcosim run``'s own path: summary and time series."""
    req = RunRequest(
        fmu_dir=fmu_dir,
        scenario=str(out / "cases" / f"{case_id}.toml"),
        controller=controller,
        step=0.01,
        stop_time=4.0,
        track="paper",
        algorithm="gauss-seidel",
        out=tmp / f"{case_id}-{Path(controller).stem}",
        plots=False,
        record=["all"],  # every column, as the campaign keeps them
    )
    done = run(req)
    return done.summary, pd.read_parquet(done.out_dir / "timeseries.parquet").astype(float)


def nanmax(values) -> float:
    a = np.array([np.nan if v is None else v for v in values], dtype=float)
    return float(np.nanmax(a)) if np.isfinite(a).any() else float("nan")


def same(a, b) -> bool:
    return (a == b) or (a != a and (b is None or b != b))  # NaN / None stand for "none"


def assert_row_is_the_run(row: pd.Series, summary: dict, csv: pd.DataFrame) -> None:
    """Every metric column of ``row`` equals the same run's summary exactly."""
    o = summary["outcome"]
    assert row["outcome"] == o["status"] and row["survived"] == (o["status"] == "completed")
    assert same(row["crash_time"], o["time"] if o["status"] == "crashed" else None)
    assert row["error"] == (o["reason"] if o["status"] == "error" else "")
    m = summary["metrics"]
    for a in ("x", "y", "z", "psi"):
        assert same(row[f"eos_{a}"], nanmax(s[a] for s in m["end_of_segment"]["segments"]))
        assert same(row[f"rmse_{a}"], m["tracking"]["overall"][a]["rmse"])
    events = m["recovery"]["events"]
    assert json.loads(row["recovery_times"]) == [
        {"time": e["time"], "recovery_time": e["recovery_time"]} for e in events
    ]
    rec = [e["recovery_time"] for e in events]
    assert same(row["recovery_max"], max(rec) if rec and None not in rec else None)
    assert row["thrust_min"] == m["headline"]["thrust_applied_min"]
    assert row["thrust_max"] == m["headline"]["thrust_applied_max"]
    assert same(row["time_saturated"], m["headline"]["time_saturated"])
    assert same(row["event_peak_max"], m["headline"]["event_peak_inf_max"])
    e2 = sum((csv[f"plant.{a}"] - csv[f"reference.{a}_ref"]) ** 2 for a in ("x", "y", "z"))
    assert row["max_error"] == np.nanmax(np.sqrt(e2.to_numpy()))
    assert row["steps"] == summary["steps"]


def assert_table_is_the_runs(table, out, fmu_dir, tmp, every=None):
    for _, row in table.iterrows():
        summary, csv = alone(out, row["case_id"], row["controller"], fmu_dir, tmp)
        assert_row_is_the_run(row, summary, csv)
        if every:  # the kept time series is the run's, every 5th row and the last
            ts = pd.read_parquet(out / row["timeseries"])
            keep = list(range(0, len(csv), every))
            keep += [len(csv) - 1] if keep[-1] != len(csv) - 1 else []
            pd.testing.assert_frame_equal(ts, csv.iloc[keep].reset_index(drop=True))


def test_a_local_cluster_campaign_equals_each_case_run_alone(
    fmu_dir, failing_fmu, tmp_path, monkeypatch
):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    out = tmp_path / "campaign"
    done = run_campaign(
        spec_file(tmp_path, ["pid", str(failing_fmu)]),
        out,
        workers=2,
        keep_timeseries=True,
        progress=False,
        fmu_dir=fmu_dir,
        recycle_after=4,
    )
    assert sorted(os.listdir(tmp)) == []  # scratch, scheduler and worker folders all gone
    t = pd.read_parquet(out / "cases.parquet")
    assert len(t) == 12 and (done.ran, done.skipped) == (12, 0)
    assert sorted(t["case_id"].unique()) == [f"c000{i}" for i in range(6)]
    assert sorted((out / "cases").iterdir()) == [out / "cases" / f"c000{i}.toml" for i in range(6)]
    pid, bad = t[t["controller"] == "pid"], t[t["controller"] == str(failing_fmu)]
    assert (pid["outcome"] != "error").all() and (bad["outcome"] == "error").all()
    assert bad["error"].str.contains(f"injected failure at t = {FAIL_AT}").all()
    # two worker processes, each replaced after 4 cases: more processes than workers
    assert t["worker_pid"].nunique() > 2 and t["worker_cases"].max() <= 4
    runs = tmp_path / "alone"
    assert_table_is_the_runs(t, out, fmu_dir, runs, every=5)
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["spec"]["n"] == 6 and set(meta["fmu_sha256"]) >= {"QuadrotorPlant", "pid"}
    assert done.spec_info["rerun"]["c0003"].startswith(
        f"uavcosim run --scenario {out / 'cases' / 'c0003.toml'} --controller {{controller}}"
    )


def test_a_case_whose_fmu_hangs_becomes_an_error_row_in_a_worker_thread(fmu_dir, tmp_path):
    """The step timeout reaches a case on a worker's task thread (not the main thread):
    the flight ends with an ``error`` outcome naming the call, and the thread lives on."""
    import threading

    from orchestration.campaign.spec import load_spec
    from orchestration.campaign.worker import CaseTask, run_case

    body = (
        "def _patched_step(self, t, h):\n"
        "    import time\n"
        "    while t >= 0.5:\n"
        "        time.sleep(0.01)\n"
        "    return _step(self, t, h)\n"
    )
    fmu = patched_pid(fmu_dir, tmp_path / "HangingPID.fmu", "hangingpid", body)
    spec = load_spec(spec_file(tmp_path, ["pid"], n=1))
    from orchestration.campaign.cases import make_cases

    case = make_cases(spec)[0]
    task = CaseTask(
        key="k", case_id=case.case_id, controller=str(fmu), fmu="c", model=None,
        scenario=case.text, columns={}, track="paper", algorithm="gauss-seidel",
        step=0.01, stop_time=4.0, step_timeout=1.0,
    )  # fmt: skip
    box: dict = {}
    th = threading.Thread(target=lambda: box.update(r=run_case(task, fmu_dir, fmu, tmp_path)))
    th.start()
    th.join(timeout=120)
    assert not th.is_alive()
    row, _ = box["r"]
    assert row["outcome"] == "error"
    assert "step timeout (1 s) exceeded" in row["error"] and "fmi2DoStep" in row["error"]
    assert row["steps"] == 50  # the rows up to t = 0.5 s were flown


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def test_a_campaign_through_a_scheduler_and_two_separate_workers(fmu_dir, tmp_path, capsys):
    from distributed import Client

    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp")}
    (tmp_path / "tmp").mkdir()
    address = f"tcp://127.0.0.1:{_free_port()}"
    log = open(tmp_path / "dask.log", "w")
    common = dict(env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    procs = [
        subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1]],
            **common,
        )
    ]
    try:
        for name in ("w1", "w2"):
            local = tmp_path / name
            args = [DASK, "worker", address, "--nthreads", "1", "--name", name]
            args += ["--local-directory", str(local), "--no-dashboard"]
            procs.append(subprocess.Popen(args, **common))
        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=90)
            workers = set(c.scheduler_info()["workers"])
        out = tmp_path / "campaign"
        spec = spec_file(tmp_path, ["pid"])
        code = main(
            ["campaign", "--spec", str(spec), "--scheduler", address, "--out", str(out)]
            + ["--fmu-dir", str(fmu_dir), "--no-progress"]
        )
        assert code == 0
        printed = capsys.readouterr()
        t = pd.read_parquet(out / "cases.parquet")
        n = t["outcome"].value_counts()
        assert (
            f"pid: {n.get('completed', 0)} completed, {n.get('crashed', 0)} crashed, 0 error"
            in (printed.out)
        )
        assert f"engine: dask.distributed on {address}" in printed.err
        assert len(t) == 6 and set(t["worker"]) <= workers
        assert_table_is_the_runs(t, out, fmu_dir, tmp_path / "alone")
        for name in ("w1", "w2"):  # the shipment left the workers with the campaign
            assert not list((tmp_path / name).rglob("uavcosim-*"))
    finally:
        _stop(procs)
        log.close()


def test_resume_after_the_master_is_killed_runs_only_the_missing_cases(fmu_dir, tmp_path, capsys):
    out = tmp_path / "campaign"
    spec = spec_file(tmp_path, ["pid"], n=10)
    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp"), "PYTHONPATH": str(ROOT)}
    (tmp_path / "tmp").mkdir()
    cmd = [sys.executable, "-m", "orchestration.cli", "campaign", "--spec", str(spec)]
    cmd += ["--out", str(out), "--workers", "2", "--fmu-dir", str(fmu_dir), "--no-progress"]
    log = open(tmp_path / "master.log", "w")
    master = subprocess.Popen(
        cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "journal").glob("*.parquet"))) < 3:
            assert master.poll() is None, (tmp_path / "master.log").read_text()
            assert time.monotonic() < deadline, "no row written in time"
            time.sleep(0.05)
    finally:
        os.killpg(master.pid, signal.SIGKILL)  # the master and its local workers
        master.wait()
        log.close()
    before = {p.name for p in (out / "journal").glob("*.parquet")}
    assert 3 <= len(before) < 10 and not (out / "cases.parquet").exists()
    kept = pd.concat(pd.read_parquet(p) for p in sorted((out / "journal").glob("*.parquet")))
    assert (
        main(["campaign", "--spec", str(spec), "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 2
    )
    assert "--resume" in capsys.readouterr().err
    args = ["campaign", "--spec", str(spec), "--out", str(out), "--fmu-dir", str(fmu_dir)]
    assert main(args + ["--resume", "--no-progress", "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert f"flew {10 - len(before)} runs" in printed and f"({len(before)} finished before)" in (
        printed
    )
    t = pd.read_parquet(out / "cases.parquet")
    assert sorted(t["case_id"]) == [f"c{i:04d}" for i in range(10)]
    old = t.set_index("case_id").loc[kept["case_id"]]
    assert list(old["wall_time"]) == list(kept["wall_time"])  # not flown again
    assert list(old["worker_pid"]) == list(kept["worker_pid"])
    # a resume with another spec is refused, naming what differs
    assert main(args + ["--resume", "--n", "11"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "differs" in err and " n" in err


def test_an_fmu_that_cannot_start_is_an_error_row(fmu_dir, tmp_path, monkeypatch):
    from orchestration.campaign.cases import make_cases
    from orchestration.campaign.rows import complete
    from orchestration.campaign.spec import load_spec
    from orchestration.campaign.worker import CaseTask, run_case

    # fmpy may leave the process in the unpacked folder when a binary fails to load; the
    # monkeypatch restores this worker's working directory for the tests after this one
    monkeypatch.chdir(Path.cwd())
    broken = tmp_path / "Broken.fmu"  # PID with a binary that cannot load, and its own GUID
    with zipfile.ZipFile(fmu_dir / "PID.fmu") as zin, zipfile.ZipFile(broken, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename.endswith(".so"):
                data = b"not a library"
            elif info.filename == "modelDescription.xml":
                data = re.sub(rb'guid="[^"]*"', b'guid="{broken-pid}"', data)
            zout.writestr(info, data)
    case = make_cases(load_spec(spec_file(tmp_path, ["pid"])))[0]
    task = CaseTask(
        "k", case.case_id, str(broken), "user", None, case.text, case.columns(), "paper",
        "gauss-seidel", 0.01, 4.0,
    )  # fmt: skip
    work = tmp_path / "work"
    work.mkdir()
    flown, frame = run_case(task, fmu_dir, broken, work)
    row = complete({**case.columns(), "controller": str(broken), **flown})
    assert row["outcome"] == "error" and not row["survived"] and frame is None
    assert "Failed to load shared library" in row["error"] and "PID.so" in row["error"]
    assert list(work.iterdir()) == []  # the scenario file written for it is gone
