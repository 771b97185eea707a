"""The highfive Drake diagram: planner, obstacle motion, trajectory follower, SceneGraph.

    obstacle_motion --obstacle_poses--> planner --trajectory--> trajectory_follower
    obstacle_motion --obstacle_poses--------------------------> trajectory_follower
    trajectory_follower --plant_positions--> position_to_geometry_pose --> scene_graph
    scene_graph --query--> meshcat_visualizer (when a Meshcat is given)

The plant is kinematic: it is not a system of the diagram, only the geometry source
that MultibodyPositionToGeometryPose poses (the robot follows its trajectory perfectly).

``python -m highfive.systems.diagram --out diagrams/`` writes the Graphviz source
(``highfive.dot``) and its rendering (``highfive.svg``, via Graphviz ``dot``).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from highfive.cli import EXIT_OK, OneLineParser, fail
from highfive.collision.model import PlantLayout, add_scene_to_plant
from highfive.missions import MissionOptions
from highfive.problem import Problem, make_problem
from highfive.robot.model import palm_pose
from highfive.scene.geometry import resolve, targets
from highfive.systems.planner_system import (
    ObstacleMotionSource,
    PlannerSystem,
    TrajectoryFollower,
    wire_planner_loop,
)
from highfive.util import atomic_write_text, quiet_drake_logging

DEFAULT_DIAGRAM_SCENARIO = "missions"  # shows every system (it has a moving obstacle)


@dataclass
class HighFiveDiagram:
    """The built diagram and handles to its parts.

    ``plant`` is kept here because MultibodyPositionToGeometryPose only references it.
    """

    diagram: object
    plant: MultibodyPlant
    scene_graph: SceneGraph
    planner: PlannerSystem
    follower: TrajectoryFollower
    obstacle_motion: ObstacleMotionSource
    to_pose: MultibodyPositionToGeometryPose
    geometry: PlantLayout
    visualizer: object | None = None


def MakeHighFiveDiagram(problem: Problem, *, meshcat=None, seed: int = 0,
                        options: MissionOptions | None = None, replan_period_s: float = 0.5,
                        progress=None, visualizer_params=None) -> HighFiveDiagram:
    """Build the highfive diagram for a problem.

    Args:
        problem: the scenario and its checkers (:func:`highfive.problem.make_problem`).
        meshcat: a ``pydrake.geometry.Meshcat``; adds a MeshcatVisualizer when given.
        seed: planner seed.
        options: mission tunables (the planner's budget is ``options.planner.time_limit_s``).
        replan_period_s: period of the planner's validity check (scene seconds).
        progress: optional callback for planning progress lines.
        visualizer_params: optional ``MeshcatVisualizerParams``.
    """
    scenario = problem.scenario
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.set_name("scene_graph")
    plant = MultibodyPlant(time_step=0.0)
    plant.set_name("plant")
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    geometry = add_scene_to_plant(plant, resolve(scenario))

    planner = builder.AddSystem(PlannerSystem(
        problem, seed=seed, options=options, replan_period_s=replan_period_s,
        progress=progress))
    obstacles, follower, to_pose, visualizer = wire_planner_loop(
        builder, plant, scene_graph, geometry, scenario, planner, meshcat, visualizer_params)
    diagram = builder.Build()
    diagram.set_name("highfive")
    return HighFiveDiagram(diagram, plant, scene_graph, planner, follower, obstacles, to_pose,
                           geometry, visualizer)


@dataclass
class HighFiveRun:
    """What a simulated run of all missions produced.

    Attributes:
        met: per mission, whether the palm centre was within the target's tolerance
            at the end of that mission.
        distances: per mission, palm-to-target distance at its end, metres (nan when
            the mission was never reached).
        end_times: per mission, the scene time it ended (nan if never).
        final_time: scene time the simulation stopped at, seconds.
        plans: how many times the planner planned; replans: triggered by invalidation.
        planner_state: the PlannerSystem's final state.
    """

    met: list[bool]
    distances: list[float]
    end_times: list[float]
    final_time: float
    plans: int
    replans: int
    planner_state: object = None
    hand_trace: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def all_met(self) -> bool:
        return bool(self.met) and all(self.met)


def RunHighFive(problem: Problem, *, meshcat=None, seed: int = 0,
                options: MissionOptions | None = None, replan_period_s: float = 0.5,
                progress=None, hold_s: float = 0.5, record: bool = False,
                built: HighFiveDiagram | None = None, visualizer_params=None) -> HighFiveRun:
    """Simulate every mission of a scenario and report whether the hand met each palm.

    The palm is measured on the simulated plant positions (the follower's output) at
    the end time of each mission, against ``targets(scenario)[i]``.

    Args:
        hold_s: scene seconds simulated after the last mission.
        record: with a Meshcat, record the run (MeshcatVisualizer StartRecording) and
            publish the recording at the end.
        built: a diagram from :func:`MakeHighFiveDiagram` to run (else one is built).
        Others: as :func:`MakeHighFiveDiagram`.
    """
    scenario = problem.scenario
    built = built or MakeHighFiveDiagram(
        problem, meshcat=meshcat, seed=seed, options=options,
        replan_period_s=replan_period_s, progress=progress,
        visualizer_params=visualizer_params)
    diagram, planner, follower = built.diagram, built.planner, built.follower
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(0.0)
    context = simulator.get_mutable_context()
    if record and built.visualizer is not None:
        built.visualizer.StartRecording()
    simulator.Initialize()
    planner_context = planner.GetMyContextFromRoot(context)
    follower_context = follower.GetMyContextFromRoot(context)
    goals = targets(scenario)
    n = len(goals)
    met, distances, end_times = [False] * n, [math.nan] * n, [math.nan] * n
    trace = []
    i = 0
    while i < n:
        state = planner.get_planner_state(planner_context)
        t_end = state.mission_end_times.get(i)
        if t_end is None:
            break  # the plan does not reach mission i
        if context.get_time() < t_end - 1e-9:
            _advance(simulator, t_end, follower, follower_context, trace)
            continue  # a replan may have moved the end time
        q = _robot_q(follower, follower_context)
        p_palm, _ = palm_pose(q)
        distances[i] = float(np.linalg.norm(p_palm - goals[i].position))
        met[i] = distances[i] <= goals[i].tolerance
        end_times[i] = float(context.get_time())
        i += 1
    _advance(simulator, context.get_time() + hold_s, follower, follower_context, trace)
    if record and built.visualizer is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
    state = planner.get_planner_state(planner_context)
    return HighFiveRun(met, distances, end_times, float(context.get_time()), state.plans,
                       state.replans, state, np.array(trace).reshape(-1, 3))


def _robot_q(follower: TrajectoryFollower, follower_context) -> np.ndarray:
    x = follower.plant_positions_output.Eval(follower_context)
    return np.asarray(x, dtype=float)[follower.robot_position_indices]


def _advance(simulator, t_final: float, follower, follower_context, trace,
             step: float = 0.1) -> None:
    """AdvanceTo ``t_final`` in steps, recording the palm position along the way."""
    context = simulator.get_context()
    while context.get_time() < t_final - 1e-12:
        simulator.AdvanceTo(min(t_final, context.get_time() + step))
        trace.append(palm_pose(_robot_q(follower, follower_context))[0])


# --- the committed diagram ------------------------------------------------------------------

_ADDRESS = re.compile(r"0x[0-9a-fA-F]+|@[0-9a-fA-F]{6,}")
# System ids in node and cluster names (a process-wide counter): renumbered in order.
_SYSTEM_ID = re.compile(r"(cluster|\bs|\b_)(\d+)")


def graphviz_source(diagram) -> str:
    """The diagram's Graphviz source, made deterministic.

    Drake names nodes and clusters after system ids, which count every system the
    process created before; they are renumbered in order of appearance, and any
    memory address is replaced by ``@ADDR``; edges are sorted.
    """
    text = diagram.GetGraphvizString()
    ids: dict[str, str] = {}

    def renumber(match):
        return match.group(1) + ids.setdefault(match.group(2), str(len(ids) + 1))

    text = _SYSTEM_ID.sub(renumber, text)
    text = _ADDRESS.sub("@ADDR", text)
    # Edges come out in an order that depends on memory layout: sort each run of them.
    lines, run, out = text.splitlines(), [], []
    for line in [*lines, None]:
        if line is not None and " -> " in line:
            run.append(line)
            continue
        out.extend(sorted(run))
        run = []
        if line is not None:
            out.append(line)
    text = "\n".join(out)
    return text if text.endswith("\n") else text + "\n"


def build_reference_diagram(scenario_name: str = DEFAULT_DIAGRAM_SCENARIO, seed: int = 0):
    """The diagram the committed ``diagrams/highfive.dot`` shows (no Meshcat, no planning)."""
    from highfive.scene import get_scenario

    scenario = get_scenario(scenario_name, seed)
    return MakeHighFiveDiagram(make_problem(scenario, "classical"), seed=seed)


def write_diagram(out_dir: str | Path, scenario_name: str = DEFAULT_DIAGRAM_SCENARIO) -> dict:
    """Write ``highfive.dot`` and (with Graphviz installed) ``highfive.svg`` into out_dir."""
    out = Path(out_dir)
    built = build_reference_diagram(scenario_name)
    source = graphviz_source(built.diagram)
    atomic_write_text(out / "highfive.dot", source)
    written = {"dot": str(out / "highfive.dot")}
    dot = shutil.which("dot")
    if dot is None:
        raise FileNotFoundError("Graphviz 'dot' not found (Debian package graphviz)")
    svg = subprocess.run([dot, "-Tsvg"], input=source, capture_output=True, text=True,
                         check=True, timeout=60).stdout
    atomic_write_text(out / "highfive.svg", svg)
    written["svg"] = str(out / "highfive.svg")
    for path in written.values():
        Path(path).chmod(0o644)  # committed files: readable by all
    return written


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="python -m highfive.systems.diagram",
                           description="Write the highfive diagram (dot and svg).")
    parser.add_argument("--out", default="diagrams", help="output directory (default diagrams/)")
    parser.add_argument("--scenario", default=DEFAULT_DIAGRAM_SCENARIO,
                        help=f"scenario to build the diagram for (default "
                             f"{DEFAULT_DIAGRAM_SCENARIO})")
    args = parser.parse_args(argv)
    quiet_drake_logging()
    try:
        written = write_diagram(args.out, args.scenario)
    except (FileNotFoundError, subprocess.CalledProcessError) as error:
        return fail(str(error))
    print(f"wrote {written['dot']} and {written['svg']}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
