"""Publishing a finished campaign into the docs: the report, the table and exactly the case
files the report names, with re-run commands that work from the repository root. The
campaign is synthetic (its rows follow a known rule); no FMU is built."""

from __future__ import annotations

import re

import pandas as pd
import pytest

from orchestration.campaign.api import _write_meta
from orchestration.campaign.cases import make_cases, write_cases
from orchestration.campaign.errors import CampaignError
from orchestration.campaign.publish import listed_cases, main, publish
from orchestration.campaign.rows import complete
from orchestration.campaign.spec import load_spec


def _campaign(tmp_path, n=12):
    """A finished single-rotor campaign of ``n`` cases: the PID survives every case, the
    QANFTC the odd-numbered ones (so the two disagree on the even ones)."""
    spec = load_spec("single-rotor", {"n": n, "controllers": ["qanftc", "pid"]})
    src = tmp_path / "campaign"
    src.mkdir()
    cases = make_cases(spec)
    write_cases(cases, src)
    _write_meta(src, spec, {})
    rows = []
    for i, c in enumerate(cases):
        for ctrl in ("qanftc", "pid"):
            ok = ctrl == "pid" or i % 2 == 1
            rows.append(
                complete(
                    {
                        "case_id": c.case_id,
                        "controller": ctrl,
                        **c.columns(),
                        "outcome": "completed" if ok else "crashed",
                        "crash_time": None if ok else 50.0 + i,
                        "crash_reason": "" if ok else "ground impact",
                        "max_error": 0.1 * i,
                    }
                )
            )
    pd.DataFrame(rows).to_parquet(src / "cases.parquet")
    return spec, src


def test_the_report_goes_with_exactly_the_cases_it_names(tmp_path, monkeypatch):
    spec, src = _campaign(tmp_path)
    monkeypatch.chdir(tmp_path)
    dest = "docs/results/sr"
    done = publish(spec, src, tmp_path / dest)
    text = (tmp_path / dest / "report.md").read_text()
    named = sorted(set(re.findall(r"cases/(c\d+)\.toml", text)))
    assert sorted(done["cases"]) == named
    assert {f"c{i:04d}" for i in range(0, 12, 2)} <= set(named)  # every disagreement
    copied = sorted(p.stem for p in (tmp_path / dest / "cases").glob("*.toml"))
    assert copied == named
    for cid in named:  # the files are the campaign's, byte for byte
        assert (tmp_path / dest / "cases" / f"{cid}.toml").read_bytes() == (
            src / "cases" / f"{cid}.toml"
        ).read_bytes()
    assert str(src) not in text  # no command points into the campaign's own folder
    assert pd.read_parquet(tmp_path / dest / "cases.parquet").equals(
        pd.read_parquet(src / "cases.parquet")
    )
    assert (tmp_path / dest / "report.html").is_file()


def test_listed_cases_keeps_the_order_once_each():
    md = "a cases/c0003.toml b cases/c0001.toml c cases/c0003.toml d cases/x.toml"
    assert listed_cases(md) == ["c0003", "c0001"]


def test_another_spec_is_refused(tmp_path, capsys):
    spec, src = _campaign(tmp_path)
    other = load_spec("single-rotor", {"n": 12, "seed": 7, "controllers": ["qanftc", "pid"]})
    with pytest.raises(CampaignError, match="differs in seed"):
        publish(other, src, tmp_path / "out")
    assert main([str(src), str(tmp_path / "out"), "--spec", "single-rotor", "--n", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "differs in n" in err[0]
    assert main([str(tmp_path / "nothing"), str(tmp_path / "out"), "--spec", "single-rotor"]) == 2
