"""The compiled region builder (highfive.collision.cregions / _cregions.c) against the
Python reference (regions.build_regions_python with the numpy solver).

Bit for bit where the C header claims it (every field but the bounding box), when
numpy's BLAS sums small products in the orders the C code writes out (probed below);
1e-12 relative everywhere else. Membership of configurations near the regions agrees,
configurations inside compiled regions are in collision for the exact checker, the
stale-build check works, and bad input is refused with a clear error.
"""

from __future__ import annotations

import sys
import warnings
from fractions import Fraction

import numpy as np
import pytest
from conftest import assert_built_from

import highfive.collision
from highfive.collision import _cregions, cregions, regions
from highfive.collision.classical import ClassicalChecker
from highfive.collision.kinematics import body_axis
from highfive.collision.regions import build_regions, build_regions_python
from highfive.robot.model import BODY_NAMES, CONTINUOUS
from highfive.scene import generate, resolve, scenario_from_dict
from highfive.scene.geometry import Primitive

FIELDS = ("s", "tau", "A", "b", "c", "bbox")
PLANAR = ("base", "column")


def _fma(a, b, c) -> float:
    return float(Fraction(a) * Fraction(b) + Fraction(c))


def blas_orders_modelled(n: int = 60) -> bool:
    """Whether numpy's small products on this machine sum in the C code's orders (the
    header of _cregions.c, point 2), on random data of the shapes the builder uses."""
    rng = np.random.default_rng(7)
    for _ in range(n):
        a, b = rng.standard_normal(3), rng.standard_normal(3)
        s = 0.0
        for k in range(3):
            s = _fma(a[k], b[k], s)
        if a @ b != s:
            return False
        T, M = rng.standard_normal((4, 4)), rng.standard_normal((4, 4))
        P = T @ M
        for i in range(4):
            for j in range(4):
                s = 0.0
                for k in range(4):
                    s = _fma(T[i, k], M[k, j], s)
                if P[i, j] != s:
                    return False
        G, x = rng.standard_normal((10, 3)), rng.standard_normal(3)
        y = G @ x
        if any(y[i] != 0.0 + _fma(G[i, 2], x[2], _fma(G[i, 0], x[0], G[i, 1] * x[1]))
               for i in range(10)):
            return False
        R = rng.standard_normal((3, 3))
        Gf = np.concatenate([R.T, -R.T])
        y = Gf @ x
        for i in range(6):
            if i < 4:
                want = (0.0 + _fma(Gf[i, 0], x[0], Gf[i, 1] * x[1])) + Gf[i, 2] * x[2]
            else:
                want = 0.0 + _fma(Gf[i, 2], x[2], _fma(Gf[i, 1], x[1], _fma(Gf[i, 0], x[0],
                                                                            0.0)))
            if y[i] != want:
                return False
        T = rng.standard_normal((4, 4))
        y = Gf @ T[:3, 3]  # a strided vector
        for i in range(6):
            x3 = T[:3, 3]
            if i < 4:
                want = ((0.0 + Gf[i, 0] * x3[0]) + Gf[i, 1] * x3[1]) + Gf[i, 2] * x3[2]
            else:
                want = 0.0 + _fma(Gf[i, 2], x3[2], _fma(Gf[i, 1], x3[1], _fma(Gf[i, 0], x3[0],
                                                                              0.0)))
            if y[i] != want:
                return False
        A = rng.standard_normal((16, 7))
        y = A[:, :2] @ x[:2]
        if any(y[i] != 0.0 + _fma(A[i, 0], x[0], A[i, 1] * x[1]) for i in range(16)):
            return False
    return True


MODELLED = blas_orders_modelled()


def _random_primitive(rng, shape: str, tilted: bool, pos) -> Primitive:
    size = {"box": list(rng.uniform(0.05, 1.0, 3)), "sphere": [float(rng.uniform(0.05, 0.5))],
            "cylinder": [float(rng.uniform(0.05, 0.4)), float(rng.uniform(0.1, 1.5))]}[shape]
    rpy = list(rng.uniform(-3.5, 3.5, 3)) if tilted else [0.0, 0.0, float(rng.uniform(-7, 7))]
    return Primitive(f"{shape}{int(rng.integers(1000))}", shape, size, list(pos), rpy)


