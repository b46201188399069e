"""The campaign's survival statistics and its report.

The Wilson interval is checked against the formula written out by hand, against a published
value and for its properties (bounds, symmetry, width, exact coverage); the report is written
from synthetic campaign tables whose survival follows a known rule, so that its numbers and
lists can be recomputed here. No FMU is built.
"""

from __future__ import annotations

import csv
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestration.campaign.report import disagreements, rerun_command, write_report
from orchestration.campaign.stats import survival_table, wilson_interval
from orchestration.errors import MetricsError, UavCosimError

Z95 = 1.959963984540054  # standard normal quantile at 0.975 (statistical tables)
Z2 = Z95 * Z95


# --------------------------------------------------------------------------- Wilson
def _p_centre_half(p: float, n: int) -> tuple[float, float]:
    centre = (p + Z2 / (2 * n)) / (1 + Z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + Z2 / (4 * n * n)) / (1 + Z2 / n)
    return centre, half


HAND = [
    # 0/10: p = 0, so centre = half = (Z2/20) / (1 + Z2/10) and hi = Z2 / (10 + Z2)
    (0, 10, 0.0, Z2 / (10 + Z2)),
    # 10/10: the mirror image of 0/10
    (10, 10, 10 / (10 + Z2), 1.0),
    # 5/10: p = 1/2, centre exactly 1/2
    (
        5,
        10,
        0.5 - Z95 * math.sqrt(0.25 / 10 + Z2 / 400) / (1 + Z2 / 10),
        0.5 + Z95 * math.sqrt(0.25 / 10 + Z2 / 400) / (1 + Z2 / 10),
    ),
    # 95/100
    (
        95,
        100,
        (0.95 + Z2 / 200) / (1 + Z2 / 100)
        - Z95 * math.sqrt(0.95 * 0.05 / 100 + Z2 / 40000) / (1 + Z2 / 100),
        (0.95 + Z2 / 200) / (1 + Z2 / 100)
        + Z95 * math.sqrt(0.95 * 0.05 / 100 + Z2 / 40000) / (1 + Z2 / 100),
    ),
    # 299/300
    (
        299,
        300,
        (299 / 300 + Z2 / 600) / (1 + Z2 / 300)
        - Z95 * math.sqrt((299 / 300) * (1 / 300) / 300 + Z2 / 360000) / (1 + Z2 / 300),
        (299 / 300 + Z2 / 600) / (1 + Z2 / 300)
        + Z95 * math.sqrt((299 / 300) * (1 / 300) / 300 + Z2 / 360000) / (1 + Z2 / 300),
    ),
]


@pytest.mark.parametrize("k, n, lo, hi", HAND, ids=[f"{k}/{n}" for k, n, _, _ in HAND])
def test_wilson_matches_the_formula_by_hand(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-12)


def test_wilson_hand_values_in_round_numbers():
    # the same intervals to 4 decimals, as tables print them
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=5e-5)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=5e-5)
    assert wilson_interval(95, 100) == pytest.approx((0.8882, 0.9785), abs=5e-5)
    assert wilson_interval(299, 300) == pytest.approx((0.9814, 0.9994), abs=5e-5)


def test_wilson_matches_a_published_value():
    # 81 successes in 263 trials: the 95 % Wilson score interval is (0.2553, 0.3662)
    assert wilson_interval(81, 263) == pytest.approx((0.2553, 0.3662), abs=5e-5)
    # and the middle-of-the-road check of the hand formula for the same counts
    centre, half = _p_centre_half(81 / 263, 263)
    assert wilson_interval(81, 263) == pytest.approx((centre - half, centre + half), abs=1e-12)


def test_wilson_ends_are_exact_and_no_trials_is_uninformative():
    assert wilson_interval(0, 7)[0] == 0.0
    assert wilson_interval(7, 7)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)
    assert wilson_interval(np.int64(3), np.int64(9)) == wilson_interval(3, 9)
    assert wilson_interval(3.0, 9.0) == wilson_interval(3, 9)


@pytest.mark.parametrize(
    "k, n, conf", [(11, 10, 0.95), (-1, 10, 0.95), (2.5, 10, 0.95), (1, 10, 1.0), (1, 10, 0.0)]
)
def test_wilson_refuses_impossible_counts(k, n, conf):
    with pytest.raises(MetricsError):
        wilson_interval(k, n, conf)


