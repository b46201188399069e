"""Build the project's FMUs with pythonfmu, complete and validate them.

Each FMU ships a copy of the whole ``components`` package renamed to a name unique to
the FMU and to the source version (``uavcosim_<model>_<hash>``), plus a one-line
top-level slave module of the same kind of name: pythonfmu FMUs share one Python
interpreter per process, and two FMUs (or two versions of one) must never import each
other's modules. The hash covers every source file, so "is this FMU up to date" is a
comparison of names.
"""
from __future__ import annotations

import hashlib
import importlib
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .errors import UavCosimError

COMPONENTS_DIR = Path(__file__).resolve().parent.parent / "components"
DEFAULT_FMU_DIR = Path("build") / "fmus"


@dataclass(frozen=True)
class FmuSpec:
    """Where the slave class of one FMU lives inside ``components``."""

    model: str        # FMU model name (= modelIdentifier = slave class name)
    module: str       # dotted module path below ``components``
    role: str         # plant | injector | reference | controller


FMUS: dict[str, FmuSpec] = {
    "QuadrotorPlant": FmuSpec("QuadrotorPlant", "plant_fmu.slave", "plant"),
    "FaultInjector": FmuSpec("FaultInjector", "fault_fmu.slave", "injector"),
    "Reference": FmuSpec("Reference", "reference_fmu.slave", "reference"),
    "PID": FmuSpec("PID", "controller_fmu.slave_pid", "controller"),
    "QANFTC": FmuSpec("QANFTC", "controller_fmu.slave_qanftc", "controller"),
    "SOSMC": FmuSpec("SOSMC", "controller_fmu.slave_sosmc", "controller"),
}


def available_models() -> list[str]:
    """FMU models whose slave module exists in this checkout."""
    out = []
    for name, spec in FMUS.items():
        if (COMPONENTS_DIR / (spec.module.replace(".", "/") + ".py")).exists():
            out.append(name)
    return out


def source_hash() -> str:
    """Hash of every ``components`` source file and of the pythonfmu version."""
    import pythonfmu

    h = hashlib.sha256(pythonfmu.__version__.encode())
    for f in sorted(COMPONENTS_DIR.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        h.update(str(f.relative_to(COMPONENTS_DIR)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:10]


def unique_module(model: str, digest: str | None = None) -> str:
    """The FMU-unique top-level module name for ``model``."""
    return f"uavcosim_{model.lower()}_{digest or source_hash()}"


def fmu_path(model: str, out_dir: Path | str = DEFAULT_FMU_DIR) -> Path:
    return Path(out_dir) / f"{model}.fmu"


def is_up_to_date(path: Path, model: str, digest: str | None = None) -> bool:
    """True if ``path`` is an FMU of ``model`` built from the current sources."""
    try:
        with zipfile.ZipFile(path) as z:
            name = z.read("resources/slavemodule.txt").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return False
    return name == unique_module(model, digest) + "_slave"


def build_fmu(model: str, out_dir: Path | str = DEFAULT_FMU_DIR, validate: bool = True) -> Path:
    """Build one FMU into ``out_dir`` and return its path.

    Raises :class:`UavCosimError` for an unknown model or a failed validation.
    """
    from pythonfmu import FmuBuilder

    if model not in FMUS:
        raise UavCosimError(f"unknown FMU model {model!r}; known: {sorted(FMUS)}")
    if model not in available_models():
        raise UavCosimError(f"FMU {model!r} has no slave module in this checkout "
                            f"(components/{FMUS[model].module.replace('.', '/')}.py)")
    spec = FMUS[model]
    digest = source_hash()
    pkg = unique_module(model, digest)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="uavcosim_build_") as tmp:
        stage = Path(tmp)
        shutil.copytree(COMPONENTS_DIR, stage / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        script = stage / f"{pkg}_slave.py"
        script.write_text(f'"""pythonfmu entry point of the {model} FMU (generated)."""\n'
                          f"from {pkg}.{spec.module} import {model}  # noqa: F401\n")
        target = out_dir / f"{model}.fmu"
        try:
            FmuBuilder.build_FMU(script, dest=target, project_files=[stage / pkg])
        finally:
            for name in [m for m in sys.modules if m == pkg or m.startswith(pkg + ".")
                         or m == script.stem]:
                del sys.modules[name]
            importlib.invalidate_caches()
            while str(stage) in sys.path:
                sys.path.remove(str(stage))
    if validate:
        problems = validate_fmu_file(target)
        if problems:
            raise UavCosimError(f"{target}: fmpy validation found {len(problems)} problem(s): "
                                + "; ".join(problems))
    return target


def validate_fmu_file(path: Path | str) -> list[str]:
    """Problems reported by ``fmpy.validation.validate_fmu`` (empty list: valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(path)))


def ensure_fmus(models, out_dir: Path | str = DEFAULT_FMU_DIR, force: bool = False,
                progress=None) -> dict[str, Path]:
    """Build the FMUs of ``models`` that are missing or stale; return their paths."""
    digest = source_hash()
    paths = {}
    for model in models:
        path = fmu_path(model, out_dir)
        if force or not is_up_to_date(path, model, digest):
            if progress:
                progress(f"building {model}.fmu")
            build_fmu(model, out_dir)
        paths[model] = path
    return paths


def component_class(model: str) -> type:
    """The pure component class behind an FMU model (for in-process runs)."""
    if model not in available_models():
        raise UavCosimError(f"FMU model {model!r} is not available in this checkout")
    module = importlib.import_module(f"components.{FMUS[model].module}")
    return getattr(module, model).component_cls


def in_process(system):
    """A copy of ``system`` whose instances run the pure components without FMI."""
    import copy

    from fmpy import read_model_description

    clone = copy.deepcopy(system)
    for inst in clone.instances.values():
        if inst.fmu is not None:
            model = read_model_description(str(inst.fmu), validate=False).modelName
            inst.component = component_class(model)
            inst.fmu = None
    return clone
