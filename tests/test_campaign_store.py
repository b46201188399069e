"""The result store: rows on disk as they finish, consolidation, what resume skips."""

from __future__ import annotations

import math

import pandas as pd
import pyarrow.parquet as pq

from orchestration.campaign.rows import COLUMNS, complete
from orchestration.campaign.store import ResultStore, controller_slug

CONTRACT = (
    "case_id controller rotor_set n_faulty loe_a loe_b bias fault_time gust_magnitude "
    "gust_direction gust_start gust_duration drop_mass drop_time outcome survived crash_time "
    "crash_reason error eos_x eos_y eos_z eos_psi rmse_x rmse_y rmse_z rmse_psi max_error "
    "recovery_max recovery_times thrust_min thrust_max time_saturated wall_time worker step "
    "track seed"
).split()


def row(case, ctrl, outcome="completed", **kw):
    return {"case_id": case, "controller": ctrl, "outcome": outcome, "seed": 7, **kw}


def test_the_row_schema_keeps_the_contract_columns_in_order():
    assert list(COLUMNS[: len(CONTRACT)]) == CONTRACT
    r = complete(row("c0001", "pid", "crashed", crash_time=3.5, loe_a=0.25))
    assert r["survived"] is False and r["crash_time"] == 3.5 and r["loe_a"] == 0.25
    assert math.isnan(r["loe_b"]) and r["error"] == "" and r["rotor_set"] == ""
    assert complete(row("c0001", "pid"))["survived"] is True


def test_rows_are_on_disk_as_they_arrive_and_consolidate_into_one_table(tmp_path):
    store = ResultStore(tmp_path)
    store.append(row("c0001", "pid", wall_time=1.0))
    store.append(row("c0000", "pid", "error", error="boom"), timeseries=b"PAR1-not-checked")
    store.append(row("c0000", "qanftc"))
    assert len(list((tmp_path / "journal").glob("*.parquet"))) == 3
    # a master killed now: a new store on the same folder sees every row
    (tmp_path / "journal" / ".half.parquet.123.tmp").write_bytes(b"cut short")
    again = ResultStore(tmp_path)
    assert not list((tmp_path / "journal").glob(".*"))
    assert again.finished() == {("c0001", "pid"), ("c0000", "pid"), ("c0000", "qanftc")}
    t = again.consolidate(order=["qanftc", "pid"])
    assert list(zip(t["case_id"], t["controller"])) == [
        ("c0000", "qanftc"),
        ("c0000", "pid"),
        ("c0001", "pid"),
    ]
    assert not list((tmp_path / "journal").glob("*.parquet"))
    disk = pd.read_parquet(tmp_path / "cases.parquet")
    assert list(disk.columns) == list(COLUMNS) and len(disk) == 3
    err = disk[disk["outcome"] == "error"].iloc[0]
    assert err["error"] == "boom" and not err["survived"]
    assert err["timeseries"] == "timeseries/c0000/pid.parquet"
    assert (tmp_path / err["timeseries"]).read_bytes() == b"PAR1-not-checked"
    # rows after the consolidation join it; a pair written twice counts once (the last)
    again.append(row("c0002", "pid"))
    again.append(row("c0001", "pid", wall_time=2.0))
    t = again.consolidate(order=["qanftc", "pid"])
    assert (
        len(t) == 4
        and t.set_index(["case_id", "controller"]).loc[("c0001", "pid")]["wall_time"] == 2.0
    )
    assert pq.read_schema(tmp_path / "cases.parquet").field("n_faulty").type == "int64"


def test_controller_slugs_are_file_names():
    assert controller_slug("QANFTC") == "qanftc"
    a, b = controller_slug("a/b/my ctrl.fmu"), controller_slug("c/my ctrl.fmu")
    assert a.startswith("my_ctrl-") and b.startswith("my_ctrl-") and a != b