def test_wilson_properties_over_random_counts():
    rng = np.random.default_rng(20240611)
    for _ in range(2000):
        n = int(rng.integers(1, 2000))
        k = int(rng.integers(0, n + 1))
        lo, hi = wilson_interval(k, n)
        assert 0.0 <= lo <= k / n <= hi <= 1.0
        mlo, mhi = wilson_interval(n - k, n)  # failures: the mirror image
        assert (mlo, mhi) == pytest.approx((1 - hi, 1 - lo), abs=1e-12)
        m = int(rng.integers(2, 6))  # same p_hat, m times the trials: narrower
        blo, bhi = wilson_interval(k * m, n * m)
        assert bhi - blo < hi - lo
        wlo, whi = wilson_interval(k, n, 0.99)  # more confidence: wider, nested
        assert wlo <= lo and whi >= hi


def test_wilson_exact_coverage_is_near_the_nominal_level():
    # coverage at p: sum over k of the binomial probability of k where the interval holds p
    rng = np.random.default_rng(5)
    n = 100
    intervals = [wilson_interval(k, n) for k in range(n + 1)]
    cover = [
        sum(
            math.comb(n, k) * p**k * (1 - p) ** (n - k)
            for k, (lo, hi) in enumerate(intervals)
            if lo <= p <= hi
        )
        for p in rng.uniform(0.05, 0.95, 200)
    ]
    assert 0.945 < float(np.mean(cover)) < 0.957
    assert min(cover) > 0.92


# --------------------------------------------------------------------------- tables
CONTROLLERS = ("QANFTC", "SOSMC", "PID")


def _survives(controller: str, loe_a: float, fault_time: float) -> bool:
    """The synthetic truth: who survives which case."""
    if controller == "QANFTC":
        return loe_a < 0.5
    if controller == "SOSMC":
        return loe_a < 0.35
    return loe_a < 0.5 and fault_time > 30.0


def synthetic_table(
    n_cases: int = 40, seed: int = 3, controllers=CONTROLLERS, error_cases=(7,)
) -> pd.DataFrame:
    """A campaign table with the ``cases.parquet`` columns and a known survival rule."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n_cases):
        two = i % 3 == 0
        case = {
            "case_id": f"case-{i:03d}",
            "rotor_set": "1+2" if two else str(1 + i % 4),
            "n_faulty": 2 if two else 1,
            "loe_a": float(rng.uniform(0.0, 0.9)),
            "loe_b": float(rng.uniform(0.0, 0.9)) if two else math.nan,
            "bias": math.nan,
            "fault_time": float(rng.uniform(10.0, 60.0)),
            "gust_magnitude": float(rng.uniform(0.0, 3.0)),
            "gust_direction": float(rng.uniform(0.0, 2 * math.pi)),
            "gust_start": math.nan,
            "gust_duration": math.nan,
            "drop_mass": math.nan,
            "drop_time": math.nan,
        }
        for c in controllers:
            error = c == "SOSMC" and i in error_cases
            alive = not error and _survives(c, case["loe_a"], case["fault_time"])
            rows.append(
                case
                | {
                    "controller": c,
                    "outcome": "error" if error else ("completed" if alive else "crashed"),
                    "survived": alive,
                    "crash_time": math.nan if alive or error else case["fault_time"] + 1.5,
                    "crash_reason": "" if alive or error else "tilt above 80 deg",
                    "error": "FmuCallError: <fmi2DoStep> & friends" if error else "",
                    "eos_x": float(rng.uniform(0, 0.1)),
                    "eos_y": float(rng.uniform(0, 0.1)),
                    "eos_z": float(rng.uniform(0, 0.1)),
                    "eos_psi": float(rng.uniform(0, 0.02)),
                    "rmse_x": 0.05,
                    "rmse_y": 0.05,
                    "rmse_z": 0.02,
                    "rmse_psi": 0.01,
                    "max_error": math.nan if error else 0.2 + case["loe_a"],
                    "recovery_max": float(rng.uniform(0.5, 3.0)),
                    "recovery_times": "{}",
                    "thrust_min": 0.5,
                    "thrust_max": 14.0,
                    "time_saturated": 0.0,
                    "wall_time": 12.0,
                    "worker": "tcp://127.0.0.1:40001",
                    "step": 0.001,
                    "track": "paper",
                    "seed": seed,
                    "extra_column": "ignored",
                }
            )
    return pd.DataFrame(rows)


def test_survival_table_counts():
    t = synthetic_table()
    s = survival_table(t).set_index("controller")
    assert list(s.index) == list(CONTROLLERS)
    cases = t[t["controller"] == "QANFTC"]
    for c in CONTROLLERS:
        mine = t[t["controller"] == c]
        flown = mine[mine["outcome"] != "error"]
        expect = sum(_survives(c, a, f) for a, f in zip(flown["loe_a"], flown["fault_time"]))
        assert s.loc[c, "n"] == len(flown)
        assert s.loc[c, "survived"] == expect
        assert s.loc[c, "errors"] == len(mine) - len(flown)
        assert s.loc[c, "rate"] == pytest.approx(expect / len(flown))
        assert (s.loc[c, "lo"], s.loc[c, "hi"]) == wilson_interval(expect, len(flown))
    assert s.loc["SOSMC", "errors"] == 1 and s.loc["SOSMC", "n"] == len(cases) - 1


def test_survival_table_without_flights_and_without_columns():
    only_errors = pd.DataFrame(
        {"controller": ["A", "A"], "outcome": ["error", "ERROR "], "survived": [None, False]}
    )
    s = survival_table(only_errors)
    assert s.loc[0, "n"] == 0 and s.loc[0, "errors"] == 2
    assert math.isnan(s.loc[0, "rate"]) and (s.loc[0, "lo"], s.loc[0, "hi"]) == (0.0, 1.0)
    with pytest.raises(MetricsError, match="'survived'"):
        survival_table(only_errors.drop(columns="survived"))


# --------------------------------------------------------------------------- the report
class _Page(HTMLParser):
    """Tables (by id: rows of cell texts), images and all text of a report page."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.images: list[str] = []
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._row: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self._table = a.get("id") or f"anonymous-{len(self.tables)}"
            self.tables[self._table] = []
        elif tag == "tr" and self._table:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []
        elif tag == "img":
            self.images.append(a["src"])

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None and self._table:
            self.tables[self._table].append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _read(path: Path) -> tuple[str, _Page]:
    text = path.read_text(encoding="utf-8")
    page = _Page()
    page.feed(text)
    return text, page


