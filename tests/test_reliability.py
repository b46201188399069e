"""The reliability catalogue: every bad input, as a user gives it, behaves by the rule.

A user's mistake gets one line naming the thing and exit status 2; nothing computed is
lost, no earlier result is touched and nothing is left in the temporary folder. Each case
of ``CASES`` runs the command line in a fresh process (``python -m orchestration.cli``) in
its own working folder, with ``TMPDIR`` pointing at a private empty folder, and checks:

- the exit status;
- stderr holds exactly one line (besides progress notes) with the expected fragment, and
  no traceback;
- the private temporary folder is empty afterwards, and no results folder was made;
- with ``previous``, an earlier result at ``--out`` (given with ``--overwrite``) is byte for
  byte and time for time what it was, and no ``.partial`` folder is left.

A second part fuzzes the loaders of scenario and system files in-process (hypothesis):
whatever the document, loading it raises nothing but a ``UavCosimError`` (exit 0, 1 or 2).

To add a case, append a :class:`Case` to ``CASES``: placeholders in ``args`` are
``{tmp}`` (the case's working folder, where ``setup`` writes its files) and ``{fmus}``
(the built FMUs; set ``fmus=True``, which makes the case an integration test).
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from orchestration.inputs import MAX_ARCHIVE_MEMBERS, MAX_INPUT_BYTES, MAX_NESTING

# -- files the cases name -------------------------------------------------------------------
MODEL_DESCRIPTION = b'<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0"/>'
PROGRESS = ("building ", "running ", "simulating")  # stderr notes before a refusal


def fake_fmu(path: Path, members: dict[str, bytes] | None = None) -> Path:
    """A zip with a modelDescription.xml: passes the archive checks, not fmpy's."""
    with zipfile.ZipFile(path, "w") as z:
        for name, data in (members or {"modelDescription.xml": MODEL_DESCRIPTION}).items():
            z.writestr(name, data)
    return path


def zip_bomb(path: Path) -> Path:
    """An FMU whose zip directory declares a ~4 GiB member (the sizes a bomb declares are
    what an unpacker inflates; the check must refuse them without inflating anything)."""
    fake_fmu(path, {"modelDescription.xml": MODEL_DESCRIPTION, "resources/zeros.bin": b"0" * 64})
    data = bytearray(path.read_bytes())
    i = data.rfind(b"PK\x01\x02")  # the central directory entry of the last member
    struct.pack_into("<I", data, i + 24, 0xFFFFFFF0)  # its uncompressed size
    path.write_bytes(bytes(data))
    return path


def many_members(path: Path) -> Path:
    members = {f"resources/f{i}": b"" for i in range(MAX_ARCHIVE_MEMBERS + 1)}
    return fake_fmu(path, {"modelDescription.xml": MODEL_DESCRIPTION, **members})


def truncated_zip(path: Path) -> Path:
    fake_fmu(path, {"modelDescription.xml": MODEL_DESCRIPTION, "resources/a": b"x" * 4000})
    path.write_bytes(path.read_bytes()[:1500])  # the central directory is gone
    return path


def stripped_fmu(fmus: Path, tmp: Path, name: str, skip: str) -> Path:
    """The built QANFTC FMU without the members under ``skip`` (an incomplete FMU)."""
    with zipfile.ZipFile(fmus / "QANFTC.fmu") as src, zipfile.ZipFile(tmp / name, "w") as z:
        for n in src.namelist():
            if not n.startswith(skip):
                z.writestr(n, src.read(n))
    return tmp / name


def corrupt_fmu(fmus: Path, tmp: Path, name: str) -> Path:
    """The built QANFTC FMU with bytes flipped inside its binary's compressed data."""
    data = bytearray((fmus / "QANFTC.fmu").read_bytes())
    with zipfile.ZipFile(fmus / "QANFTC.fmu") as z:
        info = z.getinfo("binaries/linux64/QANFTC.so")
    start = info.header_offset + 30 + len(info.filename.encode()) + 100
    for i in range(start, start + 64):
        data[i] ^= 0xFF
    (tmp / name).write_bytes(bytes(data))
    return tmp / name


