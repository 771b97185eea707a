"""Tests of the cache's persistence: what a saved file is valid for, and refusing the rest.

A saved cache is stamped with its key (robot model, scene and code hashes, region mode,
certificate settings, edge step, margins), the format version and the layout of its
arrays; loading compares them field by field and checks every array, and refuses a
mismatch with one line naming it, leaving the cache unchanged. A file saved and loaded
under the same key gives the same verdicts, which agree with the exact checker.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from highfive.collision import cache as cache_module
from highfive.collision import regions as regions_module
from highfive.collision.cache import FORMAT_VERSION, CSpaceCache, cache_key
from highfive.collision.cached import CachedChecker
from highfive.collision.classical import ClassicalChecker
from highfive.collision.regions import MAX_ROWS, build_regions
from highfive.scene import generate, resolve, scenario_from_dict
from highfive.scene.geometry import export

SETTINGS = ("mode", "certificate_source", "edge_step", "influence", "bound_influence",
            "padding")


# --- helpers -------------------------------------------------------------------------


def rewrite(src, dst, *, meta=None, arrays=None) -> None:
    """Copy a saved cache, letting ``meta(dict)`` and ``arrays(dict)`` change it in place."""
    with np.load(src) as data:
        content = {k: data[k] for k in data.files}
    m = json.loads(str(content.pop("meta")))
    if meta is not None:
        meta(m)
    if arrays is not None:
        arrays(content)
    np.savez(dst, meta=np.array(json.dumps(m)), **content)


def refused(load, path, match: str) -> str:
    """Call ``load(path)``, expect a one-line ValueError about ``path`` matching ``match``."""
    with pytest.raises(ValueError, match=match) as info:
        load(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{path}: "), msg
    return msg


def settings(cc: CachedChecker) -> dict:
    return {"mode": cc.mode, "certificate_source": cc.certificate_source,
            "edge_step": cc.space.edge_step, "influence": cc.influence,
            "bound_influence": cc.bound.influence, "padding": cc.padding}


@pytest.fixture(scope="module")
def exact(arch_scenario):
    return ClassicalChecker(arch_scenario)


@pytest.fixture(scope="module")
def saved(arch_scenario, exact, tmp_path_factory):
    """A certified two-sided cache learned on arch, and the file it was saved to."""
    rng = np.random.default_rng(15)
    a = CachedChecker(arch_scenario, free_space=True, exact=exact)
    A = a.space.sample(rng, 200)
    a.are_edges_free(A, a.space.clip(A + rng.normal(size=A.shape) * 0.3))
    a.are_configs_free(a.space.sample(rng, 2000))
    assert a.cache.num_regions > 50 and a.cache.num_certificates > 50
    path = tmp_path_factory.mktemp("persistence") / "cache.npz"
    a.save(path)
    return a, path


def fresh(arch_scenario, exact, **kwargs) -> CachedChecker:
    return CachedChecker(arch_scenario, free_space=True, exact=exact, **kwargs)


def wall_region(yaw: float):
    """A certified upper-arm region of a thin wall, at base yaw ``yaw``."""
    sc = scenario_from_dict({"name": "wall", "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
                             "obstacles": [{"name": "wall", "shape": "box",
                                            "size": [3.0, 0.04, 1.2],
                                            "position": [0.0, -0.3, 1.5]}]})
    q = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    (region,) = build_regions(2, "upper_arm", resolve(sc)[0], q)
    region.s = region.s.copy()
    region.s[2] = yaw
    return region


def assert_empty(cc: CachedChecker) -> None:
    assert cc.cache.num_regions == 0 and cc.cache.num_certificates == 0


# --- the reproduction: a seed cache into a certified checker -----------------------------


def test_a_seed_cache_is_refused_by_a_certified_checker(tmp_path, rooms_scenario):
    rng = np.random.default_rng(0)
    seed = CachedChecker(rooms_scenario, mode="seed")
    seed.are_configs_free(seed.space.sample(rng, 400))
    assert seed.cache.num_regions > 20
    # the seed regions are not sound: they claim collisions at free configurations
    X = seed.space.sample(rng, 20000)
    claimed = X[seed.cache.contains(X)]
    wrong = claimed[seed.exact.are_configs_free(claimed)]
    assert len(wrong) >= 3
    path = tmp_path / "cache.npz"
    seed.save(path)
    certified = CachedChecker(rooms_scenario, mode="certified", exact=seed.exact)
    refused(certified.load, path, r"saved with mode='seed', this checker has mode='certified'$")
    assert_empty(certified)
    assert certified.are_configs_free(wrong).all()


# --- key fields ----------------------------------------------------------------------


def test_the_key_holds_every_field_individually(saved):
    a, path = saved
    assert set(a.key) == {"urdf", "scene", "code", *SETTINGS, "cert_margin",
                          "region_depth_share", "seed_trust_radius", "planar_margin"}
    assert a.key["mode"] == "certified" and a.key["cert_margin"] == cache_module.CERT_MARGIN
    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
    assert meta["format"] == FORMAT_VERSION
    assert meta["key"] == json.loads(json.dumps(a.key))


@pytest.mark.parametrize("field, value", [
    ("mode", "seed"), ("certificate_source", "clearance"), ("influence", 0.3),
    ("bound_influence", 0.5), ("padding", 0.1),
])
def test_a_checker_with_another_setting_refuses_the_file(saved, arch_scenario, exact, field,
                                                        value):
    a, path = saved
    b = fresh(arch_scenario, exact, **{field: value})
    assert {k for k in a.key if a.key[k] != b.key[k]} == {field}
    refused(b.load, path, rf"saved with {field}={a.key[field]!r}, this checker has "
                          rf"{field}={value!r}$")
    assert_empty(b)


def test_a_checker_with_another_edge_step_refuses_the_file(saved, arch_scenario):
    a, path = saved
    b = CachedChecker(arch_scenario, free_space=True,
                      exact=ClassicalChecker(arch_scenario, edge_step=0.1))
    assert {k for k in a.key if a.key[k] != b.key[k]} == {"edge_step"}
    refused(b.load, path, r"saved with edge_step=0.05, this checker has edge_step=0.1$")
    assert_empty(b)


def test_another_scene_is_refused(saved):
    a, path = saved
    other = cache_key(export(generate("arch", 1)), **settings(a))
    assert {k for k in a.key if a.key[k] != other[k]} == {"scene"}
    cache = CSpaceCache(a.space.lower, a.space.upper, robot_pairs=a.robot_pairs)
    refused(lambda p: cache.load(p, other), path, r"saved with scene=.*\(another scene\)$")


def test_the_margins_and_the_model_are_in_the_key(saved, tmp_path, monkeypatch):
    a, _ = saved
    scene = export(a.scenario)
    assert cache_key(scene, **settings(a)) == a.key
    monkeypatch.setattr(cache_module, "CERT_MARGIN", 2e-6)
    monkeypatch.setattr(regions_module, "SEED_TRUST_RADIUS", 0.4)
    monkeypatch.setattr(regions_module, "PLANAR_MARGIN", 1e-6)
    urdf = tmp_path / "other.urdf"
    urdf.write_bytes(cache_module.URDF_PATH.read_bytes() + b"\n")
    monkeypatch.setattr(cache_module, "URDF_PATH", urdf)
    changed = cache_key(scene, **settings(a))
    assert {k for k in a.key if a.key[k] != changed[k]} == \
        {"cert_margin", "seed_trust_radius", "planar_margin", "urdf"}
    assert changed["cert_margin"] == 2e-6 and changed["seed_trust_radius"] == 0.4


@pytest.mark.parametrize("field", ["urdf", "scene", "code", *SETTINGS, "cert_margin",
                                   "region_depth_share", "seed_trust_radius", "planar_margin"])
def test_every_key_field_is_compared(saved, arch_scenario, exact, tmp_path, field):
    a, path = saved
    value = a.key[field]
    other = value + "x" if isinstance(value, str) else value * 2

    def change(m):
        m["key"][field] = other

    bad = tmp_path / "bad.npz"
    rewrite(path, bad, meta=change)
    b = fresh(arch_scenario, exact)
    refused(b.load, bad, rf"saved with {field}={other!r}, this checker has {field}=")
    assert_empty(b)


def test_a_missing_or_unknown_key_field_is_refused(saved, arch_scenario, exact, tmp_path):
    a, path = saved
    b = fresh(arch_scenario, exact)
    rewrite(path, tmp_path / "missing.npz", meta=lambda m: m["key"].pop("padding"))
    refused(b.load, tmp_path / "missing.npz", r"saved without 'padding', this checker has "
                                              r"padding=0.12$")
    rewrite(path, tmp_path / "extra.npz", meta=lambda m: m["key"].update(stride=3))
    refused(b.load, tmp_path / "extra.npz", r"saved with stride=3, a field unknown to this "
                                            r"checker$")
    assert_empty(b)


def test_another_layout_is_refused(arch_checker, tmp_path):
    space = arch_checker.space
    a = CSpaceCache(space.lower, space.upper, robot_pairs=[(0, 2)])
    a.add_certificate(np.zeros(7), np.full(6, 0.1), d_self=np.array([0.1]))
    a.save(tmp_path / "c.npz", {"k": 1})
    b = CSpaceCache(space.lower, space.upper, robot_pairs=[(0, 3)])  # same shapes
    refused(lambda p: b.load(p, {"k": 1}), tmp_path / "c.npz",
            r"saved with robot_pairs=\[\[0, 2\]\], this cache has robot_pairs=\[\[0, 3\]\]$")

    def position(name, t):
        return np.zeros((np.size(t), 3)) if np.ndim(t) else np.zeros(3)

    m = CSpaceCache(space.lower, space.upper, moving=["cart"], position=position)
    m.save(tmp_path / "m.npz", {"k": 1})
    n = CSpaceCache(space.lower, space.upper, moving=["trolley"], position=position)
    refused(lambda p: n.load(p, {"k": 1}), tmp_path / "m.npz",
            r"saved with moving=\['cart'\], this cache has moving=\['trolley'\]$")
    assert b.num_certificates == 0


# --- format and arrays ---------------------------------------------------------------


def test_a_file_of_the_old_format_is_refused(saved, arch_scenario, exact, tmp_path):
    a, path = saved

    def old(m):  # what the code before format versions wrote
        m.clear()
        m.update({"key": "0123456789abcdef", "obstacles": a.cache.obstacles,
                  "moving": a.cache.moving, "cell": a.cache.cell,
                  "yaw_bins": a.cache.yaw_bins})

    rewrite(path, tmp_path / "old.npz", meta=old)
    b = fresh(arch_scenario, exact)
    refused(b.load, tmp_path / "old.npz", r"no format version")
    rewrite(path, tmp_path / "new.npz", meta=lambda m: m.update(format=FORMAT_VERSION + 1))
    refused(b.load, tmp_path / "new.npz", rf"cache format {FORMAT_VERSION + 1}, this highfive "
                                          rf"reads format {FORMAT_VERSION}")
    assert_empty(b)


def _astype(name, dtype):
    return lambda arr: arr.update({name: arr[name].astype(dtype)})


@pytest.mark.parametrize("tamper, match", [
    (_astype("region_body", np.float64),
     r"array 'region_body' has dtype float64, expected int16$"),
    (_astype("cert_d", np.float32), r"array 'cert_d' has dtype float32, expected float64$"),
    (lambda arr: arr.update(region_A=arr["region_A"][:, :MAX_ROWS - 1]),
     rf"array 'region_A' has shape \(\d+, {MAX_ROWS - 1}, 7\), expected \(n, {MAX_ROWS}, 7\)$"),
    (lambda arr: arr.update(cert_d_moving=arr["cert_d_moving"][:, :, :5]),
     r"array 'cert_d_moving' has shape \(\d+, 1, 5\), expected \(n, 1, 6\)$"),
    (lambda arr: arr.update(cert_d_self=arr["cert_d_self"][:, :-1]),
     r"array 'cert_d_self' has shape \(\d+, \d+\), expected \(n, \d+\)$"),
    (lambda arr: arr.update(region_t_lo=arr["region_t_lo"][:, None]),
     r"array 'region_t_lo' has shape \(\d+, 1\), expected \(n,\)$"),
    (lambda arr: arr.update(cert_t0=arr["cert_t0"][:-1]),
     r"array 'cert_t0' has \d+ rows, 'cert_s' has \d+$"),
    (lambda arr: arr.pop("cert_d_self"), r"array 'cert_d_self' missing$"),
    (lambda arr: arr.pop("region_s"), r"array 'region_s' missing$"),
    (lambda arr: arr.update(region_extra=np.zeros(3)), r"unexpected array 'region_extra'$"),
    (lambda arr: arr.update(region_obstacle=arr["region_obstacle"] + 100),
     r"array 'region_obstacle' has ids outside \[0, \d+\)$"),
    (lambda arr: arr["cert_d"].__setitem__((0, 2), np.nan),
     r"array 'cert_d' has NaN values$"),
    (lambda arr: arr["region_A"].__setitem__((1, 0, 3), np.nan),
     r"array 'region_A' has NaN values$"),
    (lambda arr: arr["cert_d_self"].__setitem__((3, 0), 0.0),
     r"array 'cert_d_self' has clearances that are not positive$"),
    (lambda arr: arr["cert_r_xy"].__setitem__(2, -1e-3),
     r"array 'cert_r_xy' has clearances that are not positive$"),
], ids=["dtype-body", "dtype-d", "shape-A", "shape-d_moving", "shape-d_self", "shape-t_lo",
        "rows-t0", "missing-d_self", "missing-s", "unexpected", "obstacle-ids", "nan-d",
        "nan-A", "zero-d_self", "negative-r_xy"])
def test_a_tampered_array_is_refused(saved, arch_scenario, exact, tmp_path, tamper, match):
    _, path = saved
    bad = tmp_path / "bad.npz"
    rewrite(path, bad, arrays=tamper)
    b = fresh(arch_scenario, exact)
    refused(b.load, bad, match)
    assert_empty(b)


def test_a_file_that_is_not_a_cache_gives_one_line(saved, arch_scenario, exact, tmp_path):
    _, path = saved
    b = fresh(arch_scenario, exact)
    text = tmp_path / "notes.npz"
    text.write_text("not a cache\n")
    refused(b.load, text, r"not a cache file \(not an .npz archive\)$")
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as f:
        np.save(f, np.zeros(3))
    refused(b.load, npy, r"not a cache file \(not an .npz archive\)$")
    data = path.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    refused(b.load, truncated, r"corrupt cache file \(")
    flipped = bytearray(data)
    for i in range(len(data) // 3, len(data) // 3 + 64):
        flipped[i] ^= 0xFF
    damaged = tmp_path / "damaged.npz"
    damaged.write_bytes(bytes(flipped))
    refused(b.load, damaged, r"corrupt cache file \(")
    bare = tmp_path / "bare.npz"
    np.savez(bare, region_s=np.zeros((0, 7)))
    refused(b.load, bare, r"not a cache file \(no metadata\)$")
    garbled = tmp_path / "garbled.npz"
    np.savez(garbled, meta=np.array("{not json"))
    refused(b.load, garbled, r"corrupt cache file \(metadata is not a JSON string\)$")
    assert_empty(b)
    with pytest.raises(FileNotFoundError):
        b.load(tmp_path / "absent.npz")


def test_a_refused_file_leaves_a_loaded_cache_as_it_was(saved, arch_scenario, exact, tmp_path):
    a, path = saved
    b = fresh(arch_scenario, exact)
    b.load(path)
    before = (b.cache.num_regions, b.cache.num_certificates, b.cache.obstacles[:])
    rewrite(path, tmp_path / "bad.npz",
            meta=lambda m: m.update(obstacles=["x"]),
            arrays=lambda arr: arr.pop("cert_hits"))
    refused(b.load, tmp_path / "bad.npz", r"array 'cert_hits' missing$")
    assert (b.cache.num_regions, b.cache.num_certificates, b.cache.obstacles) == before


# --- round trip ----------------------------------------------------------------------


def test_save_and_load_give_the_same_verdicts(saved, arch_scenario, exact):
    a, path = saved
    b = fresh(arch_scenario, exact)
    b.load(path)
    assert (b.cache.num_regions, b.cache.num_certificates) == \
        (a.cache.num_regions, a.cache.num_certificates)
    rng = np.random.default_rng(16)
    S = a.cache.regions["s"]
    C = a.cache.certs["s"]
    X = np.concatenate([np.repeat(S, 4, axis=0) + rng.normal(size=(4 * len(S), 7)) * 0.05,
                        np.repeat(C, 4, axis=0) + rng.normal(size=(4 * len(C), 7)) * 0.01,
                        a.space.sample(rng, 3000)])
    X = a.space.clip(X)
    hit, free = b.cache.contains(X), b.cache.certified_free(X)
    assert hit.sum() > 300 and free.sum() > 100
    assert np.array_equal(a.cache.contains(X), hit)
    assert np.array_equal(a.cache.certified_free(X), free)
    truth = exact.are_configs_free(X)
    assert not truth[hit].any() and truth[free].all()
    b.learn = False
    assert np.array_equal(b.are_configs_free(X), truth)


def test_saving_replaces_the_file_whole(saved, tmp_path):
    a, _ = saved
    path = tmp_path / "c.npz"
    path.write_bytes(b"an older, longer file " * 10000)
    a.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["c.npz"]
    b = CSpaceCache(a.space.lower, a.space.upper, robot_pairs=a.robot_pairs)
    b.load(path, a.key)
    assert b.num_regions == a.cache.num_regions


def test_eviction_age_survives_a_reload(tmp_path, arch_checker):
    space = arch_checker.space

    def region(i):
        return wall_region(-3.0 + 0.25 * i)

    a = CSpaceCache(space.lower, space.upper, max_regions=10)
    for i in range(10):
        a.add_region(region(i))
    a.save(tmp_path / "c.npz", {"k": 1})
    b = CSpaceCache(space.lower, space.upper, max_regions=10)
    b.load(tmp_path / "c.npz", {"k": 1})
    b.add_region(region(10))  # the newest, zero hits like all others: the oldest two go
    kept = set(np.round((b.regions["s"][:, 2] + 3.0) / 0.25).astype(int).tolist())
    assert 10 in kept and 0 not in kept and 1 not in kept
