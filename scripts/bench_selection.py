"""The simulated selection quickest first against simulating every candidate, on the same
candidates.

Each task (the default scene, then ``jaxplan.random_scene`` seeds) is planned once per mode with
simulation on (``plan()``, which simulates its candidates quickest first, a round as wide as the
C backend's threads at a time, until one is executable). Its candidate seeds (the verified
quickest and the cheapest: ``Plan.candidate_seeds``) are then executed twice, one after the
other in this process: every one in one batch (``pipeline.execute_seeds``, what ``plan()`` did
before the rounds), and in rounds (``pipeline.simulate_in_rounds``). Reported per task and mode:
both wall times (timing, simulation, judging and the executed trajectory's check), the seeds each
simulated, and whether both chose the same seed (they must).

Run from the repository root::

    python scripts/bench_selection.py --tasks -1 0 1 2 3 4 5 6 7 8   # -1: the default scene
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import jaxplan
from jaxplan import pipeline, rollout
from jaxplan.choices import MODES
from jaxplan.config import PlanConfig
from jaxplan.planner import fixed_shapes
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene
from jaxplan.task import resolve_task


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, nargs="+", default=[-1, *range(9)],
                        help="random_scene seeds; -1 is the default scene")  # fmt: skip
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--backend", default="c", choices=("c", "mjx"))
    parser.add_argument("--out", type=Path, default=Path("results/bench_selection.json"))
    return parser.parse_args()


def compare(scene, result, config: PlanConfig) -> dict:
    """Both selections on ``result``'s candidates (see the module's docstring)."""
    task = fixed_shapes(resolve_task(scene), config)  # the planner's grasps
    seeds = list(result.candidate_seeds)

    def execute(chosen):
        return pipeline.execute_seeds(
            scene, task, result.waypoints, chosen, result.grasp, result.mode,
            result.pick_waypoint, result.place_waypoint, config,
        )  # fmt: skip

    start = time.perf_counter()
    every, _ = execute(seeds)
    every_s = time.perf_counter() - start
    width = rollout.parallel_width(config.execution.backend)
    start = time.perf_counter()
    done, verdicts, _ = pipeline.simulate_in_rounds(seeds, width or len(seeds), execute)
    rounds_s = time.perf_counter() - start
    best_every = rollout.fastest_executable(every)
    best_rounds = rollout.fastest_executable(verdicts)
    return {
        "candidates": len(seeds),
        "width": width,
        "every_s": every_s,
        "rounds_s": rounds_s,
        "rounds_simulated": len(done),
        "best_every": None if best_every is None else seeds[best_every],
        "best_rounds": None if best_rounds is None else done[best_rounds],
        "plan_best": result.best,
        "plan_simulation_time_s": result.simulation_time_s,
        "executable_every": [bool(v.executable) for v in every],
    }


def main() -> None:
    args = parse_args()
    config = PlanConfig().replace(simulate=True, backend=args.backend)
    base = jaxplan.default_scene()
    rows = []
    for task in args.tasks:
        scene = base if task < 0 else random_scene(task, base)
        for mode in args.modes:
            result = jaxplan.plan(scene, mode=mode, num_seeds=args.seeds, key=0, config=config)
            if not result.candidate_seeds:
                rows.append({"task": task, "mode": mode, "candidates": 0})
                print(f"task {task:3d} {mode}: no verified candidate", flush=True)
                continue
            row = {"task": task, "mode": mode, **compare(scene, result, config)}
            rows.append(row)
            print(f"task {task:3d} {mode}: every {row['every_s']:.2f} s ({row['candidates']}), "
                  f"rounds {row['rounds_s']:.2f} s ({row['rounds_simulated']}), "
                  f"best {row['best_every']} / {row['best_rounds']}", flush=True)  # fmt: skip
    compared = [r for r in rows if r.get("candidates")]
    summary = {
        "compared": len(compared),
        "same_choice": sum(r["best_every"] == r["best_rounds"] for r in compared),
        "every_s_median": statistics.median(r["every_s"] for r in compared) if compared else None,
        "rounds_s_median": statistics.median(r["rounds_s"] for r in compared) if compared else None,
        "every_s_total": sum(r["every_s"] for r in compared),
        "rounds_s_total": sum(r["rounds_s"] for r in compared),
    }
    payload = {"meta": run_metadata(), "settings": vars(args) | {"out": str(args.out)},
               "summary": summary, "rows": rows}  # fmt: skip
    write_json_atomic(args.out, payload)
    print(summary)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
