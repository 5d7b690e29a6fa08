"""Batch planning of many tasks: ``jaxplan batch TASKS... --out DIR`` (``run_batch``).

The tasks (``jaxplan.task_file``: JSON, YAML or JSONL files, folders of them, glob patterns)
are read and checked first: every bad field, unknown name or duplicate task name is reported
before anything is planned. Each task's scene is then built and its task resolved, and the
tasks are grouped by their structure (``structure_key``: the robot, the obstacle slots, the
carried object's sphere slots, mode, seed count and key): a group is planned in chunks
of ``batch_size`` tasks, every chunk one ``plan_many`` call (all its tasks' seeds in one
compiled solve). The chunks of a group larger than ``batch_size`` all have that size (the last
one is filled up with copies of its last task, whose plans are dropped), so that a group
compiles its solver once; a smaller group is one chunk of its own size (its planning time
includes the compilation).

Output: ``DIR/<task>/plan.json`` for each task (``jaxplan.plan_file``, written atomically as
each chunk finishes, with a ``batch`` block: the task's settings and their hash), and
``DIR/summary.json`` and ``DIR/summary.csv`` (one row per task: mode, success, the reason of a
failure, planning time, execution time, path length), rewritten atomically after every chunk.
A task is done when its plan.json records the same settings hash: a run started again skips
it (an interrupted run resumes; a changed task is planned again). An exception while a task is
built, resolved or planned is that task's failure (its message is the reason), never the end of
the run: a chunk that raises is planned again task by task, so that only the task that raises
fails.

Engines: ``LocalEngine`` plans the chunks one after the other in this process. ``RayEngine``
sends each chunk to a Ray actor (one per worker, ``ray.util.ActorPool``), which keeps its
compiled planner and loaded scenes warm between chunks; the driver writes the results as they
arrive. Both plan the same chunks, so they give the same plans. On a cluster
(``pip install -e ".[cluster]"`` on every node, the task and scene files at the same paths on
every node, e.g. a shared file system)::

    ray start --head                           # on the head node
    ray start --address HEAD_IP:6379           # on every other node
    jaxplan batch tasks/ --out runs/b --ray auto            # on the head node
    jaxplan batch tasks/ --out runs/b --ray auto --device gpu --worker-gpus 0.25

``--ray local`` starts a Ray instance on this machine for the run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import platform
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TextIO

from .choices import DEVICES, MODES
from .command_line import (
    backend_option,
    cache_option,
    device_option,
    enable_caching,
    platforms,
    select_device,
    writable_folder,
)
from .errors import ConfigurationError, choose

SUMMARY_COLUMNS = (
    "task",
    "source",
    "mode",
    "seeds",
    "status",
    "success",
    "reason",
    "planning_time_s",
    "execution_time_s",
    "path_length",
    "chunk_tasks",
    "chunk_wall_s",
    "resumed",
    "plan",
)
"""The columns of ``summary.csv`` (and the keys of ``summary.json``'s rows)."""
STATUSES = ("success", "infeasible", "error", "pending")
"""A task's row status: a plan, a plan without a returned seed, an exception, not run yet."""


# =============================================================================== chunks


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Tasks planned together in one ``plan_many`` call."""

    tasks: tuple[Any, ...]
    """The tasks (``task_file.TaskSpec``)."""
    settings: tuple[dict, ...]
    """Each task's settings (``TaskSpec.settings`` and the planner's record)."""
    keys: tuple[str, ...]
    """Each task's settings hash (``settings_key``)."""
    mode: str
    num_seeds: int
    key: int
    size: int
    """Tasks in the ``plan_many`` call: ``len(tasks)``, or more with copies of the last."""
    group: str
    """The structure key the tasks share."""


@dataclasses.dataclass(frozen=True)
class TaskResult:
    """What a chunk gives back for one task: its plan record, or the exception's message."""

    name: str
    record: dict | None
    error: str | None = None


def settings_key(settings: dict) -> str:
    """The hash of a task's settings that marks its plan.json as done (canonical JSON)."""
    canonical = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def _fingerprint(tree) -> str:
    """A digest of a pytree's structure (static fields included) and its leaves' values."""
    import jax
    import numpy as np

    digest = hashlib.sha256(str(jax.tree_util.tree_structure(tree)).encode())
    for leaf in jax.tree_util.tree_leaves(tree):
        leaf = np.asarray(leaf)
        digest.update(f"{leaf.shape}{leaf.dtype}".encode())
        digest.update(np.ascontiguousarray(leaf).tobytes())
    return digest.hexdigest()[:16]


