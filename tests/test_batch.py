"""``jaxplan batch``: task files planned in chunks through ``plan_many``, plan files and
summaries, resumption, one task's exception as that task's failure, the progress bar (the Ray
engine: ``tests/test_batch_ray.py``).

Every plan here has 2 seeds and no simulation, and every chunk 2 tasks, so that the solver
compiles for one shape only (``tests/batch_tasks.py``)."""

import io
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from batch_tasks import (
    BATCH,
    CONFIG,
    OPTIONS,
    SEEDS,
    assert_same_plans,
    batch_command,
    batch_parser,
    plan_first_tasks,
    read_plan,
    write_random_tasks,
)

from jaxplan import pipeline, plan_file
from jaxplan.batch import (
    SUMMARY_COLUMNS,
    BatchProgress,
    failure_reason,
    make_chunks,
    run_batch,
    structure_key,
)
from jaxplan.config import ProblemConfig
from jaxplan.experiments import read_csv
from jaxplan.pipeline import plan_many
from jaxplan.scenarios import random_scene
from jaxplan.task import resolve_task
from jaxplan.task_file import TaskFileError, build_scene, read_tasks, task_record, write_tasks


@pytest.fixture(scope="module")
def first_run(tmp_path_factory, scene):
    """``plan_first_tasks``: four tasks in two chunks, planned through the command."""
    return plan_first_tasks(tmp_path_factory.mktemp("batch"), scene)


def test_the_batch_writes_every_plan_and_the_summaries(first_run):
    _, out, code = first_run
    assert code == 1  # a task failed
    summary = json.loads((out / "summary.json").read_text())
    rows = {r["task"]: r for r in summary["tasks"]}
    assert list(rows) == ["r1", "r2", "r4", "unplaceable"]
    assert summary["complete"] and summary["counts"]["error"] == 1
    assert summary["counts"]["tasks"] == 4 and summary["counts"]["resumed"] == 0
    bad = rows["unplaceable"]
    assert bad["status"] == "error" and not bad["success"]
    assert "SceneError" in bad["reason"] and "inside obstacle 'table_top'" in bad["reason"]
    assert not (out / "unplaceable").exists()
    for name in ("r1", "r2", "r4"):
        record = read_plan(out, name)
        plan_file.validate(record)  # the plan file's own schema
        row = rows[name]
        assert row["status"] == record["status"] and row["mode"] == "one-step"
        assert row["seeds"] == SEEDS == record["num_seeds"]
        assert row["plan"] == f"{name}/plan.json"
        assert row["planning_time_s"] == record["planning_time_s"] > 0
        assert record["batch"]["task"] == name
        assert record["batch"]["chunk_size"] == BATCH
        if record["status"] == "success":
            assert row["success"] and row["reason"] is None
            steps = np.diff(np.array(record["waypoints"]), axis=0)
            assert row["path_length"] == pytest.approx(np.sum(np.linalg.norm(steps, axis=1)))
        else:
            assert row["reason"] == failure_reason(record) and row["reason"]
            assert row["path_length"] is None
        assert row["execution_time_s"] is None  # no simulation
    assert rows["r4"]["chunk_tasks"] == 1 and rows["r1"]["chunk_tasks"] == 2
    assert sum(rows[n]["success"] for n in ("r1", "r2", "r4")) >= 1, rows
    meta, csv_rows = read_csv(out / "summary.csv")
    assert meta["jaxplan_revision"] and list(csv_rows[0]) == list(SUMMARY_COLUMNS)
    assert [r["task"] for r in csv_rows] == list(rows)
    assert [r["status"] for r in csv_rows] == [r["status"] for r in rows.values()]
    assert not list(out.rglob("*.tmp"))


def test_the_batch_plans_what_plan_many_plans(first_run, scene):
    """The task files rebuild the randomised scenes, and a chunk is one plan_many call: the
    first chunk's plans are those of plan_many on the scenes themselves."""
    _, out, _ = first_run
    direct = plan_many([random_scene(i, scene) for i in (1, 2)], num_seeds=SEEDS, config=CONFIG)
    for i, plan in zip((1, 2), direct, strict=True):
        record = plan_file.plan_record(plan, random_scene(i, scene), out / f"r{i}")
        assert_same_plans(read_plan(out, f"r{i}"), record, atol=1e-12)


