"""Drake's signed-distance query fails near contact; the exact checker must not.

Drake 1.51.1, ``geometry/proximity/distance_to_shape_touching.cc``, ``BoxBoxGradient()``
starts with ``DRAKE_DEMAND((X_WA * p_ACa - X_WB * p_BCb).norm() < kEps)``, kEps = 1e-14.
``CalcDistanceFallback()`` (distance_to_shape_callback.cc) calls it for two boxes whenever
FCL's signed distance d has |d| < 1e-14, and the demand is that FCL's witness points,
taken into the boxes' frames and back, are closer than the same 1e-14. They are |d| apart
up to rounding of a few 1e-16 m (world coordinates of about 1 m), so when |d| is within
that rounding of 1e-14 the demand fails. pydrake turns a failed demand into ``SystemExit``:
the process exits with status 1, Drake's message and no traceback. The hand is the robot's
only box, so the pairs are the hand against box obstacles; ``CheckConfigsCollisionFree``,
``ClassifyBodyCollisions`` and ``CalcRobotClearance`` all reach the demand through
``ComputeSignedDistancePairwiseClosestPoints``.

Bisecting free-to-colliding pairs of random configurations 45 times produces such
distances: the configurations below came from 6000 pairs each of missions (two seeds),
rooms and arch (scene time 0). The same runs hit a second failure: FCL's EPA throwing
``RuntimeError`` for the upper arm (a cylinder) nearly touching the hand. Drake runs in
subprocesses here so that a failure cannot end pytest.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from highfive.robot.model import BODY_NAMES

ROOT = Path(__file__).resolve().parents[1]

# The hand's face 9.95e-15 m from a corner of the arch strip wall0/arch27 (missions, t = 0).
MISSIONS_HAND_STRIP = [-0.34920738714158267, 0.8963962356471638, 0.29387319024688796,
                       0.4766386398417383, 1.6696052104350463, 0.45951786119132565,
                       1.0934809692254914]

# Configurations on which BoxBoxGradient() fails (each scenario at t = 0).
BOX_BOX = {
    "missions": [
        MISSIONS_HAND_STRIP,
        [0.3320668155468266, -0.30016408515187587, 2.1494644904355114, -0.4270979358281264,
         -0.9274652782342024, 1.488880517247943, 0.9408974672927721],
        [-1.7297769968837864, 1.8156081579226946, -0.09023576376621745, -1.971989181280263,
         0.1973418082223502, -0.7216620124092823, 0.7194126431366077],
        [-0.42444204377276684, 1.0432220189673453, -0.09202775895643056, -0.45036914466466454,
         0.659537415697935, 0.03427310862345408, 2.0165483459087867],
        [1.0069046616569457, -2.1175177718323135, 1.4213046866920371, -1.3141831046624395,
         -0.3265855050645673, 0.4907158631053664, 1.653748934595992],
        [-0.7161971123364008, -1.3034934163402618, -0.735827480825168, -1.0334216131321443,
         0.7010108988569106, -0.8167839756291413, -0.05597288437744474],
        [-0.8128771951832929, -1.1809073365780167, 1.4539172479397744, 1.0417066385622429,
         0.4971428150988775, 0.75603039334858, -0.39878464322254814],
    ],
    "rooms": [
        [0.38886995588514206, 0.9157130613392088, -0.7126162483069473, -0.7947010570975155,
         1.7438763012230996, -1.5778393501034156, 0.6423457717546892],
        [-0.5451498093032634, 1.6409042317167482, -1.4564175137660327, 0.505696366071977,
         -1.6671247663594528, 1.0244919966249384, -0.43782801771278335],
        [-0.4282475740833913, -1.3119098776334055, 0.35001859766513777, -1.6995139826893142,
         -0.833656234380822, 0.8562481678316751, 1.2915613093676828],
    ],
    "arch": [
        [1.1908998406380462, 1.9533533773382867, -2.4384700674973008, 1.4486258078030012,
         0.3113185977921278, 1.8579744166440322, 2.3737351490721377],
        [-0.5787545303468563, -0.8793637984334786, 1.5874932286173469, 0.6011695089425402,
         0.9871069688592433, -1.6106287873852603, -0.8817671870522598],
        [-0.4745352004350356, 1.5218728323557589, 1.4458485166450263, 1.5451472742540675,
         1.5041860843961663, -1.1421804116603766, -0.4225898668880407],
        [-0.5048838145868546, -0.9628546817767206, 1.1693681712260404, 0.4107975441246249,
         -0.5607195443957222, 1.6035903315734972, 1.9736756400063116],
    ],
}

# Configurations on which FCL's EPA throws for the upper arm against the hand.
UPPER_ARM_HAND = {
    "missions": [-2.5436761439075277, -2.3791619802125648, -0.9529368077391585,
                 -1.6617984938820198, 2.2734010899512884, 1.5825344822145697,
                 1.1765853222767428],
    "rooms": [1.8350820617719497, -0.4708413137619537, 1.886888232345523, -1.1019697888576179,
              2.401563837256858, 1.3140212644971032, 1.3596648670960234],
    "arch": [-0.8707162925613736, -0.7503075788724177, 0.6145581501114808, 0.928842958313232,
             2.1885640546013647, 1.7508948364009165, -1.3135260238375008],
}

DEMAND = ("distance_to_shape_touching.cc:122 in BoxBoxGradient(): condition "
          "'(X_WA * p_ACa - X_WB * p_BCb).norm() < kEps' failed")
EPA = "validateNearestFeatureOfPolytopeBeingEdge"

# Below this exact gap (metres) no verdict is meaningful: FCL works on the boxes' rotations
# converted to quaternions, which move them by about 1e-16 m.
ROUNDING = 1e-15


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


# --- Drake's behaviour -----------------------------------------------------------------


def test_drake_signed_distance_fails_for_two_boxes_1e14_apart():
    # the hand and the strip wall0/arch27 of MISSIONS_HAND_STRIP, poses bit for bit
    proc = _run("""
        import numpy as np
        from pydrake.geometry import Box, GeometryInstance, ProximityProperties, SceneGraph
        from pydrake.math import RigidTransform

        def pose(rows):
            return RigidTransform(np.array([[float.fromhex(v) for v in r] for r in rows]))

        X_WH = pose([
            ["-0x1.06d33220d5effp-1", "0x1.baa2d12678ed3p-2", "0x1.7b95f62992295p-1",
             "0x1.4f219fc02d5d9p-4"],
            ["0x1.b6456cfbb464cp-1", "0x1.91c75f9390fe4p-3", "0x1.e9c9e2d6cab61p-2",
             "0x1.afd5f3ae46876p-1"],
            ["0x1.f6411b5dcd730p-5", "0x1.c2a2edf4fd284p-1", "-0x1.e204ae895d9dep-2",
             "0x1.23d5d5ddcbd77p+0"]])
        X_WS = pose([
            ["0x1.1a62633145c07p-54", "-0x1.0000000000000p+0", "0x0.0p+0", "0x0.0p+0"],
            ["0x1.0000000000000p+0", "0x1.1a62633145c07p-54", "0x0.0p+0",
             "0x1.b4ecff7c7a9cep-1"],
            ["0x0.0p+0", "0x0.0p+0", "0x1.0000000000000p+0", "0x1.90ea90dfc84f8p+0"]])
        scene_graph = SceneGraph()
        source = scene_graph.RegisterSource("touching")
        ids = []
        for name, X, box in (("hand", X_WH, Box(0.01, 0.05, 0.1)),
                             ("strip", X_WS, Box(0.015258697614316863, 0.15,
                                                 0.8678416163742251))):
            gid = scene_graph.RegisterAnchoredGeometry(source, GeometryInstance(X, box, name))
            scene_graph.AssignRole(source, gid, ProximityProperties())
            ids.append(gid)
        query = scene_graph.get_query_output_port().Eval(scene_graph.CreateDefaultContext())
        print("querying", flush=True)
        query.ComputeSignedDistancePairClosestPoints(ids[0], ids[1])
        print("survived", flush=True)
    """)
    assert "querying" in proc.stdout and "survived" not in proc.stdout
    assert proc.returncode == 1, proc.stderr  # SystemExit: pydrake's form of the abort
    assert DEMAND in proc.stderr
    assert "Traceback" not in proc.stderr


def test_drake_checker_fails_on_the_missions_configurations():
    proc = _run(f"""
        import numpy as np
        from highfive.collision.classical import ClassicalChecker
        from highfive.scene import generate

        checker = ClassicalChecker(generate("missions", 0))
        raw = checker.checker  # Drake's SceneGraphCollisionChecker
        full = checker.model.full_positions(np.array({UPPER_ARM_HAND["missions"]!r}))
        try:
            raw.CheckConfigsCollisionFree(list(full))
        except RuntimeError as err:
            print("RuntimeError", str(err).replace(chr(10), " "), flush=True)
        full = checker.model.full_positions(np.array({MISSIONS_HAND_STRIP!r}))
        print("checking", flush=True)
        try:
            raw.CheckConfigsCollisionFree(list(full))
        except Exception:
            print("caught by except Exception", flush=True)
        print("survived", flush=True)
    """)
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("RuntimeError") and EPA in lines[0]
    assert "Cylinder<double>(0.025000000000000001388, 0.5)" in lines[0]  # the upper arm
    assert "Box<double>(0.010000000000000000208" in lines[0]  # the hand
    assert lines[1:] == ["checking"], proc.stdout
    assert proc.returncode == 1 and DEMAND in proc.stderr


# --- the exact checker -----------------------------------------------------------------

CHECKER_SCRIPT = """
import json
import numpy as np
from highfive.collision.classical import ClassicalChecker
from highfive.robot.model import BODY_NAMES
from highfive.scene import generate

