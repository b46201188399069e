"""The layout keeps its promises: no import cycle, one error family, one model registry,
engine seams, small functions where they were long, and no doc pointing outside the
repository."""

from __future__ import annotations

import ast
import importlib
import inspect
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("orchestration", "components")
MAX_LINES = 60  # a longer function carries a "# long: <reason>" comment right above it
SMALL_FUNCTION_PACKAGES = ("orchestration/ssp", "orchestration/interop/container.py")


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the project's packages."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _is_type_checking(node: ast.If) -> bool:
    return isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """Project modules ``name`` imports at run time (any depth, not under TYPE_CHECKING)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import):
                for a in child.names:
                    found.add(a.name)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    target = base[: len(base) - child.level + 1]
                    mod = ".".join(target + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                found.add(mod)
                for a in child.names:  # "from pkg import module"
                    found.add(f"{mod}.{a.name}")
            visit(child)

    visit(tree)
    return {m for m in found if m in known and m != name}


def test_the_import_graph_has_no_cycle():
    mods = modules()
    graph = {m: imports_of(m, f, set(mods)) for m, f in mods.items()}
    # the oracle for the parser: edges that are known to exist
    assert "orchestration.engine.units" in graph["orchestration.engine.master"]
    assert "components.common.component" in graph["components.plant_fmu.quadrotor"]
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycle = stack[stack.index(n) :] + [n]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if n not in state:
                dfs(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            dfs(m)


def test_the_engine_knows_nothing_of_quadrotors_or_applications():
    mods = modules()
    for m in (
        "orchestration.engine.master",
        "orchestration.engine.algorithms",
        "orchestration.engine.observers",
        "orchestration.engine.units",
    ):
        deps = imports_of(m, mods[m], set(mods))
        bad = {
            d
            for d in deps
            if d.startswith(
                (
                    "orchestration.uav",
                    "orchestration.app",
                    "orchestration.cli",
                    "components.plant_fmu",
                )
            )
        }
        assert not bad, f"{m} imports {sorted(bad)}"


def test_every_project_error_is_a_uavcosim_error():
    from orchestration.errors import UavCosimError

    found = []
    for m in modules():
        if not m.startswith("orchestration"):
            continue
        module = importlib.import_module(m)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, BaseException) and cls.__module__ == m:
                found.append(cls)
                assert issubclass(cls, UavCosimError), f"{m}.{cls.__name__}"
    assert len(found) >= 5  # SystemFileError, FmuCallError, MetricsError, PlotError, CycleError


def test_one_model_registry_covers_every_slave():
    from orchestration import build, contract, registry

    slaves = {
        str(f.relative_to(ROOT / "components").with_suffix("")).replace("/", ".")
        for f in (ROOT / "components").rglob("slave*.py")
    }
    assert {m.slave_module for m in registry.MODELS.values()} == slaves
    assert set(registry.ROLE_OF_MODEL) == set(registry.MODELS)
    assert set(contract.CONTRACTS) >= set(registry.ROLE_OF_MODEL.values())  # a contract per role
    assert set(registry.CONTROLLERS.values()) == {
        n for n, m in registry.MODELS.items() if m.role == "controller"
    }
    assert not hasattr(build, "FMUS")  # no second registry
    for m in registry.MODELS.values():
        assert m.component_class().__module__.startswith("components.")


def test_the_state_names_have_one_home():
    from components.controller_fmu.ports import CONTROLLER_INPUTS
    from components.plant_fmu import ports
    from components.plant_fmu.quadrotor import QuadrotorModel

    literal = re.compile(r'\(\s*"x",\s*"y",\s*"z",\s*"vx"')
    homes = [f for f in modules().values() if literal.search(f.read_text(encoding="utf-8"))]
    assert homes == [ROOT / "components" / "plant_fmu" / "ports.py"]
    assert QuadrotorModel.OUTPUTS[:12] == ports.STATES == CONTROLLER_INPUTS[:12]


def _long_functions(path: Path) -> list[str]:
    lines = path.read_text(encoding="utf-8").splitlines()
    out = []
    for node in ast.walk(ast.parse("\n".join(lines))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            size = node.end_lineno - node.lineno + 1
            reason = lines[first - 2].strip().startswith("# long:") if first > 1 else False
            if size > MAX_LINES and not reason:
                out.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({size} lines)")
    return out


def test_ssp_and_container_functions_are_small():
    files = []
    for p in SMALL_FUNCTION_PACKAGES:
        target = ROOT / p
        files += sorted(target.rglob("*.py")) if target.is_dir() else [target]
    assert len(files) >= 3
    long = [x for f in files for x in _long_functions(f)]
    assert not long, "functions over 60 lines without a reason: " + "; ".join(long)


OUTSIDE = re.compile(
    r"shared/(design|paper)|findings\.md|architecture\.md|"
    r"\bissues? #?\d+\b",
    re.IGNORECASE,
)


def test_no_docstring_or_doc_points_outside_the_repository():
    texts = [f for f in modules().values()]
    texts += sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    texts += sorted((ROOT / "tests").glob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
    contributing = ROOT / "CONTRIBUTING.md"
    texts += [contributing] if contributing.exists() else []
    hits = []
    for f in texts:
        if f == Path(__file__):
            continue
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            if OUTSIDE.search(line):
                hits.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)


LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")


def test_every_relative_link_of_the_docs_is_a_file_of_the_repository():
    """README and docs links resolve to files git tracks (not only to files on this disk:
    an ignored generated file would be a broken link in a fresh clone)."""
    import subprocess

    try:
        listed = subprocess.run(
            ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    tracked = {Path(p) for p in listed}
    tracked |= {d for p in tracked for d in p.parents}  # folders too
    broken = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        rel_doc = doc.relative_to(ROOT)
        if rel_doc not in tracked:
            continue  # an untracked (generated, ignored) page is not published
        for i, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
            for target in LINK.findall(line):
                if re.match(r"[a-z]+:", target):
                    continue  # a URL
                path = Path(os.path.normpath(rel_doc.parent / target))
                if path not in tracked:
                    broken.append(f"{rel_doc}:{i}: {target}")
    assert not broken, "\n".join(broken)