def _config(rng) -> np.ndarray:
    # q3 and q7 anywhere (wrapped angles), the arm joints across their limits
    return np.concatenate([rng.uniform(-1.5, 1.5, 2), rng.uniform(-9.0, 9.0, 1),
                           rng.uniform(-2.5, 2.5, 3), rng.uniform(-9.0, 9.0, 1)])


def _witness(rng, k: int):
    """A random witness near body k (a region usually exists) or, one time in eight,
    far from it (none)."""
    s = _config(rng)
    name = BODY_NAMES[k]
    shape = ("box", "sphere", "cylinder")[int(rng.integers(3))]
    tilted = rng.random() < 0.4
    if name in PLANAR:
        near = np.array([s[0], s[1], rng.uniform(-0.2, 1.1)]) + np.r_[rng.normal(0, 0.25, 2), 0]
    else:
        p0, u, _ = body_axis(s, name)
        near = p0 + u * rng.uniform(0.0, 0.3) + rng.normal(0, 0.05, 3)
    far = rng.random() < 0.125
    pos = near + (np.array([4.0, 0.0, 0.0]) if far else 0.0)
    p = _random_primitive(rng, shape, tilted, pos)
    position = None
    if rng.random() < 0.25:  # a moving obstacle: the centre at the witness's time
        position = np.asarray(pos) + rng.normal(0, 0.02, 3)
    mode = "seed" if rng.random() < 0.3 else "certified"
    return k, p, s, position, mode


@pytest.fixture(scope="module")
def witnesses():
    rng = np.random.default_rng(20240611)
    return [_witness(rng, k) for _ in range(500) for k in range(len(BODY_NAMES))]


@pytest.fixture(scope="module")
def pairs(witnesses):
    """(witness, python regions, compiled regions) for every witness."""
    out = []
    for k, p, s, position, mode in witnesses:
        py = build_regions_python(k, BODY_NAMES[k], p, s, mode=mode, position=position)
        cc = cregions.build_regions_compiled(k, BODY_NAMES[k], p, s, mode=mode,
                                             position=position)
        out.append(((k, p, s, position, mode), py, cc))
    return out


def _rel(x, y) -> float:
    finite = np.isfinite(x)
    assert np.array_equal(finite, np.isfinite(y)) and np.array_equal(x[~finite], y[~finite])
    d = np.abs(x[finite] - y[finite])
    return float((d / np.maximum(1.0, np.abs(x[finite]))).max()) if d.size else 0.0


def _bits(x, y) -> bool:
    return bool(np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)))


def test_compiled_regions_equal_the_python_ones(pairs):
    kinds: dict = {}
    exact_claims = worst = 0.0
    for (k, p, _s, position, mode), py, cc in pairs:
        assert len(py) == len(cc), (BODY_NAMES[k], p, mode)
        key = (BODY_NAMES[k], p.shape, mode, position is not None)
        kinds.setdefault(key, [0, 0])[len(py)] += 1
        if not py:
            continue
        a, b = py[0], cc[0]
        assert (a.t_lo, a.t_hi, a.body, a.obstacle, a.null_dim, a.planar) == \
            (b.t_lo, b.t_hi, b.body, b.obstacle, b.null_dim, b.planar)
        assert type(b.t_lo) is float and type(b.null_dim) is int and type(b.planar) is bool
        for f in FIELDS:
            x, y = getattr(a, f), getattr(b, f)
            assert x.shape == y.shape and y.dtype == np.float64
            if MODELLED and f != "bbox":
                assert _bits(x, y), (f, BODY_NAMES[k], p, mode)
                exact_claims += 1
            else:
                worst = max(worst, _rel(x, y))
    assert worst <= 1e-12, worst
    # every body met every shape with and without a region, in both modes
    for name in BODY_NAMES:
        for shape in ("box", "sphere", "cylinder"):
            got = [sum(v[1] for kk, v in kinds.items() if kk[:2] == (name, shape))]
            assert got[0] > 10, (name, shape, kinds)
        assert sum(v[0] for kk, v in kinds.items() if kk[0] == name) > 20, name
        for mode in ("seed", "certified"):
            assert sum(v[1] for kk, v in kinds.items() if kk[0] == name and kk[2] == mode)
    assert sum(v[1] for kk, v in kinds.items() if kk[3]) > 200  # position= overrides
    print(f"\nBLAS orders modelled: {MODELLED}; bit-identical fields: {int(exact_claims)}; "
          f"worst relative difference elsewhere: {worst:.2e}")