BOX_BOX = {box_box!r}
UPPER_ARM_HAND = {upper_arm_hand!r}
out = {{"configs": {{}}, "brackets": []}}
for name in ("missions", "rooms", "arch"):
    scenario = generate(name, 0)
    checker = ClassicalChecker(scenario)
    rng = np.random.default_rng(0)
    Q = np.array(BOX_BOX[name] + [UPPER_ARM_HAND[name]])
    batch = checker.space.sample(rng, 400)
    slots = rng.choice(len(batch), len(Q), replace=False)
    batch[slots] = Q
    rows = []
    for q, in_batch in zip(Q, checker.are_configs_free(batch)[slots]):
        env, self_ = checker.clearance(q[None])
        rows.append({{
            "q": q.tolist(),
            "free": bool(checker.are_configs_free(q[None])[0]),
            "in_batch": bool(in_batch),
            "clear": bool(checker.are_configs_clear(q[None], padding=0.01)[0]),
            "bodies": checker.colliding_bodies(q).tolist(),
            "hand_env": float(env[0, BODY_NAMES.index("hand")]),
            "witnesses": [[w.body, w.obstacle] for w in checker.witnesses(q)],
        }})
    out["configs"][name] = rows
    out.setdefault("fallbacks", {{}})[name] = checker.stats["classical_fallbacks"]
    if name == "missions":
        # near-touching configurations: 45 bisections of free -> colliding pairs
        boxes = {{p.name for p in checker.model.primitives if p.shape == "box"}}
        Q = checker.space.sample(np.random.default_rng(3), 5 * {pairs})
        free = checker.are_configs_free(Q)
        A, B = Q[free][:{pairs}], Q[~free][:{pairs}]
        lo, hi = np.zeros(len(A)), np.ones(len(A))
        for _ in range(45):
            mid = (lo + hi) / 2
            ok = checker.are_configs_free(A + mid[:, None] * (B - A))
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        for a, b, s, t in zip(A, B, lo, hi):
            q_hi = a + t * (b - a)
            w = checker.witnesses(q_hi)
            if w and all(x.body == "hand" and x.obstacle in boxes for x in w):
                q_lo = a + s * (b - a)
                out["brackets"].append({{
                    "lo": q_lo.tolist(), "hi": q_hi.tolist(),
                    "verdicts": checker.are_configs_free(np.array([q_lo, q_hi])).tolist()}})
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def checker_run():
    """Our checker on the failing configurations and on near-touching ones (subprocess)."""
    proc = _run(CHECKER_SCRIPT.format(box_box=BOX_BOX, upper_arm_hand=UPPER_ARM_HAND,
                                      pairs=800))
    assert proc.returncode == 0, f"the checker died:\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout.splitlines()[-1])


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def box_gap(M_A, size_A, M_B, size_B, *, exact: bool) -> float:
    """Largest separating-axis gap of two boxes given as 3x4 poses; > 0 iff they are apart.

    The boxes are the images of [-size/2, size/2]^3 under the poses as stored (rotations
    not quite orthonormal). With ``exact``, every product is a rational: the sign is exact.
    """
    num = Fraction if exact else float
    a = [[num(float(x)) for x in M_A[:, i]] for i in range(3)]
    b = [[num(float(x)) for x in M_B[:, i]] for i in range(3)]
    d = [num(float(y)) - num(float(x)) for x, y in zip(M_A[:, 3], M_B[:, 3], strict=True)]
    h_A = [num(float(s)) / 2 for s in size_A]
    h_B = [num(float(s)) / 2 for s in size_B]
    axes = [_cross(a[(i + 1) % 3], a[(i + 2) % 3]) for i in range(3)]
    axes += [_cross(b[(i + 1) % 3], b[(i + 2) % 3]) for i in range(3)]
    axes += [_cross(x, y) for x in a for y in b]
    best = -np.inf
    for L in axes:
        n2 = _dot(L, L)
        if n2 == 0:
            continue
        sep = (abs(_dot(L, d)) - sum(h * abs(_dot(L, x)) for h, x in zip(h_A, a, strict=True))
               - sum(h * abs(_dot(L, y)) for h, y in zip(h_B, b, strict=True)))
        best = max(best, float(sep) / float(n2) ** 0.5)
    return best


