"""MuJoCo's check of a planned trajectory on the real geometry (not the sphere model).

``verify_trajectory(task, waypoints, pick_waypoint, place_waypoint, grasp)`` checks the palm
poses at the pick and place waypoints (1 mm, 0.01 rad), the joint limits, and every contact
along the waypoints and their straight-line interpolation, sampled so finely that no point of the
robot or of the carried object moves more than ``resolution`` between two samples. Which
contacts are intended is the task's ``ContactRules`` (``jaxplan.contacts``), the same rule that
built the problem. With ``clearance`` > 0 every pair that may not touch must also be at least
that far apart (the exact counterpart of the sphere model's margin, for seeds that the
conservative spheres leave short of it: ``VerificationConfig.fallback_clearance``).
"""

from __future__ import annotations

import copy
import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np

from .contacts import Allowed
from .grasps import Grasp
from .kinematics import joint_values, mat_to_quat
from .task import Task

POSITION_TOLERANCE = 1e-3
"""Largest palm position error at a pose waypoint [m]."""
ROTATION_TOLERANCE = 1e-2
"""Largest palm rotation error at a pose waypoint [rad]."""
PENETRATION_TOLERANCE = 0.002
"""Deepest an intended contact of the robot with the pick object may be [m]: a touch of the
hand is intended, a palm or finger inside the object is not (it would break the hand or push
the object)."""
REACH_RADIUS = 1.4
"""Farthest any point of the robot (carried object included) gets from the base's vertical
axis and from the arm's joint axes [m]; it bounds how far a point moves per radian."""


@dataclasses.dataclass(frozen=True)
class Verification:
    """The outcome of ``verify_trajectory``."""

    ok: bool
    """Every check passed."""
    problems: tuple[str, ...]
    """What failed (at most 10 lines), empty if ``ok``."""
    pose_errors: dict[str, tuple[float, float]]
    """``pick``/``place`` -> palm position [m] and rotation [rad] error."""
    worst_contact: tuple[str, str, float] | None
    """The deepest disallowed contact found: geom names and distance [m] (negative)."""


def rotation_angle(rot: np.ndarray) -> float:
    """The angle of a rotation matrix [rad], 0 to pi: through its quaternion (``mat_to_quat``,
    MuJoCo's), ``2 atan2(|v|, |w|)``, precise near 0 and near pi alike."""
    quat = mat_to_quat(np.ascontiguousarray(rot))
    return float(2.0 * np.arctan2(np.linalg.norm(quat[1:]), abs(quat[0])))


def samples_for(q_a: np.ndarray, q_b: np.ndarray, resolution: float) -> int:
    """Samples on the straight segment q_a -> q_b so that no point moves more than
    ``resolution`` between two: base translation plus lift (times 1.5: the torso follows at
    half speed) plus reach times the rotation of the yaw and arm joints."""
    step = np.abs(np.asarray(q_b) - np.asarray(q_a))
    bound = step[0] + step[1] + 1.5 * step[3] + REACH_RADIUS * (step[2] + np.sum(step[4:]))
    return max(2, int(np.ceil(bound / resolution)))


