"""The planner's compiled inner loops (highfive.planning._cnear) against the numpy code.

Every function must give the numpy code's values bit for bit (the planner must grow the
same tree): the squared metric against ``rrt_star._TreeMetric`` (on every kernel: AVX-512,
AVX2, scalar; and whatever BLAS numpy runs on), steering against ``space.clip(
space.interpolate(...))``, the near-set bookkeeping, the rewiring candidates and the
edge arrays against the numpy expressions the planner used. Inputs are adversarial:
wrapped angles at and beyond +-pi, exact ties, empty ranges, NaN, buffers that grow.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_built_from

from highfive.planning import RRTStar, RRTStarOptions, cnear
from highfive.planning import _cnear as _c
from highfive.planning.rrt_star import _IMPROVEMENT, _PlanRun, _TreeMetric
from highfive.space import ConfigurationSpace

REPO_ROOT = Path(__file__).resolve().parents[1]
PI = np.pi


def make_space(weights=None) -> ConfigurationSpace:
    kwargs = {} if weights is None else {"weights": np.asarray(weights, dtype=float)}
    return ConfigurationSpace.for_workspace((-3.0, 3.0), (-2.0, 2.0), **kwargs)


# weights whose squares are not powers of two, so that no product of the metric's sum is
# exact and a fused multiply-add anywhere in it changes the bits (review, helper-34)
WEIGHTS = [1.1, 1.7, 0.9, 1.3, 1.3, 3.0, 0.7]
SPACES = {"unit": make_space(), "weighted": make_space(WEIGHTS)}


def bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=float).tobytes()


def adversarial_nodes(rng, n: int, capacity: int | None = None) -> np.ndarray:
    """(n, 7) column-major rows (a view of a larger buffer) with nasty angles."""
    storage = np.empty((capacity or n, 7), order="F")
    storage[:] = rng.uniform(-4.0, 4.0, storage.shape)
    k = max(1, n // 3)
    specials = np.array([PI, -PI, np.nextafter(PI, 0), np.nextafter(-PI, 0), 3 * PI, -3 * PI,
                         0.0, -0.0, 2 * PI, 1e-300, 7.5 * 2 * PI, 2.0**53, -(2.0**52) - 0.5])
    for j in (2, 6):
        storage[:k, j] = rng.choice(specials, k)
    return storage[:n]


def test_source_matches_the_build():
    assert_built_from(cnear, "_cnear.c", _c.SOURCE_SHA256)


def test_wrapped_squares_are_numpy_elementwise():
    rng = np.random.default_rng(1)
    continuous = np.array([2, 6], dtype=np.int64)
    for n in (0, 1, 5, 300):
        nodes = adversarial_nodes(rng, n, capacity=n + 7)
        for q in (rng.uniform(-4, 4, 7), np.array([0, 0, PI, 0, 0, 0, -PI]),
                  np.array([0, 0, -PI, 0, 0, 0, 2.0**60])):
            want = np.subtract(nodes, q)
            for j in continuous:
                turns = np.rint(want[:, j] * (1.0 / (2.0 * PI)))
                turns *= 2.0 * PI
                want[:, j] -= turns
            want = np.square(want)
            out = np.empty((n + 3, 7), order="F")[:n]
            cnear.wrapped_squares(nodes, q, continuous, out)
            assert bits(out) == bits(want)


@pytest.mark.parametrize("name", sorted(SPACES))
def test_metric_is_the_numpy_metric_bit_for_bit(name):
    """Same values as _TreeMetric.squared, through a history of growing/shrinking calls."""
    space = SPACES[name]
    rng = np.random.default_rng(2)
    reference, compiled = _TreeMetric(space), cnear.CompiledMetric(space)
    sizes = [1, 2, 3, 4, 2, 5, 7, 8, 3, 13, 64, 1, 130, 2049, 4, 5003, 2, 3, 12001]
    for n in sizes:
        nodes = adversarial_nodes(rng, n, capacity=n + int(rng.integers(0, 9)))
        for q in (rng.uniform(-4, 4, 7), nodes[n // 2].copy(),
                  np.array([0.5, 0.1, PI, 0, 0, 0, -PI])):
            want = reference.squared(nodes, q)
            got = compiled.squared(nodes, q)
            assert bits(got) == bits(want), n


def test_nearest_ties_nan_and_empty_ranges():
    space = SPACES["weighted"]
    rng = np.random.default_rng(3)
    metric = cnear.CompiledMetric(space)
    for n in (1, 3, 4, 9, 31, 1000):
        nodes = np.asfortranarray(rng.uniform(-2, 2, (n, 7)))
        q = rng.uniform(-2, 2, 7)
        nodes[n // 2] = q  # a zero distance
        nodes[n - 1] = q  # ... twice: the first one wins
        nodes[0, 2] = q[2] + 2 * PI  # the same point, one turn away
        for start in sorted({0, 1, n // 3, n - 1, n}):
            sq, i, v, head = metric.squared_argmin(nodes, q, start)
            rest = sq[start:]
            if len(rest):
                assert i == int(np.argmin(rest)) and bits(v) == bits(rest.min())
            else:
                assert (i, v) == (-1, np.inf)
            assert head == (sq[:start].min() if start else np.inf)
        nodes[n // 2, 4] = np.nan  # np.argmin returns the first NaN
        sq, i, v, _ = metric.squared_argmin(nodes, q, 0)
        assert i == int(np.argmin(sq)) and np.isnan(v)


def test_steer_is_clip_of_interpolate():
    rng = np.random.default_rng(4)
    for space in SPACES.values():
        continuous = np.flatnonzero(space.continuous).astype(np.int64)
        storage = np.empty((50, 7), order="F")  # strided rows, as the tree's
        storage[:] = rng.uniform(-5, 5, (50, 7))
        storage[:10, [2, 6]] = rng.choice([PI, -PI, 3 * PI, 0.0, -0.0], (10, 2))
        for k in range(49):
            a, b = storage[k], storage[k + 1].copy()
            if k % 5 == 0:
                b[[2, 6]] = a[[2, 6]] + PI  # exactly half a turn apart
            if k % 7 == 0:
                b[0] = space.upper[0]  # on the bound
            for s in (0.0, 1.0, 0.3, float(rng.uniform()), 1e-17):
                want = space.clip(space.interpolate(a, b, s))
                out = np.empty(7)
                cnear.steer(a, b, s, space.lower, space.upper, continuous, out)
                assert bits(out) == bits(want), (k, s)


def test_duration_is_segment_durations():
    """``cnear.duration`` (the node times of insert, rewire and the goals) against
    ``path.segment_durations`` bit for bit: wrapped angles at and beyond +-pi, -0.0,
    subnormal, huge, infinite and NaN coordinates, strided rows, other speed limits."""
    from highfive.planning.path import segment_durations

    rng = np.random.default_rng(9)
    specials = [0.0, -0.0, PI, -PI, 3 * PI, np.nextafter(PI, 0.0), 5e-324, 1e300, -1e300,
                np.inf, -np.inf, np.nan]
    for space in SPACES.values():
        continuous = np.flatnonzero(space.continuous).astype(np.int64)
        for vmax in (np.array([0.5, 0.5, 1.0, 1.0, 1.0, 1.5, 2.0]), rng.uniform(0.1, 3.0, 7)):
            storage = np.empty((400, 7), order="F")  # strided rows, as the tree's
            storage[:] = rng.uniform(-5, 5, (400, 7))
            for k in range(0, 400, 3):
                storage[k, rng.integers(7, size=2)] = rng.choice(specials, 2)
            for k in range(399):
                a, b = storage[k], storage[k + 1]
                with np.errstate(invalid="ignore", over="ignore"):
                    want = float(segment_durations(space, a, b, vmax)[0])
                got = cnear.duration(a, b, vmax, continuous)
                assert bits(np.array(got)) == bits(np.array(want)) or (
                    np.isnan(got) and np.isnan(want)), (k, a, b, got, want)


def test_planner_node_times_keep_their_checks():
    """The planner's speed limits are read-only (its compiled node times use them
    unchecked); limits replaced after construction go through numpy's checks."""
    space = make_space()
    planner = RRTStar(space, FreeChecker(space), options=RRTStarOptions(),
                      velocity_limits=np.array([0.5, 0.5, 1.0, 1.0, 1.0, 1.5, 2.0]))
    with pytest.raises(ValueError, match="read-only"):
        planner.velocity_limits[:] = -1.0
    a, b = np.zeros(7), np.full(7, 0.4)
    assert planner._duration1(a, b) == 0.8  # 0.4 / 0.5
    planner.velocity_limits = -np.ones(7)
    with pytest.raises(ValueError, match="positive"):
        planner._duration1(a, b)