def deep_json(depth: int = 100_000) -> str:
    return '{"events": ' + "[" * depth + "]" * depth + "}"


def deep_toml(depth: int = 100_000) -> str:
    return "references = " + "[" * depth + "]" * depth + "\n"


def system_text(fmu: str, extra: str = "", experiment: str = "step = 0.01\nstop_time = 1.0") -> str:
    return (
        f"[experiment]\n{experiment}\n{extra}\n[instances.plant]\n"
        f'fmu = "{fmu}"\nrequire_all_inputs = false\n'
    )


def write(name: str, text: str) -> Callable[[Path], None]:
    return lambda tmp: (tmp / name).write_text(text)


def sparse(name: str, size: int) -> Callable[[Path], None]:
    def make(tmp: Path) -> None:
        with open(tmp / name, "wb") as f:
            f.truncate(size)

    return make


def with_fake_fmu(name: str, text: Callable[[Path], str]) -> Callable[[Path], None]:
    """A fake FMU ``plant.fmu`` and the file ``name`` whose text names it."""

    def make(tmp: Path) -> None:
        fake_fmu(tmp / "plant.fmu")
        (tmp / name).write_text(text(tmp))

    return make


def both(*steps: Callable[[Path], object]) -> Callable[[Path], None]:
    def make(tmp: Path) -> None:
        for step in steps:
            step(tmp)

    return make


# -- the catalogue --------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One bad input: the command, the expected exit status and message fragment."""

    id: str
    args: tuple[str, ...]
    code: int
    message: str
    setup: Callable[[Path], object] | None = None
    fmus: bool = False  # needs the built FMUs ({fmus}): an integration test
    setup_fmus: Callable[[Path, Path], object] | None = None  # (tmp, fmus): from built FMUs
    previous: bool = False  # an earlier result at {tmp}/prev must survive
    skip_as_root: bool = False  # permissions do not bind root