def _check_images(path: Path, page: _Page) -> None:
    for src in page.images:
        assert "/" not in src and (path.parent / src).is_file(), src
    written = {p.name for p in path.parent.glob("*.png")}
    assert set(page.images) == written


SPEC = {
    "name": "synthetic <single-rotor>",
    "track": "paper",
    "step": 0.001,
    "stop_time": 70.0,
    "N": 40,
    "seed": 3,
    "controllers": list(CONTROLLERS),
    "sampler": {"kind": "monte-carlo", "latin_hypercube": False},
}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    table = synthetic_table()
    out = tmp_path_factory.mktemp("campaign")
    rerun = {
        cid: f"uavcosim run --scenario {out}/cases/{cid}.toml --controller {{controller}}"
        for cid in table["case_id"].unique()
    }
    path = write_report(table, out, SPEC | {"rerun": rerun})
    text, page = _read(path)
    return table, path, text, page


def test_the_report_names_every_controller_and_the_spec(report):
    table, path, text, page = report
    assert path.name == "report.html" and path.is_file()
    assert (path.parent / "report.md").is_file()
    for c in CONTROLLERS:
        assert c in text
    spec = dict(page.tables["spec"][1:])
    assert spec["name"] == SPEC["name"] and spec["step [s]"] == "0.001"
    assert spec["N [cases]"] == "40" and spec["controllers"] == "QANFTC, SOSMC, PID"
    assert "&lt;single-rotor&gt;" in text and "<single-rotor>" not in text


def test_the_report_carries_the_wilson_numbers(report):
    table, path, text, page = report
    rows = {r[0]: r for r in page.tables["survival"][1:]}
    md = (path.parent / "report.md").read_text(encoding="utf-8")
    for _, s in survival_table(table).iterrows():
        row = rows[s["controller"]]
        assert row[1:6] == [
            str(s["n"]),
            str(s["survived"]),
            str(s["n"] - s["survived"]),
            str(s["errors"]),
            f"{100 * s['rate']:.2f}",
        ]
        assert row[6:8] == [f"{100 * s['lo']:.2f}", f"{100 * s['hi']:.2f}"]
        assert f"| {' | '.join(row)} |" in md


def test_the_report_links_pngs_that_exist(report):
    table, path, text, page = report
    _check_images(path, page)
    names = set(page.images)
    assert {"survival.png", "max_error_cdf.png"} <= names
    for stem in ("loe_fault_time", "loe_a_loe_b", "gust"):
        assert {f"heat_survival_{stem}.png", f"heat_max_error_{stem}.png"} <= names


