"""What the swept-path bound (``ProblemConfig.sweep``, ``problem.chord_bounds``) costs in a plan.

On the default scene, one-step, the same prepared task (IK, seeds) for every measurement, warm
(each jitted function called once before it is timed), medians of ``--repeats`` calls:

- ``chord_bounds``: the bound alone for every seed's trajectory problem (vmapped, jitted),
  both chords of every check point; ``swept_bound``: what the solver's linearisations take of
  it (the lower of the two, hinged by the collision rows);
- the IK of the pick pose (``planner.ik_solutions``: every grasp's restarts in one call; IK
  problems have no swept-path bound);
- the trajectory solve (``planner.one_step_candidates``) with the bound (the planner's setting)
  and without it (``sweep=0``: a probe of the bound's share, not a setting to plan with).

Run from the repository root::

    python scripts/bench_sweep_bound.py --seeds 16 --repeats 5
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import planner
from jaxplan.config import PlanConfig
from jaxplan.problem import chord_bounds, swept_bound
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scene import default_scene


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=16, help="trajectory seeds")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per measurement")
    parser.add_argument("--key", type=int, default=0, help="the planner's key (IK and seeds)")
    parser.add_argument("--out", type=Path, default=Path("results/bench_sweep_bound.json"))
    return parser.parse_args()


def median_seconds(fn, repeats: int) -> tuple[float, list[float]]:
    """The median wall time of ``repeats`` calls of ``fn`` after one untimed call."""
    jax.block_until_ready(fn())
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def main() -> None:
    args = parse_args()
    if args.seeds < 1 or args.repeats < 1:
        raise SystemExit("--seeds and --repeats must be at least 1")
    scene = default_scene()
    robot = scene.robot
    config = PlanConfig().replace(simulate=False)
    prep = planner.prepare(scene, "one-step", args.seeds, args.key, config)
    batch = planner.select_problems([p["one-step"] for p in prep.problems], prep.grasp_of_seed)
    seeds = jnp.asarray(prep.seeds)
    bound = jax.jit(jax.vmap(lambda p, q: chord_bounds(robot, p, q)))
    rows = {}
    rows["chord_bounds_s"] = median_seconds(lambda: bound(batch, seeds), args.repeats)
    solver_bound = jax.jit(jax.vmap(lambda p, q: swept_bound(robot, p, q)))
    rows["swept_bound_s"] = median_seconds(lambda: solver_bound(batch, seeds), args.repeats)

    def ik():
        rng = np.random.default_rng(args.key)
        return planner.ik_solutions(prep.task, prep.problems, config, "pick", rng)[1]

    rows["ik_pick_s"] = median_seconds(ik, args.repeats)

    def solve(sweep: int):
        sweep_config = config.replace(sweep=sweep)
        problems = [
            planner.trajectory_problems(prep.task, g, sweep_config, scene.q_start, "one-step")
            for g in prep.task.grasps
        ]
        probe = dataclasses.replace(prep, problems=problems, config=sweep_config)
        return lambda: planner.one_step_candidates([probe])[0].result.status

    rows["solve_with_bound_s"] = median_seconds(solve(1), args.repeats)
    rows["solve_without_bound_s"] = median_seconds(solve(0), args.repeats)
    record = {
        "meta": run_metadata(),
        "settings": {"scene": "default", "mode": "one-step", **vars(args), "out": str(args.out)},
        "results": {name: {"median": m, "each": t} for name, (m, t) in rows.items()},
    }
    write_json_atomic(args.out, record)
    for name, (m, _) in rows.items():
        print(f"{name:24s} {m:8.3f}")
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