RUN = ("run", "--no-plots", "--stop-time", "0.01")
CASES: list[Case] = [
    # bounded, typed input reading: refused before anything is opened or parsed
    Case("scenario-directory", ("run", "--scenario", "{tmp}/d"), 2,
         "d: a directory, not a regular file", lambda tmp: (tmp / "d").mkdir()),
    Case("scenario-fifo", ("run", "--scenario", "{tmp}/fifo.toml"), 2,
         "fifo.toml: a FIFO, not a regular file", lambda tmp: os.mkfifo(tmp / "fifo.toml")),
    Case("scenario-dev-zero", ("run", "--scenario", "/dev/zero"), 2,
         "/dev/zero: a character device, not a regular file"),
    Case("scenario-too-large", ("run", "--scenario", "{tmp}/big.toml"), 2,
         "is larger than the 16 MiB limit", sparse("big.toml", MAX_INPUT_BYTES + 1)),
    Case("scenario-json-100000-deep", ("run", "--scenario", "{tmp}/deep.json"), 2,
         f"deep.json: nested deeper than the limit of {MAX_NESTING}",
         write("deep.json", deep_json())),
    Case("scenario-toml-100000-deep", ("run", "--scenario", "{tmp}/deep.toml"), 2,
         f"deep.toml: nested deeper than the limit of {MAX_NESTING}",
         write("deep.toml", deep_toml())),
    Case("scenario-json-65-deep", ("run", "--scenario", "{tmp}/d65.json"), 2,
         "nested deeper than the limit", write("d65.json", deep_json(MAX_NESTING + 1))),
    Case("system-plant-fmu-dev-zero", ("run", "--system", "{tmp}/sys.toml"), 2,
         "sys.toml: instances.plant.fmu: /dev/zero: a character device",
         write("sys.toml", system_text("/dev/zero"))),
    Case("system-plant-fmu-directory", ("run", "--system", "{tmp}/sys.toml"), 2,
         "instances.plant.fmu: ", both(lambda tmp: (tmp / "f.fmu").mkdir(),
                                       write("sys.toml", system_text("f.fmu")))),
    Case("system-plant-fmu-zip-bomb", ("run", "--system", "{tmp}/sys.toml"), 2,
         "instances.plant.fmu: ", both(lambda tmp: zip_bomb(tmp / "bomb.fmu"),
                                       write("sys.toml", system_text("bomb.fmu")))),
    Case("system-too-large", ("run", "--system", "{tmp}/sys.toml"), 2,
         "larger than the 16 MiB limit", sparse("sys.toml", MAX_INPUT_BYTES + 1)),
    Case("system-fifo", ("run", "--system", "{tmp}/sys.json"), 2,
         "sys.json: a FIFO, not a regular file", lambda tmp: os.mkfifo(tmp / "sys.json")),
    Case("ssd-fifo", ("run", "--system", "{tmp}/s.ssd"), 2,
         "s.ssd: a FIFO, not a regular file", lambda tmp: os.mkfifo(tmp / "s.ssd")),
    Case("ssd-too-large", ("run", "--system", "{tmp}/s.ssd"), 2,
         "larger than the 16 MiB limit", sparse("s.ssd", MAX_INPUT_BYTES + 1)),
    Case("ssp-zip-bomb", ("run", "--system", "{tmp}/b.ssp"), 2,
         "b.ssp: unpacks to ", lambda tmp: zip_bomb(tmp / "b.ssp")),
    Case("ssp-not-a-zip", ("run", "--system", "{tmp}/t.ssp"), 2,
         "t.ssp: not an SSP archive", write("t.ssp", "not a zip")),
    Case("controller-text-file", ("run", "--controller", "{tmp}/x.fmu"), 2,
         "--controller: ", write("x.fmu", "hello")),
    Case("controller-truncated", ("run", "--controller", "{tmp}/t.fmu"), 2,
         "not an FMU (not a zip archive)", lambda tmp: truncated_zip(tmp / "t.fmu")),
    Case("controller-no-model-description", ("run", "--controller", "{tmp}/n.fmu"), 2,
         "not an FMU (no modelDescription.xml in the archive)",
         lambda tmp: fake_fmu(tmp / "n.fmu", {"a.txt": b"x"})),
    Case("controller-zip-bomb", ("run", "--controller", "{tmp}/b.fmu"), 2,
         "MiB, more than the 1024 MiB limit",
         lambda tmp: zip_bomb(tmp / "b.fmu")),
    Case("controller-too-many-members", ("run", "--controller", "{tmp}/m.fmu"), 2,
         f"members, more than the limit of {MAX_ARCHIVE_MEMBERS}",
         lambda tmp: many_members(tmp / "m.fmu")),
    Case("controller-directory", ("run", "--controller", "{tmp}/dir.fmu"), 2,
         "dir.fmu: a directory, not a regular file", lambda tmp: (tmp / "dir.fmu").mkdir()),
    Case("validate-text-file", ("validate", "{tmp}/x.fmu"), 2,
         "validate: ", write("x.fmu", "hello")),
    Case("validate-truncated", ("validate", "{tmp}/t.fmu"), 2,
         "not an FMU (not a zip archive)", lambda tmp: truncated_zip(tmp / "t.fmu")),
    Case("validate-no-model-description", ("validate", "{tmp}/n.fmu"), 2,
         "no modelDescription.xml", lambda tmp: fake_fmu(tmp / "n.fmu", {"a.txt": b"x"})),
    Case("validate-bad-xml", ("validate", "{tmp}/x.fmu"), 2,
         "validate: cannot read the FMU",
         lambda tmp: fake_fmu(tmp / "x.fmu", {"modelDescription.xml": b"<not xml"})),
    Case("validate-dev-zero", ("validate", "/dev/zero"), 2, "a character device"),
    # validation at load time
    Case("scenario-seed-beyond-int32", ("run", "--scenario", "{tmp}/s.toml"), 2,
         "seed: expected an integer in [-2147483648, 2147483647]",
         write("s.toml", "seed = 1099511627776\n")),
    Case("scenario-mass0-infinite", ("run", "--scenario", "{tmp}/s.json"), 2,
         "mass0: expected a finite positive number, got inf",
         write("s.json", '{"mass0": Infinity}')),
    Case("scenario-mass-events-negative", ("run", "--scenario", "{tmp}/s.toml"), 2,
         "events: events make the mass non-positive",
         write("s.toml", '[[events]]\ntime = 40.0\ntarget = "mass"\naction = "add"\n'
                         'value = -1.0\n[[events]]\ntime = 45.0\ntarget = "mass"\n'
                         'action = "add"\nvalue = -1.0\n')),
    Case("scenario-huge-integer-time", ("run", "--scenario", "{tmp}/s.json"), 2,
         "events[0].time: value must be finite",
         write("s.json", '{"events": [{"time": 1' + "0" * 400 + ', "target": "d_x", '
                         '"action": "set", "value": 1}]}')),
    Case("system-outcome-ghost", ("run", "--system", "{tmp}/sys.toml"), 2,
         "outcome.instance: 'ghost' is not an instance of this system",
         with_fake_fmu("sys.toml", lambda tmp: system_text(
             str(tmp / "plant.fmu"), '[outcome]\ninstance = "ghost"')),),
    Case("system-position-bound-zero", ("run", "--system", "{tmp}/sys.toml"), 2,
         "outcome.position_bound: must be a positive number, got 0.0",
         with_fake_fmu("sys.toml", lambda tmp: system_text(
             str(tmp / "plant.fmu"), "[outcome]\nposition_bound = 0.0"))),
    Case("system-step-count", ("run", "--system", "{tmp}/sys.toml"), 2,
         "experiment.step: 1e-09 s from 0 to 70 s is 7e+10 steps, more than the limit",
         with_fake_fmu("sys.toml", lambda tmp: system_text(
             str(tmp / "plant.fmu"), experiment="step = 1e-9\nstop_time = 70.0"))),
    Case("system-missing-fmu", ("run", "--system", "{tmp}/sys.toml"), 2,
         "instances.plant.fmu: FMU file not found", write("sys.toml", system_text("no.fmu"))),
    Case("step-1e-9", ("run", "--step", "1e-9", "--fmu-dir", "{fmus}"), 2,
         "is 7e+10 steps, more than the limit of 1e+08", fmus=True),
    Case("controller-without-binary", (*RUN, "--controller", "{tmp}/nb.fmu", "--fmu-dir",
                                       "{fmus}"), 2,
         "nb.fmu: no binary for this platform (binaries/linux64/QANFTC.so)", fmus=True,
         setup_fmus=lambda tmp, fmus: stripped_fmu(fmus, tmp, "nb.fmu", "binaries/")),
    Case("controller-without-slave-module", (*RUN, "--controller", "{tmp}/nr.fmu",
                                             "--fmu-dir", "{fmus}"), 2,
         "a PythonFMU archive without its slave module", fmus=True,
         setup_fmus=lambda tmp, fmus: stripped_fmu(fmus, tmp, "nr.fmu", "resources/")),
    Case("controller-corrupt-member", (*RUN, "--controller", "{tmp}/c.fmu", "--fmu-dir",
                                       "{fmus}"), 2, "c.fmu: ", fmus=True,
         setup_fmus=lambda tmp, fmus: corrupt_fmu(fmus, tmp, "c.fmu")),
    Case("param-unknown", (*RUN, "--param", "controller.nosuch=1", "--fmu-dir", "{fmus}",
                           "--out", "{tmp}/prev", "--overwrite"), 2,
         "instances.controller.parameters.nosuch: the FMU of 'controller' has no variable",
         fmus=True, previous=True),
    Case("param-configuration-bogus", (*RUN, "--param", "controller.configuration=bogus",
                                       "--fmu-dir", "{fmus}", "--out", "{tmp}/prev",
                                       "--overwrite"), 2,
         "QANFTC parameter 'configuration': 'bogus' is not one of", fmus=True, previous=True),
    Case("param-max-substep-zero", (*RUN, "--param", "plant.max_substep=0", "--fmu-dir",
                                    "{fmus}", "--out", "{tmp}/prev", "--overwrite"), 2,
         "max_substep must be finite and > 0 s, got 0.0", fmus=True, previous=True),
    Case("param-max-substep-nan", (*RUN, "--param", "plant.max_substep=NaN", "--fmu-dir",
                                   "{fmus}"), 2, "max_substep must be finite", fmus=True),
    Case("param-seed-beyond-int32", (*RUN, "--param", "injector.seed=1099511627776",
                                     "--fmu-dir", "{fmus}"), 2,
         "does not fit an FMI Integer (32 bits", fmus=True),
    Case("param-boolean-given-3", (*RUN, "--param", "plant.limit_thrust=3", "--fmu-dir",
                                   "{fmus}"), 2, "limit_thrust: a Boolean parameter, got 3",
         fmus=True),
    Case("param-real-given-text", (*RUN, "--param", "plant.max_substep=fast", "--fmu-dir",
                                   "{fmus}"), 2, "max_substep: a Real parameter, got 'fast'",
         fmus=True),
    Case("param-mass0-negative", (*RUN, "--param", "injector.mass0=-1", "--fmu-dir",
                                  "{fmus}"), 2, "parameter 'mass0' must be finite and positive",
         fmus=True),
    Case("param-events-mass-negative", (*RUN, "--param", 'injector.events=[{"time": 0.0, '
                                        '"target": "mass", "action": "add", "value": -2}]',
                                        "--fmu-dir", "{fmus}"), 2,
         "events make the mass non-positive", fmus=True),
    Case("out-is-a-file", (*RUN, "--fmu-dir", "{fmus}", "--out", "{tmp}/file"), 2,
         "exists and is not a folder", lambda tmp: (tmp / "file").write_text("x"), fmus=True),
    Case("out-under-proc", (*RUN, "--fmu-dir", "{fmus}", "--out", "/proc/uavcosim-test"), 2,
         "--out /proc/uavcosim-test", fmus=True),
    Case("out-read-only", (*RUN, "--fmu-dir", "{fmus}", "--out", "{tmp}/ro/run"), 2,
         "--out ", lambda tmp: (tmp / "ro").mkdir(mode=0o555), fmus=True, skip_as_root=True),
]  # fmt: skip


