"""Planning time and success of one-step and two-step planning, cold and warm, over seed counts
and randomised tasks.

- Cold: a fresh process plans once (compilation included), without the persistent compilation
  cache and then with it (a second fresh process reading the cache the first one wrote).
- Warm: the same process plans again with other random keys; the median of ``--repeats`` calls.
- Success rate: ``--tasks`` randomised tasks (``jaxplan.random_scene``: object pose on the
  table, shelf position) planned with ``--task-seeds`` seeds each, ``--task-batch`` tasks per
  compiled call (``plan_many``); a task succeeds if its best seed passes MuJoCo's verification.
- Drake: with one task per call, the one-step tasks that ``scripts/bench_drake.py`` also solved
  (its JSON, ``--drake``) are compared task by task: successes and median planning time.

Planning time is wall time from the scene to the verified plan (IK, seeds, the solve and the
MuJoCo verification); simulated execution is off here (``PlanConfig().replace(simulate=False)``: it is
measured by ``scripts/bench_rollout.py``). Run from the repository root::

    python scripts/bench_plan.py --seeds 1 16 64 --tasks 100            # this CPU
    python scripts/bench_plan.py --seeds 16 --tasks 100 --task-batch 1  # task by task, vs Drake
    python scripts/bench_plan.py --seeds 1 16 64 256 1024 --tasks 100 --task-seeds 64
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jaxplan
from jaxplan import MODES, PlanConfig
from jaxplan import plan as _plan
from jaxplan import plan_many as _plan_many
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene

CONFIG = PlanConfig().replace(simulate=False)


def plan(*args, **kwargs):
    return _plan(*args, config=CONFIG, **kwargs)


def plan_many(*args, **kwargs):
    return _plan_many(*args, config=CONFIG, **kwargs)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 16, 64], help="seed counts")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument("--repeats", type=int, default=3, help="warm calls per setting")
    parser.add_argument(
        "--cold-seeds",
        type=int,
        nargs="*",
        default=None,
        help="seed counts that get fresh-process (cold) runs (default: all; none: skip)",
    )
    parser.add_argument("--tasks", type=int, default=0, help="randomised tasks (0: none)")
    parser.add_argument("--task-seeds", type=int, default=16, help="seeds per randomised task")
    parser.add_argument("--task-batch", type=int, default=10, help="tasks per compiled call")
    parser.add_argument("--out", type=Path, default=Path("results/bench_plan.json"))
    parser.add_argument(
        "--drake",
        type=Path,
        default=Path("results/bench_drake.json"),
        help="scripts/bench_drake.py's results, compared task by task (with --task-batch 1)",
    )
    parser.add_argument("--child", nargs=2, metavar=("MODE", "SEEDS"), help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def outcome(result, wall_s: float) -> dict:
    names = result.status_names()
    return {
        "wall_s": wall_s,
        "converged_seeds": names.count("converged"),
        "num_seeds": len(names),
        "verified_success": result.success,
        "best_cost": float(result.cost[result.best]) if result.success else None,
        "best_path_length": result.path_length() if result.success else None,
    }


def child(args) -> None:
    """One cold plan in this fresh process (its caches as ``cold_run`` set them); prints one
    JSON line."""
    mode, seeds = args.child[0], int(args.child[1])
    scene = jaxplan.default_scene()
    start = time.perf_counter()
    result = plan(scene, mode=mode, num_seeds=seeds, key=0)
    print(json.dumps(outcome(result, time.perf_counter() - start)))


def cold_run(mode: str, seeds: int, cache: str | None) -> dict:
    """A fresh process's first plan: without any cache (``JAXPLAN_NO_CACHE``), or with the
    persistent compilation cache and the program store in ``cache``."""
    cmd = [sys.executable, __file__, "--child", mode, str(seeds)]
    env = {
        k: v for k, v in os.environ.items() if k not in ("JAXPLAN_NO_CACHE", "JAXPLAN_CACHE_DIR")
    }
    env.update({"JAXPLAN_CACHE_DIR": cache} if cache else {"JAXPLAN_NO_CACHE": "1"})
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    record = json.loads(proc.stdout.strip().splitlines()[-1])
    record["process_wall_s"] = time.perf_counter() - start  # interpreter start and imports too
    return record


def task_success(mode: str, tasks: int, seeds: int, batch: int) -> dict:
    base = jaxplan.default_scene()
    scenes = [random_scene(i, base) for i in range(tasks)]
    outcomes, times, lengths, fallbacks, phases = [], [], [], [], []
    for first in range(0, tasks, batch):
        chunk = scenes[first : first + batch]
        clock = PhaseClock()
        start = time.perf_counter()
        reporting = "progress" in inspect.signature(_plan_many).parameters  # a parent's may not
        plans = plan_many(chunk, mode=mode, num_seeds=seeds, key=first,
                          **({"progress": clock} if reporting else {}))  # fmt: skip
        clock("end")
        times.append((time.perf_counter() - start) / len(chunk))
        phases.append({name: t / len(chunk) for name, t in clock.done().items()})
        outcomes += [p.success for p in plans]
        lengths += [float(p.path_length()) if p.success else None for p in plans]
        fallbacks += [int(p.fallback) for p in plans]
        print(f"  {mode} tasks {first}-{first + len(chunk) - 1}: {sum(outcomes)}/{len(outcomes)}")
    return {
        "mode": mode,
        "tasks": tasks,
        "seeds_per_task": seeds,
        "tasks_per_call": batch,
        "success_rate": sum(outcomes) / len(outcomes),
        "successes": [int(s) for s in outcomes],
        "path_lengths": lengths,
        "fallbacks": fallbacks,
        "time_per_task_s": {"median": statistics.median(times), "per_call": times},
        "phases_per_task_s": phases,
        "phases_note": "per call, each phase's time (from its progress report to the next) over "
        "the call's tasks",
        "note": "the first call compiles; later calls of the same batch size do not",
    }


def drake_side_by_side(record: dict, drake_path: Path) -> dict | None:
    """jaxplan against Drake/SNOPT on the randomised tasks that both ran (``random_scene(i)``
    is the same task in both benchmarks). Needs one task per call (``--task-batch 1``), so that
    each task has its own planning time; task 0, whose call compiles, is left out of both."""
    if record["tasks_per_call"] != 1 or not drake_path.is_file():
        return None
    drake = {
        t["scene_seed"]: t["drake"]["sphere"]
        for t in json.loads(drake_path.read_text())["tasks"]
        if "sphere" in t.get("drake", {})
    }
    common = [i for i in range(1, record["tasks"]) if i in drake]
    if not common:
        return None
    times = record["time_per_task_s"]["per_call"]
    ours = statistics.median(times[i] for i in common)
    theirs = statistics.median(drake[i]["snopt_s"] for i in common)
    ours_ok = sum(record["successes"][i] for i in common)
    theirs_ok = sum(bool(drake[i]["success"]) for i in common)
    return {
        "drake_results": str(drake_path),
        "tasks": common,
        "jaxplan_successes": ours_ok,
        "drake_successes": theirs_ok,
        "jaxplan_median_s": ours,
        "drake_snopt_median_s": theirs,
        "speedup": theirs / ours,
        "times": "jaxplan: the whole plan (IK seeding, solve, MuJoCo verification); Drake: "
        "its SNOPT solves only (bench_drake.py's snopt_s, without its seeding)",
        "goal": "speedup >= 10 at equal or better success",
        "passed": theirs / ours >= 10 and ours_ok >= theirs_ok,
    }


class PhaseClock:
    """The planner's phases (``plan(..., progress=...)``: task, IK, solve, verify, simulate)
    timed by the progress reports: each phase lasts until the next one starts."""

    def __init__(self):
        self.marks: list[tuple[str, float]] = []

    def __call__(self, phase: str, message: str = "") -> None:
        self.marks.append((phase, time.perf_counter()))

    def kwargs(self) -> dict:
        """``progress=`` for planners that take it (the parent revision's does not)."""
        return {"progress": self} if "progress" in inspect.signature(_plan).parameters else {}

    def done(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for (phase, t0), (_, t1) in zip(self.marks, self.marks[1:], strict=False):
            out[phase] = out.get(phase, 0.0) + t1 - t0
        return out


def main() -> None:
    args = parse_args()
    if args.child:
        child(args)
        return
    scene = jaxplan.default_scene()
    rows, tasks = [], []

    def save() -> None:  # after every setting: an interrupted run keeps what it measured
        payload = {
            "meta": run_metadata(),
            "settings": {
                "scene": Path(scene.path).name,
                "matmul_precision": os.environ.get("JAX_DEFAULT_MATMUL_PRECISION", "default"),
                "plan_config": repr(CONFIG),
            },
            "results": rows,
            "randomised_tasks": tasks,
        }
        write_json_atomic(args.out, payload)

    for mode in args.modes:
        for seeds in args.seeds:
            row = {"mode": mode, "num_seeds": seeds}
            if args.cold_seeds is None or seeds in args.cold_seeds:
                row["cold_no_cache"] = cold_run(mode, seeds, None)
                with tempfile.TemporaryDirectory() as cache:
                    cold_run(mode, seeds, cache)  # fills the cache
                    row["cold_with_cache"] = cold_run(mode, seeds, cache)
            plan(scene, mode=mode, num_seeds=seeds, key=100)  # compile in this process
            warm = []
            for k in range(args.repeats):
                phases = PhaseClock()
                start = time.perf_counter()
                result = plan(scene, mode=mode, num_seeds=seeds, key=1 + k, **phases.kwargs())
                warm.append(
                    {**outcome(result, time.perf_counter() - start), "phases_s": phases.done()}
                )
            row["warm"] = warm
            row["warm_median_s"] = statistics.median(w["wall_s"] for w in warm)
            row["warm_phases_median_s"] = {
                name: statistics.median(w["phases_s"].get(name, 0.0) for w in warm)
                for name in dict.fromkeys(p for w in warm for p in w["phases_s"])
            }
            row["warm_success"] = sum(w["verified_success"] for w in warm) / len(warm)
            rows.append(row)
            cold = row.get("cold_no_cache", {}).get("wall_s", float("nan"))
            cached = row.get("cold_with_cache", {}).get("wall_s", float("nan"))
            print(
                f"{mode:9s} {seeds:5d} seeds: cold {cold:7.1f} s (cached {cached:6.1f} s), "
                f"warm median {row['warm_median_s']:6.2f} s, verified {row['warm_success']:.2f}",
                flush=True,
            )
            save()
    for mode in args.modes if args.tasks > 0 else ():
        record = task_success(mode, args.tasks, args.task_seeds, args.task_batch)
        if mode == "one-step":
            record["drake"] = drake_side_by_side(record, args.drake)
        tasks.append(record)
        save()
    save()
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
