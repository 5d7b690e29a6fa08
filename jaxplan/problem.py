"""The pick-and-place trajectory problem: waypoints, residuals and their structure.

Decision variables: ``Q = q_1 .. q_T`` (T, 8); ``q_0`` is the fixed start. Residual groups:

- cost: ``w * (q_{t+1} - q_t)`` for t = 0 .. T-1 (sum of squared joint steps, per-joint weights);
- pose equalities: the palm's 6D error (position; rotation log) at the constrained waypoints;
- collision rows at every *check point*: each waypoint and ``interp_points`` points on the
  straight line between consecutive waypoints (so that motion between waypoints is checked);
  one row per robot sphere (and carried-object sphere): ``sqrt(sum of squared hinges)`` of its
  pairs, zero iff all of them are clear by the margin;
- joint limits: box constraints (the solver projects onto them).

Every residual touches one waypoint (pose, collision at a waypoint) or two consecutive ones (cost,
interpolated check points), which the solver exploits (block-tridiagonal normal equations).

Which obstacles a check point sees is data, not code: per check point, masks over the obstacles
for the robot, for its hand, and for the carried object; and whether the object is carried.
Before the pick the pick object is an obstacle (except for the hand on the final approach);
after it, it moves with the palm and is removed from the scene; its support surfaces (the table
top right after the pick, the rack right before and at the place) are intended contacts.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ._pytree import static_field as _static
from .collision import (
    Obstacles,
    SphereSet,
    _safe_sqrt,
)
from .errors import ConfigurationError
from .kinematics import Robot, _fk_one, _frame_one, angular_jacobian, frame_index


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PlanningProblem:
    """One trajectory problem for one robot in one scene (a pytree; batch it with vmap)."""

    num_waypoints: int = _static()
    """T: number of free waypoints after the start."""
    pose_waypoints: tuple[int, ...] = _static()
    """Waypoint index (1..T) of each palm pose constraint."""
    check_from: tuple[int, ...] = _static()
    """Per check point: index (0..T) of the waypoint it starts from."""
    check_to: tuple[int, ...] = _static()
    """Per check point: index (0..T) of the waypoint it goes to (equal for a waypoint itself)."""
    palm_frame: str = _static()
    """The constrained frame."""
    jacobian_rows: int = _static()
    """Collision rows (the largest ones) whose Jacobian a Gauss-Newton step uses per check
    point."""
    jacobian_pairs: int = _static()
    """Sphere pairs (the deepest ones among those rows') whose hinges enter that Jacobian."""

    q_start: Float[Array, " N"]
    """Fixed start configuration [m, rad]."""
    weights: Float[Array, " N"]
    """Per-joint weights of the joint-step cost (1 = plain sum of squares)."""
    q_lower: Float[Array, " N"]
    """Lower joint limits (-inf where unlimited)."""
    q_upper: Float[Array, " N"]
    """Upper joint limits (+inf where unlimited)."""
    pose_pos: Float[Array, "P 3"]
    """Target palm positions, world frame [m]."""
    pose_rot: Float[Array, "P 3 3"]
    """Target palm orientations, world frame."""
    check_alpha: Float[Array, " C"]
    """Per check point: interpolation fraction between its two waypoints."""
    robot_active: Bool[Array, "C O"]
    """Obstacles checked against the robot's spheres (hand excepted) at each check point."""
    hand_active: Bool[Array, "C O"]
    """Obstacles checked against the hand's spheres at each check point."""
    carried_active: Bool[Array, "C O"]
    """Obstacles checked against the carried object (all False when nothing is carried)."""
    carrying: Bool[Array, " C"]
    """Whether the object is in the hand at each check point."""
    margin: Float[Array, ""]
    """Collision margin: every checked pair must be at least this far apart [m]."""
    obstacles: Obstacles
    """The scene's obstacles (the masks above select among them)."""
    sphere_body: Int[Array, " S"]
    """Link (index into ``robot.body_names``) of every sphere: the robot's, then the carried
    object's (on the palm)."""
    sphere_local: Float[Array, "S 3"]
    """Sphere centres in their link frames [m]."""
    sphere_radius: Float[Array, " S"]
    """Sphere radii [m]."""
    sphere_group: Int[Array, " S"]
    """0: robot, 1: the hand (wrist, palm, fingers), 2: carried object."""
    sphere_skip_planes: Bool[Array, " S"]
    """Spheres not checked against planes (the base on the floor)."""
    partner: Int[Array, "S K"]
    """Sphere pairs, as a padded partner table: row s lists the spheres paired with s."""
    partner_valid: Bool[Array, "S K"]
    """Which partner slots hold a pair."""
    partner_needs_carry: Bool[Array, "S K"]
    """Pairs with a carried sphere (checked only while carrying)."""

    @property
    def num_checks(self) -> int:
        return len(self.check_from)


def check_points(num_waypoints: int, interp_points: int) -> list[tuple[int, int, float]]:
    """(from, to, alpha) of every check point: each waypoint 1..T, and ``interp_points`` evenly
    spaced points strictly inside each segment (t, t+1), t = 0..T-1."""
    points = [(t, t, 0.0) for t in range(1, num_waypoints + 1)]
    for t in range(num_waypoints):
        for k in range(interp_points):
            points.append((t, t + 1, (k + 1) / (interp_points + 1)))
    return points


def build_problem(
    robot: Robot,
    obstacles: Obstacles,
    q_start: np.ndarray,
    num_waypoints: int,
    pose_targets: list[tuple[int, np.ndarray, np.ndarray]],
    *,
    interp_points: int = 3,
    margin: float = 0.01,
    weights: np.ndarray | None = None,
    pick_object: str | None = None,
    pick_waypoint: int | None = None,
    carried: SphereSet | None = None,
    carry_from: int | None = None,
    pick_support: str | None = None,
    place_support: str | None = None,
    palm_frame: str = "hand_palm_link",
    jacobian_rows: int = 16,
    jacobian_pairs: int = 32,
) -> PlanningProblem:
    """Assemble a problem on the host.

    Args:
        pose_targets: ``(waypoint, position, rotation)`` palm targets, waypoints in 1..T.
        pick_object: the object to pick: an obstacle until the pick; the hand may touch it on
            the segment that reaches ``pick_waypoint``.
        carried: the object's spheres in the palm frame, carried from waypoint ``carry_from``
            on (check points on segments that start at or after it); it is removed from the
            scene there.
        pick_support / place_support: obstacles the carried object may touch right after the
            pick (first carried segment) and on the last segment and at the last waypoint.
        jacobian_rows: how many collision rows per check point (the largest) a Gauss-Newton
            step linearises; rows beyond them are still in the merit.
        jacobian_pairs: how many sphere-pair hinges of those rows (the largest) enter their
            Jacobian; the obstacle hinges of those rows always do.
    """
    frame_index(robot, palm_frame)
    if num_waypoints < 1:
        raise ConfigurationError(f"num_waypoints must be at least 1; got {num_waypoints}")
    if jacobian_rows < 1:
        raise ConfigurationError(f"jacobian_rows must be at least 1; got {jacobian_rows}")
    if jacobian_pairs < 1:
        raise ConfigurationError(f"jacobian_pairs must be at least 1; got {jacobian_pairs}")
    for t, _, _ in pose_targets:
        if not 1 <= t <= num_waypoints:
            raise ConfigurationError(f"pose waypoint {t} is outside 1..{num_waypoints}")
    points = check_points(num_waypoints, interp_points)
    base_active = np.asarray(obstacles.active)
    robot_active = np.tile(base_active, (len(points), 1))
    hand_active = robot_active.copy()
    carried_active = np.zeros_like(robot_active)
    carrying = np.zeros(len(points), dtype=bool)
    names = obstacles.names
    obj = [i for i, body in enumerate(obstacles.body_names) if pick_object and body == pick_object]
    for c, (a, b, _) in enumerate(points):
        # carried on segments that start at or after carry_from, and at waypoints after it
        carried_here = carry_from is not None and (a > carry_from or (a == carry_from and b > a))
        if pick_waypoint is not None and b == pick_waypoint and not carried_here:
            hand_active[c, obj] = False  # final approach: the hand closes around the object
        if not carried_here:
            continue
        robot_active[c, obj] = False
        hand_active[c, obj] = False
        if carried is not None:
            carrying[c] = True
            carried_active[c] = base_active
            carried_active[c, obj] = False
            if pick_support and a == carry_from:
                carried_active[c, names.index(pick_support)] = False
            if place_support and b == num_waypoints:
                carried_active[c, names.index(place_support)] = False
    tables = _sphere_tables(robot, carried, palm_frame)
    weights = np.ones(robot.num_q) if weights is None else np.asarray(weights, dtype=np.float64)
    if weights.shape != (robot.num_q,) or np.any(weights <= 0):
        raise ConfigurationError(f"weights must be {robot.num_q} positive numbers; got {weights}")
    return PlanningProblem(
        num_waypoints=num_waypoints,
        pose_waypoints=tuple(int(t) for t, _, _ in pose_targets),
        check_from=tuple(a for a, _, _ in points),
        check_to=tuple(b for _, b, _ in points),
        palm_frame=palm_frame,
        jacobian_rows=int(jacobian_rows),
        jacobian_pairs=int(jacobian_pairs),
        q_start=jnp.asarray(q_start),
        weights=jnp.asarray(weights),
        q_lower=robot.q_lower,
        q_upper=robot.q_upper,
        pose_pos=jnp.asarray(np.array([p for _, p, _ in pose_targets]).reshape(-1, 3)),
        pose_rot=jnp.asarray(np.array([r for _, _, r in pose_targets]).reshape(-1, 3, 3)),
        check_alpha=jnp.asarray(np.array([alpha for _, _, alpha in points])),
        robot_active=jnp.asarray(robot_active),
        hand_active=jnp.asarray(hand_active),
        carried_active=jnp.asarray(carried_active),
        carrying=jnp.asarray(carrying),
        margin=jnp.asarray(margin),
        obstacles=obstacles,
        **tables,
    )


def _balanced_owners(
    pairs: list[tuple[int, int, bool]], num_spheres: int
) -> list[list[tuple[int, bool]]]:
    """Each pair listed under one of its two spheres, so that the longest list (the width of
    the padded partner table, i.e. the pair work per check point) is short: greedily, then
    pairs moved off the longest lists while that shortens them."""
    lists: list[list[tuple[int, bool]]] = [[] for _ in range(num_spheres)]
    for i, j, needs in pairs:
        owner, other = (i, j) if len(lists[i]) <= len(lists[j]) else (j, i)
        lists[owner].append((other, needs))
    moved = True
    while moved:
        moved = False
        width = max((len(x) for x in lists), default=0)
        for s in range(num_spheres):
            if len(lists[s]) < width:
                continue
            for k, (other, needs) in enumerate(lists[s]):
                if len(lists[other]) + 1 < width:
                    lists[other].append((s, needs))
                    del lists[s][k]
                    moved = True
                    break
    return lists


def _sphere_tables(robot: Robot, carried: SphereSet | None, palm_frame: str) -> dict:
    """The robot's and the carried object's spheres, and every checked pair as a padded partner
    table (a pair is listed once, under one of its spheres, see ``_balanced_owners``)."""
    body = np.asarray(robot.sphere_body)
    num_robot = len(body)
    local = np.asarray(robot.sphere_center)
    radius = np.asarray(robot.sphere_radius)
    hand = np.asarray(robot.sphere_holds_object)
    group = np.where(hand, 1, 0)
    skip = np.asarray(robot.sphere_skip_planes)
    pairs = [(int(i), int(j), False) for i, j in np.asarray(robot.self_pairs)]
    if carried is not None and carried.radius.shape[0]:
        palm = robot.body_names.index(palm_frame)
        k = carried.radius.shape[0]
        body = np.concatenate([body, np.full(k, palm)])
        local = np.concatenate([local, np.asarray(carried.center)])
        radius = np.concatenate([radius, np.asarray(carried.radius)])
        group = np.concatenate([group, np.full(k, 2)])
        skip = np.concatenate([skip, np.zeros(k, bool)])
        pairs += [
            (s, num_robot + o, True) for o in range(k) for s in range(num_robot) if not hand[s]
        ]
    lists = _balanced_owners(pairs, len(body))
    width = max(1, max(len(x) for x in lists))
    partner = np.zeros((len(body), width), np.int32)
    valid = np.zeros((len(body), width), bool)
    needs_carry = np.zeros((len(body), width), bool)
    for s, items in enumerate(lists):
        for k, (other, needs) in enumerate(items):
            partner[s, k], valid[s, k], needs_carry[s, k] = other, True, needs
    return {
        "sphere_body": jnp.asarray(body.astype(np.int32)),
        "sphere_local": jnp.asarray(local),
        "sphere_radius": jnp.asarray(radius),
        "sphere_group": jnp.asarray(group.astype(np.int32)),
        "sphere_skip_planes": jnp.asarray(skip),
        "partner": jnp.asarray(partner),
        "partner_valid": jnp.asarray(valid),
        "partner_needs_carry": jnp.asarray(needs_carry),
    }


# --------------------------------------------------------------------------- residuals


def full_path(problem: PlanningProblem, Q: Float[Array, "T N"]) -> Float[Array, "T+1 N"]:
    """Start and waypoints, (T+1, N)."""
    return jnp.concatenate([problem.q_start[None], Q], axis=0)


def check_configurations(problem: PlanningProblem, Q: Array) -> Float[Array, "C N"]:
    """The configuration at every check point."""
    path = full_path(problem, Q)
    a, b = jnp.array(problem.check_from), jnp.array(problem.check_to)
    alpha = problem.check_alpha[:, None]
    return (1.0 - alpha) * path[a] + alpha * path[b]


def cost_residual(problem: PlanningProblem, Q: Array) -> Float[Array, "T N"]:
    """``w * (q_{t+1} - q_t)``; the cost is its squared norm."""
    return problem.weights * jnp.diff(full_path(problem, Q), axis=0)


def rotation_log(rot: Float[Array, "3 3"]) -> Float[Array, " 3"]:
    """Rotation vector of a rotation matrix (axis times angle), smooth near the identity and
    well defined up to pi (through the quaternion, Shepperd's method)."""
    m = rot
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    cands = jnp.stack(
        [
            jnp.array([1.0 + trace, m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]),
            jnp.array([m[2, 1] - m[1, 2], 1.0 + m[0, 0] - m[1, 1] - m[2, 2], m[0, 1] + m[1, 0], m[0, 2] + m[2, 0]]),
            jnp.array([m[0, 2] - m[2, 0], m[0, 1] + m[1, 0], 1.0 - m[0, 0] + m[1, 1] - m[2, 2], m[1, 2] + m[2, 1]]),
            jnp.array([m[1, 0] - m[0, 1], m[0, 2] + m[2, 0], m[1, 2] + m[2, 1], 1.0 - m[0, 0] - m[1, 1] + m[2, 2]]),
        ]
    )  # fmt: skip
    pick = jnp.argmax(jnp.array([trace, m[0, 0], m[1, 1], m[2, 2]]))
    quat = cands[pick]
    quat = quat / jnp.linalg.norm(quat)
    quat = jnp.where(quat[0] < 0, -quat, quat)
    w, v = quat[0], quat[1:]
    n2 = jnp.sum(v * v)
    small = n2 < 1e-16
    n = jnp.sqrt(jnp.where(small, 1.0, n2))
    scale = jnp.where(small, 2.0 / w, 2.0 * jnp.arctan2(n, w) / n)
    return scale * v


def pose_error_one(robot: Robot, q: Array, pos: Array, rot: Array, frame: str, aux: Array) -> Array:
    """Palm pose error at one configuration: position error (world) and rotation log of
    ``R_target^T R`` (in the target frame), 6 entries [m, rad]."""
    p, r = _frame_one(robot, q, aux, frame)
    return jnp.concatenate([p - pos, rotation_log(rot.T @ r)])


def pose_residual(robot: Robot, problem: PlanningProblem, Q: Array) -> Float[Array, "P 6"]:
    """Pose errors at the constrained waypoints."""
    if not problem.pose_waypoints:
        return jnp.zeros((0, 6), Q.dtype)
    qs = Q[jnp.array(problem.pose_waypoints) - 1]
    return jax.vmap(
        lambda q, p, r: pose_error_one(robot, q, p, r, problem.palm_frame, robot.aux_default)
    )(qs, problem.pose_pos, problem.pose_rot)


def _sphere_centres(robot: Robot, problem: PlanningProblem, q: Array) -> Array:
    """World centres of the robot's spheres followed by the carried object's, (S+K, 3)."""
    return _centres_on_bodies(problem, *_fk_one(robot, q, robot.aux_default))


def _centres_on_bodies(problem: PlanningProblem, pos: Array, rot: Array) -> Array:
    """Sphere centres from the bodies' world poses, (S+K, 3)."""
    body, local = problem.sphere_body, problem.sphere_local
    rot_s = rot[body]
    # R @ c written out: an einsum over 3x3 blocks is a batched dot, which XLA:CPU neither
    # fuses nor vectorises well; three multiply-adds fuse with their neighbours
    offset = rot_s[..., 0] * local[:, None, 0] + rot_s[..., 1] * local[:, None, 1]
    return pos[body] + offset + rot_s[..., 2] * local[:, None, 2]


def _body_jacobians(robot: Robot, q: Array) -> tuple[Array, Array, Array, Array]:
    """Bodies' world positions (B, 3) and rotations (B, 3, 3), and the Jacobians of their
    origins' positions (B, 3, N) and of their angular velocities (B, 3, N): a point p fixed
    to body b moves with ``dp/dq = jv[b] + jw[b] x (p - pos[b])``."""

    def fk(x):
        poses = _fk_one(robot, x, robot.aux_default)
        return poses, poses

    (dpos, drot), (pos, rot) = jax.jacfwd(fk, has_aux=True)(q)
    return pos, rot, dpos, angular_jacobian(rot, drot)


def _dot3(a: list, b: list):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: list, b: list) -> list:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _generalised_force(force: Array, point: Array, body: Array, pos, jv, jw) -> Array:
    """``force . dpoint/dq`` (..., N) for each force (..., 3) acting at a point (..., 3) fixed
    to a body (...,): the force's virtual work, from the body's linear and angular Jacobians
    and the moment about its origin, written out coordinate by coordinate (no per-point
    Jacobians gathered, no batched dots)."""
    f = [force[..., i] for i in range(3)]
    lever = [point[..., i] - pos[body, i] for i in range(3)]
    moment = _cross(lever, f)
    jv_b, jw_b = jv[body], jw[body]  # (..., 3, N)
    return sum(f[i][..., None] * jv_b[..., i, :] + moment[i][..., None] * jw_b[..., i, :]
               for i in range(3))  # fmt: skip


