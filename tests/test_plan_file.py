"""``jaxplan.plan_file``: the plan file's schema, reading (version 1 and 2, clear errors) and the
ROS export with the gripper as a joint. Plans written by the planner are validated in
``tests/test_pipeline.py`` (they need a real plan)."""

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