def test_the_report_lists_the_disagreements_exactly(report):
    table, path, text, page = report
    flown = table[table["outcome"] != "error"]
    alive = {
        (r.case_id, r.controller): _survives(r.controller, r.loe_a, r.fault_time)
        for r in flown.itertuples()
    }
    counts = {tuple(r[:2]): int(r[2]) for r in page.tables["pairs"][1:]}
    found = disagreements(table)
    with (path.parent / "disagreements.csv").open() as f:
        listed = [tuple(r) for r in csv.reader(f)][1:]
    for i, a in enumerate(CONTROLLERS):
        for j, b in enumerate(CONTROLLERS):
            if a == b:
                continue
            expect = sorted(
                case
                for case in table["case_id"].unique()
                if alive.get((case, a)) is True and alive.get((case, b)) is False
            )
            assert found[(a, b)] == expect
            assert counts[(a, b)] == len(expect)
            assert [c for s, l, c in listed if (s, l) == (a, b)] == expect
            shown = [r[0] for r in page.tables.get(f"disagree-{i}-{j}", [[]])[1:]]
            assert shown == expect  # fewer than 50: all shown
    # the rule makes PID's survivors a subset of the QANFTC's, and SOSMC and PID disagree
    assert found[("PID", "QANFTC")] == [] and found[("QANFTC", "PID")]
    assert found[("SOSMC", "PID")] and found[("PID", "SOSMC")]


def test_the_report_lists_errors_and_worst_cases_with_rerun_commands(report):
    table, path, text, page = report
    errors = page.tables["errors"][1:]
    assert [(r[0], r[1]) for r in errors] == [("case-007", "SOSMC")]
    assert errors[0][2] == "FmuCallError: <fmi2DoStep> & friends"
    assert "&lt;fmi2DoStep&gt; &amp; friends" in text
    for i, c in enumerate(CONTROLLERS):
        worst = page.tables[f"worst-{i}"][1:]
        mine = table[(table["controller"] == c) & (table["outcome"] != "error")]
        lost = mine[~mine["survived"]].sort_values("crash_time")
        first = list(lost["case_id"][: len(worst)])
        assert [r[0] for r in worst[: len(first)]] == first  # earliest crash first
        kept = [float(r[4]) for r in worst[len(first) :]]  # then the largest max error
        assert kept == sorted(kept, reverse=True)
        for r in worst:
            assert (
                r[-1] == f"uavcosim run --scenario {path.parent}/cases/{r[0]}.toml --controller {c}"
            )


def test_long_lists_are_cut_with_a_count(tmp_path):
    table = synthetic_table(n_cases=40)
    table[["loe_b", "fault_time", "gust_magnitude"]] = math.nan  # no heatmap: fast
    path = write_report(table, tmp_path, {}, worst=2, max_listed=3)
    text, page = _read(path)
    expect = disagreements(table)[("QANFTC", "SOSMC")]
    assert len(expect) > 3
    assert [r[0] for r in page.tables["disagree-0-1"][1:]] == expect[:3]
    assert f"… and {len(expect) - 3} more (in disagreements.csv)." in text
    assert all(len(page.tables[f"worst-{i}"]) == 1 + 2 for i in range(3))


def test_heatmap_cells_count_flights_and_survivors_of_a_grid():
    from orchestration.campaign import report as rep

    loe, times = (0.2, 0.4, 0.6, 0.8), (10.0, 30.0, 50.0)
    rows = [
        {
            "case_id": f"g{i}-{j}-{k}",
            "controller": "PID",
            "loe_a": a,
            "fault_time": f,
            "outcome": "completed" if a < 0.5 else "crashed",
            "survived": a < 0.5,
            "max_error": a,
        }
        for i, a in enumerate(loe)
        for j, f in enumerate(times)
        for k in range(2)  # two seeds per grid point
    ]
    t, _ = rep._prepare(pd.DataFrame(rows), "test")
    bx = rep._bins(t["loe_a"].to_numpy(), 7)
    by = rep._bins(t["fault_time"].to_numpy(), 7)
    assert bx.grid and by.grid  # grid values keep a cell each
    n, k, worst = rep._grid(t, bx, by, np.ones(len(t), bool))
    assert n.tolist() == [[2, 2, 2]] * 4
    assert k.tolist() == [[2, 2, 2], [2, 2, 2], [0, 0, 0], [0, 0, 0]]
    assert worst[:2].tolist() == [[0.2] * 3, [0.4] * 3] and np.isnan(worst[2:]).all()
    # continuous values: round edges covering the data, every value in exactly one cell
    v = np.random.default_rng(2).uniform(0.2, 0.7, 300)
    b = rep._bins(v, 7)
    assert not b.grid and b.edges[0] <= v.min() and b.edges[-1] >= v.max()
    assert 3 <= b.edges.size - 1 <= 7
    assert np.all((b.edges[b.index] <= v) & (v <= b.edges[b.index + 1]))