def test_a_rerun_plans_nothing_done_and_a_changed_task_again(first_run, tmp_path, scene):
    tasks_0, out_0, _ = first_run
    tasks, out = tmp_path / "tasks", tmp_path / "out"
    shutil.copytree(tasks_0, tasks)
    shutil.copytree(out_0, out)
    before = {n: (out / n / "plan.json").read_bytes() for n in ("r1", "r2", "r4")}
    assert batch_command(tasks, "--out", out, *OPTIONS) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"]["resumed"] == 3
    assert summary["run"]["planned"] == 1  # only the failed task is tried again
    assert all(r["resumed"] for r in summary["tasks"] if r["task"] != "unplaceable")
    assert before == {n: (out / n / "plan.json").read_bytes() for n in before}
    # r2 and r4 get another key: planned again (together: same structure), r1 is kept
    records = [json.loads(line) for line in (tasks / "random.jsonl").read_text().splitlines()]
    for record in records[1:]:
        record["key"] = 5
    write_tasks(tasks / "random.jsonl", records)
    batch_command(tasks, "--out", out, *OPTIONS)
    summary = json.loads((out / "summary.json").read_text())
    rows = {r["task"]: r for r in summary["tasks"]}
    assert rows["r1"]["resumed"] and not rows["r2"]["resumed"] and not rows["r4"]["resumed"]
    assert (out / "r1" / "plan.json").read_bytes() == before["r1"]
    for name in ("r2", "r4"):
        record = read_plan(out, name)
        assert record["batch"]["settings"]["key"] == 5 and record["batch"]["chunk_tasks"] == 2


class _InterruptAtSecondSolve(BatchProgress):
    def __call__(self, phase, message=""):
        super().__call__(phase, message)
        self.solves = getattr(self, "solves", 0) + (phase == "solve")
        if self.solves == 2:
            raise KeyboardInterrupt


def test_an_interrupted_run_keeps_what_is_done_and_resumes(tmp_path, scene):
    specs = read_tasks([write_random_tasks(tmp_path, (4, 5, 6, 7), scene)])
    out = tmp_path / "out"
    options = dict(num_seeds=SEEDS, batch_size=BATCH, config=CONFIG)
    with pytest.raises(KeyboardInterrupt):
        run_batch(specs, out, progress=_InterruptAtSecondSolve(len(specs), quiet=True), **options)
    assert (out / "r4" / "plan.json").is_file() and (out / "r5" / "plan.json").is_file()
    assert not (out / "r6").exists() and not (out / "r7").exists()
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]  # no temporary file
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and summary["counts"]["pending"] == 2
    assert [r["status"] == "pending" for r in summary["tasks"]] == [False, False, True, True]
    kept = {n: (out / n / "plan.json").read_bytes() for n in ("r4", "r5")}
    summary = run_batch(specs, out, **options)
    assert summary["complete"] and summary["counts"]["resumed"] == 2
    assert summary["run"]["planned"] == 2
    assert kept == {n: (out / n / "plan.json").read_bytes() for n in kept}


def test_an_exception_is_the_failure_of_its_task_only(tmp_path, scene, monkeypatch, first_run):
    """A planner that raises for one task: the chunk is planned again task by task, the
    others get their plans, the raising task its message."""
    marked = task_record(random_scene(1, scene), name="raises")
    marked["start"] = {"base_x": 0.0123}
    path = write_tasks(
        tmp_path / "t.jsonl", [task_record(random_scene(1, scene), name="r1"), marked]
    )
    real = pipeline.plan_many

    def planner(scenes, *args, **kwargs):
        if any(s.q_start[0] == 0.0123 for s in scenes):
            raise RuntimeError("boom from the test's planner")
        return real(scenes, *args, **kwargs)

    monkeypatch.setattr(pipeline, "plan_many", planner)
    out = tmp_path / "out"
    summary = run_batch(read_tasks([path]), out, num_seeds=SEEDS, batch_size=BATCH, config=CONFIG)
    rows = {r["task"]: r for r in summary["tasks"]}
    assert rows["raises"]["status"] == "error"
    assert rows["raises"]["reason"] == "RuntimeError: boom from the test's planner"
    assert not (out / "raises").exists()
    assert rows["r1"]["status"] in ("success", "infeasible")
    assert_same_plans(
        read_plan(out, "r1"), read_plan(first_run[1], "r1"), atol=1e-6
    )  # its chunk-mate differs


def test_bad_task_files_fail_before_any_planning(tmp_path, monkeypatch):
    def planner(*args, **kwargs):
        raise AssertionError("planning started")

    monkeypatch.setattr(pipeline, "plan_many", planner)
    (tmp_path / "good.json").write_text('{"schema_version": 1}')
    (tmp_path / "bad.json").write_text('{"schema_version": 1, "mode": "onestep"}')
    with pytest.raises(TaskFileError, match=r"bad\.json: field 'mode' is 'onestep'; valid choices"):
        batch_command(tmp_path, "--out", tmp_path / "out", *OPTIONS)
    (tmp_path / "bad.json").write_text('{"schema_version": 1, "pick_object": "cup"}')
    with pytest.raises(TaskFileError, match="'pick_object' is 'cup'; valid choices"):
        batch_command(tmp_path, "--out", tmp_path / "out", *OPTIONS)
    assert not list((tmp_path / "out").glob("*/plan.json"))


