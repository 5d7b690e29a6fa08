"""Randomised pick-and-place tasks: the built-in scene with its robot, furniture and objects moved.

Two generators, each reproducible from a seed:

- ``random_scene(seed)`` draws a task the way the benchmarks and experiments so far need many of
  them: the pick object at a random position and yaw on the reachable front half of the table, the
  other groceries scattered on the table without overlapping (and never between the robot and the
  pick object's front face), and the shelf shifted along the wall. Only the compiled model's body
  positions and the start ``qpos`` of the free objects differ from the base scene. Results so far
  were measured on this distribution: it stays as it is.
- ``varied_scene(seed)`` (``varied_task`` for the details) draws harder tasks: the robot's start
  pose (base x, y and any yaw), the table's and the shelf's pose on the floor (the shelf on either
  side of the robot), which grocery is picked (scattered anywhere on the moved table top) and which
  rack it goes to. Every draw is checked for solvability and rejected with a reason when it is not
  (``REASONS``); the generator then draws again, deterministically from the seed. A task is kept
  only when one grasp of ``jaxplan.grasps`` has collision-free robot configurations (MuJoCo, exact
  geometry, ``VariedRanges.clearance``) at its pick, pre-grasp, place and pre-place poses.

Both share the base scene's file and robot; the compiled model is copied and changed.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
from collections.abc import Iterator

import mujoco
import numpy as np

from .assets import PLANNING_JOINTS
from .errors import ConfigurationError, SceneError
from .grasps import PRE_PLACE_LIFT, Grasp, default_hand, grasp_candidates
from .kinematics import mat_to_quat, yaw_quat
from .scene import Scene, default_scene


@dataclasses.dataclass(frozen=True)
class ScenarioRanges:
    """Ranges of the randomisation (world frame of the built-in scene, metres and radians)."""

    pick_x: tuple[float, float] = (0.72, 0.84)
    """Pick object centre x (the table top spans 0.65-1.05; the robot stands at x = 0)."""
    pick_y: tuple[float, float] = (-0.25, 0.25)
    pick_yaw: tuple[float, float] = (-0.6, 0.6)
    """Pick object yaw about the vertical [rad] (0: its narrow side faces the robot)."""
    object_x: tuple[float, float] = (0.72, 1.0)
    object_y: tuple[float, float] = (-0.5, 0.5)
    shelf_dx: tuple[float, float] = (-0.15, 0.15)
    """Shift of the shelf along the wall [m]."""
    shelf_dy: tuple[float, float] = (-0.05, 0.10)
    """Shift of the shelf away from / towards the robot [m]."""
    gap: float = 0.04
    """Smallest gap between two objects' bounding circles [m]."""


def _footprint_radius(model: mujoco.MjModel, body: int) -> float:
    """Radius of the smallest vertical cylinder about the body origin that holds its geoms."""
    radius = 0.0
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == body:
            size = model.geom_size[g]
            radius = max(
                radius, float(np.hypot(size[0], size[1])) + float(np.hypot(*model.geom_pos[g][:2]))
            )
    return radius


def random_scene(
    seed: int, base: Scene | None = None, ranges: ScenarioRanges | None = None
) -> Scene:
    """A randomised copy of ``base`` (default: the built-in scene), reproducible from ``seed``.

    Objects keep their height (they stand on the table as in the base scene); only x, y and yaw
    change. Raises ConfigurationError if the objects cannot be placed without overlap."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigurationError(f"seed must be a non-negative integer; got {seed!r}")
    base = base or default_scene()
    ranges = ranges or ScenarioRanges()
    rng = np.random.default_rng(int(seed))
    model = copy.deepcopy(base.model)
    qpos = base.qpos_start.copy()

    shelf = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "shelf")
    if shelf >= 0:
        model.body_pos[shelf, 0] += rng.uniform(*ranges.shelf_dx)
        model.body_pos[shelf, 1] += rng.uniform(*ranges.shelf_dy)

    placed: list[tuple[np.ndarray, float]] = []
    names = [base.pick_object] + [n for n in base.object_names() if n != base.pick_object]
    for name in names:
        body = model.body(name).id
        adr = model.jnt_qposadr[model.body_jntadr[body]]
        radius = _footprint_radius(model, body)
        for _ in range(1000):
            if name == base.pick_object:
                xy = np.array([rng.uniform(*ranges.pick_x), rng.uniform(*ranges.pick_y)])
                yaw = rng.uniform(*ranges.pick_yaw)
            else:
                xy = np.array([rng.uniform(*ranges.object_x), rng.uniform(*ranges.object_y)])
                yaw = rng.uniform(-np.pi, np.pi)
                pick_xy, pick_r = placed[0]
                # keep the corridor in front of the pick object free (the hand comes from -x)
                if xy[0] < pick_xy[0] and abs(xy[1] - pick_xy[1]) < radius + pick_r + ranges.gap:
                    continue
            if all(np.linalg.norm(xy - p) >= radius + r + ranges.gap for p, r in placed):
                break
        else:
            raise ConfigurationError(f"could not place {name!r} without overlap (seed {seed})")
        placed.append((xy, radius))
        qpos[adr : adr + 2] = xy
        qpos[adr + 3 : adr + 7] = yaw_quat(yaw)
    return dataclasses.replace(base, model=model, qpos_start=qpos)


# =============================================================================== varied_scene

PLACE_GAP = 0.001
"""Height of the placed object's bottom above its board [m] (as ``perception.place_pose``)."""
TABLE_BODY = "table"
"""The body whose highest box is the table top the groceries stand on."""
HAND_ROOT = "wrist_roll_link"
"""The body whose subtree is the hand (wrist, palm, fingers): it may touch the object it holds."""

