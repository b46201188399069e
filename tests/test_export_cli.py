"""uavcosim export / host-env / run --system SSP, as a user runs them."""

from __future__ import annotations

import zipfile

import numpy as np
import pandas as pd
import pytest

from orchestration.build import validate_fmu_file
from orchestration.cli import main

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    assert (
        main(
            [
                "export",
                "--controller",
                "pid",
                "--scenario",
                "paper",
                "--out",
                str(out),
                "--fmu-dir",
                str(fmu_dir),
            ]
        )
        == 0
    )
    return out


def test_export_writes_every_artefact(exported):
    names = {p.name for p in (exported / "fmus").glob("*.fmu")}
    assert names == {"Reference.fmu", "PID.fmu", "FaultInjector.fmu", "QuadrotorPlant.fmu"}
    for p in (exported / "fmus").glob("*.fmu"):
        assert validate_fmu_file(p) == []
    with zipfile.ZipFile(exported / "system.ssp") as z:
        listing = z.namelist()
    assert "SystemStructure.ssd" in listing
    assert sum(n.startswith("resources/") and n.endswith(".fmu") for n in listing) == 4
    assert validate_fmu_file(exported / "closed_loop.fmu") == []
    readme = (exported / "README.md").read_text()
    for word in ("system.ssp", "closed_loop.fmu", "LD_PRELOAD", "PYTHONHOME", "host-env"):
        assert word in readme
    assert "LD_PRELOAD=" in (exported / "env.sh").read_text()


def test_run_system_ssp_flies_like_the_standard_run(exported, fmu_dir, tmp_path):
    a, b = tmp_path / "ssp", tmp_path / "std"
    assert (
        main(
            [
                "run",
                "--system",
                str(exported / "system.ssp"),
                "--stop-time",
                "3",
                "--out",
                str(a),
                "--no-plots",
                "--record",
                "all",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "run",
                "--controller",
                "pid",
                "--scenario",
                "paper",
                "--stop-time",
                "3",
                "--out",
                str(b),
                "--no-plots",
                "--record",
                "all",
                "--fmu-dir",
                str(fmu_dir),
            ]
        )
        == 0
    )
    da, db = pd.read_parquet(a / "timeseries.parquet"), pd.read_parquet(b / "timeseries.parquet")
    assert list(da.columns) == list(db.columns)
    assert np.array_equal(da.to_numpy(), db.to_numpy())


def test_host_env_prints_the_preload(capsys):
    assert main(["host-env"]) == 0
    out = capsys.readouterr().out
    assert "LD_PRELOAD=" in out and "libpython" in out and "PYTHONPATH=" in out


def test_unsupported_ssp_is_a_clear_error(exported, tmp_path, capsys):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(exported / "system.ssp") as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(
                    b"</ssd:Connections>",
                    b"</ssd:Connections>"
                    b'<ssd:SignalDictionaries><ssd:SignalDictionary name="d">'
                    b'<ssd:DictionaryEntry name="e"><ssc:Real/>'
                    b"</ssd:DictionaryEntry></ssd:SignalDictionary>"
                    b"</ssd:SignalDictionaries>",
                    1,
                )
            dst.writestr(item, data)
    assert (
        main(["run", "--system", str(bad), "--stop-time", "1", "--out", str(tmp_path / "r")]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert str(bad) in err and len(err.splitlines()) == 1
    assert "SignalDictionaries: signal dictionaries is not supported" in err
