"""Experiments and seed sweeps: many planning trials, stored one by one so that a run resumes.

Everything goes under a results folder ``results/<name>/`` (``results_dir``):

- ``trials/<key>.json``: one file per finished trial, written atomically (a temporary file and a
  rename), with the trial's settings, its measurements and the run metadata (jaxplan revision,
  jax and mujoco versions, device, command). The key is a stable hash of everything the trial
  depends on (the experiment, the planner settings, the task seed, the trial index), so a run
  that is started again with the same settings skips every trial that is stored and runs only
  the missing ones; a trial that was running when the run was interrupted is simply run again.
- ``summary.json`` and ``summary.csv``: the aggregates, rewritten atomically after every trial
  (``complete`` tells whether every trial is in); the CSV starts with ``# key: value`` comment
  lines holding the run metadata. ``trials.csv``: one row per trial.
- A PNG figure made from ``summary.json`` (``plot_sweep``, ``figure_from_summary``), with the run
  metadata in its text chunks.

``run_sweep`` measures success rate, planning time and execution time against one planner
setting (the number of seeds, the solver's inner method, the number of waypoints, the collision
check density) over randomised tasks (``jaxplan.scenarios.random_scene``). ``run_paper_experiment``
repeats the paper's protocol: the scene is modelled once by perception, then one-step and
two-step planning are each run ``trials`` times with different seeds, reported as mean and
standard deviation beside the paper's numbers (``PAPER``).

Timing: the first call of a planner configuration compiles it (tens of seconds on a CPU). With
``warmup=True`` (the default) each configuration is first planned once, untimed and not stored,
on the first task whose trial is still to run, so that the stored planning times are warm ones.

The planner is injectable (``planner=``, default ``jaxplan.plan``): anything called as
``planner(scene, mode=..., num_seeds=..., key=..., config=...)`` that returns a ``Plan``-like
object (``success``, ``planning_time_s``, ``status``, ``best``, ``path_length()``,
``best_waypoints``; ``execution_time_s`` is read when present and not None, the simulated
execution time of the best seed once rollouts are part of the plan).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import inspect
import io
import json
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .choices import AXES, MODES, SOLVERS
from .config import PlanConfig
from .errors import ConfigurationError, choose
from .results import atomic_output, jsonable, run_metadata, write_json_atomic
from .solver import Status

MAX_SEEDS = 4096
"""Largest value of the ``seeds`` axis."""
RESULTS_ROOT = Path("results")
"""Where a results folder given by name goes."""

PAPER: dict[str, Any] = {
    "one-step": {"execution_time_s": 20.15, "planning_time_s": 1.0},
    "two-step": {"execution_time_s": 26.96, "planning_time_s": 1.0},
    "trials": 15,
    "source": (
        "Kelestemur, Long and Padir, 'One-step Trajectory Planning for Autonomous Pick and Place "
        "Tasks', Section IV: mean execution time over 15 runs 20.15 s (one-step) and 26.96 s "
        "(two-step), planning time 'around 1 second for both cases'; the standard deviations "
        "are only drawn in its Figure 2, not given as numbers"
    ),
}
"""The paper's reported numbers."""

PAPER_VARIATION = (
    "The scene is modelled once (one perception, sensor noise from perception_seed); the trials "
    "differ in the planner's random seed (trial i uses key first_key + i: IK restarts, which "
    "grasp each seed uses, seed noise), the same keys for both modes. Execution times, once "
    "present, come from the simulated execution of each trial's best plan."
)

Progress = Callable[[int, int, str], None]
"""``progress(done, total, message)``: called once per trial, stored ones (resumed) included."""
Planner = Callable[..., Any]


# --------------------------------------------------------------------------- atomic files


