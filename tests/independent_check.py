"""An independent kinematic checker of executed pick-and-place trajectories (a test helper).

It shares no code with ``jaxplan`` (it imports only mujoco, numpy and the standard library) so that
it can be used to show that the planner makes no false successes: every plan that jaxplan calls a
success must pass ``check_plan``.

The check is kinematic: the robot is put at each checked configuration of the executed trajectory
(``mj_kinematics``), the pick object is static until the grasp, rigidly attached to the palm from
the grasp to the release, and static again after it, and MuJoCo's own collision detection
(``mj_collision``, with the model's contype/conaffinity, parent-child and ``<exclude>`` filtering)
finds the contacts. Between the given samples the trajectory is taken as piecewise linear in the
eight planning joints; each segment is subdivided with a motion bound so that no point of the robot
or of the carried object moves more than ``resolution`` between two checks.

The motion bound: along a straight joint-space segment a point moves at most
sum_j |dq_j| * reach_j + |d torso_lift|, where reach_j is 1 for a slide and, for a hinge, a bound
that holds in every configuration on the distance from its axis of any point of the geoms beyond
it (body offsets, plus geom bounding spheres, plus the whole travel of slides further out; the
carried object counted as a sphere about the palm's origin). A segment is cut into
ceil(bound / resolution) steps; the samples themselves are always checked.

Model facts used: the base joints are the root body's slide-x, slide-y and hinge-z joints
(whatever their names); the torso and the finger slides follow their joint equalities
(torso_lift = 0.5 arm_lift, finger = 0.053629 hand_motor); "open" is hand_motor at its upper
limit; the pads are the geoms ``hand_l_pad`` and ``hand_r_pad``, the palm frame is the body
``hand_palm_link`` (+z approach, +-y fingers); static geoms are those welded to the world,
objects are bodies with a free joint outside the robot.

Rules (each failure is one message naming the rule, the joint or geoms and the time span):

``input:``            shapes, finite values, increasing times, t[0] <= t_grasp < t_release <= t[-1],
                      and q[0] at the start state (within 1e-3).
``joint limit:``      every limited planning joint and the coupled torso inside its jnt_range at
                      every sample (on a piecewise-linear path the samples are the extremes).
``self-contact:``     two robot geoms that MuJoCo collides penetrate (any time).
``collision:``        a robot geom penetrates furniture, the floor or an object that is not the pick
                      object (any time). Contacts that already exist at the start state (a base
                      resting on the floor) are allowed as deep as there plus the tolerance.
``pushes pick object:`` before the grasp (gripper open) a robot geom penetrates the pick object
                      deeper than ``penetration_tolerance`` (the object would be pushed).
``gripper closing:`` / ``gripper opening:`` the pads swept from open to closed at t_grasp (and back
                      at t_release) hit something other than the object.
``grasp:``            at t_grasp the object's centre lies between the open pads (across the finger
                      axis) and within the pads' extent along the approach; its width across the
                      finger axis fits the pads' range; closing the coupled pads until the first
                      touches, the other touches too (the object is off-centre by at most
                      ``grasp_offset_tolerance``); no non-pad robot geom penetrates the object
                      deeper than the tolerance.
``carried object:``   from t_grasp to t_release the object (moved with the palm) touches nothing
                      but the pads: the furniture it stood on only until it first lifts off, the
                      furniture it is placed on only from its last approach to it on, both no
                      deeper than the tolerance; no non-pad robot geom penetrates it deeper than
                      the tolerance.
``tilt:``             the object's start "up" axis stays within ``tilt_limit_deg`` of the vertical
                      while carried.
``place:``            at t_release the object's centre is within ``place_tolerance`` of
                      ``place_pos``; its tilt within the limit; its lowest point rests on a static
                      geom (a gap of at most ``support_gap``, no penetration deeper than the
                      tolerance; its centre of mass above the support's top face); it penetrates
                      no static geom deeper than the tolerance.
After the release the robot is checked with the gripper open and the object static at its release
pose (touching it no deeper than the tolerance).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

MODELS = Path(__file__).resolve().parents[1] / "models"
SCENE_XML = MODELS / "scenes" / "pick_place.xml"

ARM_JOINTS = (
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
"""The arm's five planning joints (after the three base joints in ``q``)."""
TORSO_JOINT = "torso_lift_joint"
HAND_MOTOR_JOINT = "hand_motor_joint"
FINGER_JOINTS = ("hand_l_finger_joint", "hand_r_finger_joint")
PAD_GEOMS = ("hand_l_pad", "hand_r_pad")
"""The geoms that may hold the object (the parallel pads at the finger tips)."""
PALM_BODY = "hand_palm_link"
CONTACT_EPS = 1e-6
"""A distance below -CONTACT_EPS is a contact [m] (keeps exact touches from rounding noise)."""
START_TOLERANCE = 1e-3
"""How far q[0] may be from the start state's planning joints [m, rad]."""


