"""``python -m highfive.viz.cspace``: a 2-D slice of configuration space.

Shows the true C-obstacle (the exact checker on a grid) and, over it, the configurations
that the learned cache claims: obstacle regions (by colliding body) and, with
``--free-space``, free-space certificates. The cache learns from ``--samples`` random
configurations in the same slice (not from the grid it is drawn on).

    python -m highfive.viz.cspace --scenario arch --joints q1,q2 \
        --out experiments/figures/cspace_arch_q1q2.png
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from highfive.cli import EXIT_OK, OneLineParser, fail
from highfive.robot.model import BODY_NAMES, JOINT_NAMES

BODY_COLORS = ["#1f77b4", "#17becf", "#ff7f0e", "#d62728", "#9467bd", "#e377c2"]


def slice_figure(problem, joints: tuple[int, int], at: np.ndarray, out: str, *,
                 samples: int = 4000, seed: int = 0, resolution: int = 160) -> dict:
    """Draw the slice and return counts (true obstacle cells, claimed, false claims).

    Args:
        problem: a :class:`~highfive.problem.Problem` whose checker is a learned one
            (``cached``, or ``cached-free`` to draw the certificates too).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    checker = problem.checker
    free_space = checker.free_space
    space = checker.space
    i, j = joints
    lo, hi = space.lower.copy(), space.upper.copy()
    rng = np.random.default_rng(seed)
    train = np.tile(at, (samples, 1))
    train[:, i] = rng.uniform(lo[i], hi[i], samples)
    train[:, j] = rng.uniform(lo[j], hi[j], samples)
    for chunk in np.array_split(train, max(1, samples // 100)):
        checker.are_configs_free(chunk)
    if free_space:
        checker.learn_free(train[checker.exact.are_configs_free(train)][: samples // 4])
    xs = np.linspace(lo[i], hi[i], resolution)
    ys = np.linspace(lo[j], hi[j], resolution)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    grid = np.tile(at, (X.size, 1))
    grid[:, i], grid[:, j] = X.ravel(), Y.ravel()
    exact_free = checker.exact.are_configs_free(grid).reshape(X.shape)
    claimed, which = checker.cache.contains(grid, return_region=True)
    body = np.where(claimed, checker.region_bodies(which), -1)
    fig, ax = plt.subplots(figsize=(7.5, 6))
    extent = (lo[i], hi[i], lo[j], hi[j])
    ax.imshow(~exact_free, origin="lower", extent=extent, cmap=ListedColormap(["white", "0.55"]),
              aspect="auto", interpolation="nearest")
    overlay = np.ma.masked_less(body.reshape(X.shape), 0)
    ax.imshow(overlay, origin="lower", extent=extent, cmap=ListedColormap(BODY_COLORS),
              vmin=-0.5, vmax=len(BODY_NAMES) - 0.5, alpha=0.75, aspect="auto",
              interpolation="nearest")
    cert = np.zeros(len(grid), bool)
    if free_space:
        cert = checker.cache.certified_free(grid)
        ax.contour(X, Y, cert.reshape(X.shape), levels=[0.5], colors="green", linewidths=0.8)
    ax.set_xlabel(f"{JOINT_NAMES[i]}")
    ax.set_ylabel(f"{JOINT_NAMES[j]}")
    true_obstacle = int((~exact_free).sum())
    n_claimed = int(claimed.sum())
    false_claims = int((claimed & exact_free.ravel()).sum())
    ax.set_title(f"{problem.scenario.name}: C-obstacle slice ({JOINT_NAMES[i]}, {JOINT_NAMES[j]}); "
                 f"cache claims {n_claimed}/{true_obstacle} obstacle cells, {false_claims} false",
                 fontsize=9)
    handles = [plt.Rectangle((0, 0), 1, 1, color="0.55", label="true C-obstacle (exact)")]
    for k, name in enumerate(BODY_NAMES):
        if (body == k).any():
            handles.append(plt.Rectangle((0, 0), 1, 1, color=BODY_COLORS[k], alpha=0.75,
                                         label=f"cached region: {name}"))
    if free_space:
        handles.append(plt.Line2D([], [], color="green", label="free-space certificates"))
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.9)
    others = ", ".join(f"{JOINT_NAMES[k]}={at[k]:.2f}" for k in range(7) if k not in joints)
    fig.text(0.01, 0.01, f"fixed: {others}; learned from {samples} random slice samples "
             f"(seed {seed}); {checker.cache.num_regions} regions", fontsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    from pathlib import Path

    Path(out).parent.mkdir(parents=True, exist_ok=True)
    tmp = str(out) + ".tmp.png"
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    import os

    os.replace(tmp, out)
    return {"true_obstacle_cells": true_obstacle, "claimed_cells": n_claimed,
            "false_claims": false_claims, "regions": checker.cache.num_regions,
            "certified_cells": int(cert.sum())}


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="python -m highfive.viz.cspace", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", required=True, help="arch|rooms|missions or a file")
    parser.add_argument("--seed", type=int, default=0, help="scenario and sampling seed")
    parser.add_argument("--joints", default="q1,q2", help="two joints, e.g. q1,q2")
    parser.add_argument("--at", type=float, nargs=7, default=None,
                        help="the configuration the slice passes through (default: start)")
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--resolution", type=int, default=160)
    parser.add_argument("--free-space", action="store_true")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    from highfive.problem import load_problem

    try:
        names = [s.strip() for s in args.joints.split(",")]
        if len(names) != 2 or any(n not in JOINT_NAMES for n in names) or names[0] == names[1]:
            raise ValueError(f"--joints: expected two of {', '.join(JOINT_NAMES)}, "
                             f"got {args.joints!r}")
        if args.samples < 1 or args.resolution < 2:
            raise ValueError("--samples and --resolution must be positive")
        problem = load_problem(args.scenario, args.seed,
                               "cached-free" if args.free_space else "cached")
    except ValueError as e:
        return fail(str(e))
    at = np.asarray(args.at if args.at is not None else problem.scenario.robot.start, float)
    info = slice_figure(problem, (JOINT_NAMES.index(names[0]), JOINT_NAMES.index(names[1])),
                        at, args.out, samples=args.samples, seed=args.seed,
                        resolution=args.resolution)
    print(f"wrote {args.out}: {info}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
