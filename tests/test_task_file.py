"""Task files: reading, the checks (every bad field named with its valid choices, before any
planning), the JSON Schema agreeing with them, and the scene a task builds checked against
MuJoCo's own kinematics and against the randomised scenes it writes out."""

import json

import jsonschema
import mujoco
import numpy as np
import pytest

import jaxplan
from jaxplan.assets import PLANNING_JOINTS
from jaxplan.experiments import MAX_SEEDS
from jaxplan.scenarios import random_scene, varied_scene
from jaxplan.task_file import (
    FIELDS,
    TaskFileError,
    build_scene,
    check_task,
    read_tasks,
    schema,
    task_record,
    write_tasks,
)

EXAMPLE = {
    "schema_version": 1,
    "name": "shelf_left",
    "pick_object": "cracker_box",
    "place_target": {"position": [0.2, 1.1, 1.16], "yaw": 1.5708},
    "start": {"base_x": 0.1, "base_yaw": 0.2},
    "objects": {"juice_box": {"position": [0.8, 0.1, 0.48], "yaw": 0.3}},
    "bodies": {"shelf": {"position": [0.4, 1.15, 0.0]}},
    "mode": "one-step",
    "seeds": 16,
    "key": 0,
}

BAD = [
    # (task, words its problem must name[, whether the JSON Schema catches it too])
    ({"schema_version": 1, "mdoe": "one-step"}, ["'mdoe'", "did you mean 'mode'", "valid fields"]),
    ({"schema_version": 1, "mode": "one_step"}, ["'mode'", "one-step, two-step"]),
    ({"schema_version": 1, "seeds": 0}, ["'seeds'", f"1..{MAX_SEEDS}"]),
    ({"schema_version": 1, "seeds": 2.5}, ["'seeds'", "integer"]),
    ({"schema_version": 1, "key": -1}, ["'key'", "non-negative"]),
    ({"schema_version": 2}, ["'schema_version'", "1"]),
    ({"mode": "one-step"}, ["'schema_version'", "missing"]),
    ({"schema_version": 1, "start": {"arm_lift": 0.1}}, ["'start'", "arm_lift_joint"]),
    ({"schema_version": 1, "start": {"base_x": "0"}}, ["'start.base_x'", "number"]),
    (
        {"schema_version": 1, "objects": {"juice_box": {"position": [0.8, 0.1]}}},
        ["'objects.juice_box.position'", "3 finite numbers"],
    ),
    (
        {
            "schema_version": 1,
            "objects": {"juice_box": {"yaw": 0.1, "quaternion_wxyz": [1, 0, 0, 0]}},
        },
        ["'objects.juice_box'", "not both"],
    ),
    (
        {"schema_version": 1, "bodies": {"shelf": {"quaternion_wxyz": [2, 0, 0, 0]}}},
        ["quaternion_wxyz", "unit quaternion"],
        False,  # a JSON Schema cannot check a norm
    ),
    (
        {"schema_version": 1, "bodies": {"shelf": {"pos": [0, 0, 0], "yaw": 0}}},
        ["'pos'", "position"],
    ),
    ({"schema_version": 1, "bodies": {"shelf": {}}}, ["'bodies.shelf'", "at least one"]),
    (
        {"schema_version": 1, "place_target": {"site": "place_target", "orientation": 1}},
        ["'orientation'", "site, position, yaw, quaternion_wxyz"],
    ),
    ({"schema_version": 1, "pick_object": ""}, ["'pick_object'", "non-empty"]),
    ({"schema_version": 1, "name": "a/b"}, ["'name'", "safe file name"]),
    ({"schema_version": 1, "name": "summary.json"}, ["'name'", "reserved"]),
]


def test_the_schema_is_valid_and_has_the_fields_the_checks_know():
    jsonschema.Draft202012Validator.check_schema(schema())
    assert set(schema()["properties"]) == set(FIELDS)
    assert schema()["properties"]["seeds"]["maximum"] == MAX_SEEDS
    start = schema()["properties"]["start"]["propertyNames"]["enum"]
    assert tuple(start) == PLANNING_JOINTS
    assert tuple(schema()["properties"]["mode"]["enum"]) == jaxplan.MODES


def test_the_example_passes_the_checks_and_the_schema(tmp_path):
    assert check_task(EXAMPLE, "x.json") == []
    assert build_scene(_spec(tmp_path, EXAMPLE)).pick_object == "cracker_box"
    jsonschema.validate(EXAMPLE, schema())
    assert check_task({"schema_version": 1}, "x.json") == []
    assert check_task({"schema_version": 1, "place_target": "place_target"}, "x.json") == []
    assert check_task({"schema_version": 1, "place_target": {"site": "place_target"}}, "x") == []