def test_duration_rejects_bad_arguments():
    c = np.array([2, 6], np.int64)
    with pytest.raises(ValueError, match="must all be"):
        cnear.duration(np.zeros(7), np.zeros(6), np.ones(7), c)
    with pytest.raises(IndexError, match="out of range"):
        cnear.duration(np.zeros(7), np.zeros(7), np.ones(7), np.array([7], np.int64))
    with pytest.raises(TypeError):
        cnear.duration(np.zeros(7, np.float32), np.zeros(7), np.ones(7), c)


def test_strided_arguments_of_another_rank_are_refused():
    """An array of the wrong rank is refused before its strides are read (numpy's C API
    path of the extension's argument handling checks the rank first)."""
    c = np.array([2, 6], np.int64)
    out = np.empty((3, 7))
    for nodes in (np.zeros(7), np.zeros((3, 7, 1)), np.float64(0.0)):
        with pytest.raises(ValueError, match="nodes must be 2-dimensional"):
            cnear.wrapped_squares(np.asarray(nodes), np.zeros(7), c, out)


def reference_near(sq, near, nearest, extra, cost, delayed, pb):
    """The planner's numpy near-set bookkeeping (before the C version)."""
    add = [nearest] if nearest >= 0 and not np.any(near == nearest) else []
    add.extend(int(i) for i in extra if not np.any(near == i))
    if add:
        near = np.concatenate([near, np.asarray(add, dtype=np.intp)])
    d = np.sqrt(sq[near])
    c = cost[near]
    via = c + d
    if not delayed:
        return near, d, c, via, None, np.arange(len(near))
    order = np.argsort(via, kind="stable")
    lowest = via[order[0]]
    ask = np.union1d(order[:pb], np.flatnonzero(lowest + d < c - _IMPROVEMENT))
    return near, d, c, via, order, ask