def test_rerun_command_without_a_template(tmp_path):
    spec = {"track": "realistic", "step": 0.01, "stop_time": 70.0, "out": "runs/a b"}
    cmd = rerun_command("c-001", "my ctl.fmu", spec, tmp_path)
    assert cmd == (
        "uavcosim run --scenario 'runs/a b/cases/c-001.toml' --controller 'my ctl.fmu' "
        "--track realistic --step 0.01 --stop-time 70.0"
    )
    assert rerun_command("c-001", "pid", {}, tmp_path) == (
        f"uavcosim run --scenario {tmp_path}/cases/c-001.toml --controller pid"
    )


# --------------------------------------------------------------------------- odd tables
def _edge_tables() -> dict[str, pd.DataFrame]:
    # two controllers, five cases, no gust: small enough to draw in a second or two
    base = synthetic_table(n_cases=5, seed=11, controllers=("QANFTC", "SOSMC"), error_cases=(1,))
    base[["gust_magnitude", "gust_direction"]] = math.nan
    nan_cols = base.copy()
    for c in ("loe_a", "loe_b", "fault_time", "max_error", "crash_time", "eos_x", "wall_time"):
        nan_cols[c] = math.nan
    strange = base.copy()
    strange["survived"] = strange["survived"].map({True: "true", False: None}).astype(object)
    strange["max_error"] = np.where(strange["survived"].isna(), np.inf, 0.5)
    one_rotor = base.assign(loe_b=math.nan)
    return {
        "empty": base.iloc[:0],
        "one controller": base[base["controller"] == "QANFTC"],
        "all crashed": one_rotor.assign(survived=False, outcome="crashed", crash_time=12.0),
        "all survived": one_rotor.assign(survived=True, outcome="completed", crash_time=math.nan),
        "NaN columns": nan_cols,
        "single case": base[base["case_id"] == "case-000"],
        "only errors": base.assign(outcome="error", survived=False),
        "required columns only": base[["case_id", "controller", "outcome", "survived"]],
        "odd values": strange.assign(case_id=range(len(strange)), controller="<ctl & 1>"),
        "repeated rows": pd.concat([nan_cols, nan_cols]),
    }


@pytest.mark.parametrize("name", list(_edge_tables()))
def test_the_report_survives_odd_tables(name, tmp_path):
    table = _edge_tables()[name]
    path = write_report(table, tmp_path, {})
    text, page = _read(path)
    _check_images(path, page)
    assert text.rstrip().endswith("</html>")
    rows = page.tables["survival"][1:] if "survival" in page.tables else []
    expect = survival_table(table.drop_duplicates(["case_id", "controller"], keep="last"))
    assert [r[0] for r in rows] == [str(c) for c in expect["controller"]]
    if name == "odd values":
        assert "&lt;ctl &amp; 1&gt;" in text and "<ctl & 1>" not in text


def test_a_missing_required_column_is_one_line_naming_it(tmp_path):
    table = synthetic_table(n_cases=3).drop(columns="outcome")
    with pytest.raises(UavCosimError) as e:
        write_report(table, tmp_path, {})
    assert isinstance(e.value, MetricsError)
    assert "'outcome'" in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "report.html").exists()


def test_a_second_report_replaces_the_figures_of_the_first(tmp_path):
    tables = _edge_tables()
    one = tables["one controller"]
    write_report(one.assign(loe_b=math.nan), tmp_path, {})
    assert (tmp_path / "heat_survival_loe_fault_time.png").exists()
    path = write_report(tables["NaN columns"], tmp_path, {})
    text, page = _read(path)
    _check_images(path, page)
    assert not (tmp_path / "heat_survival_loe_fault_time.png").exists()
    assert re.search(r"Not drawn: rotor-fault cases .*\(loe_a has fewer than 2", text)
