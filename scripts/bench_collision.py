"""Benchmark the batched collision residual and its Jacobian on the CPU.

Configurations are random and near the table (base x in [0.2, 0.5] m, y in [-0.2, 0.2] m, yaw in
[-pi, pi], arm joints uniform in their limits), so that many sphere/obstacle pairs are within the
margin. Scene: ``jaxplan.default_scene()`` (robot spheres, every obstacle incl. the floor), float32.

Eight cells per batch size, each one ``jax.jit`` of ``jax.vmap`` over a one-configuration
function (batches above ``--chunk`` run as ``jax.lax.map(..., batch_size=chunk)`` to bound
memory), all on the one collision kernel of ``jaxplan.collision``:

* ``pairs/res``: ``collision_residual_one``, one hinge per pair (sphere x obstacle and the
  partner table's sphere pairs), everything checked;
* ``pairs/res_jac``: the same plus its Jacobian w.r.t. q (``jax.jacfwd``, 8 columns);
* ``per_sphere/res`` and ``per_sphere/res_jac``: ``collision_rows`` with everything checked
  (``check_everything``), the same penalty folded per sphere, its Jacobian by ``jax.jacfwd``;
* ``per_sphere_carried/res_jac``: per sphere with the pick object held in the hand
  (``attach_object``) and removed from the obstacles;
* ``solver/res`` and ``solver/res_jac``, ``solver_carried/res_jac``: what the trajectory solver
  evaluates, ``jaxplan.problem.collision_rows_at`` and ``collision_rows_and_jacobian_at`` (rows
  per sphere, the Jacobian in closed form for the ``jacobian_rows`` largest rows and their
  ``jacobian_pairs`` largest sphere-pair hinges) on the default scene's one-step problem
  (``jaxplan.planner.trajectory_problems``, its margin and masks), at a check point before the
  pick and at one while carrying.

Each cell is warmed up (compiled) once, then repeated until about ``--budget`` seconds have passed
(at least 3 and at most ``--repeats`` times); a cell whose outputs would exceed ``--max-gb`` is
skipped and listed as such. Jacobian cells of batches above ``--max-jac-configs`` (4,096) reuse
the timing at that batch, scaled per configuration (``extrapolated``): lax.map runs its chunks
in turn, and one such call would take up to minutes here. The JSON under ``results/`` holds
median and p95 seconds per call, configurations per second, residual length and residual /
Jacobian entries per second.

Run from the repository root::

    python scripts/bench_collision.py            # full run, results/bench_collision.json
    python scripts/bench_collision.py --quick    # seconds; results/bench_collision_quick.json
"""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan import sample_configurations
from jaxplan.benchmarking import time_calls, timing_summary
from jaxplan.collision import (
    attach_object,
    check_everything,
    collision_residual_one,
    collision_rows,
    sphere_model,
)
from jaxplan.config import PlanConfig
from jaxplan.planner import trajectory_problems
from jaxplan.problem import collision_rows_and_jacobian_at, collision_rows_at
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.task import resolve_task

DEFAULT_BATCHES = (1, 4, 16, 64, 256, 1024, 4096, 16384, 65536)
QUICK_BATCHES = (1, 16, 256)
BASE_X = (0.2, 0.5)
BASE_Y = (-0.2, 0.2)
GRASP_OFFSET = np.array([0.0, 0.0, 0.06])  # object centre in the palm frame [m]