class ContactChecker:
    """A task's model resolved once for kinematic checks: ids, masks, one ``MjData``. With
    ``clearance`` > 0 a copy of the model whose geoms report contacts up to that far apart."""

    def __init__(self, task: Task, clearance: float = 0.0):
        scene = task.scene
        model = scene.model
        if clearance > 0.0:
            model = copy.deepcopy(model)
            model.geom_margin[:] = np.maximum(model.geom_margin, clearance)
            model.pair_margin[:] = np.maximum(model.pair_margin, clearance)  # explicit <pair>s
        self.scene, self.model, self.robot = scene, model, scene.robot
        self.clearance = float(clearance)
        self.data = mujoco.MjData(model)
        self.adr = self.robot.qpos_addresses(model)
        obj_body = model.body(task.pick_object).id
        self.obj_adr = model.jnt_qposadr[model.body_jntadr[obj_body]]
        self.palm = model.body("hand_palm_link").id
        robot_bodies = [model.body(n).id for n in self.robot.body_names]
        hand_bodies = [model.body(n).id for n in task.contacts.hand_links]
        self.robot_geom = np.isin(model.geom_bodyid, robot_bodies)
        self.hand_geom = np.isin(model.geom_bodyid, hand_bodies)
        self.obj_geom = model.geom_bodyid == obj_body
        self.pick_support = model.geom(task.pick_support).id
        self.place_support = model.geom(task.place_support).id
        self._rule_tables: dict = {}

    def set_state(self, joints: np.ndarray, palm_T_object=None) -> None:
        """The start state with the robot's joints at ``joints`` (``robot.joint_names`` order)
        and the object in the palm if given; kinematics and collision detection only."""
        model, data = self.model, self.data
        data.qpos[:] = self.scene.qpos_start
        data.qpos[self.adr] = joints
        if palm_T_object is not None:
            mujoco.mj_kinematics(model, data)
            p_palm, r_palm = data.xpos[self.palm], data.xmat[self.palm].reshape(3, 3)
            p, r = palm_T_object
            data.qpos[self.obj_adr : self.obj_adr + 3] = p_palm + r_palm @ p
            data.qpos[self.obj_adr + 3 : self.obj_adr + 7] = mat_to_quat(r_palm @ r)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)

    def object_distance(self, geom: int) -> float:
        """Distance from the pick object to ``geom`` in the current state [m], capped at 1 m."""
        return min(
            mujoco.mj_geomDistance(self.model, self.data, int(g), geom, 1.0, None)
            for g in np.flatnonzero(self.obj_geom)
        )

    def carried_tilt_deg(self, grasp: Grasp) -> float:
        """Tilt of the carried object's start-vertical axis from the vertical in the current
        state [deg] (the palm frame keeps the world's up of the grasp)."""
        palm_rot = self.data.xmat[self.palm].reshape(3, 3)
        up = palm_rot @ (np.asarray(grasp.pick_rot).T @ np.array([0.0, 0.0, 1.0]))
        return float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))

    def tilt_problem(self, grasp: Grasp, limit_deg: float, where: str, problems: list) -> bool:
        """Whether the carried object is tilted beyond ``limit_deg`` in the current state; if
        so, the problem (``where`` it happened) is added to ``problems``."""
        tilt = self.carried_tilt_deg(grasp)
        if tilt <= limit_deg + 1e-6:
            return False
        problems.append(f"carried object tilted {tilt:.1f} deg > {limit_deg:g} {where}")
        return True

    def allowed_partners(self, allowed) -> np.ndarray:
        """Geoms the pick object may touch under ``contacts.Allowed``."""
        partner = np.zeros(self.model.ngeom, bool)
        if allowed.hand_object:
            partner |= self.hand_geom
        if allowed.object_rests:
            partner |= ~self.robot_geom
        if allowed.pick_support:
            partner[self.pick_support] = True
        if allowed.place_support:
            partner[self.place_support] = True
        return partner

    def worst_disallowed(
        self, allowed_partner: np.ndarray, carrying: bool = False
    ) -> tuple[str, str, float] | None:
        """The deepest contact of the current state that the rule does not allow (a contact:
        closer than the checker's ``clearance``, 0: touching). An allowed
        contact of the robot with the object, and while ``carrying`` any allowed contact of the
        object (its supports at lift-off and set-down), is one no deeper than
        ``PENETRATION_TOLERANCE``: a carried object pressed into the table is pushed through
        the fingers or tips over, not lifted."""
        data, n = self.data, self.data.ncon
        if n == 0:
            return None
        g1, g2 = data.contact.geom1[:n], data.contact.geom2[:n]
        dist = data.contact.dist[:n]
        never, if_deep = self._disallowed_pairs(allowed_partner, carrying)
        bad = (never[g1, g2] | (if_deep[g1, g2] & (dist < -PENETRATION_TOLERANCE))) & (
            dist < self.clearance
        )
        if not bad.any():
            return None
        bad = np.flatnonzero(bad)
        c = bad[np.argmin(dist[bad])]
        return (self.model.geom(g1[c]).name, self.model.geom(g2[c]).name, float(dist[c]))

    def _disallowed_pairs(
        self, allowed_partner: np.ndarray, carrying: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """``worst_disallowed``'s rule as two (ngeom, ngeom) tables of geom pairs (built once
        per rule; the rule is looked up at every sample of a trajectory): the pairs whose
        contact is never allowed (a robot or object geom with a partner the rule does not
        allow), and the allowed ones that are disallowed deeper than ``PENETRATION_TOLERANCE``
        (every allowed object contact while ``carrying``, else those with the robot)."""
        key = (np.asarray(allowed_partner, bool).tobytes(), bool(carrying))
        if key not in self._rule_tables:
            robot, obj = self.robot_geom, self.obj_geom
            involved = robot[:, None] | robot[None] | obj[:, None] | obj[None]
            ngeom = len(robot)
            g1, g2 = np.meshgrid(np.arange(ngeom), np.arange(ngeom), indexing="ij")
            partner = np.where(obj[g1], g2, np.where(obj[g2], g1, -1))
            intended = (partner >= 0) & allowed_partner[np.maximum(partner, 0)]
            by_robot = robot[g1] | robot[g2]
            shallow_only = intended & (True if carrying else by_robot)
            self._rule_tables[key] = (involved & ~intended, involved & shallow_only)
        return self._rule_tables[key]


def verify_trajectory(
    task: Task,
    waypoints: np.ndarray,
    pick_waypoint: int,
    place_waypoint: int | None,
    grasp: Grasp,
    resolution: float = 0.005,
    tilt_limit_deg: float = 15.0,
    clearance: float = 0.0,
) -> Verification:
    """Check a trajectory (T + 1, 8), start included, with MuJoCo on the real geometry of
    ``task`` (see the module docstring); the carried object's tilt from its start-vertical axis
    stays within ``tilt_limit_deg`` at every sample. ``place_waypoint=None`` checks a pick plan
    alone (it ends at the pick). ``clearance`` [m]: how far apart every pair that may not
    touch must be (0: not touching); a closer one is reported as a contact at its distance."""
    check = ContactChecker(task, clearance)
    robot = check.robot
    problems: list[str] = []
    lower, upper = np.asarray(robot.q_lower), np.asarray(robot.q_upper)
    if np.any(waypoints < lower - 1e-9) or np.any(waypoints > upper + 1e-9):
        problems.append("joint limits exceeded")
    T = waypoints.shape[0] - 1
    # robot joint values are affine in q (couplings are linear): interpolate them directly
    waypoint_joints = np.asarray(joint_values(robot, jnp.asarray(waypoints)))
    pose_errors = {}
    targets = [("pick", pick_waypoint, grasp.pick_pos, grasp.pick_rot)]
    if place_waypoint is not None:
        targets.append(("place", place_waypoint, grasp.place_pos, grasp.place_rot))
    for label, t, pos, rot in targets:
        check.set_state(waypoint_joints[t])
        palm_pos = check.data.xpos[check.palm]
        palm_rot = check.data.xmat[check.palm].reshape(3, 3)
        err_p = float(np.linalg.norm(palm_pos - pos))
        err_r = rotation_angle(rot.T @ palm_rot)
        pose_errors[label] = (err_p, err_r)
        if err_p > POSITION_TOLERANCE or err_r > ROTATION_TOLERANCE:
            problems.append(f"{label} pose error {err_p * 1e3:.2f} mm, {err_r:.4f} rad")
    worst, tilted = None, False
    for seg in range(T):
        samples = samples_for(waypoints[seg], waypoints[seg + 1], resolution)
        alpha = np.arange(samples + (seg == T - 1))[:, None] / samples
        joints = (1 - alpha) * waypoint_joints[seg] + alpha * waypoint_joints[seg + 1]
        allowed = task.contacts.at(seg, seg + 1, pick_waypoint, place_waypoint)
        allowed_partner = check.allowed_partners(allowed)
        for k in range(len(joints)):
            check.set_state(joints[k], grasp.palm_T_object if allowed.carrying else None)
            if allowed.carrying and not tilted:
                tilted = check.tilt_problem(grasp, tilt_limit_deg, f"on segment {seg}", problems)
            contact = check.worst_disallowed(allowed_partner, allowed.carrying)
            if contact is None:
                continue
            if worst is None or contact[2] < worst[2]:
                worst = contact
            problems.append(
                f"contact {contact[0]} / {contact[1]} ({round(contact[2], 4)} m) on segment {seg}"
            )
            break
    return Verification(
        ok=not problems,
        problems=tuple(problems[:10]),
        pose_errors=pose_errors,
        worst_contact=worst,
    )


def verify_execution(
    task: Task,
    q_ref: np.ndarray,
    rate: float,
    close_tick: int,
    release_tick: int,
    pick_support_until: float,
    place_support_from: float,
    grasp: Grasp,
    resolution: float = 0.005,
    tilt_limit_deg: float = 15.0,
) -> Verification:
    """Check the trajectory that is executed (the timed reference at the control ticks,
    ``q_ref`` (N, 8), as ``jaxplan.execution`` builds it) with MuJoCo on the real geometry, up
    to the release: joint limits at every tick, and contacts along the ticks and the straight
    lines between them (sampled to ``resolution``), under the same contact rule in time as the
    simulation: the object is carried from ``close_tick`` on, may touch its pick support until
    ``pick_support_until`` [s] and only until it first lifts off (gets farther from it than
    ``PENETRATION_TOLERANCE``: set down on the table again, it would be dragged over it), and
    the place support from ``place_support_from`` [s] and only from its last approach on (the
    last time it was farther than that). The spline
    between the waypoints is not their straight interpolation, which ``verify_trajectory``
    checks: a corner it cuts is found here. The carried object's tilt stays within
    ``tilt_limit_deg`` at every tick."""
    check = ContactChecker(task)
    robot = check.robot
    q = np.asarray(q_ref, dtype=float)[: int(release_tick) + 1]
    problems: list[str] = []
    lower, upper = np.asarray(robot.q_lower), np.asarray(robot.q_upper)
    below, above = q < lower - 1e-9, q > upper + 1e-9
    if np.any(below | above):
        k, j = np.argwhere(below | above)[0]
        problems.append(
            f"timed trajectory leaves the limits of {robot.planning_joint_names[j]} "
            f"({q[k, j]:.4f}, range {lower[j]:.3f} .. {upper[j]:.3f}) at {k / rate:.2f} s"
        )
    joints = np.asarray(joint_values(robot, jnp.asarray(q)))
    worst, tilted = None, False
    partners = {}
    lifted, place_touches, last_away = False, [], -1.0
    for k in range(len(q) - 1):
        t = k / rate
        carrying = k >= close_tick
        allowed = Allowed(
            carrying=carrying,
            hand_object=True,
            object_rests=not carrying,
            pick_support=carrying and t <= pick_support_until and not lifted,
            place_support=carrying and t >= place_support_from,
        )
        if allowed not in partners:
            partners[allowed] = check.allowed_partners(allowed)
        samples = samples_for(q[k], q[k + 1], resolution)
        for alpha in np.arange(samples) / samples:
            check.set_state(
                (1 - alpha) * joints[k] + alpha * joints[k + 1],
                grasp.palm_T_object if carrying else None,
            )
            if carrying and alpha == 0:
                if not tilted:
                    where = f"at {t:.2f} s (timed trajectory)"
                    tilted = check.tilt_problem(grasp, tilt_limit_deg, where, problems)
                if not lifted and check.object_distance(check.pick_support) > PENETRATION_TOLERANCE:
                    lifted = True
                if allowed.place_support:
                    gap = check.object_distance(check.place_support)
                    if gap > PENETRATION_TOLERANCE:
                        last_away = t
                    elif gap < 0.0:
                        place_touches.append((t, gap))
            contact = check.worst_disallowed(partners[allowed], carrying)
            if contact is not None:
                break
        if contact is None:
            continue
        if worst is None or contact[2] < worst[2]:
            worst = contact
        problems.append(
            f"timed trajectory: contact {contact[0]} / {contact[1]} ({round(contact[2], 4)} m) "
            f"at {t:.2f} s"
        )
        if len(problems) >= 10:
            break
    early = [(t, gap) for t, gap in place_touches if t < last_away]
    if early:
        t, gap = min(early, key=lambda x: x[1])
        problems.append(
            f"timed trajectory: the object touches its place support ({round(gap, 4)} m) at "
            f"{t:.2f} s, before its last approach to it ({last_away:.2f} s)"
        )
    return Verification(
        ok=not problems, problems=tuple(problems[:10]), pose_errors={}, worst_contact=worst
    )
