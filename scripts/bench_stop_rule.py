"""What the batch's stopping rule (``SolverConfig.stop_fraction``) costs and saves, per task.

For the default scene and harder tasks (``varied_scene``), one-step, the same seeds and IK: the
trajectory solve with each stop fraction (1 = no early stop: the batch runs until every seed is
clear by the whole margin or the iterations run out), then every converged seed checked by
MuJoCo (``verify.verify_trajectory``, as the planner checks its candidates). Reported per task
and fraction: the solve time (warm), converged and verified seeds, the cheapest verified cost
and the converged seeds' smallest sphere-model clearances.

Run from the repository root::

    python scripts/bench_stop_rule.py --tasks -1 0 1 2 3 4 5   # -1: the default scene
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

import jaxplan
from jaxplan import planner
from jaxplan.config import PlanConfig
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import varied_scene
from jaxplan.solver import Status
from jaxplan.verify import verify_trajectory


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, nargs="+", default=[-1, 0, 1, 2, 3, 4, 5],
                        help="varied_scene seeds; -1 is the default scene")  # fmt: skip
    parser.add_argument("--fractions", type=float, nargs="+", default=[0.5, 1.0])
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--out", type=Path, default=Path("results/bench_stop_rule.json"))
    return parser.parse_args()


def one(scene, config: PlanConfig, num_seeds: int) -> dict:
    """Plan the task's one-step candidates with ``config`` and verify every converged seed."""
    prep = planner.prepare(scene, "one-step", num_seeds, 0, config)
    start = time.perf_counter()
    found = planner.one_step_candidates([prep])[0]
    solve_s = time.perf_counter() - start
    status = np.asarray(found.result.status)
    cost = np.asarray(found.result.cost)
    clearance = np.asarray(found.result.min_clearance)
    converged = np.flatnonzero(status == Status.CONVERGED)
    verified = [
        verify_trajectory(
            prep.task.real, found.waypoints[s], found.pick_waypoint, found.place_waypoint,
            prep.task.grasps[prep.grasp_of_seed[s]], config.verification.resolution,
            config.problem.tilt_limit_deg,
        ).ok
        for s in converged
    ]  # fmt: skip
    good = converged[np.array(verified, dtype=bool)] if len(converged) else converged
    return {
        "solve_s": solve_s,
        "converged": len(converged),
        "verified": len(good),
        "cheapest_verified_cost": float(np.min(cost[good])) if len(good) else None,
        "converged_clearance_mm": np.round(clearance[converged] * 1e3, 2).tolist(),
    }


def main() -> None:
    args = parse_args()
    base = PlanConfig()
    warm = planner.prepare(jaxplan.default_scene(), "one-step", args.seeds, 0, base)
    planner.one_step_candidates([warm])  # compiles the solver (every task shares its shapes)
    rows = []
    for task in args.tasks:
        scene = jaxplan.default_scene() if task < 0 else varied_scene(task)
        for fraction in args.fractions:
            solver = dataclasses.replace(base.solver, stop_fraction=fraction)
            row = {"task": task, "stop_fraction": fraction,
                   **one(scene, dataclasses.replace(base, solver=solver), args.seeds)}  # fmt: skip
            rows.append(row)
            print(f"task {task:3d} stop_fraction {fraction:.2f}: solve {row['solve_s']:.2f} s, "
                  f"converged {row['converged']}, verified {row['verified']}, "
                  f"cheapest verified {row['cheapest_verified_cost']}", flush=True)  # fmt: skip
    payload = {"meta": run_metadata(), "settings": vars(args) | {"out": str(args.out)},
               "rows": rows}  # fmt: skip
    write_json_atomic(args.out, payload)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
