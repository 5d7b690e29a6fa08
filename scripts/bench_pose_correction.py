"""Planning with and without the solver's pose correction (``SolverConfig.pose_correction``, in
the trajectory and the IK solver), the two settings alternating task by task in one process, so
that a machine whose speed drifts slows both alike: ``random_scene(0..N-1)``, one task per call,
simulation off; per setting the verified tasks, the median time per task and per phase (the
first task, which compiles, left out) and the path lengths. Run from the repository root::

    python scripts/bench_pose_correction.py --mode one-step --tasks 30
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

from bench_plan import PhaseClock  # scripts/ is on the path of a script run from it

import jaxplan
from jaxplan import MODES, PlanConfig, plan
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene


def settings() -> dict[str, PlanConfig]:
    on = PlanConfig().replace(simulate=False)
    off = on.replace(
        solver=dataclasses.replace(on.solver, pose_correction=False),
        ik_solver=dataclasses.replace(on.seeding.ik_solver, pose_correction=False),
    )
    return {"without": off, "with": on}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mode", choices=MODES, default="one-step")
    parser.add_argument("--tasks", type=int, default=30, help="randomised tasks (at least 2)")
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--out", type=Path, default=Path("results/bench_pose_correction.json"))
    args = parser.parse_args()
    if args.tasks < 2:
        parser.error(f"--tasks must be at least 2 (the first compiles); got {args.tasks}")
    configs = settings()
    base = jaxplan.default_scene()
    runs: dict[str, list[dict]] = {name: [] for name in configs}
    for i in range(args.tasks):
        names = list(configs) if i % 2 == 0 else list(configs)[::-1]
        for name in names:
            phases = PhaseClock()
            start = time.perf_counter()
            result = plan(random_scene(i, base), mode=args.mode, num_seeds=args.seeds, key=i,
                          config=configs[name], progress=phases)  # fmt: skip
            runs[name].append({
                "task": i, "success": bool(result.success), "wall_s": time.perf_counter() - start,
                "phases_s": phases.done(),
                "path_length": float(result.path_length()) if result.success else None,
            })  # fmt: skip
        print(i, " ".join(f"{n}: {runs[n][-1]['wall_s']:.2f} s" for n in configs), flush=True)
    summary = {}
    for name, rows in runs.items():
        warm = rows[1:]
        summary[name] = {
            "verified": sum(r["success"] for r in rows),
            "median_per_task_s": statistics.median(r["wall_s"] for r in warm),
            "median_phases_s": {
                phase: statistics.median(r["phases_s"].get(phase, 0.0) for r in warm)
                for phase in ("task", "ik", "solve", "verify")
            },
        }
    both = zip(runs["without"], runs["with"], strict=True)
    pairs = [(a["path_length"], b["path_length"]) for a, b in both
             if a["path_length"] and b["path_length"]]  # fmt: skip
    if pairs:
        summary["path_length_ratio_in_all"] = sum(b for _, b in pairs) / sum(a for a, _ in pairs)
    settings_record = {"mode": args.mode, "tasks": args.tasks, "seeds": args.seeds}
    write_json_atomic(args.out, {"meta": run_metadata(), "settings": settings_record,
                                 "summary": summary, "runs": runs})  # fmt: skip
    print(summary)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