@pytest.mark.parametrize("m", [1, 5, 33, 700])
def test_near_prepare_is_the_numpy_bookkeeping(m):
    rng = np.random.default_rng(5 + m)
    n = max(2 * m, 10)
    for trial in range(20):
        sq = rng.uniform(0, 4, n)
        cost = np.concatenate([rng.uniform(0, 10, n), np.full(5, np.nan)])  # spare capacity
        if trial % 3 == 0:  # ties in the cost through each node
            sq[:] = 1.0
            cost[:n] = np.round(cost[:n])
        near = rng.permutation(n)[:m].astype(np.intp)
        nearest = int(rng.integers(-1, n))
        extra = rng.integers(0, n, int(rng.integers(0, 4))).astype(np.intp)
        if trial % 4 == 1:
            extra = np.array([nearest, nearest], dtype=np.intp)  # duplicates kept, as before
        for delayed in (True, False):
            pb = int(rng.integers(1, 6))
            want = reference_near(sq, near, nearest, extra, cost, delayed, pb)
            cap = m + 1 + len(extra)
            out = [np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap), np.empty(cap),
                   np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64)]
            k, a = cnear.near_prepare(sq, near, nearest, extra, cost, delayed, pb, *out)
            got_near, got_d, got_c, got_via, got_order, got_ask = out
            assert k == len(want[0]) and a == len(want[5])
            assert got_near[:k].tolist() == want[0].tolist()
            for g, w in zip((got_d, got_c, got_via), want[1:4], strict=True):
                assert bits(g[:k]) == bits(w)
            if delayed:
                assert got_order[:k].tolist() == want[4].tolist()
            assert got_ask[:a].tolist() == want[5].tolist()


