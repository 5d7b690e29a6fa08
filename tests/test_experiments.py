"""Sweeps and the paper experiment: resuming after an interruption gives the totals of an
uninterrupted run, every output is written atomically with the run metadata, the aggregates are
the statistics of the stored trials, the axes set the planner settings they name, and bad
arguments are refused with the valid choices.

The planner is a deterministic stand-in (``FakePlanner``): a real plan costs about 90 s cold on the
2-core development CPU, most of it compilation, far over this file's budget. One test uses the
real perception (about 5 s).
"""

from __future__ import annotations

import dataclasses
import json
import zlib

import numpy as np
import pytest
from PIL import Image

from jaxplan import experiments
from jaxplan.config import PlanConfig
from jaxplan.errors import ConfigurationError
from jaxplan.pipeline import Plan
from jaxplan.solver import Status

META_KEYS = ("jaxplan_revision", "jax_version", "mujoco_version", "device", "command")


@dataclasses.dataclass(frozen=True)
class TimedPlan(Plan):
    """A Plan with the simulated execution time of its best seed (as rollouts will add)."""

    execution_time_s: float | None = None


class FakePlanner:
    """Results that depend only on the task (the scene's start state) and the settings, so that
    every run of the same trial gives the same numbers; records its calls; raises
    KeyboardInterrupt at call ``interrupt_at`` (0-based), as a Ctrl-C would."""

    def __init__(self, interrupt_at: int | None = None, execution: bool = True):
        self.calls: list[dict] = []
        self.interrupt_at = interrupt_at
        self.execution = execution

    def __call__(self, scene, mode="one-step", num_seeds=64, key=0, config=None):
        if self.interrupt_at is not None and len(self.calls) == self.interrupt_at:
            raise KeyboardInterrupt
        config = config or PlanConfig()
        task = zlib.crc32(np.round(scene.qpos_start, 9).tobytes())
        self.calls.append(
            {"task": task, "mode": mode, "num_seeds": num_seeds, "key": key, "config": config}
        )
        shape = config.problem
        text = f"{mode}|{num_seeds}|{key}|{shape.num_waypoints}|{shape.pick_waypoint}|"
        text += f"{shape.two_step_waypoints}|{shape.interp_points}|{config.solver.inner}"
        rng = np.random.default_rng([task, zlib.crc32(text.encode())])
        T = shape.num_waypoints if mode == "one-step" else 2 * shape.two_step_waypoints
        status = np.where(rng.random(num_seeds) < 0.6, Status.CONVERGED, Status.INFEASIBLE)
        converged = np.flatnonzero(status == Status.CONVERGED)
        best = int(converged[0]) if len(converged) and rng.random() < 0.75 else None
        zeros = np.zeros(num_seeds)
        return TimedPlan(
            mode=mode,
            scene=str(scene.path),
            joint_names=scene.robot.planning_joint_names,
            waypoints=rng.normal(size=(num_seeds, T + 1, 8)),
            status=status.astype(np.int32),
            cost=zeros,
            position_error=zeros,
            rotation_error=zeros,
            min_clearance=zeros,
            grasp=np.zeros(num_seeds, int),
            grasps=(),
            verifications=(None,) * num_seeds,
            best=best,
            pick_waypoint=shape.pick_waypoint,
            place_waypoint=T,
            planning_time_s=float(rng.uniform(0.5, 2.0)),
            execution_time_s=float(rng.uniform(15, 30))
            if best is not None and self.execution
            else None,
        )


def quiet(*_):
    pass


def sweep(directory, planner, **kwargs):
    args = dict(axis="seeds", values=[1, 4], tasks=3, warmup=False, progress=quiet, plot=False)
    args.update(kwargs)
    return experiments.run_sweep(directory, planner=planner, **args)


def stored_results(directory) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((directory / "trials").glob("*.json"))]


def test_interrupted_sweep_resumes_with_the_totals_of_an_uninterrupted_run(tmp_path):
    whole = sweep(tmp_path / "whole", FakePlanner())
    assert whole["complete"] and whole["trials_total"] == 6

    first = FakePlanner(interrupt_at=4)
    with pytest.raises(KeyboardInterrupt):
        sweep(tmp_path / "cut", first)
    assert len(first.calls) == 4
    partial = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert not partial["complete"] and partial["trials_done"] == 4
    assert len(stored_results(tmp_path / "cut")) == 4

    second = FakePlanner()
    resumed = sweep(tmp_path / "cut", second)
    assert len(second.calls) == 2  # only the missing trials
    assert resumed["complete"] and resumed["rows"] == whole["rows"]
    assert resumed["recommended"] == whole["recommended"]

    def trial_table(directory):
        _, rows = experiments.read_csv(directory / "trials.csv")
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]

    assert trial_table(tmp_path / "cut") == trial_table(tmp_path / "whole")

    third = FakePlanner()
    again = sweep(tmp_path / "cut", third, warmup=True)  # nothing to run: no warm-up either
    assert third.calls == [] and again["rows"] == whole["rows"]


