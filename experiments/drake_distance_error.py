"""How far Drake's distances overstate the true ones: base translations toward an obstacle.

    python experiments/drake_distance_error.py [POSES]   (default 3000)

For a wall (a box whose face x = 1 faces the robot) and a cylinder post, and robot
configurations with the arm anywhere (seeded) and the base 5, 20, 50 or 100 mm from the
obstacle: Drake's distance d of the robot to the obstacle (the exact checker's
``clearance``, which is Drake's ``CalcRobotClearance``), and the first base shift s* along
+x at which Drake's point check collides (bisection to 1e-15 m). A shift along x moves every
robot point by exactly the shift, so the true distance is at most s* (equal for the wall's
face), and d - s* is at least Drake's overstatement. Prints, per obstacle and gap, the
largest d - s*, its 99.9th percentile and how many poses overstate by more than 1e-6 m.
The figures behind docs/design.md, "The verifier's edges by clearance: measured, not
sound". A developer's tool, not part of the package.
"""

from __future__ import annotations

import sys

import numpy as np

from highfive.collision.classical import ClassicalChecker
from highfive.scene import scenario_from_dict

OBSTACLES = {
    "wall": {"name": "wall", "shape": "box", "size": [0.2, 8.0, 8.0], "position": [1.1, 0.0, 1.0]},
    "post": {"name": "post", "shape": "cylinder", "size": [0.3, 6.0],
             "position": [1.3, 0.0, 1.0]},
}
GAPS = (0.005, 0.02, 0.05, 0.1)


def overstatement(exact: ClassicalChecker, poses: int, gap: float, seed: int = 1) -> np.ndarray:
    """d - s* (metres) for ``poses`` seeded arm configurations ``gap`` from the obstacle."""
    rng = np.random.default_rng(seed)
    Q = exact.space.sample(rng, poses)
    Q[:, 1] = rng.uniform(-0.3, 0.3, len(Q))
    Q[:, 0] = 0.0
    env, _ = exact.clearance(Q, influence=3.0)
    Q[:, 0] += env.min(axis=1) - gap
    Q = Q[exact.are_configs_free(Q)]
    d = exact.clearance(Q, influence=1.0)[0].min(axis=1)
    lo, hi = np.zeros(len(Q)), d + 0.01
    X = Q.copy()
    X[:, 0] += hi
    keep = ~exact.are_configs_free(X)
    Q, d, lo, hi = Q[keep], d[keep], lo[keep], hi[keep]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        X = Q.copy()
        X[:, 0] += mid
        ok = exact.are_configs_free(X)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return d - hi


def main(argv: list[str]) -> int:
    if len(argv) > 1:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    poses = int(argv[0]) if argv else 3000
    for name, obstacle in OBSTACLES.items():
        scenario = scenario_from_dict({"name": name, "workspace": {"x": [-3.0, 3.0],
                                                                  "y": [-3.0, 3.0]},
                                       "obstacles": [obstacle]})
        exact = ClassicalChecker(scenario, edge_step=0.01)
        for gap in GAPS:
            e = overstatement(exact, poses, gap)
            print(f"{name}, base {1000 * gap:g} mm away: {len(e)} poses, d - s* at most "
                  f"{e.max():.2e} m (99.9th percentile {np.quantile(e, 0.999):.2e}), "
                  f"{int((e > 1e-6).sum())} above 1e-6 m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