def load_scene() -> tuple[mujoco.MjModel, np.ndarray]:
    """The pick-and-place scene of this repository and its ``start`` keyframe's qpos."""
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    return model, model.key("start").qpos.copy()


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, obj, i) or f"#{i}"


def _support_extent(model, data, g: int, u: np.ndarray) -> float:
    """Half extent of geom g along the unit world direction u (its support function)."""
    size = model.geom_size[g]
    rot = data.geom_xmat[g].reshape(3, 3)
    local = rot.T @ u
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return float(np.abs(local) @ size)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(size[0])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(abs(local[2]) * size[1] + size[0])
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return float(abs(local[2]) * size[1] + size[0] * math.sqrt(max(0.0, 1 - local[2] ** 2)))
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return float(np.linalg.norm(local * size))
    return float(model.geom_rbound[g])


def _quat_of(rot: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    return quat


class _Findings:
    """Failures grouped by (rule, names): first and last time, worst amount, count."""

    def __init__(self) -> None:
        self.items: dict[tuple, list] = {}
        self.plain: list[str] = []

    def add(self, key: tuple, text: str, t: float, amount: float, unit: str) -> None:
        item = self.items.get(key)
        if item is None:
            self.items[key] = [text, t, t, amount, 1, unit]
        else:
            item[3] = max(item[3], amount)
            if t != item[2]:  # several contacts of one pair at one check count once
                item[2] = t
                item[4] += 1

    def messages(self) -> list[str]:
        out = list(self.plain)
        for text, first, last, worst, count, unit in self.items.values():
            if unit == "mm":
                amount = f"{worst * 1000:.1f} mm"
            elif unit == "deg":
                amount = f"{worst:.1f} deg"
            else:
                amount = f"{worst:.4g}"
            span = f"t={first:.3f} s" if count == 1 else f"t={first:.3f}..{last:.3f} s"
            if "{amount}" not in text:
                text += " by {amount}"
            out.append(f"{text.replace('{amount}', amount)} at {span} ({count} checks)")
        return out


class CheckedScene:
    """Indices and masks of a model, resolved by name."""

    def __init__(self, model: mujoco.MjModel, qpos_start: np.ndarray, pick_object: str):
        self.m = model
        self.d = mujoco.MjData(model)
        self.qpos_start = np.array(qpos_start, dtype=float)
        m = model
        jid = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) for name in ARM_JOINTS}
        for name in (TORSO_JOINT, HAND_MOTOR_JOINT, *FINGER_JOINTS):
            jid[name] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        missing = [name for name, i in jid.items() if i < 0]
        if missing:
            raise ValueError(f"model lacks joints {missing}")
        # the robot's root: the ancestor of the arm that hangs from the world; its three joints
        # are the base (slide along x, slide along y, hinge about z)
        root = m.jnt_bodyid[jid["arm_lift_joint"]]
        while m.body_parentid[root] != 0:
            root = m.body_parentid[root]
        self.root = root
        base = {}
        for j in range(m.body_jntadr[root], m.body_jntadr[root] + m.body_jntnum[root]):
            axis = np.round(m.jnt_axis[j], 6)
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and np.allclose(axis, [1, 0, 0]):
                base["x"] = j
            elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and np.allclose(axis, [0, 1, 0]):
                base["y"] = j
            elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and np.allclose(axis, [0, 0, 1]):
                base["yaw"] = j
        if sorted(base) != ["x", "y", "yaw"]:
            raise ValueError("the robot's root body lacks slide x, slide y and hinge z joints")
        self.plan_joints = [base["x"], base["y"], base["yaw"], *(jid[n] for n in ARM_JOINTS)]
        self.plan_names = [_name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in self.plan_joints]
        self.plan_qadr = m.jnt_qposadr[self.plan_joints]
        self.lift_joint = jid["arm_lift_joint"]
        self.torso_joint = jid[TORSO_JOINT]
        self.torso_qadr = m.jnt_qposadr[self.torso_joint]
        self._torso = self._coupling(self.torso_joint, self.lift_joint)
        self.finger_qadr = m.jnt_qposadr[[jid[n] for n in FINGER_JOINTS]]
        self.finger_joints = [jid[n] for n in FINGER_JOINTS]
        # the gripper fully open: the hand motor at its upper limit, the fingers by their coupling
        motor = jid[HAND_MOTOR_JOINT]
        self.finger_open = np.array(
            [self._coupled(j, motor, m.jnt_range[motor][1]) for j in self.finger_joints]
        )

        # robot bodies: the root's subtree (bodies are numbered depth first)
        in_robot = np.zeros(m.nbody, bool)
        in_robot[root] = True
        for b in range(root + 1, m.nbody):
            in_robot[b] = in_robot[m.body_parentid[b]]
        self.robot_body = in_robot
        self.robot_geom = in_robot[m.geom_bodyid]
        pads = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in PAD_GEOMS]
        if min(pads) < 0:
            raise ValueError(f"model lacks pad geoms {PAD_GEOMS}")
        self.pads = pads
        self.pad_geom = np.zeros(m.ngeom, bool)
        self.pad_geom[pads] = True
        self.palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PALM_BODY)
        # static geoms: welded to the world; objects: bodies with a free joint outside the robot
        self.static_geom = m.body_weldid[m.geom_bodyid] == 0
        free = np.zeros(m.nbody, bool)
        for j in range(m.njnt):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                free[m.jnt_bodyid[j]] = True
        self.object_geom = free[m.geom_bodyid] & ~self.robot_geom
        obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, pick_object)
        if obj < 0 or not free[obj]:
            raise ValueError(f"pick object {pick_object!r} is not a body with a free joint")
        self.obj = obj
        self.obj_geoms = np.flatnonzero(m.geom_bodyid == obj)
        self.obj_geom = m.geom_bodyid == obj
        self.obj_qadr = m.jnt_qposadr[m.body_jntadr[obj]]

    def _coupling(self, j1: int, j2: int) -> tuple[float, float, np.ndarray]:
        """The joint equality q1 = q1_0 + poly(q2 - q2_0) that couples joint j1 to joint j2:
        (q1_0, q2_0, polynomial coefficients from the constant up)."""
        m = self.m
        for e in range(m.neq):
            if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and m.eq_obj1id[e] == j1:
                if m.eq_obj2id[e] == j2:
                    y0, x0 = m.qpos0[m.jnt_qposadr[j1]], m.qpos0[m.jnt_qposadr[j2]]
                    return float(y0), float(x0), m.eq_data[e][:5].copy()
        raise ValueError(
            f"no joint equality couples {_name(m, mujoco.mjtObj.mjOBJ_JOINT, j1)} to "
            f"{_name(m, mujoco.mjtObj.mjOBJ_JOINT, j2)}"
        )

    def _coupled(self, j1: int, j2: int, value: float) -> float:
        y0, x0, coef = self._coupling(j1, j2)
        return float(y0 + np.polynomial.polynomial.polyval(value - x0, coef))

    def torso(self, lift: np.ndarray | float) -> np.ndarray | float:
        """The torso lift that the coupling gives for an arm lift."""
        y0, x0, coef = self._torso
        return y0 + np.polynomial.polynomial.polyval(np.asarray(lift) - x0, coef)

    def set(self, q8, fingers, obj_pose=None) -> None:
        """Robot at q8 with the finger joints at ``fingers``, the object at obj_pose (pos, quat)
        or at its start pose."""
        d = self.d
        d.qpos[:] = self.qpos_start
        d.qpos[self.plan_qadr] = q8
        d.qpos[self.torso_qadr] = self.torso(q8[3])
        d.qpos[self.finger_qadr] = fingers
        if obj_pose is not None:
            d.qpos[self.obj_qadr : self.obj_qadr + 3] = obj_pose[0]
            d.qpos[self.obj_qadr + 3 : self.obj_qadr + 7] = obj_pose[1]
        mujoco.mj_kinematics(self.m, d)

    def palm_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.d.xpos[self.palm].copy(), self.d.xmat[self.palm].reshape(3, 3).copy()

    def reach(self, extra: dict[int, float]) -> np.ndarray:
        """Per planning joint, the farthest any robot point (or extra radius attached to a body)
        can be from that joint's axis in any configuration (1 for slides): a point moves at most
        sum_j |dq_j| * reach_j along a straight joint-space segment."""
        m = self.m
        r = np.zeros(m.nbody)
        for b in range(m.nbody - 1, self.root - 1, -1):
            if not self.robot_body[b]:
                continue
            for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]):
                r[b] = max(r[b], np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g])
            r[b] = max(r[b], extra.get(b, 0.0))
            if b == self.root:
                break
            offset = np.linalg.norm(m.body_pos[b])
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                    lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf)
                    offset += max(abs(lo), abs(hi))
                elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                    offset += 2 * np.linalg.norm(m.jnt_pos[j])
                else:
                    raise ValueError("ball or free joints inside the robot are not supported")
            p = m.body_parentid[b]
            r[p] = max(r[p], offset + r[b])
        out = np.ones(len(self.plan_joints))
        for k, j in enumerate(self.plan_joints):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                out[k] = np.linalg.norm(m.jnt_pos[j]) + r[m.jnt_bodyid[j]]
        return out


