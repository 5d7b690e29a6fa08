"""The augmented-Lagrangian solver on problems whose optimum is known, and its batching."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import random_configurations

import jaxplan
from jaxplan import collision
from jaxplan import problem as problem_module
from jaxplan.problem import (
    TILT_SLACK_DEG,
    build_problem,
    check_configurations,
    min_clearance_at,
    tilt_excess,
    tilt_row,
    tilt_row_tolerance,
)
from jaxplan.solver import (
    SolverConfig,
    Status,
    block_tridiagonal_solve,
    constrained_step,
    corrected_poses,
    solve,
    solve_seeds,
)

# jitted once per problem structure: run eagerly, each call dispatched its hundreds of
# operations one by one (the central differences call it 16 times a configuration)
collision_rows_at = jax.jit(problem_module.collision_rows_at)
collision_rows_and_jacobian_at = jax.jit(problem_module.collision_rows_and_jacobian_at)

CONFIG = SolverConfig(
    outer_iterations=12,
    inner_iterations=30,
    pose_penalty=1000.0,
    collision_penalty=1e4,
    penalty_growth=3.0,
)


def _far_obstacle():
    return collision.obstacles_from_entries(
        [collision.rounded_box(np.zeros(3), 0.1, [20.0, 20.0, 0.5], np.eye(3), "far", "far")]
    )


def _problem(scene, obstacles, T, pose_targets, **options):
    """A problem of the scene's robot and spheres from its start configuration."""
    return build_problem(
        scene.robot, scene.spheres, obstacles, scene.q_start, T, pose_targets, **options
    )


def _palm_target(robot, q):
    pos, rot = jaxplan.frame_pose(robot, q, "hand_palm_link")
    return np.asarray(pos), np.asarray(rot)


def _mujoco_palm(scene, robot, q):
    """MuJoCo's palm position and rotation at the configuration ``q``."""
    data = mujoco.MjData(scene.model)
    data.qpos[:] = scene.qpos_start
    data.qpos[robot.qpos_addresses(scene.model)] = np.asarray(
        jaxplan.joint_values(robot, jnp.asarray(q))
    )
    mujoco.mj_kinematics(scene.model, data)
    palm = scene.model.body("hand_palm_link").id
    return data.xpos[palm].copy(), data.xmat[palm].reshape(3, 3).copy()


def test_block_tridiagonal_solve_matches_dense():
    rng = np.random.default_rng(0)
    T, n = 5, 8
    D = rng.normal(size=(T, n, n))
    D = np.einsum("tij,tkj->tik", D, D) + 10 * np.eye(n)
    U = rng.normal(size=(T - 1, n, n))
    dense = np.zeros((T * n, T * n))
    for t in range(T):
        dense[t * n : (t + 1) * n, t * n : (t + 1) * n] = D[t]
    for t in range(T - 1):
        dense[t * n : (t + 1) * n, (t + 1) * n : (t + 2) * n] = U[t]
        dense[(t + 1) * n : (t + 2) * n, t * n : (t + 1) * n] = U[t].T
    b = rng.normal(size=(T, n))
    x = block_tridiagonal_solve(jnp.asarray(D), jnp.asarray(U), jnp.asarray(b))
    np.testing.assert_allclose(
        np.asarray(x).reshape(-1), np.linalg.solve(dense, b.reshape(-1)), atol=1e-10
    )


