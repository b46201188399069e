"""A clean exit every time and flat memory over many runs in one process.

pythonfmu 0.7.0's binary mishandles Python references (``components/common/fmi_slave.py``)
and destroys its interpreter state in the wrong order at process exit
(``orchestration/engine/units.py``). These tests pin the repairs: exact reference counts
after a failed call, no ``sys.path`` or object growth over repeated runs (instances are
reused through ``fmi2Reset``), a failed instance never called again, the exit-time state
reset, and CLI runs that all exit with status 0. RSS over thousands of runs is measured by
``benchmarks/soak_memory.py`` and 500 CLI exits by ``benchmarks/exit_status.py``.
"""

from __future__ import annotations

import gc
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestration.engine import units as U
from orchestration.system import Instance, System

ROOT = Path(__file__).resolve().parent.parent
CLI_RUNS = int(os.environ.get("UAVCOSIM_EXIT_TEST_RUNS", "16"))


def _slave(cls=None, **kwargs):
    from components.reference_fmu.slave import Reference

    return (cls or Reference)(instance_name="probe", **kwargs)


def _short_loop(fmu_dir: Path, stop: float = 0.05) -> System:
    from orchestration.registry import CONTROLLERS, MODELS
    from orchestration.scenario import get_scenario, standard_system

    ctrl = MODELS[CONTROLLERS["qanftc"]].fmu_file
    return standard_system(
        fmu_dir / ctrl, fmu_dir, get_scenario("paper"), step=0.01, stop_time=stop
    )


def _live(cls_name: str) -> int:
    gc.collect()
    return sum(type(o).__name__ == cls_name for o in gc.get_objects())


# -- the slave's repairs (no FMU) ------------------------------------------------------
def test_an_exception_leaving_a_binary_entry_adds_the_references_pythonfmu_releases():
    s = _slave()
    before = [sys.getrefcount(o) for o in (s, type(s), s.log_queue)]
    with pytest.raises(TypeError):
        s.get_real([0])  # what fmi2GetReal on a String (vr 0: schedule) runs
    after = [sys.getrefcount(o) for o in (s, type(s), s.log_queue)]
    assert [a - b for a, b in zip(after, before)] == [1, 1, 1]
    s.do_step(0.0, 0.01)  # a call that returns adds nothing
    assert [sys.getrefcount(o) for o in (s, type(s), s.log_queue)] == after


def test_nested_entries_add_the_references_once():
    from components.reference_fmu.slave import Reference

    class Nested(Reference):
        def do_step(self, current_time, step_size):
            return self.get_real([0])  # an entry inside an entry; vr 0 is a String

    s = _slave(Nested)
    before = sys.getrefcount(s)
    with pytest.raises(TypeError):
        s.do_step(0.0, 0.01)
    assert sys.getrefcount(s) - before == 1


def test_a_slave_not_made_by_the_binary_leaves_sys_path_alone(tmp_path):
    path = list(sys.path)
    _slave(resources=str(tmp_path))  # the builder's way: no slavemodule.txt
    sys.path.insert(0, str(tmp_path))
    try:
        _slave(resources=str(tmp_path))  # at sys.path[0], but no slavemodule.txt
        assert sys.path[0] == str(tmp_path)
    finally:
        sys.path.remove(str(tmp_path))
    assert sys.path == path


# -- through the FMUs -------------------------------------------------------------------
def test_repeated_runs_reuse_instances_and_leave_nothing_behind(fmu_dir):
    from orchestration.engine.master import simulate

    system = _short_loop(fmu_dir)
    first = simulate(system)
    for _ in range(3):  # warm up: pools, caches
        simulate(system)
    gc.collect()
    path, pooled, objects = len(sys.path), U.pooled_instances(), len(gc.get_objects())
    for _ in range(15):
        r = simulate(system)
        assert r.data.equals(first.data)  # a reset instance flies like a new one, bit for bit
    gc.collect()
    assert len(sys.path) == path
    assert U.pooled_instances() == pooled >= len(system.instances)
    # before the repair every run left ~1500 objects behind (the pinned slaves)
    assert len(gc.get_objects()) - objects < 300


def test_a_failed_pythonfmu_instance_is_never_called_again(mock_fmus, monkeypatch):
    from orchestration.engine.master import simulate

    inst = {
        "src": Instance("src", fmu=mock_fmus["Clock"]),
        "bad": Instance("bad", fmu=mock_fmus["Pass"]),  # unconnected: keeps its input
    }
    system = System("fail", inst, [], step=0.1, stop_time=1.0)
    failed = len(U._FAILED)
    orig = U.FmuUnit.initialize

    def init_bad(self, t0, stop):
        orig(self, t0, stop)
        if self.name == "bad":
            self.input_setter([self.inputs.index("u")])([-5.0])

    monkeypatch.setattr(U.FmuUnit, "initialize", init_bad)
    r = simulate(system)
    assert r.outcome.status == "error" and "mock failure" in r.outcome.reason
    assert len(U._FAILED) == failed + 1
    gc.collect()  # pythonfmu released the slave's references: nothing may touch it now
    monkeypatch.setattr(U.FmuUnit, "initialize", orig)
    assert simulate(system).outcome.status == "completed"
    assert len(U._FAILED) == failed + 1