class Reference:
    """Collision verdicts that do not use Drake's distance code for any box-box pair.

    The hand against every box: an exact separating-axis test on the poses SceneGraph
    holds. The hand against every other shape: Drake's signed distance of the pair (never
    box-box). The rest of the robot: Drake's checker with the hand filtered out, so it
    has no box-box pair at all.
    """

    def __init__(self, scenario):
        from pydrake.geometry import Box, Role

        from highfive.collision.classical import ClassicalChecker

        self.checker = ClassicalChecker(scenario)
        model = self.checker.model
        plant = model.plant
        hand = plant.GetBodyByName("hand", model.robot_instance)
        self.rest = ClassicalChecker(scenario)
        self.rest.checker.SetCollisionFilteredWithAllBodies(hand)
        self.context = model.diagram.CreateDefaultContext()
        self.inspector = model.diagram.scene_graph().model_inspector()
        self.boxes, self.others = [], []
        for gid in self.inspector.GetAllGeometryIds(Role.kProximity):
            body = plant.GetBodyFromFrameId(self.inspector.GetFrameId(gid))
            if body.index() == hand.index():
                self.hand = gid
            elif not self.checker.checker.IsCollisionFilteredBetween(hand.index(), body.index()):
                is_box = isinstance(self.inspector.GetShape(gid), Box)
                (self.boxes if is_box else self.others).append(gid)

    def _query(self, q):
        model = self.checker.model
        plant = model.plant
        plant.SetPositions(plant.GetMyMutableContextFromRoot(self.context),
                           model.full_positions(q)[0])
        scene_graph = model.diagram.scene_graph()
        return scene_graph.get_query_output_port().Eval(
            scene_graph.GetMyContextFromRoot(self.context))

    def hand_box_gap(self, q) -> float:
        """The smallest separating-axis gap of the hand to any box (exact sign near 0)."""
        query = self._query(q)
        M_H = query.GetPoseInWorld(self.hand).GetAsMatrix34()
        size_H = self.inspector.GetShape(self.hand).size()
        gaps = []
        for gid in self.boxes:
            M_B = query.GetPoseInWorld(gid).GetAsMatrix34()
            size_B = self.inspector.GetShape(gid).size()
            gap = box_gap(M_H, size_H, M_B, size_B, exact=False)
            gaps.append(gap if gap > 1e-9 else box_gap(M_H, size_H, M_B, size_B, exact=True))
        return min(gaps)

    def free(self, q) -> tuple[bool, float]:
        """(free, exact hand-box gap) at q, scene time 0."""
        q = np.asarray(q, dtype=float)
        query = self._query(q)
        others = min(query.ComputeSignedDistancePairClosestPoints(self.hand, g).distance
                     for g in self.others)
        gap = self.hand_box_gap(q)
        rest = bool(self.rest.are_configs_free(q[None])[0])
        return gap > 0 and others > 0 and rest, gap


