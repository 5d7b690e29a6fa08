"""The grasp-speed study: how fast may the palm pass the pick while the gripper closes on the move?

One-step plans grasp on the move: the timing bounds the palm's speed at the pick waypoint
(``ExecutionConfig.grasp_speed``) and the gripper closes as the commanded palm passes the grasp
pose, while the robot carries on. Faster is quicker to execute; too fast and the palm pushes,
drags or lifts the object before the pads grip it. ``run_grasp_speed_study`` measures it in
simulation: each task (``random_scene`` or the harder ``varied_task``) is planned once (one-step,
its verified candidates: the quickest ``candidates`` by their timed motion at the slowest speed,
and the cheapest verified one), then every candidate is timed, executed in MuJoCo and judged
at every speed (``pipeline.execute_seeds`` with every executed trajectory also checked on the
real geometry, as ``plan()`` would accept it). Per speed it reports:

- the share of candidates that are executable (the grasp holds and nothing else fails) and the
  share whose grasp holds (palm at the grasp pose when the pads close, the object carried
  upright and set down at rest within the place tolerance: not dropped, not pushed);
- the same shares per direction of the palm's motion while the pads close (along the approach,
  lifting, sideways: ``execution.palm_motion_at_grasp``);
- per task, the fastest executable candidate's execution time, and the mean over the tasks that
  have an executable candidate at every speed (a paired comparison).

The recommended speed (``recommended_speed``) is the fastest one whose executable share is
within one percentage point of the slowest speed's: the rule the default
(``config.GRASP_SPEED``) was chosen by. Results: ``results/<name>/`` with one trial file per task
(resumable), ``summary.json``, ``summary.csv``, ``trials.csv`` and ``grasp_speed.png``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from .config import PlanConfig
from .errors import ConfigurationError, choose
from .experiments import (
    MAX_SEEDS,
    Progress,
    Trial,
    config_record,
    figure_footer,
    load_summary,
    pyplot,
    results_dir,
    run_and_summarise,
    save_figure,
    task_seeds,
    trial_key,
    write_csv_atomic,
)
from .results import jsonable, run_metadata, write_json_atomic

GENERATORS = ("random", "varied")
"""Task generators: ``scenarios.random_scene`` (object and shelf moved) or
``scenarios.varied_task`` (robot, table, shelf, object and rack varied)."""
WITHIN = 0.01
"""``recommended_speed``: the largest drop of the executable share from the slowest speed's
that a faster speed may have (one percentage point)."""

SUMMARY_COLUMNS = (
    "grasp_speed",
    "candidates",
    "executable",
    "executable_share",
    "grasp_held_share",
    "tasks",
    "tasks_executable",
    "execution_time_s_mean",
    "paired_tasks",
    "paired_execution_time_s_mean",
    "along_the_approach_share",
    "lifting_share",
    "sideways_share",
)
"""Columns of ``summary.csv`` (one row per speed)."""
TRIAL_COLUMNS = (
    "task_seed",
    "grasp_speed",
    "seed",
    "executable",
    "grasp_held",
    "execution_time_s",
    "speed_at_close",
    "displacement",
    "direction",
    "reasons",
)
"""Columns of ``trials.csv`` (one row per task, speed and candidate)."""


def speed_values(values: Sequence[Any] | Any) -> list[float]:
    """The study's speeds [m/s] as positive floats, ascending, duplicates dropped (strings from
    a command line accepted; ``inf`` is no bound at the pick)."""
    if isinstance(values, str | bytes) or not isinstance(values, Sequence):
        values = [values]
    out: list[float] = []
    for v in values:
        try:
            speed = float(v)
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"grasp speeds are palm speeds in m/s (e.g. 0.005 0.01 0.02 0.05); got {v!r}"
            ) from None
        if not speed > 0 or math.isnan(speed):
            raise ConfigurationError(f"grasp speeds must be positive [m/s]; got {v!r}")
        if speed not in out:
            out.append(speed)
    if not out:
        raise ConfigurationError("the grasp-speed study needs at least one speed (e.g. 0.005 0.02)")
    return sorted(out)


def grasp_held(verdict, tolerances) -> bool:
    """Whether a simulated candidate's grasp held: the palm at the grasp pose when the pads
    closed, the object carried upright, and at the end at rest, upright, within the place
    tolerance (other failures, e.g. a link touching the furniture, do not count here)."""
    palm_p, palm_r = verdict.palm_error_at_close
    return bool(
        palm_p <= tolerances.palm_position
        and palm_r <= tolerances.palm_rotation
        and verdict.carry_tilt_deg <= tolerances.carry_tilt_deg
        and verdict.place_error <= tolerances.place_position
        and verdict.tilt_deg <= tolerances.tilt_deg
        and verdict.object_speed <= tolerances.rest_speed
    )


def _task_scene(generator: str, seed: int):
    from .scenarios import random_scene, varied_task

    return random_scene(seed) if generator == "random" else varied_task(seed).scene


def study_task(
    scene, speeds: Sequence[float], num_seeds: int, key: int, candidates: int, config: PlanConfig
) -> dict[str, Any]:
    """One task of the study (see the module's docstring): its plan's candidates executed at
    every speed. Returns the trial's record: planning time, the candidate seeds, and per speed
    each candidate's verdict, execution time and palm motion while the pads close."""
    from .execution import palm_motion_at_grasp
    from .pipeline import execute_seeds, plan, simulated_tolerances
    from .planner import fixed_shapes
    from .task import resolve_task

    config = config.replace(grasp_speed=min(speeds), simulate=True, simulate_candidates=candidates)
    start = time.perf_counter()
    result = plan(scene, mode="one-step", num_seeds=num_seeds, key=key, config=config)
    seeds = list(result.candidate_seeds)  # every one is executed below, at every speed
    record: dict[str, Any] = {
        "success": bool(seeds),
        "planning_time_s": result.planning_time_s,
        "candidate_seeds": seeds,
        "speeds": {},
    }
    if not seeds:
        record["wall_time_s"] = time.perf_counter() - start
        return record
    task = fixed_shapes(resolve_task(scene), config)
    tolerances = simulated_tolerances(config)
    for speed in speeds:
        verdicts, ex = execute_seeds(
            scene, task, result.waypoints, seeds, result.grasp, "one-step",
            result.pick_waypoint, result.place_waypoint, config.replace(grasp_speed=speed),
            check_all=True,
        )  # fmt: skip
        motion = palm_motion_at_grasp(scene.robot, ex)
        record["speeds"][repr(speed)] = [
            {
                "seed": s,
                "executable": bool(v.executable),
                "grasp_held": grasp_held(v, tolerances),
                "execution_time_s": float(v.execution_time_s),
                "reasons": list(v.reasons),
                **m,
            }
            for s, v, m in zip(seeds, verdicts, motion, strict=True)
        ]
    record["wall_time_s"] = time.perf_counter() - start
    return record


def _share(rows: list[dict], field: str) -> float | None:
    return sum(bool(r[field]) for r in rows) / len(rows) if rows else None


def summary_rows(speeds: Sequence[float], results: Sequence[dict]) -> list[dict[str, Any]]:
    """One row per speed from the tasks' records (``study_task``): candidate shares overall
    and per direction of the palm's motion, task success and execution times (the paired mean
    over the tasks executable at every speed)."""
    from .execution import GRASP_DIRECTIONS

    def best_time(result, speed):
        times = [
            c["execution_time_s"] for c in result["speeds"].get(repr(speed), []) if c["executable"]
        ]
        return min(times) if times else None

    paired = [r for r in results if all(best_time(r, v) is not None for v in speeds)]
    rows = []
    for speed in speeds:
        cands = [c for r in results for c in r["speeds"].get(repr(speed), [])]
        times = [t for r in results if (t := best_time(r, speed)) is not None]
        row: dict[str, Any] = {
            "grasp_speed": speed if math.isfinite(speed) else "inf",
            "candidates": len(cands),
            "executable": sum(c["executable"] for c in cands),
            "executable_share": _share(cands, "executable"),
            "grasp_held_share": _share(cands, "grasp_held"),
            "tasks": len(results),
            "tasks_executable": len(times),
            "execution_time_s_mean": float(np.mean(times)) if times else None,
            "paired_tasks": len(paired),
            "paired_execution_time_s_mean": (
                float(np.mean([best_time(r, speed) for r in paired])) if paired else None
            ),
            "by_direction": {},
        }
        for name in GRASP_DIRECTIONS:
            group = [c for c in cands if c["direction"] == name]
            row["by_direction"][name] = {
                "candidates": len(group),
                "executable_share": _share(group, "executable"),
                "grasp_held_share": _share(group, "grasp_held"),
            }
            row[f"{name.replace(' ', '_')}_share"] = row["by_direction"][name]["executable_share"]
        rows.append(row)
    return rows


def recommended_speed(rows: Sequence[dict[str, Any]], within: float = WITHIN) -> Any:
    """The fastest speed up to which every speed's executable share is at least the slowest
    speed's less ``within`` (rows ascending by speed), or, where slower speeds gave that one's
    very outcome (the same executable share and paired execution time: the bound no longer
    binds, the other limits keep the palm slower), the slowest of them; None without
    candidates."""
    rows = [r for r in rows if r.get("candidates")]
    if not rows:
        return None
    floor = rows[0]["executable_share"] - within - 1e-12
    best = 0
    for k, r in enumerate(rows[1:], start=1):
        if r["executable_share"] < floor:
            break
        best = k

    def outcome(r):
        return (r["executable_share"], r.get("paired_execution_time_s_mean"))

    same = [r for r in rows[: best + 1] if outcome(r) == outcome(rows[best])]
    return same[0]["grasp_speed"]


def run_grasp_speed_study(
    name_or_dir: str | os.PathLike,
    speeds: Sequence[Any],
    tasks: int | Sequence[int] = 8,
    *,
    generator: str = "random",
    num_seeds: int = 16,
    candidates: int = 8,
    key: int = 0,
    base_config: PlanConfig | None = None,
    progress: Progress | None = None,
    plot: bool = True,
) -> dict[str, Any]:
    """Run the study (see the module's docstring) over ``tasks`` (a count: task seeds 0..N-1,
    or a list of task seeds) of ``generator``; one trial per task, stored as it finishes, so a
    rerun with the same settings resumes. Returns the summary (also ``summary.json``): per speed
    the shares and times of ``summary_rows``, and ``recommended`` (``recommended_speed``)."""
    directory = results_dir(name_or_dir)
    speeds = speed_values(speeds)
    seeds = task_seeds(tasks)
    choose("generator", generator, GENERATORS)
    if not isinstance(num_seeds, int) or not 1 <= num_seeds <= MAX_SEEDS:
        raise ConfigurationError(f"num_seeds must be in 1..{MAX_SEEDS}; got {num_seeds!r}")
    if not isinstance(candidates, int) or candidates < 1:
        raise ConfigurationError(f"candidates must be a positive integer; got {candidates!r}")
    base_config = PlanConfig() if base_config is None else base_config
    meta = run_metadata()
    trials = []
    for seed in seeds:
        settings = {
            "experiment": "grasp-speed",
            "generator": generator,
            "task_seed": seed,
            "speeds": speeds,
            "num_seeds": num_seeds,
            "candidates": candidates,
            "key": key,
            "config": config_record(base_config),
        }

        def run(seed=seed):
            scene = _task_scene(generator, seed)
            return study_task(scene, speeds, num_seeds, key, candidates, base_config)

        label = f"grasp-speed {generator} task {seed}"
        trials.append(Trial(trial_key(settings, label), label, settings, run))
    spec = {
        "experiment": "grasp-speed",
        "speeds": speeds,
        "generator": generator,
        "tasks": seeds,
        "num_seeds": num_seeds,
        "candidates": candidates,
        "key": key,
        "base_config": config_record(base_config),
        "rule": (
            f"recommended: the fastest speed whose executable share is within {WITHIN:.0%} "
            "(absolute) of the slowest speed's"
        ),
    }

    def write(records):
        results = [records[t.key]["result"] for t in trials if t.key in records]
        rows = summary_rows(speeds, results)
        summary = {
            **spec,
            "complete": len(records) == len(trials),
            "trials_done": len(records),
            "trials_total": len(trials),
            "rows": rows,
            "recommended": recommended_speed(rows),
            "trial_devices": sorted(
                {
                    str(records[t.key].get("meta", {}).get("device"))
                    for t in trials
                    if t.key in records
                }
            ),
            "files": {
                "summary_json": "summary.json",
                "summary_csv": "summary.csv",
                "trials_csv": "trials.csv",
                "figure": "grasp_speed.png",
                "trials": "trials/<key>.json",
            },
            "meta": dict(meta),
        }
        write_json_atomic(directory / "summary.json", jsonable(summary))
        csv_meta = {**meta, "experiment": "grasp-speed study", "generator": generator}
        write_csv_atomic(directory / "summary.csv", jsonable(rows), SUMMARY_COLUMNS, csv_meta)
        lines = [
            {"task_seed": t.settings["task_seed"], "grasp_speed": v, **c,
             "reasons": "; ".join(c["reasons"])}
            for t in trials if t.key in records
            for v, cands in records[t.key]["result"]["speeds"].items()
            for c in cands
        ]  # fmt: skip
        write_csv_atomic(directory / "trials.csv", jsonable(lines), TRIAL_COLUMNS, csv_meta)
        return summary

    return run_and_summarise(
        directory, trials, meta, progress, False, write,
        (plot_grasp_speed, "grasp_speed.png") if plot else None,
    )  # fmt: skip


def plot_grasp_speed(summary: Any, png: str | os.PathLike):
    """The study's figure from its summary (``summary.json`` or its dict): the executable and
    grasp-held shares against the speed, overall and per direction of the palm's motion, and
    the paired mean execution time; the recommended speed marked."""
    from .execution import GRASP_DIRECTIONS

    data = load_summary(summary)
    if data.get("experiment") != "grasp-speed":
        raise ConfigurationError("plot_grasp_speed needs a grasp-speed study summary")
    plt = pyplot()
    rows = [r for r in data["rows"] if r.get("candidates")]
    finite = [r for r in rows if isinstance(r["grasp_speed"], int | float)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.0))
    x = np.array([r["grasp_speed"] for r in finite], dtype=float)

    def values(get):
        return np.array([np.nan if get(r) is None else get(r) for r in finite], dtype=float)

    axes[0].plot(x, values(lambda r: r["executable_share"]), "o-", color="k", label="executable")
    axes[0].plot(x, values(lambda r: r["grasp_held_share"]), "s--", color="0.5", label="grasp held")
    for name, marker in zip(GRASP_DIRECTIONS, "^vD", strict=True):
        share = values(lambda r, n=name: r["by_direction"][n]["executable_share"])
        count = sum(r["by_direction"][name]["candidates"] for r in finite)
        if count:
            axes[0].plot(x, share, marker=marker, linestyle=":", label=f"{name} ({count})")
    shares = [v for line in axes[0].get_lines() for v in line.get_ydata() if np.isfinite(v)]
    axes[0].set_ylim(max(0.0, min(shares, default=0.0) - 0.05), 1.01)
    axes[0].set_ylabel("share of candidates")
    axes[0].legend(fontsize=7)
    axes[1].plot(x, values(lambda r: r["paired_execution_time_s_mean"]), "o-")
    axes[1].set_ylabel(
        f"mean execution time [s]\n(the {finite[0]['paired_tasks'] if finite else 0} tasks "
        "executable at every speed)"
    )
    best = data.get("recommended")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("palm speed bound at the pick [m/s]")
        ax.grid(True, alpha=0.3)
        if isinstance(best, int | float):
            ax.axvline(best, color="tab:green", alpha=0.5, label=None)
    devices = ", ".join(data.get("trial_devices", [])) or "?"
    fig.suptitle(
        f"grasp on the move: {len(data.get('tasks', []))} {data.get('generator')} tasks, "
        f"{sum(r['candidates'] for r in rows[:1])} candidates per speed; recommended "
        f"{best} m/s (trials on {devices})",
        fontsize=10,
    )
    figure_footer(fig, data.get("meta", {}))
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return save_figure(fig, png, data.get("meta", {}), "summary.json")
