"""Pick and place poses of the palm, from an object's principal axes and the hand's geometry.

The hand (``HandGeometry``, read from the MuJoCo model) is described in the palm frame
(``hand_palm_link``: +z the approach, the fingers open along +-y): the pads' contact faces (their
span along the approach and across it), the pad separation open and closed, and the bounding box
of the palm and wrist, which must not enter the object.

**Pick.** The palm's approach axis runs along a principal axis of the object and the fingers close
across another; in the palm frame the object's centre sits midway between the pads, as deep
along the approach as the palm's clearance allows: at the pads' centre when the object is shallow
enough, else with the palm ``CLEARANCE`` off the object's near face. The open hand (its collision
geoms and the planner's spheres of it, ``HandGeometry.with_envelope``) must stay ``CLEARANCE``
above the plane of the object's bottom face (the support it stands on, and at the place the rack
board): that sends a top grasp of a low object deeper and raises a side grasp's palm along its
vertical x axis, the object's centre staying within the pads' span across; the object's width
across the fingers must leave
``FINGER_CLEARANCE`` on each side of the open pads. A grasp whose object centre would lie beyond
the pad tips, or that breaks either rule, is dropped. Two kinds:

- **side**: the approach horizontal, along a horizontal principal axis pointing away from the
  robot, the fingers across the other horizontal axis, the palm's +x up or down (the grasp turned
  180 deg about the approach);
- **top**: the approach straight down onto the object's top face, the fingers across either
  horizontal axis, either way round (palm +x one way or the other).

Each grasp has a pre-grasp pose, the pick pose backed off ``PRE_PICK_DISTANCE`` along the approach,
and a post-grasp pose, the pick pose ``POST_PICK_LIFT`` higher (the object lifted straight off its
support).

**Place.** The object upright at the place target, with the same ``palm_T_object``; the hand moves
into the rack along the target site's +x: a side grasp's palm approaches along it (palm +x up or
down as at the pick), a top grasp's palm points down with its +x turned about the vertical as
the robot-to-object direction turns into the rack direction. The pre-place pose is the place pose
backed ``PRE_PLACE_DISTANCE`` out of the rack and ``PRE_PLACE_LIFT`` higher: the planner puts the
pre-poses at the waypoints before the pick and the place and the post-grasp pose at the waypoint
after the pick, so the hand closes in on the object, lifts it off, and the object enters the rack,
on short straight moves.

**Ranking.** ``Grasp.coverage`` is the fraction of a pad's contact face that overlaps the object's
face across the fingers (both pads see the same overlap: the object is centred between them);
grasps come best covered first, then with the object's centre nearer the pads' centre along the
approach, then side before top, then with the approach nearer the robot-to-object direction.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import mujoco
import numpy as np

from .assets import hsr_xml
from .collision import RobotSpheres, sphere_centres
from .errors import FrameNotFoundError, SceneError
from .kinematics import forward_kinematics
from .scene import robot_from_model

CLEARANCE = 0.01
"""Free space at the pick between the palm and wrist and the object's near face, and between the
open hand and the plane of the object's bottom face [m]."""
FINGER_CLEARANCE = 0.02
"""Smallest free space between an open pad and the object, on each side [m]."""
MIN_CLEARANCE = 0.005
"""The least of ``CLEARANCE``, taken for an object so deep that the palm must come closer to keep
its centre inside the pads [m]."""
PAD_TIP_MARGIN = 0.003
"""The object's centre sits at least this far inside the pad tips along the approach [m]: the
palm reaches its pose within the solver's 1 mm, and a centre at the very tips would leave the
grasp on the edge of the pads."""
MIN_APPROACH_ALIGNMENT = 0.3
"""A side grasp's approach must have at least this cosine with the robot-to-object direction."""
PRE_PICK_DISTANCE = 0.12
"""The pre-grasp pose: the pick pose backed off this far along the approach axis [m], so the
hand reaches the object on a straight line with its final orientation."""
PRE_PLACE_DISTANCE = 0.10
"""The pre-place pose: the place pose backed off this far out of the rack [m] ..."""
PRE_PLACE_LIFT = 0.04
"""... and this much higher, so the carried object enters the rack above its board [m]."""
POST_PICK_LIFT = 0.03
"""The post-grasp pose: the pick pose this much higher [m], so the object is lifted straight off
its support before it is carried anywhere (a carried object dragged or tipped over the table
presses into it)."""
KINDS = ("side", "top")
"""Grasp kinds, in the order that breaks ties of the ranking."""

