"""The plan's phases with its task phase (the task's resolution and problems: thousands of small
eager JAX operations) on the host CPU device (``planner.on_the_host``, the planner's way) and on
JAX's default device, alternating in one process, on the default scene, one-step, simulation off.
On a CPU the two are the same; on a GPU the default device pays a launch and a wait for each
operation. Run from the repository root on a GPU machine::

    python scripts/bench_task_phase.py --seeds 64 1024 --repeats 4 --out results/bench_task_phase_gpu.json
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from pathlib import Path

from bench_plan import PhaseClock  # scripts/ is on the path of a script run from it

import jaxplan
from jaxplan import PlanConfig, plan, planner
from jaxplan.results import run_metadata, write_json_atomic


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[64, 1024])
    parser.add_argument("--repeats", type=int, default=4, help="plans per placement and seed count")
    parser.add_argument("--out", type=Path, default=Path("results/bench_task_phase.json"))
    args = parser.parse_args()
    if args.repeats < 2:
        parser.error(
            f"--repeats must be at least 2 (the first plan of each compiles); got {args.repeats}"
        )
    config = PlanConfig().replace(simulate=False)
    scene = jaxplan.default_scene()
    on_host = planner.on_the_host
    runs: dict[str, list] = {}
    try:
        for seeds in args.seeds:
            for k, where in enumerate(("host", "device") * args.repeats):
                planner.on_the_host = on_host if where == "host" else contextlib.nullcontext
                phases = PhaseClock()
                start = time.perf_counter()
                result = plan(scene, mode="one-step", num_seeds=seeds, key=k, config=config,
                              progress=phases)  # fmt: skip
                row = {"wall_s": time.perf_counter() - start, "success": bool(result.success),
                       "phases_s": phases.done()}  # fmt: skip
                runs.setdefault(f"{seeds}_{where}", []).append(row)
                print(seeds, where, f"{row['wall_s']:.3f} s", flush=True)
    finally:
        planner.on_the_host = on_host
    summary = {}
    for name, rows in runs.items():
        warm = rows[1:]  # the first of each compiles
        summary[name] = {
            "warm_median_s": statistics.median(r["wall_s"] for r in warm),
            "task_phase_median_s": statistics.median(r["phases_s"].get("task", 0.0) for r in warm),
        }
    write_json_atomic(args.out, {"meta": run_metadata(), "summary": summary, "runs": runs})
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
