"""Seeded generators: the seed's three scenarios ``arch``, ``rooms``, ``missions``, and
``dynamic`` (obstacles the planner is not told about, for the closed loop).

Every random choice comes from ``numpy.random.default_rng(seed)``; the same seed gives
the same scenario. Files generated with seed 0 live in ``experiments/scenarios/``.
"""

from __future__ import annotations

import math

import numpy as np

from highfive.scene.model import (
    Mission,
    Motion,
    Obstacle,
    Opening,
    RobotSetup,
    Scenario,
    Wall,
    Workspace,
)

SCENARIO_NAMES = ("arch", "rooms", "missions")  # the comparison's default scenarios
DYNAMIC_SCENARIO_NAMES = ("dynamic",)  # scenarios for the closed loop (highfive.simulate)


def _wall_through(point, angle, half_length, **kwargs) -> Wall:
    """A wall centred on ``point`` along direction ``angle`` (radians from +x)."""
    u = np.array([math.cos(angle), math.sin(angle)])
    p = np.asarray(point, float)
    a, b = p - half_length * u, p + half_length * u
    return Wall(start=[round(float(a[0]), 4), round(float(a[1]), 4)],
                end=[round(float(b[0]), 4), round(float(b[1]), 4)], **kwargs)


def arch(seed: int = 0) -> Scenario:
    """One wall across the workspace with an arch-shaped hole ("castle gate").

    Randomised: the wall's position (x of its centre), its direction (within 20 degrees of
    the y axis), the opening's offset along the wall, the start and the human's position.
    """
    rng = np.random.default_rng(seed)
    cx = float(rng.uniform(-0.4, 0.4))
    angle = math.pi / 2 + float(rng.uniform(-0.35, 0.35))
    # long enough to cross the whole workspace (and the base radius beyond it)
    half = 2.6 / abs(math.sin(angle))
    offset = float(rng.uniform(-0.9, 0.9))
    wall = _wall_through([cx, 0.0], angle, half, height=2.0, thickness=0.2,
                         opening=Opening(kind="arch", offset=round(offset, 3), width=0.9,
                                         height=1.5))
    start = [-2.4, round(float(rng.uniform(-1.2, 1.2)), 3), 0.0, 0.0, 0.0, 0.0, 0.0]
    human = [2.4, round(float(rng.uniform(-1.2, 1.2)), 3), math.pi]
    return Scenario(name="arch", workspace=Workspace(x=[-3.0, 3.0], y=[-2.0, 2.0]),
                    robot=RobotSetup(start=start), walls=[wall],
                    missions=[Mission(human=human)], seed=seed)


def rooms(seed: int = 0) -> Scenario:
    """Three rooms joined by small doorways: two cross walls and a dividing wall.

    The robot starts in the left room; the human waits in one of the two right rooms,
    reached through a rect door, an arch and a second door.
    """
    rng = np.random.default_rng(seed)
    ws = Workspace(x=[-3.0, 3.0], y=[-2.5, 2.5])
    walls = [
        Wall(start=[-1.0, -2.8], end=[-1.0, 2.8], height=2.0, thickness=0.15,
             opening=Opening(kind="rect", offset=round(float(rng.uniform(-1.5, 1.5)), 3),
                             width=0.75, height=1.6)),
        Wall(start=[1.0, -2.8], end=[1.0, 2.8], height=2.0, thickness=0.15,
             opening=Opening(kind="arch", offset=round(float(rng.uniform(-1.5, 1.5)), 3),
                             width=0.8, height=1.45)),
        Wall(start=[1.0, 0.0], end=[3.2, 0.0], height=2.0, thickness=0.15,
             opening=Opening(kind="arch", offset=round(float(rng.uniform(-0.5, 0.5)), 3),
                             width=0.8, height=1.45)),
    ]
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    # the arch in the second wall opens into the room opposite to the human's
    offset = walls[1].opening.offset
    walls[1].opening.offset = round(-side * abs(offset) if abs(offset) > 0.6 else -side * 1.2, 3)
    human = [2.4, round(side * float(rng.uniform(1.2, 1.8)), 3), math.pi]
    start = [-2.3, round(float(rng.uniform(-1.5, 1.5)), 3), 0.0, 0.0, 0.0, 0.0, 0.0]
    return Scenario(name="rooms", workspace=ws, robot=RobotSetup(start=start), walls=walls,
                    missions=[Mission(human=human)], seed=seed)


def missions(seed: int = 0) -> Scenario:
    """One room, three humans to high-five in order, a crate and a moving cart.

    The cart shuttles across the middle of the room on a known trajectory.
    """
    rng = np.random.default_rng(seed)
    ws = Workspace(x=[-3.0, 3.0], y=[-3.0, 3.0])
    walls = [
        Wall(start=[0.0, -3.3], end=[0.0, 3.3], height=2.0, thickness=0.15,
             opening=Opening(kind="arch", offset=round(float(rng.uniform(-1.5, 1.5)), 3),
                             width=0.9, height=1.5)),
    ]
    humans = [
        [2.5, round(float(rng.uniform(-2.0, 2.0)), 3), math.pi],
        [round(float(rng.uniform(-2.0, -1.0)), 3), 2.6, -math.pi / 2],
        [round(float(rng.uniform(1.0, 2.0)), 3), -2.6, math.pi / 2],
    ]
    y0 = float(rng.uniform(-1.5, 1.5))
    obstacles = [
        Obstacle(name="crate", shape="box", size=[0.5, 0.5, 0.8],
                 position=[-1.8, round(float(rng.uniform(-2.0, -0.8)), 3), 0.4]),
        Obstacle(name="cart", shape="box", size=[0.5, 0.5, 0.6], position=[1.3, y0, 0.3],
                 motion=Motion(waypoints=[[0.0, 1.3, round(y0, 3), 0.3],
                                          [10.0, 1.3, round(-y0, 3), 0.3],
                                          [20.0, 1.3, round(y0, 3), 0.3]])),
    ]
    start = [-2.3, round(float(rng.uniform(-0.5, 0.5)), 3), 0.0, 0.0, 0.0, 0.0, 0.0]
    return Scenario(name="missions", workspace=ws, robot=RobotSetup(start=start), walls=walls,
                    obstacles=obstacles, missions=[Mission(human=h) for h in humans], seed=seed)


