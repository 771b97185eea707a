"""Layer contracts: every import in the package (function-level ones included) runs one way.

The layers, bottom to top (docs/design.md, "Architecture"):

    util, constants, cli -> robot -> scene -> space -> collision -> planning
    -> problem, missions -> systems -> viz, peers, experiments, bench -> CLIs

A module may import modules of its own layer and of the layers below it. The planner
may not import Drake, cvxpy, meshcat or the collision package at all (it sees
checkers only through their protocol), and no library module imports a CLI module.
The test reads the source with ``ast``, so imports inside functions count.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "highfive"

# (prefix, layer); the longest matching prefix wins.
LAYERS = [
    ("highfive.util", 0),
    ("highfive.constants", 0),
    ("highfive.robot", 1),
    ("highfive.scene", 2),
    ("highfive.space", 3),
    ("highfive.collision", 4),
    ("highfive.planning", 5),
    ("highfive.problem", 6),
    ("highfive.missions", 6),
    ("highfive.goals", 6),
    ("highfive.systems", 7),
    ("highfive.viz", 8),
    ("highfive.peers", 8),
    ("highfive.experiments", 8),
    ("highfive.bench", 8),
    ("highfive.cli", 0),  # argument parsing and exit codes: no dependencies
    ("highfive.plan", 9),
    ("highfive.visualize", 9),
    ("highfive.simulate", 9),
    ("highfive.scene.__main__", 9),
    ("highfive.bench.__main__", 9),
    ("highfive.experiments.compare", 9),
    ("highfive", 0),  # the package itself
]
CLI_LAYER = 9
# Third-party packages the planner must not see.
PLANNER_FORBIDDEN = ("pydrake", "cvxpy", "meshcat", "clarabel", "numba", "highfive.collision",
                     "highfive.problem", "highfive.missions", "highfive.systems")


def layer_of(module: str) -> int:
    best = None
    for prefix, layer in LAYERS:
        if (module == prefix or module.startswith(prefix + ".")) and (
                best is None or len(prefix) > len(best[0])):
            best = (prefix, layer)
    assert best is not None, f"{module} belongs to no declared layer"
    return best[1]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, module: str | None = None) -> list[tuple[str, int]]:
    """(imported module, line) for every import statement in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    module = module or module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name in ("highfive", "highfive.collision", "highfive.robot", "highfive.scene",
                        "highfive.planning", "highfive.systems", "highfive.viz",
                        "highfive.experiments", "highfive.bench", "highfive.peers"):
                # ``from highfive.x import y`` may name a submodule y
                out += [(f"{name}.{alias.name}" if (ROOT.parent / name.replace(".", "/")
                                                     / f"{alias.name}.py").exists()
                         or (ROOT.parent / name.replace(".", "/") / alias.name).is_dir()
                         else name, node.lineno) for alias in node.names]
            else:
                out.append((name, node.lineno))
    return out


SOURCES = sorted(ROOT.rglob("*.py"))


def test_every_module_has_a_layer():
    for path in SOURCES:
        layer_of(module_name(path))


def upward_imports(path: Path, module: str) -> list[str]:
    """The imports of ``path`` (module ``module``) that break the layer contract."""
    mine = layer_of(module)
    upward = []
    for name, line in imports_of(path, module):
        if not name.startswith("highfive"):
            continue
        theirs = layer_of(name)
        if theirs > mine:
            upward.append(f"{path.name}:{line} imports {name} (layer {theirs} > {mine})")
        if theirs == CLI_LAYER and mine == CLI_LAYER and name != module:
            upward.append(f"{path.name}:{line}: a CLI imports another CLI module {name} "
                          "(shared CLI helpers live in highfive.cli)")
    return upward


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: module_name(p))
def test_imports_run_one_way(path):
    upward = upward_imports(path, module_name(path))
    assert not upward, "\n".join(upward)


@pytest.mark.parametrize("path", sorted((ROOT / "planning").rglob("*.py")),
                         ids=lambda p: module_name(p))
def test_planner_sees_no_geometry_backend(path):
    bad = [f"{path.name}:{line} imports {name}" for name, line in imports_of(path)
           if any(name == f or name.startswith(f + ".") for f in PLANNER_FORBIDDEN)]
    assert not bad, "\n".join(bad)


def test_the_contract_fires(tmp_path):
    """A bottom-layer module importing the top inside a function is reported, and so is
    a library module importing a CLI module; a downward import is not."""
    probe = tmp_path / "probe.py"
    probe.write_text("import numpy\n"
                     "from highfive.robot.model import LINK_LENGTHS\n"
                     "def f():\n    from highfive.collision.classical import ClassicalChecker\n"
                     "def g():\n    from highfive.plan import main\n")
    found = upward_imports(probe, "highfive.robot.probe")
    assert len(found) == 2
    assert "highfive.collision.classical (layer 4 > 1)" in found[0]
    assert "highfive.plan (layer 9 > 1)" in found[1]
    found = upward_imports(probe, "highfive.experiments.probe")
    assert len(found) == 1 and "highfive.plan (layer 9 > 8)" in found[0]