def _box_distance_and_gradient(points: Array, obstacles) -> tuple[Array, Array]:
    """Signed distance (P, O) from points (P, 3) to every obstacle and its gradient w.r.t. the
    point (P, O, 3), in closed form (rounded boxes; planes). Written coordinate by coordinate
    on (P, O) arrays, so that XLA fuses it into a few elementwise loops."""
    rot, half = obstacles.rot[None], obstacles.half[None]  # (1, O, 3, 3), (1, O, 3)
    rel = [points[:, None, i] - obstacles.center[None, :, i] for i in range(3)]

    local = [_dot3(rel, [rot[..., j, i] for j in range(3)]) for i in range(3)]  # R^T rel
    q = [jnp.abs(local[i]) - half[..., i] for i in range(3)]
    outside = [jnp.maximum(x, 0.0) for x in q]
    norm_out = jnp.sqrt(_dot3(outside, outside))
    is_out = norm_out > 0
    q_max = jnp.maximum(jnp.maximum(q[0], q[1]), q[2])
    d_box = norm_out + jnp.minimum(q_max, 0.0) - obstacles.radius[None]
    # inside: the gradient is the outward normal of the nearest face (argmax of q, first wins)
    nearest = [
        (q[0] >= q[1]) & (q[0] >= q[2]),
        (q[1] > q[0]) & (q[1] >= q[2]),
        (q[2] > q[0]) & (q[2] > q[1]),
    ]
    inv_out = 1.0 / jnp.where(is_out, norm_out, 1.0)
    grad_local = [
        jnp.where(local[i] >= 0, 1.0, -1.0)
        * jnp.where(is_out, outside[i] * inv_out, nearest[i].astype(points.dtype))
        for i in range(3)
    ]
    normal = [rot[..., i, 2] for i in range(3)]  # planes: the third column
    plane = obstacles.is_plane[None]
    d = jnp.where(plane, _dot3(rel, normal), d_box)
    g = [
        jnp.where(plane, normal[i], _dot3(grad_local, [rot[..., i, j] for j in range(3)]))
        for i in range(3)
    ]
    return d, jnp.stack(g, axis=-1)


