"""``jaxplan.config``: layered settings, their flat names, and the flat record that keys the
trials of resumable experiments (the records of runs made before the layers must read back to
the same settings and the same keys)."""

import dataclasses
import json
from pathlib import Path

import pytest

from jaxplan import experiments
from jaxplan.config import (
    TRAJECTORY_SOLVER,
    ExecutionConfig,
    PlanConfig,
    ProblemConfig,
    setting_names,
)
from jaxplan.errors import ConfigurationError

RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_replace_sets_each_flat_name_in_its_layer():
    config = PlanConfig().replace(interp_points=3, simulate=False, grasp_speed=0.02, backend="c")
    assert config.problem == ProblemConfig(interp_points=3)
    assert config.execution == ExecutionConfig(simulate=False, grasp_speed=0.02, backend="c")
    assert config.get("interp_points") == 3 and config.get("verify_candidates") == 16
    assert PlanConfig().replace(verify_candidates=2).verification.candidates == 2
    assert PlanConfig().replace(simulate_candidates=3).execution.candidates == 3


def test_unknown_setting_names_the_valid_ones():
    with pytest.raises(ConfigurationError, match=r"unknown plan setting.*'interp_points'"):
        PlanConfig().replace(interpolation=3)
    with pytest.raises(ConfigurationError, match="valid:"):
        PlanConfig().get("nope")


def test_record_round_trips_and_names_every_setting():
    config = PlanConfig().replace(num_waypoints=12, pick_waypoint=6, weights=(2.0,) * 8,
                                  grasp_speed=0.05, limit_scale=0.9)  # fmt: skip
    record = config.to_record()
    assert json.loads(json.dumps(record)) == record  # plain JSON
    assert PlanConfig.from_record(record) == config
    assert set(PlanConfig().to_record()) <= set(setting_names())


def test_records_without_simulate_all_mean_every_candidate_simulated():
    """Runs recorded before the rounds simulated every candidate: a record without the
    setting reads back so, and today's default (rounds) is written out."""
    old = PlanConfig().replace(simulate_all=True).to_record()
    assert "simulate_all" not in old
    assert PlanConfig.from_record(old).execution.simulate_all is True
    assert PlanConfig().to_record()["simulate_all"] is False
    assert PlanConfig.from_record(PlanConfig().to_record()).execution.simulate_all is False


def test_solver_records_without_the_pose_correction_mean_none():
    """Solver settings recorded before the pose correction: a record without it reads back
    without it (False), today's default (True) is written out and reads back."""
    old = PlanConfig().replace(solver=dataclasses.replace(TRAJECTORY_SOLVER, pose_correction=False))
    record = old.to_record()
    assert "pose_correction" not in record["solver"]
    assert PlanConfig.from_record(record).solver.pose_correction is False
    new = PlanConfig().to_record()
    assert new["solver"]["pose_correction"] is True
    assert new["ik_solver"]["pose_correction"] is True
    assert PlanConfig.from_record(new).solver.pose_correction is True


def _stored_trials():
    return (
        sorted(RESULTS.glob("sweep_*/trials/*.json"))[:6]
        + sorted(RESULTS.glob("paper/trials/*.json"))[:2]
    )


@pytest.mark.parametrize(
    "path", _stored_trials(), ids=lambda p: p.parent.parent.name + "/" + p.stem
)
def test_records_of_earlier_runs_read_back_to_the_same_trial_keys(path):
    """Trials stored before the layered config (``results/``): their config record reads back,
    and writing it again gives the same record, so the same trial key (resuming them replans
    nothing)."""
    stored = json.loads(path.read_text())
    record = stored["settings"]["config"]
    config = PlanConfig.from_record(record)
    assert experiments.config_record(config) == record
    assert (
        experiments.trial_key(
            {**stored["settings"], "config": experiments.config_record(config)}, stored["label"]
        )
        == stored["key"]
    )
