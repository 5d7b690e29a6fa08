"""Drake side by side: the one-step pick-and-place problem of jaxplan solved by SNOPT.

For randomised tasks (``jaxplan.scenarios.random_scene(seed)``, seeds 0..N-1) the one-step
problem is the planner's own (``jaxplan.planner.prepare``, which ``plan`` runs: T = 10 waypoints,
pick at 5, place at 10, ``PlanConfig``'s check points and margin, the same spheres, obstacles,
masks and per-grasp pose targets), handed to Drake's ``MathematicalProgram``:

- decision variables q_1..q_T (8 joints each); q_0 is the fixed start;
- cost: sum of squared joint steps, ``sum_t |w (q_{t+1} - q_t)|^2`` (a convex quadratic);
- joint limits: bounding boxes;
- pose equalities at the pick and place waypoints: jaxplan's palm error (position; rotation log
  of ``R_target^T R``), 6 rows each, value and Jacobian from JAX;
- collision: at each of jaxplan's check points (the waypoints and ``interp_points`` points inside
  every segment), one row per sphere (robot and carried object): the smallest clearance over the
  pairs jaxplan checks for that sphere there (``jaxplan.problem.checked_distances_at``: the
  solver's collision kernel with the check point's masks; obstacles, and the sphere pairs the
  partner table lists under the sphere), ``>= margin``. All rows ``>= margin`` holds iff
  jaxplan's collision rows (``sqrt`` of the summed squared hinges) are all zero; every attempt
  checks this equivalence, and the smallest row against ``min_clearance_at``, on its result.
  ``--rows link`` / ``check`` take the minimum per link / per check point instead.

The JAX functions run in float64 (``jax.enable_x64``; jaxplan itself runs float32), jitted once,
and reach Drake as Python constraints whose evaluator takes AutoDiffXd (chain rule through
``ExtractGradient`` and ``InitializeAutoDiff``). Seeds are the planner's own, for
``--restarts`` seeds (default 1: what ``plan(..., num_seeds=1, key=seed)`` would start from),
tried in order until one succeeds. Success is the planner's criterion: SNOPT reports success
and ``verify_trajectory`` (MuJoCo contacts on the real geometry, poses within 1 mm / 0.01 rad,
limits) passes; SNOPT's solution is clipped into the joint box first (SNOPT holds bounds to its
feasibility tolerance, jaxplan's solver projects onto them).

Times per task: ``snopt_s`` (the ``Solve`` calls, constraint callbacks included), ``drake_s``
(float64 copies of the problem, the program, ``Solve``), ``seed_s`` (scene, task, jaxplan's
problems and IK seeding, apart). JSON: ``results/bench_drake.json`` (rewritten after every
task). Run from the repository root::

    python scripts/bench_drake.py --tasks 5                  # a few minutes
    python scripts/bench_drake.py --budget-s 1200            # 100 tasks, or as many as fit
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import CommonSolverOption, MathematicalProgram, SnoptSolver, SolverOptions

from jaxplan.collision import GROUP_CARRIED
from jaxplan.config import PlanConfig
from jaxplan.planner import prepare
from jaxplan.problem import (
    PlanningProblem,
    checked_distances_at,
    collision_rows_at,
    cost_residual,
    min_clearance_at,
    pose_error_one,
    tilt_row,
)
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene
from jaxplan.solver import violations
from jaxplan.verify import verify_trajectory

UNCHECKED = 10.0
"""Clearance reported for a sphere with no checked pair at a check point [m] (a constant row)."""


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=100, help="number of random scenes")
    parser.add_argument("--first-seed", type=int, default=0, help="scene seed of the first task")
    parser.add_argument("--restarts", type=int, default=1, help="SNOPT seeds per task, in order")
    parser.add_argument(
        "--rows",
        nargs="+",
        default=["sphere"],
        choices=["sphere", "link", "check"],
        help="collision rows per check point: one per sphere, per link, or one (each the "
        "minimum clearance over its spheres' checked pairs); several: each on the same seeds",
    )
    parser.add_argument("--major-optimality", type=float, default=1e-6, help="SNOPT default")
    parser.add_argument("--major-feasibility", type=float, default=1e-6, help="SNOPT default")
    parser.add_argument("--major-iterations", type=int, default=1000, help="SNOPT default")
    parser.add_argument(
        "--budget-s",
        type=float,
        default=None,
        help="start no new task after this many seconds (the JSON records how many ran)",
    )
    parser.add_argument("--out", type=Path, default=Path("results/bench_drake.json"))
    return parser.parse_args()


# --------------------------------------------------------------------------- JAX side (float64)


def _checked_clearances(robot, problem: PlanningProblem, q, c):
    """Every clearance jaxplan checks at check point ``c``, per sphere: (S, O + K) with +inf
    where a pair is not checked (``checked_distances_at``: obstacles, then the partner slots),
    and the gradient of each w.r.t. q, (S, O + K, N) (zero where unchecked)."""

    def distances(x):
        checked = checked_distances_at(robot, problem, x, c)
        d = jnp.concatenate([checked.obstacle, checked.pair], axis=1)
        return d, d

    jac, d = jax.jacfwd(distances, has_aux=True)(q)
    return d, jac


def sphere_clearance_rows(robot, problem: PlanningProblem, q, c):
    """Per sphere, its smallest checked clearance at check point ``c`` (UNCHECKED if none) and
    that clearance's gradient w.r.t. q: (S,), (S, N)."""
    d, j = _checked_clearances(robot, problem, q, c)
    k = jnp.argmin(d, axis=1)
    value = jnp.take_along_axis(d, k[:, None], axis=1)[:, 0]
    grad = jnp.take_along_axis(j, k[:, None, None], axis=1)[:, 0]
    checked = jnp.isfinite(value)
    return jnp.where(checked, value, UNCHECKED), jnp.where(checked[:, None], grad, 0.0)


