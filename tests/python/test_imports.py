"""The package's modules import one another without a cycle (at module level or inside
functions), and each imports alone in a fresh interpreter."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "python" / "bvhlab"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = sorted(module_name(p) for p in PACKAGE.rglob("*.py"))
COMPILED = {"bvhlab._cpu"}  # an extension (the compiled cores are imported by name, isa.py): imports nothing


def imports(path: Path) -> set[str]:
    """The package modules that `path` imports anywhere in it (relative or absolute)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:  # `from . import rays` names a module; `from .bvh import Bvh` does not
                child = f"{target}.{alias.name}"
                found.add(child if child in MODULES or child in COMPILED else target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {m for m in found if m in MODULES and m != name}


def test_no_module_imports_itself_through_others():
    graph = {module_name(p): imports(p) for p in PACKAGE.rglob("*.py")}
    assert "bvhlab.saved" in graph["bvhlab.bvh"] and "bvhlab.experiment.spec" in graph["bvhlab.experiment.runner"]
    state: dict[str, str] = {}

    def visit(module, path):
        state[module] = "open"
        for dependency in sorted(graph[module]):
            if state.get(dependency) == "open":
                cycle = path[path.index(dependency):] + [dependency]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dependency not in state:
                visit(dependency, path + [dependency])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


@pytest.mark.parametrize("module", MODULES)
def test_each_module_imports_alone(module):
    result = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
