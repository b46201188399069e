"""Shared fixtures: FMUs are built once per test session into a temporary folder.

A test that needs a built FMU is an integration test by definition: every test using
``fmu_dir`` or ``mock_fmus`` is marked ``integration`` at collection, so that
``-m "not integration"`` (the fast tier) builds no FMU. A guard checks this: every
pythonfmu build in the test process is recorded against the running test, and a test
not marked ``integration`` that built an FMU fails (directly or through a fixture).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FMU_FIXTURES = frozenset({"fmu_dir", "mock_fmus"})
OUTSIDE = "<outside any test>"

_running: list[pytest.Item] = []  # the test being set up, run or torn down
BUILDS: dict[str, list[str]] = {}  # node id -> FMUs built while it was running


def pytest_configure(config: pytest.Config) -> None:
    """Record every FMU built through pythonfmu (the builder behind ``build_fmu`` and the
    mock FMUs) against the test running at the time."""
    from pythonfmu import FmuBuilder

    build = FmuBuilder.build_FMU
    if getattr(build, "_uavcosim_recorded", False):
        return

    def recorded_build_fmu(script_file, *args, **kwargs):
        node = _running[-1].nodeid if _running else OUTSIDE
        BUILDS.setdefault(node, []).append(Path(script_file).name)
        return build(script_file, *args, **kwargs)

    recorded_build_fmu._uavcosim_recorded = True  # type: ignore[attr-defined]
    FmuBuilder.build_FMU = staticmethod(recorded_build_fmu)  # type: ignore[method-assign]


@pytest.hookimpl(tryfirst=True)  # before ``-m`` deselects by marker
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if FMU_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.integration)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item):
    _running.append(item)
    try:
        yield
    finally:
        _running.pop()


@pytest.hookimpl(trylast=True)  # after the fixtures' teardown
def pytest_runtest_teardown(item: pytest.Item) -> None:
    built = BUILDS.get(item.nodeid)
    if built and item.get_closest_marker("integration") is None:
        pytest.fail(
            f"{item.nodeid} built FMU(s) {built} but is not an integration test: "
            "request fmu_dir/mock_fmus or mark it integration",
            pytrace=False,
        )


def pytest_sessionfinish(session: pytest.Session) -> None:
    if OUTSIDE in BUILDS:  # e.g. at import or collection time: no test to fail
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter) -> None:
    n = sum(len(b) for b in BUILDS.values())
    if n:
        terminalreporter.write_line(
            f"uavcosim: {n} FMU build(s) in this process, by {sorted(BUILDS)}"
            if OUTSIDE in BUILDS
            else f"uavcosim: {n} FMU build(s) in this process, by {len(BUILDS)} test(s)"
        )


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """The project's FMUs, built (and validated) once per session.

    ``UAVCOSIM_TEST_FMU_DIR`` points at an existing build folder to reuse it; FMUs that
    are missing or stale there are rebuilt.
    """
    from orchestration.build import available_models, ensure_fmus

    env = os.environ.get("UAVCOSIM_TEST_FMU_DIR")
    out = Path(env) if env else tmp_path_factory.mktemp("fmus")
    ensure_fmus(available_models(), out)
    return out


@pytest.fixture
def fall_system(fmu_dir, tmp_path) -> Path:
    """A system file of the plant alone, 2 m up, with no thrust: it falls (0-5 s at 10 ms;
    free fall crosses z = -0.2 m after about sqrt(2 * 2.2 / 9.81) = 0.67 s)."""
    sysf = tmp_path / "fall.toml"
    sysf.write_text(f"""
name = "fall"
[experiment]
step = 0.01
stop_time = 5.0
[outcome]
takeoff_height = -1.0
[instances.plant]
fmu = "{fmu_dir / "QuadrotorPlant.fmu"}"
require_all_inputs = false
parameters = {{ x0_z = 2.0 }}
""")
    return sysf


@pytest.fixture(scope="session")
def mock_fmus(tmp_path_factory) -> dict[str, Path]:
    """Tiny pythonfmu FMUs for master timing tests (Clock source, Pass-through)."""
    from pythonfmu import FmuBuilder

    out = tmp_path_factory.mktemp("mock_fmus")
    src = Path(__file__).parent / "mock_fmus"
    paths = {}
    for name, script in (("Clock", "uavcosim_mock_clock.py"), ("Pass", "uavcosim_mock_pass.py")):
        paths[name] = Path(FmuBuilder.build_FMU(src / script, dest=out))
    return paths