REASONS: dict[str, str] = {
    "layout": "the table's and the shelf's footprints come closer than furniture_gap",
    "start": "the robot's start footprint (the circle about the base that holds the robot in its "
    "start posture) comes closer than start_gap to the table or the shelf, or MuJoCo finds a robot "
    "geom within start_gap of a non-robot geom at the start state",
    "objects": "the groceries do not fit on the table top without overlap",
    "start_state": "the compiled model is inconsistent: a contact at the start state other than a "
    "grocery resting on the table top, or the place target outside its rack",
    "grasp": "no grasp of jaxplan.grasps fits the pick object (its width across the open pads "
    "with clearance, its depth along the approach, the hand above the support)",
    "rack_clearance": "for every grasp, the object or the open hand at the pre-place pose (the "
    "object lifted above its board to enter the rack) would come closer than clearance to the "
    "board above",
    "reach": "for every grasp, no arm configuration within the joint limits (arm_roll 0) puts the "
    "palm at the pick pose ahead of the base's front, or at the place pose with the base's front "
    "clearance outside the shelf's front face (side grasps; top grasps: ahead of the base's front)",
    "place_blocked": "the object at the place target, as every grasp holds it, comes within "
    "PLACE_GAP / 2 of a geom (the rack's free space is not clear)",
    "pick_unreachable": "no grasp has collision-free robot configurations (clearance) at both its "
    "pre-grasp and its pick pose: no free floor in front of the object, or the arm meets the table "
    "or other objects",
    "place_unreachable": "no grasp that can pick has collision-free configurations at both its "
    "pre-place and its place pose with the object in the hand: no free floor in front of the "
    "shelf, or the arm or the object meets the shelf",
}
"""Why a draw of ``varied_task`` is rejected, in the order the rules are applied."""


@dataclasses.dataclass(frozen=True)
class VariedRanges:
    """Ranges of ``varied_task`` (world frame of the base scene: the robot's nominal place at the
    origin facing +x, the table ahead, the shelf to the left; metres and radians)."""

    start_x: tuple[float, float] = (-0.3, 0.3)
    """Robot base x at the start [m]."""
    start_y: tuple[float, float] = (-0.4, 0.4)
    """Robot base y at the start [m]."""
    start_yaw: tuple[float, float] = (-math.pi, math.pi)
    """Start yaw, added to the heading from the robot towards the table's centre [rad]."""
    table_x: tuple[float, float] = (0.8, 1.1)
    """Table centre x [m] (base scene: 0.85)."""
    table_y: tuple[float, float] = (-0.3, 0.3)
    """Table centre y [m] (base scene: 0)."""
    table_yaw: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    """Table yaw about the vertical, added to the base scene's [rad] (0: long side facing -x)."""
    shelf_x: tuple[float, float] = (-0.1, 0.8)
    """Shelf centre x [m] (base scene: 0.35)."""
    shelf_y: tuple[float, float] = (1.05, 1.4)
    """Shelf centre distance from the line y = 0 [m] (base scene: 1.15, on the left)."""
    shelf_yaw: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    """Shelf yaw about the vertical, added to the base scene's [rad] (0: open towards y = 0)."""
    shelf_sides: tuple[int, ...] = (1, -1)
    """Sides the shelf may stand on: 1 the base scene's (+y), -1 mirrored (-y, turned by pi)."""
    pick_objects: tuple[str, ...] | None = None
    """Groceries that may be picked (None: every free body of the base scene)."""
    racks: tuple[int, ...] | None = None
    """Racks that may be the place target, 0 the lowest (None: every rack of the shelf)."""
    object_edge: float = 0.02
    """Smallest distance from an object's bounding circle to the table top's edge [m]."""
    object_gap: float = 0.04
    """Smallest gap between two objects' bounding circles [m]."""
    furniture_gap: float = 0.10
    """Smallest gap between the table's and the shelf's footprints [m]."""
    start_gap: float = 0.05
    """Smallest gap between the robot at its start and the furniture and objects [m]."""
    clearance: float = 0.01
    """Smallest gap between the robot (exact geometry) and the scene at the solvability witnesses'
    configurations, and between the hand or the lifted object and the board above [m]."""
    max_draws: int = 100
    """Draws per seed before ``NoSolvableTaskError``."""


@dataclasses.dataclass(frozen=True)
class Rejection:
    """One rejected draw of ``varied_task``."""

    draw: int
    """Index of the draw (the random stream of a draw is ``default_rng([seed, draw])``)."""
    reason: str
    """A key of ``REASONS``."""
    detail: str
    """What failed, in words (names and numbers)."""


@dataclasses.dataclass(frozen=True)
class Witness:
    """Why a task is solvable: one grasp and collision-free robot configurations at its poses."""

    grasp: Grasp
    """The grasp (``jaxplan.grasps.grasp_candidates`` of the task)."""
    qpos: dict[str, np.ndarray]
    """Full ``qpos`` at ``"pre_pick"``, ``"pick"``, ``"pre_place"`` and ``"place"``: the robot
    with the palm at that pose of the grasp (fingers open), the object on the table at the first
    two and in the hand at the last two, shape (nq,) each."""


@dataclasses.dataclass(frozen=True)
class VariedTask:
    """A solvable task of ``varied_task`` and how it was drawn."""

    scene: Scene
    """The task."""
    seed: int
    """The seed it was drawn from."""
    rack: int
    """The rack of the place target, 0 the lowest."""
    rejections: tuple[Rejection, ...]
    """The draws rejected before it, in order; ``len(rejections)`` is the kept draw's index."""
    witness: Witness
    """A grasp and configurations that show the task can be done."""


class NoSolvableTaskError(ConfigurationError):
    """``varied_task`` found no solvable task in ``max_draws`` draws; ``rejections`` lists why."""

    def __init__(self, seed: int, rejections: list[Rejection]):
        self.seed, self.rejections = seed, tuple(rejections)
        counts: dict[str, int] = {}
        for r in rejections:
            counts[r.reason] = counts.get(r.reason, 0) + 1
        summary = ", ".join(f"{k} x{n}" for k, n in counts.items())
        last = rejections[-1].detail if rejections else ""
        super().__init__(
            f"no solvable task in {len(rejections)} draws for seed {seed}: {summary}; "
            f"last: {last}. Widen the ranges (VariedRanges) or allow other racks or objects"
        )