def test_sweep_outputs_are_atomic_and_record_the_run(tmp_path):
    directory = tmp_path / "sweep"
    summary = sweep(directory, FakePlanner(), plot=True)
    for key in META_KEYS:
        assert summary["meta"][key]
    assert json.loads((directory / "summary.json").read_text())["rows"] == summary["rows"]
    for name in ("summary.csv", "trials.csv"):
        meta, rows = experiments.read_csv(directory / name)
        assert all(meta[k] for k in META_KEYS), name
        assert meta["jaxplan_revision"] == summary["meta"]["jaxplan_revision"]
        assert len(rows) == (2 if name == "summary.csv" else 6)
    for record in stored_results(directory):
        assert all(record["meta"][k] for k in META_KEYS)
        assert record["settings"]["task_seed"] in (0, 1, 2)
        assert record["key"] == experiments.trial_key(record["settings"], record["label"])
    with Image.open(directory / "sweep.png") as png:
        assert png.format == "PNG"
        assert png.text["jaxplan_revision"] == summary["meta"]["jaxplan_revision"]
    leftovers = [p.name for p in directory.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []


def test_sweep_aggregates_are_the_statistics_of_the_stored_trials(tmp_path):
    directory = tmp_path / "sweep"
    summary = sweep(directory, FakePlanner(), values=[2, 8], tasks=[3, 5, 7, 9])
    assert summary["tasks"] == [3, 5, 7, 9]
    records = stored_results(directory)
    for row in summary["rows"]:
        results = [r["result"] for r in records if r["settings"]["value"] == row["value"]]
        assert len(results) == 4 == row["trials"]
        ok = [r for r in results if r["success"]]
        assert row["successes"] == len(ok)
        assert row["success_rate"] == pytest.approx(len(ok) / 4)
        times = [r["planning_time_s"] for r in results]
        assert row["planning_time_s_median"] == pytest.approx(np.median(times))
        assert row["planning_time_s_mean"] == pytest.approx(np.mean(times))
        if ok:
            assert row["execution_time_s_median"] == pytest.approx(
                np.median([r["execution_time_s"] for r in ok])
            )
            assert row["path_length_median"] == pytest.approx(
                np.median([r["path_length"] for r in ok])
            )
        for r in results:
            assert 0 <= r["converged_seeds"] <= r["num_seeds"] == row["value"]
            assert (r["waypoints"] is None) == (not r["success"])
    rows = summary["rows"]
    best_rate = max(r["success_rate"] for r in rows)
    top = [r for r in rows if r["success_rate"] == best_rate]
    assert summary["recommended"] == min(top, key=lambda r: r["planning_time_s_median"])["value"]


def test_sweep_axes_set_the_planner_settings(tmp_path):
    base = PlanConfig()
    planner = FakePlanner()
    sweep(tmp_path / "solver", planner, axis="solver", values=["lbfgs", "gauss-newton"], tasks=1)
    assert [c["config"].solver.inner for c in planner.calls] == ["lbfgs", "gauss-newton"]
    assert all(c["num_seeds"] == 16 for c in planner.calls)
    assert planner.calls[0]["config"].solver.outer_iterations == base.solver.outer_iterations

    planner = FakePlanner()
    sweep(tmp_path / "wp", planner, axis="waypoints", values=["6", 12], tasks=1, num_seeds=3)
    assert [
        (c["config"].problem.num_waypoints, c["config"].problem.pick_waypoint)
        for c in planner.calls
    ] == [
        (6, 3),
        (12, 6),
    ]
    assert all(c["num_seeds"] == 3 for c in planner.calls)

    planner = FakePlanner()
    sweep(tmp_path / "wp2", planner, axis="waypoints", values=[10], tasks=1, mode="two-step")
    assert planner.calls[0]["config"].problem.two_step_waypoints == 5
    assert planner.calls[0]["mode"] == "two-step"

    planner = FakePlanner()
    sweep(tmp_path / "interp", planner, axis="interp", values=[0, 3], tasks=2)
    assert [c["config"].problem.interp_points for c in planner.calls] == [0, 0, 3, 3]
    assert len({c["task"] for c in planner.calls}) == 2  # two different randomised scenes


def test_warm_up_runs_once_per_value_and_is_not_stored(tmp_path):
    planner = FakePlanner()
    lines = []
    summary = sweep(
        tmp_path / "warm", planner, tasks=2, warmup=True, progress=lambda *a: lines.append(a)
    )
    assert len(planner.calls) == 2 * 2 + 2
    assert summary["trials_done"] == 4 and len(stored_results(tmp_path / "warm")) == 4
    assert all(r["warm"] for r in stored_results(tmp_path / "warm"))
    assert [a[:2] for a in lines if "warm-up" not in a[2]] == [(i, 4) for i in range(1, 5)]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(axis="grid"), "seeds, solver, waypoints, interp"),
        (dict(values=[]), "at least one value"),
        (dict(values=[0]), "1..4096"),
        (dict(values=[5000]), "1..4096"),
        (dict(values=["many"]), "expected an integer"),
        (dict(tasks=0), "at least 1"),
        (dict(tasks=[]), "non-empty"),
        (dict(tasks=[1, 1]), "distinct"),
        (dict(axis="solver", values=["adam"]), "gauss-newton, lbfgs"),
        (dict(axis="waypoints", values=[1]), ">= 2"),
        (dict(axis="interp", values=[-1]), ">= 0"),
        (dict(axis="interp", values=[2], num_seeds=0), "1..4096"),
        (dict(mode="three-step"), "one-step, two-step"),
    ],
)
def test_bad_sweep_arguments_name_the_valid_choices(tmp_path, kwargs, message):
    planner = FakePlanner()
    with pytest.raises(ConfigurationError, match=message.replace(".", r"\.")):
        sweep(tmp_path / "bad", planner, **kwargs)
    assert planner.calls == []


