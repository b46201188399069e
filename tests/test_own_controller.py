"""Bring your own controller: ``uavcosim new controller``, ``build FILE.py``, ``--controller
FILE.py``, from a folder outside the repository.

Oracles: the contract's port names and units (``components/controller_fmu/ports.py``), the
hover thrust ``m g / 4`` per rotor, the analytic LQR gain of a double integrator, fmpy's
validation, the Table 3 set-points (end-of-segment errors recomputed from the time series)
and the shape of a user error (exit 2, one stderr line naming the file, no traceback).
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from components.common.airframe import Airframe
from components.controller_fmu.ports import CONTRACT_UNITS, CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from components.reference_fmu.schedule import TABLE3
from orchestration.app import own_controller
from orchestration.app.own_controller import controller_fmu, read_source, template_text
from orchestration.build import validate_fmu_file
from orchestration.cli import main
from orchestration.contract import contract_diff
from orchestration.errors import UavCosimError

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "own_controller" / "lqr_controller.py"
DOC = ROOT / "docs" / "own-controller.md"
EOS_BOUND = 0.3  # [m] worst end-of-segment position error the example must hold on nominal


def cli(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    """``uavcosim ARGS`` in a fresh interpreter, run from ``cwd``."""
    return subprocess.run(
        [sys.executable, "-m", "orchestration.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def assert_user_error(r: subprocess.CompletedProcess, *names: str) -> str:
    """Exit 2, one stderr line holding every one of ``names``, no traceback; the line."""
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for n in names:
        assert n in lines[0], lines[0]
    return lines[0]


def main_in(cwd: Path, monkeypatch, capsys, *args: str) -> subprocess.CompletedProcess:
    """``uavcosim ARGS`` in this process, run from ``cwd`` (an exception escaping ``main``
    fails the test); the exit status and what it printed."""
    monkeypatch.chdir(cwd)
    capsys.readouterr()
    code = main(list(args))
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, out, err)


def load_file(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def outside(tmp_path: Path) -> Path:
    """A working folder outside the repository."""
    assert ROOT not in tmp_path.parents
    return tmp_path


# == new controller ======================================================================
@pytest.mark.parametrize("name", ["2fast", "my-pd", "class", "pid.py", "contrôle"])
def test_new_refuses_a_name_that_is_no_identifier(outside, monkeypatch, capsys, name):
    r = main_in(outside, monkeypatch, capsys, "new", "controller", name)
    assert_user_error(r, f"NAME {name!r}", "not a Python identifier")
    assert not list(outside.iterdir())


@pytest.mark.parametrize("name,why", [("components", "shadow"), ("reference", "Reference")])
def test_new_refuses_a_name_that_collides_with_the_project(outside, monkeypatch, capsys, name, why):
    r = main_in(outside, monkeypatch, capsys, "new", "controller", name)
    assert_user_error(r, f"NAME {name!r}", why)
    assert not list(outside.iterdir())


def test_new_refuses_an_existing_file_unless_overwrite(outside):
    mine = outside / "my_pd.py"
    mine.write_text("# mine\n")
    assert_user_error(cli(outside, "new", "controller", "my_pd"), str(mine.name), "exists")
    assert mine.read_text() == "# mine\n" and not (outside / "README.md").exists()
    r = cli(outside, "new", "controller", "my_pd", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert "class MyPd(ControllerComponent)" in mine.read_text()


def test_new_writes_a_template_and_a_readme_with_the_contract(outside):
    r = cli(outside, "new", "controller", "my_pd", "--dir", "ctl")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (outside / "ctl").iterdir()) == ["README.md", "my_pd.py"]
    text = (outside / "ctl" / "my_pd.py").read_text()
    assert "Template" not in text and "template_controller" not in text
    assert "uavcosim build my_pd.py" in text and "class MyPdParams(Airframe)" in text
    readme = (outside / "ctl" / "README.md").read_text()
    for port in CONTROLLER_INPUTS + CONTROLLER_OUTPUTS:
        assert re.search(
            rf"^\| `{port}` \| (in|out) \| {re.escape(CONTRACT_UNITS[port])} \|", readme, re.M
        ), port


def test_the_template_law_honours_the_contract_and_flies_nominal(outside):
    """In-process: hover thrust at rest, the contract's ports, Table 3 tracked."""
    path = outside / "my_pd.py"
    path.write_text(template_text("my_pd"))
    law_cls = load_file(path, "my_pd_under_test").MyPd
    assert law_cls.INPUTS == CONTROLLER_INPUTS
    assert law_cls.OUTPUTS[: len(CONTROLLER_OUTPUTS)] == CONTROLLER_OUTPUTS
    assert all(o.startswith("diag.") for o in law_cls.OUTPUTS[len(CONTROLLER_OUTPUTS) :])
    af = Airframe()
    y = law_cls().evaluate(0.0, [0.0] * len(CONTROLLER_INPUTS))
    assert y[:4] == pytest.approx([af.m * af.g / 4] * 4) and y[4] == pytest.approx(af.m * af.g)
    from nominal_loop import closed_loop_nominal

    res = closed_loop_nominal(law_cls(), h=0.005)
    assert res["crash"] is None
    worst = max(max(e[:3]) for e in res["seg_err"].values())
    assert worst < 0.1, res["seg_err"]