@jax.jit
def _collision_eval(robot, problem, q, c, groups):
    """The collision rows of one check point: per group of spheres (``groups`` (G, S)), the
    smallest of their rows, and its gradient."""
    value, grad = sphere_clearance_rows(robot, problem, q, c)
    masked = jnp.where(groups, value[None], jnp.inf)
    k = jnp.argmin(masked, axis=1)
    return jnp.min(masked, axis=1), grad[k]


def row_groups(problem: PlanningProblem, rows: str) -> np.ndarray:
    """Which spheres each collision row takes the minimum over, (G, S): one row per sphere, per
    link (the carried object's spheres form their own group) or per check point."""
    body = np.asarray(problem.spheres.body)
    num = body.shape[0]
    if rows == "sphere":
        return np.eye(num, dtype=bool)
    if rows == "check":
        return np.ones((1, num), dtype=bool)
    key = np.where(np.asarray(problem.spheres.group) == GROUP_CARRIED, -1, body)
    return key[None, :] == np.unique(key)[:, None]


@jax.jit
def _pose_eval(robot, problem, q, i):
    def err(x):
        return pose_error_one(
            robot,
            x,
            problem.pose_pos[i],
            problem.pose_rot[i],
            problem.palm_frame,
            robot.aux_default,
        )

    return err(q), jax.jacfwd(err)(q)


@jax.jit
def _consistency(robot, problem, Q):
    """Per check point: the largest gap between jaxplan's rows and the rows rebuilt from the
    per-pair clearances, and between ``min_clearance_at`` and the smallest per-sphere row."""
    path = jnp.concatenate([problem.q_start[None], Q])
    a, b = jnp.array(problem.check_from), jnp.array(problem.check_to)
    alpha = problem.check_alpha[:, None]
    configs = (1 - alpha) * path[a] + alpha * path[b]

    def one(q, c):
        d, _ = _checked_clearances(robot, problem, q, c)
        hinge = jnp.where(jnp.isfinite(d), jnp.maximum(problem.margin - d, 0.0), 0.0)
        rows = jnp.sqrt(jnp.sum(hinge**2, axis=1))
        value, _ = sphere_clearance_rows(robot, problem, q, c)
        return (
            jnp.max(jnp.abs(rows - collision_rows_at(robot, problem, q, c)[:-1])),  # less tilt
            jnp.abs(jnp.min(value) - min_clearance_at(robot, problem, q, c)),
            jnp.any((value >= problem.margin) != (rows == 0)),
        )

    return jax.vmap(one)(configs, jnp.arange(problem.num_checks))


