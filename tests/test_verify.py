"""``jaxplan.verify``: MuJoCo's check on the real geometry rejects what would hurt, on
hand-made plans: the palm inside the object at the grasp, the open hand scraping a neighbour,
and an executed (timed) trajectory that cuts a corner its waypoints' straight lines miss."""

import dataclasses

import numpy as np
import pytest

import jaxplan
import jaxplan.kinematics
from jaxplan.verify import (
    PENETRATION_TOLERANCE,
    rotation_angle,
    verify_execution,
    verify_trajectory,
)


def _axis_angle_matrix(axis, angle) -> np.ndarray:
    """Rodrigues' formula, in float64."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("angle", [0.0, 1e-7, 1e-3, 0.3, 1.0, 2.5, np.pi - 1e-6, np.pi])
def test_the_pose_check_measures_the_rotation_angle(angle):
    """The rotation error the pose check compares with its tolerance is the rotation's angle,
    precise near 0 and near pi (Rodrigues' matrices about several axes, float64)."""
    for axis in ([1.0, 0.0, 0.0], [0.2, -0.7, 0.4], [-1.0, 1.0, 1.0]):
        assert rotation_angle(_axis_angle_matrix(axis, angle)) == pytest.approx(angle, abs=1e-9)


def _ik(robot, q0, pos, rot, iterations=300):
    """Damped least squares on the palm pose (jaxplan's FK, checked against MuJoCo elsewhere),
    joints at a limit that the step would push past held there."""
    lower, upper = np.asarray(robot.q_lower), np.asarray(robot.q_upper)
    q = np.array(q0, dtype=float)
    for _ in range(iterations):
        p, r = (np.asarray(x) for x in jaxplan.frame_pose(robot, q, "hand_palm_link"))
        e_rot = 0.5 * (np.cross(r[:, 0], rot[:, 0]) + np.cross(r[:, 1], rot[:, 1])
                       + np.cross(r[:, 2], rot[:, 2]))  # fmt: skip
        err = np.concatenate([pos - p, e_rot])
        if np.linalg.norm(err) < 1e-9:
            break
        J = np.asarray(jaxplan.frame_jacobian(robot, q, "hand_palm_link"))
        free = np.ones(len(q), bool)
        for _ in range(len(q)):
            Jf = J * free
            step = Jf.T @ np.linalg.solve(Jf @ Jf.T + 1e-8 * np.eye(6), err)
            blocked = free & (
                ((q <= lower + 1e-12) & (step < 0)) | ((q >= upper - 1e-12) & (step > 0))
            )
            if not blocked.any():
                break
            free &= ~blocked
        q = np.clip(q + step, lower, upper)
    return q


@pytest.fixture(scope="module")
def task(scene):
    return jaxplan.resolve_task(scene)


@pytest.fixture(scope="module")
def approach(task, scene):
    """A pick plan of the task's best grasp: start, the pre-grasp pose, the pick pose."""
    grasp = task.grasps[0]
    robot = scene.robot
    q_pre = _ik(robot, scene.q_start, grasp.pre_pick_pos, grasp.pick_rot)
    q_pick = _ik(robot, q_pre, grasp.pick_pos, grasp.pick_rot)
    return grasp, np.stack([scene.q_start, q_pre, q_pick])


def test_the_hand_made_approach_is_clean(task, approach):
    grasp, waypoints = approach
    report = verify_trajectory(task, waypoints, 2, None, grasp)
    assert report.ok, report.problems


def test_palm_inside_the_object_at_the_grasp_is_rejected(task, scene, approach):
    """The grasp pose pushed 2 cm deeper along the approach: the palm enters the object (a
    touch of the hand is intended, a palm inside the object is not)."""
    grasp, waypoints = approach
    deeper = grasp.pick_pos + (grasp.standoff + 0.01) * grasp.pick_rot[:, 2]
    bad = dataclasses.replace(grasp, pick_pos=deeper)
    q_in = _ik(scene.robot, waypoints[2], deeper, grasp.pick_rot)
    report = verify_trajectory(task, np.stack([*waypoints[:2], q_in]), 2, None, bad)
    assert not report.ok
    contact = report.worst_contact
    assert task.pick_object in contact[:2] and contact[2] < -PENETRATION_TOLERANCE, report.problems
    assert any("segment 1" in p for p in report.problems)


def test_the_open_hand_scraping_a_neighbour_is_rejected(task, scene, approach):
    """On the way to the pre-grasp pose the open hand passes through the soup can beside the
    juice box: any contact of the hand with another object is disallowed."""
    grasp, waypoints = approach
    can, _ = scene.body_pose("soup_can")
    through = _ik(scene.robot, waypoints[1], can - 0.07 * grasp.pick_rot[:, 2], grasp.pick_rot)
    plan = np.stack([waypoints[0], through, *waypoints[1:]])
    report = verify_trajectory(task, plan, 3, None, grasp)
    assert not report.ok
    assert "soup_can" in report.worst_contact[:2], report.problems


def test_a_timed_trajectory_cutting_a_corner_is_rejected(task, scene, approach):
    """The open hand, pointing down over a free part of the table, moved sideways: its
    waypoints and their straight line are clear; executed along a curve that dips it 12 cm, the
    fingers enter the table top: only the check of the executed trajectory sees it."""
    grasp, _ = approach
    robot = scene.robot
    down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # palm +z down
    q_a = _ik(robot, scene.q_start, np.array([0.75, -0.12, 0.56]), down)
    q_b = _ik(robot, q_a, np.array([0.75, -0.32, 0.56]), down)
    assert np.linalg.norm(np.asarray(jaxplan.frame_pose(robot, q_b, "hand_palm_link")[0])
                          - [0.75, -0.32, 0.56]) < 1e-6  # fmt: skip
    s = np.linspace(0.0, 1.0, 201)[:, None]
    straight = (1 - s) * q_a + s * q_b
    assert q_a[3] > 0.12 and q_b[3] > 0.12  # the lift can dip that far
    kwargs = dict(rate=100.0, close_tick=10_000, release_tick=200, pick_support_until=0.0,
                  place_support_from=1e9, grasp=grasp)  # fmt: skip
    clean = verify_execution(task, straight, **kwargs)
    assert clean.ok, clean.problems
    waypoints = verify_trajectory(task, np.stack([scene.q_start, q_a, q_b]), 2, None, grasp)
    assert not any("contact" in p and "segment 1" in p for p in waypoints.problems)
    curved = straight.copy()
    curved[:, 3] -= 0.12 * np.sin(np.pi * s[:, 0])
    report = verify_execution(task, curved, **kwargs)
    assert not report.ok and "timed trajectory: contact" in report.problems[0]
    assert "table_top" in report.worst_contact[:2], report.problems


def test_a_timed_trajectory_past_a_joint_limit_is_rejected(task, scene, approach):
    grasp, waypoints = approach
    q_ref = np.repeat(waypoints[1][None], 50, axis=0)
    q_ref[20:30, 5] = np.asarray(scene.robot.q_upper)[5] + 0.005  # arm_roll 5 mrad past
    report = verify_execution(task, q_ref, 100.0, 10_000, 49, 0.0, 1e9, grasp)
    assert not report.ok and "leaves the limits of arm_roll_joint" in report.problems[0]


@pytest.mark.parametrize("dip, rejected", [(0.001, False), (0.005, True)])
def test_the_carried_object_pressed_into_its_support_is_rejected(
    task, scene, approach, dip, rejected
):
    """Right after the grasp the palm goes down instead of up: the carried object may touch the
    table it is lifted from, but pressed ``dip`` into it beyond ``PENETRATION_TOLERANCE`` it
    would be pushed through the fingers or tip over (1 mm passes, 5 mm does not)."""
    grasp, waypoints = approach
    q_pick = waypoints[2]
    q_down = _ik(scene.robot, q_pick, grasp.pick_pos - [0.0, 0.0, dip], grasp.pick_rot)
    s = np.linspace(0.0, 1.0, 21)[:, None]
    q_ref = (1 - s) * q_pick + s * q_down
    report = verify_execution(task, q_ref, 100.0, 0, 20, 1e9, 1e9, grasp)
    assert report.ok is not rejected, report.problems
    if rejected:
        contact = report.worst_contact
        assert task.pick_object in contact[:2] and task.pick_support in contact[:2]
        assert contact[2] < -PENETRATION_TOLERANCE


def test_the_carried_object_set_back_down_after_lift_off_is_rejected(task, scene, approach):
    """The independent check's rule: the carried object may touch the table it is lifted from
    only until it first lifts off. Lifted 1 cm and set back down 1 mm into the table (which
    passes while it has not left the table: the test above) it would be dragged over it."""
    grasp, waypoints = approach
    q_pick = waypoints[2]
    q_up = _ik(scene.robot, q_pick, grasp.pick_pos + np.array([0.0, 0.0, 0.01]), grasp.pick_rot)
    q_down = _ik(scene.robot, q_pick, grasp.pick_pos - [0.0, 0.0, 0.001], grasp.pick_rot)
    s = np.linspace(0.0, 1.0, 11)[:, None]
    lift, set_down = (1 - s) * q_pick + s * q_up, (1 - s) * q_up + s * q_down
    only_lift = verify_execution(task, lift, 100.0, 0, 10, 1e9, 1e9, grasp)
    assert only_lift.ok, only_lift.problems
    q_ref = np.concatenate([lift, set_down[1:]])
    report = verify_execution(task, q_ref, 100.0, 0, len(q_ref) - 1, 1e9, 1e9, grasp)
    assert not report.ok
    contact = report.worst_contact
    assert task.pick_object in contact[:2] and task.pick_support in contact[:2]


def _robot_clearance(task, scene, q) -> tuple[float, str]:
    """The oracle: the smallest distance of a robot geom to a geom outside the robot that MuJoCo
    collides it with (contype/conaffinity), by ``mj_geomDistance`` at ``q`` [m], and that geom."""
    import mujoco

    model = scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = scene.qpos_start
    data.qpos[scene.robot.qpos_addresses(model)] = np.asarray(
        jaxplan.kinematics.joint_values(scene.robot, q)
    )
    mujoco.mj_kinematics(model, data)
    robot_bodies = [model.body(n).id for n in scene.robot.body_names]
    robot = np.isin(model.geom_bodyid, robot_bodies)
    best = (np.inf, "")
    for g in np.flatnonzero(robot):
        for h in np.flatnonzero(~robot):
            if not (model.geom_contype[g] & model.geom_conaffinity[h]
                    or model.geom_contype[h] & model.geom_conaffinity[g]):  # fmt: skip
                continue
            d = mujoco.mj_geomDistance(model, data, int(g), int(h), 0.5, None)
            if d < best[0]:
                best = (d, model.geom(h).name)
    return best


def test_a_clearance_is_checked_on_the_real_geometry(task, scene):
    """``verify_trajectory(clearance=c)``: the robot driven straight towards the furniture
    (a base translation: its own links keep their distances) until the oracle
    (``mj_geomDistance`` of every robot geom against everything else) puts it 4 mm from the
    nearest geom: checked at 2 mm it passes, at 6 mm it fails naming that geom, no closer than
    the oracle's distance (its first sample closer than 6 mm)."""
    grasp = task.grasps[0]
    q0 = np.asarray(scene.q_start, float)
    direction = np.zeros(8)
    direction[0] = 1.0
    standing = verify_trajectory(task, np.stack([q0, q0]), 1, None, grasp, clearance=0.006)
    assert not any("contact" in p for p in standing.problems), standing.problems  # no self pair
    lo, hi = 0.0, 0.5  # base x travel: clear at lo, into the table at hi
    assert _robot_clearance(task, scene, q0 + hi * direction)[0] < 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (
            (mid, hi)
            if _robot_clearance(task, scene, q0 + mid * direction)[0] > 0.004
            else (lo, mid)
        )
    end = q0 + lo * direction
    gap, nearest = _robot_clearance(task, scene, end)
    assert gap == pytest.approx(0.004, abs=1e-5)
    waypoints = np.linspace(q0, end, 4)
    contacts = lambda report: [p for p in report.problems if "contact" in p]  # noqa: E731
    for clearance in (0.0, 0.002):
        report = verify_trajectory(task, waypoints, 3, None, grasp, clearance=clearance)
        assert not contacts(report), report.problems
    report = verify_trajectory(task, waypoints, 3, None, grasp, clearance=0.006)
    assert contacts(report) and nearest in report.worst_contact[:2], report.problems
    assert gap - 1e-6 <= report.worst_contact[2] < 0.006


def _disallowed_oracle(check, contacts, allowed_partner, carrying):
    """The contact rule of ``verify``'s docstring, contact by contact: a contact of a robot or
    object geom closer than the clearance is disallowed unless it is the object's with a
    partner the rule allows, no deeper than the penetration tolerance if the object is carried
    or the partner is the robot's; returns the deepest disallowed one (geoms, distance)."""
    worst = None
    for g1, g2, dist in contacts:
        robot = check.robot_geom[g1] or check.robot_geom[g2]
        obj = check.obj_geom[g1] or check.obj_geom[g2]
        if not (robot or obj) or dist >= check.clearance:
            continue
        partner = g2 if check.obj_geom[g1] else g1 if check.obj_geom[g2] else None
        if partner is not None and allowed_partner[partner]:
            deep = dist < -PENETRATION_TOLERANCE
            if not deep or not (carrying or check.robot_geom[partner]):
                continue
        if worst is None or dist < worst[2]:
            worst = (g1, g2, dist)
    return worst


@pytest.mark.parametrize("clearance", [0.0, 0.01])
def test_the_deepest_disallowed_contact_follows_the_contact_rule(task, clearance):
    """``worst_disallowed`` (its rule tables) against ``_disallowed_oracle`` on random contact
    sets of the task's model (robot, hand, object, supports and furniture geoms, distances
    about the tolerances), under every rule a trajectory's samples meet."""
    from jaxplan.contacts import Allowed
    from jaxplan.verify import ContactChecker

    check = ContactChecker(task, clearance)
    model = check.model
    rng = np.random.default_rng(0)
    special = np.flatnonzero(check.robot_geom | check.obj_geom)
    special = np.concatenate([special, [check.pick_support, check.place_support]])
    checked = 0
    for carrying in (False, True):
        for flags in np.ndindex(2, 2, 2, 2):
            hand_object, object_rests, pick_support, place_support = map(bool, flags)
            allowed = Allowed(carrying=carrying, hand_object=hand_object,
                              object_rests=object_rests, pick_support=pick_support,
                              place_support=place_support)  # fmt: skip
            partner = check.allowed_partners(allowed)
            for _ in range(40):
                n = int(rng.integers(1, 12))
                g1 = rng.choice(special, n)
                g2 = np.where(rng.random(n) < 0.5, rng.choice(special, n),
                              rng.integers(0, model.ngeom, n))  # fmt: skip
                dist = rng.choice([-0.02, -PENETRATION_TOLERANCE * 1.5, -PENETRATION_TOLERANCE * 0.5,
                                   -1e-4, 0.0, 0.005, 0.02], n) + rng.normal(0, 1e-5, n)  # fmt: skip
                check.data = dataclasses.make_dataclass("D", ["ncon", "contact"])(
                    n, dataclasses.make_dataclass("C", ["geom1", "geom2", "dist"])(g1, g2, dist)
                )
                got = check.worst_disallowed(partner, carrying)
                want = _disallowed_oracle(check, zip(g1, g2, dist, strict=True), partner, carrying)
                if want is None:
                    assert got is None
                else:
                    names = (model.geom(int(want[0])).name, model.geom(int(want[1])).name)
                    assert got == (*names, float(want[2]))
                    checked += 1
    assert checked > 100  # the random sets hold disallowed contacts