def test_equality_constrained_optimum(scene, robot):
    """One palm pose at the last waypoint and nothing in the way: the optimum is a straight line
    in joint space with equal steps, its end on the pose, and the cost gradient at the end
    orthogonal to the pose constraint's null space (first-order optimality).
    The shapes of ``test_vmap_equals_loop_and_no_recompilation``'s problem (one compiled solve)."""
    T = 3
    q0 = scene.q_start
    goal = q0 + np.array([0.2, -0.1, 0.3, 0.1, -0.4, 0.3, 0.2, -0.2])
    pos, rot = _palm_target(robot, goal)
    problem = _problem(scene, _far_obstacle(), T, [(T, pos, rot)], interp_points=1, margin=0.003)
    seed = np.linspace(q0, goal, T + 1)[1:] + 0.05
    result = solve(robot, problem, jnp.asarray(seed), CONFIG)
    assert int(result.status) == Status.CONVERGED
    Q = np.asarray(result.waypoints)
    assert float(result.position_error) < 1e-4 and float(result.rotation_error) < 1e-4
    line = q0 + np.arange(1, T + 1)[:, None] / T * (Q[-1] - q0)
    np.testing.assert_allclose(Q, line, atol=2e-4)
    assert float(result.cost) <= np.sum((goal - q0) ** 2) / T + 1e-6
    J = np.asarray(jaxplan.frame_jacobian(robot, Q[-1], "hand_palm_link"))
    null = np.linalg.svd(J)[2][6:]  # the 2 directions that keep the palm where it is
    np.testing.assert_allclose(null @ (Q[-1] - q0), 0.0, atol=2e-3)


def test_inactive_and_active_collision_constraint(scene, robot):
    """An obstacle far from the straight path changes nothing; one placed on it is avoided."""
    T, q0 = 3, scene.q_start
    goal = q0 + np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    free = _problem(scene, _far_obstacle(), T, [], interp_points=2, margin=0.003)
    seed = jnp.asarray(np.linspace(q0, goal, T + 1)[1:])
    free_result = solve(robot, free, seed, CONFIG)
    np.testing.assert_allclose(
        np.asarray(free_result.waypoints), np.tile(q0, (T, 1)), atol=1e-6
    )  # inactive

    # a post in front of the robot, the start pulled forward through it by a pose constraint
    palm_goal = _palm_target(robot, goal)
    post = collision.obstacles_from_entries(
        [
            collision.rounded_box(
                np.array([0.0, 0.0, 0.4]), 0.03, [0.45, 0.3, 0.4], np.eye(3), "post", "post"
            )
        ]
    )
    blocked = _problem(scene, post, T, [(T, *palm_goal)], interp_points=2, margin=0.003)
    result = solve(robot, blocked, seed, CONFIG)
    assert int(result.status) == Status.CONVERGED
    configs = check_configurations(blocked, result.waypoints)
    clear = [float(min_clearance_at(robot, blocked, q, c)) for c, q in enumerate(configs)]
    assert min(clear) >= 0.0
    assert float(result.position_error) < 1e-3


def test_the_carried_linearisation_is_a_fresh_one(scene, robot):
    """Each outer iteration begins with the last one's linearisation of its waypoints: the
    solve is the one that linearises them again, float64, on a path that a post beside the
    straight seed pushes aside over several outer iterations (a low collision penalty)."""
    T, q0 = 3, scene.q_start
    goal = q0 + np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    post = collision.obstacles_from_entries(
        [
            collision.rounded_box(
                np.array([0.0, 0.0, 0.4]), 0.03, [0.3, 0.2, 0.4], np.eye(3), "post", "post"
            )
        ]
    )
    problem = _problem(
        scene, post, T, [(T, *_palm_target(robot, goal))], interp_points=2, margin=0.003
    )
    seed = jnp.asarray(np.linspace(q0, goal, T + 1)[1:])
    config = dataclasses.replace(
        CONFIG, outer_iterations=6, inner_iterations=4, collision_penalty=1.0, penalty_growth=10.0
    )
    for k in (1, 3):  # not converged after one or three outer iterations
        early = solve(robot, problem, seed, dataclasses.replace(config, outer_iterations=k))
        assert int(early.status) != Status.CONVERGED
    carried = solve(robot, problem, seed, config)
    fresh = solve(robot, problem, seed, dataclasses.replace(config, carry_linearisation=False))
    assert int(carried.status) == int(fresh.status) == Status.CONVERGED
    assert carried.waypoints.dtype == jnp.float64
    np.testing.assert_allclose(
        np.asarray(carried.waypoints), np.asarray(fresh.waypoints), rtol=0, atol=1e-12
    )
    assert float(carried.cost) == pytest.approx(float(fresh.cost), abs=1e-12)