# ----------------------------------------------------------------------- planar geometry


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _quat_yaw(quat: np.ndarray) -> float:
    """Yaw of a rotation about the vertical (wxyz quaternion)."""
    return 2.0 * math.atan2(float(quat[3]), float(quat[0]))


@dataclasses.dataclass(frozen=True)
class _Rect:
    """An oriented rectangle on the floor."""

    center: np.ndarray
    """(2,) world xy [m]."""
    axes: np.ndarray
    """(2, 2) its axes (columns) in the world."""
    half: np.ndarray
    """(2,) half extents along them [m]."""

    def distance(self, point: np.ndarray) -> float:
        """Distance from a point to the rectangle (0 inside) [m]."""
        local = np.abs(self.axes.T @ (point - self.center))
        return float(np.linalg.norm(np.maximum(local - self.half, 0.0)))


def _apart(a: _Rect, b: _Rect, gap: float) -> bool:
    """Whether two rectangles are more than ``gap`` apart along one of their axes (a separating
    axis; a gap only along a diagonal counts as too close, which is conservative)."""
    d = b.center - a.center
    for axis in np.column_stack([a.axes, b.axes]).T:
        ra = float(np.abs(a.axes.T @ axis) @ a.half)
        rb = float(np.abs(b.axes.T @ axis) @ b.half)
        if abs(float(d @ axis)) > ra + rb + gap:
            return True
    return False


