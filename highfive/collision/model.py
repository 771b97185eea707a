"""The Drake model of a scene: the robot from ``models/highfive.urdf`` plus every primitive.

Static primitives are registered on the world body. A moving primitive gets its own
model instance whose body hangs from the world on three prismatic joints (x, y, z), so
its position lives in the plant's generalised positions and can be set for any time t.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.planning import RobotDiagram, RobotDiagramBuilder

from highfive.robot.model import BODY_NAMES, JOINT_NAMES, MODELS_DIR, URDF_PATH
from highfive.scene.geometry import Primitive, resolve
from highfive.scene.model import Scenario

COLORS = {
    "wall": [0.72, 0.7, 0.66, 1.0],
    "human": [0.85, 0.68, 0.55, 1.0],
    "palm": [0.95, 0.35, 0.35, 1.0],
    "obstacle": [0.55, 0.4, 0.25, 1.0],
    "moving": [0.8, 0.2, 0.2, 1.0],
}


def shape_of(p: Primitive):
    if p.shape == "box":
        return Box(*p.size)
    if p.shape == "sphere":
        return Sphere(p.size[0])
    if p.shape == "cylinder":
        return Cylinder(p.size[0], p.size[1])
    raise ValueError(f"{p.name}: unknown shape {p.shape!r}")


def color_of(p: Primitive) -> list[float]:
    if p.moving:
        return COLORS["moving"]
    if p.name.startswith("wall"):
        return COLORS["wall"]
    if p.name.startswith("human"):
        return COLORS["palm"] if p.name.endswith("/palm") else COLORS["human"]
    return COLORS["obstacle"]


@dataclass
class SceneModel:
    """A built scene: the RobotDiagram and where things live in it."""

    diagram: RobotDiagram
    robot_instance: object
    primitives: list[Primitive]
    robot_position_indices: np.ndarray  # plant position index of q1..q7
    moving: list[Primitive] = field(default_factory=list)
    moving_position_indices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), int))
    geometry_names: dict = field(default_factory=dict)  # GeometryId -> primitive name
    robot_body_indices: dict = field(default_factory=dict)  # BodyIndex -> body name

    # looked up once: each pybind call costs microseconds, and full_positions runs at
    # every exact check (the diagram is built and finalized before the model exists)
    @cached_property
    def plant(self):
        return self.diagram.plant()

    @cached_property
    def num_positions(self) -> int:
        return self.plant.num_positions()

    def full_positions(self, Q: np.ndarray, t=0.0) -> np.ndarray:
        """Plant positions for robot configurations Q (n, 7) at scene time(s) t."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        full = np.zeros((len(Q), self.num_positions))
        full[:, self.robot_position_indices] = Q
        if self.moving:
            t = np.broadcast_to(np.asarray(t, dtype=float), (len(Q),))
            for p, idx in zip(self.moving, self.moving_position_indices, strict=True):
                full[:, idx] = p.position_at(t)
        return full

    def set_obstacle_positions(self, plant_context, t: float) -> None:
        for p, idx in zip(self.moving, self.moving_position_indices, strict=True):
            q = self.plant.GetPositions(plant_context)
            q[idx] = p.position_at(t)
            self.plant.SetPositions(plant_context, q)


@dataclass
class PlantLayout:
    """Where the robot and the moving obstacles live in a plant built by
    :func:`add_scene_to_plant`.

    Attributes:
        robot_instance: the robot's model instance.
        robot_position_indices: (7,) plant position index of q1..q7.
        moving: the moving primitives, in the order of their joints.
        moving_position_indices: (M, 3) plant position indices of each moving
            primitive's x, y, z joints.
    """

    robot_instance: object
    robot_position_indices: np.ndarray
    moving: list[Primitive]
    moving_position_indices: np.ndarray


def add_scene_to_plant(plant, primitives: list[Primitive], *, visual: bool = True
                       ) -> PlantLayout:
    """Add the robot and the primitives to an unfinalised plant, and finalise it.

    The one plant builder of the project: the checkers' RobotDiagram
    (:func:`build_scene_model`) and the simulation diagram (:mod:`highfive.systems`)
    both use it, so their geometry and joint layout are the same by construction.
    Static primitives are welded to the world; a moving primitive hangs from the
    world on three prismatic joints x, y, z in its own model instance.

    Args:
        plant: an unfinalised ``MultibodyPlant`` (registered with a SceneGraph).
        primitives: the scene's resolved primitives.
        visual: also register visual geometry.
    """
    from pydrake.multibody.parsing import Parser

    parser = Parser(plant)
    parser.package_map().Add("highfive", str(MODELS_DIR))
    (robot,) = parser.AddModels(str(URDF_PATH))
    world = plant.world_body()
    moving: list[Primitive] = []
    moving_joints = []
    for p in primitives:
        shape = shape_of(p)
        if not p.moving:
            X = RigidTransform(RollPitchYaw(*p.rpy), np.asarray(p.position, float))
            plant.RegisterCollisionGeometry(world, X, shape, p.name, _friction())
            if visual:
                plant.RegisterVisualGeometry(world, X, shape, p.name + "/visual",
                                             np.array(color_of(p)))
            continue
        instance = plant.AddModelInstance(f"obstacle_{p.name}")
        inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.1))
        frame = world.body_frame()
        joints = []
        for axis_name, axis in (("x", [1, 0, 0]), ("y", [0, 1, 0]), ("z", [0, 0, 1])):
            body_name = p.name if axis_name == "z" else f"{p.name}__{axis_name}"
            body = plant.AddRigidBody(body_name, instance, inertia)
            joints.append(plant.AddJoint(PrismaticJoint(
                f"{p.name}__{axis_name}", frame, body.body_frame(), np.array(axis, float))))
            frame = body.body_frame()
        X_rot = RigidTransform(RollPitchYaw(*p.rpy), np.zeros(3))
        plant.RegisterCollisionGeometry(body, X_rot, shape, p.name, _friction())
        if visual:
            plant.RegisterVisualGeometry(body, X_rot, shape, p.name + "/visual",
                                         np.array(color_of(p)))
        moving.append(p)
        moving_joints.append(joints)
    plant.Finalize()
    robot_idx = np.array([plant.GetJointByName(n, robot).position_start() for n in JOINT_NAMES])
    moving_idx = np.array([[j.position_start() for j in js] for js in moving_joints],
                          dtype=int).reshape(-1, 3)
    return PlantLayout(robot, robot_idx, moving, moving_idx)


def build_scene_model(scenario: Scenario, *, visual: bool = True,
                      primitives: list[Primitive] | None = None) -> SceneModel:
    """Build the robot and the scene into a finalised :class:`RobotDiagram`."""
    builder = RobotDiagramBuilder(time_step=0.0)
    plant = builder.plant()
    prims = resolve(scenario) if primitives is None else primitives
    layout = add_scene_to_plant(plant, prims, visual=visual)
    diagram = builder.Build()
    inspector = diagram.scene_graph().model_inspector()
    geometry_names = {}
    for gid in inspector.GetAllGeometryIds():
        name = inspector.GetName(gid)
        geometry_names[gid] = name.split("::")[-1]
    robot_bodies = {plant.GetBodyByName(n, layout.robot_instance).index(): n
                    for n in BODY_NAMES}
    return SceneModel(diagram, layout.robot_instance, prims, layout.robot_position_indices,
                      layout.moving, layout.moving_position_indices, geometry_names,
                      robot_bodies)


def _friction():
    from pydrake.multibody.plant import CoulombFriction

    return CoulombFriction(0.5, 0.5)