# == reading a controller file ===========================================================
def test_components_imports_are_renamed_on_their_own_lines(outside):
    path = outside / "imports.py"
    path.write_text(
        "import math, components.common.airframe\n"
        "import components.common.component as comp  # a comment\n"
        "from components.controller_fmu import contract\n"
        "from  components.controller_fmu.ports import (\n"
        "    CONTROLLER_INPUTS,\n"
        ")\n"
        "def f():\n"
        "    import components\n"
    )
    src = read_source(path)
    pkg = src.package
    assert re.fullmatch(r"uavcosim_own_imports_[0-9a-f]{10}", pkg)
    lines = own_controller._renamed_imports(src).decode().splitlines()
    assert lines == [
        f"import math, {pkg}.common.airframe; import {pkg} as components",
        f"import {pkg}.common.component as comp  # a comment",
        f"from {pkg}.controller_fmu import contract",
        f"from  {pkg}.controller_fmu.ports import (",
        "    CONTROLLER_INPUTS,",
        ")",
        "def f():",
        f"    import {pkg}; import {pkg} as components",
    ]
    shipped = {p.as_posix() for p in src.files}
    assert {
        "controller_fmu/contract.py",
        "controller_fmu/ports.py",
        "common/fmi_slave.py",
    } <= shipped
    assert "controller_fmu/qanftc.py" not in shipped  # only what the file imports
    # the version follows the file
    path.write_text(path.read_text() + "X = 1\n")
    assert read_source(path).digest != src.digest


@pytest.mark.parametrize(
    "text,names",
    [
        ("def f(:\n    pass\n", ["bad.py:1", "syntax error"]),
        ("import os\n\nclass Law:\n    pass\n", ["bad.py", "no controller class"]),
        ("from . import helper\n", ["bad.py:1", "relative import"]),
        ("import orchestration.cli\n", ["bad.py:1", "orchestration"]),
        ("from components.nowhere import x\n", ["bad.py", "components.nowhere"]),
        ("raise RuntimeError('at import')\n", ["bad.py:1", "RuntimeError: at import"]),
    ],
)
def test_a_controller_file_that_cannot_be_built_is_one_line(
    outside, monkeypatch, capsys, text, names
):
    (outside / "bad.py").write_text(text)
    r = main_in(outside, monkeypatch, capsys, "build", "bad.py", "--out", "fmus")
    assert_user_error(r, *names)
    assert not (outside / "fmus").exists() or not list((outside / "fmus").iterdir())


def test_a_missing_controller_file_is_one_line(outside):
    assert_user_error(cli(outside, "build", "missing.py"), "missing.py: file not found")
    r = cli(outside, "run", "--controller", "missing.py", "--scenario", "nominal")
    assert_user_error(r, "--controller: missing.py: file not found")


def test_a_module_beside_the_file_is_refused(outside, monkeypatch, capsys):
    (outside / "helper.py").write_text("K = 1\n")
    (outside / "mine.py").write_text(
        "from components.controller_fmu import contract\nimport helper\n"
    )
    r = main_in(outside, monkeypatch, capsys, "build", "mine.py")
    assert_user_error(r, "mine.py:2", "helper", "beside")


@pytest.mark.parametrize(
    "old,new,names",
    [
        (  # an input list that is not the contract's
            "    Params = MyPdParams\n",
            '    Params = MyPdParams\n    INPUTS = ("x", "y", "z")\n',
            ["my_pd.py", "MyPd.INPUTS must be the contract's"],
        ),
        (  # evaluate returns too few values
            "return [*allocate(u1, u2, u3, u4, p), u1, u2, u3, u4, phi_ref, theta_ref, ax, ay, az]",
            "return [u1, u2, u3, u4]",
            ["my_pd.py", "returned 4 values; the outputs are 13"],
        ),
        (  # advance missing: the class stays abstract
            "    def advance(self, t: float, h: float, u: Sequence[float]) -> None:",
            "    def step(self, t: float, h: float, u: Sequence[float]) -> None:",
            ["my_pd.py", "MyPd does not implement advance"],
        ),
        (  # a law that fails at rest names the file's line
            "        u2 = p.Ix / p.l",
            "        u2 = 1.0 / 0.0 * p.Ix / p.l",
            ["my_pd.py:", "evaluate at rest failed: ZeroDivisionError"],
        ),
    ],
)
def test_a_controller_off_the_contract_is_one_line(outside, monkeypatch, capsys, old, new, names):
    text = template_text("my_pd")
    assert old in text
    (outside / "my_pd.py").write_text(text.replace(old, new))
    r = main_in(outside, monkeypatch, capsys, "build", "my_pd.py", "--out", "fmus")
    assert_user_error(r, *names)


