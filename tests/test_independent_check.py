"""The independent plan checker (tests/independent_check.py) on hand-made plans in the scene.

The plans are built here from the scene alone (no jaxplan): a side grasp of the juice box from its
near side (the palm's approach axis along +x, the fingers across its 8 cm width), lifted with the
arm lift, carried by the base to the shelf and set down on the top rack's board. Straight hand
motions are made of base or lift motions only, so they are straight in joint space too; the two
arm configurations (hand level at a given height) are found by bisection on MuJoCo's forward
kinematics. Each bad plan changes one thing in the clean one and must be rejected for that reason.
"""

from __future__ import annotations

import itertools
import math
import re

import mujoco
import numpy as np
import pytest
from independent_check import CheckedScene, check_plan, load_scene

MODEL, Q0 = load_scene()
OBJECT = "juice_box"
PLAN_JOINTS = (
    "base_x",
    "base_y",
    "base_yaw",
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
ADR = np.array([MODEL.joint(n).qposadr[0] for n in PLAN_JOINTS])
RATE = 100.0  # Hz, the caller's sampling of the executed trajectory
GRASP_DEPTH = 0.07  # object centre ahead of the palm along the approach: mid-pads
LIFT = 0.08  # the lift after the grasp [m]
CARRY_CLEARANCE = 0.019  # the object's height above its place while it is slid in [m]
INSERT = 0.20  # the base's move into the rack [m]


def _state(q8: np.ndarray) -> mujoco.MjData:
    data = mujoco.MjData(MODEL)
    data.qpos[:] = Q0
    data.qpos[ADR] = q8
    data.qpos[MODEL.joint("torso_lift_joint").qposadr[0]] = 0.5 * q8[3]
    mujoco.mj_kinematics(MODEL, data)
    return data


def _palm(q8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    data = _state(q8)
    body = MODEL.body("hand_palm_link").id
    return data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy()


_START = _state(Q0[ADR])
OBJECT_CENTRE = _START.xpos[MODEL.body(OBJECT).id].copy()
PLACE = _START.site_xpos[MODEL.site("place_target").id].copy()


def _level_arm(height: float, lean: float | None = None, lift: float | None = None) -> np.ndarray:
    """Arm joints with the hand level (palm +z horizontal, fingers horizontal) and the palm at
    ``height`` in a base at the origin: bisection on the lean (arm_flex = -lean, wrist_flex =
    lean - pi/2) for a given lift, or on the lift for a given lean."""

    def arm(x: float) -> np.ndarray:
        a = lean if lean is not None else x
        h = lift if lift is not None else x
        return np.array([h, -a, 0.0, a - math.pi / 2, 0.0])

    lo, hi = (0.0, 2.0) if lean is None else (0.0, 0.69)
    for _ in range(60):
        mid = (lo + hi) / 2
        z = _palm(np.r_[0.0, 0.0, 0.0, arm(mid)])[0][2]
        # the palm falls with the lean and rises with the lift
        if (z > height) == (lean is None):
            lo = mid
        else:
            hi = mid
    return arm((lo + hi) / 2)


def _base_for(palm_xy: np.ndarray, yaw: float, arm: np.ndarray) -> np.ndarray:
    """The base pose that puts the palm at palm_xy with the arm at ``arm``."""
    p = _palm(np.r_[0.0, 0.0, yaw, arm])[0]
    return np.array([palm_xy[0] - p[0], palm_xy[1] - p[1], yaw])


def _timed(waypoints: list[tuple[np.ndarray, float]]) -> np.ndarray:
    """Samples at RATE of a trajectory through the waypoints, each reached after its duration
    with a smooth (zero end velocity) profile, straight in joint space."""
    out = [waypoints[0][0]]
    for (a, _), (b, duration) in itertools.pairwise(waypoints):
        n = round(duration * RATE)
        tau = np.arange(1, n + 1) / n
        s = 3 * tau**2 - 2 * tau**3
        out.extend(a + (b - a) * si for si in s)
    return np.array(out)


def build_plan(
    grasp_push: float = 0.0,
    insert: float = INSERT,
    via_under_table: bool = False,
    detour: tuple[float, float] | None = None,
    place_drop: float = 0.0,
) -> dict:
    """The clean plan (or one changed): samples, event times, named waypoints.

    grasp_push: how far past the clean grasp the hand moves forward [m]; insert: the base's move
    into the rack [m]; via_under_table: reach the pre-grasp from below the table top (up through
    its near edge); detour: a base excursion (dx, dy) [m] and back, with the object lifted;
    place_drop: how much lower than the place target the object is set down [m]."""
    start = Q0[ADR].copy()
    arm_grasp = _level_arm(OBJECT_CENTRE[2], lift=0.05)
    palm_grasp = OBJECT_CENTRE - np.array([GRASP_DEPTH, 0.0, 0.0])
    base_grasp = _base_for(palm_grasp[:2], 0.0, arm_grasp)
    base_grasp[0] += grasp_push
    grasp = np.r_[base_grasp, arm_grasp]
    lifted = grasp + np.r_[0, 0, 0, LIFT, 0, 0, 0, 0]
    arm_place = _level_arm(PLACE[2] + CARRY_CLEARANCE, lean=0.2)
    palm_place = PLACE - np.array([0.0, GRASP_DEPTH, 0.0])
    base_place = _base_for(palm_place[:2], math.pi / 2, arm_place)
    base_place[1] -= INSERT - insert
    inserted = np.r_[base_place, arm_place]
    lowered = inserted - np.r_[0, 0, 0, CARRY_CLEARANCE + place_drop, 0, 0, 0, 0]

    plan = [("start", start, 0.0)]
    if via_under_table:
        arm_low = _level_arm(0.33, lift=0.0)
        low = np.r_[_base_for(np.array([0.62, OBJECT_CENTRE[1]]), 0.0, arm_low), arm_low]
        # the hand lowered in front of the table, then under its top, then up to the pre-grasp
        plan.append(("low_front", low - np.r_[0.15, 0, 0, 0, 0, 0, 0, 0], 6.0))
        plan.append(("low", low, 3.0))
    plan += [
        ("pre_grasp", grasp - np.r_[0.10, 0, 0, 0, 0, 0, 0, 0], 8.0),
        ("grasp", grasp, 3.0),
        ("closed", grasp, 1.0),  # the gripper closes: t_grasp at the end
        ("lifted", lifted, 2.0),
    ]
    if detour is not None:
        plan += [
            ("detour", lifted + np.r_[detour[0], detour[1], 0, 0, 0, 0, 0, 0], 3.0),
            ("back", lifted, 3.0),
        ]
    plan += [
        ("backed", lifted - np.r_[0.30, 0, 0, 0, 0, 0, 0, 0], 4.0),
        ("pre_place", inserted - np.r_[0, insert, 0, 0, 0, 0, 0, 0], 10.0),
        ("inserted", inserted, 4.0),
        ("lowered", lowered, 1.0),
        ("released", lowered, 1.0),  # the gripper opens: t_release at the end
        ("away", lowered - np.r_[0, 0.20, 0, 0, 0, 0, 0, 0], 3.0),
    ]
    waypoints = [(w, duration) for _, w, duration in plan]
    at = dict(zip([n for n, _, _ in plan], np.cumsum([w[1] for w in waypoints]), strict=True))
    q = _timed(waypoints)
    return {
        "t": np.arange(len(q)) / RATE,
        "q": q,
        "t_grasp": float(at["closed"]),
        "t_release": float(at["released"]),
        "at": {k: float(v) for k, v in at.items()},
        "waypoints": {n: w for n, w, _ in plan},
    }


def sparse(plan: dict) -> dict:
    """The same plan given only at its waypoints (the checker interpolates)."""
    names = list(plan["at"])
    return {
        **plan,
        "t": np.array([plan["at"][n] for n in names]),
        "q": np.array([plan["waypoints"][n] for n in names]),
    }


def bump(plan: dict, segment: str, joint: str, height: float) -> dict:
    """Add height * sin(pi tau) to one joint over the segment that ends at waypoint ``segment``
    (tau: 0 .. 1 over it): the waypoints stay as they were."""
    names = list(plan["at"])
    t0, t1 = plan["at"][names[names.index(segment) - 1]], plan["at"][segment]
    tau = np.clip((plan["t"] - t0) / (t1 - t0), 0.0, 1.0)
    q = plan["q"].copy()
    q[:, PLAN_JOINTS.index(joint)] += height * np.sin(math.pi * tau)
    return {**plan, "q": q}


def run(plan: dict, **kwargs) -> list[str]:
    return check_plan(
        MODEL,
        Q0,
        OBJECT,
        PLACE,
        plan["t"],
        plan["q"],
        plan["t_grasp"],
        plan["t_release"],
        **kwargs,
    )


def span(message: str) -> tuple[float, float]:
    """The time span a grouped message reports."""
    found = re.search(r"t=(\d+\.\d+)(?:\.\.(\d+\.\d+))? s", message)
    assert found, message
    return float(found[1]), float(found[2] or found[1])


def amount_mm(message: str) -> float:
    found = re.search(r"by ([\d.]+) mm", message)
    assert found, message
    return float(found[1])


@pytest.fixture(scope="module")
def clean() -> dict:
    return build_plan()


def test_clean_plan_passes(clean):
    assert run(clean) == []


def test_sparse_clean_plan_passes(clean):
    """Given only its waypoints, the clean plan still passes: the checker interpolates."""
    assert run(sparse(clean)) == []


def test_rejects_palm_inside_object_at_grasp():
    box = MODEL.geom(OBJECT).size
    # the palm's face (its frame's origin) 2 cm inside the object's near face
    push = (OBJECT_CENTRE[0] - box[0] + 0.02) - (OBJECT_CENTRE[0] - GRASP_DEPTH)
    plan = build_plan(grasp_push=push)
    problems = run(plan)
    hits = [p for p in problems if p.startswith("grasp: robot geom 'palm' penetrates 'juice_box'")]
    assert len(hits) == 1, problems
    assert amount_mm(hits[0]) == pytest.approx(20.0, abs=0.5)
    assert span(hits[0]) == (plan["t_grasp"], plan["t_grasp"])
    pushes = [p for p in problems if p.startswith("pushes pick object: robot geom 'palm'")]
    assert pushes and span(pushes[0])[1] < plan["t_grasp"], problems


def test_rejects_pad_scraping_neighbour_while_carrying():
    # with the object lifted, the base moves the hand forward beside the mustard bottle: the
    # object passes 1.2 cm clear of it, the outer pad (2 cm wider than the object) does not
    plan = build_plan(detour=(0.15, -0.03))
    problems = run(plan)
    scrape = [
        p
        for p in problems
        if re.match(r"collision: robot geom 'hand_r_pad' penetrates 'mustard_bottle' \(carry\)", p)
    ]
    assert len(scrape) == 1, problems
    first, last = span(scrape[0])
    assert plan["at"]["lifted"] < first < last < plan["at"]["back"]
    assert not [p for p in problems if "carried object" in p], problems


def test_rejects_joint_limit_crossed_between_waypoints(clean):
    # the lift overshoots between two in-range waypoints (as a spline through them could)
    lift_max = MODEL.joint("arm_lift_joint").range[1]
    lo, hi = 0.0, 1.0  # the bump's height that takes the lift 3 cm past its limit
    for _ in range(40):
        mid = (lo + hi) / 2
        peak = bump(clean, "pre_place", "arm_lift_joint", mid)["q"][:, 3].max()
        lo, hi = (mid, hi) if peak < lift_max + 0.03 else (lo, mid)
    plan = bump(clean, "pre_place", "arm_lift_joint", hi)
    for name in plan["at"]:
        assert plan["waypoints"][name][3] <= lift_max
    problems = run(plan)
    lift = [
        p
        for p in problems
        if p.startswith("joint limit: arm_lift_joint leaves its range [0, 0.69]")
    ]
    assert len(lift) == 1, problems
    assert re.search(r"by 0\.03 at", lift[0]), lift
    first, last = span(lift[0])
    assert plan["at"]["backed"] < first < last < plan["at"]["pre_place"]
    assert any(p.startswith("joint limit: torso_lift_joint") for p in problems), problems


def test_rejects_object_tilted_while_carrying(clean):
    plan = bump(clean, "pre_place", "wrist_roll_joint", math.radians(30.0))
    problems = run(plan)
    assert len(problems) == 1, problems
    tilt = re.match(
        r"tilt: carried object 'juice_box' tilts beyond 15 deg, up to ([\d.]+) deg", problems[0]
    )
    assert tilt, problems
    assert float(tilt[1]) == pytest.approx(30.0, abs=0.2)
    first, last = span(problems[0])
    assert clean["at"]["backed"] < first < last < clean["at"]["pre_place"]


def test_rejects_place_five_cm_off():
    plan = build_plan(insert=INSERT - 0.05)
    problems = run(plan)
    assert len(problems) == 1, problems
    assert re.match(
        r"place: at t=[\d.]+ s the object's centre is 50\.0 mm from place_pos \(> 20 mm\)",
        problems[0],
    )


def test_rejects_path_through_table_edge():
    plan = sparse(build_plan(via_under_table=True))
    low, pre = plan["at"]["low"], plan["at"]["pre_grasp"]
    problems = run(plan)
    edge = [
        p
        for p in problems
        if re.match(r"collision: robot geom '\w+' penetrates 'table_top' \(approach\)", p)
    ]
    assert edge, problems
    for p in edge:
        first, last = span(p)
        assert low < first <= last < pre, p
    # the samples given (the waypoints) are clear: only the motion between them cuts the edge


def test_rejects_object_lowered_into_table_after_lift_off(clean):
    # back down 1 cm below its start height while backing away: the object has left its pick
    # support (by more than the tolerance), so touching it again is a collision
    plan = bump(clean, "backed", "arm_lift_joint", -(LIFT + 0.01))
    problems = run(plan)
    assert len(problems) == 1, problems
    assert problems[0].startswith(
        "carried object: 'juice_box' penetrates 'table_top' while carried"
    ), problems
    assert amount_mm(problems[0]) == pytest.approx(10.0, abs=1.0)
    first, last = span(problems[0])
    assert clean["at"]["lifted"] < first < last < clean["at"]["backed"]


def test_place_support_contact_within_tolerance_passes_deeper_fails():
    assert run(build_plan(place_drop=0.002)) == []  # 1 mm into the board: within 2 mm
    problems = run(build_plan(place_drop=0.006))  # 5 mm into it
    assert any(
        p.startswith(
            "carried object: 'juice_box' penetrates its support 'shelf_board_3' deeper than 2 mm"
        )
        for p in problems
    ), problems
    assert any(
        re.match(r"place: at t=[\d.]+ s the object penetrates 'shelf_board_3' by 5\.0 mm", p)
        for p in problems
    ), problems
    assert len(problems) == 2, problems


def test_rejects_object_released_above_its_support():
    problems = run(build_plan(place_drop=-0.012))  # 13 mm above the board, 12 mm off target
    assert len(problems) == 1, problems
    assert re.match(
        r"place: at t=[\d.]+ s the object's bottom \(z=1\.0630\) rests on no support within 5 mm",
        problems[0],
    ), problems


def test_rejects_self_contact():
    # fold the arm down in front of the base: the upper arm meets the base housing
    start = Q0[ADR]
    folded = start.copy()
    folded[PLAN_JOINTS.index("arm_flex_joint")] = -2.6
    folded[PLAN_JOINTS.index("wrist_flex_joint")] = 0.0
    q = _timed([(start, 0.0), (folded, 3.0), (start, 3.0)])
    t = np.arange(len(q)) / RATE
    problems = check_plan(MODEL, Q0, OBJECT, PLACE, t, q, 1.0, 5.0)
    selfs = [
        p
        for p in problems
        if p.startswith("self-contact: robot geoms 'upper_arm' and 'base_housing")
    ]
    assert selfs, problems


def test_uses_the_given_start_state(clean):
    """A randomised scene moves objects in qpos: the checker takes the state as given. With the
    juice box 15 mm to the side, the clean plan's grasp is off-centre."""
    moved = Q0.copy()
    adr = MODEL.joint("juice_box_joint").qposadr[0]
    moved[adr + 1] += 0.015
    problems = check_plan(
        MODEL, moved, OBJECT, PLACE, clean["t"], clean["q"], clean["t_grasp"], clean["t_release"]
    )
    assert len(problems) == 1, problems
    assert re.match(
        r"grasp: at t=12\.000 s the object sits 15\.0 mm off the pads' centre line \(> 10 mm\): "
        r"'hand_r_pad' touches first",
        problems[0],
    ), problems


def test_rejects_bad_input(clean):
    args = (clean["t"], clean["q"], clean["t_grasp"], clean["t_release"])
    bad_shape = check_plan(MODEL, Q0, OBJECT, PLACE, args[0], args[1][:, :7], *args[2:])
    assert bad_shape and bad_shape[0].startswith("input: t (3701,) and q (3701, 7)"), bad_shape
    t = args[0].copy()
    t[5] = t[4]
    assert check_plan(MODEL, Q0, OBJECT, PLACE, t, *args[1:]) == [
        "input: the times t do not increase strictly"
    ]
    late = check_plan(MODEL, Q0, OBJECT, PLACE, args[0], args[1], 40.0, 41.0)
    assert late and late[0].startswith("input: need t[0] <= t_grasp < t_release <= t[-1]"), late
    # the plan must start where the robot is
    shifted = Q0.copy()
    shifted[ADR[0]] += 0.01
    problems = check_plan(MODEL, shifted, OBJECT, PLACE, *args)
    assert problems[0] == (
        "input: trajectory does not start at the start state: base_x is 0.0000 at t=0.000 s, "
        "the start state has 0.0100"
    ), problems


def test_motion_bound_covers_every_point(clean):
    """The subdivision bound (reach per joint) is no smaller than the path length of any vertex
    of any robot geom, or of the carried object, over random short joint-space segments."""
    scene = CheckedScene(MODEL, Q0, OBJECT)
    # the object held as in the clean plan: its vertices in the palm frame
    palm_p, palm_r = _palm(_interp_at(clean, clean["t_grasp"]))
    box = MODEL.geom(OBJECT).size
    corners = np.array(list(itertools.product([-1, 1], repeat=3)), float)
    held = (OBJECT_CENTRE + corners * box - palm_p) @ palm_r
    geom = MODEL.geom(OBJECT).id
    extra = np.linalg.norm(held.mean(axis=0)) + MODEL.geom_rbound[geom]  # as check_plan does
    reach = scene.reach({scene.palm: extra})
    lo = np.array(
        [MODEL.jnt_range[j][0] if MODEL.jnt_limited[j] else -1.0 for j in scene.plan_joints]
    )
    hi = np.array(
        [MODEL.jnt_range[j][1] if MODEL.jnt_limited[j] else 1.0 for j in scene.plan_joints]
    )
    robot = np.flatnonzero(scene.robot_geom)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(60):
        qa = rng.uniform(lo, hi)
        qb = np.clip(qa + rng.normal(0, 0.05, 8), lo, hi)
        bound = float(np.abs(qb - qa) @ reach) + 0.5 * abs(qb[3] - qa[3])
        points = []
        for x in np.linspace(0, 1, 21):
            scene.set((1 - x) * qa + x * qb, scene.finger_open)
            p, r = scene.palm_pose()
            pts = [p + held @ r.T]
            for g in robot:
                rot = scene.d.geom_xmat[g].reshape(3, 3)
                size = MODEL.geom_size[g]
                if MODEL.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                    local = corners * size  # the box's vertices
                else:  # a capsule: the extreme points of its two end spheres
                    assert MODEL.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
                    ends = np.array([[0, 0, -size[1]], [0, 0, size[1]]])
                    local = (ends[:, None] + size[0] * np.r_[np.eye(3), -np.eye(3)]).reshape(-1, 3)
                pts.append(scene.d.geom_xpos[g] + local @ rot.T)
            points.append(np.concatenate(pts))
        path = sum(np.linalg.norm(b - a, axis=1) for a, b in itertools.pairwise(points))
        assert path.max() <= bound
        worst = max(worst, path.max() / bound)
    assert worst > 0.3, worst  # the bound is conservative, not vacuous


def _interp_at(plan: dict, when: float) -> np.ndarray:
    return np.array([np.interp(when, plan["t"], plan["q"][:, k]) for k in range(8)])
