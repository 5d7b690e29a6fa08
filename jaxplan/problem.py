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
for the robot, for its hand, and for the carried object; and whether the object is carried. The
collision terms themselves are ``jaxplan.collision``'s kernel, called with those masks.
Before the pick the pick object is an obstacle (except for the hand on the final approach);
after it, it moves with the palm and is removed from the scene; its support surfaces (the table
top right after the pick, the rack right before and at the place) are intended contacts.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ._pytree import static_field as _static
from .collision import (
    CheckedDistances,
    CollisionCheck,
    Obstacles,
    RobotSpheres,
    SphereModel,
    SphereSet,
    box_distance_and_slopes,
    checked_distances,
    collision_check,
    collision_rows,
    collision_rows_and_jacobian,
    sphere_centres,
    sphere_model,
)
from .contacts import ContactRules, allowed_at
from .errors import ConfigurationError
from .kinematics import Robot, fk_one, frame_index, frame_one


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
    check_before: tuple[int, ...] = _static()
    """Per check point: the check point before it along the path (-1: the start)."""
    check_after: tuple[int, ...] = _static()
    """Per check point: the check point after it along the path (itself at the end)."""
    palm_frame: str = _static()
    """The constrained frame."""
    jacobian_rows: int = _static()
    """Collision rows (the largest ones) whose Jacobian a Gauss-Newton step uses per check
    point."""
    jacobian_pairs: int = _static()
    """Sphere pairs (the deepest ones among those rows') whose hinges enter that Jacobian."""
    sweep: int = _static()
    """1: the path between neighbouring check points is checked against the obstacles too
    (``swept_bound``); 0: the check points alone. Static: with 0 the bound's work (the
    clearances and their gradients at every check point and its neighbours) is left out of the
    compiled program, not computed and discarded."""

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
    spheres: SphereModel
    carried_up: Float[Array, " 3"]
    """The carried object's start-vertical axis in the palm frame (zero when nothing is
    carried): the object stays upright while the palm keeps it near the world's +z."""
    tilt_cos: Float[Array, ""]
    """Cosine of the largest tilt of the carried object from its start-vertical axis."""
    """The robot's spheres, then the carried object's (on the palm), and their checked pairs."""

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


def path_neighbours(points: list[tuple[int, int, float]]) -> tuple[list[int], list[int]]:
    """For check points ``check_points(...)``: the index of the check point before and after
    each along the path (-1 before the first: the start; the last is its own successor)."""
    order = sorted(range(len(points)), key=lambda c: points[c][0] + points[c][2])
    before, after = [0] * len(points), [0] * len(points)
    for k, c in enumerate(order):
        before[c] = order[k - 1] if k > 0 else -1
        after[c] = order[k + 1] if k + 1 < len(order) else c
    return before, after