_TOL = 1e-9
_AXES = "xyz"


def _lookup(model: mujoco.MjModel, obj: mujoco.mjtObj, kind: str, name: str, count: int) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        names = [mujoco.mj_id2name(model, obj, k) or f"<unnamed {k}>" for k in range(count)]
        raise FrameNotFoundError(kind, name, names)
    return i


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False  # a HandGeometry is shared (``default_hand`` is cached)
    return a


class _Box(NamedTuple):
    """A hand geom's bounding box in the palm frame (fingers at zero slide)."""

    center: np.ndarray
    half: np.ndarray
    side: float
    """+1 on the finger opening along +y, -1 on the other, 0 off the fingers."""
    travel: tuple[float, float]
    """The finger's slide with the gripper open and closed [m]."""

    def inner_face(self, closed: bool) -> float:
        """Palm y of the geom's face towards the other finger, the gripper open or closed."""
        return self.center[1] + self.side * (self.travel[int(closed)] - self.half[1])


@dataclasses.dataclass(frozen=True, eq=False)
class HandGeometry:
    """The gripper as the grasp rule sees it, in the palm frame (+z approach, fingers along +-y).
    Boxes are axis-aligned bounds of the model's collision geoms (exact for its boxes)."""

    pad_depth: tuple[float, float]
    """Span of the pads' contact faces along the approach (+z), near and far end [m]."""
    pad_across: tuple[float, float]
    """Span of the pads' contact faces along the palm's x (across the approach and the fingers) [m]."""
    pad_midline: float
    """Palm y of the plane midway between the two pads [m]."""
    open_separation: float
    """Free space between the fingers fully open (the gripper joint at its upper limit) [m]."""
    closed_separation: float
    """Pad separation with the gripper joint at its lower limit, 0 when the pads would meet [m]."""
    grasp_center: np.ndarray
    """(3,) the model's grasp site in the palm frame [m] (reported; the rule uses the pads)."""
    body_lo: np.ndarray
    """(3,) lower corner of the box bounding the palm and wrist (the hand less its fingers) [m]."""
    body_hi: np.ndarray
    """(3,) upper corner of that box; ``body_hi[2]`` is the palm face [m]."""
    open_lo: np.ndarray
    """(3,) lower corner of the box bounding the whole hand with the fingers open [m]."""
    open_hi: np.ndarray
    """(3,) upper corner of that box [m]."""
    envelope_center: np.ndarray | None = None
    """(K, 3) centres of the planner's collision spheres of the hand (``RobotSpheres``'
    ``hand_links``, the fingers as the planner holds them) in the palm frame [m]; None: the
    rule sees the collision geoms only (``with_envelope`` adds them)."""
    envelope_radius: np.ndarray | None = None
    """(K,) their radii [m]."""

    def with_envelope(self, robot, spheres, palm: str = "hand_palm_link") -> HandGeometry:
        """This hand with the planner's sphere model of it (``envelope_center``): the support
        rule then keeps the spheres, which enclose the collision geoms with some room, above
        the object's bottom too, so that the pick and place poses leave the planner's margin
        to the table and the rack board."""
        if palm not in robot.body_names:
            raise FrameNotFoundError("body", palm, robot.body_names)
        pos, rot = (np.asarray(x) for x in forward_kinematics(robot, np.zeros(robot.num_q)))
        b = robot.body_names.index(palm)
        hand = np.asarray(spheres.in_hand)
        centres = np.asarray(sphere_centres(spheres, pos, rot))[hand]
        return dataclasses.replace(
            self,
            envelope_center=_read_only((centres - pos[b]) @ rot[b]),
            envelope_radius=_read_only(np.asarray(spheres.radius, dtype=float)[hand]),
        )

    def lowest_point(self, up: np.ndarray) -> float:
        """The lowest point of the open hand along the world's ``up`` given in the palm frame
        (3,), relative to the palm origin [m]: its collision geoms' boxes and, when known, the
        planner's spheres."""
        corners = np.array(np.meshgrid(*zip(self.open_lo, self.open_hi, strict=True)))
        low = float(np.min(up @ corners.reshape(3, -1)))
        if self.envelope_center is not None:
            low = min(low, float(np.min(self.envelope_center @ up - self.envelope_radius)))
        return low

    @property
    def pad_center(self) -> float:
        """Middle of the pads' span along the approach [m]: where an object's centre best sits."""
        return 0.5 * (self.pad_depth[0] + self.pad_depth[1])

    @property
    def pad_area(self) -> float:
        """Area of one pad's contact face [m^2]."""
        return (self.pad_depth[1] - self.pad_depth[0]) * (self.pad_across[1] - self.pad_across[0])

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        *,
        palm: str = "hand_palm_link",
        root: str = "wrist_roll_link",
        pads: tuple[str, str] = ("hand_l_pad", "hand_r_pad"),
        site: str = "grasp_center",
        gripper: str = "hand_motor_joint",
    ) -> HandGeometry:
        """Read the hand from a compiled model (the robot alone or a scene that includes it).

        Args:
            model: the MuJoCo model.
            palm: the palm body (its frame: +z approach, fingers opening along +-y).
            root: the body whose subtree is the hand (wrist, palm, fingers, pads).
            pads: the two pad geoms (the left one opens along +y).
            site: the grasp site.
            gripper: the actuated gripper joint; each finger's slide joint follows it through a
                joint equality (``polycoef``), open at its upper limit, closed at its lower.
        """
        body, geom, joint = (
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_GEOM,
            mujoco.mjtObj.mjOBJ_JOINT,
        )
        b_palm = _lookup(model, body, "body", palm, model.nbody)
        b_root = _lookup(model, body, "body", root, model.nbody)
        g_pads = [_lookup(model, geom, "geom", name, model.ngeom) for name in pads]
        s_grasp = _lookup(model, mujoco.mjtObj.mjOBJ_SITE, "site", site, model.nsite)
        j_motor = _lookup(model, joint, "joint", gripper, model.njnt)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        rot_palm, pos_palm = data.xmat[b_palm].reshape(3, 3), data.xpos[b_palm]

        def in_hand(b: int) -> bool:
            while b > 0 and b != b_root:
                b = int(model.body_parentid[b])
            return b == b_root

        motor_lo, motor_hi = (float(v) for v in model.jnt_range[j_motor])
        motor_q0 = float(model.qpos0[model.jnt_qposadr[j_motor]])

        def finger_travel(j: int) -> tuple[float, float]:
            """The slide joint's value at the gripper's upper and lower limit."""
            for e in range(model.neq):
                if (
                    model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT
                    and model.eq_active0[e]
                    and model.eq_obj1id[e] == j
                    and model.eq_obj2id[e] == j_motor
                ):
                    poly = np.polynomial.Polynomial(model.eq_data[e, :5])
                    q0 = float(model.qpos0[model.jnt_qposadr[j]])
                    values = [q0 + poly(q - motor_q0) for q in (motor_hi, motor_lo)]
                    if model.jnt_limited[j]:
                        values = list(np.clip(values, *model.jnt_range[j]))
                    return float(values[0]), float(values[1])
            raise SceneError(
                f"finger joint {model.joint(j).name!r} does not follow {gripper!r} through a "
                "active joint equality (joint1 the finger, joint2 the gripper)"
            )

        boxes: dict[int, _Box] = {}  # the hand's collision geoms
        for g in range(model.ngeom):
            b = int(model.geom_bodyid[g])
            if not in_hand(b) or (model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0):
                continue
            rot_g = data.geom_xmat[g].reshape(3, 3)
            center = rot_palm.T @ (data.geom_xpos[g] + rot_g @ model.geom_aabb[g, :3] - pos_palm)
            half = np.abs(rot_palm.T @ rot_g) @ model.geom_aabb[g, 3:]
            slides = [
                j
                for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
                if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
            ]
            if not slides:
                boxes[g] = _Box(center, half, 0.0, (0.0, 0.0))
                continue
            axis = rot_palm.T @ data.xaxis[slides[0]]
            if abs(abs(axis[1]) - 1.0) > 1e-6:
                raise SceneError(
                    f"finger joint {model.joint(slides[0]).name!r} must slide along the palm's "
                    f"y axis; its axis in the palm frame is {np.round(axis, 3).tolist()}"
                )
            boxes[g] = _Box(center, half, float(np.sign(axis[1])), finger_travel(slides[0]))
        for g, name in zip(g_pads, pads, strict=True):
            if g not in boxes or boxes[g].side == 0.0:
                raise SceneError(f"pad {name!r} must be a collision geom of a finger of {root!r}")
        pad_boxes = [boxes[g] for g in g_pads]
        if pad_boxes[0].side < 0 or pad_boxes[1].side > 0:
            raise SceneError(f"pads {pads} must be the one opening along +y, then along -y")
        fingers = [box for box in boxes.values() if box.side != 0.0]
        body = [box for box in boxes.values() if box.side == 0.0]
        if not body:
            raise SceneError(f"the hand {root!r} has no collision geom besides its fingers")

        def separation(geoms: list[_Box], closed: bool) -> float:
            left = min(box.inner_face(closed) for box in geoms if box.side > 0)
            right = max(box.inner_face(closed) for box in geoms if box.side < 0)
            return left - right

        pad_depth = (
            max(box.center[2] - box.half[2] for box in pad_boxes),
            min(box.center[2] + box.half[2] for box in pad_boxes),
        )
        pad_across = (
            max(box.center[0] - box.half[0] for box in pad_boxes),
            min(box.center[0] + box.half[0] for box in pad_boxes),
        )
        if pad_depth[1] <= pad_depth[0] or pad_across[1] <= pad_across[0]:
            raise SceneError(f"pads {pads} do not face each other across the palm's y")
        opened = [
            box.center + np.array([0.0, box.side * box.travel[0], 0.0]) for box in boxes.values()
        ]
        halves = [box.half for box in boxes.values()]
        return cls(
            pad_depth=(float(pad_depth[0]), float(pad_depth[1])),
            pad_across=(float(pad_across[0]), float(pad_across[1])),
            pad_midline=float(0.5 * sum(box.inner_face(False) for box in pad_boxes)),
            open_separation=float(separation(fingers, closed=False)),
            closed_separation=float(max(separation(pad_boxes, closed=True), 0.0)),
            grasp_center=_read_only(rot_palm.T @ (data.site_xpos[s_grasp] - pos_palm)),
            body_lo=_read_only(np.min([box.center - box.half for box in body], axis=0)),
            body_hi=_read_only(np.max([box.center + box.half for box in body], axis=0)),
            open_lo=_read_only(np.min(np.subtract(opened, halves), axis=0)),
            open_hi=_read_only(np.max(np.add(opened, halves), axis=0)),
        )


