"""The in-process engine (``--engine in-process``): the project's FMUs run without FMI.

Each FMU's pure component is imported from the FMU archive itself (the package
``resources/uavcosim_<model>_<hash>/`` that pythonfmu runs), after checking that the
package's files hash to the name (``orchestration.build.source_hash``: the shipped files,
the entry template and the pythonfmu version), and the master steps it as a
:class:`~orchestration.engine.units.ComponentUnit`: the same code and the same
floating-point operations as the FMI engine, without the FMI calls. Any other FMU (a
user's controller, a foreign tool's) is refused with one line; ``fmi`` stays the default.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import re
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

from ..errors import SystemFileError
from ..registry import MODELS

if TYPE_CHECKING:
    from ..system import System

ENGINES = ("fmi", "in-process")
DEFAULT_ENGINE = "fmi"
_SLAVE_NAME = re.compile(r"uavcosim_([a-z0-9]+)_([0-9a-f]{10})_slave")


def archive_component(fmu: Path | str, where: str = "") -> type:
    """The pure component class the project's FMU ``fmu`` ships, imported from the archive.

    Raises
    ------
    SystemFileError
        One line naming ``where`` (default: the file): not an FMU of the project's models,
        or its package does not hash to its name (edited, or built with another pythonfmu
        or another version of the entry module).
    """
    from ..build import ENTRY_TEMPLATE

    label = where or str(fmu)
    refuse = f"{label}: --engine in-process runs the project's own FMUs only"
    try:
        z = zipfile.ZipFile(fmu)
    except (OSError, zipfile.BadZipFile) as e:
        raise SystemFileError(f"{label}: not a readable FMU ({e})") from None
    with z:
        try:
            slave = z.read("resources/slavemodule.txt").decode().strip()
        except (KeyError, UnicodeDecodeError):
            raise SystemFileError(f"{refuse}: no uavcosim slave module in it") from None
        match = _SLAVE_NAME.fullmatch(slave)
        model = next((m for m in MODELS if match and m.lower() == match.group(1)), None)
        if match is None or model is None:
            raise SystemFileError(f"{refuse} ({', '.join(MODELS)}); its slave is {slave!r}")
        pkg, digest = slave.removesuffix("_slave"), match.group(2)
        prefix = f"resources/{pkg}/"
        members = sorted(
            (PurePosixPath(n[len(prefix) :]), n)
            for n in z.namelist()
            if n.startswith(prefix) and not n.endswith("/")
        )
        h = hashlib.sha256(_pythonfmu_version().encode())
        h.update(ENTRY_TEMPLATE.encode())
        for rel, name in members:
            h.update(rel.as_posix().encode() + b"\0")
            h.update(z.read(name))
        if h.hexdigest()[:10] != digest:
            raise SystemFileError(
                f"{label}: the {model} FMU's package does not hash to its name {pkg!r} "
                "(changed after the build, or built with another pythonfmu): rebuild it"
            )
        if pkg not in sys.modules:
            _import_package(z, pkg, [name for _, name in members])
    module = importlib.import_module(f"{pkg}.{MODELS[model].slave_module}")
    return getattr(module, model).component_cls


def _pythonfmu_version() -> str:
    import pythonfmu

    return str(pythonfmu.__version__)


def _import_package(z: zipfile.ZipFile, pkg: str, names: list[str]) -> None:
    """Import every module of the package ``pkg`` from the archive (a temporary folder on
    ``sys.path`` for the time of the imports, removed after)."""
    tmp = tempfile.mkdtemp(prefix="uavcosim_inprocess_")
    try:
        for name in names:
            z.extract(name, tmp)
        root = str(Path(tmp, "resources"))
        sys.path.insert(0, root)
        try:
            for name in names:
                rel = PurePosixPath(name).relative_to("resources")
                if rel.suffix == ".py":
                    parts = rel.with_suffix("").parts
                    dotted = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
                    importlib.import_module(dotted)
        finally:
            sys.path.remove(root)
            importlib.invalidate_caches()
    except BaseException:
        for m in [m for m in sys.modules if m == pkg or m.startswith(pkg + ".")]:
            del sys.modules[m]
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def in_process_engine(system: System) -> System:
    """A copy of ``system`` whose FMUs run as the components imported from their archives
    (:func:`archive_component`); the FMU paths stay, for the provenance and the hashes.

    Raises
    ------
    SystemFileError
        An instance whose FMU is not one of the project's (one line naming it).
    """
    clone = copy.copy(system)
    clone.instances = {}
    for name, inst in system.instances.items():
        inst = copy.copy(inst)
        if inst.component is None and inst.fmu is not None:
            inst.component = archive_component(
                inst.fmu, f"{system.source}: instances.{name}.fmu {inst.fmu}"
            )
        clone.instances[name] = inst
    return clone