def build_problem(
    robot: Robot,
    spheres: RobotSpheres,
    obstacles: Obstacles,
    q_start: np.ndarray,
    num_waypoints: int,
    pose_targets: list[tuple[int, np.ndarray, np.ndarray]],
    *,
    interp_points: int = 3,
    margin: float = 0.01,
    sweep: float = 0.0,
    weights: np.ndarray | None = None,
    contacts: ContactRules | None = None,
    pick_waypoint: int | None = None,
    place_waypoint: int | None = None,
    carried: SphereSet | None = None,
    carried_up: np.ndarray | None = None,
    tilt_limit_deg: float = 15.0,
    palm_frame: str = "hand_palm_link",
    jacobian_rows: int = 16,
    jacobian_pairs: int = 32,
    obstacle_slots: int | None = None,
) -> PlanningProblem:
    """Assemble a problem on the host.

    Args:
        spheres: the robot's sphere model (``Scene.spheres``).
        pose_targets: ``(waypoint, position, rotation)`` palm targets, waypoints in 1..T.
        sweep: 1 checks the straight path of every sphere between neighbouring check points
            against the obstacles, by a lower bound on its clearance (``swept_bound``);
            0 checks the check points alone.
        contacts: the task's contact rule (``jaxplan.contacts``): the pick object (an obstacle
            until it is carried; the hand may touch it on the final approach) and the supports
            the carried object may touch (the pick support right after the pick, the place
            support on the way into the place). None: no object, every obstacle always checked.
        pick_waypoint: where the object is grasped (0: carried from the start, as a two-step
            place plan is; None: nothing is picked).
        place_waypoint: where it is set down (None: nothing is placed).
        carried: the object's spheres in the palm frame, checked where it is carried (then it
            is removed from the scene).
        carried_up: the carried object's start-vertical axis in the palm frame (for a grasp
            whose palm rotation at the pick is ``R``: ``R^T e_z``); with ``tilt_limit_deg``
            [deg], the tilt bound of the carried object at every carried check point (a row
            beside the collision rows, ``tilt_row``). None: no bound.
        jacobian_rows: how many collision rows per check point (the largest) a Gauss-Newton
            step linearises; rows beyond them are still in the merit.
        jacobian_pairs: how many sphere-pair hinges of those rows (the largest) enter their
            Jacobian; the obstacle hinges of those rows always do.
        obstacle_slots: pad the obstacles (inactive, unnamed: ``Obstacles.in_slots``) to a
            multiple of this, so that scenes with other obstacles share compiled programs.
            None: the scene's obstacles as they are.
    """
    frame_index(robot, palm_frame)
    if num_waypoints < 1:
        raise ConfigurationError(f"num_waypoints must be at least 1; got {num_waypoints}")
    if jacobian_rows < 1:
        raise ConfigurationError(f"jacobian_rows must be at least 1; got {jacobian_rows}")
    if jacobian_pairs < 1:
        raise ConfigurationError(f"jacobian_pairs must be at least 1; got {jacobian_pairs}")
    if sweep not in (0, 1):
        raise ConfigurationError(f"sweep must be 0 (off) or 1 (on); got {sweep!r}")
    if not 0.0 < tilt_limit_deg <= 180.0:
        raise ConfigurationError(f"tilt_limit_deg must be in (0, 180]; got {tilt_limit_deg}")
    for t, _, _ in pose_targets:
        if not 1 <= t <= num_waypoints:
            raise ConfigurationError(f"pose waypoint {t} is outside 1..{num_waypoints}")
    points = check_points(num_waypoints, interp_points)
    before, after = path_neighbours(points)
    base_active = np.asarray(obstacles.active)
    robot_active = np.tile(base_active, (len(points), 1))
    hand_active = robot_active.copy()
    carried_active = np.zeros_like(robot_active)
    carrying = np.zeros(len(points), dtype=bool)
    names = obstacles.names
    pick_object = None if contacts is None else contacts.pick_object
    obj = [i for i, body in enumerate(obstacles.body_names) if body == pick_object]
    for c, (a, b, _) in enumerate(points):
        allowed = allowed_at(a, b, pick_waypoint, place_waypoint)
        if not allowed.carrying:
            if allowed.hand_object:
                hand_active[c, obj] = False  # final approach: the hand closes around the object
            continue
        robot_active[c, obj] = False
        hand_active[c, obj] = False
        if carried is not None:
            carrying[c] = True
            carried_active[c] = base_active
            carried_active[c, obj] = False
            if contacts is not None and allowed.pick_support:
                carried_active[c, names.index(contacts.pick_support)] = False
            if contacts is not None and allowed.place_support:
                carried_active[c, names.index(contacts.place_support)] = False
    if obstacle_slots is not None:
        obstacles = obstacles.in_slots(obstacle_slots)
        pad = ((0, 0), (0, len(obstacles) - robot_active.shape[1]))
        robot_active, hand_active, carried_active = (
            np.pad(m, pad) for m in (robot_active, hand_active, carried_active)
        )
    model = sphere_model(spheres, robot, carried, palm_frame)
    weights = np.ones(robot.num_q) if weights is None else np.asarray(weights, dtype=np.float64)
    if weights.shape != (robot.num_q,) or np.any(weights <= 0):
        raise ConfigurationError(f"weights must be {robot.num_q} positive numbers; got {weights}")
    return PlanningProblem(
        num_waypoints=num_waypoints,
        pose_waypoints=tuple(int(t) for t, _, _ in pose_targets),
        check_from=tuple(a for a, _, _ in points),
        check_to=tuple(b for _, b, _ in points),
        check_before=tuple(before),
        check_after=tuple(after),
        palm_frame=palm_frame,
        jacobian_rows=int(jacobian_rows),
        jacobian_pairs=int(jacobian_pairs),
        sweep=int(sweep),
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
        spheres=model,
        carried_up=jnp.zeros(3) if carried_up is None else jnp.asarray(carried_up, float),
        tilt_cos=jnp.asarray(np.cos(np.radians(tilt_limit_deg))),
    )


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
    p, r = frame_one(robot, q, aux, frame)
    return jnp.concatenate([p - pos, rotation_log(rot.T @ r)])