def test_results_dir_and_trial_keys():
    assert experiments.results_dir("paper") == experiments.RESULTS_ROOT / "paper"
    assert str(experiments.results_dir("out/paper")) == "out/paper"
    with pytest.raises(ConfigurationError, match="results name"):
        experiments.results_dir("")
    a = experiments.trial_key({"x": 1, "y": [1, 2]}, "seeds=4 task=0")
    assert a == experiments.trial_key({"y": (1, 2), "x": 1}, "seeds=4 task=0")
    assert a.startswith("seeds=4_task=0-")
    assert a != experiments.trial_key({"x": 2, "y": [1, 2]}, "seeds=4 task=0")


class FakePerceiver:
    def __init__(self):
        self.calls = 0

    def __call__(self, scene, seed):
        self.calls += 1
        return {"seed": seed, "pick_center_error_m": 0.004}, ("perceived task", seed)


def paper(directory, planner, **kwargs):
    args = dict(trials=3, warmup=False, progress=quiet, plot=False)
    args.update(kwargs)
    return experiments.run_paper_experiment(directory, planner=planner, **args)


def test_paper_experiment_reports_mean_and_std_beside_the_paper(tmp_path):
    directory = tmp_path / "paper"
    planner, perceiver = FakePlanner(), FakePerceiver()
    summary = paper(directory, planner, perceiver=perceiver, plot=True)
    assert perceiver.calls == 1  # the scene is modelled once
    assert summary["planned_on"] == "true scene"  # plan() has no task= input yet
    assert json.loads((directory / "perception.json").read_text())["seed"] == 0
    assert [c["key"] for c in planner.calls] == [0, 1, 2, 0, 1, 2]
    assert [c["mode"] for c in planner.calls] == ["one-step"] * 3 + ["two-step"] * 3
    records = stored_results(directory)
    for mode in ("one-step", "two-step"):
        entry = summary["modes_summary"][mode]
        results = [r["result"] for r in records if r["settings"]["mode"] == mode]
        ok = [r for r in results if r["success"]]
        assert entry["trials"] == 3 and entry["successes"] == len(ok)
        times = [r["planning_time_s"] for r in results]
        assert entry["planning_time_s"]["mean"] == pytest.approx(np.mean(times))
        assert entry["planning_time_s"]["std"] == pytest.approx(np.std(times, ddof=1))
        execution = [r["execution_time_s"] for r in ok]
        assert entry["execution_time_s"]["n"] == len(execution)
        if len(execution) > 1:
            assert entry["execution_time_s"]["std"] == pytest.approx(np.std(execution, ddof=1))
        assert entry["paper"]["execution_time_s"] == experiments.PAPER[mode]["execution_time_s"]
    assert experiments.PAPER["one-step"]["execution_time_s"] == 20.15
    assert experiments.PAPER["two-step"]["execution_time_s"] == 26.96
    assert summary["paper_execution_time_ratio"] == pytest.approx(20.15 / 26.96)
    meta, rows = experiments.read_csv(directory / "summary.csv")
    assert [r["mode"] for r in rows] == ["one-step", "two-step"]
    assert float(rows[0]["paper_execution_time_s"]) == 20.15 and meta["variation"]
    assert "seed" in summary["variation"]

    with Image.open(directory / "figure2.png") as png:
        assert png.text["jaxplan_revision"] == summary["meta"]["jaxplan_revision"]
        size = png.size
    # Figure 2 comes from the JSON alone
    again = experiments.figure_from_summary(directory / "summary.json", tmp_path / "fig.png")
    with Image.open(again) as png:
        assert png.size == size

    resumed_planner, resumed_perceiver = FakePlanner(), FakePerceiver()
    resumed = paper(directory, resumed_planner, perceiver=resumed_perceiver)
    assert resumed_planner.calls == [] and resumed_perceiver.calls == 0
    assert resumed["modes_summary"] == summary["modes_summary"]