def _geom_box(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """A geom's axis-aligned bounds in its body frame: (lo, hi), each (3,)."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    rot = rot.reshape(3, 3)
    center = model.geom_pos[g] + rot @ model.geom_aabb[g, :3]
    half = np.abs(rot) @ model.geom_aabb[g, 3:]
    return center - half, center + half


def _body_box(model: mujoco.MjModel, body: int) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of a body's collision geoms in its frame."""
    boxes = [
        _geom_box(model, g)
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]
    if not boxes:
        raise SceneError(f"body {model.body(body).name!r} has no collision geoms")
    return np.min([lo for lo, _ in boxes], axis=0), np.max([hi for _, hi in boxes], axis=0)


def _body_rect(box: tuple[np.ndarray, np.ndarray], xy: np.ndarray, yaw: float) -> _Rect:
    lo, hi = box
    rot = _rot2(yaw)
    return _Rect(xy + rot @ (0.5 * (lo + hi))[:2], rot, 0.5 * (hi - lo)[:2])


# ----------------------------------------------------------------------- the base scene


@dataclasses.dataclass(frozen=True)
class _Rack:
    """The free space above one shelf board, in the shelf's frame."""

    bottom: float
    """Top face of its board [m]."""
    top: float
    """Underside of the board above [m]."""
    center: np.ndarray
    """(2,) xy of the board's centre [m]."""
    half: np.ndarray
    """(2,) half extents of the board in xy [m]."""


def _racks(model: mujoco.MjModel, shelf: int) -> list[_Rack]:
    """The shelf's racks, lowest first: the spaces between consecutive horizontal boards (box
    geoms of the shelf body thinner vertically than across)."""
    boards = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == shelf and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            lo, hi = _geom_box(model, g)
            half = 0.5 * (hi - lo)
            if half[2] < 0.5 * min(half[0], half[1]):
                boards.append((lo, hi))
    boards.sort(key=lambda b: float(b[0][2]))
    return [
        _Rack(float(hi[2]), float(above[0][2]), 0.5 * (lo + hi)[:2], 0.5 * (hi - lo)[:2])
        for (lo, hi), above in itertools.pairwise(boards)
    ]


def _subtree(model: mujoco.MjModel, root: int) -> set[int]:
    bodies = {root}
    for b in range(root + 1, model.nbody):
        if model.body_parentid[b] in bodies:
            bodies.add(b)
    return bodies


def _qpos_adr(model: mujoco.MjModel, joint: str) -> int:
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    if j < 0:
        raise SceneError(f"the robot has no joint {joint!r}")
    return int(model.jnt_qposadr[j])


@dataclasses.dataclass(frozen=True)
class _Arm:
    """The HSR's arm as a planar chain in the base's x-z plane (arm_roll held at 0), read from the
    model: palm = S + lift z + Ry(phi) U + Ry(beta) Rz(rho) P, with phi = -arm_flex the forward
    lean, beta = phi - wrist_flex the palm's pitch (0: approach up, pi/2: forward, pi: down) and
    rho = wrist_roll; the palm's orientation is Rz(yaw) Ry(beta) Rz(rho) Rz(pi)."""

    adr: dict[str, int]
    """qpos address of each planning joint and of the torso."""
    shoulder: np.ndarray
    """S: the arm_flex joint in the base frame at lift 0 [m]."""
    upper: np.ndarray
    """U: the wrist in the arm_flex frame [m]."""
    palm: np.ndarray
    """P: the palm in the wrist_roll frame [m]."""
    limits: dict[str, tuple[float, float]]
    """Ranges of arm_lift, arm_flex, wrist_flex and wrist_roll."""
    torso_coef: float
    """torso_lift = torso_coef * arm_lift (the model's joint equality)."""
    front: float
    """Forward extent of the base housing from the base centre [m]."""

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> _Arm:
        body = {
            n: model.body(n)
            for n in (
                "arm_lift_link",
                "arm_flex_link",
                "arm_roll_link",
                "wrist_flex_link",
                "wrist_roll_link",
                "hand_palm_link",
            )
        }
        axes = {n: model.jnt_axis[model.joint(n).id] for n in PLANNING_JOINTS[3:]}
        want = {
            "arm_lift_joint": (0, 0, 1),
            "arm_flex_joint": (0, -1, 0),
            "arm_roll_joint": (0, 0, 1),
            "wrist_flex_joint": (0, -1, 0),
            "wrist_roll_joint": (0, 0, 1),
        }
        rotated = [
            n for n, b in body.items() if n != "hand_palm_link" and abs(b.quat[0]) < 1 - 1e-9
        ]
        rotated += ["wrist_roll_link"] if np.any(body["wrist_roll_link"].pos != 0) else []
        palm_quat = body["hand_palm_link"].quat
        if (
            any(not np.allclose(axes[n], want[n]) for n in want)
            or rotated
            or not np.allclose(np.abs(palm_quat), [0, 0, 0, 1])
        ):
            raise SceneError(
                "varied_task's reach check needs the HSR's arm layout (hsr.xml): joint axes "
                f"{want}, unrotated arm bodies, the wrist roll at the wrist flex joint and the "
                "palm turned by pi about the wrist's z"
            )
        lift = model.joint("arm_lift_joint").id
        torso_coef = 0.0
        for e in range(model.neq):
            if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and model.eq_obj2id[e] == lift:
                if model.joint(model.eq_obj1id[e]).name == "torso_lift_joint":
                    torso_coef = float(model.eq_data[e, 1])
        base = int(model.jnt_bodyid[model.joint("base_x").id])
        front = float(_body_box(model, base)[1][0])
        return cls(
            adr={n: _qpos_adr(model, n) for n in (*PLANNING_JOINTS, "torso_lift_joint")},
            shoulder=body["arm_lift_link"].pos + body["arm_flex_link"].pos,
            upper=body["arm_roll_link"].pos + body["wrist_flex_link"].pos,
            palm=np.array(body["hand_palm_link"].pos),
            limits={
                n: tuple(float(v) for v in model.jnt_range[model.joint(n).id])
                for n in (
                    "arm_lift_joint",
                    "arm_flex_joint",
                    "wrist_flex_joint",
                    "wrist_roll_joint",
                )
            },
            torso_coef=torso_coef,
            front=front,
        )

    def palm_in_base(self, phi: float, beta: float, rho: float, lift: float) -> np.ndarray:
        """The palm's position in the base frame [m]."""
        return (
            self.shoulder
            + np.array([0.0, 0.0, lift])
            + _rot_y(phi) @ self.upper
            + _rot_y(beta) @ _rot_z(rho) @ self.palm
        )

    def solutions(
        self, pos: np.ndarray, rot: np.ndarray, yaws: list[float], reach: float, step: float = 0.1
    ) -> Iterator[dict[str, float]]:
        """Planning-joint values that put the palm at (pos, rot) (world) with the base facing one
        of ``yaws`` (ignored when the approach is horizontal: the base then faces along it), the
        palm at least ``reach`` ahead of the base centre, every joint within its limits."""
        beta = math.acos(float(np.clip(rot[2, 2], -1.0, 1.0)))
        horizontal = math.hypot(rot[0, 2], rot[1, 2])
        if horizontal > 1e-6:
            yaws = [math.atan2(rot[1, 2], rot[0, 2])]
        lo_lift, hi_lift = self.limits["arm_lift_joint"]
        lo_flex, hi_flex = self.limits["arm_flex_joint"]
        lo_w, hi_w = self.limits["wrist_flex_joint"]
        lo_r, hi_r = self.limits["wrist_roll_joint"]
        for yaw in yaws:
            # Rz(rho) Rz(pi) = Ry(beta)^T Rz(yaw)^T rot must be a turn about z
            m = _rot_y(beta).T @ _rot_z(yaw).T @ rot
            if abs(m[2, 2] - 1.0) > 1e-6:
                continue
            rho = math.atan2(m[1, 0], m[0, 0]) - math.pi
            rho = next(
                (r for r in (rho + k * 2 * math.pi for k in (-1, 0, 1, 2)) if lo_r <= r <= hi_r),
                None,
            )
            if rho is None:
                continue
            for phi in np.arange(-hi_flex, -lo_flex + 1e-9, step):
                wrist = phi - beta
                if not lo_w <= wrist <= hi_w:
                    continue
                at0 = self.palm_in_base(phi, beta, rho, 0.0)
                lift = float(pos[2] - at0[2])
                if not lo_lift <= lift <= hi_lift or at0[0] < reach:
                    continue
                base_xy = pos[:2] - _rot2(yaw) @ at0[:2]
                yield {
                    "base_x": base_xy[0],
                    "base_y": base_xy[1],
                    "base_yaw": yaw,
                    "arm_lift_joint": lift,
                    "arm_flex_joint": -phi,
                    "arm_roll_joint": 0.0,
                    "wrist_flex_joint": wrist,
                    "wrist_roll_joint": rho,
                }

    def qpos(self, template: np.ndarray, joints: dict[str, float]) -> np.ndarray:
        q = template.copy()
        for name, value in joints.items():
            q[self.adr[name]] = value
        q[self.adr["torso_lift_joint"]] = self.torso_coef * joints["arm_lift_joint"]
        return q


@dataclasses.dataclass(frozen=True)
class _Layout:
    """What ``varied_task`` reads from the base scene once."""

    table: int
    """Table body."""
    table_top: int
    """The table's top geom (its highest box)."""
    table_box: tuple[np.ndarray, np.ndarray]
    """Bounds of the table's geoms in its frame."""
    top_z: float
    """Height of the table top in the table's frame [m]."""
    top_lo: np.ndarray
    """(2,) lower xy corner of the table top in the table's frame [m]."""
    top_hi: np.ndarray
    """(2,) upper xy corner [m]."""
    shelf: int
    """The place target's body (the shelf)."""
    shelf_box: tuple[np.ndarray, np.ndarray]
    """Bounds of the shelf's geoms in its frame."""
    site: int
    """The place target site."""
    racks: tuple[_Rack, ...]
    """The shelf's racks, lowest first."""
    into: np.ndarray
    """(3,) the site's +x (into the rack) in the shelf's frame."""
    objects: tuple[str, ...]
    """The groceries (free bodies)."""
    object_geom: dict[str, int]
    """Each grocery's one box geom."""
    radius: dict[str, float]
    """Each grocery's footprint radius about its origin [m]."""
    lowest: dict[str, float]
    """Each grocery's lowest point below its origin, upright [m] (positive)."""
    robot_geoms: np.ndarray
    """Collision geoms of the robot."""
    hand_geoms: np.ndarray
    """Collision geoms of the hand (``HAND_ROOT`` and below)."""
    footprint: float
    """Radius about the base centre of the circle holding the robot in its start posture [m]."""
    arm: _Arm
    """The arm's kinematics."""

    @classmethod
    def from_scene(cls, base: Scene) -> _Layout:
        model = base.model
        table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TABLE_BODY)
        if table < 0:
            raise SceneError(
                f"varied_task needs a body {TABLE_BODY!r} (the table the groceries stand on)"
            )
        tops = [
            g
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == table and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        ]
        if not tops:
            raise SceneError(f"table {TABLE_BODY!r} has no box geom for its top")
        top = max(tops, key=lambda g: float(_geom_box(model, g)[1][2]))
        top_lo, top_hi = _geom_box(model, top)
        site = model.site(base.place_target).id
        shelf = int(model.site_bodyid[site])
        racks = _racks(model, shelf)
        if not racks:
            raise SceneError(f"body {model.body(shelf).name!r} of the place target has no racks")
        site_rot = np.empty(9)
        mujoco.mju_quat2Mat(site_rot, model.site_quat[site])
        objects = base.object_names()
        object_geom, radius, lowest = {}, {}, {}
        for name in objects:
            body = model.body(name).id
            geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
            if len(geoms) != 1 or model.geom_type[geoms[0]] != mujoco.mjtGeom.mjGEOM_BOX:
                raise SceneError(f"grocery {name!r} must be one box geom (its principal axes)")
            object_geom[name] = geoms[0]
            radius[name] = _footprint_radius(model, body)
            lowest[name] = -float(_geom_box(model, geoms[0])[0][2])
        robot_root = int(model.body_rootid[model.jnt_bodyid[model.joint("base_x").id]])
        hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, HAND_ROOT)
        if hand < 0:
            raise SceneError(f"the robot has no body {HAND_ROOT!r} (the root of the hand)")
        hand_bodies = _subtree(model, hand)
        collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        robot_geoms = np.flatnonzero(
            collides & (model.body_rootid[model.geom_bodyid] == robot_root)
        )
        hand_geoms = np.array([g for g in robot_geoms if model.geom_bodyid[g] in hand_bodies])
        # the start posture's footprint: every corner of the robot's geoms about the base centre
        data = base.start_data()
        base_xy = data.xpos[model.jnt_bodyid[model.joint("base_x").id]][:2]
        footprint = 0.0
        for g in robot_geoms:
            rot = data.geom_xmat[g].reshape(3, 3)
            corners = np.array(np.meshgrid(*[(-1.0, 1.0)] * 3)).reshape(3, -1)
            center = data.geom_xpos[g] + rot @ model.geom_aabb[g, :3]
            points = center[:, None] + rot @ (corners * model.geom_aabb[g, 3:, None])
            footprint = max(
                footprint, float(np.max(np.linalg.norm(points[:2].T - base_xy, axis=1)))
            )
        return cls(
            table=table,
            table_top=top,
            table_box=_body_box(model, table),
            top_z=float(top_hi[2]),
            top_lo=top_lo[:2],
            top_hi=top_hi[:2],
            shelf=shelf,
            shelf_box=_body_box(model, shelf),
            site=site,
            racks=tuple(racks),
            into=site_rot.reshape(3, 3)[:, 0].copy(),
            objects=objects,
            object_geom=object_geom,
            radius=radius,
            lowest=lowest,
            robot_geoms=robot_geoms,
            hand_geoms=hand_geoms,
            footprint=footprint,
            arm=_Arm.from_model(model),
        )