def _previous_result(tmp: Path) -> dict[str, tuple[bytes, int]]:
    prev = tmp / "prev"
    prev.mkdir()
    (prev / "summary.json").write_text('{"outcome": {"status": "completed"}}\n')
    (prev / "timeseries.csv").write_text("time,plant.z\n0,0\n")
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in prev.iterdir()}


def run_case(case: Case, tmp: Path, fmus: Path | None = None) -> None:
    if case.skip_as_root and os.geteuid() == 0:
        pytest.skip("permissions do not bind root")
    work, private_tmp = tmp / "work", tmp / "tmpdir"
    work.mkdir()
    private_tmp.mkdir()
    if case.setup is not None:
        case.setup(work)
    if case.setup_fmus is not None:
        assert fmus is not None, "a case that makes files from the built FMUs needs fmus=True"
        case.setup_fmus(work, fmus)
    before = _previous_result(work) if case.previous else None
    args = [a.replace("{tmp}", str(work)).replace("{fmus}", str(fmus)) for a in case.args]
    env = {**os.environ, "TMPDIR": str(private_tmp)}
    r = subprocess.run(
        [sys.executable, "-m", "orchestration.cli", *args],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == case.code, r.stderr[-3000:]
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith(PROGRESS)]
    assert len(lines) == 1 and case.message in lines[0], r.stderr[-3000:]
    assert not list(private_tmp.iterdir()), f"left in temp: {sorted(private_tmp.iterdir())}"
    if case.code == 2:
        results = work / "results"
        assert not results.exists() or not list(results.iterdir()), "a results folder was made"
    if before is not None:
        prev = work / "prev"
        after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in prev.iterdir()}
        assert after == before, "the earlier result was touched"
        assert not list(work.glob("prev.*")), sorted(work.glob("prev.*"))


