"""Simulated execution time of one-step against two-step plans over randomised tasks, and what
choosing the fastest executable candidate gains over taking the lowest-cost seed.

Each task (``jaxplan.random_scene``: object pose on the table, shelf position) is planned in both
modes with ``--seeds`` seeds (``--task-batch`` tasks per compiled call, ``plan_many``); the
verified seeds (at most ``--candidates``: the quickest by their timed motion, and the cheapest
verified one besides) are timed and executed in MuJoCo
(``jaxplan.rollout``) and judged, as ``plan()`` does: quickest first, until one is executable
(``--simulate-all``: every one). Per task and mode it records the fastest executable candidate's
execution time and the lowest-cost verified seed's (and whether that one was executable), where
that one was simulated.

The summary compares the modes on the tasks where both found an executable plan: the ratio of
one-step to two-step execution time per task (median, mean) and of their means (the issue's
goal: at most 0.70; the paper: 20.15 s / 26.96 s = 0.75). Results are saved after every batch
(atomically); ``--resume`` keeps the tasks already in ``--out``; ``--task-ids`` plans the listed
task seeds instead of a range. Run from the repository root::

    python scripts/bench_execution.py --tasks 100                       # this CPU (slow)
    python scripts/bench_execution.py --tasks 100 --seeds 64 --task-batch 25 --device gpu
    python scripts/bench_execution.py --generator varied --tasks 200 --check \
        --out results/bench_execution_varied.json                         # the grasp issue's

``--generator varied`` draws the harder tasks (``jaxplan.scenarios.varied_scene``: robot start,
table and shelf poses, pick object and rack varied; unsolvable draws rejected at generation);
``--check`` re-checks every plan called a success with ``tests/independent_check.py`` (a checker
that shares no code with jaxplan: pose, limits, grasp, place, tilt and contacts along the executed
trajectory) and counts the false successes; the summary reports per pick object and per rack.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

from jaxplan import MODES, PlanConfig, plan_many
from jaxplan.execution import motion_profile, motion_times
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene, varied_task

PAPER_RATIO = 20.15 / 26.96
GOAL_RATIO = 0.70
TASK_TIME_GOAL = 0.85


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=100, help="randomised tasks (seeds 0..N-1)")
    parser.add_argument("--first-task", type=int, default=0, help="seed of the first task")
    parser.add_argument(
        "--task-ids", type=int, nargs="+", default=None, metavar="SEED",
        help="these task seeds instead of --first-task and --tasks (e.g. an earlier run's failures)",
    )  # fmt: skip
    parser.add_argument("--seeds", type=int, default=16, help="planner seeds per task")
    parser.add_argument("--task-batch", type=int, default=10, help="tasks per compiled call")
    parser.add_argument("--candidates", type=int, default=8, help="simulated seeds per plan")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument(
        "--backend", default="c", choices=("c", "mjx"), help="rollout backend (default c)"
    )
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    parser.add_argument(
        "--out", type=Path, default=None, help="default results/bench_execution.json"
    )
    parser.add_argument("--resume", action="store_true", help="keep the tasks already in --out")
    parser.add_argument(
        "--generator", choices=("random", "varied"), default="random",
        help="random_scene (the benchmark so far) or varied_scene (the harder tasks)",
    )  # fmt: skip
    parser.add_argument(
        "--grasp-speed", type=float, default=None, metavar="M_PER_S",
        help="one-step: the palm's speed bound at the pick (default: jaxplan.config.GRASP_SPEED)",
    )  # fmt: skip
    parser.add_argument(
        "--simulate-all", action="store_true",
        help="simulate every candidate (the lowest-cost comparison on every task); default: as "
        "plan() does, quickest first until one is executable",
    )  # fmt: skip
    parser.add_argument(
        "--no-monotone-retry", action="store_true",
        help="the C2 spline only (ExecutionConfig.monotone_retry off: the plans before it), "
        "for a baseline in the same revision",
    )  # fmt: skip
    parser.add_argument(
        "--check", action="store_true",
        help="re-check every success with the independent checker (tests/independent_check.py)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    for name in ("tasks", "seeds", "task_batch", "candidates"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1")
    if args.grasp_speed is not None and not args.grasp_speed > 0:
        parser.error("--grasp-speed must be positive [m/s]")
    if args.first_task < 0:
        parser.error("--first-task must be >= 0")
    if args.task_ids is not None:
        if min(args.task_ids) < 0:
            parser.error("--task-ids must be >= 0")
        args.task_ids = list(dict.fromkeys(args.task_ids))  # in order, each once
        args.tasks, args.first_task = len(args.task_ids), args.task_ids[0]
    if args.out is None:
        args.out = Path("results") / "bench_execution.json"
    return args


def unbounded_grasp_time(result, robot) -> float | None:
    """One-step: the returned plan's execution time had its timing no palm-speed bound at the
    pick (what an instantaneous grasp on the move would allow): the bound on what a faster
    grasp can save. The unbounded motion time replaces the executed one (unrounded, so good to
    a control tick)."""
    ex = result.best_execution
    if result.mode != "one-step" or ex is None:
        return None
    waypoints = result.waypoints[result.best][None]
    unbounded = motion_times(
        robot, waypoints, pick_waypoint=result.pick_waypoint, grasp_speed=float("inf")
    )[0]
    return result.execution_time_s - float(ex.motion_time[0]) + float(unbounded)


def independent_problems(result, scene) -> list[str] | None:
    """The independent checker's problems with the returned plan's executed trajectory (None
    when the plan is no success)."""
    ex = result.best_execution
    if ex is None:
        return None
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from independent_check import check_plan

    end = int(ex.release_tick[0]) + 1
    q = np.asarray(ex.q_ref[0])[:end]
    t = np.arange(end) / ex.rate
    place_pos, _ = scene.site_pose(scene.place_target)
    return check_plan(
        scene.model, scene.qpos_start, scene.pick_object, place_pos, t, q,
        t_grasp=float(ex.close_tick[0]) / ex.rate, t_release=float(ex.release_tick[0]) / ex.rate,
    )  # fmt: skip


def task_record(result, robot) -> dict:
    """What one plan's simulated candidates say, its task time (planning, the simulated
    selection, execution: ``Plan.task_time_s``) and how the returned plan moves
    (``execution.motion_profile``: time the base spends below 10 % of its peak speed, stops)."""
    verdicts = {s: result.verdicts[s] for s in result.simulated_seeds}
    ex = result.best_execution
    profile = None if ex is None else motion_profile(robot, ex).record()
    executable = {s: v for s, v in verdicts.items() if v.executable}
    low = result.lowest_cost
    low_v = verdicts.get(low) if low is not None else None
    return {
        "success": result.best is not None,
        "verified": sum(v.ok for v in result.verifications if v is not None),
        "simulated": len(verdicts),
        "executable": len(executable),
        "execution_time_s": result.execution_time_s,
        "lowest_cost_seed": low,
        "lowest_cost_executable": None if low_v is None else bool(low_v.executable),
        "lowest_cost_execution_time_s": None if low_v is None else low_v.execution_time_s,
        "best_seed": result.best,
        "fallback": result.fallback,
        "spline": result.spline,
        "execution_time_unbounded_grasp_s": unbounded_grasp_time(result, robot),
        "planning_time_s": result.planning_time_s,
        "place_planning_time_s": result.place_planning_time_s,
        "simulation_time_s": result.simulation_time_s,
        "task_time_s": result.task_time_s,
        "motion_profile": profile,
        "reasons": sorted({r.split(" ")[0] for v in verdicts.values() for r in v.reasons}),
    }


def _stats(values: list[float]) -> dict | None:
    if not values:
        return None
    return {
        "n": len(values),
        "mean": statistics.fmean(values),
        "median": statistics.median(values),
        "min": min(values),
        "max": max(values),
    }


def _rate_by(tasks: dict[str, dict], mode: str, field: str) -> dict:
    """Executable-plan rate (and false successes) per value of a task field."""
    out: dict = {}
    for t in tasks.values():
        if mode not in t or field not in t:
            continue
        entry = out.setdefault(str(t[field]), {"tasks": 0, "executable": 0, "false_successes": 0})
        entry["tasks"] += 1
        entry["executable"] += bool(t[mode]["success"]) and not t[mode].get("independent_problems")
        entry["false_successes"] += bool(t[mode]["success"] and t[mode].get("independent_problems"))
    return out


def summarise(tasks: dict[str, dict], modes: list[str]) -> dict:
    out: dict = {"tasks": len(tasks), "modes": {}}
    for mode in modes:
        rows = [t[mode] for t in tasks.values() if mode in t]
        ok = [r for r in rows if r["success"]]
        checked = [r for r in ok if r.get("independent_problems") is not None]
        false = [r for r in checked if r["independent_problems"]]
        low = [r for r in ok if r["lowest_cost_executable"] is not None]  # simulated
        gains = [
            r["lowest_cost_execution_time_s"] - r["execution_time_s"]
            for r in ok
            if r["lowest_cost_executable"]
        ]
        out["modes"][mode] = {
            "tasks": len(rows),
            "executable_plan_rate": len(ok) / len(rows) if rows else None,
            "execution_time_s": _stats([r["execution_time_s"] for r in ok]),
            "planning_time_s": _stats([r["planning_time_s"] for r in rows]),
            "simulation_time_s": _stats([r["simulation_time_s"] for r in rows]),
            "task_time_s": _stats([r["task_time_s"] for r in ok if r.get("task_time_s")]),
            "place_planning_time_s": _stats(
                [r["place_planning_time_s"] for r in rows if r.get("place_planning_time_s")]
            ),
            "slow_time_s": _stats(
                [r["motion_profile"]["slow_time_s"] for r in ok if r.get("motion_profile")]
            ),
            "stops": _stats([r["motion_profile"]["stops"] for r in ok if r.get("motion_profile")]),
            "lowest_cost_seed_simulated": len(low),
            "lowest_cost_seed_executable_rate": (
                sum(bool(r["lowest_cost_executable"]) for r in low) / len(low) if low else None
            ),
            "rescued_by_simulation": sum(r["lowest_cost_executable"] is False for r in ok),
            "fastest_over_lowest_cost_gain_s": _stats(gains),
            "independently_checked": len(checked),
            "false_successes": len(false),
            "executable_and_checked_rate": (
                (len(ok) - len(false)) / len(rows) if rows and len(checked) == len(ok) else None
            ),
            "by_pick_object": _rate_by(tasks, mode, "pick_object"),
            "by_rack": _rate_by(tasks, mode, "rack"),
        }
    if {"one-step", "two-step"} <= set(modes):
        both = [
            t for t in tasks.values()
            if t.get("one-step", {}).get("success") and t.get("two-step", {}).get("success")
        ]  # fmt: skip
        ratios = [
            t["one-step"]["execution_time_s"] / t["two-step"]["execution_time_s"] for t in both
        ]
        one = [t["one-step"]["execution_time_s"] for t in both]
        two = [t["two-step"]["execution_time_s"] for t in both]
        ratio_of_means = statistics.fmean(one) / statistics.fmean(two) if both else None
        unbounded = [t["one-step"].get("execution_time_unbounded_grasp_s") for t in both]
        bound = (
            statistics.fmean(unbounded) / statistics.fmean(two)
            if both and None not in unbounded
            else None
        )
        timed = [
            t for t in both if t["one-step"].get("task_time_s") and t["two-step"].get("task_time_s")
        ]
        task_ratios = [t["one-step"]["task_time_s"] / t["two-step"]["task_time_s"] for t in timed]
        task_one = [t["one-step"]["task_time_s"] for t in timed]
        task_two = [t["two-step"]["task_time_s"] for t in timed]
        out["one_step_over_two_step"] = {
            "tasks_both_executable": len(both),
            "per_task_ratio": _stats(ratios),
            "per_task_ratio_std": statistics.stdev(ratios) if len(ratios) > 1 else None,
            "task_time_ratio_of_means": (
                statistics.fmean(task_one) / statistics.fmean(task_two) if timed else None
            ),
            "per_task_task_time_ratio": _stats(task_ratios),
            "per_task_task_time_ratio_std": (
                statistics.stdev(task_ratios) if len(task_ratios) > 1 else None
            ),
            "task_time_goal": TASK_TIME_GOAL,
            "ratio_of_means": ratio_of_means,
            "one_step_faster_tasks": sum(r < 1.0 for r in ratios),
            "ratio_of_means_unbounded_grasp": bound,
            "goal": GOAL_RATIO,
            "goal_met": None if ratio_of_means is None else ratio_of_means <= GOAL_RATIO,
            "paper_ratio": PAPER_RATIO,
        }
    return out


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.device == "gpu" and jax.default_backend() != "gpu":
        sys.exit("--device gpu: JAX sees no GPU")
    config = PlanConfig().replace(
        simulate=True,
        simulate_candidates=args.candidates,
        backend=args.backend,
        simulate_all=args.simulate_all,
        monotone_retry=not args.no_monotone_retry,
    )
    if args.grasp_speed is not None:
        config = config.replace(grasp_speed=args.grasp_speed)
    tasks: dict[str, dict] = {}
    if args.resume and args.out.is_file():
        tasks = json.loads(args.out.read_text()).get("tasks", {})
    wanted = args.task_ids or [args.first_task + i for i in range(args.tasks)]
    todo = [s for s in wanted if str(s) not in tasks]
    start = time.perf_counter()

    def save() -> None:
        kept = {str(s): tasks[str(s)] for s in wanted if str(s) in tasks}
        record = {
            "meta": run_metadata(),
            "settings": {
                "tasks": args.tasks,
                "first_task": args.first_task,
                "task_ids": args.task_ids,
                "seeds": args.seeds,
                "task_batch": args.task_batch,
                "candidates": args.candidates,
                "simulate_all": args.simulate_all,
                "modes": args.modes,
                "backend": args.backend,
                "device": jax.default_backend(),
                "generator": args.generator,
                "independent_check": args.check,
                "grasp_speed": config.execution.grasp_speed,
                "monotone_retry": config.execution.monotone_retry,
            },
            "notes": [
                "Per task and mode: the fastest executable candidate's simulated execution time "
                "(execution_time_s) and the lowest-cost verified seed's; None where no candidate "
                "was executable (success false).",
                "one_step_over_two_step compares the modes on the tasks where both succeeded.",
                "execution_time_unbounded_grasp_s (one-step): the returned plan's execution time "
                "with its timing's palm-speed bound at the pick removed (the same path; not "
                "simulated): what no faster grasp on the move can beat; "
                "ratio_of_means_unbounded_grasp compares it with two-step.",
                "two-step is the classical pipeline: the cheapest verified pick plan, then the "
                "place planned from where it ends; where that place fails, the same from the "
                "cheapest verified pick plan of another grasp, at most 3 grasps "
                "(jaxplan.pipeline).",
                "planning_time_s is the batch's wall time to verified plans (the tasks of one "
                "compiled call share it; --task-batch 1 gives each task its own); "
                "simulation_time_s is per task.",
                "task_time_s = planning_time_s + simulation_time_s + execution_time_s, each "
                "measured in this run (Plan.task_time_s); two-step's place_planning_time_s is the "
                "part of its planning after the pick plan was chosen (the second planning call, "
                "made standing at the pick).",
                "motion_profile: the returned plan's commanded motion (execution.motion_profile): "
                "slow_time_s, the time its base moves below 10 % of its peak speed; stops, rests "
                "of the whole robot of at least 0.1 s between start and place; the curves at "
                "10 Hz.",
            ],
            "summary": summarise(kept, args.modes),
            "tasks": kept,
            "wall_time_s": time.perf_counter() - start,
        }
        write_json_atomic(args.out, record)

    for lo in range(0, len(todo), args.task_batch):
        chunk = todo[lo : lo + args.task_batch]
        if args.generator == "varied":
            drawn = [varied_task(s) for s in chunk]
            scenes = [d.scene for d in drawn]
            for s, d in zip(chunk, drawn, strict=True):
                tasks.setdefault(str(s), {}).update(pick_object=d.scene.pick_object, rack=d.rack)
        else:
            scenes = [random_scene(s) for s in chunk]
        for mode in args.modes:
            # plan_many solves tasks of different problem structures in separate calls
            found = plan_many(scenes, mode=mode, num_seeds=args.seeds, key=chunk[0], config=config)
            for i, result in enumerate(found):
                record = task_record(result, scenes[0].robot)
                if args.check:
                    record["independent_problems"] = independent_problems(result, scenes[i])
                tasks.setdefault(str(chunk[i]), {})[mode] = record
        save()
        done = len(todo[: lo + len(chunk)])
        print(f"{done}/{len(todo)} tasks ({time.perf_counter() - start:.0f} s)", file=sys.stderr)
    save()
    summary = summarise({str(s): tasks[str(s)] for s in wanted if str(s) in tasks}, args.modes)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