def test_tilted_and_upright_obstacles_both_give_planar_answers(pairs):
    # planar bodies: regions only for upright boxes and cylinders (and every sphere)
    seen = {"upright": 0, "tilted_none": 0}
    for (k, p, _s, _pos, _m), py, cc in pairs:
        if BODY_NAMES[k] not in PLANAR or p.shape == "sphere":
            continue
        upright = p.rpy[0] == 0.0 and p.rpy[1] == 0.0
        if upright and py:
            seen["upright"] += 1
            assert cc[0].planar
        if not upright:
            assert not py and not cc
            seen["tilted_none"] += 1
    assert min(seen.values()) > 20, seen


def test_membership_agrees_near_the_regions(pairs):
    rng = np.random.default_rng(5)
    tested = inside = 0
    for (_k, _p, s, _pos, _m), py, cc in pairs[::3]:
        if not py:
            continue
        scale = np.where(np.isfinite(py[0].tau), py[0].tau, 0.3)
        scale[:2] = 0.05
        Q = s + rng.normal(size=(60, 7)) * scale * rng.uniform(0.2, 2.0, (60, 1))
        Q[::7, 2] += 2 * np.pi  # the same configurations, q3 wrapped
        got, want = cc[0].contains(Q, CONTINUOUS), py[0].contains(Q, CONTINUOUS)
        assert np.array_equal(got, want)
        tested += len(Q)
        inside += int(want.sum())
    assert tested > 10_000 and inside > 1000, (tested, inside)


def test_batch_equals_single_calls(witnesses):
    by_mode: dict = {}
    for w in witnesses[:600]:
        by_mode.setdefault(w[4], []).append(w)
    for mode, ws in by_mode.items():
        batch = cregions.build_many([(k, p, s, pos) for k, p, s, pos, _ in ws], mode=mode)
        for (k, p, s, pos, _), r in zip(ws, batch, strict=True):
            single = cregions.build_regions_compiled(k, BODY_NAMES[k], p, s, mode=mode,
                                                     position=pos)
            assert (r is None) == (not single)
            if r is not None:
                for f in FIELDS:
                    assert _bits(getattr(r, f), getattr(single[0], f)), f


def test_no_region_cases():
    s = np.zeros(7)
    far = Primitive("far", "box", [0.2, 0.2, 0.2], [5.0, 5.0, 1.0])
    high = Primitive("high", "box", [0.2, 0.2, 0.2], [0.0, 0.0, 3.0])  # above base/column
    for k, name in enumerate(BODY_NAMES):
        for p in (far, high):
            assert build_regions_python(k, name, p, s) == []
            assert cregions.build_regions_compiled(k, name, p, s) == []
    # a sphere just below the base's bottom by less than the margin: none
    low = Primitive("low", "sphere", [0.1], [0.0, 0.0, -0.1 + 0.5e-7])
    assert build_regions_python(0, "base", low, s) == []
    assert cregions.build_regions_compiled(0, "base", low, s) == []


# --- soundness against the exact checker ----------------------------------------------

SHAPES_SCENE = {
    "name": "cregions-shapes",
    "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
    "robot": {"start": [-1.5, -1.5, 0.0, 0.0, 0.0, 0.0, 0.0]},
    "obstacles": [
        {"name": "crate", "shape": "box", "size": [0.4, 0.6, 0.3], "position": [0.5, 0.0, 0.15],
         "rpy": [0.0, 0.0, 0.4]},
        {"name": "tilted", "shape": "box", "size": [0.5, 0.08, 0.5],
         "position": [0.0, 0.55, 0.9], "rpy": [0.3, 0.5, 1.0]},
        {"name": "ball", "shape": "sphere", "size": [0.15], "position": [-0.4, 0.4, 1.1]},
        {"name": "post", "shape": "cylinder", "size": [0.08, 1.6], "position": [-0.5, -0.4, 0.8]},
        {"name": "pipe", "shape": "cylinder", "size": [0.05, 0.9], "position": [0.3, -0.5, 1.0],
         "rpy": [1.2, 0.3, 0.0]},
    ],
}