def _collision_terms(robot: Robot, problem: PlanningProblem, q: Array, c, with_jacobian: bool):
    """Masked clearances of every checked pair at check point ``c`` and, on request, the rows'
    Jacobian. Returns (rows (R,), jacobian (R, N) or None, smallest clearance).

    The Jacobian is computed for the ``problem.jacobian_rows`` largest rows only (the others are
    left zero), and within them for the ``problem.jacobian_pairs`` largest sphere-pair hinges
    (obstacle hinges all count): a row or hinge is zero, with zero gradient, unless its pair is
    within the margin, and few are at once, so this keeps the exact Gauss-Newton terms (exact
    while the budgets cover every nonzero hinge) at a fraction of the cost."""
    if with_jacobian:
        pos, rot, jv, jw = _body_jacobians(robot, q)
        body_motion = (pos, jv, jw)  # what _generalised_force needs of the bodies
        centres = _centres_on_bodies(problem, pos, rot)
    else:
        centres = _sphere_centres(robot, problem, q)
    radius = problem.sphere_radius
    m = problem.margin
    group = problem.sphere_group  # 0 robot, 1 hand, 2 carried
    active = jnp.stack(
        [
            problem.robot_active[c],
            problem.hand_active[c],
            problem.carried_active[c] & problem.carrying[c],
        ]
    )
    obs_mask = active[group] & ~(
        problem.sphere_skip_planes[:, None] & problem.obstacles.is_plane[None]
    )
    obs_mask = obs_mask & problem.obstacles.active[None]
    pair_mask = problem.partner_valid & (~problem.partner_needs_carry | problem.carrying[c])

    def hinges(centres_s, partners, radius_s, obs_mask_s, pair_mask_s):
        """Obstacle and pair hinges of some spheres, and what their gradients need."""
        d, grad = _box_distance_and_gradient(centres_s, problem.obstacles)
        d = d - radius_s[:, None]
        h = jnp.where(obs_mask_s, jnp.maximum(m - d, 0.0), 0.0)
        # coordinate by coordinate (as in _box_distance_and_gradient): one fused loop
        diff = [centres_s[:, None, i] - centres[:, i][partners] for i in range(3)]
        dist2 = diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2
        apart = dist2 > 0
        dist = jnp.sqrt(jnp.where(apart, dist2, 1.0)) * apart
        inv = 1.0 / jnp.where(apart, dist, 1.0)
        u = jnp.stack([x * inv for x in diff], axis=-1)
        d_pair = dist - radius_s[:, None] - radius[partners]
        hp = jnp.where(pair_mask_s, jnp.maximum(m - d_pair, 0.0), 0.0)
        return d, grad, h, d_pair, u, hp

    d, _, h, d_pair, _, hp = hinges(centres, problem.partner, radius, obs_mask, pair_mask)
    rows = _safe_sqrt(jnp.sum(h**2, axis=1) + jnp.sum(hp**2, axis=1))
    smallest = jnp.minimum(
        jnp.min(jnp.where(obs_mask, d, jnp.inf)), jnp.min(jnp.where(pair_mask, d_pair, jnp.inf))
    )
    if not with_jacobian:
        return rows, None, smallest
    k = min(problem.jacobian_rows, rows.shape[0])
    _, sel = jax.lax.top_k(rows, k)
    partners = problem.partner[sel]
    _, g, h, _, u, hp = hinges(centres[sel], partners, radius[sel], obs_mask[sel], pair_mask[sel])
    body = problem.sphere_body
    a_vec = -jnp.sum(h[..., None] * g, axis=1)  # d(row^2 / 2)/d centre_s from obstacles
    grad = _generalised_force(a_vec, centres[sel], body[sel], *body_motion)
    # pairs: only the problem.jacobian_pairs largest hinges of the selected rows (few pairs
    # are within the margin at once; the others have zero gradient)
    num_pairs = min(problem.jacobian_pairs, hp.size)
    _, top = jax.lax.top_k(hp.reshape(-1), num_pairs)
    row, slot = top // hp.shape[1], top % hp.shape[1]
    b_vec = -hp[row, slot][:, None] * u[row, slot]  # d(row^2 / 2)/d centre_s (minus partner)
    own, other = sel[row], partners[row, slot]
    pair_grad = _generalised_force(b_vec, centres[own], body[own], *body_motion)
    pair_grad = pair_grad - _generalised_force(b_vec, centres[other], body[other], *body_motion)
    grad = grad.at[row].add(pair_grad)
    jac_sel = grad / jnp.where(rows[sel] > 0, rows[sel], 1.0)[:, None]
    jac = jnp.zeros((rows.shape[0], q.shape[0]), q.dtype).at[sel].set(jac_sel)
    return rows, jac, smallest