class _Checker:
    """Robot and carried-object clearances of configurations of a task's model.

    Distances come from ``mujoco.mj_geomDistance`` for every pair that the geoms' bounding spheres
    do not already hold apart. (Not from ``mj_collision`` with geom margins: its box-box collider
    misses an edge within the margin of a face, e.g. the base housing turned by 45 deg in front of
    a shelf board.)"""

    def __init__(self, model: mujoco.MjModel, layout: _Layout, pick: str, clearance: float):
        self.model, self.clearance = model, clearance
        self.data = mujoco.MjData(model)
        collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        robot = np.zeros(model.ngeom, bool)
        robot[layout.robot_geoms] = True
        self.robot = layout.robot_geoms
        self.scene = np.flatnonzero(collides & ~robot)
        self.hand = set(layout.hand_geoms.tolist())
        self.pick = layout.object_geom[pick]
        self.plane = model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
        body = model.body(pick).id
        self.pick_adr = int(model.jnt_qposadr[model.body_jntadr[body]])

    def _closer(self, geoms: np.ndarray, others: np.ndarray, limit: float, planes: bool) -> list:
        """Pairs (g, o, distance) of ``geoms`` x ``others`` closer than ``limit``."""
        m, d = self.model, self.data
        if not planes:
            others = others[~self.plane[others]]
        gap = (
            np.linalg.norm(d.geom_xpos[geoms][:, None] - d.geom_xpos[others][None], axis=-1)
            - m.geom_rbound[geoms][:, None]
            - m.geom_rbound[others][None]
        )
        near = (gap < limit) | self.plane[others][None]  # a plane's rbound is 0: always check it
        out = []
        for i, j in zip(*np.nonzero(near), strict=True):
            g, o = int(geoms[i]), int(others[j])
            dist = mujoco.mj_geomDistance(m, d, g, o, limit, None)
            if dist < limit:
                out.append((g, o, dist))
        return out

    def contacts(
        self, qpos: np.ndarray, *, carried: bool, hand_object: bool, margin: float | None = None
    ) -> list[str]:
        """The offending pairs at ``qpos``: a robot geom within the clearance (or ``margin``, which
        also ignores planes) of a non-robot geom, except the hand with the pick object when
        ``hand_object``; and, when ``carried``, the pick object within PLACE_GAP / 2 of a geom."""
        m, d = self.model, self.data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        limit = self.clearance if margin is None else margin
        pairs = [
            (g, o, dist)
            for g, o, dist in self._closer(self.robot, self.scene, limit, planes=margin is None)
            if not (hand_object and o == self.pick and g in self.hand)
        ]
        if carried:
            others = self.scene[self.scene != self.pick]
            pairs += self._closer(np.array([self.pick]), others, 0.5 * PLACE_GAP, planes=True)
        return [
            f"{m.geom(g).name or g} - {m.geom(o).name or o} ({dist:.3f} m)" for g, o, dist in pairs
        ]

    def with_object(self, qpos: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """``qpos`` with the pick object at (pos, rot)."""
        q = qpos.copy()
        q[self.pick_adr : self.pick_adr + 3] = pos
        q[self.pick_adr + 3 : self.pick_adr + 7] = mat_to_quat(rot)
        return q


def _headings(first: float, count: int = 8) -> list[float]:
    return [first + 2 * math.pi * k / count for k in range(count)]


def _witness(
    checker: _Checker,
    arm: _Arm,
    qpos: np.ndarray,
    pos: np.ndarray,
    rot: np.ndarray,
    yaws: list[float],
    reach: float,
    **flags,
) -> tuple[np.ndarray | None, list[str]]:
    """The first collision-free configuration with the palm at (pos, rot), or None and the
    offending pairs of the candidate that had the fewest."""
    fewest: list[str] | None = None
    for joints in arm.solutions(pos, rot, yaws, reach):
        q = arm.qpos(qpos, joints)
        bad = checker.contacts(q, **flags)
        if not bad:
            return q, []
        if fewest is None or len(bad) < len(fewest):
            fewest = bad
    return None, fewest if fewest is not None else ["no arm configuration within the joint limits"]


def _check_ranges(ranges: VariedRanges, layout: _Layout) -> None:
    for field in dataclasses.fields(ranges):
        value = getattr(ranges, field.name)
        if (
            isinstance(value, tuple)
            and len(value) == 2
            and all(isinstance(v, float | int) for v in value)
        ):
            if field.name not in ("shelf_sides", "racks") and value[0] > value[1]:
                raise ConfigurationError(
                    f"VariedRanges.{field.name} must be (low, high); got {value}"
                )
    if not ranges.shelf_sides or any(s not in (1, -1) for s in ranges.shelf_sides):
        raise ConfigurationError(
            f"VariedRanges.shelf_sides must hold 1 and/or -1; got {ranges.shelf_sides}"
        )
    picks = layout.objects if ranges.pick_objects is None else ranges.pick_objects
    if not picks or any(p not in layout.objects for p in picks):
        raise ConfigurationError(
            f"VariedRanges.pick_objects {picks!r}: valid choices: {', '.join(layout.objects)}"
        )
    racks = range(len(layout.racks)) if ranges.racks is None else ranges.racks
    if not racks or any(r not in range(len(layout.racks)) for r in racks):
        raise ConfigurationError(
            f"VariedRanges.racks {tuple(racks)!r}: valid racks 0 .. {len(layout.racks) - 1} (lowest first)"
        )
    if not isinstance(ranges.max_draws, int) or ranges.max_draws < 1:
        raise ConfigurationError(
            f"VariedRanges.max_draws must be a positive integer; got {ranges.max_draws!r}"
        )


def _scatter(
    rng: np.random.Generator, layout: _Layout, ranges: VariedRanges, names: list[str]
) -> list[tuple[np.ndarray, float]] | str:
    """Positions (table frame) and yaws of the groceries, the pick object first, or why not."""
    placed: list[tuple[np.ndarray, float]] = []
    for name in names:
        r = layout.radius[name]
        lo = layout.top_lo + r + ranges.object_edge
        hi = layout.top_hi - r - ranges.object_edge
        if np.any(lo > hi):
            return f"{name!r} (radius {r:.3f} m) is too large for the table top"
        for _ in range(200):
            xy = rng.uniform(lo, hi)
            others = zip(placed, names, strict=False)
            if all(
                np.linalg.norm(xy - p) >= r + layout.radius[n] + ranges.object_gap
                for (p, _), n in others
            ):
                break
        else:
            return f"{name!r} found no free spot on the table top in 200 tries"
        placed.append((xy, float(rng.uniform(-math.pi, math.pi))))
    return placed


def _fmt(v) -> str:
    return "(" + ", ".join(f"{float(x):.3f}" for x in np.ravel(v)) + ")"


def _inconsistent(scene: Scene, data: mujoco.MjData, layout: _Layout, rack: _Rack) -> str | None:
    """Why the compiled task is inconsistent at its start state, or None."""
    model = scene.model
    resting = {frozenset((layout.object_geom[n], layout.table_top)) for n in layout.objects}
    for c in data.contact[: data.ncon]:
        pair = frozenset((int(c.geom[0]), int(c.geom[1])))
        if pair not in resting or c.dist < -1e-6:
            return f"contact {model.geom(int(c.geom[0])).name} - {model.geom(int(c.geom[1])).name} (distance {c.dist:.4f} m)"
    rot = data.xmat[layout.shelf].reshape(3, 3)
    local = rot.T @ (data.site_xpos[layout.site] - data.xpos[layout.shelf])
    if (
        np.any(np.abs(local[:2] - rack.center) >= rack.half)
        or not rack.bottom < local[2] < rack.top
    ):
        return f"place target at {_fmt(local)} in the shelf's frame is outside its rack"
    return None


@dataclasses.dataclass(frozen=True)
class _Sample:
    """The random choices of one draw (the objects' spots come after the floor plan passes)."""

    pick: str
    rack: int
    table_xy: np.ndarray
    table_yaw: float
    shelf_xy: np.ndarray
    shelf_yaw: float
    start_xy: np.ndarray
    start_yaw: float


def _sample(rng: np.random.Generator, model: mujoco.MjModel, layout: _Layout, ranges: VariedRanges):
    picks = layout.objects if ranges.pick_objects is None else ranges.pick_objects
    racks = range(len(layout.racks)) if ranges.racks is None else ranges.racks
    pick = picks[int(rng.integers(len(picks)))]
    rack = racks[int(rng.integers(len(racks)))]
    table_xy = np.array([rng.uniform(*ranges.table_x), rng.uniform(*ranges.table_y)])
    table_yaw = _quat_yaw(model.body_quat[layout.table]) + rng.uniform(*ranges.table_yaw)
    side = ranges.shelf_sides[int(rng.integers(len(ranges.shelf_sides)))]
    shelf_xy = np.array([rng.uniform(*ranges.shelf_x), side * rng.uniform(*ranges.shelf_y)])
    shelf_yaw = _quat_yaw(model.body_quat[layout.shelf]) + rng.uniform(*ranges.shelf_yaw)
    shelf_yaw += 0.0 if side > 0 else math.pi
    start_xy = np.array([rng.uniform(*ranges.start_x), rng.uniform(*ranges.start_y)])
    towards = table_xy - start_xy
    start_yaw = math.atan2(towards[1], towards[0]) + rng.uniform(*ranges.start_yaw)
    return _Sample(pick, rack, table_xy, table_yaw, shelf_xy, shelf_yaw, start_xy, start_yaw)


def _floor_plan(sample: _Sample, layout: _Layout, ranges: VariedRanges) -> tuple[str, str] | None:
    """The furniture apart, the robot's start footprint clear of both; else (reason, detail)."""
    table = _body_rect(layout.table_box, sample.table_xy, sample.table_yaw)
    shelf = _body_rect(layout.shelf_box, sample.shelf_xy, sample.shelf_yaw)
    if not _apart(table, shelf, ranges.furniture_gap):
        return "layout", (
            f"table at {_fmt(sample.table_xy)} yaw {sample.table_yaw:.2f} and shelf at "
            f"{_fmt(sample.shelf_xy)} yaw {sample.shelf_yaw:.2f} are closer than "
            f"{ranges.furniture_gap} m"
        )
    for name, rect in (("table", table), ("shelf", shelf)):
        gap = rect.distance(sample.start_xy) - layout.footprint
        if gap < ranges.start_gap:
            return "start", (
                f"the robot at {_fmt(sample.start_xy)} (footprint radius {layout.footprint:.3f} m) "
                f"is {gap:.3f} m from the {name}, less than start_gap {ranges.start_gap} m"
            )
    return None


def _build(base: Scene, layout: _Layout, sample: _Sample, names, placed) -> Scene:
    """The task: the base scene's model copied, furniture, place target and start state moved."""
    model = copy.deepcopy(base.model)
    model.body_pos[layout.table, :2] = sample.table_xy
    model.body_quat[layout.table] = yaw_quat(sample.table_yaw)
    model.body_pos[layout.shelf, :2] = sample.shelf_xy
    model.body_quat[layout.shelf] = yaw_quat(sample.shelf_yaw)
    rack = layout.racks[sample.rack]
    model.site_pos[layout.site] = [
        *rack.center,
        rack.bottom + layout.lowest[sample.pick] + PLACE_GAP,
    ]
    qpos = base.qpos_start.copy()
    start = (*sample.start_xy, sample.start_yaw)
    for joint, value in zip(PLANNING_JOINTS[:3], start, strict=True):
        qpos[layout.arm.adr[joint]] = value
    top = float(model.body_pos[layout.table, 2]) + layout.top_z
    turn = _rot2(sample.table_yaw)
    for name, (xy, yaw) in zip(names, placed, strict=True):
        adr = int(model.jnt_qposadr[model.body_jntadr[model.body(name).id]])
        qpos[adr : adr + 3] = [*(sample.table_xy + turn @ xy), top + layout.lowest[name]]
        qpos[adr + 3 : adr + 7] = yaw_quat(sample.table_yaw + yaw)
    return dataclasses.replace(base, model=model, qpos_start=qpos, pick_object=sample.pick)


def _held(grasp: Grasp, palm_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The carried object's pose with the palm at ``palm_pos`` (orientation ``place_rot``)."""
    offset, rot = grasp.palm_T_object
    return palm_pos + grasp.place_rot @ offset, grasp.place_rot @ rot


def _prove(
    scene: Scene, layout: _Layout, sample: _Sample, ranges: VariedRanges
) -> Witness | tuple[str, str]:
    """A witness that the task can be done, or the first rule it fails (reason, detail)."""
    model, arm, clearance, pick = scene.model, layout.arm, ranges.clearance, sample.pick
    checker = _Checker(model, layout, pick, clearance)
    qpos = scene.qpos_start
    bad = checker.contacts(qpos, carried=False, hand_object=False, margin=ranges.start_gap)
    if bad:
        return "start", f"at the start the robot is within {ranges.start_gap} m of {bad[0]}"
    data = scene.start_data()
    rack = layout.racks[sample.rack]
    why = _inconsistent(scene, data, layout, rack)
    if why is not None:
        return "start_state", why

    # grasps: jaxplan.grasps on what the planner gives it (box pose, start x y, place target)
    g = layout.object_geom[pick]
    obj_pos, obj_rot = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()
    half = np.array(model.geom_size[g])
    place_pos = data.site_xpos[layout.site].copy()
    place_rot = data.site_xmat[layout.site].reshape(3, 3).copy()
    try:
        grasps = grasp_candidates(obj_pos, obj_rot, half, sample.start_xy, place_pos, place_rot)
    except SceneError as err:
        return "grasp", f"{pick}: {err}"

    # the rack's height: the object and the open hand at the pre-place pose under the board above
    hand = default_hand()
    corners = np.array(np.meshgrid(*zip(hand.open_lo, hand.open_hi, strict=True))).reshape(3, -1)
    shelf_z = float(data.xpos[layout.shelf][2])

    def highest(grasp: Grasp) -> float:
        pos, rot = _held(grasp, grasp.pre_place_pos)
        hand_top = float(np.max((grasp.place_rot @ corners)[2])) + grasp.pre_place_pos[2]
        return max(hand_top, pos[2] + float((np.abs(rot) @ half)[2]))

    fits = [gr for gr in grasps if highest(gr) + clearance <= shelf_z + rack.top]
    if not fits:
        need = min(highest(gr) for gr in grasps) - shelf_z - rack.bottom
        return "rack_clearance", (
            f"rack {sample.rack} is {rack.top - rack.bottom:.3f} m high; the {pick} and the open "
            f"hand reach {need:.3f} m above its board at the pre-place pose (lifted "
            f"{PRE_PLACE_LIFT} m), plus clearance {clearance} m"
        )

    # reach: the joint limits, the palm ahead of the base's front, which stays out of the shelf
    shelf_rot, shelf_pos = data.xmat[layout.shelf].reshape(3, 3), data.xpos[layout.shelf]
    box = np.array(np.meshgrid(*zip(*layout.shelf_box, strict=True))).reshape(3, -1)
    front = float(np.min(box.T @ layout.into))
    near = arm.front + clearance
    towards = obj_pos[:2] - sample.start_xy
    yaws_pick = _headings(math.atan2(towards[1], towards[0]))
    yaws_place = _headings(math.atan2(place_rot[1, 0], place_rot[0, 0]))

    def reaches(grasp: Grasp) -> bool:
        inset = float((shelf_rot.T @ (grasp.place_pos - shelf_pos)) @ layout.into) - front
        side = abs(grasp.place_rot[2, 2]) < 1e-6
        place_reach = near + max(inset, 0.0) if side else near
        pick_ok = next(arm.solutions(grasp.pick_pos, grasp.pick_rot, yaws_pick, near), None)
        place_ok = next(
            arm.solutions(grasp.place_pos, grasp.place_rot, yaws_place, place_reach), None
        )
        return pick_ok is not None and place_ok is not None

    reachable = [gr for gr in fits if reaches(gr)]
    if not reachable:
        return "reach", (
            f"palm at height {fits[0].pick_pos[2]:.3f} m (pick), {fits[0].place_pos[2]:.3f} m "
            f"(place) for {len(fits)} grasps: beyond the arm with the base out of the furniture"
        )

    # the place target's free space: the object there, as each grasp holds it
    free = []
    for gr in reachable:
        bad = checker.contacts(
            checker.with_object(qpos, *_held(gr, gr.place_pos)), carried=True, hand_object=True
        )
        if not bad:
            free.append(gr)
    if not free:
        return "place_blocked", f"the {pick} at the place target {_fmt(place_pos)} meets {bad[0]}"

    def configurations(grasp: Grasp, stage: str) -> tuple[dict[str, np.ndarray], str | None]:
        """Witnesses of the grasp's two pick or two place poses, or why there is none."""
        if stage == "pick":
            poses = [("pre_pick", grasp.pre_pick_pos, False), ("pick", grasp.pick_pos, True)]
            rot, yaws, carried = grasp.pick_rot, yaws_pick, False
        else:
            poses = [("pre_place", grasp.pre_place_pos, True), ("place", grasp.place_pos, True)]
            rot, yaws, carried = grasp.place_rot, yaws_place, True
        found = {}
        for key, palm, hand_object in poses:
            template = checker.with_object(qpos, *_held(grasp, palm)) if carried else qpos
            q, bad = _witness(
                checker,
                arm,
                template,
                palm,
                rot,
                yaws,
                near,
                carried=carried,
                hand_object=hand_object,
            )
            if q is None:
                return found, f"{grasp.label} ({key.replace('_', '-')}: {', '.join(bad[:2])})"
            found[key] = q
        return found, None

    picked, why = [], []
    for gr in free:
        found, fail = configurations(gr, "pick")
        if fail is None:
            picked.append((gr, found))
        else:
            why.append(fail)
    if not picked:
        return "pick_unreachable", f"{pick} at {_fmt(obj_pos)}: " + "; ".join(why[:2])
    why = []
    for gr, at_pick in picked:
        found, fail = configurations(gr, "place")
        if fail is None:
            return Witness(gr, {**at_pick, **found})
        why.append(fail)
    return "place_unreachable", f"rack {sample.rack} at {_fmt(place_pos)}: " + "; ".join(why[:2])


def _draw(
    rng: np.random.Generator, base: Scene, layout: _Layout, ranges: VariedRanges
) -> tuple[Scene, int, Witness] | tuple[str, str]:
    """One draw: the task with its rack and witness, or (reason, detail)."""
    sample = _sample(rng, base.model, layout, ranges)
    rejected = _floor_plan(sample, layout, ranges)
    if rejected is not None:
        return rejected
    names = [sample.pick] + [n for n in layout.objects if n != sample.pick]
    placed = _scatter(rng, layout, ranges, names)
    if isinstance(placed, str):
        return "objects", placed
    scene = _build(base, layout, sample, names, placed)
    proof = _prove(scene, layout, sample, ranges)
    if isinstance(proof, tuple):
        return proof
    return scene, sample.rack, proof


def varied_task(
    seed: int, base: Scene | None = None, ranges: VariedRanges | None = None
) -> VariedTask:
    """A solvable randomised task (see the module docstring), reproducible from ``seed``.

    Draw ``k`` of a seed uses ``np.random.default_rng([seed, k])``; draws are made until one passes
    every rule of ``REASONS``. Raises ConfigurationError for an invalid seed or ranges,
    SceneError if ``base`` lacks a table, a shelf with racks or box groceries, and
    NoSolvableTaskError (with the rejections) if ``ranges.max_draws`` draws all fail."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigurationError(f"seed must be a non-negative integer; got {seed!r}")
    base = base or default_scene()
    ranges = ranges or VariedRanges()
    layout = _Layout.from_scene(base)
    _check_ranges(ranges, layout)
    rejections: list[Rejection] = []
    for draw in range(ranges.max_draws):
        result = _draw(np.random.default_rng([int(seed), draw]), base, layout, ranges)
        if isinstance(result[0], str):
            rejections.append(Rejection(draw, *result))
            continue
        scene, rack, witness = result
        return VariedTask(scene, int(seed), rack, tuple(rejections), witness)
    raise NoSolvableTaskError(int(seed), rejections)


def varied_scene(seed: int, base: Scene | None = None, ranges: VariedRanges | None = None) -> Scene:
    """The scene of ``varied_task(seed, base, ranges)``."""
    return varied_task(seed, base, ranges).scene