@pytest.mark.parametrize("scene", ["shapes", "rooms"])
def test_configurations_inside_compiled_regions_collide(scene):
    sc = scenario_from_dict(SHAPES_SCENE) if scene == "shapes" else generate("rooms", 1)
    exact = ClassicalChecker(sc)
    prims = {p.name: p for p in resolve(sc)}
    rng = np.random.default_rng(11)
    Q = exact.space.sample(rng, 3000)
    bad = Q[~exact.are_configs_free(Q)][:200]
    built, claims, bodies = [], [], set()
    for q in bad:
        for w in exact.witnesses(q)[:2]:
            if w.obstacle.startswith("self:") or w.obstacle not in prims:
                continue
            k = BODY_NAMES.index(w.body)
            for r in cregions.build_regions_compiled(k, w.body, prims[w.obstacle], q):
                built.append(r)
                bodies.add(w.body)
    assert len(built) > 50, len(built)
    for r in built:
        scale = np.where(np.isfinite(r.tau), r.tau, np.pi)
        scale[:2] = 0.3 if r.planar else 0.05
        P = r.s + rng.uniform(-1, 1, (40, 7)) * scale
        P = P[r.contains(P, CONTINUOUS)]
        claims.append(P)
    X = np.concatenate(claims)
    assert len(X) > 2000, len(X)
    free = exact.are_configs_free(X)
    assert not free.any(), f"{int(free.sum())} of {len(X)} claimed configurations are free"
    assert len(bodies) >= 3, bodies


# --- dispatch, stale build, bad input --------------------------------------------------


def test_build_regions_uses_the_compiled_builder(witnesses, monkeypatch):
    assert regions.compiled_builder() is cregions.build_regions_compiled
    calls = []

    def spy(*args, **kwargs):
        calls.append(args)
        return cregions.build_regions_compiled(*args, **kwargs)

    monkeypatch.setattr(regions, "_COMPILED", [spy])
    # a witness that has a region (so that the lengths below are not 0 == 0)
    k, p, s, position, mode = next(
        w for w in witnesses
        if build_regions_python(w[0], BODY_NAMES[w[0]], w[1], w[2], mode=w[4], position=w[3]))
    got = build_regions(k, BODY_NAMES[k], p, s, mode=mode, position=position)
    want = cregions.build_regions_compiled(k, BODY_NAMES[k], p, s, mode=mode,
                                           position=position)
    assert calls and len(got) == len(want) > 0
    from highfive.collision.cached import CachedChecker

    assert "build_regions" in CachedChecker.learn_collisions.__code__.co_names


def test_fallbacks(monkeypatch, tmp_path):
    monkeypatch.setattr(regions, "_COMPILED", [])
    monkeypatch.setitem(sys.modules, "highfive.collision.cregions", None)  # import fails
    monkeypatch.delattr(highfive.collision, "cregions")
    assert regions.compiled_builder() is None
    monkeypatch.undo()

    monkeypatch.setattr(regions, "_COMPILED", [])
    monkeypatch.setenv("HIGHFIVE_PYTHON_REGIONS", "1")
    assert regions.compiled_builder() is None
    monkeypatch.undo()

    edited = tmp_path / "_cregions.c"
    edited.write_bytes(cregions.SOURCE.read_bytes() + b"\n/* edited */\n")
    monkeypatch.setattr(cregions, "SOURCE", edited)
    monkeypatch.setattr(regions, "_COMPILED", [])
    assert cregions.is_stale()
    with pytest.warns(RuntimeWarning, match="changed since the extension was built"):
        assert regions.compiled_builder() is None
    s = np.zeros(7)
    p = Primitive("crate", "box", [0.4, 0.6, 0.3], [0.0, 0.0, 0.15])
    (r,) = build_regions(0, "base", p, s)  # the Python reference then
    assert r.planar


def test_extension_is_built_from_this_source():
    assert_built_from(cregions, "_cregions.c", _cregions.SOURCE_SHA256)
    assert not cregions.is_stale()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert regions.compiled_builder() is not None


def _args(n=2):
    body = np.array([1, 0][:n] + [0] * max(0, n - 2), np.int64)  # the column, the base
    kind = np.zeros(n, np.int64)
    size = np.full((n, 3), 0.3)
    rpy = np.zeros((n, 3))
    pos = np.tile([0.3, 0.0, 0.6], (n, 1))  # overlaps both heights
    S = np.zeros((n, 7))
    return [cregions._MODEL, body, kind, size, rpy, pos, S, 0, 0.5,
            *cregions.Outputs(n).args()]


