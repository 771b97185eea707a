"""Seeded generators for the seed's three scenarios: ``arch``, ``rooms``, ``missions``.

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

SCENARIO_NAMES = ("arch", "rooms", "missions")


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


GENERATORS = {"arch": arch, "rooms": rooms, "missions": missions}


def generate(name: str, seed: int = 0) -> Scenario:
    """A generated scenario by name."""
    try:
        return GENERATORS[name](seed)
    except KeyError:
        raise ValueError(f"unknown scenario {name!r} (known: {', '.join(GENERATORS)})") from None