@functools.cache
def default_hand() -> HandGeometry:
    """The hand of the packaged HSR model (``jaxplan.hsr_xml()``) with the planner's spheres of
    it (``HandGeometry.with_envelope``), read once."""
    model = mujoco.MjModel.from_xml_path(str(hsr_xml()))
    robot = robot_from_model(model, model.qpos0)
    return HandGeometry.from_model(model).with_envelope(robot, RobotSpheres.from_file(robot))


@dataclasses.dataclass(frozen=True)
class Grasp:
    """One way to hold the object, with the palm poses it implies."""

    pick_pos: np.ndarray
    """Palm position at the pick, world frame [m]."""
    pick_rot: np.ndarray
    """Palm orientation at the pick, world frame."""
    place_pos: np.ndarray
    """Palm position at the place, world frame [m]."""
    place_rot: np.ndarray
    """Palm orientation at the place, world frame."""
    palm_T_object: tuple[np.ndarray, np.ndarray]
    """Object pose in the palm frame (position, rotation), constant while it is held."""
    pre_pick_pos: np.ndarray
    """Palm position of the pre-grasp pose (orientation ``pick_rot``) [m]."""
    pre_place_pos: np.ndarray
    """Palm position of the pre-place pose (orientation ``place_rot``) [m]."""
    post_pick_pos: np.ndarray
    """Palm position of the post-grasp pose, the object lifted straight up off its support
    (orientation ``pick_rot``) [m]."""
    label: str
    """In words: the kind, the object's face the palm comes from, the object axis the fingers
    close across, and which way the palm's +x points."""
    kind: str
    """``"side"`` (horizontal approach) or ``"top"`` (straight down)."""
    coverage: float
    """Fraction of a pad's contact face that overlaps the object's face at the pick (0 .. 1)."""
    finger_width: float
    """The object's width across the fingers: the pad separation when closed on it [m]."""
    standoff: float
    """Distance from the palm face to the object's near face along the approach [m]."""
    depth: float
    """The object's centre along the approach, from the palm origin (palm-frame z) [m]."""


