"""Shared fixtures: FMUs are built once per test session into a temporary folder."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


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
