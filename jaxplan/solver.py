"""Augmented-Lagrangian SQP for one trajectory problem (vmap it over seeds).

Outer loop (augmented Lagrangian): equality residuals ``h`` (palm pose errors; per-sphere
collision rows, which are >= 0 and zero iff clear by the margin) enter the merit
``sum ||cost||^2 + sum mu/2 ||h + lambda/mu||^2``; after each inner solve the multipliers are
updated (``lambda += mu h``) and the penalty grows by ``penalty_growth`` for the groups whose
violation did not fall below a quarter of the previous one (the classical rule).

Inner loop (the SQP step): Gauss-Newton / Levenberg-Marquardt on the cost and the collision
terms, with the linearised pose equalities enforced exactly in every step (a KKT system solved
through the Schur complement of its 6 rows per pose), so the pose errors converge quadratically;
each trial step is followed by a second-order correction of the pose equalities and accepted on
an exact-penalty merit. Joint limits are a box onto which every step is
projected. The normal equations are block-tridiagonal (T blocks of 8 x 8: each residual touches
one or two consecutive waypoints) and are solved by a block Thomas recursion, never forming the
dense Jacobian. Alternatively the inner loop is L-BFGS from optax on the augmented-Lagrangian
merit, pose equalities included (``SolverConfig(inner="lbfgs")``).

A seed stops once it satisfies its constraints (clear by the margin, pose errors well within
tolerance). ``solve_seeds`` runs the outer loop over a whole batch and stops a group of seeds
(a task's) early once the fraction ``SolverConfig.stop_fraction`` of it is *usable*: converged
and clear of everything by half the margin on the sphere model (the seeds still running then
would only polish the margin or converge late, at the cost of the whole batch's iterations);
the batch ends when every group has stopped.

Everything is in ``lax`` loops with static counts; tolerances and penalties are array leaves, so
changing numbers never recompiles. Per seed the result holds a status, the cost and the largest
violation of each kind.
"""

from __future__ import annotations

import dataclasses
import enum

import jax
import jax.numpy as jnp
import optax
from jaxtyping import Array, Float, Int

from ._pytree import static_field as _static
from .kinematics import Robot
from .problem import (
    PlanningProblem,
    check_configurations,
    collision_rows_and_jacobian_at,
    collision_rows_at,
    cost_residual,
    min_clearance_at,
    pose_error_one,
    pose_residual,
    swept_bound,
    swept_clearance,
    tilt_excess,
    tilt_row_tolerance,
)