def _interp(t: np.ndarray, q: np.ndarray, at) -> np.ndarray:
    """q (piecewise linear in t) at the time(s) ``at``: (8,) or (len(at), 8)."""
    return np.stack([np.interp(at, t, q[:, k]) for k in range(q.shape[1])], axis=-1)


def check_plan(
    model: mujoco.MjModel,
    qpos_start: np.ndarray,
    pick_object: str,
    place_pos: np.ndarray,
    t: np.ndarray,
    q: np.ndarray,
    t_grasp: float,
    t_release: float,
    *,
    tilt_limit_deg: float = 15.0,
    place_tolerance: float = 0.02,
    penetration_tolerance: float = 0.002,
    resolution: float = 0.005,
    support_gap: float = 0.005,
    grasp_offset_tolerance: float = 0.01,
) -> list[str]:
    """Problems found (empty: the plan passes). q: (K, 8) planning joints in the order
    base_x, base_y, base_yaw, arm_lift_joint, arm_flex_joint, arm_roll_joint, wrist_flex_joint,
    wrist_roll_joint at times t (K,), the timed trajectory as executed (sampled by the caller,
    e.g. at 100 Hz); t_grasp: when the gripper has closed on the object (it is carried after);
    t_release: when it is released at the place.

    The trajectory is piecewise linear between the samples and checked so densely that no point
    of the robot or of the carried object moves more than ``resolution`` [m] between two checks.
    ``support_gap``: the largest gap [m] between the placed object and its support;
    ``grasp_offset_tolerance``: how far [m] the object may sit off the pads' centre line (the
    first pad to touch would push it that far).
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    place_pos = np.asarray(place_pos, dtype=float)
    problems = _check_input(model, qpos_start, place_pos, t, q, t_grasp, t_release)
    if problems:
        return problems
    s = CheckedScene(model, qpos_start, pick_object)
    m, d = s.m, s.d
    tol = penetration_tolerance
    found = _Findings()

    q_start = s.qpos_start[s.plan_qadr]
    for k in np.flatnonzero(np.abs(q[0] - q_start) > START_TOLERANCE):
        found.plain.append(
            f"input: trajectory does not start at the start state: {s.plan_names[k]} is "
            f"{q[0, k]:.4f} at t={t[0]:.3f} s, the start state has {q_start[k]:.4f}"
        )

    # 1. joint limits at every sample (and at the grasp and release instants)
    times = np.union1d(t, [t_grasp, t_release])
    qs = _interp(t, q, times)
    limited = [(k, j) for k, j in enumerate(s.plan_joints) if m.jnt_limited[j]]
    columns = [(s.plan_names[k], s.m.jnt_range[j], qs[:, k]) for k, j in limited]
    if m.jnt_limited[s.torso_joint]:
        columns.append((TORSO_JOINT, m.jnt_range[s.torso_joint], s.torso(qs[:, 3])))
    for name, (lo, hi), values in columns:
        for i in np.flatnonzero((values < lo - 1e-9) | (values > hi + 1e-9)):
            excess = max(lo - values[i], values[i] - hi)
            found.add(
                ("limit", name),
                f"joint limit: {name} leaves its range [{lo:.4g}, {hi:.4g}]",
                times[i],
                excess,
                "",
            )

    # the start state: object pose, supports, contacts that are there already
    s.set(q_start, s.finger_open)
    obj_pos0 = d.xpos[s.obj].copy()
    obj_rot0 = d.xmat[s.obj].reshape(3, 3).copy()
    up_local = obj_rot0.T @ np.array([0.0, 0.0, 1.0])
    pick_support = _supports(s, support_gap)
    resting = {}
    mujoco.mj_collision(m, d)
    for g1, g2, dist in _contacts(d):
        if s.robot_geom[g1] != s.robot_geom[g2] and (s.static_geom[g1] or s.static_geom[g2]):
            pair = (min(g1, g2), max(g1, g2))
            resting[pair] = min(dist, resting.get(pair, 0.0))

    # the grasp: palm pose, closed pads, the object's pose in the palm frame
    q_grasp = _interp(t, q, t_grasp)
    s.set(q_grasp, s.finger_open)
    palm_p, palm_r = s.palm_pose()
    rel_rot = palm_r.T @ obj_rot0
    rel_pos = palm_r.T @ (obj_pos0 - palm_p)
    extra = 0.0  # the carried object's farthest point from the palm frame's origin
    for g in s.obj_geoms:
        centre = palm_r.T @ (d.geom_xpos[g] - palm_p)
        extra = max(extra, np.linalg.norm(centre) + m.geom_rbound[g])
    fingers_closed = _check_grasp(
        s, q_grasp, t_grasp, tol, grasp_offset_tolerance, resolution, found
    )
    reach = {"approach": s.reach({}), "carry": s.reach({s.palm: extra}), "retreat": s.reach({})}

    def carried_pose(q8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s.set(q8, fingers_closed)
        p, r = s.palm_pose()
        return p + r @ rel_pos, r @ rel_rot

    release_pose = carried_pose(_interp(t, q, t_release))

    # the supports: what the object stands on at the start and at the release
    s.set(_interp(t, q, t_release), fingers_closed, (release_pose[0], _quat_of(release_pose[1])))
    place_support = _supports(s, support_gap)
    supports = sorted(pick_support | place_support)

    # the check grid: every segment of the piecewise-linear trajectory subdivided by the bound
    carry_log = []  # per carry check: time, contacts with static geoms, distance to the supports
    tilt_limit = math.radians(tilt_limit_deg)
    for a in range(len(times) - 1):
        ta, tb = times[a], times[a + 1]
        phase = _phase((ta + tb) / 2, t_grasp, t_release)
        dq = np.abs(qs[a + 1] - qs[a])
        bound = float(dq @ reach[phase]) + abs(float(s.torso(qs[a + 1, 3]) - s.torso(qs[a, 3])))
        n = max(1, math.ceil(bound / resolution))
        last = a == len(times) - 2
        for i in range(n + 1 if last else n):
            x = i / n
            tc = ta + x * (tb - ta)
            qc = (1 - x) * qs[a] + x * qs[a + 1]
            check_phase = _phase(tc, t_grasp, t_release)
            if check_phase == "approach":
                s.set(qc, s.finger_open)
            elif check_phase == "carry":
                pos, rot = carried_pose(qc)
                s.set(qc, fingers_closed, (pos, _quat_of(rot)))
                tilt = math.acos(np.clip((rot @ up_local)[2], -1.0, 1.0))
                if tilt > tilt_limit:
                    found.add(
                        ("tilt",),
                        f"tilt: carried object {pick_object!r} tilts beyond "
                        f"{tilt_limit_deg:g} deg, up to {{amount}}",
                        tc,
                        math.degrees(tilt),
                        "deg",
                    )
            else:
                s.set(qc, s.finger_open, (release_pose[0], _quat_of(release_pose[1])))
            mujoco.mj_collision(m, d)
            touching = _classify(s, _contacts(d), check_phase, tc, tol, resting, found)
            if check_phase == "carry":
                near = {
                    g: min(
                        mujoco.mj_geomDistance(m, d, int(og), g, 1.0, None) for og in s.obj_geoms
                    )
                    for g in supports
                }
                carry_log.append((tc, touching, near))

    # 4. the carried object against static geoms: its pick support only until it lifts off
    # (first gets farther than the tolerance from it), its place support only from its last
    # approach on (last time farther than the tolerance)
    def away(near: dict, geoms: set) -> bool:
        return all(near[g] > tol for g in geoms)

    lifted = next(
        (i for i, (_, _, near) in enumerate(carry_log) if away(near, pick_support)),
        len(carry_log),
    )
    approached = next(
        (
            len(carry_log) - i
            for i, (_, _, near) in enumerate(reversed(carry_log))
            if away(near, place_support)
        ),
        0,
    )
    obj_name = pick_object
    for i, (tc, touch, _) in enumerate(carry_log):
        for g, dist in touch.items():
            gname = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            allowed = (g in pick_support and i < lifted) or (g in place_support and i >= approached)
            if not allowed:
                found.add(
                    ("carried", g),
                    f"carried object: {obj_name!r} penetrates {gname!r} while carried",
                    tc,
                    -dist,
                    "mm",
                )
            elif dist < -tol:
                found.add(
                    ("carried-support", g),
                    f"carried object: {obj_name!r} penetrates its support {gname!r} deeper "
                    f"than {tol * 1000:g} mm",
                    tc,
                    -dist,
                    "mm",
                )

    # the gripper opening at the release
    _sweep(
        s,
        _interp(t, q, t_release),
        fingers_closed,
        s.finger_open,
        release_pose,
        "opening",
        t_release,
        resolution,
        found,
    )

    # 5. the place
    _check_place(
        s,
        obj_name,
        place_pos,
        release_pose,
        up_local,
        t_release,
        tilt_limit_deg,
        place_tolerance,
        tol,
        support_gap,
        found,
    )
    return found.messages()


def _check_input(model, qpos_start, place_pos, t, q, t_grasp, t_release) -> list[str]:
    problems = []
    if np.shape(qpos_start) != (model.nq,):
        problems.append(
            f"input: qpos_start has shape {np.shape(qpos_start)}, the model nq={model.nq}"
        )
    if place_pos.shape != (3,):
        problems.append(f"input: place_pos has shape {place_pos.shape}, not (3,)")
    if q.ndim != 2 or q.shape[1] != 8 or t.shape != (q.shape[0],) or len(t) < 2:
        problems.append(f"input: t {t.shape} and q {q.shape} are not (K,) and (K, 8), K >= 2")
        return problems
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        problems.append("input: t or q is not finite")
    elif np.any(np.diff(t) <= 0):
        problems.append("input: the times t do not increase strictly")
    elif not (t[0] <= t_grasp < t_release <= t[-1]):
        problems.append(
            f"input: need t[0] <= t_grasp < t_release <= t[-1], got t_grasp={t_grasp}, "
            f"t_release={t_release} on [{t[0]}, {t[-1]}]"
        )
    return problems


def _phase(x: float, t_grasp: float, t_release: float) -> str:
    if x < t_grasp:
        return "approach"
    if x <= t_release:
        return "carry"
    return "retreat"


def _contacts(d: mujoco.MjData):
    n = d.ncon
    if n == 0:
        return []
    geoms = d.contact.geom[:n]
    dists = d.contact.dist[:n]
    return zip(geoms[:, 0].tolist(), geoms[:, 1].tolist(), dists.tolist(), strict=True)


def _supports(s: CheckedScene, gap: float) -> set[int]:
    """Static geoms within ``gap`` of the object (as currently posed in s.d)."""
    out = set()
    for g in np.flatnonzero(s.static_geom):
        for og in s.obj_geoms:
            if mujoco.mj_geomDistance(s.m, s.d, og, int(g), gap + 0.01, None) <= gap:
                out.add(int(g))
    return out


def _classify(
    s: CheckedScene, contacts, phase: str, tc: float, tol: float, resting: dict, found: _Findings
) -> dict[int, float]:
    """Record the failures among the contacts of one check; return the carried object's contacts
    with static geoms (geom -> deepest distance) for the support rule."""
    m = s.m
    touching: dict[int, float] = {}
    for g1, g2, dist in contacts:
        if dist >= -CONTACT_EPS:
            continue
        if not s.robot_geom[g1] and s.robot_geom[g2]:
            g1, g2 = g2, g1
        n1 = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g1)
        n2 = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g2)
        depth = -dist
        if s.robot_geom[g1] and s.robot_geom[g2]:
            found.add(
                ("self", g1, g2),
                f"self-contact: robot geoms {n1!r} and {n2!r} penetrate",
                tc,
                depth,
                "mm",
            )
        elif s.robot_geom[g1] and s.obj_geom[g2]:
            if phase == "carry":
                if not s.pad_geom[g1] and depth > tol:
                    found.add(
                        ("carry-hand", g1),
                        f"carried object: robot geom {n1!r} penetrates the carried {n2!r}",
                        tc,
                        depth,
                        "mm",
                    )
            elif depth > tol:
                rule = "pushes pick object" if phase == "approach" else "collision"
                when = "before the grasp" if phase == "approach" else "after the release"
                found.add(
                    (rule, g1, phase),
                    f"{rule}: robot geom {n1!r} penetrates {n2!r} {when}",
                    tc,
                    depth,
                    "mm",
                )
        elif s.robot_geom[g1]:
            pair = (min(g1, g2), max(g1, g2))
            if pair in resting and dist >= resting[pair] - tol:
                continue
            found.add(
                ("collision", g1, g2),
                f"collision: robot geom {n1!r} penetrates {n2!r} ({phase})",
                tc,
                depth,
                "mm",
            )
        elif phase == "carry" and (s.obj_geom[g1] or s.obj_geom[g2]):
            other = g2 if s.obj_geom[g1] else g1
            if s.static_geom[other]:
                touching[other] = min(dist, touching.get(other, 0.0))
            elif not s.obj_geom[other]:
                found.add(
                    ("carried-object", other),
                    f"carried object: {s.m.body(s.obj).name!r} penetrates "
                    f"{_name(m, mujoco.mjtObj.mjOBJ_GEOM, other)!r} while carried",
                    tc,
                    depth,
                    "mm",
                )
    return touching


def _sweep(
    s: CheckedScene,
    q8,
    f_from,
    f_to,
    obj_pose,
    verb: str,
    tc: float,
    resolution: float,
    found: _Findings,
) -> None:
    """The pads moving from f_from to f_to with the robot still at q8 and the object static at
    obj_pose (None: its start pose): contacts of the robot with anything but the object."""
    n = max(1, math.ceil(float(np.max(np.abs(np.asarray(f_to) - f_from))) / resolution))
    pose = None if obj_pose is None else (obj_pose[0], _quat_of(obj_pose[1]))
    m = s.m
    for i in range(n + 1):
        f = f_from + (np.asarray(f_to) - f_from) * i / n
        s.set(q8, f, pose)
        mujoco.mj_collision(m, s.d)
        for g1, g2, dist in _contacts(s.d):
            if dist >= -CONTACT_EPS or s.obj_geom[g1] or s.obj_geom[g2]:
                continue
            if not (s.robot_geom[g1] or s.robot_geom[g2]):
                continue
            if not s.robot_geom[g1]:
                g1, g2 = g2, g1
            n1 = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g1)
            n2 = _name(m, mujoco.mjtObj.mjOBJ_GEOM, g2)
            found.add(
                ("sweep", verb, g1, g2),
                f"gripper {verb}: {n1!r} penetrates {n2!r}",
                tc,
                -dist,
                "mm",
            )


def _pad_distance(s: CheckedScene, q8, k: int, value: float) -> float:
    fingers = s.finger_open.copy()
    fingers[k] = value
    s.set(q8, fingers)
    return min(mujoco.mj_geomDistance(s.m, s.d, s.pads[k], int(g), 1.0, None) for g in s.obj_geoms)


def _check_grasp(
    s: CheckedScene,
    q8,
    tg: float,
    tol: float,
    offset_tol: float,
    resolution: float,
    found: _Findings,
) -> np.ndarray:
    """Rule 3 at t_grasp; returns the finger joint values of the closed grasp."""
    m, d = s.m, s.d
    s.set(q8, s.finger_open)
    palm_p, palm_r = s.palm_pose()
    obj_c = palm_r.T @ (d.xpos[s.obj] - palm_p)
    # the pads' boxes in the palm frame at the open position
    lo, hi = [], []
    for g in s.pads:
        c = palm_r.T @ (d.geom_xpos[g] - palm_p)
        ext = np.array([_support_extent(m, d, g, palm_r[:, i]) for i in range(3)])
        lo.append(c - ext)
        hi.append(c + ext)
    lo, hi = np.array(lo), np.array(hi)
    left = int(np.argmax(lo[:, 1] + hi[:, 1]))  # the pad on the palm's +y side
    right = 1 - left
    inner_l, inner_r = lo[left, 1], hi[right, 1]
    z_lo, z_hi = lo[:, 2].max(), hi[:, 2].min()
    prefix = f"grasp: at t={tg:.3f} s"
    if not (inner_r < obj_c[1] < inner_l):
        found.plain.append(
            f"{prefix} the object's centre is {obj_c[1] * 1000:+.1f} mm across the finger axis, "
            f"outside the open pads ({inner_r * 1000:+.1f} .. {inner_l * 1000:+.1f} mm)"
        )
    if not (z_lo <= obj_c[2] <= z_hi):
        found.plain.append(
            f"{prefix} the object's centre is {obj_c[2] * 1000:.1f} mm along the approach, "
            f"outside the pads' extent ({z_lo * 1000:.1f} .. {z_hi * 1000:.1f} mm)"
        )
    # the object's width across the finger axis
    y_axis = palm_r[:, 1]
    proj = [(y_axis @ d.geom_xpos[g], _support_extent(m, d, g, y_axis)) for g in s.obj_geoms]
    width = max(c + e for c, e in proj) - min(c - e for c, e in proj)
    # the pads' closest position: where they would meet each other (or the finger limit)
    f_lo = np.array([m.jnt_range[j][0] for j in s.finger_joints])
    f_open = s.finger_open
    s.set(q8, f_lo)
    if mujoco.mj_geomDistance(m, d, s.pads[0], s.pads[1], 1.0, None) < 0:
        a, b = 0.0, 1.0  # fraction of the way from f_lo to f_open

        def pad_gap(x: float) -> float:
            s.set(q8, f_lo + x * (f_open - f_lo))
            return mujoco.mj_geomDistance(m, d, s.pads[0], s.pads[1], 1.0, None)

        for _ in range(40):
            mid = (a + b) / 2
            a, b = (mid, b) if pad_gap(mid) < 0 else (a, mid)
        f_lo = f_lo + b * (f_open - f_lo)
    s.set(q8, f_lo)
    sep_min = _pad_separation(s, palm_r, palm_p, left, right)
    sep_open = inner_l - inner_r
    if not (sep_min <= width <= sep_open):
        found.plain.append(
            f"{prefix} the object is {width * 1000:.1f} mm wide across the finger axis, outside "
            f"the pads' range {sep_min * 1000:.1f} .. {sep_open * 1000:.1f} mm"
        )
    # close each pad until it touches (the distance along a straight closing motion is convex:
    # the first sign change on a fine grid, then bisection)
    touch = []
    for k in range(2):
        n = max(2, math.ceil(float(f_open[k] - f_lo[k]) / 0.002))
        grid = f_open[k] + (f_lo[k] - f_open[k]) * np.arange(n + 1) / n
        dist = [_pad_distance(s, q8, k, v) for v in grid]
        hit = next((i for i, v in enumerate(dist) if v <= 0), None)
        pad_name = _name(m, mujoco.mjtObj.mjOBJ_GEOM, s.pads[k])
        if hit is None:
            found.plain.append(f"{prefix} pad {pad_name!r} closes without touching the object")
            touch.append(None)
        elif hit == 0:
            touch.append(grid[0])  # already touching when open (the approach rule judges depth)
        else:
            a, b = grid[hit - 1], grid[hit]
            for _ in range(30):
                mid = (a + b) / 2
                a, b = (mid, b) if _pad_distance(s, q8, k, mid) > 0 else (a, mid)
            touch.append(a)
    if None in touch:
        closed = f_lo.copy()
    else:
        first = int(np.argmax(touch))
        # the coupled pads close together: when the first touches, the other is 2 x offset away
        # and the first pushes the object by the offset until the other touches
        offset = (touch[first] - touch[1 - first]) / 2
        if offset > offset_tol:
            found.plain.append(
                f"{prefix} the object sits {offset * 1000:.1f} mm off the pads' centre line "
                f"(> {offset_tol * 1000:g} mm): "
                f"{_name(m, mujoco.mjtObj.mjOBJ_GEOM, s.pads[first])!r} touches first and "
                "would push it"
            )
        closed = np.full(2, max(touch)) if np.allclose(f_open[0], f_open[1]) else np.array(touch)
    # the closing sweep: pads hit nothing but the object
    _sweep(s, q8, f_open, closed, None, "closing", tg, resolution, found)
    # no non-pad robot geom inside the object at the closed grasp
    s.set(q8, closed)
    mujoco.mj_collision(m, d)
    for g1, g2, dist in _contacts(d):
        for a, b in ((g1, g2), (g2, g1)):
            if s.robot_geom[a] and not s.pad_geom[a] and s.obj_geom[b] and -dist > tol:
                found.add(
                    ("grasp-hand", a),
                    f"grasp: robot geom {_name(m, mujoco.mjtObj.mjOBJ_GEOM, a)!r} penetrates "
                    f"{_name(m, mujoco.mjtObj.mjOBJ_GEOM, b)!r} at the grasp",
                    tg,
                    -dist,
                    "mm",
                )
    return closed


def _pad_separation(s: CheckedScene, palm_r, palm_p, left: int, right: int) -> float:
    m, d = s.m, s.d
    y = palm_r[:, 1]
    inner = []
    for k, sign in ((left, -1), (right, 1)):
        g = s.pads[k]
        inner.append(y @ (d.geom_xpos[g] - palm_p) + sign * _support_extent(m, d, g, y))
    return max(0.0, inner[0] - inner[1])


def _check_place(
    s,
    obj_name,
    place_pos,
    release_pose,
    up_local,
    tr,
    tilt_limit_deg,
    place_tolerance,
    tol,
    gap,
    found,
) -> None:
    m, d = s.m, s.d
    pos, rot = release_pose
    s.set(s.qpos_start[s.plan_qadr], s.finger_open, (pos, _quat_of(rot)))
    prefix = f"place: at t={tr:.3f} s"
    err = float(np.linalg.norm(d.xpos[s.obj] - place_pos))
    if err > place_tolerance:
        found.plain.append(
            f"{prefix} the object's centre is {err * 1000:.1f} mm from place_pos "
            f"(> {place_tolerance * 1000:g} mm)"
        )
    tilt = math.degrees(math.acos(np.clip((rot @ up_local)[2], -1.0, 1.0)))
    if tilt > tilt_limit_deg:
        found.plain.append(
            f"{prefix} the object is tilted {tilt:.1f} deg (> {tilt_limit_deg:g} deg)"
        )
    z = np.array([0.0, 0.0, 1.0])
    bottom = min(d.geom_xpos[g][2] - _support_extent(m, d, g, z) for g in s.obj_geoms)
    com = d.xipos[s.obj]
    supported = []
    fromto = np.zeros(6)
    for g in np.flatnonzero(s.static_geom):
        gname = _name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g))
        for og in s.obj_geoms:
            dist = mujoco.mj_geomDistance(m, d, int(og), int(g), gap + 0.01, fromto)
            if dist < -tol:
                found.plain.append(
                    f"{prefix} the object penetrates {gname!r} by {-dist * 1000:.1f} mm "
                    f"(> {tol * 1000:g} mm)"
                )
            if dist <= gap and fromto[5] <= com[2] and fromto[2] <= bottom + gap + tol:
                supported.append(int(g))  # (a support penetrated too deep fails above)
    if not supported:
        found.plain.append(
            f"{prefix} the object's bottom (z={bottom:.4f}) rests on no support within "
            f"{gap * 1000:g} mm"
        )
        return
    for g in supported:
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            return
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            rot_g = d.geom_xmat[g].reshape(3, 3)
            local = rot_g.T @ (com - d.geom_xpos[g])
            up = int(np.argmax(np.abs(rot_g[2])))
            others = [i for i in range(3) if i != up]
            if all(abs(local[i]) <= m.geom_size[g][i] for i in others):
                return
        else:
            return  # other shapes: the contact alone counts
    names = ", ".join(repr(_name(m, mujoco.mjtObj.mjOBJ_GEOM, g)) for g in supported)
    found.plain.append(f"{prefix} the object's centre of mass is not above its support ({names})")