@pytest.mark.parametrize("case", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_a_bad_field_is_named_with_the_valid_choices_and_the_schema_agrees(case):
    task, words, *schema_catches = case
    problems = check_task(task, "tasks.jsonl:7")
    assert len(problems) == 1, problems
    assert problems[0].startswith("tasks.jsonl:7: ")
    for word in words:
        assert word in problems[0], (word, problems[0])
    if schema_catches == [False]:
        jsonschema.validate(task, schema())  # only the checks catch it
    else:
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(task, schema())


def test_every_problem_of_every_file_is_reported_at_once(tmp_path):
    good = {"schema_version": 1}
    lines = [good, {"schema_version": 1, "mode": "x"}, good, {"schema_version": 1, "seeds": -3}]
    (tmp_path / "many.jsonl").write_text(
        "\n".join(json.dumps(t) for t in lines) + "\n{not json\n", encoding="utf-8"
    )
    (tmp_path / "one.json").write_text('{"schema_version": 1, "colour": 1}', encoding="utf-8")
    with pytest.raises(TaskFileError) as err:
        read_tasks([tmp_path])
    problems = err.value.problems
    assert len(problems) == 4, problems
    assert any("many.jsonl:2: field 'mode'" in p for p in problems)
    assert any("many.jsonl:4: field 'seeds'" in p for p in problems)
    assert any("many.jsonl:5: is not valid JSON" in p for p in problems)
    assert any("one.json: unknown field 'colour'" in p for p in problems)


def test_files_folders_patterns_and_names(tmp_path):
    folder = tmp_path / "tasks"
    folder.mkdir()
    (folder / "a.json").write_text('{"schema_version": 1}', encoding="utf-8")
    (folder / "b.yaml").write_text("schema_version: 1\nmode: two-step\n", encoding="utf-8")
    (folder / "c.jsonl").write_text(
        '{"schema_version": 1}\n\n{"schema_version": 1, "name": "named"}\n', encoding="utf-8"
    )
    (folder / "notes.txt").write_text("not a task", encoding="utf-8")
    specs = read_tasks([folder])
    assert [s.name for s in specs] == ["a", "b", "c-1", "named"]
    assert [s.source.rsplit("/", 1)[-1] for s in specs] == [
        "a.json",
        "b.yaml",
        "c.jsonl:1",
        "c.jsonl:3",
    ]
    assert specs[1].fields == {"mode": "two-step"}
    assert [s.name for s in read_tasks([str(folder / "*.json*")])] == ["a", "c-1", "named"]
    # the same file given twice is read once
    assert [s.name for s in read_tasks([folder / "a.json", str(folder / "a.json")])] == ["a"]
    with pytest.raises(TaskFileError, match="no such task file"):
        read_tasks([tmp_path / "missing.json"])
    with pytest.raises(TaskFileError, match="matches no task file"):
        read_tasks([str(tmp_path / "*.nothing")])


def test_names_must_be_unique_and_file_name_safe(tmp_path):
    (tmp_path / "x.json").write_text('{"schema_version": 1, "name": "same"}', encoding="utf-8")
    (tmp_path / "y.json").write_text('{"schema_version": 1, "name": "same"}', encoding="utf-8")
    with pytest.raises(TaskFileError, match="'same' is used by 2 tasks"):
        read_tasks([tmp_path])
    odd = tmp_path / "odd"
    odd.mkdir()
    (odd / "my task.json").write_text('{"schema_version": 1}', encoding="utf-8")
    with pytest.raises(TaskFileError, match="give it a 'name'"):
        read_tasks([odd])


def _spec(tmp_path, task, name="t"):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps({"schema_version": 1, **task}), encoding="utf-8")
    return read_tasks([path])[0]


@pytest.mark.parametrize(
    "task, words",
    [
        (
            {"pick_object": "table"},
            ["'pick_object'", "juice_box, cracker_box, soup_can, mustard_bottle"],
        ),
        ({"place_target": "nowhere"}, ["'place_target'", "place_target"]),
        ({"place_target": {"site": "nowhere", "yaw": 0.0}}, ["'place_target'", "nowhere"]),
        ({"start": {"arm_lift_joint": 0.9}}, ["'start.arm_lift_joint'", "outside", "0.69"]),
        ({"bodies": {"juice_box": {"yaw": 0.0}}}, ["'bodies'", "table, shelf"]),
        ({"objects": {"shelf": {"yaw": 0.0}}}, ["'objects'", "juice_box"]),
        ({"scene": "no/such.xml"}, ["'scene'", "does not exist"]),
    ],
)
def test_names_the_scene_lacks_are_named_with_its_choices(tmp_path, task, words):
    with pytest.raises(TaskFileError) as err:
        build_scene(_spec(tmp_path, task))
    text = str(err.value)
    for word in words:
        assert word in text, (word, text)