def test_a_host_that_frees_a_failed_project_fmu_frees_it_exactly(fmu_dir, tmp_path):
    """Another FMI host (plain fmpy here) frees an instance after a failed call: the
    slave's repair makes that release exact, neither a leak nor a double release."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    path = fmu_dir / "Reference.fmu"
    md = read_model_description(str(path))
    unzip = extract(str(path), unzipdir=str(tmp_path / "ref"))
    before = _live("Reference")
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="host_failing",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.getReal([0])  # vr 0 is a String: the slave raises inside the binary
    assert _live("Reference") == before + 1
    fmu.freeInstance()
    assert _live("Reference") == before  # freed: neither leaked nor released twice
    gc.collect()


def test_the_master_keeps_a_failed_project_fmu_and_never_reuses_it(fmu_dir):
    """The master does not free a failed pythonfmu instance, the project's included: a
    slave can raise outside the repaired methods, and a second release would crash."""
    from orchestration.errors import FmuCallError

    failed, pooled = len(U._FAILED), U.pooled_instances()
    u = U.FmuUnit("ref_failing", fmu_dir / "Reference.fmu")
    u.instantiate()
    u.initialize(0.0, 1.0)
    with pytest.raises(FmuCallError):
        u._call("getReal", [0])
    u.terminate()
    u.free()
    u.unload()
    assert len(U._FAILED) == failed + 1 and U.pooled_instances() == pooled
    gc.collect()  # nothing released twice
    v = U.FmuUnit("ref_failing", fmu_dir / "Reference.fmu")
    v.instantiate()  # a new instance, not the failed one
    assert v.slave is not U._FAILED[-1].slave
    v.initialize(0.0, 1.0)
    v.terminate()
    v.free()
    v.unload()


def test_a_percent_sign_in_a_pythonfmu_message_is_text(fmu_dir):
    """pythonfmu passes its messages as printf formats; through fmpy's formatting proxy
    this schedule's error message crashed the process (SIGSEGV)."""
    from orchestration.errors import FmuCallError

    u = U.FmuUnit("ref_percent", fmu_dir / "Reference.fmu")
    u.instantiate()
    try:
        u.set_parameters({"schedule": '[["%s%s%s%s%n"]]'})
        with pytest.raises(FmuCallError, match="%s%s%s%s%n"):
            u.initialize(0.0, 1.0)
    finally:
        u.terminate()
        u.free()
        u.unload()


def test_a_failed_call_then_free_in_a_foreign_host_is_exact(fmu_dir):
    """fmpy alone (as any host): a Python exception in the slave, then fmi2FreeInstance.
    Without the repair the slave would be released twice."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    path = fmu_dir / "Reference.fmu"
    md = read_model_description(str(path))
    not_real = next(v.valueReference for v in md.modelVariables if v.type != "Real")
    before = _live("Reference")
    unzip = extract(str(path))
    try:
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="foreign",
        )
        fmu.instantiate()
        with pytest.raises(FMICallException):
            fmu.getReal([not_real])
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    assert _live("Reference") == before  # freed: neither leaked nor released twice


def test_the_entry_namespace_keeps_its_references(fmu_dir):
    with zipfile.ZipFile(fmu_dir / "Sensor.fmu") as z:
        entry = z.read("resources/slavemodule.txt").decode().strip()
    counts = []
    for i in range(12):  # new names: new instances, each one fmi2Instantiate
        u = U.FmuUnit(f"sensor{i}", fmu_dir / "Sensor.fmu")
        u.instantiate()
        if i == 0:
            counts.append(sys.getrefcount(sys.modules[entry].__dict__))
        u.free()
        u.unload()
    assert sys.getrefcount(sys.modules[entry].__dict__) >= counts[0]


def test_pythonfmu_state_is_reset_before_exit(fmu_dir):
    u = U.FmuUnit("ref_exit", fmu_dir / "Reference.fmu")
    u.instantiate()
    u.initialize(0.0, 1.0)
    u.terminate()
    u.free()
    u.unload()
    if sys.platform.startswith("linux"):
        assert U._reset_pythonfmu_states() >= 1  # found and reset while valid
    again = U.FmuUnit("ref_exit", fmu_dir / "Reference.fmu")  # and usable afterwards
    again.instantiate()
    again.initialize(0.0, 1.0)
    assert again.get_outputs() == [6.0, 6.0, 6.0, 0.5]
    again.terminate()
    again.free()
    again.unload()


def test_cli_runs_all_exit_with_status_0(fmu_dir, tmp_path):
    """Short flights, half of them with figures, each its own process (the benchmark
    runs 500 of them)."""
    out = tmp_path / "exit.json"
    p = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "exit_status.py"),
            "--runs",
            str(CLI_RUNS),
            "--jobs",
            "2",
            "--stop-time",
            "1",
            "--fmu-dir",
            str(fmu_dir),
            "--out",
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    result = json.loads(out.read_text())
    assert result["statuses"] == {"0": CLI_RUNS}, p.stderr[-3000:]
    assert result["summaries_missing"] == 0
    assert p.returncode == 0
