"""The layering of docs/architecture.md, checked on the source: imports run one way only
(swarmctl -> vehicles_sim -> policies), swarmctl's rooms follow the data flow (mission ->
flight -> dnn, benches apart, cli over them), no package's modules import each other in a
circle, and nothing unpickles (weights cross the bus)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "policies": {"swarmctl", "vehicles_sim"},
    "vehicles_sim": {"swarmctl"},
}
UNSAFE_CALLS = {("pickle", "loads"), ("pickle", "load"), ("torch", "load")}
SWARMCTL_LOOSE = {"__init__", "__main__", "errors", "atomic", "console"}
"""The only modules directly under swarmctl/: everything else lives in a room."""
ROOMS_FORBIDDEN = {
    "mission": {"flight", "dnn", "bench", "cli", "view"},
    "planner": {"flight", "dnn", "bench", "cli", "view"},
    "flight": {"dnn", "bench", "cli", "view"},
    "dnn": {"bench", "cli", "view"},
}
"""swarmctl's rooms, and the rooms each may not import (lazily neither; for annotations only,
under TYPE_CHECKING, they may): the data flow runs mission -> flight -> dnn; the benches and
the command line sit over all of them."""
ACYCLIC = ("swarmctl", "vehicles_sim")


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_only(tree: ast.AST) -> set[int]:
    """ids of the nodes under `if TYPE_CHECKING:`: imports for annotations only."""
    return {id(inner) for node in ast.walk(tree) if isinstance(node, ast.If)
            and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
            for stmt in node.body for inner in ast.walk(stmt)}


def imported_modules(path: Path) -> set[str]:
    """Every dotted name an import in the file names, inside functions too (but not under
    `if TYPE_CHECKING:`, which never runs): `from a.b import c` names both `a.b` and `a.b.c`
    (c may be a module)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    type_only = _type_only(tree)
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in type_only:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def import_cycles(package: str) -> list[list[str]]:
    """The package's modules that import each other in a circle (strongly connected
    components of more than one module), each sorted."""
    modules = {module_name(p): p for p in (ROOT / package).rglob("*.py")}
    graph = {m: {d for d in imported_modules(p) if d in modules and d != m
                 and not m.startswith(d + ".")} for m, p in modules.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def unsafe_calls(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    hits = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and (node.value.id, node.attr) in UNSAFE_CALLS):
            hits.append(f"{path}:{node.lineno} {node.value.id}.{node.attr}")
    return hits


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_run_one_way(package: str) -> None:
    offenders = {
        str(path.relative_to(ROOT)): sorted(imported_packages(path) & FORBIDDEN[package])
        for path in (ROOT / package).rglob("*.py")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_swarmctl_keeps_its_modules_in_rooms() -> None:
    loose = {p.stem for p in (ROOT / "swarmctl").glob("*.py")}
    assert loose - SWARMCTL_LOOSE == set()


@pytest.mark.parametrize("room", sorted(ROOMS_FORBIDDEN))
def test_rooms_follow_the_data_flow(room: str) -> None:
    offenders = {}
    for path in (ROOT / "swarmctl" / room).rglob("*.py"):
        rooms = {name.split(".")[1] for name in imported_modules(path)
                 if name.startswith("swarmctl.")}
        if rooms & ROOMS_FORBIDDEN[room]:
            offenders[str(path.relative_to(ROOT))] = sorted(rooms & ROOMS_FORBIDDEN[room])
    assert offenders == {}


@pytest.mark.parametrize("package", ACYCLIC)
def test_no_import_cycles(package: str) -> None:
    assert import_cycles(package) == []


def test_benches_live_in_the_bench_package() -> None:
    """Every `swarmctl bench` command and harness is in swarmctl/bench/; the command line's
    modules only register them (`cli/benches.py`), the runtime packages hold none."""
    stray = sorted(str(p.relative_to(ROOT)) for pkg in ("swarmctl", "vehicles_sim", "policies")
                   for p in (ROOT / pkg).rglob("*bench*.py")
                   if p.parent != ROOT / "swarmctl" / "bench"
                   and p != ROOT / "swarmctl" / "cli" / "benches.py")
    assert stray == []
    adds_bench = sorted(p.name for p in (ROOT / "swarmctl" / "cli").glob("*.py")
                        if "bench.add_command" in p.read_text())
    assert adds_bench == []


def test_each_bench_command_imports_first(tmp_path: Path) -> None:
    """A bench module imported before `swarmctl.cli` (as a test does) must not meet the
    command line half-built: `cli/__init__` registers every bench command on import."""
    from swarmctl.cli.benches import COMMANDS

    for name in COMMANDS:
        done = subprocess.run([sys.executable, "-c", f"import swarmctl.bench.{name}"],
                              capture_output=True, text=True, cwd=tmp_path, timeout=120)
        assert done.returncode == 0, (name, done.stderr[-2000:])


def test_no_package_code_unpickles() -> None:
    hits = [hit for pkg in ("swarmctl", "vehicles_sim", "policies")
            for path in (ROOT / pkg).rglob("*.py") for hit in unsafe_calls(path)]
    assert hits == []


def test_the_checkers_see_a_forbidden_import_and_an_unpickle(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("import os\nfrom swarmctl.mission.files import load_mission\nimport pickle\n"
                     "x = pickle.loads(b'')\n")
    assert imported_packages(probe) == {"os", "swarmctl", "pickle"}
    assert unsafe_calls(probe) == [f"{probe}:4 pickle.loads"]


def test_the_cycle_finder_sees_a_circle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("def f():\n    from pkg.b import g\n")
    (package / "b.py").write_text("from pkg import a\n")
    (package / "c.py").write_text("import pkg.a\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert import_cycles("pkg") == [["pkg.a", "pkg.b"]]
