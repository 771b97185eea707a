"""Scenes and scenarios: dataclasses, strict YAML loading, primitives, generators."""

from __future__ import annotations

from pathlib import Path

from highfive.scene.generators import (
    DYNAMIC_SCENARIO_NAMES,
    GENERATORS,
    SCENARIO_NAMES,
    generate,
)
from highfive.scene.geometry import (
    HighFiveTarget,
    Primitive,
    export,
    resolve,
    targets,
)
from highfive.scene.model import (
    Mission,
    Motion,
    Obstacle,
    Opening,
    RobotSetup,
    Scenario,
    ScenarioError,
    Wall,
    Workspace,
    load_scenario,
    save_scenario,
    scenario_from_dict,
)

__all__ = [
    "DYNAMIC_SCENARIO_NAMES", "GENERATORS", "SCENARIO_NAMES", "HighFiveTarget", "Mission",
    "Motion", "Obstacle", "Opening",
    "Primitive", "RobotSetup", "Scenario", "ScenarioError", "Wall", "Workspace", "export",
    "generate", "load_scenario", "resolve", "save_scenario", "scenario_from_dict", "targets",
    "get_scenario",
]


def get_scenario(name_or_file: str, seed: int | None = None) -> Scenario:
    """A generated scenario by name (``arch``, ``rooms``, ``missions``, ``dynamic``) or a
    scenario file.

    Raises:
        ScenarioError: the file is bad, or the name is neither a scenario nor a file.
    """
    if name_or_file in GENERATORS:
        return generate(name_or_file, 0 if seed is None else seed)
    path = Path(name_or_file)
    if not path.exists():
        raise ScenarioError(
            f"{name_or_file}: no such scenario file (or name: {', '.join(GENERATORS)})")
    return load_scenario(path)
