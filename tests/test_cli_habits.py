"""The FMI user's habits on the command line: --version, info, -q/-v."""

from __future__ import annotations

import json
from importlib import metadata

import pytest

from orchestration.cli import main


def test_version_prints_the_installed_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"uavcosim {metadata.version('uavcosim')}"


@pytest.mark.parametrize("target", ["/nonexistent/x.fmu", "no-such-model"])
def test_info_refuses_an_unknown_target_in_one_line(target, capsys, tmp_path):
    assert main(["info", target, "--fmu-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and target in err and "Traceback" not in err


def test_info_lists_the_contract_ports_and_parameters(fmu_dir, capsys):
    from components.controller_fmu.contract import CONTRACT_UNITS
    from components.controller_fmu.pid import PIDParams

    assert main(["info", "pid", "--fmu-dir", str(fmu_dir), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    by = {v["name"]: v for v in d["variables"]}
    inputs = [v["name"] for v in d["variables"] if v["causality"] == "input"]
    assert d["model"] == "PID" and d["co_simulation"] and len(inputs) == 16
    for name, unit in CONTRACT_UNITS.items():
        assert by[name]["unit"] == unit, name
    assert by["F_max"]["causality"] == "parameter" and by["F_max"]["unit"] == "N"
    assert float(by["F_max"]["start"]) == PIDParams().F_max
    assert main(["info", "PID", "--fmu-dir", str(fmu_dir)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("PID (") and "inputs (16):" in text and "F_max" in text


def test_quiet_run_prints_one_line(fmu_dir, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--fmu-dir", str(fmu_dir), "--step", "0.01", "--stop-time", "0.3"]
    assert main([*argv, "--no-plots", "--out", str(out), "-q"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("outcome: completed, tracking: ")
    assert str(out) in lines[0] and captured.err == ""