def test_near_prepare_empty_near_with_extras_and_errors():
    sq, cost = np.array([0.5, 0.25]), np.array([1.0, 2.0])
    out = [np.empty(3, dtype=np.int64), np.empty(3), np.empty(3), np.empty(3),
           np.empty(3, dtype=np.int64), np.empty(3, dtype=np.int64)]
    empty = np.empty(0, dtype=np.intp)
    assert cnear.near_prepare(sq, empty, 1, empty, cost, True, 4, *out) == (1, 1)
    assert out[0][0] == 1 and out[1][0] == 0.5 and out[3][0] == 2.5
    assert cnear.near_prepare(sq, empty, -1, empty, cost, True, 4, *out) == (0, 0)
    with pytest.raises(IndexError):
        cnear.near_prepare(sq, np.array([2], dtype=np.intp), -1, empty, cost, True, 4, *out)
    with pytest.raises(ValueError):  # no room for near + nearest + extra
        cnear.near_prepare(sq, np.array([0, 1, 0], dtype=np.intp), 1, empty, cost, True, 4,
                           *out)
    with pytest.raises(TypeError):
        cnear.near_prepare(sq, np.array([0.0]), -1, empty, cost, True, 4, *out)


def test_improving_and_gather_edges():
    rng = np.random.default_rng(6)
    d, cost = rng.uniform(0, 2, 40), rng.uniform(0, 4, 40)
    cost[5] = 1.0 + d[5] + _IMPROVEMENT  # on the edge of improving: not counted
    for new_cost in (0.0, 1.0, 2.5):
        for j in (0, 5, 39):
            mask = new_cost + d < cost - _IMPROVEMENT
            mask[j] = False
            out = np.empty(40, dtype=np.int64)
            count = cnear.improving(new_cost, d, cost, j, out)
            assert out[:count].tolist() == np.flatnonzero(mask).tolist()
    storage = np.asfortranarray(rng.uniform(-3, 3, (30, 7)))
    nodes, goals = storage[2:], rng.uniform(-3, 3, (3, 7))
    near = np.array([4, 0, 27, 9], dtype=np.intp)
    ask = np.array([0, 2, 3], dtype=np.intp)
    x, targets = rng.uniform(-3, 3, 7), np.array([2, 0], dtype=np.intp)
    A, B = np.empty((5, 7)), np.empty((5, 7))
    cnear.gather_edges(nodes, near, ask, x, goals, targets, A, B)
    np.testing.assert_array_equal(A, np.vstack([nodes[near[ask]], np.tile(x, (2, 1))]))
    np.testing.assert_array_equal(B, np.vstack([np.tile(x, (3, 1)), goals[targets]]))
    with pytest.raises(IndexError):
        cnear.gather_edges(nodes, near, np.array([4, 0, 1], dtype=np.intp), x, goals, targets,
                           A, B)