@pytest.mark.parametrize("case", [c for c in CASES if not c.fmus], ids=lambda c: c.id)
def test_bad_input_without_fmus(case: Case, tmp_path: Path):
    run_case(case, tmp_path)


@pytest.mark.parametrize("case", [c for c in CASES if c.fmus], ids=lambda c: c.id)
def test_bad_input_with_fmus(case: Case, tmp_path: Path, fmu_dir: Path):
    run_case(case, tmp_path, fmu_dir)


def test_the_catalogue_ids_are_unique():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))


def test_the_memory_estimate_refuses_a_recording_larger_than_the_machine():
    from orchestration.preflight import RECORD_MEMORY_FRACTION, check_memory, physical_memory
    from orchestration.system import Instance, System

    total = physical_memory()
    if total is None:
        pytest.skip("this OS does not report its physical memory")
    system = System("m", {"a": Instance("a", fmu=Path("a.fmu"))}, [], step=1e-6, stop_time=99.0)
    columns = math.ceil(RECORD_MEMORY_FRACTION * total / 8 / (system.n_steps + 2)) + 1
    with pytest.raises(Exception, match=r"experiment: recording 99000002 rows x \d+ columns"):
        check_memory(system, columns)
    check_memory(system, columns - 2)  # just under the limit: accepted