def principal_frame(rot: np.ndarray, half_extents: np.ndarray):
    """An object's principal axes (columns) and half extents along them, the index of the most
    vertical axis, and the indices of the other two."""
    vertical = int(np.argmax(np.abs(rot[2, :])))
    horizontal = [k for k in range(3) if k != vertical]
    return rot, half_extents, vertical, horizontal


def _horizontal(v: np.ndarray) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    return h / max(np.linalg.norm(h), 1e-12)


def _yaw(v: np.ndarray) -> float:
    return float(np.arctan2(v[1], v[0]))


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _direction_words(x: np.ndarray, towards: np.ndarray) -> str:
    """Where a horizontal palm axis points, as the robot sees it."""
    left = np.cross([0.0, 0.0, 1.0], towards)
    words = {
        "away from the robot": x @ towards,
        "towards the robot": -(x @ towards),
        "to the robot's left": x @ left,
        "to the robot's right": -(x @ left),
    }
    return max(words, key=words.get)


def _fit(
    object_pos, object_rot, half, pick_rot, hand: HandGeometry, bottom: float
) -> tuple[dict, str | None]:
    """Where the object sits in the hand for a palm orientation, or why it does not fit."""
    extent = np.abs(pick_rot.T @ object_rot) @ half  # object half extents along palm x, y, z
    width = 2.0 * extent[1]
    room = hand.open_separation - 2.0 * FINGER_CLEARANCE
    if width > room + _TOL:
        return {}, (
            f"width {width:.3f} m across the fingers exceeds {room:.3f} m (open pads "
            f"{hand.open_separation:.3f} m apart less {FINGER_CLEARANCE} m on each side)"
        )
    if width <= hand.closed_separation:
        return {}, f"width {width:.3f} m is below the closed pads' {hand.closed_separation:.3f} m"
    palm_face = float(hand.body_hi[2])
    center = np.array([0.5 * (hand.pad_across[0] + hand.pad_across[1]), hand.pad_midline, 0.0])
    # the open hand's lowest point (world z) with the object's centre at palm-frame depth d is
    # low_at_zero - pick_rot[2, 2] * d: a downward approach lifts the hand as d grows
    low_at_zero = object_pos[2] - pick_rot[2] @ center + hand.lowest_point(pick_rot[2])

    def depth_for(clearance: float) -> float:
        """The object centre's depth in the hand with ``clearance`` between the palm and the
        near face and between the open hand and the bottom's plane."""
        depth = max(hand.pad_center, palm_face + clearance + extent[2])
        if pick_rot[2, 2] < -_TOL:
            depth = max(depth, (bottom + clearance - low_at_zero) / -pick_rot[2, 2])
        return depth

    deepest = hand.pad_depth[1] - PAD_TIP_MARGIN
    clearance, depth = CLEARANCE, depth_for(CLEARANCE)
    if depth > deepest + _TOL:
        # a deep object: the palm closer to it (down to MIN_CLEARANCE) keeps its centre inside
        # the pads
        if depth_for(MIN_CLEARANCE) > deepest + _TOL:
            return {}, (
                f"its centre would sit {depth_for(MIN_CLEARANCE):.3f} m along the approach, "
                f"beyond {deepest:.3f} m ({PAD_TIP_MARGIN} m inside the pad tips; the palm "
                f"{MIN_CLEARANCE} m off its near face, the hand {MIN_CLEARANCE} m above its bottom)"
            )
        clearance, depth = MIN_CLEARANCE, deepest
    above = bottom + clearance  # the open hand must stay above this height
    lowest = low_at_zero - pick_rot[2, 2] * depth
    if lowest < above - _TOL and abs(pick_rot[2, 0]) > _TOL:
        # palm x has a vertical part (a side grasp): the hand rises along it, the object's
        # centre moving across the pads' span, as far as the span allows
        rise = (above - lowest) / abs(pick_rot[2, 0])
        shifted = center[0] - np.sign(pick_rot[2, 0]) * rise
        if not hand.pad_across[0] - _TOL <= shifted <= hand.pad_across[1] + _TOL:
            return {}, (
                f"the open hand would reach {above - lowest:.3f} m lower than {clearance} m "
                "above the object's bottom, and rising that far would take the object's centre "
                "out of the pads' span"
            )
        center[0] = shifted
        lowest = above
    if lowest < above - _TOL:
        return {}, (
            f"the open hand would reach {above - lowest:.3f} m lower than {clearance} m above "
            "the object's bottom"
        )
    center[2] = depth
    pick_pos = object_pos - pick_rot @ center
    x = np.clip([center[0] - extent[0], center[0] + extent[0]], *hand.pad_across)
    z = np.clip([depth - extent[2], depth + extent[2]], *hand.pad_depth)
    coverage = round(float((x[1] - x[0]) * (z[1] - z[0]) / hand.pad_area), 9)  # exact ties
    return {
        "pick_pos": pick_pos,
        "center": center,
        "coverage": coverage,
        "finger_width": float(width),
        "standoff": float(depth - extent[2] - palm_face),
        "depth": float(depth),
    }, None