@jax.jit
def _between_checks(robot, problem, Q):
    """Per segment, the smallest sphere-model clearance at 19 evenly spaced points strictly
    inside it (the segment's own masks): where the model itself is violated between jaxplan's
    check points, (T,) [m]."""
    path = jnp.concatenate([problem.q_start[None], Q])
    T = problem.num_waypoints
    pairs = list(zip(problem.check_from, problem.check_to, strict=True))
    # a check point inside segment t carries its masks (waypoint t + 1's if there is none)
    inside = [pairs.index((t, t + 1)) if (t, t + 1) in pairs else t for t in range(T)]
    alpha = jnp.linspace(0.0, 1.0, 21)[1:-1]

    def segment(t, c):
        configs = (1 - alpha[:, None]) * path[t] + alpha[:, None] * path[t + 1]
        values = jax.vmap(lambda q: sphere_clearance_rows(robot, problem, q, c)[0])(configs)
        return jnp.min(values)

    return jax.vmap(segment)(jnp.arange(T), jnp.array(inside))


def to_float64(tree):
    return jax.tree_util.tree_map(
        lambda x: x.astype(jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x, tree
    )


# --------------------------------------------------------------------------- Drake side


class Counter:
    """Constraint evaluations and the time spent in them (JAX and AutoDiff conversion)."""

    def __init__(self) -> None:
        self.calls = 0
        self.seconds = 0.0


def _autodiff_constraint(fn, counter: Counter):
    """A Drake constraint function from ``fn(x) -> (value (m,), jacobian (m, n))`` of float64
    arrays: doubles in, doubles out; AutoDiffXd in, the chain rule out."""

    def evaluate(x):
        t0 = time.perf_counter()
        if x.dtype == object:
            value, jac = fn(ExtractValue(x)[:, 0])
            out = InitializeAutoDiff(value, jac @ ExtractGradient(x))[:, 0]
        else:
            out = fn(np.asarray(x, dtype=np.float64))[0]
        counter.calls += 1
        counter.seconds += time.perf_counter() - t0
        return out

    return evaluate


def build_program(robot, problem: PlanningProblem, counter: Counter, rows: str = "sphere"):
    """The one-step problem as a MathematicalProgram; returns (program, waypoint variables)."""
    T, n = problem.num_waypoints, robot.num_q
    prog = MathematicalProgram()
    Q = prog.NewContinuousVariables(T, n, "q")
    x = Q.reshape(-1)
    q0 = np.asarray(problem.q_start)
    w = np.asarray(problem.weights)
    # sum_t |w (q_{t+1} - q_t)|^2 = |A x + e|^2: row block t is w (q_{t+1} - q_t), q_0 fixed
    A = np.zeros((T * n, T * n))
    e = np.zeros(T * n)
    for t in range(T):
        A[t * n : (t + 1) * n, t * n : (t + 1) * n] = np.diag(w)
        if t == 0:
            e[:n] = -w * q0
        else:
            A[t * n : (t + 1) * n, (t - 1) * n : t * n] = -np.diag(w)
    prog.AddQuadraticCost(2 * A.T @ A, 2 * A.T @ e, float(e @ e), x, is_convex=True)
    lower, upper = np.asarray(problem.q_lower), np.asarray(problem.q_upper)
    for t in range(T):
        prog.AddBoundingBoxConstraint(lower, upper, Q[t])

    for i, t in enumerate(problem.pose_waypoints):

        def pose_fn(q, i=i):
            value, jac = _pose_eval(robot, problem, jnp.asarray(q), i)
            return np.asarray(value), np.asarray(jac)

        zeros = np.zeros(6)
        prog.AddConstraint(
            _autodiff_constraint(pose_fn, counter), zeros, zeros, Q[t - 1], f"pose_{t}"
        )

    groups = jnp.asarray(row_groups(problem, rows))
    num_rows = groups.shape[0]
    margin = float(problem.margin)
    for c, (a, b, alpha) in enumerate(
        zip(problem.check_from, problem.check_to, np.asarray(problem.check_alpha), strict=True)
    ):
        # the check point's configuration (1 - alpha) q_a + alpha q_b over its free waypoints
        blocks = [(a, 1.0 - alpha)] if a > 0 else []
        if b != a:
            blocks.append((b, alpha))
        coef = np.array([s for _, s in blocks])
        offset = (1.0 - alpha) * q0 if a == 0 else np.zeros(n)

        def collision_fn(xv, coef=coef, offset=offset, c=c):
            q = coef @ xv.reshape(len(coef), n) + offset
            value, jac = _collision_eval(robot, problem, jnp.asarray(q), c, groups)
            jac = np.asarray(jac)
            return np.asarray(value), np.concatenate([s * jac for s in coef], axis=1)

        prog.AddConstraint(
            _autodiff_constraint(collision_fn, counter),
            np.full(num_rows, margin),
            np.full(num_rows, np.inf),
            np.concatenate([Q[t - 1] for t, _ in blocks]),
            f"collision_{c}",
        )
        if bool(problem.carrying[c]):  # the carried object's tilt bound, as jaxplan's row

            def tilt_fn(xv, coef=coef, offset=offset, c=c):
                q = coef @ xv.reshape(len(coef), n) + offset
                value, jac = _tilt_eval(robot, problem, jnp.asarray(q), c)
                jac = np.asarray(jac)
                return np.asarray(value), np.concatenate([s * jac for s in coef], axis=1)

            prog.AddConstraint(
                _autodiff_constraint(tilt_fn, counter),
                np.zeros(1),
                np.zeros(1),
                np.concatenate([Q[t - 1] for t, _ in blocks]),
                f"tilt_{c}",
            )
    return prog, Q


@jax.jit
def _tilt_eval(robot, problem, q, c):
    """jaxplan's tilt row (zero within the bound) and its gradient at one check point."""
    return tilt_row(robot, problem, q, c), jax.jacfwd(lambda x: tilt_row(robot, problem, x, c))(q)


def snopt_version() -> str:
    """SNOPT's version line, read from the print file of a one-variable solve."""
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(1)
    prog.AddQuadraticCost((x[0] - 1.0) ** 2)
    options = SolverOptions()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "snopt.out"
        options.SetOption(CommonSolverOption.kPrintFileName, str(path))
        SnoptSolver().Solve(prog, None, options)
        for line in path.read_text().splitlines():
            if "S N O P T" in line:
                return line.strip().strip("=").strip()
    return "unknown"


def snopt_options(args: argparse.Namespace) -> dict:
    return {
        "Major optimality tolerance": args.major_optimality,
        "Major feasibility tolerance": args.major_feasibility,
        "Major iterations limit": args.major_iterations,
        "Verify level": -1,
    }


# --------------------------------------------------------------------------- one task


@jax.jit
def _assess(robot, problem, Q):
    """The sphere-model outcome of waypoints: (position error, rotation error, smallest
    clearance) as the jaxplan solver reports them, the joint-step cost, and the consistency of
    this script's rows with jaxplan's."""
    return (
        violations(robot, problem, Q),
        jnp.sum(cost_residual(problem, Q) ** 2),
        _consistency(robot, problem, Q),
        _between_checks(robot, problem, Q),
    )


def prepare_task(seed: int, config: PlanConfig, restarts: int) -> dict:
    """The planner's own preparation of scene ``seed`` for ``restarts`` seeds (``prepare``, as
    ``plan(random_scene(seed), num_seeds=restarts, key=seed)`` does it: task, problems, IK per
    grasp, grasps by reachability, pick/place pairs, interpolated seeds with noise), timed."""
    t0 = time.perf_counter()
    scene = random_scene(seed)
    prep = prepare(scene, "one-step", restarts, seed, config)
    return {
        "task": prep.task,
        "problems": prep.problems,
        "seeds": prep.seeds,
        "grasp_of_seed": prep.grasp_of_seed,
        "seed_s": time.perf_counter() - t0,
    }


def solve_attempt(prepared: dict, k: int, rows: str, config, solver, options) -> dict:
    """Seed ``k`` of a prepared task through Drake and SNOPT, then verified in MuJoCo."""
    task = prepared["task"]
    g = int(prepared["grasp_of_seed"][k])
    t_setup = time.perf_counter()
    with jax.enable_x64(True):
        robot = to_float64(task.scene.robot)
        problem = to_float64(prepared["problems"][g]["one-step"])
        counter = Counter()
        prog, Q = build_program(robot, problem, counter, rows)
        prog.SetInitialGuess(Q, prepared["seeds"][k])
        t_solve = time.perf_counter()
        result = solver.Solve(prog, None, options)
        t_end = time.perf_counter()
        raw = np.asarray(result.GetSolution(Q))
        # SNOPT holds bounds to its feasibility tolerance; jaxplan's solver projects onto them
        lower, upper = np.asarray(problem.q_lower), np.asarray(problem.q_upper)
        bound_violation = float(np.max(np.maximum(lower - raw, 0) + np.maximum(raw - upper, 0)))
        waypoints = np.clip(raw, lower, upper)
        (pos, rot, clearance, tilt), cost, gaps, between = jax.tree_util.tree_map(
            np.asarray, _assess(robot, problem, jnp.asarray(waypoints))
        )
    full = np.concatenate([np.asarray(task.scene.q_start)[None], waypoints])
    shape = config.problem
    report = verify_trajectory(
        task, full, shape.pick_waypoint, shape.num_waypoints, task.grasps[g],
        resolution=config.verification.resolution,
    )  # fmt: skip
    snopt_ok = bool(result.is_success())
    return {
        "seed_index": k,
        "grasp": g,
        "snopt_info": int(result.get_solver_details().info),
        "snopt_success": snopt_ok,
        "verified": bool(report.ok),
        "success": snopt_ok and bool(report.ok),
        "cost": float(cost),
        "snopt_s": t_end - t_solve,
        "setup_s": t_solve - t_setup,
        "constraint_evaluations": counter.calls,
        "constraint_callback_s": counter.seconds,
        "sphere_model": {
            "position_error_m": float(pos),
            "rotation_error_rad": float(rot),
            "min_clearance_m": float(clearance),
            "tilt_excess": float(tilt),
            "between_checks_min_clearance_m": float(np.min(between)),
            "between_checks_per_segment_m": between.tolist(),
        },
        "bound_violation_clipped": bound_violation,
        "verification_problems": list(report.problems),
        "pose_errors": {k: list(v) for k, v in report.pose_errors.items()},
        "consistency": {
            "max_row_gap": float(np.max(gaps[0])),
            "max_min_clearance_gap": float(np.max(gaps[1])),
            "feasibility_mismatches": int(np.sum(gaps[2])),
        },
        "waypoints": full.tolist(),
    }


def solve_task(prepared: dict, rows: str, restarts: int, config, solver, options) -> dict:
    """Seeds in order until one succeeds; times add up over the attempts."""
    attempts = []
    for k in range(restarts):
        attempts.append(solve_attempt(prepared, k, rows, config, solver, options))
        if attempts[-1]["success"]:
            break
    last = attempts[-1]
    return {
        "success": last["success"],
        "snopt_s": sum(a["snopt_s"] for a in attempts),
        "drake_s": sum(a["snopt_s"] + a["setup_s"] for a in attempts),
        "cost": last["cost"] if last["success"] else None,
        "attempts": attempts,
    }


def warm_up(prepared: dict, rows_list: list[str]) -> None:
    """Compile the float64 callbacks once, outside every timed region."""
    task = prepared["task"]
    with jax.enable_x64(True):
        robot = to_float64(task.scene.robot)
        problem = to_float64(prepared["problems"][int(prepared["grasp_of_seed"][0])]["one-step"])
        Q = jnp.asarray(prepared["seeds"][0])
        for rows in rows_list:
            groups = jnp.asarray(row_groups(problem, rows))
            jax.block_until_ready(_collision_eval(robot, problem, Q[0], 0, groups))
        jax.block_until_ready(_pose_eval(robot, problem, Q[0], 0))
        jax.block_until_ready(_assess(robot, problem, Q))


def _stats(values: list[float]) -> dict:
    if not values:
        return {"median": None, "mean": None, "p95": None}
    return {
        "median": statistics.median(values),
        "mean": statistics.fmean(values),
        "p95": float(np.percentile(values, 95)),
    }


def summarise(tasks: list[dict], rows: str) -> dict:
    runs = [t["drake"][rows] for t in tasks]
    first = [r["attempts"][0] for r in runs]
    attempts = [a for r in runs for a in r["attempts"]]
    snopt_total = sum(r["snopt_s"] for r in runs)
    return {
        "tasks": len(runs),
        "successes": sum(r["success"] for r in runs),
        "success_rate": sum(r["success"] for r in runs) / len(runs),
        "first_seed": {
            "successes": sum(a["success"] for a in first),
            "snopt_successes": sum(a["snopt_success"] for a in first),
            "verified": sum(a["verified"] for a in first),
        },
        "attempts": len(attempts),
        "snopt_s": _stats([r["snopt_s"] for r in runs]),
        "drake_s": _stats([r["drake_s"] for r in runs]),
        "snopt_s_successful_tasks": _stats([r["snopt_s"] for r in runs if r["success"]]),
        "snopt_s_per_attempt": _stats([a["snopt_s"] for a in attempts]),
        "callback_share_of_snopt_s": sum(a["constraint_callback_s"] for a in attempts)
        / max(snopt_total, 1e-12),
        "snopt_s_less_callbacks": _stats(
            [sum(a["snopt_s"] - a["constraint_callback_s"] for a in r["attempts"]) for r in runs]
        ),
        "cost_successful": _stats([r["cost"] for r in runs if r["success"]]),
        "snopt_info_counts": {
            str(i): sum(a["snopt_info"] == i for a in attempts)
            for i in sorted({a["snopt_info"] for a in attempts})
        },
        "snopt_success_not_verified": sum(
            a["snopt_success"] and not a["verified"] for a in attempts
        ),
        "of_which_sphere_model_violated_between_checks": sum(
            a["snopt_success"]
            and not a["verified"]
            and a["sphere_model"]["between_checks_min_clearance_m"] < 0
            for a in attempts
        ),
        "consistency_failures": sum(
            a["consistency"]["feasibility_mismatches"] > 0
            or a["consistency"]["max_row_gap"] > 1e-9
            or a["consistency"]["max_min_clearance_gap"] > 1e-9
            for a in attempts
        ),
    }


def main() -> None:
    args = parse_args()
    config = PlanConfig()
    solver = SnoptSolver()
    if not solver.available():
        raise SystemExit("Drake's SNOPT is not available in this build")
    options = SolverOptions()
    for name, value in snopt_options(args).items():
        options.SetOption(SnoptSolver.id(), name, value)
    meta = run_metadata()
    meta["drake_version"] = version("drake")
    meta["snopt_version"] = snopt_version()
    settings = {
        "scene_seeds": [args.first_seed, args.first_seed + args.tasks - 1],
        "restarts": args.restarts,
        "collision_rows": args.rows,
        "snopt_options": snopt_options(args),
        "plan_config": config.to_record(),
        "verify_resolution_m": config.verification.resolution,
        "jax_precision": "float64 in the Drake callbacks; seeding (jaxplan IK) in float32",
        "times": "snopt_s: the Solve calls (callbacks included); drake_s: casting the problem, "
        "building the program and Solve; seed_s: jaxplan's IK seeding (median skips the first "
        "task, whose IK compiles)",
    }
    tasks: list[dict] = []
    start = time.perf_counter()
    for i in range(args.tasks):
        if args.budget_s is not None and time.perf_counter() - start > args.budget_s:
            print(f"time budget spent: {i} of {args.tasks} tasks ran")
            break
        seed = args.first_seed + i
        load_before = os.getloadavg()[0]
        prepared = prepare_task(seed, config, args.restarts)
        if i == 0:
            warm_up(prepared, args.rows)
        entry = {"scene_seed": seed, "seed_s": prepared["seed_s"], "drake": {}}
        for rows in args.rows:
            run = solve_task(prepared, rows, args.restarts, config, solver, options)
            entry["drake"][rows] = run
            last = run["attempts"][-1]
            print(
                f"task {seed:3d} {rows:6s}: success {run['success']!s:5s} snopt "
                f"{run['snopt_s']:6.2f} s (info {last['snopt_info']}, "
                f"{len(run['attempts'])} seed(s)), cost {last['cost']:.3f}, "
                f"seeding {prepared['seed_s']:5.1f} s {'; '.join(last['verification_problems'][:2])}",
                flush=True,
            )
        entry["load_average_1min"] = [load_before, os.getloadavg()[0]]
        tasks.append(entry)
        summary = {rows: summarise(tasks, rows) for rows in args.rows}
        summary["seed_s"] = _stats([t["seed_s"] for t in tasks[1:]])
        summary["tasks_requested"] = args.tasks
        summary["wall_s"] = time.perf_counter() - start
        payload = {"meta": meta, "settings": settings, "summary": summary, "tasks": tasks}
        write_json_atomic(args.out, payload)
    for rows in args.rows:
        s = summary[rows]
        print(
            f"{rows}: {s['successes']}/{s['tasks']} succeeded; SNOPT median "
            f"{s['snopt_s']['median']:.2f} s, mean {s['snopt_s']['mean']:.2f} s"
        )
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