def test_vmap_equals_loop_and_no_recompilation(scene, robot):
    T, q0 = 3, scene.q_start
    goal = q0 + np.array([0.3, 0.1, 0.2, 0.05, -0.3, 0.2, 0.1, 0.0])
    problem = _problem(
        scene, _far_obstacle(), T, [(T, *_palm_target(robot, goal))], interp_points=1
    )
    rng = np.random.default_rng(1)
    seeds = np.linspace(q0, goal, T + 1)[1:][None] + rng.normal(0, 0.05, (3, T, 8))

    def copies(p):  # one problem per seed, as the planner stacks them
        return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (3, *jnp.shape(x))), p)

    batch = solve_seeds(robot, copies(problem), jnp.asarray(seeds), CONFIG)
    for k in range(3):
        one = solve(robot, problem, jnp.asarray(seeds[k]), CONFIG)
        np.testing.assert_allclose(
            np.asarray(batch.waypoints[k]), np.asarray(one.waypoints), atol=1e-6
        )
    before = solve_seeds._cache_size()
    changed = SolverConfig(
        outer_iterations=12, inner_iterations=30, pose_penalty=500.0, damping=1e-2
    )
    solve_seeds(robot, copies(problem), jnp.asarray(seeds + 0.01), changed)
    solve_seeds(
        robot,
        copies(dataclasses.replace(problem, margin=problem.margin + 0.02)),
        jnp.asarray(seeds),
        CONFIG,
    )
    assert solve_seeds._cache_size() == before


def test_unreachable_pose_is_not_a_success(scene, robot):
    """The shapes of ``test_vmap_equals_loop_and_no_recompilation``'s problem."""
    T, q0 = 3, scene.q_start
    rot = np.eye(3)
    problem = _problem(
        scene, _far_obstacle(), T, [(T, np.array([0.3, 0.0, 2.5]), rot)], interp_points=1
    )
    result = solve(robot, problem, jnp.asarray(np.tile(q0, (T, 1))), CONFIG)
    assert int(result.status) != Status.CONVERGED
    assert float(result.position_error) > 0.1


def test_a_batch_stops_once_every_group_has_its_fraction_of_usable_seeds(scene, robot):
    """Two seeds of a reachable pose (usable after the first outer iteration) and one of an
    unreachable one: in one group with ``stop_fraction=0.5`` the group stops after that
    iteration (every seed exactly as after one outer iteration); with the unreachable seed in a
    group of its own, the reachable seeds' group stops alike and the other runs to the end
    (exactly as with no early stop).
    The shapes of ``test_vmap_equals_loop_and_no_recompilation``'s batch."""
    T, q0 = 3, scene.q_start
    goal = q0 + np.array([0.2, 0.1, 0.1, 0.05, -0.2, 0.1, 0.1, 0.0])
    reachable = _problem(scene, _far_obstacle(), T, [(T, *_palm_target(robot, goal))],
                         interp_points=1)  # fmt: skip
    unreachable = _problem(scene, _far_obstacle(), T, [(T, np.array([0.3, 0.0, 2.5]), np.eye(3))],
                           interp_points=1)  # fmt: skip
    problems = jax.tree_util.tree_map(lambda *x: jnp.stack(x), reachable, reachable, unreachable)
    rng = np.random.default_rng(2)
    seeds = jnp.asarray(np.tile(q0, (3, T, 1)) + rng.normal(0, 0.02, (3, T, 8)))
    early = dataclasses.replace(CONFIG, stop_fraction=0.5)

    together = solve_seeds(robot, problems, seeds, early, jnp.zeros(3, jnp.int32))
    assert np.all(np.asarray(together.status[:2]) == Status.CONVERGED)
    assert int(together.status[2]) != Status.CONVERGED
    once = solve_seeds(robot, problems, seeds, dataclasses.replace(CONFIG, outer_iterations=1))
    np.testing.assert_array_equal(np.asarray(together.waypoints), np.asarray(once.waypoints))

    apart = solve_seeds(robot, problems, seeds, early, jnp.array([0, 0, 1], jnp.int32))
    full = solve_seeds(robot, problems, seeds, CONFIG)  # stop_fraction 1: no early stop
    np.testing.assert_array_equal(np.asarray(apart.waypoints[2]), np.asarray(full.waypoints[2]))
    np.testing.assert_array_equal(  # the reachable seeds' group stopped alike in both
        np.asarray(apart.waypoints[:2]), np.asarray(together.waypoints[:2])
    )
    moved = np.abs(np.asarray(apart.waypoints[2] - together.waypoints[2]))
    assert np.max(moved) > 1e-5  # the unreachable seed did go on (float noise: 1e-13)