def pose_residual(robot: Robot, problem: PlanningProblem, Q: Array) -> Float[Array, "P 6"]:
    """Pose errors at the constrained waypoints."""
    if not problem.pose_waypoints:
        return jnp.zeros((0, 6), Q.dtype)
    qs = Q[jnp.array(problem.pose_waypoints) - 1]
    return jax.vmap(
        lambda q, p, r: pose_error_one(robot, q, p, r, problem.palm_frame, robot.aux_default)
    )(qs, problem.pose_pos, problem.pose_rot)


def collision_check_at(problem: PlanningProblem, c: int | Array) -> CollisionCheck:
    """What check point ``c`` checks: the problem's spheres and obstacles, with its masks over
    the obstacles per sphere group and whether the object is carried there."""
    return collision_check(
        problem.spheres,
        problem.obstacles,
        problem.robot_active[c],
        problem.hand_active[c],
        problem.carried_active[c],
        problem.carrying[c],
    )


TILT_LEVER = 0.1
"""Length that turns the tilt row (a cosine) into metres, like the collision rows: about the
half height of a grocery, so a tilt beyond the bound weighs like a displacement of its top."""
TILT_SLACK_DEG = 2.0
"""The row asks for this much less tilt than the bound, so that a converged plan keeps it."""


def tilt_excess(robot: Robot, problem: PlanningProblem, q: Array, c: int | Array, slack_deg=0.0):
    """How far the carried object's vertical axis is tilted beyond the bound (less
    ``slack_deg``) at check point ``c``, as ``cos(bound) - up_z`` (0 where it is within, or
    nothing is carried there)."""
    _, rot = frame_one(robot, q, robot.aux_default, problem.palm_frame)
    up_z = rot[2] @ problem.carried_up
    bound = jnp.arccos(jnp.clip(problem.tilt_cos, -1.0, 1.0)) - jnp.radians(slack_deg)
    excess = jnp.maximum(jnp.cos(jnp.maximum(bound, 0.0)) - up_z, 0.0)
    return jnp.where(problem.carrying[c], excess, 0.0)


def tilt_row_tolerance(problem: PlanningProblem) -> Array:
    """The tilt row (``tilt_row``) of a carried object tilted half ``TILT_SLACK_DEG`` short of
    the bound [m]: a row at most this is within the bound by half the slack, as a collision
    row at most half the margin is clear by half the margin (the solver's *usable* seeds)."""
    bound = jnp.arccos(jnp.clip(problem.tilt_cos, -1.0, 1.0))
    up = lambda slack_deg: jnp.cos(jnp.maximum(bound - jnp.radians(slack_deg), 0.0))  # noqa: E731
    return TILT_LEVER * (up(TILT_SLACK_DEG) - up(0.5 * TILT_SLACK_DEG))


def tilt_row(robot: Robot, problem: PlanningProblem, q: Array, c: int | Array) -> Array:
    """The tilt bound as one constraint row (1,) [m]: zero iff the carried object's tilt is
    within the bound less ``TILT_SLACK_DEG``."""
    return TILT_LEVER * tilt_excess(robot, problem, q, c, TILT_SLACK_DEG)[None]