def _point(p) -> list[float]:
    return [round(float(v), 3) for v in p]


def dynamic(seed: int = 0) -> Scenario:
    """The arch wall with two obstacles the planner is not told about, three missions.

    * ``person`` (a cylinder) waits beyond the workspace's edge, then walks along the
      wall's far side across the doorway region, at a seeded time and direction;
    * ``cart`` (a box) drives from the side into the robot's straight way to the arch,
      stops there for a few seconds (seeded) and leaves on the other side;
    * missions: a human facing the wall beyond the arch, a human by the far side's
      edge, and a human back on the start side.

    Both motions are ``announced: false``: only the simulator knows them.
    """
    rng = np.random.default_rng(seed)
    cx = float(rng.uniform(-0.3, 0.3))
    angle = math.pi / 2 + float(rng.uniform(-0.2, 0.2))
    half = 2.6 / abs(math.sin(angle))
    offset = round(float(rng.uniform(-0.6, 0.6)), 3)
    wall = _wall_through([cx, 0.0], angle, half, height=2.0, thickness=0.2,
                         opening=Opening(kind="arch", offset=offset, width=0.9, height=1.5))
    u = np.array([math.cos(angle), math.sin(angle)])  # along the wall
    n = np.array([u[1], -u[0]])  # the wall's normal, towards +x
    door = np.array([cx, 0.0]) + offset * u
    side = 1.0 if rng.uniform() < 0.5 else -1.0  # which edge the start side's human uses
    start = [-2.4, round(side * float(rng.uniform(0.6, 1.2)), 3), 0.0, 0.0, 0.0, 0.0, 0.0]
    humans = [
        [2.4, round(float(rng.uniform(-0.8, 0.8)), 3), math.pi],
        [round(float(rng.uniform(1.7, 2.2)), 3), round(side * 1.75, 3), -side * math.pi / 2],
        [-2.5, round(-side * float(rng.uniform(0.6, 1.2)), 3), 0.0],
    ]
    # the person: along the wall's far side, 0.75 m from its centre line
    t_walk = float(rng.uniform(3.0, 9.0))
    speed = float(rng.uniform(0.8, 1.2))
    direction = 1.0 if rng.uniform() < 0.5 else -1.0
    line = door + 0.75 * n
    a, b = line - direction * 3.0 * u, line + direction * 3.0 * u
    t_end = t_walk + 6.0 / speed
    person = Obstacle(name="person", shape="cylinder", size=[0.22, 1.7],
                      position=[*_point(a), 0.85],
                      motion=Motion(waypoints=[[0.0, *_point(a), 0.85],
                                               [round(t_walk, 3), *_point(a), 0.85],
                                               [round(t_end, 3), *_point(b), 0.85]],
                                    announced=False))
    # the cart: from the side into the robot's straight way to the doorway
    front = door - 0.4 * n
    stop = np.array(start[:2]) + float(rng.uniform(0.65, 0.8)) * (front - np.array(start[:2]))
    come = 1.0 if rng.uniform() < 0.5 else -1.0
    entry, exit_ = np.array([stop[0], come * 2.8]), np.array([stop[0], -come * 2.8])
    cart_speed = 1.0
    t_in = float(rng.uniform(0.2, 1.0))
    t_arrive = t_in + float(np.linalg.norm(stop - entry)) / cart_speed
    t_leave = t_arrive + float(rng.uniform(3.0, 5.0))
    t_out = t_leave + float(np.linalg.norm(exit_ - stop)) / cart_speed
    cart = Obstacle(name="cart", shape="box", size=[0.6, 0.5, 0.6],
                    position=[*_point(entry), 0.3],
                    motion=Motion(waypoints=[[0.0, *_point(entry), 0.3],
                                             [round(t_in, 3), *_point(entry), 0.3],
                                             [round(t_arrive, 3), *_point(stop), 0.3],
                                             [round(t_leave, 3), *_point(stop), 0.3],
                                             [round(t_out, 3), *_point(exit_), 0.3]],
                                  announced=False))
    return Scenario(name="dynamic", workspace=Workspace(x=[-3.0, 3.0], y=[-2.0, 2.0]),
                    robot=RobotSetup(start=start), walls=[wall], obstacles=[person, cart],
                    missions=[Mission(human=h) for h in humans], seed=seed)


GENERATORS = {"arch": arch, "rooms": rooms, "missions": missions, "dynamic": dynamic}


def generate(name: str, seed: int = 0) -> Scenario:
    """A generated scenario by name."""
    try:
        return GENERATORS[name](seed)
    except KeyError:
        raise ValueError(f"unknown scenario {name!r} (known: {', '.join(GENERATORS)})") from None