def test_the_raw_call_works():
    assert _cregions.build_regions(*_args()) == 2


@pytest.mark.parametrize(("index", "value", "error", "match"), [
    (1, np.array([2, 0], np.int32), TypeError, "body must have dtype int64"),
    (1, np.array([9, 0], np.int64), IndexError, r"body\[0\] = 9 is out of range"),
    (2, np.array([0, 7], np.int64), ValueError, r"kind\[1\] = 7 is not a shape"),
    (3, np.full((2, 2), 0.3), ValueError, r"size must have shape \(n, 3\)"),
    (3, np.full((2, 6), 0.3)[:, ::2], ValueError, "size must be a C-contiguous"),
    (6, np.full((2, 7), np.nan), ValueError, "S must be finite"),
    (5, [[0.0] * 3] * 2, TypeError, "pos must be a float64 numpy array"),
    (0, np.zeros(5), ValueError, "model must have shape"),
    (7, 3, ValueError, "mode must be 0 .certified. or 1 .seed."),
    (8, 0.0, ValueError, "depth_share must be in"),
    (11, np.zeros((2, 16, 6)), ValueError, r"out_A must have shape \(n, MAX_ROWS, 7\)"),
    (19, np.zeros(2, np.int64), TypeError, "out_ok must have dtype bool"),
])
def test_bad_input_is_refused(index, value, error, match):
    args = _args()
    args[index] = value
    with pytest.raises(error, match=match):
        _cregions.build_regions(*args)


def test_bad_input_to_the_wrapper_is_refused():
    s = np.zeros(7)
    p = Primitive("crate", "box", [0.4, 0.6, 0.3], [0.0, 0.0, 0.15])
    with pytest.raises(ValueError, match="body 0 is 'base', not 'hand'"):
        cregions.build_regions_compiled(0, "hand", p, s)
    with pytest.raises(ValueError, match="could not broadcast|cannot reshape"):
        cregions.build_regions_compiled(0, "base", p, np.zeros(6))
    out = cregions.Outputs(2)
    out.A.flags.writeable = False
    args = _args()
    args[9:] = out.args()
    with pytest.raises(ValueError, match="out_A must be a C-contiguous, writable"):
        _cregions.build_regions(*args)
    weird = Primitive("cone", "cone", [0.1], [0.0, 0.0, 0.3])
    assert cregions.build_regions_compiled(0, "base", weird, s) == []  # as planar_region
    assert build_regions_python(0, "base", weird, s) == []
    with pytest.raises(ValueError, match="cone"):  # as obstacle_polytope
        cregions.build_regions_compiled(5, "hand", weird, s)
    with pytest.raises(ValueError, match="cone"):
        build_regions_python(5, "hand", weird, s)


def test_own_member_is_the_region_test_at_the_witness(witnesses):
    """``cregions.own_member``: a built region contains its own witness exactly when
    ``regions.region_test`` at dq = 0 says so (certified linearised regions always do,
    planar ones when the witness is inside the polygon, seed ones usually)."""
    rows = [(k, p, s, position) for k, p, s, position, mode in witnesses if mode == "certified"]
    for mode in ("certified", "seed"):
        out, _ = cregions.build_arrays(rows, mode=mode)
        got = cregions.own_member(out)
        ok = np.flatnonzero(out.ok)
        want = np.zeros(len(rows), dtype=bool)
        want[ok] = regions.region_test(np.zeros((len(ok), 7)), out.tau[ok], out.A[ok],
                                       out.b[ok], out.c[ok], out.t_lo[ok], out.t_hi[ok])
        np.testing.assert_array_equal(got, want)
        assert 0 < got.sum() < len(rows)
        linear = out.ok & ~out.planar
        if mode == "certified":
            assert got[linear].all()  # the witness is depth / 2 inside its own rows
        assert (got & out.planar).any() and (~got & out.planar & out.ok).any()