def test_sq_dist_argument_checks():
    nodes, q, w2 = np.asfortranarray(np.ones((5, 7))), np.zeros(7), np.ones(7)
    continuous = np.array([2, 6], dtype=np.int64)
    out = np.empty(5)
    assert _c.sq_dist(nodes[:0], q, continuous, w2, 0, out[:0]) == (-1, np.inf, np.inf)
    with pytest.raises(TypeError):  # the old signature, with an order
        _c.sq_dist(nodes, q, continuous, w2, 1, 0, out)
    with pytest.raises(ValueError):
        _c.sq_dist(nodes, q, continuous, w2, 0, out[:4])
    with pytest.raises(ValueError):
        _c.sq_dist(nodes, q, continuous, w2, -1, out)
    with pytest.raises(IndexError):
        _c.sq_dist(nodes, q, np.array([7], dtype=np.int64), w2, 0, out)
    with pytest.raises(IndexError):
        cnear.wrapped_squares(nodes, q, np.array([7], dtype=np.int64), np.empty((5, 7)))
    with pytest.raises(TypeError):
        cnear.wrapped_squares(nodes.astype(np.float32), q, continuous, np.empty((5, 7)))
    with pytest.raises(ValueError):
        cnear.wrapped_squares(nodes, q[:6], continuous, np.empty((5, 7)))


class FreeChecker:
    """Everything free at no cost (as the floor benchmark's)."""

    is_static = True

    def __init__(self, space) -> None:
        self.space = space
        self.stats = {}

    def are_configs_free(self, Q, t=0.0):
        return np.ones(len(np.atleast_2d(Q)), dtype=bool)

    def are_edges_free(self, A, B, t_a=0.0, t_b=None):
        return np.ones(len(np.atleast_2d(A)), dtype=bool)


class NumpyMetric(_TreeMetric):
    """The numpy reference with the compiled metric's interface."""

    def squared_argmin(self, nodes, q, start):
        sq = self.squared(nodes, q)
        rest = sq[start:]
        i = int(np.argmin(rest)) if len(rest) else -1
        v = float(rest[i]) if len(rest) else np.inf
        return sq, i, v, float(sq[:start].min()) if start > 0 else np.inf


def free_tree(space, rewire: str, metric=None) -> tuple:
    """The tree of 1300 iterations against :class:`FreeChecker` (seed 7): its size, node,
    parent and cost bits."""
    planner = RRTStar(space, FreeChecker(space), options=RRTStarOptions(
        max_iterations=1300, time_limit_s=600.0, rewire=rewire,
        rewire_factor=3.0 if rewire == "k_nearest" else 10.0))
    if metric is not None:
        planner._metric = metric
    goal = np.where(space.continuous, 0.0, space.upper)
    planner.plan(np.zeros(7), goal[None], np.random.default_rng(7), seed=7)
    tree = planner.last_tree
    return tree.size, bits(tree.nodes), tree.parent.tobytes(), bits(tree.cost)


@pytest.mark.parametrize("rewire", ["k_nearest", "radius"])
def test_planner_grows_the_same_tree_with_either_metric(rewire, monkeypatch):
    """The compiled metric and its numpy reference grow the same tree, past the tree's
    (1024) and the near buffers' (64) initial capacities."""
    space = SPACES["weighted"]
    capacities = []
    grow = _PlanRun._near_buffers

    def recording(self, capacity):
        capacities.append(capacity)
        grow(self, capacity)

    monkeypatch.setattr(_PlanRun, "_near_buffers", recording)
    trees = [free_tree(space, rewire, metric)
             for metric in (NumpyMetric(space), cnear.CompiledMetric(space))]
    assert trees[0][0] > 1024
    assert trees[0] == trees[1]
    assert max(capacities) > 64


TREE_CODE = (
    "import hashlib, sys\n"
    "import numpy as np\n"
    "sys.path.insert(0, 'tests')\n"
    "from test_near import SPACES, free_tree\n"
    "rng = np.random.default_rng(1)\n"
    "a, w = np.asfortranarray(rng.uniform(0, 9, (999, 7))), rng.uniform(0.3, 3, 7)\n"
    "print(hashlib.sha256(repr(free_tree(SPACES['weighted'], 'k_nearest')).encode())"
    ".hexdigest(), hashlib.sha256((a @ w).tobytes()).hexdigest())\n")