def collision_rows_at(robot: Robot, problem: PlanningProblem, q: Array, c: int | Array) -> Array:
    """One row per sphere (robot, then carried): sqrt(sum of squared hinges of its pairs); all
    zero iff every checked pair is clear by the margin [m]."""
    return _collision_terms(robot, problem, q, c, with_jacobian=False)[0]


def collision_rows_and_jacobian_at(
    robot: Robot, problem: PlanningProblem, q: Array, c
) -> tuple[Array, Array]:
    """The rows and their Jacobian w.r.t. q, (R,) and (R, N), in closed form: each hinge's force
    (the distance gradient times the hinge) and its moment through the bodies' linear and
    angular Jacobians, no differentiation through the distances. Only the ``jacobian_rows``
    largest rows get a Jacobian (the others are zero), from their obstacle hinges and their
    ``jacobian_pairs`` deepest pair hinges: exact while those budgets cover every nonzero hinge."""
    rows, jac, _ = _collision_terms(robot, problem, q, c, with_jacobian=True)
    return rows, jac


def min_clearance_at(robot: Robot, problem: PlanningProblem, q: Array, c: int | Array) -> Array:
    """The smallest checked clearance at one check point [m] (margin not subtracted)."""
    return _collision_terms(robot, problem, q, c, with_jacobian=False)[2]