def test_pose_correction_is_second_order_by_mujoco(scene, robot):
    """The correction after a trial step moves each pose waypoint onto its pose to second
    order: waypoints off their poses by a joint offset of size eps end, by MuJoCo's forward
    kinematics, within O(eps^2) of them (the error falls about 4x per halving of eps, and far
    below eps), the other waypoints unmoved and every joint within its limits."""
    T, q0 = 3, scene.q_start
    goals = {1: q0 + np.array([0.1, 0.05, 0.2, 0.1, -0.3, 0.2, 0.3, -0.1]),
             3: q0 + np.array([0.3, -0.1, 0.4, 0.15, -0.5, 0.4, 0.1, 0.2])}  # fmt: skip
    problem = _problem(scene, _far_obstacle(), T,
                       [(t, *_palm_target(robot, g)) for t, g in goals.items()], interp_points=1)  # fmt: skip
    correct = jax.jit(corrected_poses)
    direction = np.random.default_rng(3).normal(size=(T, 8))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    Q_goal = np.stack([goals[1], q0 + 0.5 * (goals[1] - q0), goals[3]])
    errors = []
    for eps in (0.04, 0.02, 0.01):
        Q = Q_goal + eps * direction
        out = np.asarray(correct(robot, problem, jnp.asarray(Q)))
        np.testing.assert_array_equal(out[1], Q[1])  # no pose there
        assert np.all(out >= np.asarray(problem.q_lower)) and np.all(
            out <= np.asarray(problem.q_upper)
        )
        worst = 0.0
        for t in goals:
            pos, rot = _mujoco_palm(scene, robot, out[t - 1])
            want_pos, want_rot = _mujoco_palm(scene, robot, goals[t])
            before, _ = _mujoco_palm(scene, robot, Q[t - 1])
            assert np.linalg.norm(before - want_pos) > 0.05 * eps  # the offset moved the palm
            turn = np.arccos(np.clip((np.trace(want_rot.T @ rot) - 1) / 2, -1.0, 1.0))
            worst = max(worst, np.linalg.norm(pos - want_pos), turn)
        errors.append(worst)
        assert worst < 0.1 * eps, (eps, worst)
    assert errors[1] < errors[0] / 3 and errors[2] < errors[1] / 3, errors


@pytest.mark.parametrize("bad", [0, -2])
def test_bad_waypoint_count(scene, robot, bad):
    with pytest.raises(jaxplan.ConfigurationError, match="num_waypoints"):
        _problem(scene, _far_obstacle(), bad, [])


def test_lbfgs_inner_solver_runs(scene, robot):
    T, q0 = 3, scene.q_start
    goal = q0 + np.array([0.2, 0.0, 0.1, 0.05, -0.2, 0.1, 0.1, 0.0])
    problem = _problem(
        scene, _far_obstacle(), T, [(T, *_palm_target(robot, goal))], interp_points=0
    )
    config = SolverConfig(
        outer_iterations=8, inner_iterations=30, inner="lbfgs", pose_penalty=1000.0
    )
    result = solve(robot, problem, jnp.asarray(np.linspace(q0, goal, T + 1)[1:]), config)
    assert float(result.position_error) < 5e-3


