"""The time-series file of a run: Parquet with units, CSV with ``columns.json``, ``--record``,
``--output-interval``, and metrics that do not depend on what is recorded."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from components.common.component import Component, param
from components.controller_fmu.ports import CONTROLLER_OUTPUTS
from components.plant_fmu.ports import DISTURBANCES, PLANT_OUTPUTS, ROTOR_THRUSTS
from components.reference_fmu.ports import REFERENCE_OUTPUTS
from orchestration.app.folders import partial_of
from orchestration.app.run import RunRequest, run
from orchestration.cli import main
from orchestration.engine.master import simulate
from orchestration.engine.observers import COLUMNS_FILE, Output, RunInfo, TimeseriesWriter
from orchestration.system import Connection, Instance, System

SHORT = ("--stop-time", "2", "--step", "0.01", "--no-plots")  # 201 rows, QANFTC on paper
N_ROWS = 201


def fly(fmu_dir: Path, out: Path, **kw) -> tuple[dict, pd.DataFrame, Path]:
    """A short flight through ``uavcosim run``'s path: summary, full-rate data, folder."""
    req = RunRequest(fmu_dir=fmu_dir, step=0.01, stop_time=2.0, out=out, plots=False, **kw)
    done = run(req)
    return done.summary, done.result.data, done.out_dir


def declared(fmu_dir: Path) -> dict[str, dict[str, str]]:
    """Oracle: unit and description of every output, read from each FMU with fmpy."""
    from fmpy import read_model_description

    out = {}
    for inst, fmu in (
        ("reference", "Reference"),
        ("controller", "QANFTC"),
        ("injector", "FaultInjector"),
        ("plant", "QuadrotorPlant"),
    ):
        md = read_model_description(str(fmu_dir / f"{fmu}.fmu"))
        for v in md.modelVariables:
            if v.causality == "output":
                out[f"{inst}.{v.name}"] = {"unit": v.unit or "", "description": v.description}
    return out