def test_the_tree_does_not_depend_on_the_blas_kernel():
    """The same seed grows the same tree whatever BLAS kernel numpy's OpenBLAS runs
    (``OPENBLAS_CORETYPE``): the metric's sum has one order of its own. Its matrix-vector
    product, which the metric used to be, rounds differently under some of them (printed
    second; on this project's machines Sandybridge's differs from the others')."""
    out = {}
    for core in ("", "Sandybridge", "Haswell"):
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
        if core:
            env["OPENBLAS_CORETYPE"] = core
        run = subprocess.run([sys.executable, "-c", TREE_CODE], capture_output=True,
                             text=True, cwd=REPO_ROOT, timeout=300, env=env)
        assert run.returncode == 0, run.stderr
        out[core] = run.stdout.split()
    assert len({tree for tree, _ in out.values()}) == 1, out


def test_missing_extension_says_how_to_build_it():
    code = ("import sys; sys.modules['highfive.planning._cnear'] = None\n"
            "try:\n    import highfive.planning.cnear\n"
            "except ImportError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO_ROOT, timeout=60, check=True).stdout
    assert "pip install -e ." in out and "_cnear.c" in out


def test_shift_subtree_is_the_numpy_shift():
    """Reparenting's cost/time shift of the subtree, against the fancy-indexed add."""
    rng = np.random.default_rng(8)
    n = 300
    parent = np.array([-1] + [int(rng.integers(0, i)) for i in range(1, n)])
    children = [[] for _ in range(n)]
    for i in range(1, n):
        children[parent[i]].append(i)
    cost, time = rng.uniform(0, 9, n + 10), rng.uniform(0, 9, n + 10)
    for i in (0, 1, 7, n - 1):
        want_c, want_t = cost.copy(), time.copy()
        stack, sub = [i], [i]
        while stack:
            kids = children[stack.pop()]
            sub.extend(kids)
            stack.extend(kids)
        dc, dt = float(rng.normal()), float(rng.normal())
        want_c[np.asarray(sub[1:], dtype=np.intp)] += dc
        want_t[np.asarray(sub[1:], dtype=np.intp)] += dt
        assert cnear.shift_subtree(children, i, cost, time, dc, dt) == len(sub)
        assert bits(cost) == bits(want_c) and bits(time) == bits(want_t)
    with pytest.raises(IndexError):
        cnear.shift_subtree(children, n, cost, time, 0.0, 0.0)
    with pytest.raises(ValueError):  # a cycle is no tree
        cnear.shift_subtree([[1], [0]], 0, cost, time, 0.0, 0.0)


@pytest.mark.parametrize("narrower", ["HIGHFIVE_CNEAR_NO_AVX512", "HIGHFIVE_CNEAR_NO_AVX2"])
def test_the_narrower_kernels_too(narrower):
    """With AVX-512 (or AVX2 as well) switched off, the AVX2 (or the scalar) kernel: the
    same bits as the numpy reference."""
    code = ("import numpy as np\n"
            "from highfive.planning import cnear\n"
            "from highfive.planning.rrt_star import _TreeMetric\n"
            "from highfive.space import ConfigurationSpace\n"
            f"assert not cnear.{'HAVE_AVX2' if narrower.endswith('AVX2') else 'HAVE_AVX512'}\n"
            "space = ConfigurationSpace.for_workspace((-3, 3), (-2, 2),\n"
            f"    weights=np.array({WEIGHTS}))\n"
            "rng = np.random.default_rng(9)\n"
            "ref, new = _TreeMetric(space), cnear.CompiledMetric(space)\n"
            "for n in (0, 1, 3, 4, 5, 11, 17, 999, 5003):\n"
            "    nodes = np.asfortranarray(rng.uniform(-7, 7, (n, 7)))\n"
            "    nodes[: n // 3, 2] = rng.choice([np.pi, -np.pi, 3 * np.pi], n // 3)\n"
            "    q = rng.uniform(-4, 4, 7)\n"
            "    assert ref.squared(nodes, q).tobytes() == new.squared(nodes, q).tobytes()\n"
            "print('ok')\n")
    env = {**os.environ, narrower: "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO_ROOT, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