def test_constrained_step_solves_the_kkt_system():
    """The Schur-complement step equals the dense KKT solution of
    min 0.5 d'Hd + g'd  s.t.  e + A d = 0."""
    rng = np.random.default_rng(2)
    T, n, P = 4, 8, 2
    D = rng.normal(size=(T, n, n))
    D = np.einsum("tij,tkj->tik", D, D) + 5 * np.eye(n)
    U = 0.3 * rng.normal(size=(T - 1, n, n))
    g = rng.normal(size=(T, n))
    idx = np.array([1, 3])
    J = rng.normal(size=(P, 6, n))
    e = rng.normal(size=(P, 6))
    H = np.zeros((T * n, T * n))
    for t in range(T):
        H[t * n : (t + 1) * n, t * n : (t + 1) * n] = D[t]
    for t in range(T - 1):
        H[t * n : (t + 1) * n, (t + 1) * n : (t + 2) * n] = U[t]
        H[(t + 1) * n : (t + 2) * n, t * n : (t + 1) * n] = U[t].T
    A = np.zeros((6 * P, T * n))
    for p, t in enumerate(idx):
        A[6 * p : 6 * p + 6, t * n : (t + 1) * n] = J[p]
    kkt = np.block([[H, A.T], [A, np.zeros((6 * P, 6 * P))]])
    expected = np.linalg.solve(kkt, np.concatenate([-g.reshape(-1), -e.reshape(-1)]))[: T * n]
    step = constrained_step(*(jnp.asarray(x) for x in (D, U, g, idx, e, J)))
    np.testing.assert_allclose(np.asarray(step).reshape(-1), expected, atol=1e-9)


def _central_differences(robot, problem, q, c, step=1e-6):
    return np.stack(
        [
            (
                np.asarray(collision_rows_at(robot, problem, q + step * unit, c))
                - np.asarray(collision_rows_at(robot, problem, q - step * unit, c))
            )
            / (2 * step)
            for unit in np.eye(robot.num_q)
        ],
        axis=1,
    )


def _check_collision_jacobian(robot, full, q, c, budgets) -> None:
    """Rows equal collision_rows_at; the Jacobian of the largest collision rows (of each budget
    of rows and pairs) and of the tilt row equals central differences of the rows, the other
    collision rows' is zero."""
    every_row = np.asarray(collision_rows_at(robot, full, q, c))
    auto = _central_differences(robot, full, q, c)
    rows = every_row[:-1]  # the last row is the tilt bound's, always linearised
    for budget, pairs in budgets:
        problem = dataclasses.replace(full, jacobian_rows=budget, jacobian_pairs=pairs)
        r, jac = collision_rows_and_jacobian_at(robot, problem, q, c)
        np.testing.assert_allclose(np.asarray(r), every_row, atol=1e-12)
        jac = np.asarray(jac)
        np.testing.assert_allclose(jac[-1], auto[-1], atol=1e-6)
        jac, collision_auto = jac[:-1], auto[:-1]
        top = np.argsort(-rows)[: min(budget, (rows > 0).sum())]
        np.testing.assert_allclose(jac[top], collision_auto[top], atol=1e-6)
        rest = np.setdiff1d(np.arange(len(rows)), np.argsort(-rows)[:budget])
        assert np.all(jac[rest] == 0)


def _one_step_problem(scene):
    """The planner's one-step problem of the default scene's first grasp (``ProblemConfig``'s
    shape, the task's obstacles, supports and carried object), built as the planner builds it."""
    from jaxplan.config import ProblemConfig
    from jaxplan.planner import pose_targets
    from jaxplan.task import resolve_task

    task, shape = resolve_task(scene), ProblemConfig()
    grasp = task.grasps[0]
    T, p = shape.num_waypoints, shape.pick_waypoint
    return _problem(
        scene, task.obstacles, T, pose_targets(grasp, p, T, shape.pre_poses),
        interp_points=shape.interp_points, margin=shape.margin, contacts=task.contacts,
        pick_waypoint=p, place_waypoint=T,
        carried=collision.attach_object(task.object_spheres, grasp.palm_T_object),
    )  # fmt: skip