def _lowest_on_chord(f_a: Array, g_a: Array, f_b: Array, g_b: Array) -> Array:
    """A lower bound on a convex clearance along a chord from a (t = 0) to b (t = 1), from
    its values ``f`` and its slopes ``g`` (d/dt) at both ends: the lowest point of the larger
    of the two tangents, never above either end."""
    crossing = (g_a < 0.0) & (g_b > 0.0)
    t = jnp.clip((f_b - g_b - f_a) / jnp.where(crossing, g_a - g_b, -1.0), 0.0, 1.0)
    low = jnp.where(crossing, f_a + g_a * t, jnp.where(g_a >= 0.0, f_a, f_b))
    return jnp.minimum(low, jnp.minimum(f_a, f_b))


def _chord_terms(robot: Robot, problem: PlanningProblem, Q: Array):
    """Per check point, sphere and obstacle (C, S, O): the clearance ``f`` (unmasked), the
    lower bounds on it along the chords to the check points before and after it (``f`` where
    the neighbour does not check the pair), and whether the pair is checked there.

    Written for XLA:CPU: every point of every check point flattened into one batch (no inner
    vmap), each neighbour's clearance and slope computed again beside the check point's own
    instead of gathered from a stored array, so that each output the caller takes is one
    elementwise loop over the sphere centres."""
    C = problem.num_checks
    first = problem.check_before.index(-1)
    configs = jnp.concatenate([problem.q_start[None], check_configurations(problem, Q)])
    centres = jax.vmap(
        lambda q: sphere_centres(problem.spheres, *fk_one(robot, q, robot.aux_default))
    )(configs)  # (C + 1, S, 3), the start first
    before = np.array([c + 1 for c in problem.check_before])
    after = np.array([c + 1 for c in problem.check_after])
    # the start checks what the first check point checks
    mask_of = np.concatenate([[first], np.arange(C)])
    masks = jax.vmap(lambda c: collision_check_at(problem, c).obstacle_mask)(jnp.arange(C))
    x, x_before, x_after = centres[1:], centres[before], centres[after]
    to_before, to_after = x_before - x, x_after - x
    radius = problem.spheres.radius[None, :, None]

    def distance_and_slopes(points, directions):
        flat = lambda y: y.reshape(-1, 3)  # noqa: E731
        d, slopes = box_distance_and_slopes(
            flat(points), problem.obstacles, [flat(v) for v in directions]
        )
        shape = (*points.shape[:2], -1)
        return d.reshape(shape) - radius, [g.reshape(shape) for g in slopes]

    f, (g_before, g_after) = distance_and_slopes(x, [to_before, to_after])
    # at the neighbour (t = 1 of the chord from this check point), the slope d/dt along the
    # same chord; the last check point is its own successor: a chord of length 0, slopes 0
    f_before, (h_before,) = distance_and_slopes(x_before, [to_before])
    f_after, (h_after,) = distance_and_slopes(x_after, [to_after])
    low_before = jnp.where(
        masks[mask_of[before]], _lowest_on_chord(f, g_before, f_before, h_before), f
    )
    low_after = jnp.where(masks[mask_of[after]], _lowest_on_chord(f, g_after, f_after, h_after), f)
    return f, low_before, low_after, masks


def chord_bounds(robot: Robot, problem: PlanningProblem, Q: Array):
    """Per check point, sphere and obstacle: its clearance ``f`` (C, S, O), +inf where the
    pair is not checked there, and a lower bound on the clearance along the straight path of
    the sphere's centre to the check points before and after it along the path (the start,
    with the first one's obstacles, before the first) (2, C, S, O) [m], +inf where unchecked.

    An obstacle is convex, so the clearance is a convex function along a straight line and
    lies above its tangents at both ends: ``f(t) >= f_a + g_a t`` and ``f(t) >= f_b - g_b (1 -
    t)`` on the chord ``t`` in [0, 1] from a to b (``g`` the clearance gradient times the
    chord). The bound is the lowest point of the larger of the two: the clearance at an end
    where the motion leaves the obstacle or passes it parallel to its face, less where it
    cuts past a corner between the ends; a neighbour that does not check the pair (the contact
    rule changes there) bounds nothing (the bound is the clearance itself)."""
    f, low_before, low_after, masks = _chord_terms(robot, problem, Q)
    checked = lambda y: jnp.where(masks, y, jnp.inf)  # noqa: E731
    return checked(f), jnp.stack([checked(low_before), checked(low_after)])