class Status(enum.IntEnum):
    """Outcome of one seed."""

    CONVERGED = 0
    """Every constraint holds within tolerance (on the sphere model)."""
    INFEASIBLE = 1
    """Constraints still violated and no longer improving."""
    ITERATION_LIMIT = 2
    """Constraints still violated but still improving when the iterations ran out."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SolverConfig:
    """Solver settings: loop counts and the inner method are static; the rest are leaves."""

    outer_iterations: int = _static(default=6)
    """Augmented-Lagrangian updates."""
    inner_iterations: int = _static(default=8)
    """Levenberg-Marquardt (or L-BFGS) steps per outer iteration."""
    inner: str = _static(default="gauss-newton")
    """``"gauss-newton"`` (Levenberg-Marquardt, block-tridiagonal) or ``"lbfgs"`` (optax)."""
    pose_penalty: float | Array = 100.0
    """Initial penalty of the pose equalities (L-BFGS; Gauss-Newton enforces them in each step)."""
    collision_penalty: float | Array = 100.0
    """Initial penalty of the collision rows."""
    penalty_growth: float | Array = 10.0
    """Factor applied to a penalty whose violation did not shrink enough."""
    max_penalty: float | Array = 1e7
    """Largest penalty."""
    damping: float | Array = 1e-3
    """Initial Levenberg-Marquardt damping (relative to the normal matrix' diagonal)."""
    pose_correction: bool | Array = True
    """Gauss-Newton: every trial step is followed by a second-order correction of the pose
    equalities (``corrected_poses``); False: none (the results before it)."""
    carry_linearisation: bool | Array = True
    """Gauss-Newton: each outer iteration begins with the previous one's linearisation of its
    waypoints (only the multipliers changed); False: linearises them again (the same result,
    one linearisation more per outer iteration: the results before it)."""
    pose_merit_weight: float | Array = 1000.0
    """Gauss-Newton: weight of the pose errors' norms in the merit that accepts steps (an exact
    penalty: larger than the constraints' multipliers)."""
    position_tolerance: float | Array = 1e-3
    """Largest palm position error of a converged seed [m]."""
    rotation_tolerance: float | Array = 1e-2
    """Largest palm rotation error of a converged seed [rad]."""
    stop_fraction: float | Array = 1.0
    """``solve_seeds``: a group's seeds stop once this fraction of them is usable (converged and
    clear by half the margin); 1: each seed only once it has stopped by itself."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SolveResult:
    """One seed's outcome (a leading seed axis when vmapped)."""

    waypoints: Float[Array, "T N"]
    """Optimised waypoints q_1..q_T."""
    status: Int[Array, ""]
    """A ``Status`` value."""
    cost: Float[Array, ""]
    """Sum of weighted squared joint steps."""
    position_error: Float[Array, ""]
    """Largest palm position error at the constrained waypoints [m]."""
    rotation_error: Float[Array, ""]
    """Largest palm rotation error at the constrained waypoints [rad]."""
    min_clearance: Float[Array, ""]
    """Smallest checked clearance over all check points (sphere model) [m]."""
    limit_violation: Float[Array, ""]
    """Largest joint-limit violation [m or rad] (0: the solver projects onto the limits)."""


# --------------------------------------------------------------------------- linearisation


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Multipliers:
    pose: Array  # (P, 6)
    collision: Array  # (C, R)
    mu_pose: Array
    mu_collision: Array


def _merit_parts(robot, problem, Q):
    cost = cost_residual(problem, Q)
    pose = pose_residual(robot, problem, Q)
    configs = check_configurations(problem, Q)
    bound = swept_bound(robot, problem, Q)
    rows = jax.vmap(lambda q, c, b: collision_rows_at(robot, problem, q, c, b))(
        configs, jnp.arange(problem.num_checks), bound
    )
    return cost, pose, rows


def _merit(robot, problem, Q, lam: _Multipliers) -> Array:
    cost, pose, rows = _merit_parts(robot, problem, Q)
    return (
        jnp.sum(cost**2)
        + 0.5 * lam.mu_pose * jnp.sum((pose + lam.pose / lam.mu_pose) ** 2)
        + 0.5 * lam.mu_collision * jnp.sum((rows + lam.collision / lam.mu_collision) ** 2)
    )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Geometry:
    """What a linearisation of waypoints Q computes that does not depend on the multipliers:
    the pose errors e (P, 6) with their Jacobians J (P, 6, n), the collision rows r (C, R)
    (``_merit_parts``' rows) with their Jacobians Jr (C, R, n)."""

    e: Array
    J: Array
    r: Array
    Jr: Array


def _geometry(robot: Robot, problem: PlanningProblem, Q: Array) -> _Geometry:
    """The pose errors and the collision rows of Q with their Jacobians (``_Geometry``)."""
    e, J = _pose_errors_and_jacobians(robot, problem, Q)
    configs = check_configurations(problem, Q)  # each check point lies between two waypoints
    bound = swept_bound(robot, problem, Q)
    r, Jr = jax.vmap(lambda q, c, b: collision_rows_and_jacobian_at(robot, problem, q, c, b))(
        configs, jnp.arange(problem.num_checks), bound
    )
    return _Geometry(e, J, r, Jr)


def _normal_equations(problem: PlanningProblem, Q: Array, lam: _Multipliers, geo: _Geometry):
    """Gauss-Newton normal equations of the cost and collision terms at Q, from its geometry
    (``_geometry``) and the multipliers: block diagonal D (T, n, n), super-diagonal U
    (T-1, n, n), gradient g (T, n) and their merit (the pose equalities, whose errors and
    Jacobians ``geo`` holds, the step enforces separately)."""
    T, n = Q.shape
    dtype = Q.dtype
    w2 = problem.weights**2
    # cost: residual t couples q_t (t >= 1) and q_{t+1}
    D = jnp.broadcast_to(jnp.diag(w2), (T, n, n)) * 1.0
    D = D.at[:-1].add(jnp.diag(w2))
    U = jnp.broadcast_to(-jnp.diag(w2), (max(T - 1, 0), n, n)) * 1.0
    step = cost_residual(problem, Q) * problem.weights  # w^2 (q_{t+1} - q_t)
    g = step - jnp.concatenate([step[1:], jnp.zeros((1, n), dtype)], axis=0)
    merit = jnp.sum(cost_residual(problem, Q) ** 2)

    # collision rows: each check point's rows enter the blocks of the waypoints around it
    r, Jr = geo.r, geo.Jr
    H = 0.5 * lam.mu_collision * jnp.einsum("cri,crj->cij", Jr, Jr)
    gc = 0.5 * jnp.einsum("cri,cr->ci", Jr, lam.mu_collision * r + lam.collision)
    merit = merit + 0.5 * lam.mu_collision * jnp.sum((r + lam.collision / lam.mu_collision) ** 2)
    alpha = problem.check_alpha
    a = jnp.array(problem.check_from)
    b = jnp.array(problem.check_to)
    wa, wb = jnp.where(a > 0, 1.0 - alpha, 0.0), jnp.where(b > 0, alpha, 0.0)
    # waypoint check points have alpha = 0 and a = b: all weight on a
    D = D.at[jnp.maximum(a - 1, 0)].add(wa[:, None, None] ** 2 * H)
    D = D.at[jnp.maximum(b - 1, 0)].add(wb[:, None, None] ** 2 * H)
    g = g.at[jnp.maximum(a - 1, 0)].add(wa[:, None] * gc)
    g = g.at[jnp.maximum(b - 1, 0)].add(wb[:, None] * gc)
    if T > 1:
        both = (a > 0) & (b > a)
        U = U.at[jnp.clip(a - 1, 0, T - 2)].add(jnp.where(both, wa * wb, 0.0)[:, None, None] * H)
    return D, U, g, merit


def block_tridiagonal_solve(D: Array, U: Array, b: Array) -> Array:
    """Solve the symmetric block-tridiagonal system with diagonal blocks D (T, n, n),
    super-diagonal blocks U (T-1, n, n) (block (t, t+1)) and right-hand side b (T, n) or
    several right-hand sides b (T, n, m)."""
    if b.ndim == 2:
        return block_tridiagonal_solve(D, U, b[..., None])[..., 0]
    T = D.shape[0]
    if T == 1:
        return jnp.linalg.solve(D[0], b[0])[None]

    def forward(carry, inputs):
        d_prev, y_prev = carry
        d_i, u_prev, b_i = inputs
        m = jnp.linalg.solve(d_prev, u_prev).T  # U_{i-1}^T D'_{i-1}^{-1}
        d_new = d_i - m @ u_prev
        y_new = b_i - m @ y_prev
        return (d_new, y_new), (d_new, y_new)

    (_, _), (ds, ys) = jax.lax.scan(forward, (D[0], b[0]), (D[1:], U, b[1:]))
    ds = jnp.concatenate([D[:1], ds])
    ys = jnp.concatenate([b[:1], ys])

    def backward(x_next, inputs):
        d_i, y_i, u_i = inputs
        x_i = jnp.linalg.solve(d_i, y_i - u_i @ x_next)
        return x_i, x_i

    x_last = jnp.linalg.solve(ds[-1], ys[-1])
    _, xs = jax.lax.scan(backward, x_last, (ds[:-1], ys[:-1], U), reverse=True)
    return jnp.concatenate([xs, x_last[None]])


def constrained_step(D: Array, U: Array, g: Array, idx: Array, e: Array, J: Array) -> Array:
    """The SQP step: minimise ``0.5 d^T H d + g^T d`` subject to ``e_p + J_p d[idx_p] = 0`` for
    every pose p, with H block-tridiagonal (D, U). Solved through the Schur complement of the
    6P constraint rows: ``H d = -g - A^T nu``, ``(A H^-1 A^T) nu = e - A H^-1 g``."""
    T, n = g.shape
    P = e.shape[0]
    if P == 0:
        return block_tridiagonal_solve(D, U, -g)
    # A^T as 6P columns, each nonzero only at its pose's waypoint
    at = jnp.zeros((T, n, P, 6), g.dtype).at[idx, :, jnp.arange(P), :].set(jnp.swapaxes(J, 1, 2))
    rhs = jnp.concatenate([-g[..., None], at.reshape(T, n, 6 * P)], axis=-1)
    x = block_tridiagonal_solve(D, U, rhs)
    h_g, h_a = x[..., 0], x[..., 1:]  # H^-1 (-g), H^-1 A^T

    def apply_a(v):  # A v for v (T, n, ...)
        return jnp.einsum("pri,pi...->pr...", J, v[idx]).reshape((6 * P, *v.shape[2:]))

    schur = apply_a(h_a) + 1e-12 * jnp.eye(6 * P, dtype=g.dtype)
    nu = jnp.linalg.solve(schur, e.reshape(-1) + apply_a(h_g))
    return h_g - h_a @ nu


def bounded_step(
    D: Array, U: Array, g: Array, idx: Array, e: Array, J: Array, Q: Array, lower, upper
) -> Array:
    """``constrained_step`` that respects the joint limits: the coordinates its unbounded step
    would take past a limit are held at that limit and the step is solved again for the others
    (the pose equalities then hold to first order with the limited joints fixed, instead of
    being broken by a projection afterwards). The held coordinates are eliminated exactly:
    their rows and columns become the identity, their known motion ``b`` moves to the right-hand
    sides (``g + H b`` and ``e + J b``)."""
    delta = constrained_step(D, U, g, idx, e, J)
    target = jnp.clip(Q + delta, lower, upper)
    held = target != Q + delta
    b = jnp.where(held, target - Q, 0.0)
    free = (~held).astype(g.dtype)
    hb = jnp.einsum("tij,tj->ti", D, b)
    if U.shape[0]:
        hb = hb.at[:-1].add(jnp.einsum("tij,tj->ti", U, b[1:]))
        hb = hb.at[1:].add(jnp.einsum("tji,tj->ti", U, b[:-1]))
    n = g.shape[1]
    D_free = D * free[:, :, None] * free[:, None, :] + (1.0 - free)[:, :, None] * jnp.eye(n)
    U_free = U * free[:-1, :, None] * free[1:, None, :]
    e_free = e + jnp.einsum("prn,pn->pr", J, b[idx])
    J_free = J * free[idx][:, None, :]
    again = constrained_step(D_free, U_free, free * (g + hb), idx, e_free, J_free) + b
    return jnp.where(jnp.any(held), again, delta)


def _project(problem: PlanningProblem, Q: Array) -> Array:
    return jnp.clip(Q, problem.q_lower, problem.q_upper)


def _pose_errors_and_jacobians(robot: Robot, problem: PlanningProblem, Q: Array):
    """The pose errors (P, 6) at the pose waypoints and their Jacobians (P, 6, n) in those
    waypoints' joints."""
    n = Q.shape[1]
    if not problem.pose_waypoints:
        return jnp.zeros((0, 6), Q.dtype), jnp.zeros((0, 6, n), Q.dtype)

    def pose_at(q, p, r):
        return pose_error_one(robot, q, p, r, problem.palm_frame, robot.aux_default)

    qs = Q[jnp.array(problem.pose_waypoints) - 1]
    e = jax.vmap(pose_at)(qs, problem.pose_pos, problem.pose_rot)
    J = jax.vmap(jax.jacfwd(pose_at))(qs, problem.pose_pos, problem.pose_rot)
    return e, J


def corrected_poses(robot: Robot, problem: PlanningProblem, Q: Array) -> Array:
    """A second-order correction of the pose equalities at ``Q`` (after a step that enforced
    them to first order): each pose waypoint moved by the least-norm Gauss-Newton step
    ``-J^T (J J^T)^-1 e`` of its pose error, projected onto the joint limits. A step's own
    pose error is second order in its length, and the merit weighs it by
    ``pose_merit_weight``: without the correction most trial steps far from the poses are
    rejected for it alone (the Maratos effect)."""
    if not problem.pose_waypoints:
        return Q
    e, J = _pose_errors_and_jacobians(robot, problem, Q)
    idx = jnp.array(problem.pose_waypoints, dtype=jnp.int32) - 1
    JJt = jnp.einsum("pri,psi->prs", J, J) + 1e-9 * jnp.eye(6, dtype=Q.dtype)
    dq = -jnp.einsum("pri,pr->pi", J, jnp.linalg.solve(JJt, e[..., None])[..., 0])
    return _project(problem, Q.at[idx].add(dq))


def _gauss_newton(robot, problem, Q, lam, config: SolverConfig, geo: _Geometry, fresh):
    """Levenberg-Marquardt SQP steps: the collision and cost terms are linearised into the
    damped block-tridiagonal normal equations, the pose equalities are enforced to first order
    exactly in every step and (``SolverConfig.pose_correction``) corrected to second order
    after it (``corrected_poses``); a step is accepted if it lowers the exact-penalty merit
    ``cost + collision AL terms + pose_merit_weight * sum_p ||e_p||``. Returns the last
    accepted waypoints and their geometry (``_Geometry``: pose errors and collision rows, with
    their Jacobians).

    The linearisation is written once, in the loop. ``fresh`` (not batched: the same for every
    seed): Q was not linearised before (the first outer iteration; or
    ``SolverConfig.carry_linearisation`` is off), and the loop's first pass
    linearises it (no step, accepted whatever the merit, the damping kept); otherwise ``geo``
    is Q's geometry, from the previous outer iteration's last pass (only the multipliers
    changed since), and the loop begins with the first trial step: one linearisation fewer
    per outer iteration. One copy of it in the program instead of two (start and trial): less
    to trace and compile (``scripts/bench_compile.py``)."""
    n = Q.shape[1]
    idx = jnp.array(problem.pose_waypoints, dtype=jnp.int32) - 1

    def assembled(Q, geo):
        D, U, g, merit = _normal_equations(problem, Q, lam, geo)
        merit = merit + config.pose_merit_weight * jnp.sum(jnp.linalg.norm(geo.e, axis=-1))
        return (D, U, g, merit), geo

    def step(k, state):
        Q, ((D, U, g, merit), geo), damping = state
        first = k == 0
        diag = jnp.diagonal(D, axis1=1, axis2=2)
        damped = D + (damping * diag + 1e-9)[:, :, None] * jnp.eye(n)
        delta = bounded_step(damped, U, g, idx, geo.e, geo.J, Q, problem.q_lower, problem.q_upper)
        Q_new = _project(problem, Q + delta)
        Q_new = jnp.where(config.pose_correction, corrected_poses(robot, problem, Q_new), Q_new)
        Q_new = jnp.where(first, Q, Q_new)
        lin_new = assembled(Q_new, _geometry(robot, problem, Q_new))
        accept = first | (lin_new[0][3] < merit)
        lin = jax.tree_util.tree_map(
            lambda a, b: jnp.where(accept, a, b), lin_new, ((D, U, g, merit), geo)
        )
        damping = jnp.where(first, damping, jnp.where(accept, damping * 0.3, damping * 5.0))
        return jnp.where(accept, Q_new, Q), lin, damping

    # a fresh Q's first pass steps from the blank geometry (its step is discarded)
    state = (Q, assembled(Q, geo), jnp.asarray(config.damping, Q.dtype))
    first_pass = jnp.where(fresh | ~jnp.asarray(config.carry_linearisation), 0, 1)
    Q, (_, geo), _ = jax.lax.fori_loop(first_pass, config.inner_iterations + 1, step, state)
    return Q, geo


def _lbfgs(robot, problem, Q, lam, config: SolverConfig):
    def merit(x):
        return _merit(robot, problem, x, lam)

    opt = optax.lbfgs()
    state = opt.init(Q)
    value_and_grad = optax.value_and_grad_from_state(merit)

    def step(_, carry):
        x, state = carry
        value, grad = value_and_grad(x, state=state)
        updates, state = opt.update(grad, state, x, value=value, grad=grad, value_fn=merit)
        return _project(problem, optax.apply_updates(x, updates)), state

    Q, _ = jax.lax.fori_loop(0, config.inner_iterations, step, (Q, state))
    _, pose, rows = _merit_parts(robot, problem, Q)
    return Q, pose, rows


def _pose_errors(pose: Array) -> tuple[Array, Array]:
    """The largest position [m] and rotation [rad] error of pose residuals (P, 6)."""
    pos = jnp.max(jnp.linalg.norm(pose[:, :3], axis=1), initial=0.0)
    rot = jnp.max(jnp.linalg.norm(pose[:, 3:], axis=1), initial=0.0)
    return pos, rot


def violations(
    robot: Robot, problem: PlanningProblem, Q: Float[Array, "T N"]
) -> tuple[Array, Array, Array, Array]:
    """The largest palm position [m] and rotation [rad] errors at the pose waypoints, the
    smallest checked clearance over the check points and, to the obstacles, along the path
    between them (``problem.swept_clearance``) [m], and the largest tilt of the carried object
    beyond its bound (``problem.tilt_excess``, a cosine): what ``solve`` judges success by."""
    pos, rot = _pose_errors(pose_residual(robot, problem, Q))
    configs = check_configurations(problem, Q)
    clearance = jnp.min(
        jax.vmap(lambda q, c: min_clearance_at(robot, problem, q, c))(
            configs, jnp.arange(problem.num_checks)
        )
    )
    clearance = jnp.minimum(clearance, swept_clearance(robot, problem, Q))
    tilt = jnp.max(
        jax.vmap(lambda q, c: tilt_excess(robot, problem, q, c))(
            configs, jnp.arange(problem.num_checks)
        )
    )
    return pos, rot, clearance, tilt


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _OuterState:
    """One seed between outer iterations."""

    Q: Array
    lam: _Multipliers
    pose_violation: Array
    """Largest pose residual component after the last update (inf before the first)."""
    collision_violation: Array
    """Largest collision row after the last update (inf before the first)."""
    improvement: Array
    """How much the two violations fell in the last update."""
    stopped: Array
    """The seed satisfies its constraints (clear by the margin, pose errors well within
    tolerance), or its group has enough usable seeds: its state no longer changes."""
    usable: Array
    """Converged and clear of everything by half the margin (``SolverConfig.stop_fraction``)."""
    geometry: _Geometry
    """Gauss-Newton: Q's pose errors and collision rows with their Jacobians, from the last
    inner pass (zeros before the first outer iteration)."""


def _start(robot: Robot, problem: PlanningProblem, Q0: Array, config: SolverConfig) -> _OuterState:
    Q = _project(problem, Q0)
    num_rows = jax.eval_shape(lambda q: collision_rows_at(robot, problem, q, 0), Q[0]).shape[0]
    lam = _Multipliers(
        pose=jnp.zeros((len(problem.pose_waypoints), 6), Q.dtype),
        collision=jnp.zeros((problem.num_checks, num_rows), Q.dtype),
        mu_pose=jnp.asarray(config.pose_penalty, Q.dtype),
        mu_collision=jnp.asarray(config.collision_penalty, Q.dtype),
    )
    big = jnp.asarray(jnp.inf, Q.dtype)
    no = jnp.asarray(False)
    P, n = len(problem.pose_waypoints), Q.shape[1]
    blank = _Geometry(
        e=jnp.zeros((P, 6), Q.dtype),
        J=jnp.zeros((P, 6, n), Q.dtype),
        r=jnp.zeros_like(lam.collision),
        Jr=jnp.zeros((*lam.collision.shape, n), Q.dtype),
    )
    return _OuterState(Q, lam, big, big, big, no, no, blank)


def _outer_step(
    robot: Robot, problem: PlanningProblem, state: _OuterState, config: SolverConfig, fresh
) -> _OuterState:
    """One augmented-Lagrangian update: the inner solve, then the multipliers and penalties; a
    seed that has stopped keeps its state. ``fresh``: the first update (``_gauss_newton``)."""
    lam = state.lam
    if config.inner == "lbfgs":
        Q, pose, rows = _lbfgs(robot, problem, state.Q, lam, config)
        geometry = state.geometry
    else:
        Q, geometry = _gauss_newton(robot, problem, state.Q, lam, config, state.geometry, fresh)
        pose, rows = geometry.e, geometry.r
    v_pose = jnp.max(jnp.abs(pose), initial=0.0)
    v_col = jnp.max(rows, initial=0.0)
    grow = lambda mu, worse: jnp.where(  # noqa: E731
        worse, jnp.minimum(mu * config.penalty_growth, config.max_penalty), mu
    )
    lam = _Multipliers(
        pose=lam.pose + lam.mu_pose * pose,
        collision=lam.collision + lam.mu_collision * rows,
        mu_pose=grow(lam.mu_pose, v_pose > 0.25 * state.pose_violation),
        mu_collision=grow(lam.mu_collision, v_col > 0.25 * state.collision_violation),
    )
    improvement = (state.pose_violation + state.collision_violation) - (v_pose + v_col)
    done = (v_pose <= 0.5 * config.position_tolerance) & (v_col <= 0.0)
    # usable: the pose within tolerance, every sphere clear by half the margin (its row, a
    # root of squared hinges, bounds each hinge), the carried object within the tilt bound by
    # half the tilt row's slack (the last row)
    pos, rot = _pose_errors(pose)
    usable = (
        (pos <= config.position_tolerance)
        & (rot <= config.rotation_tolerance)
        & (jnp.max(rows[:, :-1], initial=0.0) <= 0.5 * problem.margin)
        & (jnp.max(rows[:, -1:], initial=0.0) <= tilt_row_tolerance(problem))
    )
    new = _OuterState(Q, lam, v_pose, v_col, improvement, done, usable | done, geometry)
    return jax.tree_util.tree_map(lambda old, x: jnp.where(state.stopped, old, x), state, new)


def _result(
    robot: Robot, problem: PlanningProblem, state: _OuterState, config: SolverConfig
) -> SolveResult:
    Q = state.Q
    pos, rot, clearance, tilt = violations(robot, problem, Q)
    ok = (
        (pos <= config.position_tolerance)
        & (rot <= config.rotation_tolerance)
        & (clearance >= 0.0)
        & (tilt <= 0.0)
    )
    # still improving by more than a millimetre-equivalent: out of iterations, not infeasible
    status = jnp.where(
        ok,
        Status.CONVERGED,
        jnp.where(state.improvement > 1e-3, Status.ITERATION_LIMIT, Status.INFEASIBLE),
    )
    limit = jnp.max(jnp.maximum(problem.q_lower - Q, 0.0) + jnp.maximum(Q - problem.q_upper, 0.0))
    return SolveResult(
        waypoints=Q,
        status=status.astype(jnp.int32),
        cost=jnp.sum(cost_residual(problem, Q) ** 2),
        position_error=pos,
        rotation_error=rot,
        min_clearance=clearance,
        limit_violation=limit,
    )


@jax.jit
def solve(
    robot: Robot, problem: PlanningProblem, Q0: Float[Array, "T N"], config: SolverConfig
) -> SolveResult:
    """Optimise one seed ``Q0`` (T, N) until it is done or the outer iterations run out (no
    ``stop_fraction``: that is a batch's). Pure and jitted: compiled once per problem structure
    (unjitted, its while loop would be traced and compiled at every call); vmap it from
    outside."""

    def keep_going(carry):
        k, state = carry
        return (k < config.outer_iterations) & ~state.stopped

    def outer(carry):
        k, state = carry
        return k + 1, _outer_step(robot, problem, state, config, k == 0)

    start = (jnp.asarray(0), _start(robot, problem, Q0, config))
    _, state = jax.lax.while_loop(keep_going, outer, start)
    return _result(robot, problem, state, config)


def group_satisfied(usable: Array, stopped: Array, groups: Array, fraction) -> Array:
    """Per seed, whether its group (``groups``: each seed's group index, 0..S-1) may stop: every
    seed of it has stopped, or (``fraction`` < 1) at least ``fraction`` of its seeds is
    usable. It depends on the group's own seeds alone."""
    size = groups.shape[0]
    count = jax.ops.segment_sum(jnp.ones(size), groups, num_segments=size)
    good = jax.ops.segment_sum(usable.astype(count.dtype), groups, num_segments=size)
    running = jax.ops.segment_sum((~stopped).astype(count.dtype), groups, num_segments=size)
    satisfied = (running == 0) | ((fraction < 1.0) & (good >= fraction * count))
    return satisfied[groups]


@jax.jit
def solve_seeds(
    robot: Robot,
    problems: PlanningProblem,
    seeds: Float[Array, "S T N"],
    config: SolverConfig,
    groups: Int[Array, " S"] | None = None,
) -> SolveResult:
    """The pure compiled core: optimises one seed (T, 8) per problem, problems stacked along a
    leading axis (grasps and tasks differ in data, not in structure, so seeds of several grasps
    and tasks share one call), compiled once per problem structure. The outer loop runs over the
    whole batch: a seed that is done stops, and so do all seeds of a group (``groups``, each
    seed's group index, e.g. its task; None: one group) once ``config.stop_fraction`` of them is
    usable (see the module's docstring); the batch ends when every seed has stopped. A group's
    results depend on its own seeds alone, not on the groups batched with it. With
    ``stop_fraction=1`` each seed's result is ``solve``'s."""
    if groups is None:
        groups = jnp.zeros(seeds.shape[0], jnp.int32)
    start = jax.vmap(_start, in_axes=(None, 0, 0, None))(robot, problems, seeds, config)
    step = jax.vmap(_outer_step, in_axes=(None, 0, 0, None, None))

    def stop_groups(state):
        satisfied = group_satisfied(state.usable, state.stopped, groups, config.stop_fraction)
        return dataclasses.replace(state, stopped=state.stopped | satisfied)

    def keep_going(carry):
        k, state = carry
        return (k < config.outer_iterations) & ~jnp.all(state.stopped)

    def outer(carry):
        k, state = carry
        return k + 1, stop_groups(step(robot, problems, state, config, k == 0))

    _, state = jax.lax.while_loop(keep_going, outer, (jnp.asarray(0), start))
    return jax.vmap(_result, in_axes=(None, 0, 0, None))(robot, problems, state, config)