# -- fuzzing the loaders (in-process) -----------------------------------------------------
hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from orchestration.errors import UavCosimError  # noqa: E402
from orchestration.scenario import load_scenario, standard_system  # noqa: E402
from orchestration.system import load_system  # noqa: E402
from orchestration.util import json_text, to_jsonable  # noqa: E402

SCENARIO_KEYS = ["name", "description", "seed", "mass0", "stop_time", "references", "events"]
EVENT_KEYS = ["time", "until", "target", "action", "value"]
SYSTEM_KEYS = ["name", "experiment", "outcome", "instances", "connections", "meta"]
WORDS = ["rotor1", "d_x", "mass", "loss", "set", "add", "bias", "plant", "injector",
         "uniform", "gauss-seidel", "plant.z", "injector.F1", "fmu", "parameters"]  # fmt: skip

# no lone surrogates in generated strings: TOML cannot write them (the raw-text case has them)
chars = st.characters(exclude_categories=["Cs"])
leaves = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.sampled_from([2**31, -(2**31) - 1, 10**400, -(10**400)])  # past int32, past float
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from(WORDS)
    | st.text(chars, max_size=8)
)
keys = st.sampled_from(SCENARIO_KEYS + EVENT_KEYS + SYSTEM_KEYS + WORDS) | st.text(
    chars, max_size=6
)
values = st.recursive(
    leaves,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=4),
    max_leaves=24,
)
documents = st.dictionaries(keys, values, max_size=6)

VALID_SCENARIO = {
    "name": "gust",
    "seed": 3,
    "mass0": 1.87,
    "stop_time": 40.0,
    "references": [[0.0, 1.0, 1.0, 1.0, 0.0], [20.0, 2.0, 2.0, 2.0, 0.5]],
    "events": [
        {"time": 30.0, "until": 32.0, "target": "d_x", "action": "add", "value": 2.0},
        {"time": {"uniform": [1.0, 5.0]}, "target": "rotor1", "action": "loss", "value": 0.5},
        {"time": 10.0, "target": "mass", "action": "set", "value": 1.1},
    ],
}


def valid_system(fmu: str) -> dict:
    return {
        "name": "s",
        "experiment": {"step": 0.01, "stop_time": 1.0, "algorithm": "jacobi"},
        "outcome": {"instance": "plant", "position_bound": 50.0},
        "instances": {"plant": {"fmu": fmu, "parameters": {"x0_z": 2.0}}},
        "connections": [{"from": "plant.z", "to": "plant.x0_z"}],
        "meta": {"note": [1, 2, {"a": None}]},
    }


