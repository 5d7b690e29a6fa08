"""Seeds: batched inverse kinematics for the pick and place poses, and trajectories through them.

IK is the planner's own problem with one waypoint (``T = 1``): the pose equality, the joint
limits and the collision rows at that configuration, the cost pulling towards the start. It is
solved from random restarts that place the base around the target (facing it, at arm's length)
with random arm joints (the planner solves all restarts of all grasps in one vmapped call). Trajectory seeds interpolate linearly
from the start through the pre-pick, pick, pre-place and place configurations, plus Gaussian
noise off them. A pre-pose is its pose moved by a translation at the same orientation, so its
configuration is the pose's IK solution with the base and the arm lift moved by that translation
(``translated``): every pose equality of a seed holds from the start, and the solver works on
the collisions and the tilt.
"""

from __future__ import annotations

import numpy as np

from .kinematics import Robot

REACH = (0.45, 0.75)
"""Distance range of the base centre behind the palm target along the approach [m]."""
SHOULDER_OFFSET = 0.078
"""The shoulder's lateral offset (+y of the base) [m]."""


def ik_restarts(
    robot: Robot,
    target_pos: np.ndarray,
    target_rot: np.ndarray,
    count: int,
    rng: np.random.Generator,
    yaw_reference: float,
) -> np.ndarray:
    """Random initial configurations for IK towards one palm pose (host-side)."""
    approach = target_rot[:, 2].copy()
    approach[2] = 0.0
    if np.linalg.norm(approach) < 1e-6:  # vertical approach: any heading
        heading = rng.uniform(-np.pi, np.pi, count)
    else:
        heading = np.full(count, np.arctan2(approach[1], approach[0]))
    heading = heading + rng.normal(0.0, 0.3, count)
    distance = rng.uniform(*REACH, count)
    lateral = SHOULDER_OFFSET + rng.normal(0.0, 0.05, count)
    fwd = np.stack([np.cos(heading), np.sin(heading)], 1)
    left = np.stack([-np.sin(heading), np.cos(heading)], 1)
    base = target_pos[:2] - distance[:, None] * fwd - lateral[:, None] * left
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, 0.0)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, 0.0)
    q = rng.uniform(lo, hi, size=(count, robot.num_q))
    q[:, 0:2] = base
    q[:, 2] = wrap_near(heading, yaw_reference)
    return q


BASE_X, BASE_Y, ARM_LIFT = "base_x", "base_y", "arm_lift_joint"
"""The planning joints that translate the palm in the world without turning it: the omni
base's x and y (world axes) and the arm lift (world z)."""


def translated(robot: Robot, q: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Configurations ``q`` (..., N) with the palm moved by the world translation ``offset``
    (3,) [m] at the same orientation: the base takes the horizontal part, the arm lift the
    vertical part (clipped to its limits, where the move is then not exact)."""
    names = robot.planning_joint_names
    x, y, lift = (names.index(n) for n in (BASE_X, BASE_Y, ARM_LIFT))
    out = np.array(q, dtype=float, copy=True)
    out[..., x] += offset[0]
    out[..., y] += offset[1]
    out[..., lift] = np.clip(out[..., lift] + offset[2], robot.q_lower[lift], robot.q_upper[lift])
    return out


def wrap_near(angle: np.ndarray, reference: float) -> np.ndarray:
    """``angle`` shifted by multiples of 2 pi to within pi of ``reference``."""
    return reference + (np.asarray(angle) - reference + np.pi) % (2 * np.pi) - np.pi


def interpolate_seeds(
    q_start: np.ndarray,
    anchors: list[tuple[int, np.ndarray]],
    num_waypoints: int,
    noise: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Waypoints q_1..q_T (S, T, N): piecewise linear from ``q_start`` through the anchor
    configurations ``(waypoint, q (S, N))``, plus noise (per-joint std) off the anchors."""
    count = anchors[0][1].shape[0]
    knots_t = [0] + [t for t, _ in anchors]
    knots_q = [np.broadcast_to(q_start, (count, q_start.shape[0]))] + [q for _, q in anchors]
    out = np.empty((count, num_waypoints, q_start.shape[0]))
    for t in range(1, num_waypoints + 1):
        k = (
            max(i for i, kt in enumerate(knots_t) if kt <= t)
            if t < knots_t[-1]
            else len(knots_t) - 2
        )
        t0, t1 = knots_t[k], knots_t[min(k + 1, len(knots_t) - 1)]
        frac = 1.0 if t1 == t0 else (t - t0) / (t1 - t0)
        out[:, t - 1] = (1 - frac) * knots_q[k] + frac * knots_q[min(k + 1, len(knots_q) - 1)]
    anchor_ts = {t for t, _ in anchors}
    for t in range(1, num_waypoints + 1):
        if t not in anchor_ts:
            out[:, t - 1] += rng.normal(0.0, 1.0, size=(count, q_start.shape[0])) * noise
    return out
