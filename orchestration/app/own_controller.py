"""Bring your own controller: a template to start from, and the FMU of a controller file.

A *controller file* is a Python file in any folder that defines one subclass of
``ControllerComponent`` (``components/controller_fmu/contract.py``): the contract's 16
inputs and 10 outputs (plus ``diag.*`` outputs), a frozen ``Params`` dataclass of ``param``
fields (``components/common/component.py``), ``evaluate`` and ``advance``. It imports from
``components`` absolutely (``from components.x import y``), from the standard library and
from installed packages, and from nothing beside it.

:func:`build_controller` stages an FMU package named ``uavcosim_own_<stem>_<hash>``
(``<hash>``: 10 hex digits of the controller file, the ``components`` files it imports,
transitively, the generated modules, this builder and pythonfmu's version): those
``components`` files; the controller file as ``own.py``, its ``components`` imports renamed
to the package on the same lines (tracebacks keep the file's line numbers); a generated
slave ``own_slave.py``, a ``ComponentSlave`` named like the controller class; and the entry
module ``<package>_slave.py`` (``orchestration/build.py``). The class is found by importing
the staged copy and checked in-process (contract ports and units, parameter types, one
``evaluate`` and ``advance`` at rest), then built with pythonfmu, validated by fmpy and its
ports diffed against the contract. :func:`controller_fmu` (``--controller FILE.py``) keeps
the FMU in ``<FMU folder>/own/<stem>_<hash>/<Class>.fmu`` and builds only a new version.
Every refusal is a :class:`UavCosimError` of one line naming the file.
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import importlib
import inspect
import keyword
import math
import re
import shutil
import sys
import tempfile
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from components.common.component import flat_parameters
from components.controller_fmu.contract import CONTRACT_DESCRIPTIONS
from components.controller_fmu.ports import (
    CONTRACT_UNITS,
    CONTROLLER_INPUTS,
    CONTROLLER_OUTPUTS,
    DIAG_PREFIX,
)

from ..build import (
    COMPONENTS_DIR,
    ENTRY_TEMPLATE,
    PACKAGE,
    build_staged,
    forget_modules,
    is_up_to_date,
    unique_module,
    walk_modules,
)
from ..errors import UavCosimError
from ..registry import MODELS
from ..system import DEFAULT_STEP

OWN_DIR = "own"
"""Folder below the FMU folder holding the FMUs of controller files, one per version."""
OWN_MODULE = "own"  # the controller file inside the FMU package
OWN_SLAVE_MODULE = "own_slave"  # the generated slave inside the FMU package
SOURCE_SUFFIX = ".py"
TEMPLATE = Path(__file__).resolve().parent.parent / "templates" / "template_controller.py"
TEMPLATE_MODULE, TEMPLATE_CLASS = "template_controller", "TemplateController"
RESERVED_NAMES = (PACKAGE, "orchestration")  # a file of that name would shadow the package
BASE_CLASS = "ControllerComponent"

SLAVE_TEMPLATE = '''"""FMU slave {model} of the controller file {source} (uavcosim build)."""
from .common.fmi_slave import ComponentSlave
from .{own} import {model} as _Law


class {model}(ComponentSlave):
    component_cls = _Law
    description = {description!r}
    author = ""
'''


def is_controller_file(value: str | Path) -> bool:
    """True if a ``--controller`` or ``build`` argument names a controller file (``.py``)."""
    return str(value).lower().endswith(SOURCE_SUFFIX)


def _label(path: Path, where: str | None) -> str:
    return f"{where}: {path}" if where else str(path)


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


# == the template ========================================================================
def class_name(name: str) -> str:
    """The controller class of the module ``name``: its ``_``-separated words capitalised."""
    return "".join(w[0].upper() + w[1:] for w in name.split("_") if w) or name


def check_name(name: str) -> str:
    """The class name for a new controller module ``name``; ``UavCosimError`` if ``name``
    is no ASCII Python identifier, a keyword, a project package, or makes the class name of
    a project model."""
    if not (name.isascii() and name.isidentifier()) or keyword.iskeyword(name):
        raise UavCosimError(
            f"NAME {name!r} is not a Python identifier (ASCII letters, digits and _, "
            "not starting with a digit, no keyword)"
        )
    if name in RESERVED_NAMES:
        raise UavCosimError(f"NAME {name!r} would shadow the {name} package; choose another")
    cls = class_name(name)
    if cls in MODELS:
        raise UavCosimError(
            f"NAME {name!r} makes the class {cls}, a model of the project; choose another"
        )
    return cls


def template_text(name: str) -> str:
    """The controller file ``uavcosim new controller name`` writes."""
    text = TEMPLATE.read_text(encoding="utf-8")
    return text.replace(TEMPLATE_CLASS, class_name(name)).replace(TEMPLATE_MODULE, name)


def readme_text(name: str) -> str:
    """The ``README.md`` written beside a new controller file: commands and the contract."""
    cls = class_name(name)
    from components.plant_fmu.quadrotor import QuadrotorModel

    # the measured states mean what the plant outputs under those names
    meaning = {**QuadrotorModel.DESCRIPTIONS, **CONTRACT_DESCRIPTIONS}
    rows = [f"| `{n}` | in | {CONTRACT_UNITS[n]} | {meaning[n]} |" for n in CONTROLLER_INPUTS]
    rows += [
        f"| `{n}` | out | {CONTRACT_UNITS[n]} | {CONTRACT_DESCRIPTIONS[n]} |"
        for n in CONTROLLER_OUTPUTS
    ]
    return f"""# {cls}: a controller for uavcosim

