"""``jaxplan.plan_file``: the plan file's schema, reading (version 1 and 2, clear errors) and the
ROS export with the gripper as a joint. Plans written by the planner are validated in
``tests/test_pipeline.py`` (they need a real plan) and ``tests/test_batch.py`` (with their
``batch`` block); here a failed plan's record, built from a real task without planning."""

import json

import numpy as np
import pytest

from jaxplan import plan_file
from jaxplan.errors import ConfigurationError


def _record(**over):
    t = np.arange(5) * 0.01
    q = np.linspace(np.zeros(8), np.ones(8), 5)
    record = {
        "schema_version": 2,
        "scene": "scene.xml",
        "joint_names": [f"j{i}" for i in range(8)],
        "waypoints": q[[0, 2, 4]].tolist(),
        "pick_waypoint": 1,
        "place_waypoint": 2,
        "trajectory": {
            "rate_hz": 100.0,
            "t": t.tolist(),
            "q": q.tolist(),
            "qd": np.ones((5, 8)).tolist(),
            "qdd": np.zeros((5, 8)).tolist(),
            "gripper": [
                {"t": 0.0, "hand_motor_joint": 1.24},
                {"t": 0.02, "hand_motor_joint": -0.798},
            ],
        },
    }
    record.update(over)
    return record


def _write(tmp_path, record, name="plan.json"):
    path = tmp_path / name
    path.write_text(json.dumps(record))
    return path


def test_ros_export_has_the_gripper_as_a_joint():
    ros = plan_file.ros_joint_trajectory(_record())
    assert ros["joint_names"][-1] == "hand_motor_joint" and len(ros["joint_names"]) == 9
    gripper = [p["positions"][-1] for p in ros["points"]]
    assert gripper == [1.24, 1.24, -0.798, -0.798, -0.798]  # closed from t = 0.02 on
    assert ros["points"][3]["time_from_start"] == {"sec": 0, "nanosec": 30_000_000}
    assert all(len(p["positions"]) == len(p["velocities"]) == 9 for p in ros["points"])


def test_export_without_a_trajectory_says_why():
    with pytest.raises(ConfigurationError, match="no timed trajectory"):
        plan_file.ros_joint_trajectory(_record(trajectory=None))


def test_reading_resolves_the_scene_beside_the_plan_file(tmp_path):
    (tmp_path / "sub").mkdir()
    record = plan_file.read_plan(_write(tmp_path / "sub", _record(scene="../scene.xml")))
    assert record["scene"] == str((tmp_path / "scene.xml").resolve())


def test_version_1_files_are_read_and_unknown_versions_are_refused(tmp_path):
    old = _record(scene="/somewhere/scene.xml")
    del old["schema_version"]
    assert plan_file.read_plan(_write(tmp_path, old))["schema_version"] == 1
    with pytest.raises(ConfigurationError, match=r"schema_version 3.*versions 1 and 2"):
        plan_file.read_plan(_write(tmp_path, _record(schema_version=3), "v3.json"))


@pytest.mark.parametrize(
    ("content", "match"),
    [(None, "does not exist"), ("{not json", "not valid JSON"), ("[1]", "JSON object")],
)
def test_bad_plan_files_are_clear_errors(tmp_path, content, match):
    path = tmp_path / "p.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ConfigurationError, match=match):
        plan_file.read_plan(path)


def test_schema_rejects_a_broken_record():
    with pytest.raises(ConfigurationError, match="breaks the schema"):
        plan_file.validate(_record())  # lacks most required fields


def _infeasible_plan(scene):
    """A plan of three seeds of which none passed (``best`` None): one failed verification, one
    hit the iteration limit, one diverged; no simulation."""
    from jaxplan.pipeline import Plan
    from jaxplan.solver import Status
    from jaxplan.task import resolve_task
    from jaxplan.verify import Verification

    task = resolve_task(scene)
    waypoints = np.tile(scene.q_start, (3, 11, 1))
    waypoints[2, 3:] = np.nan
    failed = Verification(False, ("collision: made by the test",), {}, None)
    return Plan(
        mode="one-step", scene=str(scene.path), joint_names=scene.robot.planning_joint_names,
        waypoints=waypoints,
        status=np.array([Status.CONVERGED, Status.ITERATION_LIMIT, Status.INFEASIBLE]),
        cost=np.array([1.5, 2.0, np.nan]), position_error=np.zeros(3), rotation_error=np.zeros(3),
        min_clearance=np.zeros(3), grasp=np.zeros(3, dtype=int), grasps=task.grasps,
        verifications=(failed, None, None), best=None, pick_waypoint=5, place_waypoint=10,
        planning_time_s=1.0,
    )  # fmt: skip


def test_a_failed_plan_and_a_batch_block_validate_and_nothing_else_does(tmp_path):
    from jaxplan.scene import default_scene

    scene = default_scene()
    record = plan_file.plan_record(_infeasible_plan(scene), scene, tmp_path)
    assert record["status"] == "infeasible" and record["best_seed"] is None
    assert record["waypoints"] is None and record["trajectory"] is None
    plan_file.validate(record)
    path = plan_file.write_plan(tmp_path / "plan.json", record)
    with pytest.raises(ConfigurationError, match="no waypoints"):
        plan_file.read_plan(path)  # nothing to show or export
    back = plan_file.read_plan(path, infeasible=True)  # but its seeds can be shown
    assert back["scene"] == str(scene.path.resolve()) and back["seeds"][0]["verification"]
    # as jaxplan batch writes it (jaxplan.batch.plan_chunk)
    record["batch"] = {
        "task": "t", "source": "tasks.jsonl:1", "settings": {"mode": "one-step"},
        "key": "0123456789abcdef", "chunk_tasks": 1, "chunk_size": 2, "chunk_wall_s": 3.5,
        "group": "abc", "worker": "host:1",
    }  # fmt: skip
    plan_file.validate(record)
    for block, where in ((record, r"\(top level\)"), (record["batch"], "batch")):
        block["extra_field"] = 1  # a field the schema does not name is refused
        with pytest.raises(ConfigurationError, match=f"at {where}: Additional properties"):
            plan_file.validate(record)
        del block["extra_field"]
