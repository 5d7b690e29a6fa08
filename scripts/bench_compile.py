"""How long the solver's programs take to trace and compile: what a first plan waits for.

On the default scene, for each program a plan runs (the IK of the pick and of the place pose,
every grasp's restarts in one call; the one-step trajectory; the two-step pick and place
trajectories), with the shapes the planner gives them at ``--seeds``: JAX's caches are
cleared, then ``solver.solve_seeds`` is traced, lowered (the StableHLO's size in lines) and
compiled by XLA, each step timed, and the compiled program run twice (the second call timed).
The compilation cache is off (``JAXPLAN_NO_CACHE=1``): this is a fresh process's first plan
without a cache. ``scripts/bench_plan.py``'s cold runs give the whole first plan.

Run from the repository root::

    python scripts/bench_compile.py --seeds 16
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ["JAXPLAN_NO_CACHE"] = "1"

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import planner
from jaxplan.config import PlanConfig
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scene import default_scene
from jaxplan.solver import solve_seeds


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=16, help="trajectory seeds")
    parser.add_argument("--key", type=int, default=0, help="the planner's key (IK and seeds)")
    parser.add_argument("--out", type=Path, default=Path("results/bench_compile.json"))
    return parser.parse_args()


def programs(scene, seeds: int, key: int, config: PlanConfig) -> dict[str, tuple]:
    """The arguments of every solver call of a one-step and a two-step plan: the problems as
    the planner batches them, starts of the planner's shapes (the task's seeds for the
    trajectories; zeros for IK, whose starts are random), the solver settings."""
    robot = scene.robot
    restarts = config.seeding.ik_restarts
    K = planner.ik_waypoints(config.problem)
    out = {}
    for mode, parts in (("one-step", ("one-step",)), ("two-step", ("pick", "place"))):
        prep = planner.prepare(scene, mode, seeds, key, config)
        if mode == "one-step":
            per_grasp = np.repeat(np.arange(len(prep.problems)), restarts)
            for target in ("pick", "place"):
                ik = [p[f"ik_{target}"] for p in prep.problems]
                starts = jnp.zeros((len(per_grasp), K, prep.seeds.shape[-1]), jnp.float32)
                out[f"ik {target}"] = (
                    robot, planner.select_problems(ik, per_grasp), starts,
                    config.seeding.ik_solver, None,
                )  # fmt: skip
        groups = jnp.zeros(seeds, jnp.int32)
        for part in parts:
            batch = planner.select_problems([p[part] for p in prep.problems], prep.grasp_of_seed)
            name = part if mode == "one-step" else f"two-step {part}"
            out[name] = (robot, batch, jnp.asarray(prep.seeds), config.solver, groups)
    return out


def measure(args: tuple) -> dict:
    jax.clear_caches()
    start = time.perf_counter()
    traced = solve_seeds.trace(*args)
    traced_at = time.perf_counter()
    lowered = traced.lower()
    lowered_at = time.perf_counter()
    lines = lowered.as_text().count("\n")
    compile_start = time.perf_counter()
    compiled = lowered.compile()
    compiled_at = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    run_start = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    return {
        "trace_s": traced_at - start,
        "lower_s": lowered_at - traced_at,
        "stablehlo_lines": lines,
        "compile_s": compiled_at - compile_start,
        "run_s": time.perf_counter() - run_start,
    }


def main() -> None:
    args = parse_args()
    if args.seeds < 1:
        raise SystemExit("--seeds must be at least 1")
    config = PlanConfig().replace(simulate=False)
    calls = programs(default_scene(), args.seeds, args.key, config)
    rows = {}
    for name, call in calls.items():
        rows[name] = measure(call)
        r = rows[name]
        print(
            f"{name:16s} trace {r['trace_s']:5.1f} s, lower {r['lower_s']:4.1f} s, "
            f"{r['stablehlo_lines']:6d} lines, compile {r['compile_s']:5.1f} s, "
            f"run {r['run_s']:5.2f} s",
            flush=True,
        )
    total = {k: sum(r[k] for r in rows.values()) for k in ("trace_s", "lower_s", "compile_s")}
    record = {
        "meta": run_metadata(),
        "settings": {"scene": "default", **vars(args), "out": str(args.out)},
        "programs": rows,
        "total_s": total,
    }
    write_json_atomic(args.out, record)
    print(f"total: trace {total['trace_s']:.1f} s, compile {total['compile_s']:.1f} s")
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