def test_collision_jacobian_matches_central_differences(scene, robot):
    """The closed-form Jacobian of the collision rows equals central differences of the rows
    (float64), for every row when all rows and pairs are linearised and for the largest rows
    (the rest zero) with the default row and pair budgets: obstacle hinges."""
    full = _one_step_problem(scene)
    rng = np.random.default_rng(3)
    # configurations that put the arm into the table and the hand near the objects
    q = scene.q_start + np.array([0.35, 0.0, 0.0, 0.05, -1.2, 0.0, 0.3, 0.0])
    everything = (full.spheres.radius.shape[0], full.spheres.partner.size)
    for k in range(6):
        qk = jnp.asarray(q + rng.normal(0, 0.05, 8))
        c = 4 + k  # waypoint and carried check points alike
        assert (np.asarray(collision_rows_at(robot, full, qk, c)) > 0).sum() >= 2
        _check_collision_jacobian(
            robot, full, qk, c, [everything, (full.jacobian_rows, full.jacobian_pairs)]
        )


def test_collision_jacobian_of_sphere_pairs_matches_central_differences(scene, robot):
    """The same for self-collision and carried-object pairs (random in-limit arm poses, which
    often fold the arm onto the body): every row and pair linearised, and the default budgets
    where the rows' active pairs fit them (where they do not, the rows are unchanged and the
    Jacobian finite)."""
    full = _one_step_problem(scene)
    carried_check = int(np.flatnonzero(np.asarray(full.carrying))[0])
    checks = (0, carried_check)  # a waypoint before the pick, a point while carrying
    partner, radius = np.asarray(full.spheres.partner), np.asarray(full.spheres.radius)
    everything = (radius.shape[0], partner.size)
    tested = over_budget = 0
    for q in random_configurations(robot, 60, seed=1):
        q = np.concatenate([scene.q_start[:3], q[3:]])
        centres = np.asarray(
            collision.sphere_centres(full.spheres, *jaxplan.forward_kinematics(robot, q))
        )
        gap = np.linalg.norm(centres[:, None] - centres[partner], axis=-1)
        gap = gap - radius[:, None] - radius[partner]
        for c in checks:
            carrying = bool(full.carrying[c])
            valid = np.asarray(full.spheres.partner_valid) & (
                ~np.asarray(full.spheres.partner_needs_carry) | carrying
            )
            active = int(((gap < float(full.margin)) & valid).sum())
            if active == 0:
                continue
            budgets = [everything]
            if active <= full.jacobian_pairs:
                budgets.append((full.jacobian_rows, full.jacobian_pairs))
            else:  # more deep pairs than the budget: same rows, a finite partial Jacobian
                over_budget += 1
                rows = np.asarray(collision_rows_at(robot, full, jnp.asarray(q), c))
                r, jac = collision_rows_and_jacobian_at(robot, full, jnp.asarray(q), c)
                np.testing.assert_allclose(np.asarray(r), rows, atol=1e-12)
                assert np.all(np.isfinite(np.asarray(jac)))
            _check_collision_jacobian(robot, full, jnp.asarray(q), c, budgets)
            tested += 1
        if tested >= 6 and over_budget:
            break
    assert tested >= 6 and over_budget


def _carrying_problem(scene, T, pose_targets, up, limit=15.0, **options):
    """A problem whose every check point carries a small box, its start-vertical axis ``up``
    in the palm frame (as a grasp whose palm rotation at the pick is R gives ``R^T e_z``)."""
    carried = collision.SphereSet(center=jnp.zeros((1, 3)), radius=jnp.full((1,), 0.01))
    return _problem(scene, _far_obstacle(), T, pose_targets, interp_points=1, carried=carried,
                    pick_waypoint=0, carried_up=up, tilt_limit_deg=limit, **options)  # fmt: skip


