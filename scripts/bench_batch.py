"""Throughput of ``jaxplan batch``: tasks per second over randomised tasks, one process against
the naive loop of ``jaxplan plan`` calls (one process per task), and the Ray engine on local
workers, all in the same run and on the same device.

- Tasks: ``--tasks`` randomised tasks (``jaxplan.random_scene(first_task + i)``: the object's
  pose on the table, the shelf's position), written as one JSONL task file
  (``jaxplan.task_file.task_record``).
- Batch: one ``jaxplan batch TASKS.jsonl`` process, run as ``python -m jaxplan.cli batch``
  (``--batch-size`` tasks per compiled ``plan_many`` call); its tasks per second are the tasks
  over the process's wall time, start, imports and compilation included (the summary's own planning rate is recorded beside it).
- Loop: ``jaxplan plan --scene TASK.xml`` in a fresh process per task, for the first
  ``--loop-tasks`` tasks (each task's scene written as a standalone MJCF file with
  ``mujoco.MjSpec.to_xml``: `jaxplan plan` takes a scene file). Its tasks per second are the
  tasks over the processes' summed wall time; ``extrapolated_wall_s`` is the first process
  plus ``tasks - 1`` times the median of the others, labelled as an extrapolation (a loop over
  every task would take hours on a CPU).
- Ray: the batch on ``--ray-workers`` local Ray workers (``--ray local``), when Ray is installed.

Each part starts from an empty persistent compilation cache of its own (the loop's later
processes read what its first one wrote, as a user's loop would). Simulation is off unless
``--simulate``. Run from the repository root::

    python scripts/bench_batch.py --tasks 200 --loop-tasks 5 --out results/bench_batch_cpu.json
    python scripts/bench_batch.py --device gpu --seeds 64 --batch-size 50 --parts batch loop \\
        --out results/bench_batch_gpu.json
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PARTS = ("batch", "loop", "ray")
GOALS = {
    "cpu_speedup_over_loop": 10.0,
    "gpu_tasks_per_s_at_64_seeds_no_simulation": 20.0,
}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=200, help="randomised tasks")
    parser.add_argument("--first-task", type=int, default=0, help="seed of the first task")
    parser.add_argument("--loop-tasks", type=int, default=5, help="tasks of the per-process loop")
    parser.add_argument("--seeds", type=int, default=16, help="seeds per plan")
    parser.add_argument("--batch-size", type=int, default=16, help="tasks per compiled call")
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    parser.add_argument("--simulate", action="store_true", help="simulate the candidates too")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    parser.add_argument("--ray-workers", type=int, default=2, help="local Ray workers")
    parser.add_argument(
        "--ray-worker-gpus", type=float, default=None, help="GPUs per Ray worker (gpu device)"
    )
    parser.add_argument("--timeout", type=float, default=7200, help="per process [s]")
    parser.add_argument("--out", type=Path, default=Path("results/bench_batch_cpu.json"))
    parser.add_argument("--keep", type=Path, default=None, help="keep the work folder here")
    return parser.parse_args(argv)


def scene_xml(scene, base, path: Path) -> Path:
    """The scene as a standalone MJCF file: the file of ``base`` with the bodies and sites that
    moved in ``scene`` and its start state (``MjSpec.to_xml``)."""
    import mujoco
    import numpy as np

    spec = mujoco.MjSpec.from_file(str(scene.path))
    model, ref = scene.model, base.model
    for b in range(1, model.nbody):
        if not (
            np.array_equal(model.body_pos[b], ref.body_pos[b])
            and np.array_equal(model.body_quat[b], ref.body_quat[b])
        ):
            body = spec.body(model.body(b).name)
            body.pos, body.quat = model.body_pos[b], model.body_quat[b]
    for s in range(model.nsite):
        if not (
            np.array_equal(model.site_pos[s], ref.site_pos[s])
            and np.array_equal(model.site_quat[s], ref.site_quat[s])
        ):
            site = spec.site(model.site(s).name)
            site.pos, site.quat = model.site_pos[s], model.site_quat[s]
    spec.key("start").qpos = scene.qpos_start
    path.write_text(spec.to_xml(), encoding="utf-8")
    return path


PLATFORMS = os.environ.get("JAX_PLATFORMS")
"""The user's JAX_PLATFORMS: the measured processes get it; this one runs JAX on the CPU (it
only writes the tasks), so that it holds no GPU memory while they run."""


def _env(cache: Path) -> dict[str, str]:
    env = {**os.environ, "JAXPLAN_CACHE_DIR": str(cache)}
    env.pop("JAXPLAN_NO_CACHE", None)
    env.pop("JAX_PLATFORMS", None)
    if PLATFORMS is not None:
        env["JAX_PLATFORMS"] = PLATFORMS
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _run(command: list[str], cache: Path, timeout: float) -> tuple[float, int, str]:
    start = time.perf_counter()
    done = subprocess.run(
        command, cwd=ROOT, env=_env(cache), capture_output=True, text=True, timeout=timeout
    )
    wall = time.perf_counter() - start
    return wall, done.returncode, (done.stdout + done.stderr)[-2000:]


def _shown(command: list[str], work: Path) -> str:
    """A command as recorded: the work folder as WORK, the interpreter as python."""
    text = " ".join(command).replace(str(work), "WORK").replace(sys.executable, "python")
    return text.replace("python -m jaxplan.cli ", "jaxplan ")


def run_batch(args, work: Path, tasks: Path, name: str, extra: list[str]) -> dict:
    out = work / name
    command = [
        sys.executable, "-m", "jaxplan.cli", "batch", str(tasks), "--out", str(out),
        "--seeds", str(args.seeds), "--batch-size", str(args.batch_size),
        "--device", args.device, "-q", *extra,
    ]  # fmt: skip
    if not args.simulate:
        command.append("--no-simulate")
    wall, code, tail = _run(command, work / f"cache_{name}", args.timeout)
    if code not in (0, 1):
        raise RuntimeError(f"{name} failed ({code}): {tail}")
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["tasks"]
    walls: dict[float, int] = {}  # chunk -> tasks (its rows share its wall time)
    for r in rows:
        if r["chunk_wall_s"] is not None:
            walls[r["chunk_wall_s"]] = walls.get(r["chunk_wall_s"], 0) + 1
    chunks = [{"wall_s": w, "tasks": n} for w, n in walls.items()]
    later = chunks[1:] if name != "ray" else []  # Ray plans chunks side by side
    steady = sum(c["tasks"] for c in later) / sum(c["wall_s"] for c in later) if later else None
    return {
        "command": _shown(command, work),
        "wall_s": wall,
        "tasks_per_s": len(rows) / wall,
        "success": sum(bool(r["success"]) for r in rows),
        "tasks": len(rows),
        "errors": sum(r["status"] == "error" for r in rows),
        "summary_run": summary["run"],
        "chunks": chunks,
        "steady_tasks_per_s": steady,
        "steady": "tasks over the wall time of the chunks after the first (whose time holds "
        "the compilation); one process only",
        "summary_options": {k: v for k, v in summary["options"].items() if k != "planner"},
        "device": summary["meta"]["device"],
    }


def run_loop(args, work: Path, scenes, base) -> dict:
    walls, successes, commands = [], 0, []
    cache = work / "cache_loop"
    for i, scene in enumerate(scenes):
        xml = scene_xml(scene, base, work / f"loop_{i}.xml")
        command = [
            sys.executable, "-m", "jaxplan.cli", "plan", "--scene", str(xml), "--seeds",
            str(args.seeds), "--device", args.device, "--out", str(work / f"loop_{i}"), "-q",
        ]  # fmt: skip
        if not args.simulate:
            command.append("--no-simulate")
        wall, code, tail = _run(command, cache, args.timeout)
        if code not in (0, 1):
            raise RuntimeError(f"jaxplan plan failed ({code}): {tail}")
        walls.append(wall)
        successes += code == 0
        commands.append(_shown(command, work))
        print(f"  loop task {i}: {wall:.1f} s", file=sys.stderr, flush=True)
    later = walls[1:] or walls
    extrapolated = walls[0] + (args.tasks - 1) * statistics.median(later)
    return {
        "command": commands[0].replace("loop_0", "loop_I"),
        "tasks": len(walls),
        "wall_s": walls,
        "tasks_per_s": len(walls) / sum(walls),
        "first_process_s": walls[0],
        "median_later_process_s": statistics.median(later),
        "success": successes,
        "extrapolated_wall_s": extrapolated,
        "extrapolated_tasks_per_s": args.tasks / extrapolated,
        "extrapolation": f"first process + {args.tasks - 1} x the median of the later ones "
        f"(measured: {len(walls)} of {args.tasks} tasks)",
    }


def main() -> None:
    args = parse_args()
    os.environ["JAX_PLATFORMS"] = "cpu"
    sys.path.insert(0, str(ROOT))
    import jaxplan
    from jaxplan.results import run_metadata, write_json_atomic
    from jaxplan.task_file import task_record, write_tasks

    work = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        base = jaxplan.default_scene()
        seeds = range(args.first_task, args.first_task + args.tasks)
        scenes = [jaxplan.random_scene(i, base) for i in seeds]
        tasks = write_tasks(
            work / "tasks.jsonl",
            [task_record(s, name=f"task{i}") for i, s in zip(seeds, scenes, strict=True)],
        )
        payload = {
            "meta": run_metadata(),
            "settings": {
                "tasks": args.tasks,
                "first_task": args.first_task,
                "seeds": args.seeds,
                "batch_size": args.batch_size,
                "device": args.device,
                "simulate": args.simulate,
                "loop_tasks": args.loop_tasks,
                "ray_workers": args.ray_workers,
                "generator": "jaxplan.random_scene",
            },
            "goals": GOALS,
        }
        if "batch" in args.parts:
            print("batch ...", file=sys.stderr, flush=True)
            payload["batch"] = run_batch(args, work, tasks, "batch", [])
            print(f"  {payload['batch']['tasks_per_s']:.3f} tasks/s", file=sys.stderr)
        if "loop" in args.parts and args.loop_tasks > 0:
            print("loop ...", file=sys.stderr, flush=True)
            payload["loop"] = run_loop(args, work, scenes[: args.loop_tasks], base)
        if "ray" in args.parts and args.ray_workers > 0:
            if importlib.util.find_spec("ray") is None:
                payload["ray"] = {"skipped": "Ray is not installed (pip install -e '.[cluster]')"}
            else:
                print("ray ...", file=sys.stderr, flush=True)
                extra = ["--ray", "local", "--workers", str(args.ray_workers)]
                if args.ray_worker_gpus is not None:
                    extra += ["--worker-gpus", str(args.ray_worker_gpus)]
                payload["ray"] = run_batch(args, work, tasks, "ray", extra)
        if "batch" in payload and "loop" in payload:
            payload["speedup_over_loop"] = (
                payload["batch"]["tasks_per_s"] / payload["loop"]["tasks_per_s"]
            )
        if "ray" in payload and "tasks_per_s" in payload.get("ray", {}) and "batch" in payload:
            payload["ray_over_batch"] = (
                payload["ray"]["tasks_per_s"] / payload["batch"]["tasks_per_s"]
            )
        write_json_atomic(args.out, payload)
        print(json.dumps({k: v for k, v in payload.items() if k != "meta"}, indent=2))
        print(f"-> {args.out}", file=sys.stderr)
    finally:
        if args.keep is not None:
            shutil.copytree(work, args.keep, dirs_exist_ok=True)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
