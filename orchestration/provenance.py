"""What a run's ``summary.json`` says about where it came from.

The command line, the uavcosim version, the git commit of the checkout the package runs
from (with a ``dirty`` flag), the UTC start and end, the system file, SSP or scenario file
with its SHA-256, and every instance's effective parameter values: the FMU's declared
start values (``modelDescription.xml``; the pure component's defaults in-process) with the
run's own values on top, so the controller's parameters are there even when none was set;
for a controller FMU built from a controller file (``--controller FILE.py``), that file with
its SHA-256.
"""

from __future__ import annotations

import datetime as _dt
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

from .system import System
from .util import sha256_file

PACKAGE_ROOT = Path(__file__).resolve().parent.parent
"""The folder holding ``orchestration/`` (a git checkout when run from one)."""


def utc_now() -> str:
    """The current UTC time, ISO 8601 with a ``Z``."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def version() -> str:
    """The installed uavcosim version (``unknown`` when not installed)."""
    try:
        return metadata.version("uavcosim")
    except metadata.PackageNotFoundError:
        return "unknown"


def git_commit(root: Path = PACKAGE_ROOT) -> dict[str, Any] | None:
    """``{"commit", "dirty"}`` of the checkout at ``root``, or None (no checkout, no git)."""
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        if head.returncode != 0:
            return None
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip())}


def _declared_parameters(fmu: Path) -> dict[str, Any]:
    """Parameter name -> declared start value of an FMU's model description."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    out: dict[str, Any] = {}
    for v in md.modelVariables:
        if v.causality != "parameter":
            continue
        start = v.start
        if v.type == "Real" and start is not None:
            start = float(start)
        elif v.type in ("Integer", "Enumeration") and start is not None:
            start = int(start)
        elif v.type == "Boolean" and start is not None:
            start = str(start).lower() in ("true", "1")
        out[v.name] = start
    return out


def _component_parameters(component: Any) -> dict[str, Any]:
    from components.common.component import flat_parameters

    return {name: default for name, _f, _i, default, _u, _d in flat_parameters(component.Params)}


def effective_parameters(system: System) -> dict[str, dict[str, Any]]:
    """Instance -> parameter -> value in force: declared defaults, then the run's values."""
    out: dict[str, dict[str, Any]] = {}
    for name, inst in system.instances.items():
        try:
            if inst.component is not None:
                base = _component_parameters(inst.component)
            elif inst.fmu is not None and Path(inst.fmu).is_file():
                base = _declared_parameters(Path(inst.fmu))
            else:
                base = {}
        except Exception:  # noqa: BLE001 - provenance must never lose a run's results
            base = {}
        base.update(inst.parameters)
        out[name] = base
    return out


def source_file(path: Path | str | None) -> dict[str, Any] | None:
    """``{"path", "sha256"}`` of a system, SSP or scenario file (a folder: no hash)."""
    if path is None:
        return None
    p = Path(path)
    sha = sha256_file(p) if p.is_file() else None
    return {"path": str(p.resolve()), "sha256": sha}


def provenance(
    system: System,
    command: list[str] | None,
    started: str | None,
    ended: str,
    source: Path | str | None = None,
    controller_file: Path | str | None = None,
) -> dict[str, Any]:
    """The ``provenance`` block of ``summary.json`` (module doc); ``controller_file``: the
    controller file (``.py``) the controller FMU was built from, if any."""
    out = {
        "command": command,
        "uavcosim_version": version(),
        "git": git_commit(),
        "started_utc": started,
        "ended_utc": ended,
        "source": source_file(source),
        "parameters": effective_parameters(system),
    }
    if controller_file is not None:
        out["controller_file"] = source_file(controller_file)
    return out