@st.composite
def mutated(draw, base: dict) -> dict:
    """``base`` with a few leaves or tables replaced, removed or added."""
    doc = json.loads(json.dumps(base))
    for _ in range(draw(st.integers(1, 4))):
        node, key = doc, None  # a container, and one of its keys (None: add to it)
        while True:
            children = list(node.items()) if isinstance(node, dict) else list(enumerate(node))
            if not children:
                break
            k, child = children[draw(st.integers(0, len(children) - 1))]
            if isinstance(child, (dict, list)) and draw(st.booleans()):
                node = child  # go down
                continue
            key = k if draw(st.integers(0, 4)) else None
            break
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace" and key is not None:
            node[key] = draw(values)
        elif action == "delete" and key is not None:
            del node[key]
        elif isinstance(node, dict):
            node[draw(keys)] = draw(values)
        else:
            node.append(draw(values))
    return doc


def toml_value(v) -> str | None:
    """``v`` as an inline TOML value (None: TOML cannot say it, e.g. null)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, str)):
        return json.dumps(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, list):
        items = [toml_value(x) for x in v]
        return None if None in items else "[" + ", ".join(items) + "]"  # type: ignore[arg-type]
    if isinstance(v, dict):
        items = [(json.dumps(k), toml_value(x)) for k, x in v.items()]
        return "{" + ", ".join(f"{k} = {x}" for k, x in items if x is not None) + "}"
    return None


def toml_text(doc: dict) -> str:
    lines = [f"{json.dumps(k)} = {t}" for k, v in doc.items() if (t := toml_value(v)) is not None]
    return "\n".join(lines) + "\n"


FUZZ = settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def load_or_refuse(load: Callable, text: str, path: Path) -> object | None:
    """``load`` of ``path`` holding ``text``: the loaded object, or None for a refusal (a
    UavCosimError, exit 2); anything else propagates and fails the test."""
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        return load(path)
    except UavCosimError as e:
        assert "\n" not in str(e).strip(), f"a refusal of more than one line: {e}"
        return None


def through_the_run_path(loaded, fuzz_dir: Path) -> None:
    """What a run does next with a loaded file, short of flying: its system and the
    configuration that goes to summary.json."""
    from orchestration.scenario import Scenario

    if isinstance(loaded, Scenario):
        loaded = standard_system(fuzz_dir / "c.fmu", fuzz_dir, loaded, stop_time=1.0)
    json_text(to_jsonable(loaded.to_dict()))


@FUZZ
@given(doc=documents | mutated(VALID_SCENARIO), as_json=st.booleans())
def test_fuzzed_scenario_files_load_or_are_refused(fuzz_dir, doc, as_json):
    text = json.dumps(doc) if as_json else toml_text(doc)
    loaded = load_or_refuse(load_scenario, text, fuzz_dir / ("s.json" if as_json else "s.toml"))
    if loaded is not None:
        through_the_run_path(loaded, fuzz_dir)


@FUZZ
@given(data=st.data(), as_json=st.booleans())
def test_fuzzed_system_files_load_or_are_refused(fuzz_dir, data, as_json):
    fmu = str(fake_fmu(fuzz_dir / "plant.fmu"))
    doc = data.draw(documents | mutated(valid_system(fmu)))
    text = json.dumps(doc) if as_json else toml_text(doc)
    loaded = load_or_refuse(load_system, text, fuzz_dir / ("y.json" if as_json else "y.toml"))
    if loaded is not None:
        through_the_run_path(loaded, fuzz_dir)


@FUZZ
@given(text=st.text(max_size=200), cut=st.integers(0, 400), as_json=st.booleans())
def test_fuzzed_bytes_and_cut_files_are_refused_cleanly(fuzz_dir, text, cut, as_json):
    valid = json.dumps(VALID_SCENARIO) if as_json else toml_text(VALID_SCENARIO)
    path = fuzz_dir / ("b.json" if as_json else "b.toml")
    for candidate in (text, valid[:cut] + text + valid[cut:]):
        loaded = load_or_refuse(load_scenario, candidate, path)
        if loaded is not None:
            through_the_run_path(loaded, fuzz_dir)


def test_parameters_are_checked_before_any_results_folder(
    fmu_dir: Path, tmp_path: Path, monkeypatch
):
    """A bad ``--param`` is refused before the results folder (even ``.partial``) exists."""
    import orchestration.app.run as R
    from orchestration.errors import UavCosimError

    def touched(*args, **kwargs):
        raise AssertionError("the results folder was touched before the parameters were checked")

    monkeypatch.setattr(R, "check_out", touched)
    monkeypatch.setattr(R, "ResultsFolder", touched)
    req = R.RunRequest(
        fmu_dir=fmu_dir,
        controller="qanftc",
        scenario="paper",
        stop_time=1.0,
        step=0.01,
        params=[("controller", "nosuch", 1.0)],
        out=tmp_path / "out",
        plots=False,
    )
    with pytest.raises(UavCosimError, match="nosuch"):
        R.run(req)
    assert not list(tmp_path.iterdir())


def test_an_fmu_that_fails_to_unpack_leaves_no_temp_folder(tmp_path: Path, monkeypatch):
    """fmpy's ``extract`` leaves its folder behind when a member is corrupt; ours not."""
    import tempfile
    import zipfile

    from orchestration.engine.units import extract_fmu

    fmu = tmp_path / "Corrupt.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>" * 50)
        z.writestr("resources/data.bin", b"\0" * 4096)
    raw = bytearray(fmu.read_bytes())
    at = raw.index(b"resources/data.bin", 40) + len("resources/data.bin")  # local header
    raw[at + 5 : at + 25] = b"\xff" * 20  # damage the deflated stream of the second member
    fmu.write_bytes(bytes(raw))
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    with pytest.raises(Exception):  # noqa: B017, PT011 - zlib.error or BadZipFile
        extract_fmu(fmu)
    assert not list(scratch.iterdir())


