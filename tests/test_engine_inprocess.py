"""``--engine in-process``: the components imported from the FMU archives fly bit for bit
as the FMUs do through FMI, and anything but the project's own FMUs is refused."""

from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path

import pytest

from orchestration.app.run import RunRequest, run
from orchestration.cli import main
from orchestration.engine.inprocess import archive_component, in_process_engine
from orchestration.errors import SystemFileError

FAULTS = {
    "name": "faults",
    "events": [
        {"time": 3.0, "target": "rotor2", "action": "loss", "value": 0.4},
        {"time": 4.0, "until": 6.0, "target": "d_y", "action": "add", "value": 1.5},
        {"time": 5.0, "target": "rotor4", "action": "bias", "value": -0.3},
        {"time": 6.5, "target": "mass", "action": "set", "value": 1.4},
    ],
}


def status(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code or 0)


def rewrite(src: Path, dest: Path, change, rename=lambda name: name) -> Path:
    """A copy of the FMU ``src`` with each member's bytes passed through ``change`` and its
    name through ``rename``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for info in zin.infolist():
            data = change(info.filename, zin.read(info.filename))
            info.filename = rename(info.filename)
            zout.writestr(info, data)
    return dest


def test_the_component_comes_from_the_archive(fmu_dir):
    """The class is the one the FMU ships (its unique package), not ``components``'."""
    cls = archive_component(fmu_dir / "QANFTC.fmu")
    with zipfile.ZipFile(fmu_dir / "QANFTC.fmu") as z:
        pkg = z.read("resources/slavemodule.txt").decode().strip().removesuffix("_slave")
    assert cls.__module__ == f"{pkg}.controller_fmu.qanftc" and cls.__name__ == "QANFTC"
    assert sys.modules[cls.__module__].__file__ is not None
    assert "components" not in cls.__module__


@pytest.mark.parametrize("track", ["paper", "realistic"])
def test_a_fault_scenario_flies_bit_for_bit_as_through_fmi(fmu_dir, tmp_path, track):
    scenario = tmp_path / "faults.json"
    scenario.write_text(json.dumps(FAULTS))
    done = {}
    for engine in ("fmi", "in-process"):
        req = RunRequest(
            fmu_dir=fmu_dir,
            scenario=str(scenario),
            track=track,
            step=0.01,
            stop_time=8.0,
            engine=engine,
            out=tmp_path / engine,
            plots=False,
        )
        done[engine] = run(req)
    fmi, inproc = done["fmi"], done["in-process"]
    assert fmi.summary["engine"] == "fmi" and inproc.summary["engine"] == "in-process"
    assert fmi.result.outcome.status == inproc.result.outcome.status
    assert len(fmi.result.data) == 801
    assert fmi.result.data.equals(inproc.result.data)  # every value, bit for bit
    assert fmi.summary["metrics"] == inproc.summary["metrics"]
    assert fmi.summary["fmu_sha256"] == inproc.summary["fmu_sha256"]


@pytest.mark.integration
def test_the_paper_flight_in_process_is_the_stored_reference(fmu_dir):
    """The QANFTC's paper flight, 70 s at 1 ms, matches the FMI reference bit for bit."""
    from orchestration.engine.master import simulate
    from orchestration.scenario import get_scenario, standard_system
    from tests.test_paper_flights_bitwise import REFERENCE, digest

    ref = json.loads(REFERENCE.read_text())["QANFTC-gauss-seidel"]
    system = standard_system(
        fmu_dir / "QANFTC.fmu", fmu_dir, get_scenario("paper"), step=0.001, stop_time=70.0
    )
    frame = simulate(in_process_engine(system)).data
    assert len(frame) == ref["rows"]
    assert digest(frame, ref["columns"]) == ref["sha256"]


def _tampered(fmu_dir: Path, dest: Path) -> Path:
    def change(name: str, data: bytes) -> bytes:
        return data + b"\n# edited\n" if name.endswith("controller_fmu/qanftc.py") else data

    return rewrite(fmu_dir / "QANFTC.fmu", dest, change)


def _foreign(fmu_dir: Path, dest: Path) -> Path:
    """A runnable PythonFMU whose slave module is not one the project names."""

    def change(name: str, data: bytes) -> bytes:
        return b"my_controller_slave\n" if name == "resources/slavemodule.txt" else data

    def rename(name: str) -> str:
        top = name.removeprefix("resources/")
        entry = top.startswith("uavcosim_pid_") and top.endswith("_slave.py") and "/" not in top
        return "resources/my_controller_slave.py" if entry else name

    return rewrite(fmu_dir / "PID.fmu", dest, change, rename)


