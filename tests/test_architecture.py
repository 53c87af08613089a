"""The layering of docs/architecture.md, checked on the source: imports run one way only
(swarmctl -> vehicles_sim -> policies), and nothing unpickles (weights cross the bus)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "policies": {"swarmctl", "vehicles_sim"},
    "vehicles_sim": {"swarmctl"},
}
UNSAFE_CALLS = {("pickle", "loads"), ("pickle", "load"), ("torch", "load")}


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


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
