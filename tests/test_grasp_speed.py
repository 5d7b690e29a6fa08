"""``jaxplan.grasp_speed``: the speeds a study takes, the rule that picks the default, the
summary's shares and paired times (on records built by hand, whose answers are counted here),
and one real task of the study, whose slowest speed gives ``plan()``'s own verdicts."""

import json

import numpy as np
import pytest

from jaxplan import grasp_speed
from jaxplan.config import PlanConfig
from jaxplan.errors import ConfigurationError
from jaxplan.execution import GRASP_DIRECTIONS
from jaxplan.pipeline import plan


def test_speeds_are_positive_sorted_and_bad_ones_name_the_unit():
    assert grasp_speed.speed_values(["0.05", 0.005, 0.05, "inf"]) == [0.005, 0.05, float("inf")]
    for bad, message in ((["fast"], "m/s"), ([0.0], "positive"), ([], "at least one")):
        with pytest.raises(ConfigurationError, match=message):
            grasp_speed.speed_values(bad)


def candidate(executable, held, time, direction="lifting"):
    return {"executable": executable, "grasp_held": held, "execution_time_s": time,
            "direction": direction, "reasons": []}  # fmt: skip


def test_the_summary_counts_shares_per_direction_and_pairs_the_tasks():
    speeds = [0.005, 0.05]
    results = [
        {"speeds": {"0.005": [candidate(True, True, 20.0), candidate(True, True, 21.0)],
                    "0.05": [candidate(True, True, 19.0), candidate(False, False, 18.0, "sideways")]}},
        {"speeds": {"0.005": [candidate(True, True, 18.0, "sideways")],
                    "0.05": [candidate(False, True, 17.0, "sideways")]}},
    ]  # fmt: skip
    slow, fast = grasp_speed.summary_rows(speeds, results)
    assert (slow["candidates"], slow["executable_share"], slow["grasp_held_share"]) == (3, 1, 1)
    assert (fast["executable"], fast["executable_share"]) == (1, pytest.approx(1 / 3))
    assert fast["grasp_held_share"] == pytest.approx(2 / 3)
    assert fast["by_direction"]["sideways"] == {
        "candidates": 2, "executable_share": 0.0, "grasp_held_share": 0.5
    }  # fmt: skip
    assert set(fast["by_direction"]) == set(GRASP_DIRECTIONS)
    # task 1 has no executable candidate at 0.05: only task 0 is paired
    assert (slow["paired_tasks"], slow["paired_execution_time_s_mean"]) == (1, 20.0)
    assert fast["paired_execution_time_s_mean"] == 19.0
    assert (slow["execution_time_s_mean"], fast["tasks_executable"]) == (19.0, 1)


def rows(shares):
    return [{"grasp_speed": v, "candidates": 10, "executable_share": s} for v, s in shares.items()]


def test_the_recommended_speed_is_the_fastest_within_a_point_of_the_slowest():
    assert grasp_speed.recommended_speed(rows({0.005: 0.90, 0.01: 0.895, 0.02: 0.88})) == 0.01
    assert grasp_speed.recommended_speed(rows({0.005: 0.90, 0.01: 0.91, 0.02: 0.905})) == 0.02
    # a speed past one that drops out is not taken, though it is within again
    assert grasp_speed.recommended_speed(rows({0.005: 0.9, 0.01: 0.8, 0.02: 0.9})) == 0.005
    assert grasp_speed.recommended_speed([]) is None
    # faster bounds that no longer bind (the same outcome): the slowest of them
    same = rows({0.005: 0.9, 0.05: 0.895, 0.1: 0.895, "inf": 0.895})
    for r in same:
        r["paired_execution_time_s_mean"] = 20.0 if r["grasp_speed"] == 0.005 else 19.0
    assert grasp_speed.recommended_speed(same) == 0.05


def test_one_task_of_the_study_agrees_with_plan_at_its_slowest_speed(scene, tmp_path):
    """The study plans the task once; at the slowest speed its candidates' execution times are
    the ones ``plan()`` simulates with that speed (and whatever ``plan()`` found executable the
    study does too, unless the executed trajectory's own check, which the study makes for
    every candidate, fails); a looser bound never slows a candidate by more than a tick, and
    the palm passes the pick no faster than the bound."""
    speeds = [0.005, 0.05]
    config = PlanConfig().replace(
        grasp_speed=0.005, simulate=True, simulate_candidates=2, simulate_all=True
    )
    record = grasp_speed.study_task(scene, speeds, 8, 0, 2, PlanConfig())
    reference = plan(scene, num_seeds=8, key=0, config=config)
    assert record["candidate_seeds"] == list(reference.simulated_seeds)
    slow, fast = (record["speeds"][repr(v)] for v in speeds)
    for c in slow:
        verdict = reference.verdicts[c["seed"]]
        assert c["execution_time_s"] == verdict.execution_time_s
        assert not c["executable"] or verdict.executable
        assert c["speed_at_close"] <= 0.005 + 0.002
    for a, b in zip(slow, fast, strict=True):
        assert b["execution_time_s"] <= a["execution_time_s"] + 1.01 / 100
    assert any(
        b["execution_time_s"] < a["execution_time_s"] for a, b in zip(slow, fast, strict=True)
    )
    summary = grasp_speed.summary_rows(speeds, [record])
    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"experiment": "grasp-speed", "rows": summary, "tasks": [0],
                                "generator": "random", "recommended": 0.05, "meta": {}}))  # fmt: skip
    png = grasp_speed.plot_grasp_speed(path, tmp_path / "grasp_speed.png")
    assert png.stat().st_size > 1000
    assert np.isfinite(summary[0]["paired_execution_time_s_mean"] or np.nan) or not any(
        c["executable"] for c in slow
    )