def results_dir(name_or_dir: str | os.PathLike, root: str | os.PathLike = RESULTS_ROOT) -> Path:
    """The results folder: ``root/<name>`` for a bare name (no path separator), else the path
    itself (``results/x``, ``/data/runs/x``, a ``Path``)."""
    if isinstance(name_or_dir, os.PathLike):
        return Path(name_or_dir)
    if not isinstance(name_or_dir, str) or not name_or_dir.strip():
        raise ConfigurationError(
            f"a results name or folder is needed (e.g. 'paper' for results/paper); got {name_or_dir!r}"
        )
    if (
        os.sep in name_or_dir
        or (os.altsep and os.altsep in name_or_dir)
        or name_or_dir in (".", "..")
    ):
        return Path(name_or_dir)
    return Path(root) / name_or_dir


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_output(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    return Path(path)


def write_csv_atomic(
    path: str | os.PathLike,
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
    meta: Mapping[str, Any],
) -> Path:
    """Write ``rows`` as CSV (``columns`` in order; None is an empty cell) atomically, after one
    ``# key: value`` comment line per entry of ``meta`` (revision, versions, device, command)."""
    out = io.StringIO()
    for k, v in meta.items():
        out.write(f"# {k}: {' '.join(str(v).split())}\n")
    writer = csv.DictWriter(
        out, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n"
    )
    writer.writeheader()
    for row in rows:
        writer.writerow({c: "" if row.get(c) is None else row.get(c) for c in columns})
    return write_text_atomic(path, out.getvalue())


def read_csv(path: str | os.PathLike) -> tuple[dict[str, str], list[dict[str, str]]]:
    """The metadata comment lines and the rows of a CSV written by ``write_csv_atomic``."""
    meta, body = {}, []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if line.startswith("# ") and not body:
            key, _, value = line[2:].partition(": ")
            meta[key] = value
        else:
            body.append(line)
    return meta, list(csv.DictReader(body))


def png_metadata(meta: Mapping[str, Any], **extra: Any) -> dict[str, str]:
    """PNG text chunks (matplotlib ``savefig(metadata=...)``) holding the run metadata."""
    out = {"Software": f"jaxplan {meta.get('jaxplan_revision', 'unknown')}"}
    out.update({str(k): str(v) for k, v in {**meta, **extra}.items()})
    return out


def config_record(config: PlanConfig) -> dict[str, Any]:
    """``PlanConfig`` as its flat record (``PlanConfig.to_record``) in plain JSON values: the
    same record, and so the same trial keys, as runs made before the config was layered."""
    return jsonable(config.to_record())


# --------------------------------------------------------------------------- the trial store


def trial_key(settings: Mapping[str, Any], label: str = "") -> str:
    """A stable key for a trial: ``label`` (made file-name safe) and the first 16 hex digits of
    the SHA-256 of the settings as canonical JSON (sorted keys)."""
    canonical = json.dumps(jsonable(settings), sort_keys=True, separators=(",", ":"))
    digest = hashlib.sha256(canonical.encode()).hexdigest()[:16]
    safe = re.sub(r"[^A-Za-z0-9_.=+-]+", "_", label).strip("_.")
    return f"{safe}-{digest}" if safe else digest


class TrialStore:
    """Finished trials of a results folder: one JSON file per trial, ``DIR/trials/<key>.json``."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self.trials_dir = self.directory / "trials"

    def path(self, key: str) -> Path:
        return self.trials_dir / f"{key}.json"

    def get(self, key: str) -> dict | None:
        """The stored record of a trial, or None (also for an unreadable file: it is redone)."""
        try:
            record = json.loads(self.path(key).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return record if isinstance(record, dict) and record.get("key") == key else None

    def __contains__(self, key: str) -> bool:
        return self.get(key) is not None

    def put(self, key: str, record: Mapping[str, Any]) -> Path:
        """Store a trial atomically (``record`` gets its ``key``)."""
        return write_json_atomic(self.path(key), jsonable({**record, "key": key}))

    def keys(self) -> list[str]:
        """Keys of every stored trial (of any settings), sorted."""
        if not self.trials_dir.is_dir():
            return []
        return sorted(p.stem for p in self.trials_dir.glob("*.json"))


@dataclasses.dataclass(frozen=True)
class Trial:
    """One trial of an experiment: its stable key (``trial_key``), label, settings and what
    runs it."""

    key: str
    label: str
    settings: dict
    run: Callable[[], dict]
    """Runs the trial, returns its measurements."""
    group: Any = None
    """Trials of one group share a compiled configuration (one warm-up per group)."""
    warmup: Callable[[], Any] | None = None


def stderr_progress(done: int, total: int, message: str) -> None:
    """The default progress report: one line per trial on stderr."""
    print(f"[{done}/{total}] {message}", file=sys.stderr, flush=True)


def _run_trials(
    store: TrialStore,
    trials: Sequence[Trial],
    meta: Mapping[str, Any],
    progress: Progress | None,
    warmup: bool,
    after_trial: Callable[[dict[str, dict]], None],
) -> dict[str, dict]:
    """Run every trial that is not stored yet; return key -> record for all of them. The records
    (and whatever ``after_trial`` writes) are on disk after each trial, so an interruption loses
    at most the trial that was running."""
    progress = stderr_progress if progress is None else progress
    records: dict[str, dict] = {}
    warmed: set = set()
    total = len(trials)
    for i, trial in enumerate(trials):
        record = store.get(trial.key)
        if record is not None:
            records[trial.key] = record
            progress(i + 1, total, f"{trial.label}: stored ({_outcome(record['result'])})")
            continue
        if warmup and trial.warmup is not None and trial.group not in warmed:
            start = time.perf_counter()
            trial.warmup()
            progress(i, total, f"{trial.label}: warm-up {time.perf_counter() - start:.1f} s")
        warmed.add(trial.group)
        result = trial.run()
        record = {
            "key": trial.key,
            "label": trial.label,
            "settings": trial.settings,
            "result": result,
            "warm": bool(warmup and trial.warmup is not None),
            "meta": dict(meta),
        }
        store.put(trial.key, record)
        records[trial.key] = record
        after_trial(records)
        progress(i + 1, total, f"{trial.label}: {_outcome(result)}")
    return records


def _outcome(result: Mapping[str, Any]) -> str:
    text = "success" if result.get("success") else "no plan"
    text += f", planning {result.get('planning_time_s', float('nan')):.2f} s"
    if result.get("execution_time_s") is not None:
        text += f", execution {result['execution_time_s']:.2f} s"
    return text


def plan_measurements(
    plan: Any, wall_time_s: float | None = None, robot: Any = None
) -> dict[str, Any]:
    """What a trial records of a plan: success, planning time [s], path length of the best seed
    (joint space, sum of step norms), execution time [s] if the plan has one, converged and
    total seeds, the best seed and its waypoints; with a simulated execution also the task time
    (``Plan.task_time_s``), two-step's place planning time and the returned plan's motion
    profile (``execution.motion_profile``, given the plan's ``robot``)."""
    success = bool(plan.success)
    status = np.asarray(plan.status)
    execution = getattr(plan, "execution_time_s", None)
    waypoints = getattr(plan, "best_waypoints", None) if success else None
    task_time = getattr(plan, "task_time_s", None)
    executed = getattr(plan, "best_execution", None)
    profile = None
    if executed is not None and robot is not None:
        from .execution import motion_profile

        profile = motion_profile(robot, executed).record()
    return {
        "task_time_s": None if task_time is None else float(task_time),
        "simulation_time_s": getattr(plan, "simulation_time_s", None),
        "place_planning_time_s": getattr(plan, "place_planning_time_s", None),
        "motion_profile": profile,
        "success": success,
        "planning_time_s": float(plan.planning_time_s),
        "path_length": float(plan.path_length()) if success else None,
        "execution_time_s": None if execution is None else float(execution),
        "num_seeds": int(status.size),
        "converged_seeds": int(np.sum(status == int(Status.CONVERGED))),
        "best_seed": None if plan.best is None else int(plan.best),
        "fallback": bool(getattr(plan, "fallback", False)),
        "spline": getattr(plan, "spline", None),
        "wall_time_s": None if wall_time_s is None else float(wall_time_s),
        "waypoints": None if waypoints is None else np.asarray(waypoints).tolist(),
    }


def _call_planner(planner: Planner, scene, **kwargs) -> dict[str, Any]:
    start = time.perf_counter()
    plan = planner(scene, **kwargs)
    return plan_measurements(plan, time.perf_counter() - start, getattr(scene, "robot", None))


def _scene_name(scene) -> str:
    """The scene's file name (part of the trial keys: the same in every checkout)."""
    if scene is None:
        from .assets import default_scene_xml

        return Path(default_scene_xml()).name
    return Path(scene.path).name


def _default_planner() -> Planner:
    from .pipeline import plan

    return plan


# --------------------------------------------------------------------------- statistics


def _finite(values) -> np.ndarray:
    a = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return a[np.isfinite(a)]


def _median(values) -> float | None:
    a = _finite(values)
    return float(np.median(a)) if a.size else None


def _mean(values) -> float | None:
    a = _finite(values)
    return float(np.mean(a)) if a.size else None


def _p95(values) -> float | None:
    a = _finite(values)
    return float(np.percentile(a, 95)) if a.size else None


def mean_std(values) -> dict[str, float | int | None]:
    """Mean, sample standard deviation (ddof 1; 0 for one value) and count of the finite values."""
    a = _finite(values)
    if not a.size:
        return {"mean": None, "std": None, "n": 0}
    return {
        "mean": float(a.mean()),
        "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
        "n": int(a.size),
    }


# --------------------------------------------------------------------------- sweeps


def _as_int(name: str, value: Any, lowest: int, highest: int | None = None) -> int:
    """``value`` as an integer (also from a string) in ``lowest..highest``, else a
    ``ConfigurationError`` naming the valid range."""
    try:
        number = int(value)
        if isinstance(value, bool) or (isinstance(value, float | str) and float(value) != number):
            raise ValueError
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name}: expected an integer, got {value!r}") from None
    if number < lowest or (highest is not None and number > highest):
        bound = f"in {lowest}..{highest}" if highest is not None else f">= {lowest}"
        raise ConfigurationError(f"{name} must be {bound}; got {number}")
    return number


def sweep_values(axis: str, values: Sequence[Any] | Any) -> list[Any]:
    """Check and normalise a sweep's values (strings from a command line are accepted):
    ``seeds`` 1..4096, ``solver`` one of ``SOLVERS``, ``waypoints`` >= 2, ``interp`` >= 0;
    duplicates are dropped (first kept)."""
    choose("sweep axis", axis, AXES)
    if isinstance(values, str | bytes) or not isinstance(values, Sequence):
        values = [values]
    if len(values) == 0:
        examples = {
            "seeds": "1 4 16 64",
            "solver": " ".join(SOLVERS),
            "waypoints": "6 10 14",
            "interp": "0 2 5 10",
        }
        raise ConfigurationError(
            f"the {axis} sweep needs at least one value (e.g. {examples[axis]}); got none"
        )
    out: list[Any] = []
    for v in values:
        if axis == "seeds":
            v = _as_int("seeds values", v, 1, MAX_SEEDS)
        elif axis == "solver":
            v = choose("solver", str(v), SOLVERS)
        elif axis == "waypoints":
            v = _as_int("waypoints values", v, 2)
        else:
            v = _as_int("interp values", v, 0)
        if v not in out:
            out.append(v)
    return out


def task_seeds(tasks: int | Sequence[int]) -> list[int]:
    """Task seeds: ``0..tasks-1`` for a count, else the given seeds (non-negative integers)."""
    if isinstance(tasks, int | np.integer) and not isinstance(tasks, bool):
        if tasks < 1:
            raise ConfigurationError(f"tasks must be at least 1 (randomised tasks); got {tasks}")
        return list(range(int(tasks)))
    if isinstance(tasks, str | bytes) or not isinstance(tasks, Sequence) or len(tasks) == 0:
        raise ConfigurationError(
            f"tasks must be a positive count or a non-empty list of task seeds; got {tasks!r}"
        )
    seeds = [_as_int("task seeds", s, 0) for s in tasks]
    if len(set(seeds)) != len(seeds):
        raise ConfigurationError(f"task seeds must be distinct; got {seeds}")
    return seeds


def sweep_setting(
    axis: str, value: Any, base_config: PlanConfig, num_seeds: int, mode: str = "one-step"
) -> tuple[PlanConfig, int]:
    """The planner configuration and seed count of one sweep value. ``waypoints`` sets T with
    the pick at T // 2 (one-step), or T // 2 waypoints per plan (two-step, the paper's 5 + 5
    for T = 10)."""
    if axis == "seeds":
        return base_config, int(value)
    if axis == "solver":
        return base_config.replace(
            solver=dataclasses.replace(base_config.solver, inner=value)
        ), num_seeds
    if axis == "waypoints":
        if mode == "two-step":
            return base_config.replace(two_step_waypoints=value // 2), num_seeds
        return base_config.replace(num_waypoints=value, pick_waypoint=value // 2), num_seeds
    # the check points themselves: no coarse round before them
    return base_config.replace(interp_points=value, coarse_interp_points=None), num_seeds


SWEEP_COLUMNS = (
    "value",
    "trials",
    "successes",
    "success_rate",
    "planning_time_s_median",
    "planning_time_s_mean",
    "planning_time_s_p95",
    "execution_time_s_median",
    "execution_trials",
    "task_time_s_median",
    "path_length_median",
    "converged_fraction_mean",
)
"""Columns of a sweep's ``summary.csv`` (one row per value). ``execution_time_s_median`` is the
best execution time: the median over tasks of each plan's (best seed's) execution time;
``task_time_s_median`` the median of its task time (planning, simulated selection, execution)."""
TRIAL_COLUMNS = (
    "key",
    "value",
    "task_seed",
    "trial",
    "mode",
    "success",
    "planning_time_s",
    "path_length",
    "execution_time_s",
    "converged_seeds",
    "num_seeds",
    "wall_time_s",
)


def _sweep_row(value: Any, results: list[dict]) -> dict[str, Any]:
    ok = [r for r in results if r["success"]]
    return {
        "value": value,
        "trials": len(results),
        "successes": len(ok),
        "success_rate": len(ok) / len(results) if results else None,
        "planning_time_s_median": _median(r["planning_time_s"] for r in results),
        "planning_time_s_mean": _mean(r["planning_time_s"] for r in results),
        "planning_time_s_p95": _p95(r["planning_time_s"] for r in results),
        "execution_time_s_median": _median(r["execution_time_s"] for r in ok),
        "execution_trials": len(_finite(r["execution_time_s"] for r in ok)),
        "task_time_s_median": _median(r.get("task_time_s") for r in ok),
        "path_length_median": _median(r["path_length"] for r in ok),
        "converged_fraction_mean": _mean(
            r["converged_seeds"] / r["num_seeds"] for r in results if r["num_seeds"]
        ),
    }


def recommended_value(rows: Sequence[Mapping[str, Any]]) -> Any:
    """The value a user should pick: the highest success rate, then the lowest median planning
    time, then the first listed (None if no row has trials)."""
    rows = [r for r in rows if r.get("trials")]
    if not rows:
        return None
    best_rate = max(r["success_rate"] for r in rows)
    candidates = [r for r in rows if r["success_rate"] >= best_rate - 1e-12]
    inf = float("inf")
    best = min(
        candidates,
        key=lambda r: inf if r["planning_time_s_median"] is None else r["planning_time_s_median"],
    )
    return best["value"]


def run_sweep(
    name_or_dir: str | os.PathLike,
    axis: str,
    values: Sequence[Any],
    tasks: int | Sequence[int] = 8,
    base_config: PlanConfig | None = None,
    *,
    mode: str = "one-step",
    num_seeds: int = 16,
    key: int = 0,
    planner: Planner | None = None,
    base_scene=None,
    warmup: bool = True,
    progress: Progress | None = None,
    plot: bool = True,
) -> dict[str, Any]:
    """Plan every randomised task for every value of one setting; store, summarise and plot.

    Args:
        name_or_dir: results folder (a bare name goes under ``results/``).
        axis: one of ``AXES``: ``seeds`` (num_seeds, 1..4096), ``solver`` (``gauss-newton`` or
            ``lbfgs``), ``waypoints`` (T >= 2, pick at T // 2) or ``interp`` (check points between
            waypoints, >= 0).
        values: the values of ``axis`` (integers or their strings; solver names).
        tasks: the randomised tasks: a count (task seeds 0..tasks-1) or a list of task seeds
            (``random_scene(seed, base_scene)``).
        base_config: planner settings that the axis value modifies (default ``PlanConfig()``).
        mode: ``one-step`` or ``two-step``.
        num_seeds: seeds per plan for the axes other than ``seeds``.
        key: the planner's random key (the same for every trial).
        planner: the planning function (default ``jaxplan.plan``).
        base_scene: the scene the tasks randomise (default the built-in scene).
        warmup: plan each value once before its first timed trial (compilation excluded).
        progress: ``progress(done, total, message)`` per trial (default: lines on stderr).
        plot: write ``sweep.png`` at the end.

    Returns the summary (also in ``summary.json``): per value the success rate, median, mean
    and p95 planning time, the median over tasks of the best execution time, the median path
    length, and the recommended value (``recommended_value``).
    """
    directory = results_dir(name_or_dir)
    values = sweep_values(axis, values)
    seeds = task_seeds(tasks)
    choose("mode", mode, MODES)
    if axis != "seeds":
        _as_int("num_seeds", num_seeds, 1, MAX_SEEDS)
    base_config = PlanConfig() if base_config is None else base_config
    planner = _default_planner() if planner is None else planner
    meta = run_metadata()
    scenes: dict[int, Any] = {}
    scene_name = _scene_name(base_scene)

    def task_scene(seed: int):
        if seed not in scenes:
            from .scenarios import random_scene
            from .scene import default_scene

            nonlocal base_scene
            base_scene = default_scene() if base_scene is None else base_scene
            scenes[seed] = random_scene(seed, base_scene)
        return scenes[seed]

    trials: list[Trial] = []
    for value in values:
        config, n = sweep_setting(axis, value, base_config, num_seeds, mode)
        calls = dict(mode=mode, num_seeds=n, key=key, config=config)

        def warm(calls=calls):
            return planner(task_scene(seeds[0]), **calls)

        for seed in seeds:
            settings = {
                "experiment": "sweep",
                "axis": axis,
                "value": value,
                "mode": mode,
                "num_seeds": n,
                "key": key,
                "base_scene": scene_name,
                "task_seed": seed,
                "config": config_record(config),
            }

            def run(calls=calls, seed=seed):
                return _call_planner(planner, task_scene(seed), **calls)

            label = f"{axis}={value} task={seed}"
            trials.append(Trial(trial_key(settings, label), label, settings, run, value, warm))

    spec = {
        "experiment": "sweep",
        "axis": axis,
        "values": values,
        "tasks": seeds,
        "base_scene": scene_name,
        "mode": mode,
        "num_seeds": None if axis == "seeds" else num_seeds,
        "key": key,
        "base_config": config_record(base_config),
        "warmup": warmup,
    }
    return run_and_summarise(
        directory, trials, meta, progress, warmup,
        lambda records: _write_sweep_outputs(directory, spec, trials, records, meta),
        (plot_sweep, "sweep.png") if plot else None,
    )  # fmt: skip


def run_and_summarise(directory, trials, meta, progress, warmup, write, figure) -> dict[str, Any]:
    """Run the trials not yet in the folder's store (``write(records)`` rewrites the outputs
    after each one), write the final outputs and, with ``figure = (plot, file name)``, draw the
    figure from ``summary.json``."""
    records = _run_trials(TrialStore(directory), trials, meta, progress, warmup, write)
    summary = write(records)
    if figure is not None:
        plot, name = figure
        plot(directory / "summary.json", directory / name)
    return summary


def _trial_row(trial: Trial, record: Mapping[str, Any]) -> dict[str, Any]:
    s, r = record["settings"], record["result"]
    return {
        "key": trial.key,
        "value": s.get("value"),
        "task_seed": s.get("task_seed"),
        "trial": s.get("trial"),
        "mode": s.get("mode"),
        **{c: r.get(c) for c in TRIAL_COLUMNS if c in r},
    }


def _write_sweep_outputs(directory, spec, trials, records, meta) -> dict[str, Any]:
    rows = []
    for value in spec["values"]:
        results = [
            records[t.key]["result"]
            for t in trials
            if t.settings["value"] == value and t.key in records
        ]
        rows.append(_sweep_row(value, results))
    summary = {
        **spec,
        "complete": len(records) == len(trials),
        "trials_done": len(records),
        "trials_total": len(trials),
        "rows": rows,
        "recommended": recommended_value(rows),
        "recommendation_rule": "highest success rate, then lowest median planning time",
        "files": {
            "summary_json": "summary.json",
            "summary_csv": "summary.csv",
            "trials_csv": "trials.csv",
            "figure": "sweep.png",
            "trials": "trials/<key>.json",
        },
        "meta": dict(meta),
    }
    write_json_atomic(directory / "summary.json", jsonable(summary))
    csv_meta = {
        **meta,
        "experiment": f"sweep over {spec['axis']}",
        "tasks": " ".join(map(str, spec["tasks"])),
    }
    write_csv_atomic(directory / "summary.csv", jsonable(rows), SWEEP_COLUMNS, csv_meta)
    trial_rows = [_trial_row(t, records[t.key]) for t in trials if t.key in records]
    write_csv_atomic(directory / "trials.csv", jsonable(trial_rows), TRIAL_COLUMNS, csv_meta)
    return summary


def load_summary(summary: Mapping[str, Any] | str | os.PathLike) -> dict[str, Any]:
    if isinstance(summary, Mapping):
        return dict(summary)
    path = Path(summary)
    if not path.is_file():
        raise ConfigurationError(f"summary file {str(path)!r} does not exist")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except ValueError as err:
        raise ConfigurationError(f"summary file {str(path)!r} is not valid JSON: {err}") from err


def pyplot():
    """matplotlib's pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, png: str | os.PathLike, meta: Mapping[str, Any], source: str) -> Path:
    """Write a figure as PNG atomically, the run metadata and its ``source`` file in the PNG's
    text chunks, and close it."""
    plt = pyplot()
    try:
        with atomic_output(png) as tmp:
            fig.savefig(tmp, format="png", dpi=120, metadata=png_metadata(meta, Source=source))
    finally:
        plt.close(fig)
    return Path(png)


def figure_footer(fig, meta: Mapping[str, Any]) -> None:
    """The revision, versions and device of the run in small print at a figure's foot."""
    fig.text(
        0.01,
        0.005,
        f"jaxplan {meta.get('jaxplan_revision', '?')}, jax {meta.get('jax_version', '?')}, "
        f"mujoco {meta.get('mujoco_version', '?')}, {meta.get('device', '?')}",
        fontsize=7,
        color="0.4",
    )


def plot_sweep(summary: Mapping[str, Any] | str | os.PathLike, png: str | os.PathLike) -> Path:
    """Success rate, planning time (median, mean dashed, p95 band) and best execution time
    (median over tasks) against the swept value, drawn from a sweep summary (``summary.json``
    or its dict); log-2 axis for seeds, categories for the solver."""
    data = load_summary(summary)
    if data.get("experiment") != "sweep":
        raise ConfigurationError("plot_sweep needs a sweep summary (experiment 'sweep')")
    plt = pyplot()
    rows = [r for r in data["rows"] if r.get("trials")]
    axis = data["axis"]
    categorical = axis == "solver"
    labels = [str(r["value"]) for r in rows]
    x = (
        np.arange(len(rows), dtype=float)
        if categorical
        else np.array([float(r["value"]) for r in rows])
    )

    def column(name):
        return np.array([np.nan if r.get(name) is None else r[name] for r in rows], dtype=float)

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.9))
    style = dict(marker="o", linestyle="-" if not categorical else "none")
    axes[0].plot(x, column("success_rate"), **style)
    axes[0].set_ylim(-0.05, 1.05)
    axes[0].set_ylabel("success rate")
    median, p95 = column("planning_time_s_median"), column("planning_time_s_p95")
    if categorical:
        axes[1].errorbar(
            x,
            median,
            yerr=[np.zeros_like(median), p95 - median],
            fmt="o",
            capsize=5,
            label="median (bar to p95)",
        )
        axes[1].plot(x, column("planning_time_s_mean"), marker="x", linestyle="none", label="mean")
    else:
        axes[1].plot(x, median, label="median", **style)
        axes[1].plot(x, column("planning_time_s_mean"), marker="x", linestyle="--", label="mean")
        axes[1].fill_between(x, median, p95, alpha=0.2, label="to p95")
    axes[1].set_ylabel("planning time [s]")
    axes[1].legend(fontsize=8)
    execution = column("execution_time_s_median")
    axes[2].plot(x, execution, **style)
    axes[2].set_ylabel("best execution time [s]\n(median over tasks)")
    if not np.any(np.isfinite(execution)):
        axes[2].text(
            0.5,
            0.5,
            "no execution times\nin these trials",
            ha="center",
            va="center",
            transform=axes[2].transAxes,
            color="0.4",
        )
    names = {
        "seeds": "number of seeds",
        "solver": "solver (inner method)",
        "waypoints": "waypoints T (pick at T // 2)",
        "interp": "collision check points between waypoints",
    }
    for ax in axes:
        ax.set_xlabel(names.get(axis, axis))
        ax.grid(True, alpha=0.3)
        if categorical:
            ax.set_xticks(x, labels)
            ax.set_xlim(-0.5, len(rows) - 0.5)
        elif axis == "seeds" and len(rows):
            ax.set_xscale("log", base=2)
    done = f"{data.get('trials_done')}/{data.get('trials_total')} trials"
    fig.suptitle(
        f"{data.get('mode', '')} planning over {len(data.get('tasks', []))} randomised tasks "
        f"({done})",
        fontsize=10,
    )
    figure_footer(fig, data.get("meta", {}))
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return save_figure(fig, png, data.get("meta", {}), "summary.json")


# --------------------------------------------------------------------------- the paper


def planner_accepts_task(planner: Planner) -> bool:
    """Whether the planner takes a ``task=`` argument (a perceived task to plan on)."""
    try:
        parameters = inspect.signature(planner).parameters
    except (TypeError, ValueError):
        return False
    return "task" in parameters


def perceive_scene(scene, seed: int = 0) -> tuple[dict[str, Any], Any]:
    """Model the scene once by perception, with sensor noise from ``seed``: the planner's task
    (``jaxplan.perception.perceived_task``: obstacles, grasps and supports from the head
    camera's depth frames, the true task attached for verification) and a JSON record of it,
    with the perceived pick object's error against the simulator's ground truth (for the record
    only)."""
    from .perception import perceived_task

    start = time.perf_counter()
    task = perceived_task(scene, seed)
    elapsed = time.perf_counter() - start
    obstacles = task.obstacles
    names = list(obstacles.names)
    picks = [i for i, b in enumerate(obstacles.body_names) if b == scene.pick_object]
    record: dict[str, Any] = {
        "seed": int(seed),
        "perception_time_s": elapsed,
        "pick_object": scene.pick_object,
        "obstacles": names,
        "grasps": len(task.grasps),
        "pick_support": task.pick_support,
        "place_support": task.place_support,
    }
    if picks:
        i = picks[0]
        center = np.asarray(obstacles.center[i])
        true_pos, _ = scene.body_pose(scene.pick_object)
        record.update(
            pick_center=center,
            pick_half_extents=np.asarray(obstacles.half[i]) + float(obstacles.radius[i]),
            pick_center_error_m=float(np.linalg.norm(center - true_pos)),
        )
    return record, task


PAPER_COLUMNS = (
    "mode",
    "trials",
    "successes",
    "planning_time_s_mean",
    "planning_time_s_std",
    "path_length_mean",
    "path_length_std",
    "execution_time_s_mean",
    "execution_time_s_std",
    "execution_trials",
    "task_time_s_mean",
    "task_time_s_std",
    "place_planning_time_s_mean",
    "slow_time_s_mean",
    "stops_mean",
    "paper_execution_time_s",
    "paper_planning_time_s",
)
"""Columns of the paper experiment's ``summary.csv`` (one row per mode). The task time is
planning, the simulated selection and execution, each measured (``Plan.task_time_s``);
``slow_time_s``: the time the returned plan's base moves below 10 % of its peak speed, ``stops``
its rests between start and place (``execution.motion_profile``)."""


def run_paper_experiment(
    name_or_dir: str | os.PathLike = "paper",
    trials: int = 15,
    *,
    perceive: bool = True,
    perception_seed: int = 0,
    num_seeds: int = 16,
    config: PlanConfig | None = None,
    modes: Sequence[str] = MODES,
    scene=None,
    first_key: int = 0,
    planner: Planner | None = None,
    perceiver: Callable[[Any, int], tuple[dict[str, Any], Any]] | None = None,
    warmup: bool = True,
    progress: Progress | None = None,
    plot: bool = True,
) -> dict[str, Any]:
    """The paper's experiment: the scene modelled once, then each mode planned ``trials`` times
    (trial i with the planner key ``first_key + i``); planning time, path length and execution
    time as mean and standard deviation per mode, beside the paper's numbers; Figure 2 redrawn.

    Perception (``perceive=True``) runs once, when the first trial that needs it is run, and is
    recorded in ``perception.json``. The trials plan on the perceived task if the planner takes
    a ``task=`` argument (``jaxplan.planner.plan`` does: it plans on the perceived model and
    verifies on the true geometry), otherwise on the true scene; every trial records which
    (``planned_on``), so trials of one kind are never reused as the other.

    Args:
        name_or_dir: results folder (default ``results/paper``).
        trials: runs per mode (the paper: 15).
        perceive: model the scene by perception first.
        perception_seed: the sensor noise seed of that one perception.
        num_seeds: seeds per plan.
        config: planner settings (default ``PlanConfig()``: the paper's 10 waypoints, pick at 5;
            two-step 5 + 5).
        modes: the modes to run (default both).
        scene: the scene (default the built-in one).
        first_key: planner key of trial 0.
        planner: the planning function (default ``jaxplan.plan``).
        perceiver: ``perceiver(scene, seed) -> (record, task)`` (default ``perceive_scene``).
        warmup: plan each mode once, untimed, before its first trial.
        progress: ``progress(done, total, message)`` per trial (default: lines on stderr).
        plot: write ``figure2.png`` (``figure_from_summary``) at the end.
    """
    directory = results_dir(name_or_dir)
    trials = _as_int("trials", trials, 1)
    _as_int("num_seeds", num_seeds, 1, MAX_SEEDS)
    _as_int("perception_seed", perception_seed, 0)
    if isinstance(modes, str) or not modes:
        raise ConfigurationError(f"modes must be a non-empty list of {', '.join(MODES)}")
    modes = [choose("mode", m, MODES) for m in dict.fromkeys(modes)]
    config = PlanConfig() if config is None else config
    planner = _default_planner() if planner is None else planner
    perceiver = perceive_scene if perceiver is None else perceiver
    if scene is None:
        from .scene import default_scene

        scene = default_scene()
    meta = run_metadata()
    with_task = bool(perceive) and planner_accepts_task(planner)
    planned_on = "perceived task" if with_task else "true scene"
    perception_state: dict[str, Any] = {}

    def task():
        """The perceived task (perceiving once, on first use)."""
        if "task" not in perception_state:
            record, perceived = perceiver(scene, perception_seed)
            perception_state["task"] = perceived
            write_json_atomic(
                directory / "perception.json",
                jsonable({**record, "used_for_planning": with_task, "meta": meta}),
            )
        return perception_state["task"]

    def plan_kwargs(mode: str, k: int) -> dict[str, Any]:
        kwargs = dict(mode=mode, num_seeds=num_seeds, key=k, config=config)
        if perceive:
            perceived = task()
            if with_task:
                kwargs["task"] = perceived
        return kwargs

    specs: list[Trial] = []
    for mode in modes:

        def warm(mode=mode):
            return planner(scene, **plan_kwargs(mode, first_key))

        for i in range(trials):
            settings = {
                "experiment": "paper",
                "mode": mode,
                "trial": i,
                "key": first_key + i,
                "num_seeds": num_seeds,
                "scene": _scene_name(scene),
                "config": config_record(config),
                "perception_seed": perception_seed if perceive else None,
                "planned_on": planned_on,
            }

            def run(mode=mode, i=i):
                return _call_planner(planner, scene, **plan_kwargs(mode, first_key + i))

            label = f"{mode} trial={i}"
            specs.append(Trial(trial_key(settings, label), label, settings, run, mode, warm))

    spec = {
        "experiment": "paper",
        "trials": trials,
        "modes": modes,
        "num_seeds": num_seeds,
        "first_key": first_key,
        "scene": _scene_name(scene),
        "config": config_record(config),
        "perception": {
            "enabled": bool(perceive),
            "seed": perception_seed,
            "file": "perception.json" if perceive else None,
        },
        "planned_on": planned_on,
        "variation": PAPER_VARIATION,
        "statistics": (
            "mean and sample standard deviation (ddof 1); planning time over all trials, path "
            "length and execution time over the successful ones"
        ),
        "warmup": warmup,
    }
    summary = run_and_summarise(
        directory, specs, meta, progress, warmup,
        lambda records: _write_paper_outputs(directory, spec, specs, records, meta),
        (figure_from_summary, "figure2.png") if plot else None,
    )  # fmt: skip
    if plot:
        for mode in modes:
            plot_velocity_profiles(directory, mode, keys=[t.key for t in specs])
    return summary


def _write_paper_outputs(directory, spec, specs, records, meta) -> dict[str, Any]:
    per_mode: dict[str, Any] = {}
    rows = []
    for mode in spec["modes"]:
        results = [
            records[t.key]["result"]
            for t in specs
            if t.settings["mode"] == mode and t.key in records
        ]
        ok = [r for r in results if r["success"]]
        profiles = [r["motion_profile"] for r in ok if r.get("motion_profile")]
        entry = {
            "trials": len(results),
            "successes": len(ok),
            "planning_time_s": mean_std(r["planning_time_s"] for r in results),
            "path_length": mean_std(r["path_length"] for r in ok),
            "execution_time_s": mean_std(r["execution_time_s"] for r in ok),
            "task_time_s": mean_std(r.get("task_time_s") for r in ok),
            "place_planning_time_s": mean_std(r.get("place_planning_time_s") for r in ok),
            "simulation_time_s": mean_std(r.get("simulation_time_s") for r in ok),
            "slow_time_s": mean_std(p["slow_time_s"] for p in profiles),
            "stops": mean_std(p["stops"] for p in profiles),
            "paper": PAPER[mode],
        }
        per_mode[mode] = entry
        rows.append(
            {
                "mode": mode,
                "trials": entry["trials"],
                "successes": entry["successes"],
                **{
                    f"{q}_{s}": entry[q][s]
                    for q in ("planning_time_s", "path_length", "execution_time_s")
                    for s in ("mean", "std")
                },
                "execution_trials": entry["execution_time_s"]["n"],
                "task_time_s_mean": entry["task_time_s"]["mean"],
                "task_time_s_std": entry["task_time_s"]["std"],
                "place_planning_time_s_mean": entry["place_planning_time_s"]["mean"],
                "slow_time_s_mean": entry["slow_time_s"]["mean"],
                "stops_mean": entry["stops"]["mean"],
                "paper_execution_time_s": PAPER[mode]["execution_time_s"],
                "paper_planning_time_s": PAPER[mode]["planning_time_s"],
            }
        )
    ratio = task_ratio = None
    if {"one-step", "two-step"} <= per_mode.keys():
        a = per_mode["one-step"]["execution_time_s"]["mean"]
        b = per_mode["two-step"]["execution_time_s"]["mean"]
        ratio = None if a is None or not b else a / b
        a = per_mode["one-step"]["task_time_s"]["mean"]
        b = per_mode["two-step"]["task_time_s"]["mean"]
        task_ratio = None if a is None or not b else a / b
    summary = {
        **spec,
        "complete": len(records) == len(specs),
        "trials_done": len(records),
        "trials_total": len(specs),
        "modes_summary": per_mode,
        "execution_time_ratio": ratio,
        "task_time_ratio": task_ratio,
        "paper": PAPER,
        "paper_execution_time_ratio": PAPER["one-step"]["execution_time_s"]
        / PAPER["two-step"]["execution_time_s"],
        "files": {
            "summary_json": "summary.json",
            "summary_csv": "summary.csv",
            "trials_csv": "trials.csv",
            "figure": "figure2.png",
            "velocity_profiles": [f"velocity_{m}.png" for m in spec["modes"]],
            "trials": "trials/<key>.json",
        },
        "meta": dict(meta),
    }
    write_json_atomic(directory / "summary.json", jsonable(summary))
    csv_meta = {**meta, "experiment": "paper", "variation": PAPER_VARIATION}
    write_csv_atomic(directory / "summary.csv", jsonable(rows), PAPER_COLUMNS, csv_meta)
    trial_rows = [_trial_row(t, records[t.key]) for t in specs if t.key in records]
    write_csv_atomic(directory / "trials.csv", jsonable(trial_rows), TRIAL_COLUMNS, csv_meta)
    return summary


def figure_from_summary(
    summary_json: Mapping[str, Any] | str | os.PathLike, png: str | os.PathLike
) -> Path:
    """The paper's Figure 2 redrawn from a paper-experiment summary (``summary.json`` or its
    dict): mean and standard deviation of the execution time per mode and, beside it, of the
    task time (planning, the simulated selection and execution, each measured), the paper's
    mean execution times beside (its standard deviations are not given as numbers)."""
    data = load_summary(summary_json)
    if data.get("experiment") != "paper":
        raise ConfigurationError("figure_from_summary needs a paper-experiment summary")
    plt = pyplot()
    modes = list(data["modes"])
    ours = data["modes_summary"]
    paper = data.get("paper", PAPER)
    x = np.arange(len(modes), dtype=float)
    width = 0.26

    def stat(quantity, field, empty):
        values = [(ours[m].get(quantity) or {}).get(field) for m in modes]
        return np.array([empty if v is None else v for v in values], dtype=float)

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    bars = (
        ("execution_time_s", -width, "jaxplan execution (simulated, mean ± std)", "tab:blue"),
        ("task_time_s", 0.0, "jaxplan task: planning + selection + execution", "tab:orange"),
    )
    tops = []
    for quantity, offset, label, color in bars:
        mean, std = stat(quantity, "mean", np.nan), stat(quantity, "std", 0.0)
        counts = [(ours[m].get(quantity) or {}).get("n", 0) for m in modes]
        shown = np.isfinite(mean)
        ax.bar(x[shown] + offset, mean[shown], width, yerr=std[shown], capsize=5, label=label,
               color=color)  # fmt: skip
        tops.append(np.where(shown, mean + std, np.nan))
        for xi, m, sd, n in zip(x, mean, std, counts, strict=True):
            if np.isfinite(m):
                ax.text(xi + offset, m + sd, f"{m:.2f}\n(n={n})", ha="center", va="bottom",
                        fontsize=7)  # fmt: skip
            else:
                ax.text(xi + offset, 0.5, "no times\nyet", ha="center", va="bottom",
                        fontsize=7, color="0.3", rotation=90)  # fmt: skip
    paper_mean = np.array([paper[m]["execution_time_s"] for m in modes], dtype=float)
    ax.bar(x + width, paper_mean, width, label="paper execution (mean)", color="0.7", hatch="//")
    for xi, m in zip(x, paper_mean, strict=True):
        ax.text(xi + width, m, f"{m:.2f}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, modes)
    ax.set_xlim(-0.6, len(modes) - 0.4)
    ax.set_ylabel("time [s]")
    ratios = []
    for name, key in (("execution", "execution_time_ratio"), ("task", "task_time_ratio")):
        if data.get(key) is not None:
            ratios.append(f"{name} {data[key]:.3f}")
    ax.set_title(
        "Mean and standard deviation of execution and task times\n"
        f"({data.get('trials_done')}/{data.get('trials_total')} trials; one-step / two-step: "
        f"{', '.join(ratios) or '-'}; paper {PAPER['one-step']['execution_time_s'] / PAPER['two-step']['execution_time_s']:.3f})",
        fontsize=8,
    )
    ax.legend(fontsize=7, loc="upper left")
    top = np.nanmax(np.concatenate([paper_mean, *tops]))
    ax.set_ylim(0, 1.35 * top)
    ax.grid(True, axis="y", alpha=0.3)
    figure_footer(fig, data.get("meta", {}))
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return save_figure(fig, png, data.get("meta", {}), "summary.json")


def plot_velocity_profiles(
    directory: str | os.PathLike,
    mode: str,
    png: str | os.PathLike | None = None,
    keys: Sequence[str] | None = None,
) -> Path | None:
    """One mode's velocity profiles from a paper experiment's stored trials (the returned
    plans' base and palm speed along their commanded motion, ``execution.motion_profile``), one
    thin line per trial, the mean time below 10 % of the peak base speed and the mean number of
    stops in the title; ``DIR/velocity_<mode>.png`` by default. ``keys``: those trials only
    (default every stored one). None when no trial of the mode has a profile."""
    directory = Path(directory)
    choose("mode", mode, MODES)
    store = TrialStore(directory)
    records = [store.get(k) for k in (store.keys() if keys is None else keys)]
    profiles = [
        r["result"]["motion_profile"]
        for r in records
        if r and r.get("settings", {}).get("mode") == mode and r["result"].get("motion_profile")
    ]
    if not profiles:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for prof in profiles:
        axes[0].plot(prof["curve_time_s"], prof["base_speed"], color="tab:blue", alpha=0.35, lw=1)
        axes[1].plot(prof["curve_time_s"], prof["palm_speed"], color="tab:red", alpha=0.35, lw=1)
    axes[0].set_ylabel("base speed [m/s]")
    axes[1].set_ylabel("palm speed [m/s]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    slow = np.mean([p["slow_time_s"] for p in profiles])
    stops = np.mean([p["stops"] for p in profiles])
    motion = np.mean([p["motion_time_s"] for p in profiles])
    fig.suptitle(
        f"{mode}: {len(profiles)} executed plans; mean motion {motion:.2f} s, base below 10 % of "
        f"its peak for {slow:.2f} s, {stops:.2f} stops",
        fontsize=9,
    )
    meta = next((r.get("meta", {}) for r in records if r), {})
    figure_footer(fig, meta)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return save_figure(fig, png or directory / f"velocity_{mode}.png", meta, "trials/")