def status(argv: list[str]) -> int:
    """The exit status of ``uavcosim ARGV`` (argparse's refusals exit by SystemExit)."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code or 0)


def one_line_error(capsys, text: str) -> None:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and text in err and "Traceback" not in err, err


# -- Parquet and CSV ------------------------------------------------------------------
def test_parquet_holds_the_recorded_rows_exactly_with_units_in_the_schema(fmu_dir, tmp_path):
    summary, data, out = fly(fmu_dir, tmp_path / "run")
    path = out / "timeseries.parquet"
    assert summary["files"] == {"timeseries": "timeseries.parquet", "summary": "summary.json"}
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.parquet"]
    table = pq.read_table(path)
    df = table.to_pandas()
    assert list(df.columns) == summary["timeseries"]["columns"] and len(df) == N_ROWS
    assert np.array_equal(df.to_numpy(), data[list(df.columns)].to_numpy())  # lossless
    assert all(str(f.type) == "double" for f in table.schema)
    oracle = declared(fmu_dir)
    for field in table.schema:
        meta = {k.decode(): v.decode() for k, v in field.metadata.items()}
        if field.name == "time":
            assert meta["unit"] == "s"
        else:
            assert meta == oracle[field.name], field.name
    units = {f.name: f.metadata[b"unit"].decode() for f in table.schema}
    assert units["plant.x"] == "m" and units["plant.phi"] == "rad" and units["plant.p"] == "rad/s"
    assert units["controller.u4"] == "N.m" and units["injector.mass"] == "kg"
    assert units["plant.F1_applied"] == "N" and units["reference.psi_ref"] == "rad"
    assert pq.ParquetFile(path).metadata.row_group(0).column(1).compression == "ZSTD"


def test_csv_carries_its_units_in_columns_json(fmu_dir, tmp_path):
    summary, data, out = fly(fmu_dir, tmp_path / "run", timeseries_format="csv")
    assert summary["files"] == {
        "timeseries": "timeseries.csv",
        "columns": "columns.json",
        "summary": "summary.json",
    }
    assert not (out / "timeseries.parquet").exists()
    df = pd.read_csv(out / "timeseries.csv")
    assert len(df) == N_ROWS == summary["rows"]
    assert np.array_equal(df.to_numpy(), data[list(df.columns)].to_numpy())  # 17 digits: exact
    columns = json.loads((out / COLUMNS_FILE).read_text())
    assert list(columns) == list(df.columns) == summary["timeseries"]["columns"]
    oracle = declared(fmu_dir)
    assert columns["time"]["unit"] == "s"
    assert all(columns[c] == oracle[c] for c in df.columns if c != "time")


def test_the_cli_format_option_chooses_the_file(fmu_dir, tmp_path):
    for fmt in ("csv", "parquet"):
        out = tmp_path / fmt
        argv = ["run", *SHORT, "--fmu-dir", str(fmu_dir), "--out", str(out), "-q"]
        assert main([*argv, "--format", fmt]) == 0
        assert (out / f"timeseries.{fmt}").is_file()
        assert (out / COLUMNS_FILE).exists() == (fmt == "csv")


# -- what is recorded ------------------------------------------------------------------
def test_the_default_records_the_flight_but_not_the_controller_diagnostics(fmu_dir, tmp_path):
    summary, data, _ = fly(fmu_dir, tmp_path / "run")
    cols = summary["timeseries"]["columns"]
    diag = [c for c in data.columns if c.startswith("controller.diag.")]
    assert len(diag) > 40  # the QANFTC has them, in memory
    assert not any(c.startswith("controller.diag.") for c in cols)
    expected = (
        ["time"]
        + [f"reference.{o}" for o in REFERENCE_OUTPUTS]
        + [f"controller.{o}" for o in CONTROLLER_OUTPUTS]  # the commands
        + [f"injector.{o}" for o in (*DISTURBANCES, "mass")]
        + [f"plant.{o}" for o in PLANT_OUTPUTS]  # states, applied thrusts, ground contact
    )
    assert cols == expected
    assert not any(f"injector.{f}" in cols for f in ROTOR_THRUSTS)


def test_record_globs_names_and_all(fmu_dir, tmp_path):
    summary, data, _ = fly(fmu_dir, tmp_path / "a", record=["plant.*", "reference.x_ref"])
    plant = [f"plant.{o}" for o in PLANT_OUTPUTS]
    # the master's row order, time first, whatever the order of the patterns
    assert summary["timeseries"]["columns"] == ["time", "reference.x_ref", *plant]
    comma, _, out = fly(fmu_dir, tmp_path / "b", record=["reference.x_ref,plant.*"])
    assert comma["timeseries"]["columns"] == summary["timeseries"]["columns"]
    assert list(pd.read_parquet(out / "timeseries.parquet").columns) == [
        "time",
        "reference.x_ref",
        *plant,
    ]
    diag, _, _ = fly(fmu_dir, tmp_path / "c", record=["controller.diag.*"])
    assert diag["timeseries"]["columns"] == ["time"] + [
        c for c in data.columns if c.startswith("controller.diag.")
    ]
    every, _, out = fly(fmu_dir, tmp_path / "d", record=["all"])
    assert every["timeseries"]["columns"] == list(data.columns)
    assert np.array_equal(pd.read_parquet(out / "timeseries.parquet").to_numpy(), data.to_numpy())


@pytest.mark.parametrize(
    "record,named",
    [
        (["plant.xx"], "--record plant.xx: matches no variable"),
        (["plant.*", "nowhere.*"], "--record nowhere.*: matches no variable"),
        (["plant.x,Plant.y"], "--record Plant.y: matches no variable"),  # case-sensitive
    ],
)
def test_an_unknown_variable_or_empty_glob_exits_2_before_any_folder(
    fmu_dir, tmp_path, capsys, record, named
):
    out = tmp_path / "run"
    argv = ["run", *SHORT, "--fmu-dir", str(fmu_dir), "--out", str(out)]
    assert status([*argv, *(a for r in record for a in ("--record", r))]) == 2
    one_line_error(capsys, named)
    assert not out.exists() and not partial_of(out).exists()


# -- the output interval ------------------------------------------------------------------
def test_output_interval_spaces_the_rows_and_keeps_the_last(fmu_dir, tmp_path):
    # 202 steps of 0.01 s; every 5th step, then the last one (t = 2.02 s, off the grid)
    req = dict(step=0.01, stop_time=2.02, plots=False, fmu_dir=fmu_dir)
    done = run(RunRequest(out=tmp_path / "a", output_interval=0.05, **req))
    df = pd.read_parquet(done.out_dir / "timeseries.parquet")
    k = np.r_[np.arange(0, 203, 5), 202]
    assert len(df) == len(k) == 42 == done.summary["rows"]
    assert np.array_equal(df["time"].to_numpy(), done.result.data["time"].to_numpy()[k])
    assert np.array_equal(df.to_numpy(), done.result.data[list(df.columns)].to_numpy()[k])
    assert np.allclose(np.diff(df["time"].to_numpy()[:-1]), 0.05, rtol=0, atol=1e-12)
    assert df["time"].iloc[-1] == pytest.approx(2.02)
    assert done.summary["timeseries"]["output_interval_s"] == pytest.approx(0.05)
    assert len(done.result.data) == 203  # the metrics' data stay at every step
    # the deprecated --record-every N is the interval of N steps
    old = run(RunRequest(out=tmp_path / "b", record_every=5, **req))
    pd.testing.assert_frame_equal(pd.read_parquet(old.out_dir / "timeseries.parquet"), df)


def test_the_last_row_of_a_crash_is_kept_off_the_output_grid(fall_system, tmp_path):
    sysf = fall_system
    out = tmp_path / "run"
    argv = ["run", "--system", str(sysf), "--out", str(out), "--no-plots", "-q"]
    assert main([*argv, "--output-interval", "0.2"]) == 0
    s = json.loads((out / "summary.json").read_text())
    df = pd.read_parquet(out / "timeseries.parquet")
    assert s["outcome"]["status"] == "crashed"
    assert df["time"].iloc[-1] == pytest.approx(s["outcome"]["time"])  # ground impact
    assert np.allclose(df["time"].to_numpy()[:-1], 0.2 * np.arange(len(df) - 1))
    assert 0.6 < s["outcome"]["time"] < 0.75 and len(df) == 5  # 0, 0.2, 0.4, 0.6, impact


@pytest.mark.parametrize(
    "args,named",
    [
        (["--output-interval", "0.015"], "--output-interval 0.015: not a whole number of steps"),
        (["--output-interval", "0.005"], "--output-interval 0.005: not a whole number of steps"),
        (["--output-interval", "0.05", "--record-every", "5"], "not allowed with argument"),
    ],
)
def test_a_bad_output_interval_exits_2_before_any_folder(fmu_dir, tmp_path, capsys, args, named):
    out = tmp_path / "run"
    assert status(["run", *SHORT, "--fmu-dir", str(fmu_dir), "--out", str(out), *args]) == 2
    one_line_error(capsys, named)
    assert not out.exists() and not partial_of(out).exists()


# -- the metrics do not depend on the recording --------------------------------------------
def test_the_metrics_are_the_same_whatever_is_recorded(fmu_dir, tmp_path):
    default, _, _ = fly(fmu_dir, tmp_path / "default")
    one, _, _ = fly(fmu_dir, tmp_path / "x", record=["plant.x"])
    sparse, _, _ = fly(fmu_dir, tmp_path / "sparse", output_interval=0.05)
    as_csv, _, _ = fly(fmu_dir, tmp_path / "csv", timeseries_format="csv")
    assert one["timeseries"]["columns"] == ["time", "plant.x"]
    assert (default["rows"], one["rows"], sparse["rows"]) == (N_ROWS, N_ROWS, 41)
    assert "end_of_segment" in default["metrics"] and "error" not in default["metrics"]
    for s in (one, sparse, as_csv):
        assert s["metrics"] == default["metrics"]
        assert s["tracking"] == default["tracking"] and s["outcome"] == default["outcome"]


# -- the engine's writer ---------------------------------------------------------------
@dataclass(frozen=True)
class _P:
    gain: float = param(2.0, "1", "output gain")


class _Ramp(Component):
    OUTPUTS = ("y", "v")
    UNITS = {"y": "m", "v": "m/s"}
    DESCRIPTIONS = {"y": "the ramp", "v": "its slope"}
    Params = _P

    def evaluate(self, t, u):
        return [self.p.gain * t, self.p.gain]

    def advance(self, t, h, u):
        pass


def _ramp_system(stop: float = 1.0) -> System:
    return System("ramp", {"r": Instance("r", component=_Ramp)}, [], step=0.1, stop_time=stop)


def test_a_component_system_writes_its_declared_units(tmp_path):
    path = tmp_path / "ts.parquet"
    r = simulate(_ramp_system(), output=Output(path, columns=("r.y",), every=3))
    table = pq.read_table(path)
    assert table.column_names == ["time", "r.y"]
    assert table.schema.field("r.y").metadata == {b"unit": b"m", b"description": b"the ramp"}
    assert np.allclose(table.column("time").to_numpy(), [0.0, 0.3, 0.6, 0.9, 1.0])
    assert np.allclose(table.column("r.y").to_numpy(), 2.0 * table.column("time").to_numpy())
    assert len(r.data) == 11 and r.rows_written == 5 and r.output.columns == ("time", "r.y")


def test_rows_stream_in_row_groups_and_close_makes_a_valid_file(tmp_path):
    """Every ``chunk`` rows are one row group on disk; ``close`` (the watchdog calls it
    before it ends a stuck process) writes the rest and the footer."""
    path = tmp_path / "ts.parquet"
    w = TimeseriesWriter(Output(path), chunk=4)
    w.start(RunInfo(["time", "a.y"], 100, 0.0, 0.1, {}))  # type: ignore[arg-type]
    for k in range(10):
        w.observe(k, 0.1 * k, [0.1 * k, float(k * k)])
    assert w.rows == 8  # two row groups written while the run goes
    w.close()
    w.close()  # idempotent
    f = pq.ParquetFile(path)
    assert f.metadata.num_row_groups == 3 and f.metadata.num_rows == 10
    assert np.array_equal(f.read().column("a.y").to_numpy(), np.arange(10.0) ** 2)


def test_an_error_outcome_leaves_a_complete_parquet_file(mock_fmus, tmp_path):
    path = tmp_path / "ts.parquet"
    inst = {
        "clock": Instance("clock", fmu=mock_fmus["Clock"]),
        "p": Instance("p", fmu=mock_fmus["Pass"], parameters={"hang_at": 0.3}),
    }
    s = System("chain", inst, [Connection("clock", "y", "p", "u")], step=0.1, stop_time=2.0)
    r = simulate(s, output=Output(path), step_timeout=1.0)
    assert r.outcome.status == "error" and "step timeout" in r.outcome.reason
    table = pq.read_table(path)  # the footer is there: readable
    assert table.num_rows == 4 == r.rows_written
    assert np.allclose(table.column("time").to_numpy(), [0.0, 0.1, 0.2, 0.3])


def _many_events(n: int, seed: int = 7) -> list[dict]:
    """``n`` short force disturbances over the 2 s flight of ``fly``."""
    rng = np.random.default_rng(seed)
    out = []
    for t, dur, v in zip(
        rng.uniform(0, 1.9, n), rng.uniform(0.001, 0.05, n), rng.normal(0, 0.05, n)
    ):
        t = round(float(t), 4)
        out.append(
            {"time": t, "until": round(t + float(dur), 4), "target": "d_x", "action": "add",
             "value": round(float(v), 4)}
        )  # fmt: skip
    return out


def test_a_long_event_list_and_its_recovery_rows_go_beside_the_summary(fmu_dir, tmp_path):
    import hashlib

    from orchestration.util import LONG_LIST, to_jsonable

    events = _many_events(2 * LONG_LIST)  # some share a time: rows are per time
    path = tmp_path / "many.json"
    path.write_text(json.dumps({"name": "many", "events": events}))
    summary, _, out = fly(fmu_dir, tmp_path / "run", scenario=str(path))
    disk = json.loads((out / "summary.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == [
        "events.json", "recovery.parquet", "summary.json", "timeseries.parquet"
    ]  # fmt: skip
    assert disk["files"] == summary["files"]
    assert summary["files"]["events"] == "events.json"
    # events.json: the injector's parameter text, verbatim, and the scenario as given
    text = (out / "events.json").read_text(encoding="utf-8").removesuffix("\n")
    injector = summary["configuration"]["instances"]["injector"]["parameters"]
    assert text == injector["events"] and json.loads(text) == events
    ref = {
        "file": "events.json",
        "events": len(events),
        "sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
    }
    rows = summary["metrics"]["recovery"]["events"]
    assert len(rows) > LONG_LIST
    table = {"file": "recovery.parquet", "rows": len(rows)}
    # recovery.parquet: the in-memory rows exactly (None where a peak is NaN)
    assert pq.read_table(out / "recovery.parquet").to_pylist() == rows
    # the rest of summary.json is the in-memory summary, the five values pointed to
    full = json.loads(json.dumps(to_jsonable(summary)))
    full["configuration"]["meta"]["scenario"]["events"] = ref
    full["configuration"]["instances"]["injector"]["parameters"]["events"] = ref
    full["provenance"]["parameters"]["injector"]["events"] = ref
    full["metrics"]["recovery"]["events"] = table
    full["metrics"]["events"] = table
    assert disk == full


def test_up_to_long_list_events_stay_inside_the_summary(fmu_dir, tmp_path):
    from orchestration.util import LONG_LIST

    events = _many_events(LONG_LIST)
    path = tmp_path / "some.json"
    path.write_text(json.dumps({"name": "some", "events": events}))
    summary, _, out = fly(fmu_dir, tmp_path / "run", scenario=str(path))
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.parquet"]
    disk = json.loads((out / "summary.json").read_text())
    assert disk["configuration"]["meta"]["scenario"]["events"] == events
    assert (
        json.loads(disk["configuration"]["instances"]["injector"]["parameters"]["events"]) == events
    )
    assert disk["metrics"]["recovery"]["events"] == summary["metrics"]["recovery"]["events"]