_ROBOTS: dict[int, tuple[Any, str]] = {}
"""Robot fingerprints by object id (scenes of one file share their robot)."""


def structure_key(scene, mode: str, num_seeds: int, key: int, problem=None) -> str:
    """Tasks with the same key are planned together: the same robot (kinematics and limits),
    obstacle slots and carried-object sphere slots (the counts padded as the problems pad them,
    ``problem``'s ``obstacle_slots`` and ``carried_spheres``, default ``ProblemConfig()``'s: a
    scene with 19 obstacles shares the default scene's 24 slots, so its compiled program),
    mode, seed count and planner key; read from the scene, before the task is resolved. The
    grasp count is not part of it: each seed's problem is gathered from its task's grasps
    before the solve, so tasks with 6 and 8 grasps stack into the same shapes
    (``tests/test_batch.py``)."""
    from .config import ProblemConfig

    problem = problem or ProblemConfig()
    robot = scene.robot
    known = _ROBOTS.get(id(robot))
    if known is None or known[0] is not robot:
        known = (robot, _fingerprint(robot))
        _ROBOTS[id(robot)] = known

    def slots(count: int, size: int) -> int:
        return max(size, -(-count // size) * size)

    parts = [
        known[1],
        slots(len(scene.obstacles()), problem.obstacle_slots),
        slots(
            int(scene.object_spheres(scene.pick_object).radius.shape[0]), problem.carried_spheres
        ),
        mode,
        int(num_seeds),
        int(key),
    ]
    return hashlib.sha256(json.dumps(parts).encode()).hexdigest()[:16]


def make_chunks(items: Sequence[tuple[Any, dict, str, str]], batch_size: int) -> list[Chunk]:
    """Chunks of ``(spec, settings, settings_key, structure_key)`` items: grouped by structure
    key (groups in the order of their first task, tasks in their order), ``batch_size`` tasks a
    chunk; every chunk of a group larger than ``batch_size`` has that size (see the module
    docstring)."""
    if not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigurationError(f"batch_size must be a positive integer; got {batch_size!r}")
    groups: dict[str, list] = {}
    for item in items:
        groups.setdefault(item[3], []).append(item)
    chunks = []
    for group, members in groups.items():
        size = min(len(members), batch_size)
        for start in range(0, len(members), batch_size):
            part = members[start : start + batch_size]
            first = part[0][1]
            chunks.append(
                Chunk(
                    tasks=tuple(m[0] for m in part),
                    settings=tuple(m[1] for m in part),
                    keys=tuple(m[2] for m in part),
                    mode=first["mode"],
                    num_seeds=first["seeds"],
                    key=first["key"],
                    size=size,
                    group=group,
                )
            )
    return chunks


# =============================================================================== planning a chunk

_SCENES: dict = {}
"""Base scenes loaded in this process, by path (a Ray actor keeps them between chunks)."""
PREPARED = 1024
"""Most tasks whose scenes ``run_batch`` keeps from checking them to planning them (the others
are built again when their chunk is planned)."""


def _message(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def plan_chunk(
    chunk: Chunk,
    config,
    out: str | os.PathLike,
    prepared: dict | None = None,
    progress: Callable[[str, str], None] | None = None,
) -> list[TaskResult]:
    """Plan a chunk's tasks in one ``plan_many`` call and return each task's plan record
    (``plan_file.plan_record`` for ``out/<task>``, with its ``batch`` block) or its exception's
    message. ``prepared``: task name -> its ``Scene`` already built (else it is built
    here). If the call raises, each task is planned alone, so that the exception is the failure
    of the task that raised it only."""
    from . import pipeline
    from .plan_file import plan_record
    from .progress import silent
    from .task import resolve_task
    from .task_file import build_scene

    progress = progress or silent
    start = time.perf_counter()
    out = Path(out)
    results: dict[str, TaskResult] = {}
    ready = []
    for spec, settings, key in zip(chunk.tasks, chunk.settings, chunk.keys, strict=True):
        try:
            if prepared is not None and spec.name in prepared:
                scene = prepared.pop(spec.name)  # planned once: its memory goes after
            else:
                scene = build_scene(spec, _SCENES)
            task = resolve_task(scene)
            ready.append((spec, settings, key, scene, task))
        except Exception as err:  # one task's failure, not the chunk's
            results[spec.name] = TaskResult(spec.name, None, _message(err))

    def plan(items):
        filled = items + [items[-1]] * (chunk.size - len(items))
        plans = pipeline.plan_many(
            [it[3] for it in filled], mode=chunk.mode, num_seeds=chunk.num_seeds, key=chunk.key,
            config=config, tasks=[it[4] for it in filled], progress=progress,
        )  # fmt: skip
        return plans[: len(items)]

    plans: list = []
    if ready:
        try:
            plans = plan(ready)
        except Exception:
            plans = []
            for item in ready:  # find the task that raises
                try:
                    plans.extend(plan([item]))
                except Exception as err:
                    plans.append(err)
    wall = time.perf_counter() - start
    worker = f"{platform.node()}:{os.getpid()}"
    for (spec, settings, key, scene, _), result in zip(ready, plans, strict=True):
        if isinstance(result, Exception):
            results[spec.name] = TaskResult(spec.name, None, _message(result))
            continue
        try:
            record = plan_record(result, scene, out / spec.name)
        except Exception as err:
            results[spec.name] = TaskResult(spec.name, None, _message(err))
            continue
        record["batch"] = {
            "task": spec.name,
            "source": spec.source,
            "settings": settings,
            "key": key,
            "chunk_tasks": len(ready),
            "chunk_size": chunk.size,
            "chunk_wall_s": wall,
            "group": chunk.group,
            "worker": worker,
        }
        results[spec.name] = TaskResult(spec.name, record)
    return [results[spec.name] for spec in chunk.tasks]


# =============================================================================== engines


class LocalEngine:
    """Plans the chunks one after the other in this process."""

    name = "local"

    def describe(self) -> dict[str, Any]:
        return {"engine": self.name}

    def run(
        self, chunks: Sequence[Chunk], config, out: Path, prepared: dict, progress
    ) -> Iterator[tuple[Chunk, list[TaskResult]]]:
        for chunk in chunks:
            yield chunk, plan_chunk(chunk, config, out, prepared, progress)


class ChunkPlanner:
    """A Ray actor's state (``RayEngine``): one per worker, whose process keeps the compiled
    planner and the loaded scenes between chunks."""

    def __init__(self, device: str | None, x64: bool, env: dict[str, str]):
        os.environ.update(env)  # before JAX starts its backend in this process
        import jax

        if device is not None:
            jax.config.update("jax_platforms", platforms(device))
        jax.config.update("jax_enable_x64", bool(x64))

    def plan(self, chunk: Chunk, config, out: str) -> list[TaskResult]:
        return plan_chunk(chunk, config, out)

    def describe(self) -> dict[str, Any]:
        import jax

        device = jax.devices()[0]
        return {"worker": f"{platform.node()}:{os.getpid()}", "device": device.device_kind}


_FORWARDED_ENV = (
    "JAXPLAN_CACHE_DIR",
    "JAXPLAN_NO_CACHE",
    "XDG_CACHE_HOME",
    "JAX_PLATFORMS",
    "XLA_FLAGS",
    "MUJOCO_GL",
)
"""Environment variables of the driver that the actors get (where set)."""


class RayEngine:
    """Plans the chunks on Ray: one actor per worker (``ChunkPlanner``), the chunks handed out
    by ``ray.util.ActorPool`` as actors come free, the results yielded as they arrive.

    ``address``: ``auto`` (the running cluster, ``ray start``), ``local`` (start Ray on this
    machine for the run) or a cluster address; None uses Ray as already initialised in this
    process (``ray.init`` before the run; started locally otherwise). ``workers``: actors
    (default: the cluster's CPUs, or GPUs, over what each actor takes); ``cpus_per_worker`` and
    ``gpus_per_worker``: Ray resources of each actor (default: 1 GPU each with
    ``device="gpu"``; a fraction shares a GPU, JAX then takes that fraction of its memory).
    ``run`` tells ``progress`` of Ray's start, of the actors' and of the chunks left (the phases
    of a chunk being planned stay in its actor's process)."""

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        cpus_per_worker: float = 1.0,
        gpus_per_worker: float | None = None,
        device: str | None = None,
    ):
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise ConfigurationError(f"workers must be a positive integer; got {workers!r}")
        if cpus_per_worker <= 0:
            raise ConfigurationError(f"cpus_per_worker must be positive; got {cpus_per_worker}")
        if device is not None and device not in DEVICES:
            raise ConfigurationError(f"unknown device {device!r}; valid: {', '.join(DEVICES)}")
        gpus = (1.0 if device == "gpu" else 0.0) if gpus_per_worker is None else gpus_per_worker
        if gpus < 0:
            raise ConfigurationError(f"gpus_per_worker must not be negative; got {gpus}")
        self.address, self.workers, self.device = address, workers, device
        self.cpus_per_worker, self.gpus_per_worker = float(cpus_per_worker), float(gpus)
        self.started = 0

    def describe(self) -> dict[str, Any]:
        return {
            "engine": self.name,
            "address": self.address,
            "workers": self.started or self.workers,
            "cpus_per_worker": self.cpus_per_worker,
            "gpus_per_worker": self.gpus_per_worker,
        }

    def _actors_wanted(self, ray, chunks: int) -> int:
        if self.workers is not None:
            return min(self.workers, chunks)
        resources = ray.cluster_resources()
        count = int(resources.get("CPU", 1) // self.cpus_per_worker)
        if self.gpus_per_worker > 0:
            count = min(count, int(resources.get("GPU", 0) // self.gpus_per_worker))
        return max(1, min(count, chunks))

    def run(
        self, chunks: Sequence[Chunk], config, out: Path, prepared: dict, progress
    ) -> Iterator[tuple[Chunk, list[TaskResult]]]:
        import logging
        import warnings

        import jax
        import ray
        from ray.util import ActorPool

        prepared.clear()  # the actors build their own scenes
        if not chunks:
            return
        started_here = False
        if not ray.is_initialized():
            progress("start", f"Ray ({self.address or 'local'})")
            options = dict(logging_level=logging.WARNING, log_to_driver=False)
            with warnings.catch_warnings():  # JAX warns of any fork; Ray's fork execs at once
                warnings.filterwarnings("ignore", r"os\.fork\(\) was called", RuntimeWarning)
                try:
                    if self.address in (None, "local"):
                        ray.init(include_dashboard=False, **options)
                    else:
                        ray.init(address=self.address, **options)
                except Exception as err:  # no cluster there, or Ray cannot start
                    raise ConfigurationError(
                        f"Ray at {self.address or 'local'!r} could not start or be reached "
                        f"({_message(err)}); start a cluster with 'ray start --head', or use "
                        "--ray local"
                    ) from err
            started_here = True
        env = {k: os.environ[k] for k in _FORWARDED_ENV if k in os.environ}
        if 0 < self.gpus_per_worker < 1:
            env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 * self.gpus_per_worker:.3f}")
        actor_class = ray.remote(
            num_cpus=self.cpus_per_worker, num_gpus=self.gpus_per_worker, max_restarts=1
        )(ChunkPlanner)
        actors = []
        try:
            count = self._actors_wanted(ray, len(chunks))
            progress("start", f"{count} Ray worker(s), each compiling its planner")
            x64 = bool(jax.config.jax_enable_x64)
            actors = [actor_class.remote(self.device, x64, env) for _ in range(count)]
            self.started = count
            config_ref = ray.put(config)
            pool = ActorPool(actors)
            pending = {c.tasks[0].name: c for c in chunks}
            for chunk in chunks:
                pool.submit(lambda a, c: a.plan.remote(c, config_ref, str(out)), chunk)
            failures = []
            while pool.has_next():
                progress("solve", f"{len(pending)} chunk(s) left on {count} Ray worker(s)")
                try:
                    results = pool.get_next_unordered()
                except ray.exceptions.RayError as err:  # an actor died (e.g. out of memory)
                    failures.append(_message(err))
                    continue
                chunk = pending.pop(results[0].name)
                yield chunk, results
            for chunk in pending.values():  # the chunks whose actor died
                why = failures[0] if failures else "no result"
                yield (
                    chunk,
                    [
                        TaskResult(t.name, None, f"the Ray worker planning its chunk failed: {why}")
                        for t in chunk.tasks
                    ],
                )
        finally:
            for actor in actors:
                ray.kill(actor)
            if started_here:
                ray.shutdown()


# =============================================================================== progress


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


class BatchProgress:
    """The batch's progress bar on stderr: tasks done, successes so far, rate and time left,
    and the phase of the chunk being planned, rewritten in place on a terminal; nothing when
    the stream is not a terminal (``verbose``: one line per finished chunk, anywhere)."""

    def __init__(
        self,
        total: int,
        stream: TextIO | None = None,
        verbose: bool = False,
        quiet: bool = False,
    ):
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.verbose, self.quiet = verbose and not quiet, quiet
        self.total, self.done, self.successes, self.planned = total, 0, 0, 0
        self.start = time.perf_counter()
        self.phase = ""
        self._width = 0

    def resumed(self, done: int, successes: int) -> None:
        """Tasks found done before the run."""
        self.done += done
        self.successes += successes
        self._draw()

    def finished(self, successes: Sequence[bool]) -> None:
        """Tasks planned (or failed) now; ``successes``: one per task."""
        self.done += len(successes)
        self.planned += len(successes)
        self.successes += sum(map(bool, successes))
        self.phase = ""
        self._draw(line=True)

    def __call__(self, phase: str, message: str = "") -> None:
        """``plan_many``'s progress: the phase of the chunk being planned."""
        self.phase = f"{phase}: {message}"
        self._draw()

    def text(self) -> str:
        elapsed = time.perf_counter() - self.start
        rate = self.planned / elapsed if self.planned and elapsed > 0 else float("nan")
        left = (self.total - self.done) / rate if self.planned else float("nan")
        text = (
            f"[{elapsed:6.1f} s] {self.done}/{self.total} tasks, {self.successes} successes, "
            f"{rate:.2f} tasks/s, {_duration(left)} left"
        )
        return text.replace("nan tasks/s", "? tasks/s")

    def _draw(self, line: bool = False) -> None:
        if self.quiet:
            return
        if self.verbose:
            if line:
                self.stream.write(self.text() + "\n")
                self.stream.flush()
            return
        if not self.tty:
            return
        text = self.text() + (f" | {self.phase}" if self.phase else "")
        width = max(20, shutil.get_terminal_size((100, 20)).columns - 1)
        text = text[:width]
        self.stream.write("\r" + text + " " * max(0, self._width - len(text)))
        self.stream.flush()
        self._width = len(text)

    def close(self) -> None:
        """End the bar's line."""
        if self.tty and self._width and not self.verbose and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0


# =============================================================================== the run


def failure_reason(record: dict) -> str | None:
    """Why a plan has no returned seed (from its plan.json record), None if it has one: no seed
    converged, none verified (the first MuJoCo problem of the cheapest checked seed), or none
    executable (the first reason of the quickest simulated seed)."""
    if record.get("status") == "success":
        return None
    counts = record.get("seed_status_counts", {})
    seeds = record.get("seeds", [])
    if not counts.get("converged"):
        shown = ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
        return f"no seed converged ({shown})"
    checked = [s for s in seeds if s.get("verification") is not None]
    if not checked:
        if record.get("mode") == "two-step":
            return "no pick plan passed MuJoCo's verification, so no place was planned"
        return "no converged seed was verified"
    passed = [s for s in checked if s["verification"].get("ok")]
    if not passed:
        first = min(checked, key=lambda s: (s.get("cost") is None, s.get("cost") or 0.0))
        problems = first["verification"].get("problems") or ["(no problem recorded)"]
        return f"none of {len(checked)} verified seeds passed MuJoCo's check: {problems[0]}"
    simulated = [s for s in seeds if s.get("verdict") is not None]
    if simulated and not any(s["verdict"].get("executable") for s in simulated):
        first = min(simulated, key=lambda s: s["verdict"].get("execution_time_s") or math.inf)
        reasons = first["verdict"].get("reasons") or ["(no reason recorded)"]
        return f"none of {len(simulated)} simulated seeds executable: {reasons[0]}"
    return "no seed was returned"


def _row(spec, settings: dict, record: dict | None, error: str | None, resumed: bool) -> dict:
    row: dict[str, Any] = {c: None for c in SUMMARY_COLUMNS}
    row.update(task=spec.name, source=spec.source, mode=settings["mode"], seeds=settings["seeds"])
    if error is not None:
        row.update(status="error", success=False, reason=error, resumed=False)
    elif record is None:
        row.update(status="pending")
    else:
        batch = record.get("batch", {})
        row.update(
            status=record["status"],
            success=record["status"] == "success",
            reason=failure_reason(record),
            planning_time_s=record.get("planning_time_s"),
            execution_time_s=record.get("execution_time_s"),
            path_length=record.get("path_length"),
            chunk_tasks=batch.get("chunk_tasks"),
            chunk_wall_s=batch.get("chunk_wall_s"),
            resumed=resumed,
            plan=f"{spec.name}/plan.json",
        )
    return row


def _stored(path: Path, key: str) -> dict | None:
    """A task's plan.json if it records the settings hash ``key`` (else None: plan it)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("batch", {}).get("key") != key:
        return None
    return record


def run_batch(
    tasks: Sequence[Any],
    out: str | os.PathLike,
    *,
    mode: str = "one-step",
    num_seeds: int = 16,
    key: int = 0,
    batch_size: int = 1,
    config=None,
    engine: LocalEngine | RayEngine | None = None,
    progress: BatchProgress | None = None,
) -> dict[str, Any]:
    """Plan every task (``task_file.TaskSpec``s, or task files, folders and patterns, read with
    ``task_file.read_tasks``) into ``out`` and return the summary (also ``out/summary.json``
    and ``out/summary.csv``); see the module docstring. ``mode``, ``num_seeds`` and ``key`` are
    the defaults of tasks that do not set them; ``config`` the planner's settings
    (``PlanConfig``); ``engine``: ``LocalEngine()`` (default) or ``RayEngine(...)``.
    ``TaskFileError`` (before any planning) for bad task files."""
    from .config import PlanConfig
    from .experiments import config_record, write_csv_atomic
    from .plan_file import write_plan
    from .results import portable_path, run_metadata, write_json_atomic
    from .task_file import TaskFileError, TaskSpec, build_scene, read_tasks

    choose("mode", mode, MODES)
    for name, value in (("num_seeds", num_seeds), ("batch_size", batch_size)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ConfigurationError(f"{name} must be a positive integer; got {value!r}")
    if not isinstance(key, int) or key < 0:
        raise ConfigurationError(f"key must be a non-negative integer; got {key!r}")
    specs = list(tasks) if all(isinstance(t, TaskSpec) for t in tasks) else read_tasks(tasks)
    if not specs:
        raise ConfigurationError("no tasks to plan")
    config = config or PlanConfig()
    engine = engine or LocalEngine()
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    progress = progress or BatchProgress(len(specs), quiet=True)
    planner_record = config_record(config)
    settings = []
    for spec in specs:
        s = spec.settings(mode, num_seeds, key)
        s["planner"] = planner_record
        settings.append(s)
    keys = [settings_key(s) for s in settings]
    records: dict[str, dict | None] = {}
    resumed: set[str] = set()
    for spec, k in zip(specs, keys, strict=True):
        records[spec.name] = _stored(out / spec.name / "plan.json", k)
        if records[spec.name] is not None:
            resumed.add(spec.name)
    errors: dict[str, str] = {}
    meta = run_metadata()
    started = time.perf_counter()

    def summary(complete: bool) -> dict[str, Any]:
        rows = [
            _row(spec, s, records.get(spec.name), errors.get(spec.name), spec.name in resumed)
            for spec, s in zip(specs, settings, strict=True)
        ]
        wall = time.perf_counter() - started
        planned = sum(r["status"] != "pending" and not r["resumed"] for r in rows)
        counts = {status: sum(r["status"] == status for r in rows) for status in STATUSES}
        result = {
            "meta": meta,
            "out": portable_path(str(out)),
            "options": {
                "mode": mode,
                "seeds": num_seeds,
                "key": key,
                "batch_size": batch_size,
                **engine.describe(),
                "planner": planner_record,
            },
            "complete": complete and counts["pending"] == 0,
            "counts": {"tasks": len(rows), **counts, "resumed": len(resumed)},
            "run": {
                "wall_time_s": wall,
                "planned": planned,
                "tasks_per_s": planned / wall if planned and wall > 0 else None,
            },
            "columns": {
                "planning_time_s": "as the plan records it: from the start of the task's "
                "preparation until its candidates were verified; tasks of a chunk share one "
                "solve (chunk_wall_s: the whole chunk's time)",
                "execution_time_s": "the returned seed's simulated execution (empty without "
                "simulation)",
                "path_length": "the returned seed's joint-space path length [m + rad]",
            },
            "tasks": rows,
        }
        write_json_atomic(out / "summary.json", result)
        write_csv_atomic(out / "summary.csv", rows, SUMMARY_COLUMNS, meta)
        return result

    todo = [i for i, spec in enumerate(specs) if spec.name not in resumed]
    progress.resumed(len(resumed), sum(records[n]["status"] == "success" for n in resumed))
    # every task's scene before any planning: bad names fail the run here, with all problems;
    # the first PREPARED scenes are kept for the planning (about 1 MB each)
    prepared: dict[str, Any] = {}
    problems: list[str] = []
    items = []
    for i in todo:
        spec, s = specs[i], settings[i]
        try:
            scene = build_scene(spec, _SCENES)
        except TaskFileError as err:
            problems += err.problems
            continue
        try:
            group = structure_key(scene, s["mode"], s["seeds"], s["key"], config.problem)
        except Exception as err:  # the scene cannot be planned: this task fails
            errors[spec.name] = _message(err)
            continue
        if len(prepared) < PREPARED:
            prepared[spec.name] = scene
        items.append((spec, s, keys[i], group))
    if problems:
        raise TaskFileError(problems)
    if errors:
        progress.finished([False] * len(errors))
    chunks = make_chunks(items, batch_size)
    command = meta["command"]
    stream = engine.run(chunks, config, out, prepared, progress)
    try:
        summary(False)
        for _chunk, results in stream:
            for result in results:
                if result.record is None:
                    errors[result.name] = result.error or "no result"
                    continue
                record = result.record
                record["meta"] = {**record.get("meta", {}), "command": command}
                write_plan(out / result.name / "plan.json", record)
                records[result.name] = record
                errors.pop(result.name, None)
            progress.finished(
                [r.record is not None and r.record["status"] == "success" for r in results]
            )
            summary(False)
    finally:
        stream.close()
        final = summary(True)
        progress.close()
    return final


# =============================================================================== the command


def add_batch_command(sub, command) -> Any:
    """Add ``jaxplan batch`` to the command line's subparsers ``sub``; ``command`` makes a
    subcommand (``command_line.add_command(sub, name, help, description, examples)``). Imports
    nothing heavy: the command's function imports the planner when it runs."""
    parser = command(
        sub, "batch", "plan many task files (in one process or on Ray) into DIR, with a summary",
        "Plan every task of the task files (JSON or YAML: one task a file; JSONL: one a line; "
        "folders of them; glob patterns), tasks of the same structure together (one compiled "
        "plan_many call per chunk of --batch-size tasks). Every field is checked before any "
        "planning. Writes DIR/<task>/plan.json for each task and DIR/summary.json and "
        "DIR/summary.csv (task, mode, success, reason of a failure, planning and execution "
        "time, path length). Started again it resumes: a task whose plan.json records the same "
        "settings is not planned again. A task that raises fails with its message; the run "
        "goes on. Exit status 0 when every task has a plan, 1 when some failed. Task format: "
        "jaxplan/task_file.py and jaxplan/schemas/task.schema.json.",
        ["jaxplan batch tasks/*.json --out results/batch_run",
         "jaxplan batch tasks.jsonl --out runs/b --seeds 64 --no-simulate --device gpu",
         "jaxplan batch tasks/ --out runs/b --ray local --workers 2",
         "jaxplan batch tasks/ --out runs/b --ray auto   # a cluster started with ray start"],
    )  # fmt: skip
    parser.add_argument(
        "tasks",
        nargs="+",
        metavar="TASKS",
        help="task files (.json, .yaml, .yml, .jsonl), folders of them, or glob patterns",
    )
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (plan files and summary)"
    )
    parser.add_argument(
        "--mode", default="one-step", choices=MODES, help="planning mode of tasks without one"
    )
    parser.add_argument(
        "--seeds", type=int, default=16, metavar="N", help="seeds per plan of tasks without one"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="planner random seed (key) of tasks without one"
    )
    parser.add_argument(
        "--batch-size",
        type=int,
        default=1,
        metavar="N",
        help="tasks of one structure planned together in one compiled call (a call runs until "
        "its slowest task's seeds stop: 16 a call was slower than 1 on the CPU measured)",
    )
    parser.add_argument(
        "--no-simulate",
        action="store_true",
        help="skip the simulated execution: return the cheapest verified seed",
    )
    device_option(parser)
    backend_option(parser)
    parser.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="plan on Ray (pip install -e '.[cluster]'): auto (the running cluster), local "
        "(start Ray here) or a cluster address; default: in this process",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="with --ray: planner actors (default: the cluster's CPUs over --worker-cpus)",
    )
    parser.add_argument(
        "--worker-cpus", type=float, default=1.0, metavar="C", help="with --ray: CPUs per actor"
    )
    parser.add_argument(
        "--worker-gpus",
        type=float,
        default=None,
        metavar="G",
        help="with --ray: GPUs per actor (a fraction shares one; default: 1 with --device gpu, "
        "else 0)",
    )
    cache_option(parser)
    loud = parser.add_mutually_exclusive_group()
    loud.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    loud.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="one progress line per finished chunk, also when the output is not a terminal",
    )
    parser.set_defaults(
        func=batch_command,
        interrupted="every finished task's plan.json is kept (no partial file) and the summary "
        "says which are pending; rerun the same command to resume",
    )
    return parser


def batch_command(args) -> int:
    """``jaxplan batch``: the command's function (``args`` from ``add_batch_command``)."""
    import importlib.util

    from .task_file import read_tasks

    for option in ("seeds", "batch_size"):
        if getattr(args, option) < 1:
            name = option.replace("_", "-")
            raise ConfigurationError(f"--{name} must be at least 1; got {getattr(args, option)}")
    if args.seed < 0:
        raise ConfigurationError(f"--seed must not be negative; got {args.seed}")
    ray_options = args.workers is not None or args.worker_gpus is not None
    if args.ray is None and ray_options:
        raise ConfigurationError("--workers and --worker-gpus need --ray")
    if args.ray is not None and importlib.util.find_spec("ray") is None:
        raise ConfigurationError(
            "--ray needs Ray, which is not installed: pip install -e '.[cluster]' (or pip "
            "install 'ray[default]')"
        )
    out = writable_folder(args.out)
    specs = read_tasks(args.tasks)
    # on Ray the driver only checks and groups the tasks (host work): its JAX stays on the
    # CPU, and the GPUs are the actors'
    select_device("cpu" if args.ray is not None else args.device)
    enable_caching(args)
    from .config import PlanConfig

    config = PlanConfig().replace(simulate=not args.no_simulate, backend=args.backend)
    engine: LocalEngine | RayEngine = LocalEngine()
    if args.ray is not None:
        engine = RayEngine(
            args.ray, args.workers, args.worker_cpus, args.worker_gpus, device=args.device
        )
    progress = BatchProgress(len(specs), verbose=args.verbose, quiet=args.quiet)
    try:
        summary = run_batch(
            specs, out, mode=args.mode, num_seeds=args.seeds, key=args.seed,
            batch_size=args.batch_size, config=config, engine=engine, progress=progress,
        )  # fmt: skip
    finally:
        progress.close()
    counts, run = summary["counts"], summary["run"]
    rate = run["tasks_per_s"]
    print(
        f"{counts['tasks']} tasks: {counts['success']} success, {counts['infeasible']} "
        f"infeasible, {counts['error']} error; {run['planned']} planned in "
        f"{run['wall_time_s']:.1f} s"
        + (f" ({rate:.2f} tasks/s)" if rate else "")
        + f", {counts['resumed']} resumed"
    )
    for row in summary["tasks"]:
        if row["status"] == "error":
            print(f"  {row['task']} ({row['source']}): {row['reason']}")
    print(f"  -> {out / 'summary.json'}, {out / 'summary.csv'}")
    return 0 if counts["success"] == counts["tasks"] else 1