def swept_bound(robot: Robot, problem: PlanningProblem, Q: Array) -> Float[Array, "C S O"] | None:
    """Per check point, sphere and obstacle: the lower bound on their clearance along the
    straight paths to both neighbouring check points (``chord_bounds``' two, the smaller) [m],
    +inf where the pair is not checked; held constant in the linearisation (no gradient). The
    solver's collision rows hinge it in place of the check point's own clearance, with the
    own clearance's gradient: a step that moves the check point off the obstacle raises the
    bound with it. None where ``problem.sweep`` is 0 (the rows hinge the check points' own
    clearances)."""
    if not problem.sweep:
        return None
    return _swept_bound(robot, problem, jax.lax.stop_gradient(Q))


def _swept_bound(robot: Robot, problem: PlanningProblem, Q: Array) -> Array:
    _, low_before, low_after, masks = _chord_terms(robot, problem, Q)
    return jnp.where(masks, jnp.minimum(low_before, low_after), jnp.inf)


def swept_clearance(robot: Robot, problem: PlanningProblem, Q: Array) -> Float[Array, ""]:
    """The smallest lower bound on the clearance to the obstacles along the straight paths of
    the spheres between neighbouring check points (``chord_bounds``) [m]; +inf when
    ``problem.sweep`` is 0."""
    if not problem.sweep:
        return jnp.asarray(jnp.inf, Q.dtype)
    return jnp.min(_swept_bound(robot, problem, Q))


def collision_rows_at(
    robot: Robot, problem: PlanningProblem, q: Array, c: int | Array, bound=None
) -> Array:
    """The constraint rows of check point ``c``: one per sphere (robot, then carried):
    sqrt(sum of squared hinges of its pairs), all zero iff every checked pair is clear by the
    margin [m] (``collision.collision_rows``), against the obstacles the clearances ``bound``
    (S, O) if given (``swept_bound`` at ``c``) instead of the check point's own; then the tilt
    row (``tilt_row``)."""
    check = collision_check_at(problem, c)
    rows = collision_rows(robot, check, q, problem.margin, obstacle_clearance=bound)
    return jnp.concatenate([rows, tilt_row(robot, problem, q, c)])


def collision_rows_and_jacobian_at(
    robot: Robot, problem: PlanningProblem, q: Array, c, bound=None
) -> tuple[Array, Array]:
    """The rows and their Jacobian w.r.t. q, (R,) and (R, N): the collision rows' in closed
    form, for the problem's ``jacobian_rows`` largest rows and their ``jacobian_pairs`` deepest
    pair hinges (``collision.collision_rows_and_jacobian``), the tilt row's by forward-mode
    differentiation of the palm's orientation; ``bound`` as in ``collision_rows_at``."""
    check = collision_check_at(problem, c)
    rows, jac = collision_rows_and_jacobian(
        robot, check, q, problem.margin, problem.jacobian_rows, problem.jacobian_pairs,
        obstacle_clearance=bound,
    )  # fmt: skip
    tilt = tilt_row(robot, problem, q, c)
    tilt_jac = jax.jacfwd(lambda x: tilt_row(robot, problem, x, c))(q)
    return jnp.concatenate([rows, tilt]), jnp.concatenate([jac, tilt_jac])


def checked_distances_at(
    robot: Robot, problem: PlanningProblem, q: Array, c: int | Array
) -> CheckedDistances:
    """Every clearance checked at check point ``c`` [m], +inf where unchecked: per sphere
    against each obstacle and each partner slot (``collision.checked_distances``)."""
    return checked_distances(robot, collision_check_at(problem, c), q)


def min_clearance_at(robot: Robot, problem: PlanningProblem, q: Array, c: int | Array) -> Array:
    """The smallest checked clearance at one check point [m] (margin not subtracted)."""
    return checked_distances_at(robot, problem, q, c).minimum()