def test_tilt_row_measures_the_carried_objects_tilt_against_mujoco(scene, robot):
    """The tilt row is zero within the bound and grows with the tilt beyond it; the tilt it
    measures is MuJoCo's angle between the object's start-vertical axis and the world's +z."""
    q0 = scene.q_start
    _, r0 = _palm_target(robot, q0)
    up = r0.T @ np.array([0.0, 0.0, 1.0])  # upright at the start configuration
    problem = _carrying_problem(scene, 1, [], up)
    for roll in (0.0, 0.1, 0.3, 0.6):
        q = q0.copy()
        q[7] += roll  # wrist roll: turns the palm about its approach axis
        q[6] += roll  # wrist flex: tilts it
        _, palm_rot = _mujoco_palm(scene, robot, q)
        tilt = np.degrees(np.arccos(np.clip((palm_rot @ up)[2], -1.0, 1.0)))
        excess = float(tilt_excess(robot, problem, jnp.asarray(q), 0))
        expected = max(np.cos(np.radians(15.0)) - np.cos(np.radians(tilt)), 0.0)
        assert excess == pytest.approx(expected, abs=1e-9), (roll, tilt)
        row = float(tilt_row(robot, problem, jnp.asarray(q), 0)[0])
        assert (row > 0) == (tilt > 15.0 - TILT_SLACK_DEG)
        if tilt > 5.0:
            # the usable seeds' tolerance: the row of a tilt half the slack short of the bound
            for short, compare in ((0.5, 0), (0.3, 1), (0.7, -1)):
                bound = tilt + short * TILT_SLACK_DEG
                bounded = _carrying_problem(scene, 1, [], up, limit=bound)
                row = float(tilt_row(robot, bounded, jnp.asarray(q), 0)[0])
                tolerance = float(tilt_row_tolerance(bounded))
                assert tolerance > 0
                if compare == 0:
                    assert row == pytest.approx(tolerance, rel=1e-4), (roll, tilt)
                else:
                    assert np.sign(row - tolerance) == compare, (roll, tilt, short)
    free = build_problem(robot, scene.spheres, _far_obstacle(), q0, 1, [], interp_points=0)
    assert float(tilt_excess(robot, free, jnp.asarray(q0 + 1.0), 0)) == 0.0  # nothing carried


def test_tilt_row_jacobian_matches_central_differences(scene, robot):
    q0 = scene.q_start.copy()
    q0[6] += 0.5
    _, r0 = _palm_target(robot, scene.q_start)
    problem = _carrying_problem(scene, 1, [], r0.T @ np.array([0.0, 0.0, 1.0]))
    q = jnp.asarray(q0)
    _, jac = collision_rows_and_jacobian_at(robot, problem, q, 0)
    step = 1e-6
    fd = [
        (tilt_row(robot, problem, q + step * e, 0) - tilt_row(robot, problem, q - step * e, 0))
        / (2 * step)
        for e in np.eye(8)
    ]
    np.testing.assert_allclose(np.asarray(jac[-1]), np.concatenate(fd), atol=1e-7)
    assert np.abs(np.asarray(jac[-1])).max() > 1e-3  # the row is active there


def test_a_plan_that_would_tilt_the_carried_object_is_not_converged(scene, robot):
    """A place pose that turns the carried object 40 deg over: the tilt bound cannot hold, so
    the solver does not call the plan converged; with the bound at 60 deg the same plan does."""
    q0 = scene.q_start
    _, r0 = _palm_target(robot, q0)
    up = r0.T @ np.array([0.0, 0.0, 1.0])
    q_goal = q0.copy()
    q_goal[6] -= np.radians(40.0)
    target = [(2, *_palm_target(robot, q_goal))]
    seeds = jnp.asarray(np.linspace(q0, q_goal, 3)[1:])
    tight = solve(robot, _carrying_problem(scene, 2, target, up, 15.0), seeds, CONFIG)
    loose = solve(robot, _carrying_problem(scene, 2, target, up, 60.0), seeds, CONFIG)
    assert int(tight.status) != int(Status.CONVERGED)
    assert int(loose.status) == int(Status.CONVERGED)