def grasp_candidates(
    object_pos: np.ndarray,
    object_rot: np.ndarray,
    half_extents: np.ndarray,
    robot_xy: np.ndarray,
    place_pos: np.ndarray,
    place_rot: np.ndarray,
    *,
    hand: HandGeometry | None = None,
    top: bool = True,
) -> list[Grasp]:
    """Every admissible grasp of a box-like object, best covered first (see the module docstring).

    Args:
        object_pos: (3,) the object's centre, world frame [m].
        object_rot: (3, 3) its orientation (columns: the box's axes), world frame.
        half_extents: (3,) its half sizes along those axes [m].
        robot_xy: (2,) the robot base's position in the floor plane [m].
        place_pos: (3,) where the object's centre should rest after the place [m].
        place_rot: (3, 3) the place target's orientation; its +x points into the rack.
        hand: the gripper; default the packaged HSR's (``default_hand()``).
        top: also offer top-down grasps.

    Raises:
        SceneError: no grasp fits; the message gives each candidate's reason.
    """
    hand = default_hand() if hand is None else hand
    object_pos, object_rot = np.asarray(object_pos, float), np.asarray(object_rot, float)
    axes, half, vertical, horizontal = principal_frame(object_rot, np.asarray(half_extents, float))
    up = np.array([0.0, 0.0, 1.0])
    towards = _horizontal(np.append(np.asarray(object_pos[:2]) - robot_xy, 0.0))
    into = _horizontal(place_rot[:, 0])
    bottom = float(object_pos[2] - (np.abs(object_rot) @ half)[2])
    top_face = f"{'+-'[bool(axes[2, vertical] < 0)]}{_AXES[vertical]}"

    candidates, reasons = [], []  # candidates: (kind, label, pick_rot, place_rot)
    for k in horizontal:
        across = horizontal[1 - horizontal.index(k)]
        for sign in (1.0, -1.0):
            approach = _horizontal(sign * axes[:, k])
            face = f"{'-+'[bool(sign < 0)]}{_AXES[k]}"
            if approach @ towards < MIN_APPROACH_ALIGNMENT:
                reasons.append(
                    f"side grasp from {face}: approach not away from the robot "
                    f"(cosine {approach @ towards:.2f} < {MIN_APPROACH_ALIGNMENT})"
                )
                continue
            for roll in (1.0, -1.0):
                x_axis = roll * up
                pick_rot = np.column_stack([x_axis, np.cross(approach, x_axis), approach])
                placed = np.column_stack([x_axis, np.cross(into, x_axis), into])
                label = (
                    f"side grasp from {face} of the object, fingers across its {_AXES[across]} "
                    f"axis, palm x {'up' if roll > 0 else 'down'}"
                )
                candidates.append(("side", label, pick_rot, placed))
    if top:
        down = -up
        turn = _rot_z(_yaw(into) - _yaw(towards))
        for k in horizontal:
            for sign in (1.0, -1.0):
                fingers = sign * _horizontal(axes[:, k])
                x_axis = np.cross(fingers, down)
                pick_rot = np.column_stack([x_axis, fingers, down])
                x_place = turn @ x_axis
                placed = np.column_stack([x_place, np.cross(down, x_place), down])
                label = (
                    f"top grasp from {top_face} of the object, fingers across its {_AXES[k]} "
                    f"axis, palm x {_direction_words(x_axis, towards)}"
                )
                candidates.append(("top", label, pick_rot, placed))

    grasps = []
    for kind, label, pick_rot, placed_rot in candidates:
        fit, why = _fit(object_pos, object_rot, half, pick_rot, hand, bottom)
        if why is not None:  # only the support check tells the palm's two rolls apart
            where = label if why.startswith("the open hand") else label.rsplit(", palm x", 1)[0]
            reasons.append(f"{where}: {why}")
            continue
        palm_T_obj = (fit["center"], pick_rot.T @ object_rot)
        placed_pos = place_pos - placed_rot @ palm_T_obj[0]
        grasps.append(
            Grasp(
                pick_pos=fit["pick_pos"],
                pick_rot=pick_rot,
                place_pos=placed_pos,
                place_rot=placed_rot,
                palm_T_object=palm_T_obj,
                pre_pick_pos=fit["pick_pos"] - PRE_PICK_DISTANCE * pick_rot[:, 2],
                pre_place_pos=placed_pos - PRE_PLACE_DISTANCE * into + PRE_PLACE_LIFT * up,
                post_pick_pos=fit["pick_pos"] + POST_PICK_LIFT * up,
                label=label,
                kind=kind,
                coverage=fit["coverage"],
                finger_width=fit["finger_width"],
                standoff=fit["standoff"],
                depth=fit["depth"],
            )
        )
    if not grasps:
        raise SceneError(
            f"no grasp fits the object (half extents {np.round(half, 4).tolist()} m): "
            + "; ".join(dict.fromkeys(reasons))
        )
    # best covered, then centred nearest the pads' centre, then side before top, then the
    # approach nearest the robot-to-object direction (stable: ties keep the order above)
    return sorted(
        grasps,
        key=lambda g: (
            -g.coverage,
            round(abs(g.depth - hand.pad_center), 9),
            KINDS.index(g.kind),
            -round(float(g.pick_rot[:, 2] @ towards), 9),
        ),
    )