def _prove_reference(checker, Q, t=0.0):
    """prove_collisions' build and proof as they were written before prove_rows: the
    gathered rows to build_rows, own_member, the first containing candidate of each
    configuration, and the kept rows."""
    from highfive.collision.cached import DEPTH_SHARE
    from highfive.collision.classical import run_starts

    qi, bi, ki, where, _ = checker.collision_candidates(Q, t)
    rows = checker._obstacle_rows()
    out = cregions.build_rows(bi, rows.kind[ki], rows.size[ki], rows.rpy[ki], where, Q[qi],
                              mode=checker.mode, depth_share=DEPTH_SHARE)
    inside = cregions.own_member(out)
    hit = np.flatnonzero(inside)
    first = np.zeros(len(qi), dtype=bool)
    proved = np.zeros(len(Q), dtype=bool)
    if len(hit):
        first[hit[run_starts(qi[hit])]] = True
        proved[qi[first]] = True
    return (qi, bi, ki, where, rows), out, first | (out.ok & out.planar), proved


@pytest.mark.parametrize("name", ["rooms", "arch", "missions"])
def test_prove_rows_is_build_rows_then_own_member(request, name):
    """cregions.prove_rows (CachedChecker.prove_collisions' build and proofs in one call)
    gives the outputs, kept rows and proved configurations of build_rows of the gathered
    rows, own_member and the first containing candidate per configuration, bit for bit:
    on configurations near and in the scene's obstacles (at several times on missions,
    whose obstacle moves), planar and linearised regions, proved and unproved ones."""
    from highfive.collision.cached import DEPTH_SHARE, CachedChecker

    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = CachedChecker(scenario, free_space=True)
    rng = np.random.default_rng(3)
    Q = checker.space.sample(rng, 4000)
    Q = Q[~checker.exact.are_configs_free(Q)][:600]
    kept = proved_total = 0
    for t in ([0.0, 4.0, 11.5] if name == "missions" else [0.0]):
        for sl in [slice(0, 1), slice(1, 4), slice(4, 60), slice(60, 600)]:
            X = np.ascontiguousarray(Q[sl])
            (qi, bi, ki, where, rows), want, want_keep, want_proved = _prove_reference(
                checker, X, t)
            got, keep, proved = cregions.prove_rows(qi, bi, ki, rows.kind, rows.size,
                                                    rows.rpy, where, X, mode=checker.mode,
                                                    depth_share=DEPTH_SHARE)
            for field in cregions.Outputs.__slots__:
                a, b = getattr(got, field), getattr(want, field)
                ok = want.ok
                if field in ("ok", "s"):
                    np.testing.assert_array_equal(a, b, err_msg=field)
                else:  # written only where a region was built, as build_regions writes
                    assert np.array_equal(a[ok].view(np.uint8), b[ok].view(np.uint8)), field
            np.testing.assert_array_equal(keep, want_keep)
            np.testing.assert_array_equal(proved, want_proved)
            kept += int(keep.sum())
            proved_total += int(proved.sum())
    assert kept > 20 and 0 < proved_total < len(Q) * (3 if name == "missions" else 1)


def test_prove_rows_refuses_bad_rows(rooms_scenario):
    """prove_rows refuses candidates out of order or range, obstacle rows without a shape
    and non-finite inputs, as build_regions refuses its rows."""
    from highfive.collision.cached import CachedChecker

    checker = CachedChecker(rooms_scenario, free_space=True)
    rows = checker._obstacle_rows()
    Q = np.zeros((2, 7))
    where = np.zeros((2, 3))
    ki = np.array([int(np.flatnonzero(rows.kind >= 0)[0])] * 2)

    bodies = np.zeros(2, np.int64)

    def call(qi, ki=ki, kind=rows.kind, Q=Q, where=where):
        return cregions.prove_rows(np.asarray(qi, np.int64), bodies, np.asarray(ki, np.int64),
                                   kind, rows.size, rows.rpy, where, Q)

    call([0, 1])
    with pytest.raises(IndexError, match="out of order"):
        call([1, 0])
    with pytest.raises(IndexError, match="out of range"):
        call([0, 2])
    with pytest.raises(IndexError, match="ki"):
        call([0, 1], ki=[0, len(rows.kind)])
    bad_kind = rows.kind.copy()
    bad_kind[ki[0]] = -1
    with pytest.raises(ValueError, match="not a shape"):
        call([0, 1], kind=bad_kind)
    with pytest.raises(ValueError, match="finite"):
        call([0, 1], Q=np.full((2, 7), np.nan))
    with pytest.raises(ValueError, match="finite"):
        call([0, 1], where=np.full((2, 3), np.inf))