# == the worked example ==================================================================
def test_the_example_lqr_gain_is_the_riccati_solution():
    """Double integrator x'' = u, Q = diag(q1, q2), R = r: K = [sqrt(q1/r),
    sqrt(q2/r + 2 sqrt(q1/r))]; and the example's 16-state loop is stable."""
    lqr = load_file(EXAMPLE, "lqr_example_under_test")
    q1, q2, r = 4.0, 1.0, 0.25
    K = lqr.lqr_gain(
        np.array([[0.0, 1.0], [0.0, 0.0]]),
        np.array([[0.0], [1.0]]),
        np.diag([q1, q2]),
        np.diag([r]),
    )
    assert K[0] == pytest.approx([math.sqrt(q1 / r), math.sqrt(q2 / r + 2 * math.sqrt(q1 / r))])
    law = lqr.LQR()
    A, B = lqr.hover_model(law.p)
    assert np.all(np.linalg.eigvals(A - B @ np.array(law.K)).real < 0)
    with pytest.raises(ValueError, match="imaginary axis"):  # an integral neither weighted
        lqr.LQR(lqr.LQRParams(q_int=(0.0, 0.5, 4.0, 2.0)))


def test_the_doc_lists_the_contract_with_units():
    text = DOC.read_text()
    for port in CONTROLLER_INPUTS + CONTROLLER_OUTPUTS:
        assert re.search(
            rf"^\| `{port}` \| [^|]+ \| {re.escape(CONTRACT_UNITS[port])} \|", text, re.M
        ), port
    assert "examples/own_controller/lqr_controller.py" in text
    assert "docs/own-controller.md" in (ROOT / "README.md").read_text()


# == built and flown (integration) =======================================================
def eos_errors(df: pd.DataFrame, window: float = 1.0) -> np.ndarray:
    """Max |position error| over the last second of every Table 3 segment (oracle: Table 3)."""
    t = df["time"].to_numpy()
    ends = [row[0] for row in TABLE3[1:]] + [t[-1] + 1e-9]
    out = []
    for (_t0, x, y, z, _psi), t_end in zip(TABLE3, ends):
        sel = (t >= t_end - window - 1e-9) & (t < t_end)
        out.append(max(np.max(np.abs(df[f"plant.{a}"][sel] - v)) for a, v in zip("xyz", (x, y, z))))
    return np.array(out)


def read_timeseries(out: Path, summary: dict) -> pd.DataFrame:
    """The run's time series, in the format its summary names (Parquet or CSV)."""
    path = out / summary.get("timeseries", {}).get("file", "timeseries.csv")
    return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)


@pytest.mark.integration
def test_new_then_build_the_template_and_the_example_into_valid_fmus(outside, monkeypatch, capsys):
    monkeypatch.chdir(outside)
    assert main(["new", "controller", "my_pd"]) == 0
    assert main(["build", "my_pd.py", str(EXAMPLE), "--out", "fmus"]) == 0
    printed = capsys.readouterr().out
    fmus = [outside / "fmus" / "MyPd.fmu", outside / "fmus" / "LQR.fmu"]
    for fmu in fmus:
        assert f"built {fmu.relative_to(outside)}" in printed
        assert validate_fmu_file(fmu) == [] and contract_diff(fmu) == []
    assert main(["validate", *map(str, fmus)]) == 0
    assert capsys.readouterr().out.count("OK (fmpy: 0 problem(s), contract: 0 difference(s))") == 2


@pytest.mark.integration
def test_the_example_flies_nominal_within_the_bound(fmu_dir, outside, capsys):
    out = outside / "run"
    argv = ["run", "--scenario", "nominal", "--controller", str(EXAMPLE), "--fmu-dir", str(fmu_dir)]
    assert main([*argv, "--out", str(out), "--no-plots"]) == 0
    assert "outcome: completed" in capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"]["status"] == "completed"
    worst = s["metrics"]["headline"]["end_of_segment_pos_max"]
    err = eos_errors(read_timeseries(out, s))
    assert worst == pytest.approx(err.max(), rel=1e-6)
    assert worst <= EOS_BOUND, err
    # the FMU flown is the one cached for this version of the file, and stays cached
    fmu = controller_fmu(EXAMPLE, fmu_dir)
    assert fmu.parent.parent == fmu_dir / own_controller.OWN_DIR and fmu.name == "LQR.fmu"
    mtime = fmu.stat().st_mtime_ns
    assert controller_fmu(EXAMPLE, fmu_dir) == fmu and fmu.stat().st_mtime_ns == mtime


@pytest.mark.integration
def test_compare_flies_a_controller_file_beside_a_project_controller(fmu_dir, outside):
    out = outside / "cmp"
    argv = ["compare", "--scenario", "nominal", "--controllers", f"pid,{EXAMPLE}"]
    assert (
        main(
            [
                *argv,
                "--stop-time",
                "1",
                "--workers",
                "1",
                "--fmu-dir",
                str(fmu_dir),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert (out / "LQR" / "summary.json").exists() and (out / "PID" / "summary.json").exists()
    assert "LQR" in (out / "report.md").read_text()


def test_read_source_refuses_what_is_no_python_file(outside):
    with pytest.raises(UavCosimError, match="a controller file is a Python file"):
        read_source(outside / "law.txt")
