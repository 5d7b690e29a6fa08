"""Pick and place poses of the palm, from an object's principal axes (the paper's rule).

Pick: the palm 3 cm from the object's centre towards the robot, its approach axis (+z) along a
horizontal principal axis of the object that points away from the robot, the fingers (+-y)
closing across the other horizontal axis; both roll angles (palm +x up or down, i.e. the grasp
turned 180 deg about the approach axis) are candidates. Place: the object upright at the place
target, the palm approaching along the target site's +x (into the rack), the same grasp.
Each grasp also has a pre-grasp pose (backed off along the approach) and a pre-place pose
(backed out of the rack and lifted): the planner puts them at the waypoints before the pick
and the place, so the hand closes in and the object enters the rack on short straight moves.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import SceneError

PICK_OFFSET = 0.03
"""Palm distance from the object's centre towards the robot [m] (the paper's 3 cm)."""
MAX_OPENING = 0.137
"""Pad separation of the open gripper [m]."""
FINGER_CLEARANCE = 0.02
"""Smallest free space between a pad and the object when the gripper is open [m]."""
PRE_PICK_DISTANCE = 0.12
"""The pre-grasp pose: the pick pose backed off this far along the approach axis [m], so the
hand reaches the object on a straight line with its final orientation."""
PRE_PLACE_DISTANCE = 0.10
"""The pre-place pose: the place pose backed off this far out of the rack [m] ..."""
PRE_PLACE_LIFT = 0.04
"""... and this much higher, so the carried object enters the rack above its board [m]."""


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
    label: str
    """Which principal axis the palm approaches along and which way it is rolled."""


def principal_frame(rot: np.ndarray, half_extents: np.ndarray):
    """An object's principal axes (columns) and half extents along them, vertical axis last."""
    vertical = int(np.argmax(np.abs(rot[2, :])))
    horizontal = [k for k in range(3) if k != vertical]
    return rot, half_extents, vertical, horizontal


def grasp_candidates(
    object_pos: np.ndarray,
    object_rot: np.ndarray,
    half_extents: np.ndarray,
    robot_xy: np.ndarray,
    place_pos: np.ndarray,
    place_rot: np.ndarray,
) -> list[Grasp]:
    """Every admissible grasp of a box-like object (see the module docstring)."""
    axes, half, _vertical, horizontal = principal_frame(object_rot, half_extents)
    up = np.array([0.0, 0.0, 1.0])
    towards_object = np.append(object_pos[:2] - robot_xy, 0.0)
    towards_object /= max(np.linalg.norm(towards_object), 1e-9)
    grasps = []
    for k in horizontal:
        across = horizontal[1 - horizontal.index(k)]
        if 2 * half[across] > MAX_OPENING - 2 * FINGER_CLEARANCE:
            continue  # does not fit between the open pads
        for sign in (1.0, -1.0):
            approach = sign * axes[:, k]
            approach = approach - approach[2] * up
            approach /= np.linalg.norm(approach)
            if approach @ towards_object < 0.3:
                continue  # would reach from the far side
            for roll in (1.0, -1.0):
                x_axis = roll * up
                pick_rot = np.column_stack([x_axis, np.cross(approach, x_axis), approach])
                pick_pos = object_pos - PICK_OFFSET * approach
                palm_T_obj = (pick_rot.T @ (object_pos - pick_pos), pick_rot.T @ object_rot)
                # place: approach along the target's +x, the same grasp, object upright
                into = place_rot[:, 0] - place_rot[2, 0] * up
                into /= np.linalg.norm(into)
                placed_rot = np.column_stack([x_axis, np.cross(into, x_axis), into])
                placed_pos = place_pos - placed_rot @ palm_T_obj[0]
                grasps.append(
                    Grasp(
                        pick_pos=pick_pos,
                        pick_rot=pick_rot,
                        place_pos=placed_pos,
                        place_rot=placed_rot,
                        palm_T_object=palm_T_obj,
                        pre_pick_pos=pick_pos - PRE_PICK_DISTANCE * approach,
                        pre_place_pos=placed_pos - PRE_PLACE_DISTANCE * into + PRE_PLACE_LIFT * up,
                        label=f"approach {'+-'[sign < 0]}axis{k}, palm x {'up' if roll > 0 else 'down'}",
                    )
                )
    if not grasps:
        raise SceneError(
            "no grasp fits the object: its horizontal extents must leave "
            f"{FINGER_CLEARANCE} m on each side between pads {MAX_OPENING} m apart, and one "
            "horizontal principal axis must point away from the robot"
        )
    return grasps