RESIDUALS = {"pairs": collision_residual_one, "per_sphere": collision_rows}
# (variant, residual function, carried object, op)
CELLS = (
    ("pairs", "pairs", False, "res"),
    ("pairs", "pairs", False, "res_jac"),
    ("per_sphere", "per_sphere", False, "res"),
    ("per_sphere", "per_sphere", False, "res_jac"),
    ("per_sphere_carried", "per_sphere", True, "res_jac"),
    ("solver", "solver", False, "res"),
    ("solver", "solver", False, "res_jac"),
    ("solver_carried", "solver", True, "res_jac"),
)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=None)
    parser.add_argument("--repeats", type=int, default=30, help="most timed calls per cell")
    parser.add_argument("--budget", type=float, default=0.5, help="seconds of repeats per cell")
    parser.add_argument("--chunk", type=int, default=4096, help="lax.map batch size above this")
    parser.add_argument("--max-gb", type=float, default=6.0, help="skip cells with larger outputs")
    parser.add_argument(
        "--max-jac-configs",
        type=int,
        default=4096,
        help="Jacobian cells of larger batches reuse the timing of this many configurations "
        "(0: time every cell in full, about 15 min or more)",
    )
    parser.add_argument("--margin", type=float, default=0.02, help="hinge margin [m]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="tiny run: few batches, repeats")
    args = parser.parse_args()
    if args.quick:
        args.batch_sizes = args.batch_sizes or list(QUICK_BATCHES)
        args.repeats, args.budget = 3, 0.2
    args.batch_sizes = args.batch_sizes or list(DEFAULT_BATCHES)
    if args.out is None:
        name = "bench_collision_quick.json" if args.quick else "bench_collision.json"
        args.out = Path("results") / name
    return args


# --- JAX ------------------------------------------------------------------------------------


def _over_batch(one, qs, chunk: int):
    """``one`` over every configuration in ``qs``: vmap, or ``lax.map`` in chunks of ``chunk``
    configurations for larger batches."""
    if qs.shape[0] <= chunk:
        return jax.vmap(one)(qs)
    return jax.lax.map(one, qs, batch_size=chunk)


@functools.partial(jax.jit, static_argnames=("residual", "jacobian", "chunk"))
def batched_residual(robot, qs, check, margin, *, residual, jacobian, chunk):
    """The residual (and, with ``jacobian``, its Jacobian w.r.t. q) of every configuration in
    ``qs`` for what ``check`` checks: vmap, or ``lax.map`` in chunks of ``chunk``
    configurations for larger batches."""
    fn = RESIDUALS[residual]

    def one(q):
        def r(qq):
            return fn(robot, check, qq, margin)

        if not jacobian:
            return r(q)
        jac, res = jax.jacfwd(lambda qq: (r(qq), r(qq)), has_aux=True)(q)
        return res, jac

    return _over_batch(one, qs, chunk)


@functools.partial(jax.jit, static_argnames=("jacobian", "chunk"))
def batched_solver_rows(robot, qs, problem, check_point, *, jacobian, chunk):
    """The solver's collision rows (and their closed-form Jacobian) at one check point."""

    def one(q):
        if jacobian:
            return collision_rows_and_jacobian_at(robot, problem, q, check_point)
        return collision_rows_at(robot, problem, q, check_point)

    return _over_batch(one, qs, chunk)


def solver_problem(scene):
    """The default one-step problem of the scene's first grasp, and a check point before the
    pick and one while carrying."""
    task = resolve_task(scene)
    problems = trajectory_problems(task, task.grasps[0], PlanConfig(), scene.q_start, "one-step")
    problem = problems["one-step"]
    carrying = np.flatnonzero(np.asarray(problem.carrying))
    return problem, int(np.flatnonzero(~np.asarray(problem.carrying))[0]), int(carrying[-1])


def residual_length(robot, check, residual: str, margin: float) -> int:
    fn = RESIDUALS[residual]
    q = jnp.zeros(robot.num_q, dtype=jnp.float32)
    return int(jax.eval_shape(lambda qq: fn(robot, check, qq, margin), q).shape[0])


# --- checks ---------------------------------------------------------------------------------


def checks(robot, free, held, q: np.ndarray, margin: float) -> dict:
    """Consistency on a few configurations: equal penalties of both residuals, chunked equals
    vmapped, and how many rows are active (nonzero) near the table (``free``, ``held``: what is
    checked without and with the carried object)."""
    qs = jnp.asarray(q)
    kw = {"margin": margin}
    pairs = batched_residual(robot, qs, free, residual="pairs", jacobian=False, chunk=len(q), **kw)
    per, per_jac = batched_residual(
        robot, qs, free, residual="per_sphere", jacobian=True, chunk=len(q), **kw
    )
    per_chunked, jac_chunked = batched_residual(
        robot, qs, free, residual="per_sphere", jacobian=True, chunk=len(q) // 4, **kw
    )
    carried_res = batched_residual(
        robot, qs, held, residual="per_sphere", jacobian=False, chunk=len(q), **kw
    )
    pen_pairs = np.sum(np.asarray(pairs, np.float64) ** 2, axis=1)
    pen_per = np.sum(np.asarray(per, np.float64) ** 2, axis=1)
    return {
        "configs": len(q),
        "max_penalty_diff_pairs_vs_per_sphere": float(np.abs(pen_pairs - pen_per).max()),
        "max_penalty": float(pen_pairs.max()),
        "max_diff_chunked_vs_vmap_residual": float(np.abs(per - per_chunked).max()),
        "max_diff_chunked_vs_vmap_jacobian": float(np.abs(per_jac - jac_chunked).max()),
        "fraction_configs_in_contact": float(np.mean(pen_pairs > 0)),
        "mean_active_pair_rows": float(np.mean(np.sum(np.asarray(pairs) > 0, axis=1))),
        "mean_active_sphere_rows": float(np.mean(np.sum(np.asarray(per) > 0, axis=1))),
        "mean_active_sphere_rows_carried": float(
            np.mean(np.sum(np.asarray(carried_res) > 0, axis=1))
        ),
    }


# --- driver ---------------------------------------------------------------------------------


def bench_cell(ctx: dict, variant, residual, with_object, op, q_dev, args) -> dict:
    batch = q_dev.shape[0]
    robot = ctx["robot"]
    check = ctx["held"] if with_object else ctx["free"]
    length = ctx["lengths"][variant]
    jacobian = op == "res_jac"
    out_bytes = batch * length * (1 + (robot.num_q if jacobian else 0)) * 4
    row = {
        "variant": variant,
        "residual": residual,
        "carried": with_object,
        "op": op,
        "batch": batch,
        "residual_length": length,
        "jacobian_shape": [length, robot.num_q] if jacobian else None,
        "chunked": batch > args.chunk,
        "output_gb": out_bytes / 1e9,
    }
    if out_bytes / 1e9 > args.max_gb:
        return {**row, "skipped": f"outputs {out_bytes / 1e9:.1f} GB > --max-gb {args.max_gb:g}"}

    timed = batch
    if jacobian and args.max_jac_configs > 0:
        timed = min(batch, args.max_jac_configs)
    q_timed = q_dev[:timed]
    key = (variant, op, timed)

    def fn():
        if residual == "solver":
            point = ctx["carry_point"] if with_object else ctx["free_point"]
            return jax.block_until_ready(
                batched_solver_rows(robot, q_timed, ctx["problem"], point,
                                    jacobian=jacobian, chunk=args.chunk)
            )  # fmt: skip
        return jax.block_until_ready(
            batched_residual(
                robot, q_timed, check, args.margin,
                residual=residual, jacobian=jacobian, chunk=args.chunk,
            )
        )  # fmt: skip

    if key not in ctx["times"]:  # a smaller batch of this cell may have timed these already
        ctx["times"][key] = time_calls(fn, args.repeats, args.budget)
    summary = timing_summary(ctx["times"][key], batch, timed)
    rate = summary["configs_per_s"]
    return {
        **row,
        **summary,
        "skipped": None,
        "timed_chunked": timed > args.chunk,
        "residual_entries_per_s": rate * length,
        "jacobian_entries_per_s": rate * length * robot.num_q if jacobian else None,
    }


def print_table(rows: list[dict]) -> None:
    header = f"{'variant':<20}{'op':<8}{'batch':>6}{'R':>5}{'reps':>5}{'median s':>10}{'p95 s':>10}"
    print(header + f"{'cfg/s':>10}{'jac ent/s':>10}  path")
    for r in rows:
        head = f"{r['variant']:<20}{r['op']:<8}{r['batch']:>6}{r['residual_length']:>5}"
        if r["skipped"]:
            print(f"{head}  skipped: {r['skipped']}")
            continue
        jac = r["jacobian_entries_per_s"]
        print(
            f"{head}{r['repeats']:>5}{r['median_s']:>10.2e}{r['p95_s']:>10.2e}"
            f"{r['configs_per_s']:>10.3g}{'-' if jac is None else format(jac, '.3g'):>10}"
            f"  {'lax.map' if r['chunked'] else 'vmap'}{'*' if r['extrapolated'] else ''}"
        )
    if any(r.get("extrapolated") for r in rows):
        print("* reuses the timing of batch timed_configs, scaled per configuration")


def settings(args, scene, obstacles) -> dict:
    return {
        "batch_sizes": args.batch_sizes,
        "max_repeats": args.repeats,
        "min_repeats": 3,
        "budget_s_per_cell": args.budget,
        "chunk": args.chunk,
        "max_output_gb": args.max_gb,
        "max_jacobian_timed_configs": args.max_jac_configs,
        "margin_m": args.margin,
        "seed": args.seed,
        "dtype": "float32",
        "jax_x64": bool(jax.config.jax_enable_x64),
        "base_x_range_m": list(BASE_X),
        "base_y_range_m": list(BASE_Y),
        "robot_spheres": int(scene.spheres.radius.shape[0]),
        "self_pairs": int(scene.spheres.self_pairs.shape[0]),
        "obstacles": list(obstacles.names),
        "pick_object": scene.pick_object,
        "carried_spheres": int(scene.object_spheres(scene.pick_object).radius.shape[0]),
        "grasp_offset_in_palm_m": GRASP_OFFSET.tolist(),
    }


NOTES = [
    "Times are seconds per call for the whole batch, warm (one untimed warm-up call per cell, "
    "which compiles), block_until_ready on the outputs; inputs already on the device.",
    "Each cell is one jax.jit of jax.vmap over a one-configuration function; batches above "
    "settings.chunk run as jax.lax.map(fn, qs, batch_size=chunk) (chunked=true).",
    "All cells run jaxplan.collision's one kernel. pairs: collision_residual_one (hinge per "
    "pair, everything checked: sphere x obstacle, then the partner table's sphere pairs; "
    "unchecked pairs are rows of zeros). per_sphere: collision_rows with check_everything (sqrt "
    "of the summed squared hinges per sphere), Jacobian by jax.jacfwd. per_sphere_carried: "
    "per_sphere with the pick object attached at grasp_offset_in_palm_m (identity rotation) and "
    "switched off in the obstacles.",
    "res_jac: residual and jax.jacfwd Jacobian w.r.t. the 8 planning joints in one call "
    "(jacfwd with has_aux, so the primal is computed once).",
    "residual_entries_per_s = configs_per_s * residual_length; jacobian_entries_per_s = "
    "configs_per_s * residual_length * 8.",
    "Jacobian cells with extrapolated=true were not timed themselves: they reuse the timings "
    "of the same cell at batch timed_configs (settings.max_jacobian_timed_configs), scaled by "
    "batch / timed_configs. lax.map runs its chunks one after another, so a chunked call costs "
    "about batch / chunk times one chunk; the residual-only rows (timed in full, lax.map) show "
    "this. Timing these cells in full (--max-jac-configs 0) takes 16 to 200 s per call here. "
    "checks.max_diff_chunked_vs_vmap_* confirm the chunked path gives identical results.",
    "Cells with skipped set were not run: their outputs alone would exceed max_output_gb.",
    "solver: jaxplan.problem.collision_rows_at / collision_rows_and_jacobian_at on the default "
    "scene's one-step PlanningProblem (trajectory_problems: first grasp, PlanConfig() margin, masks and "
    "jacobian_rows, jacobian_pairs): one row per robot and carried sphere; the Jacobian in "
    "closed form (each hinge's force and moment through its bodies' linear and angular "
    "Jacobians) for the jacobian_rows largest rows and their jacobian_pairs largest pair hinges. "
    "solver_carried: at a check point with the object in the hand.",
]


def main() -> None:
    args = parse_args()
    wall_start = time.perf_counter()
    scene = jaxplan.default_scene()
    robot = scene.robot
    obstacles = scene.obstacles()
    carried = attach_object(scene.object_spheres(scene.pick_object), (GRASP_OFFSET, np.eye(3)))
    obstacles_carried = obstacles.without(scene.pick_object)
    free = check_everything(sphere_model(scene.spheres, robot), obstacles)
    held = check_everything(sphere_model(scene.spheres, robot, carried), obstacles_carried)
    problem, free_point, carry_point = solver_problem(scene)
    solver_length = int(
        jax.eval_shape(
            lambda q: collision_rows_at(robot, problem, q, free_point),
            jnp.zeros(robot.num_q, jnp.float32),
        ).shape[0]
    )
    ctx = {
        "problem": problem,
        "free_point": free_point,
        "carry_point": carry_point,
        "robot": robot,
        "free": free,
        "held": held,
        "times": {},
        "lengths": {
            "pairs": residual_length(robot, free, "pairs", args.margin),
            "per_sphere": residual_length(robot, free, "per_sphere", args.margin),
            "per_sphere_carried": residual_length(robot, held, "per_sphere", args.margin),
            "solver": solver_length,
            "solver_carried": solver_length,
        },
    }
    q_all = sample_configurations(robot, max(args.batch_sizes), args.seed, BASE_X, BASE_Y).astype(
        np.float32
    )
    q_check = sample_configurations(robot, 256, args.seed + 1, BASE_X, BASE_Y).astype(np.float32)
    check = checks(robot, free, held, q_check, args.margin)

    rows = []
    for batch in args.batch_sizes:
        q_dev = jax.device_put(jnp.asarray(q_all[:batch]))
        for cell in CELLS:
            rows.append(bench_cell(ctx, *cell, q_dev, args))
        elapsed = time.perf_counter() - wall_start
        print(f"batch {batch} done ({elapsed:.0f} s)", flush=True)

    wall = time.perf_counter() - wall_start
    payload = {
        "meta": run_metadata(),
        "settings": {
            **settings(args, scene, obstacles),
            "solver_problem": {
                "mode": "one-step",
                "margin_m": float(problem.margin),
                "jacobian_rows": problem.jacobian_rows,
                "jacobian_pairs": problem.jacobian_pairs,
                "check_points": {"before_pick": free_point, "carrying": carry_point},
                "rows": solver_length,
            },
        },
        "notes": NOTES,
        "checks": check,
        "results": rows,
        "wall_time_s": wall,
    }
    path = write_json_atomic(args.out, payload)
    print_table(rows)
    print(f"checks ({check['configs']} configs): {check}")
    print(f"wall time {wall:.1f} s; wrote {path}")


if __name__ == "__main__":
    main()