@pytest.mark.parametrize(
    ("make", "said"),
    [
        (_tampered, "does not hash to its name"),
        (_foreign, "runs the project's own FMUs only"),
        (lambda d, p: p.write_bytes(b"not a zip") and p, "not a readable FMU"),
    ],
    ids=["edited-law", "foreign", "not-an-fmu"],
)
def test_anything_but_a_project_fmu_is_refused_in_one_line(fmu_dir, tmp_path, capsys, make, said):
    fmu = make(fmu_dir, tmp_path / "Ctrl.fmu")
    with pytest.raises(SystemFileError, match=said):
        archive_component(fmu)
    out = tmp_path / "run"
    argv = ["run", "--controller", str(fmu), "--engine", "in-process", "--scenario", "nominal"]
    argv += ["--fmu-dir", str(fmu_dir)]  # the loop's FMUs are built: stderr holds the refusal
    code = status([*argv, "--stop-time", "1", "--no-plots", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    if said != "not a readable FMU":  # fmpy's own check refuses a non-zip first
        assert len(err) == 1 and said in err[0] and str(fmu) in err[0]
    assert not out.exists() and not Path(f"{out}.partial").exists()


def test_the_fmi_engine_still_flies_an_edited_fmu(fmu_dir, tmp_path):
    """The refusal is the in-process engine's: through FMI the edited FMU is an FMU."""
    fmu = _tampered(fmu_dir, tmp_path / "QANFTC.fmu")
    req = RunRequest(
        fmu_dir=fmu_dir,
        controller=str(fmu),
        scenario="nominal",
        step=0.01,
        stop_time=0.5,
        out=tmp_path / "run",
        plots=False,
    )
    assert run(req).result.outcome.status == "completed"


def test_a_campaign_case_flies_alike_on_both_engines(fmu_dir, tmp_path):
    from orchestration.campaign.cases import make_cases
    from orchestration.campaign.spec import load_spec
    from orchestration.campaign.worker import CaseTask, run_case

    over = {"controllers": ["pid"], "n": 1, "step": 0.01, "stop_time": 62.0}
    spec = load_spec("single-rotor", {**over, "engine": "in-process"})
    assert spec.engine == "in-process" and "engine" not in spec.cases_key()
    case = make_cases(spec)[0]
    rows = {}
    for engine in ("fmi", "in-process"):
        task = CaseTask(
            key="k", case_id=case.case_id, controller="pid", fmu="PID", model="PID",
            scenario=case.text, columns={}, track="paper", algorithm="gauss-seidel",
            step=0.01, stop_time=62.0, engine=engine,
        )  # fmt: skip
        work = tmp_path / engine
        work.mkdir()
        rows[engine], _ = run_case(task, fmu_dir, fmu_dir / "PID.fmu", work)
    fmi, inproc = rows["fmi"], rows["in-process"]
    assert fmi["outcome"] in ("completed", "crashed") and fmi.keys() == inproc.keys()
    for k in fmi.keys() - {"sim_time"}:  # every column but the wall time, NaN as NaN
        assert fmi[k] == inproc[k] or (fmi[k] != fmi[k] and inproc[k] != inproc[k]), k


def test_a_spec_with_an_unknown_engine_is_refused_naming_the_key():
    from orchestration.campaign.errors import CampaignSpecError
    from orchestration.campaign.spec import load_spec

    with pytest.raises(CampaignSpecError, match=r"single-rotor.toml: engine: expected one of"):
        load_spec("single-rotor", {"engine": "warp"})


def test_compare_on_the_in_process_engine_gives_the_fmi_flights(fmu_dir, tmp_path):
    import pandas as pd

    runs = {}
    for engine in ("fmi", "in-process"):
        out = tmp_path / engine
        argv = ["compare", "--scenario", "rotor-loss", "--controllers", "pid,sosmc"]
        argv += ["--step", "0.01", "--stop-time", "25", "--engine", engine, "--out", str(out)]
        assert status([*argv, "--fmu-dir", str(fmu_dir), "--workers", "1"]) == 0
        runs[engine] = out
    for ctrl in ("PID", "SOSMC"):
        fmi, inproc = (json.loads((runs[e] / ctrl / "summary.json").read_text()) for e in runs)
        assert (fmi["engine"], inproc["engine"]) == ("fmi", "in-process")
        assert fmi["metrics"] == inproc["metrics"]
        a, b = (pd.read_parquet(runs[e] / ctrl / "timeseries.parquet") for e in runs)
        assert len(a) == 2501 and a.equals(b)


def test_a_campaign_refuses_a_foreign_controller_before_any_flight(fmu_dir, tmp_path):
    from orchestration.campaign.api import run_campaign
    from orchestration.campaign.spec import load_spec

    fmu = _foreign(fmu_dir, tmp_path / "Mine.fmu")
    spec = load_spec("single-rotor", {"controllers": [str(fmu)], "n": 1, "engine": "in-process"})
    out = tmp_path / "campaign"
    with pytest.raises(SystemFileError, match=r"controller .*Mine.fmu.*project's own FMUs only"):
        run_campaign(spec, out, workers=1, progress=False, fmu_dir=fmu_dir, note=lambda m: None)
    assert not out.exists()