def _extra_obstacle_scene(tmp_path) -> str:
    """The built-in scene with one more box on the floor (the robot included by absolute path)."""
    from jaxplan.assets import default_scene_xml, hsr_xml

    text = default_scene_xml().read_text()
    text = text.replace('file="../hsr/hsr.xml"', f'file="{hsr_xml()}"')
    box = '<body name="crate" pos="-0.8 -0.8 0.1"><geom type="box" size="0.1 0.1 0.1"/></body>'
    path = tmp_path / "extra.xml"
    path.write_text(text.replace("</worldbody>", box + "</worldbody>"))
    return path.name


def test_tasks_are_grouped_by_structure_and_chunked(tmp_path, scene):
    extra = _extra_obstacle_scene(tmp_path)
    records = [
        {"schema_version": 1, "name": "default"},
        task_record(random_scene(1, scene), name="random"),
        {"schema_version": 1, "name": "more_seeds", "seeds": 3},
        {"schema_version": 1, "name": "two_step", "mode": "two-step"},
        {"schema_version": 1, "name": "extra", "scene": extra},
    ]
    specs = read_tasks([write_tasks(tmp_path / "t.jsonl", records)])
    keys = {}
    for spec in specs:
        s = spec.settings("one-step", SEEDS, 0)
        keys[spec.name] = structure_key(build_scene(spec, {}), s["mode"], s["seeds"], 0)
    grasps = [len(resolve_task(build_scene(spec, {})).grasps) for spec in specs[:2]]
    assert grasps == [6, 8]  # planned together all the same: the seeds' problems stack
    assert keys["default"] == keys["random"]
    # one more obstacle (19) in the same 24 slots as the default scene's 18: one program
    assert len(resolve_task(build_scene(specs[-1], {})).obstacles) == 19
    assert keys["extra"] == keys["default"]
    assert len({keys[n] for n in ("default", "more_seeds", "two_step")}) == 3
    exact = ProblemConfig(obstacle_slots=18)  # 18 slots: 19 obstacles need 36
    assert structure_key(build_scene(specs[-1], {}), "one-step", SEEDS, 0, exact) != structure_key(
        build_scene(specs[0], {}), "one-step", SEEDS, 0, exact
    )

    items = [(f"a{i}", {"mode": "one-step", "seeds": 2, "key": 0}, "k", "A") for i in range(5)]
    items.insert(2, ("b0", {"mode": "two-step", "seeds": 2, "key": 0}, "k", "B"))
    chunks = make_chunks(items, 2)
    assert [list(c.tasks) for c in chunks] == [["a0", "a1"], ["a2", "a3"], ["a4"], ["b0"]]
    assert [c.size for c in chunks] == [2, 2, 2, 1]  # one shape per group
    assert chunks[-1].mode == "two-step"
    assert [c.size for c in make_chunks(items[:2], 16)] == [2]


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_the_progress_bar_draws_on_a_terminal_and_stays_quiet_off_it():
    shown = _Terminal()
    bar = BatchProgress(5, stream=shown)
    bar.resumed(1, 1)
    bar("solve", "4 seeds x 10 waypoints")
    assert "1/5 tasks, 1 successes, ? tasks/s, ? left | solve: 4 seeds" in shown.getvalue()
    bar.finished([True, False])
    line = shown.getvalue().rsplit("\r", 1)[-1]
    assert "3/5 tasks, 2 successes" in line and "tasks/s" in line and "left" in line
    assert "?" not in line
    bar.close()
    assert shown.getvalue().endswith("\n")
    for quiet in (io.StringIO(), _Terminal()):
        bar = BatchProgress(5, stream=quiet, quiet=isinstance(quiet, _Terminal))
        bar("solve", "x")
        bar.finished([True])
        bar.close()
        assert quiet.getvalue() == ""
    log = io.StringIO()
    bar = BatchProgress(3, stream=log, verbose=True)
    bar("solve", "x")
    bar.finished([True])
    bar.finished([False, False])
    assert len(log.getvalue().splitlines()) == 2 and "3/3 tasks, 1 successes" in log.getvalue()


def test_the_command_help_imports_nothing_heavy():
    code = (
        "import argparse, contextlib, io, sys\n"
        "from jaxplan.batch import add_batch_command\n"
        "from jaxplan.command_line import add_command\n"
        "parser = argparse.ArgumentParser(prog='jaxplan')\n"
        "add_batch_command(parser.add_subparsers(dest='command'), add_command)\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):\n"
        "    parser.parse_args(['batch', '--help'])\n"
        "print(out.getvalue())\n"
        "print(sorted(m for m in ('jax', 'mujoco', 'jaxplan.pipeline', 'ray') if m in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("[]")
    for text in ("examples:", "--batch-size N", "(default: 16)", "--ray ADDRESS", "--out DIR"):
        assert text in result.stdout, text
    parsed = batch_parser().parse_args(["batch", "t.jsonl", "--out", "o"])
    assert parsed.func is not None and "resume" in parsed.interrupted