def test_the_overrides_are_where_mujoco_puts_them(tmp_path, scene):
    """MuJoCo's kinematics of the built scene put every body, object, site and joint where
    the task says."""
    yaw_shelf, yaw_place, yaw_box = 0.4, 1.2, -0.7
    quat = [np.cos(0.15), 0.0, np.sin(0.15), 0.0]  # a tilt about y
    task = {
        "pick_object": "cracker_box",
        "bodies": {"shelf": {"position": [0.5, 1.2, 0.0], "yaw": yaw_shelf}},
        "objects": {
            "cracker_box": {"position": [0.82, -0.1, 0.505], "yaw": yaw_box},
            "soup_can": {"quaternion_wxyz": quat},
        },
        "start": {"base_x": -0.2, "base_yaw": 0.3, "arm_flex_joint": -0.5},
        "place_target": {"position": [0.45, 1.15, 1.15], "yaw": yaw_place},
    }
    built = build_scene(_spec(tmp_path, task), {})
    assert built.pick_object == "cracker_box" and built.place_target == "place_target"
    data = built.start_data()

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    shelf = built.model.body("shelf").id
    np.testing.assert_allclose(data.xpos[shelf], [0.5, 1.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(data.xmat[shelf].reshape(3, 3), rz(yaw_shelf), atol=1e-12)
    pos, rot = built.body_pose("cracker_box")
    np.testing.assert_allclose(pos, [0.82, -0.1, 0.505], atol=1e-12)
    np.testing.assert_allclose(rot, rz(yaw_box), atol=1e-12)
    pos, rot = built.body_pose("soup_can")
    np.testing.assert_allclose(pos, scene.body_pose("soup_can")[0], atol=1e-12)  # kept
    want = np.zeros(9)
    mujoco.mju_quat2Mat(want, np.array(quat))
    np.testing.assert_allclose(rot, want.reshape(3, 3), atol=1e-12)
    # the place site moved in the world, though it hangs from the (moved, turned) shelf
    pos, rot = built.site_pose("place_target")
    np.testing.assert_allclose(pos, [0.45, 1.15, 1.15], atol=1e-12)
    np.testing.assert_allclose(rot, rz(yaw_place), atol=1e-12)
    q = dict(zip(PLANNING_JOINTS, built.q_start, strict=True))
    assert (q["base_x"], q["base_yaw"], q["arm_flex_joint"]) == (-0.2, 0.3, -0.5)
    assert q["arm_lift_joint"] == scene.q_start[3]
    # the loaded scene itself is untouched
    np.testing.assert_array_equal(scene.model.body_pos, jaxplan.default_scene().model.body_pos)


@pytest.mark.parametrize("make", [random_scene, varied_scene])
def test_a_randomised_scene_written_as_a_task_builds_the_same_scene(tmp_path, scene, make):
    scenes = [make(seed, scene) for seed in (3, 11)]
    path = write_tasks(
        tmp_path / "random.jsonl", [task_record(s, name=f"s{i}") for i, s in enumerate(scenes)]
    )
    specs = read_tasks([path])
    for original, spec in zip(scenes, specs, strict=True):
        built = build_scene(spec, {})
        assert built.pick_object == original.pick_object
        np.testing.assert_array_equal(built.qpos_start, original.qpos_start)
        np.testing.assert_array_equal(built.model.body_pos, original.model.body_pos)
        np.testing.assert_array_equal(built.model.body_quat, original.model.body_quat)
        # the place target is written in the world frame: equal to rounding
        for name in (original.place_target, original.pick_object):
            got, want = (
                (built.site_pose(name), original.site_pose(name))
                if name == original.place_target
                else (built.body_pose(name), original.body_pose(name))
            )
            np.testing.assert_allclose(got[0], want[0], atol=1e-12)
            np.testing.assert_allclose(got[1], want[1], atol=1e-12)
        jsonschema.validate(json.loads(path.read_text().splitlines()[0]), schema())


def test_a_scene_a_task_cannot_say_is_refused(scene):
    import copy
    import dataclasses

    model = copy.deepcopy(scene.model)
    model.geom_size[model.geom("table_top").id, 0] += 0.1
    with pytest.raises(jaxplan.ConfigurationError, match="geom_size"):
        task_record(dataclasses.replace(scene, model=model))