@pytest.fixture(scope="module")
def references():
    from highfive.scene import generate

    return {name: Reference(generate(name, 0)) for name in BOX_BOX}


def test_checker_answers_where_drake_fails(checker_run, references):
    for name, rows in checker_run["configs"].items():
        assert checker_run["fallbacks"][name] > 0
        *box_rows, arm_row = rows
        for row in box_rows:
            free, gap = references[name].free(row["q"])
            assert 9e-15 < abs(gap) < 1.1e-14, (name, gap)  # the hand 1e-14 from a box
            assert row["free"] == row["in_batch"] == free, (name, gap)
            assert row["clear"] is False  # padded 0.01: conservative where Drake fails
            assert any(row["bodies"]) == (not row["free"])
            assert row["bodies"][BODY_NAMES.index("hand")] == (not row["free"])
            assert [body for body, _ in row["witnesses"]] == ([] if free else ["hand"])
            if free:
                assert row["hand_env"] == 0.0  # the failing pair: never more than 0
            else:
                assert row["hand_env"] <= 0.0
        # the upper arm is a cylinder: no exact reference, the answers are consistent
        assert arm_row["free"] == arm_row["in_batch"] == (not any(arm_row["bodies"]))
        assert arm_row["clear"] is False


def test_near_touching_verdicts_match_an_exact_reference(checker_run, references):
    reference = references["missions"]
    brackets = checker_run["brackets"]
    assert len(brackets) >= 100
    compared = 0
    for b in brackets:
        assert b["verdicts"] == [True, False]
        for q, verdict in ((b["lo"], True), (b["hi"], False)):
            free, gap = reference.free(q)
            assert abs(gap) < 1e-11  # near-touching indeed
            if abs(gap) > ROUNDING:
                assert free == verdict, gap
                compared += 1
    assert compared >= len(brackets)


