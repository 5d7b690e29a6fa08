"""What the batch command's tests share (``tests/test_batch.py``, ``tests/test_batch_ray.py``):
their plan settings, the command run as its function, randomised task files, and the first
run's tasks: every plan has 2 seeds and no simulation, and every chunk 2 tasks, so that the
solver compiles for one shape only."""

import argparse
import json

import numpy as np

from jaxplan.batch import add_batch_command
from jaxplan.command_line import add_command
from jaxplan.config import PlanConfig
from jaxplan.scenarios import random_scene
from jaxplan.task_file import task_record, write_tasks

SEEDS, BATCH = 2, 2
CONFIG = PlanConfig().replace(simulate=False)
OPTIONS = ["--seeds", str(SEEDS), "--no-simulate", "--batch-size", str(BATCH), "-q"]
INSIDE_THE_TABLE = [0.85, 0.0, 0.385]  # the table top spans z 0.37-0.40 about x 0.85


def batch_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxplan")
    add_batch_command(parser.add_subparsers(dest="command", required=True), add_command)
    return parser


def batch_command(*args: str) -> int:
    """``jaxplan batch ARGS...`` through the command's function: its exit status."""
    parsed = batch_parser().parse_args(["batch", *map(str, args)])
    return parsed.func(parsed)


def write_random_tasks(folder, seeds, scene, name="random.jsonl", **settings):
    records = [task_record(random_scene(i, scene), name=f"r{i}", **settings) for i in seeds]
    return write_tasks(folder / name, records)


def read_plan(out, name) -> dict:
    return json.loads((out / name / "plan.json").read_text())


def assert_same_plans(a: dict, b: dict, atol: float = 0.0) -> None:
    assert a["status"] == b["status"] and a["best_seed"] == b["best_seed"]
    assert [s["status"] for s in a["seeds"]] == [s["status"] for s in b["seeds"]]
    np.testing.assert_allclose(
        np.array([s["waypoints"] for s in a["seeds"]], dtype=float),
        np.array([s["waypoints"] for s in b["seeds"]], dtype=float),
        atol=atol,
        rtol=0,
    )


def plan_first_tasks(folder, scene):
    """Three randomised tasks and one whose place target lies inside the table (chunks
    [r1, r2] and [r4, unplaceable]: r4 and a copy) in ``folder/tasks``, planned through the
    command's function into ``folder/out``: (tasks, out, exit status)."""
    tasks = folder / "tasks"
    tasks.mkdir()
    write_random_tasks(tasks, (1, 2, 4), scene)
    write_tasks(
        tasks / "unplaceable.json",
        [{"schema_version": 1, "place_target": {"position": INSIDE_THE_TABLE}}],
    )
    out = folder / "out"
    code = batch_command(tasks, "--out", out, *OPTIONS)
    return tasks, out, code
