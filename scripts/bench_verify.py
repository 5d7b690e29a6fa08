"""Time of the MuJoCo verification on the real geometry (``verify.verify_trajectory``), on the
seeds of planned tasks.

Each task (``jaxplan.random_scene`` seeds) is planned once in one-step mode, simulation off;
then every seed's waypoints are checked ``--repeats`` times along their straight segments (the
check ``plan()`` runs on its candidates), and the time of each check is recorded with its
outcome (passed, and a digest of the problems it reported), so that two versions of the
verifier run on the same plans can be compared for the same reports. The planning is not timed.

Run from the repository root (or with another tree's ``jaxplan`` first on ``PYTHONPATH``, to
time that version on the same tasks)::

    python scripts/bench_verify.py --tasks 0 1 2 3 4 5
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import statistics
import time
from pathlib import Path

import numpy as np

from jaxplan.config import PlanConfig
from jaxplan.pipeline import plan
from jaxplan.planner import fixed_shapes
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene
from jaxplan.task import resolve_task
from jaxplan.verify import samples_for, verify_trajectory


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, nargs="+", default=list(range(6)),
                        help="random_scene seeds")  # fmt: skip
    parser.add_argument("--seeds", type=int, default=16, help="seeds per plan")
    parser.add_argument("--repeats", type=int, default=2, help="checks of each seed")
    parser.add_argument("--out", type=Path, default=Path("results/bench_verify.json"))
    args = parser.parse_args()
    if args.seeds < 1 or args.repeats < 1:
        parser.error(f"--seeds and --repeats must be at least 1; got {args.seeds}, {args.repeats}")
    return args


def main() -> None:
    args = parse_args()
    config = PlanConfig().replace(simulate=False)
    resolution = config.verification.resolution
    rows = []
    for seed in args.tasks:
        scene = random_scene(seed)
        result = plan(scene, "one-step", args.seeds, 1, config)
        task = fixed_shapes(resolve_task(scene), config)  # the planner's grasps
        for s in range(len(result.waypoints)):
            waypoints = np.asarray(result.waypoints[s])
            if not np.all(np.isfinite(waypoints)):
                continue
            grasp = task.grasps[int(result.grasp[s])]
            samples = sum(samples_for(a, b, resolution) for a, b in itertools.pairwise(waypoints))
            times, report = [], None
            for _ in range(args.repeats):
                start = time.perf_counter()
                report = verify_trajectory(
                    task, waypoints, result.pick_waypoint, result.place_waypoint, grasp,
                    resolution, config.problem.tilt_limit_deg,
                )  # fmt: skip
                times.append(time.perf_counter() - start)
            digest = hashlib.sha256("\n".join(report.problems).encode()).hexdigest()[:12]
            rows.append({"task": seed, "seed": s, "ok": report.ok, "problems": digest,
                         "samples": int(samples), "time_s": min(times)})  # fmt: skip
        print(f"task {seed}: {sum(r['task'] == seed for r in rows)} seeds checked", flush=True)
    total = sum(r["time_s"] for r in rows)
    out = {
        "meta": run_metadata(),
        "settings": vars(args) | {"out": str(args.out)},
        "notes": "verify_trajectory of every finite seed of each planned task (one-step, "
        "simulation off), the fastest of --repeats checks; 'problems' is a digest of the "
        "reported problems (two verifier versions on the same plans must agree)",
        "checks": len(rows),
        "passed": sum(r["ok"] for r in rows),
        "total_time_s": total,
        "median_time_s": statistics.median(r["time_s"] for r in rows) if rows else None,
        "samples_per_s": sum(r["samples"] for r in rows) / total if total else None,
        "rows": rows,
    }
    write_json_atomic(args.out, out)
    print(f"{len(rows)} checks, {out['passed']} passed, {total:.2f} s in all -> {args.out}")


if __name__ == "__main__":
    main()