@pytest.mark.parametrize("when", ["mid-run", "at-close", "summary"])
def test_a_full_disk_ends_the_run_with_an_error_outcome(
    fmu_dir: Path, tmp_path: Path, monkeypatch, capsys, when: str
):
    """ENOSPC while writing results: the time series (mid-run, or its last rows at close)
    gives outcome ``error`` with the summary written and exit 1; a summary that cannot be
    written either gives one line and exit 1. No traceback, no temp folder left."""
    import errno
    import tempfile

    from orchestration.cli import main
    from orchestration.engine import observers

    full = OSError(errno.ENOSPC, "No space left on device")

    def disk_full(self, block):
        raise full

    if when == "mid-run":
        monkeypatch.setattr(observers.TimeseriesWriter.__init__, "__defaults__", (20,))
        calls = {"n": 0}
        orig = observers._ParquetSink.write

        def write(self, block):
            calls["n"] += 1
            if calls["n"] >= 3:
                raise full
            orig(self, block)

        monkeypatch.setattr(observers._ParquetSink, "write", write)
    elif when == "at-close":
        monkeypatch.setattr(observers._ParquetSink, "write", disk_full)
    else:
        import orchestration.results as results

        def no_space(*args, **kwargs):
            raise OSError(errno.ENOSPC, "No space left on device", "summary.json")

        monkeypatch.setattr(results, "json_text", no_space)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    out = tmp_path / "run"
    code = main(
        ["run", "--controller", "pid", "--scenario", "nominal", "--step", "0.01"]
        + ["--stop-time", "1", "--no-plots", "--fmu-dir", str(fmu_dir), "--out", str(out), "-q"]
    )
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 1
    assert not any("Traceback" in ln for ln in err)
    assert not list(scratch.iterdir())
    if when == "summary":
        assert len(err) == 1 and "cannot write" in err[0] and "No space left" in err[0]
        return
    summary = json.loads((out / "summary.json").read_text())
    o = summary["outcome"]
    assert o["status"] == "error" and "cannot write the time series" in o["reason"]
    assert "No space left on device" in o["reason"]
    if when == "mid-run":  # two chunks of 20 rows reached the file before the disk filled
        assert "after 40 rows" in o["reason"] and o["time"] == pytest.approx(0.59)
    else:
        assert "the flight itself ended completed" in o["reason"]
    assert summary["steps"] > 0 and summary["metrics"]  # the flight's data was kept