# --- the fallback path gives Drake's answers ---------------------------------------------


class _Failing:
    """Drake's checker whose signed-distance queries all fail as BoxBoxGradient() does."""

    def __init__(self, real):
        self._real = real

    def __getattr__(self, name):
        return getattr(self._real, name)

    @staticmethod
    def _fail(*_args):
        raise SystemExit("Failure at " + DEMAND + ".")

    CheckConfigsCollisionFree = ClassifyBodyCollisions = CalcRobotClearance = _fail


@pytest.mark.parametrize("name", ["missions", "rooms"])
def test_fallback_verdicts_equal_drakes(name):
    from highfive.collision.classical import ClassicalChecker
    from highfive.scene import generate

    scenario = generate(name, 0)
    drake = ClassicalChecker(scenario)
    fallback = ClassicalChecker(scenario, scene_model=drake.model)
    fallback.checker = _Failing(fallback.checker)
    rng = np.random.default_rng(1)
    Q = drake.space.sample(rng, 2000)
    T = rng.uniform(0.0, 30.0, len(Q))
    want = drake.are_configs_free(Q, T)
    raw = drake.checker.CheckConfigsCollisionFree(list(drake.model.full_positions(Q, T)))
    assert np.array_equal(want, np.array(raw, dtype=bool))  # unchanged where Drake works
    assert 0.05 < 1 - want.mean() < 0.95
    assert np.array_equal(fallback.are_configs_free(Q, T), want)
    assert fallback.stats["classical_fallbacks"] == len(Q)
    assert not fallback.are_configs_clear(Q[:50], T[:50], padding=0.01).any()
    for q, t in zip(Q[:150], T[:150], strict=True):
        assert np.array_equal(fallback.colliding_bodies(q, t), drake.colliding_bodies(q, t))
    for got, ref in zip(fallback.clearance(Q[:40], T[:40], per_moving=True),
                        drake.clearance(Q[:40], T[:40], per_moving=True), strict=True):
        if ref is None:
            assert got is None
        else:
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