def test_paper_experiment_plans_on_the_perceived_task_when_the_planner_takes_one(tmp_path):
    seen = []
    inner = FakePlanner()

    def planner(scene, mode="one-step", num_seeds=64, key=0, config=None, task=None):
        seen.append(task)
        return inner(scene, mode=mode, num_seeds=num_seeds, key=key, config=config)

    summary = paper(
        tmp_path / "p", planner, perceiver=FakePerceiver(), trials=2, modes=["two-step"]
    )
    assert summary["planned_on"] == "perceived task" and seen == [("perceived task", 0)] * 2
    # the trials on the true scene are different trials: nothing is reused across the two
    trial_keys = {r["key"] for r in stored_results(tmp_path / "p")}
    other = FakePlanner()
    paper(tmp_path / "p", other, perceiver=FakePerceiver(), trials=2, modes=["two-step"])
    assert len(other.calls) == 2
    assert trial_keys < {r["key"] for r in stored_results(tmp_path / "p")}

    plain = FakePlanner()
    paper(tmp_path / "q", plain, perceive=False, trials=1, modes=["one-step"])
    assert not (tmp_path / "q" / "perception.json").exists() and len(plain.calls) == 1


def test_paper_figure_without_execution_times(tmp_path):
    summary = paper(tmp_path / "p", FakePlanner(execution=False), perceive=False, plot=True)
    assert all(
        summary["modes_summary"][m]["execution_time_s"] == {"mean": None, "std": None, "n": 0}
        for m in ("one-step", "two-step")
    )
    with Image.open(tmp_path / "p" / "figure2.png") as png:
        assert png.format == "PNG"


def test_paper_experiment_with_the_real_perception(tmp_path):
    summary = paper(tmp_path / "p", FakePlanner(), trials=1, modes=["one-step"])
    record = json.loads((tmp_path / "p" / "perception.json").read_text())
    assert record["pick_object"] == "juice_box" and record["used_for_planning"] is False
    assert record["pick_center_error_m"] < 0.03  # the perceived box is near the true one
    assert record["grasps"] >= 1 and record["place_support"].startswith("rack")
    assert summary["perception"]["seed"] == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(trials=0), ">= 1"),
        (dict(num_seeds=0), "1..4096"),
        (dict(modes=["one-step", "sideways"]), "one-step, two-step"),
        (dict(modes=[]), "non-empty"),
    ],
)
def test_bad_paper_arguments(tmp_path, kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        paper(tmp_path / "bad", FakePlanner(), perceiver=FakePerceiver(), **kwargs)


def test_results_record_the_revision_the_process_started_with(monkeypatch):
    """A long run records the code it executes: the checkout's revision when the process
    started, even when the checkout moves on (a commit, an edit) before the run writes."""
    from jaxplan import results

    at_start = results.started_revision()
    monkeypatch.setattr(results, "git_revision", lambda: "moved-on")
    assert results.run_metadata()["jaxplan_revision"] == at_start != "moved-on"