`{name}.py` is a controller file: the class `{cls}` (a `ControllerComponent`) is the law,
`{cls}Params` its parameters. Its docstring says what to edit. Build, check and fly it:

```bash
uavcosim build {name}.py                      # -> build/fmus/{cls}.fmu (validated)
uavcosim validate build/fmus/{cls}.fmu        # fmpy + the port contract
uavcosim run --scenario nominal --controller {name}.py
uavcosim run --controller {name}.py --param controller.max_tilt=0.4
uavcosim compare --scenario nominal --controllers pid,{name}.py
```

`--controller {name}.py` builds the FMU when the file changed (kept in
`build/fmus/{OWN_DIR}/`). The file may import from `components`, the standard library and
installed packages; keep everything else in the file.

## The port contract

Real, continuous, SI units; `evaluate` gets the inputs in this order and returns the
outputs in this order, then one value per name in `DIAGNOSTICS` (outputs `diag.<name>`).

| port | | unit | meaning |
|---|---|---|---|
{chr(10).join(rows)}
"""


def new_controller(name: str, folder: Path, overwrite: bool = False) -> list[Path]:
    """Write ``folder/<name>.py`` (the template) and ``folder/README.md``; their paths.

    Raises :class:`UavCosimError` for a bad ``name`` (:func:`check_name`), or a file that
    exists when ``overwrite`` is off (nothing is written then).
    """
    check_name(name)
    files = {
        folder / f"{name}{SOURCE_SUFFIX}": template_text(name),
        folder / "README.md": readme_text(name),
    }
    for path in files:
        if path.is_dir() or (path.exists() and not overwrite):
            raise UavCosimError(f"{path}: exists (--overwrite replaces it)")
    folder.mkdir(parents=True, exist_ok=True)
    for path, text in files.items():
        path.write_text(text, encoding="utf-8")
    return list(files)


# == reading a controller file ===========================================================
@dataclass(frozen=True)
class _Source:
    """A parsed controller file and the version of what its FMU ships."""

    path: Path
    label: str  # how messages name it
    data: bytes
    tree: ast.Module
    files: tuple[Path, ...]  # components files, relative to COMPONENTS_DIR
    digest: str
    stem: str  # the file's stem as it appears in the package name

    @property
    def package(self) -> str:
        return unique_module(f"{OWN_DIR}_{self.stem}", self.digest)


def _is_components(module: str | None) -> bool:
    return module is not None and (module == PACKAGE or module.startswith(PACKAGE + "."))


def _imports(src_path: Path, label: str, tree: ast.Module) -> list[tuple[str, Sequence[str]]]:
    """The file's ``components`` imports as ``(module, names)``; refuses relative imports,
    ``orchestration`` and modules beside the file."""
    found: list[tuple[str, Sequence[str]]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            raise UavCosimError(
                f"{label}:{node.lineno}: relative import; a controller file is no package, "
                f"import absolutely (from {PACKAGE}.x import y)"
            )
        if isinstance(node, ast.ImportFrom):
            modules = [(node.module or "", [a.name for a in node.names if a.name != "*"])]
        elif isinstance(node, ast.Import):
            modules = [(a.name, []) for a in node.names]
        else:
            continue
        for module, names in modules:
            top = module.split(".")[0]
            if _is_components(module):
                found.append((module, names))
            elif top == "orchestration":
                raise UavCosimError(
                    f"{label}:{node.lineno}: imports orchestration; an FMU may use "
                    f"{PACKAGE} only (orchestration is the master)"
                )
            elif any((src_path.parent / f).is_file() for f in (f"{top}.py", f"{top}/__init__.py")):
                raise UavCosimError(
                    f"{label}:{node.lineno}: imports {top}, a module beside the file; the FMU "
                    f"ships only this file and the {PACKAGE} modules it imports"
                )
    return found


def _digest(data: bytes, files: Sequence[Path]) -> str:
    import pythonfmu

    h = hashlib.sha256(pythonfmu.__version__.encode())
    for part in (ENTRY_TEMPLATE, SLAVE_TEMPLATE):
        h.update(part.encode() + b"\0")
    h.update(Path(__file__).read_bytes() + b"\0")  # this builder: how the file is staged
    h.update(data + b"\0")
    for rel in files:
        h.update(rel.as_posix().encode() + b"\0")
        h.update((COMPONENTS_DIR / rel).read_bytes())
    return h.hexdigest()[:10]


def read_source(path: Path, where: str | None = None) -> _Source:
    """Read and parse a controller file, and find the ``components`` files it needs.

    Raises :class:`UavCosimError` (one line naming the file) for a missing or unreadable
    file, one that is not UTF-8, a syntax error, or an import the FMU cannot ship.
    """
    from ..inputs import read_bytes

    label = _label(path, where)
    if not is_controller_file(path):
        raise UavCosimError(f"{label}: a controller file is a Python file ({SOURCE_SUFFIX})")
    data = read_bytes(path, where)
    try:
        data.decode("utf-8")
        tree = ast.parse(data, filename=str(path))
    except UnicodeDecodeError as e:
        raise UavCosimError(f"{label}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except SyntaxError as e:
        raise UavCosimError(f"{label}:{e.lineno}: syntax error: {e.msg}") from None
    except ValueError as e:  # null bytes
        raise UavCosimError(f"{label}: not Python source: {e}") from None
    starts = _imports(path, label, tree)
    slave = (f"{PACKAGE}.common.fmi_slave", ("ComponentSlave",))
    found, absolute = walk_modules([slave, *starts], COMPONENTS_DIR, label, "the file")
    if absolute:
        raise UavCosimError(
            f"{label}: the {PACKAGE} modules it imports must import each other "
            "relatively; " + "; ".join(absolute)
        )
    files = tuple(sorted(p.relative_to(COMPONENTS_DIR) for p in found))
    stem = re.sub(r"[^a-z0-9_]+", "_", path.stem.lower()).strip("_")[:40] or "controller"
    return _Source(path, label, data, tree, files, _digest(data, files), stem)


def _renamed_imports(src: _Source) -> bytes:
    """The file with ``components`` renamed to the FMU package in its imports, each edit on
    its own line (the file's line numbers are kept)."""
    pkg = src.package.encode()
    old = PACKAGE.encode()
    lines = src.data.splitlines(keepends=True)
    edits: list[tuple[int, int, int, bytes]] = []  # (line index, start, end, replacement)

    def rename(lineno: int, col: int) -> None:
        line = lines[lineno - 1]
        while line[col : col + 1] in (b" ", b"\t"):
            col += 1
        if not line.startswith(old, col):
            raise UavCosimError(
                f"{src.label}:{lineno}: write this {PACKAGE} import on one line to build it"
            )
        edits.append((lineno - 1, col, col + len(old), pkg))

    for node in ast.walk(src.tree):
        if isinstance(node, ast.ImportFrom) and _is_components(node.module):
            rename(node.lineno, node.col_offset + len(b"from"))
        elif isinstance(node, ast.Import):
            bare = False
            for a in node.names:
                if _is_components(a.name):
                    rename(a.lineno, a.col_offset)
                    bare = bare or a.asname is None
            if bare:  # ``import components.x`` binds the name components
                assert node.end_lineno is not None and node.end_col_offset is not None
                insert = b"; import " + pkg + b" as " + old
                edits.append(
                    (node.end_lineno - 1, node.end_col_offset, node.end_col_offset, insert)
                )
    for i, start, end, new in sorted(edits, reverse=True):
        lines[i] = lines[i][:start] + new + lines[i][end:]
    return b"".join(lines)


# == the class and its in-process check ==================================================
def _user_line(e: BaseException, own_file: Path) -> str:
    """``:<line>`` of the deepest traceback frame in the staged controller file, or ``""``."""
    lines = [f.lineno for f in traceback.extract_tb(e.__traceback__) if f.filename == str(own_file)]
    return f":{lines[-1]}" if lines else ""


def _load(src: _Source, stage: Path) -> ModuleType:
    """Import the staged controller file; a failure is one line naming the file."""
    own_file = stage / src.package / f"{OWN_MODULE}.py"
    forget_modules(src.package, f"{src.package}_slave")
    sys.path.insert(0, str(stage))
    try:
        return importlib.import_module(f"{src.package}.{OWN_MODULE}")
    except (Exception, SystemExit) as e:  # noqa: BLE001 - the user's code may raise anything
        raise UavCosimError(
            f"{src.label}{_user_line(e, own_file)}: importing it failed: {_one_line(e)}"
        ) from None
    finally:
        sys.path.remove(str(stage))


def _controller_class(src: _Source, module: ModuleType) -> type:
    """The one ``ControllerComponent`` subclass the file defines."""
    contract = sys.modules.get(f"{src.package}.controller_fmu.contract")
    base = getattr(contract, BASE_CLASS, None)
    defined = [
        c
        for c in vars(module).values()
        if inspect.isclass(c)
        and base is not None
        and issubclass(c, base)
        and c is not base
        and c.__module__ == module.__name__
    ]
    concrete = [c for c in defined if not inspect.isabstract(c)]
    if not concrete:
        if defined:
            c = defined[0]
            missing = ", ".join(sorted(getattr(c, "__abstractmethods__", ())))
            raise UavCosimError(f"{src.label}: class {c.__name__} does not implement {missing}")
        raise UavCosimError(
            f"{src.label}: no controller class; define a subclass of {BASE_CLASS} "
            f"(from {PACKAGE}.controller_fmu.contract import {BASE_CLASS})"
        )
    leaves = [c for c in concrete if not any(o is not c and issubclass(o, c) for o in concrete)]
    if len(leaves) > 1:
        names = ", ".join(sorted(c.__name__ for c in leaves))
        raise UavCosimError(f"{src.label}: {len(leaves)} controller classes ({names}); keep one")
    cls = leaves[0]
    if not cls.__name__.isascii():
        raise UavCosimError(f"{src.label}: class {cls.__name__}: an FMU name must be ASCII")
    if cls.__name__ in MODELS:
        raise UavCosimError(
            f"{src.label}: class {cls.__name__} is named like a model of the project; rename it"
        )
    return cls


def _check_ports(label: str, cls: type) -> None:
    name = cls.__name__
    if tuple(cls.INPUTS) != CONTROLLER_INPUTS:  # type: ignore[attr-defined]
        raise UavCosimError(
            f"{label}: {name}.INPUTS must be the contract's {', '.join(CONTROLLER_INPUTS)}"
        )
    outs = tuple(cls.OUTPUTS)  # type: ignore[attr-defined]
    extra = outs[len(CONTROLLER_OUTPUTS) :]
    if outs[: len(CONTROLLER_OUTPUTS)] != CONTROLLER_OUTPUTS or len(set(outs)) != len(outs):
        raise UavCosimError(
            f"{label}: {name}.OUTPUTS must start with the contract's "
            f"{', '.join(CONTROLLER_OUTPUTS)} (then distinct {DIAG_PREFIX}* names)"
        )
    if not all(o.startswith(DIAG_PREFIX) for o in extra):
        raise UavCosimError(f"{label}: {name}: extra outputs must be named {DIAG_PREFIX}*")
    units = cls.UNITS  # type: ignore[attr-defined]
    off = [n for n in CONTROLLER_INPUTS + CONTROLLER_OUTPUTS if units.get(n) != CONTRACT_UNITS[n]]
    if off:
        raise UavCosimError(
            f"{label}: {name}.UNITS differ from the contract for {', '.join(off)} "
            f"(contract: {', '.join(f'{n} [{CONTRACT_UNITS[n]}]' for n in off)})"
        )


def _check_params(label: str, cls: type) -> None:
    name = cls.__name__
    params = getattr(cls, "Params", None)
    if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
        raise UavCosimError(f"{label}: {name}.Params must be a dataclass of param(...) fields")
    try:
        rows = flat_parameters(params)
    except Exception as e:  # noqa: BLE001 - a user's dataclass may fail in many ways
        raise UavCosimError(f"{label}: {name}.Params: {_one_line(e)}") from None
    ports = set(cls.INPUTS) | set(cls.OUTPUTS)  # type: ignore[attr-defined]
    for fmu_name, _field, _i, default, _unit, _desc in rows:
        if not isinstance(default, (bool, int, float, str)):
            raise UavCosimError(
                f"{label}: parameter {fmu_name!r}: a {type(default).__name__} default; "
                "an FMU parameter is a bool, int, float or str"
            )
        if fmu_name in ports:
            raise UavCosimError(f"{label}: parameter {fmu_name!r} is named like a port")


def _check_law(src: _Source, cls: type, stage: Path) -> None:
    """The class against the contract, in-process: ports and units, parameters, and one
    ``evaluate`` and ``advance`` (``h`` the default step) at rest returning finite numbers."""
    _check_ports(src.label, cls)
    _check_params(src.label, cls)
    own_file = stage / src.package / f"{OWN_MODULE}.py"
    name, what = cls.__name__, "building it"
    try:
        law = cls(None, 0.0)
        u = cls.default_inputs(law.p)  # type: ignore[attr-defined]
        what = "evaluate at rest"
        y = law.evaluate(0.0, u)
        what = "advance at rest"
        law.advance(0.0, DEFAULT_STEP, u)
    except Exception as e:  # noqa: BLE001 - the user's law may raise anything
        raise UavCosimError(
            f"{src.label}{_user_line(e, own_file)}: {name}: {what} failed: {_one_line(e)}"
        ) from None
    n = len(cls.OUTPUTS)  # type: ignore[attr-defined]
    if len(y) != n:
        raise UavCosimError(
            f"{src.label}: {name}.evaluate returned {len(y)} values; the outputs are {n} "
            f"(the {len(CONTROLLER_OUTPUTS)} of the contract, then one per DIAGNOSTICS name)"
        )
    bad = [o for o, v in zip(cls.OUTPUTS, y) if not _finite(v)]  # type: ignore[attr-defined]
    if bad:
        raise UavCosimError(
            f"{src.label}: {name}.evaluate at rest gives no finite number for {', '.join(bad)}"
        )


def _finite(v: object) -> bool:
    try:
        return math.isfinite(float(v))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


# == building ============================================================================
def _build(src: _Source, out_dir: Path) -> Path:
    """Stage, import, check, build, validate and contract-check ``src`` into ``out_dir``."""
    from ..contract import contract_diff

    with tempfile.TemporaryDirectory(prefix="uavcosim_own_") as tmp:
        stage = Path(tmp)
        pkg_dir = stage / src.package
        for rel in src.files:
            dest = pkg_dir / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(COMPONENTS_DIR / rel, dest)
        (pkg_dir / f"{OWN_MODULE}.py").write_bytes(_renamed_imports(src))
        try:
            cls = _controller_class(src, _load(src, stage))
            _check_law(src, cls, stage)
            model = cls.__name__
            doc = (inspect.getdoc(cls) or "").strip().splitlines()
            (pkg_dir / f"{OWN_SLAVE_MODULE}.py").write_text(
                SLAVE_TEMPLATE.format(
                    model=model,
                    source=src.path.name,
                    own=OWN_MODULE,
                    description=doc[0] if doc else f"controller of {src.path.name}",
                )
            )
        finally:
            forget_modules(src.package, f"{src.package}_slave")
        script = stage / f"{src.package}_slave.py"
        script.write_text(
            ENTRY_TEMPLATE.format(model=model, pkg=src.package, module=OWN_SLAVE_MODULE)
        )
        out_dir.mkdir(parents=True, exist_ok=True)
        target = out_dir / f"{model}.fmu"
        try:
            build_staged(script, pkg_dir, target)
        except UavCosimError as e:
            raise UavCosimError(f"{src.label}: {e}") from None
        except Exception as e:  # noqa: BLE001 - pythonfmu's builder runs the user's code
            raise UavCosimError(
                f"{src.label}: pythonfmu could not build it: {_one_line(e)}"
            ) from None
    diff = contract_diff(target, "controller", src.label)
    if diff:
        target.unlink()
        raise UavCosimError(
            f"{src.label}: its FMU does not honour the controller port contract: " + "; ".join(diff)
        )
    return target


def build_controller(path: Path, out_dir: Path, where: str | None = None) -> Path:
    """Build the controller file ``path`` into ``out_dir/<Class>.fmu``; the FMU's path.

    Parameters
    ----------
    path : pathlib.Path
        The controller file (module docstring).
    out_dir : pathlib.Path
        Output folder (created).
    where : str, optional
        How messages start before the file's name (``"--controller"``).

    Raises
    ------
    UavCosimError
        One line naming the file: missing, unreadable or no Python, an import the FMU
        cannot ship, no (or more than one) controller class, off the contract, a law that
        fails at rest, or a failed build or validation.
    """
    return _build(read_source(path, where), Path(out_dir))


def controller_fmu(path: Path, fmu_dir: Path, where: str | None = None) -> Path:
    """The FMU of the controller file ``path`` in ``fmu_dir/own/``, built if its version
    (file, shipped ``components`` files, builder) has none yet; errors as
    :func:`build_controller`."""
    src = read_source(path, where)
    folder = Path(fmu_dir) / OWN_DIR / f"{src.stem}_{src.digest}"
    built = sorted(folder.glob("*.fmu")) if folder.is_dir() else []
    if len(built) == 1 and is_up_to_date(built[0], f"{OWN_DIR}_{src.stem}", src.digest):
        return built[0]
    return _build(src, folder)
