"""The HSR-B model and the paper's scene against hsr.md's facts and MuJoCo's own simulation."""

import json

import mujoco
import numpy as np
import pytest

import jaxplan

# hsr.md: joint -> (axis, lower, upper) of the planning chain and the coupled/extra joints
DOCUMENTED_JOINTS = {
    "base_x": ((1, 0, 0), None, None),
    "base_y": ((0, 1, 0), None, None),
    "base_yaw": ((0, 0, 1), None, None),
    "arm_lift_joint": ((0, 0, 1), 0.0, 0.69),
    "arm_flex_joint": ((0, -1, 0), -2.62, 0.0),
    "arm_roll_joint": ((0, 0, 1), -2.09, 3.84),
    "wrist_flex_joint": ((0, -1, 0), -1.92, 1.22),
    "wrist_roll_joint": ((0, 0, 1), -1.92, 3.67),
    "torso_lift_joint": ((0, 0, 1), 0.0, 0.345),
    "head_pan_joint": ((0, 0, 1), -3.84, 1.75),
    "head_tilt_joint": ((0, -1, 0), -1.57, 0.52),
    "hand_motor_joint": ((1, 0, 0), -0.798, 1.24),
}
DOCUMENTED_MASSES = {
    "base_link": 11.0,
    "torso_lift_link": 3.42,
    "head_tilt_link": 2.7,
    "arm_lift_link": 1.28,
    "arm_flex_link": 1.34,
    "arm_roll_link": 0.25,
    "wrist_flex_link": 0.68,
    "wrist_roll_link": 0.76,
    "hand_palm_link": 0.15,
}
MJX_COLLIDABLE = {
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_PLANE,
    )
}


@pytest.fixture(scope="module")
def hsr():
    return mujoco.MjModel.from_xml_path(str(jaxplan.hsr_xml()))


@pytest.mark.parametrize("name", sorted(DOCUMENTED_JOINTS))
def test_joint_axes_and_limits_are_documented(hsr, name):
    axis, lower, upper = DOCUMENTED_JOINTS[name]
    joint = hsr.joint(name)
    np.testing.assert_allclose(joint.axis, axis)
    if lower is None:
        assert not joint.limited[0]
    else:
        np.testing.assert_allclose(joint.range, [lower, upper])


def test_masses_are_documented(hsr):
    for body, mass in DOCUMENTED_MASSES.items():
        assert hsr.body(body).mass[0] == pytest.approx(mass), body


def test_collision_geometry_is_mjx_collidable(scene):
    model = scene.model
    for g in range(model.ngeom):
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            assert int(model.geom_type[g]) in MJX_COLLIDABLE, model.geom(g).name


def test_scene_loads_in_mjx(scene):
    from mujoco import mjx

    mjx_model = mjx.put_model(scene.model)
    assert mjx_model.nq == scene.model.nq


def test_camera_field_of_view(hsr):
    camera = hsr.camera("head_rgbd").id
    width, height = hsr.cam_resolution[camera]
    fovy = hsr.cam_fovy[camera]
    fovx = np.degrees(2 * np.arctan(np.tan(np.radians(fovy) / 2) * width / height))
    assert fovy == pytest.approx(45.0)
    assert fovx == pytest.approx(58.0, abs=1.0)


def test_camera_looks_along_the_sensor_optical_axis(scene, robot):
    """MuJoCo cameras look along their -z; the URDF optical frame looks along +z."""
    data = scene.start_data()
    cam = scene.model.camera("head_rgbd")
    _, rot = jaxplan.frame_pose(robot, scene.q_start, "head_rgbd_sensor")
    np.testing.assert_allclose(
        -data.cam_xmat[cam.id].reshape(3, 3)[:, 2], np.asarray(rot)[:, 2], atol=1e-9
    )


def _pad_separation(model, hand_motor):
    data = mujoco.MjData(model)
    data.qpos[model.joint("hand_motor_joint").qposadr[0]] = hand_motor
    for side in "lr":
        eq = model.equality(f"hand_{side}_coupling")
        data.qpos[model.joint(f"hand_{side}_finger_joint").qposadr[0]] = eq.data[1] * hand_motor
    mujoco.mj_kinematics(model, data)
    left, right = model.geom("hand_l_pad"), model.geom("hand_r_pad")
    gap = (
        np.linalg.norm(data.geom_xpos[left.id] - data.geom_xpos[right.id])
        - left.size[1]
        - right.size[1]
    )
    return gap


@pytest.mark.parametrize(("hand_motor", "separation"), [(1.24, 0.137), (0.0, 0.004)])
def test_gripper_opening_range(hsr, hand_motor, separation):
    assert _pad_separation(hsr, hand_motor) == pytest.approx(separation, abs=1e-4)


def test_planner_limits_are_read_from_the_model_folder(robot):
    raw = json.loads((jaxplan.hsr_xml().parent / "limits.json").read_text())["joints"]
    for i, name in enumerate(robot.planning_joint_names):
        assert float(robot.velocity_limit[i]) == raw[name]["velocity"]
        assert float(robot.acceleration_limit[i]) == raw[name]["acceleration"]


def test_actuators_track_a_smooth_trajectory(hsr):
    """Every planning joint follows a minimum-jerk move within the planner limits. Plain position
    targets lag by kv/kp * velocity; adding that lead (what the rollout does) leaves ~mm errors."""
    names = jaxplan.PLANNING_JOINTS
    start = np.array([0, 0, 0, 0.05, -0.2, 0, 0, 0])
    delta = np.array([0.5, -0.4, 0.8, 0.3, -1.0, 1.0, -1.0, 1.2])
    duration = 8.0
    limits = jaxplan.planner_limits()
    assert np.all(1.875 * np.abs(delta) / duration <= [limits[n]["velocity"] for n in names])
    assert np.all(5.78 * np.abs(delta) / duration**2 <= [limits[n]["acceleration"] for n in names])
    adr = [hsr.joint(n).qposadr[0] for n in names]
    act = [hsr.actuator(n).id for n in names]
    lead = -hsr.actuator_biasprm[act, 2] / hsr.actuator_gainprm[act, 0]

    def reference(t):
        s = np.clip(t / duration, 0, 1)
        return (
            start + delta * (10 * s**3 - 15 * s**4 + 6 * s**5),
            delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
        )

    for use_lead, tolerance in ((False, 0.02), (True, 0.005)):
        data = mujoco.MjData(hsr)
        data.qpos[adr] = start
        data.qpos[hsr.joint("torso_lift_joint").qposadr[0]] = 0.5 * start[3]
        worst = np.zeros(8)
        for _ in range(int((duration + 1.0) / hsr.opt.timestep)):
            q, qd = reference(data.time)
            data.ctrl[act] = q + (lead * qd if use_lead else 0.0)
            mujoco.mj_step(hsr, data)
            worst = np.maximum(worst, np.abs(data.qpos[adr] - reference(data.time)[0]))
        assert worst.max() < tolerance, (use_lead, worst)
        torso = data.qpos[hsr.joint("torso_lift_joint").qposadr[0]]
        assert torso == pytest.approx(0.5 * data.qpos[adr[3]], abs=1e-3)


def test_table_top_and_shelf_racks(scene):
    data = scene.start_data()
    top = scene.model.geom("table_top")
    assert data.geom_xpos[top.id][2] + top.size[2] == pytest.approx(0.40)
    boards = sorted(
        data.geom_xpos[g][2] + scene.model.geom_size[g][2]
        for g in range(scene.model.ngeom)
        if scene.model.geom(g).name.startswith("shelf_board")
    )
    np.testing.assert_allclose(boards, [0.06, 0.50, 0.80, 1.05])
    place, _ = scene.site_pose(scene.place_target)
    pick = scene.model.geom(scene.pick_object)
    # the place target is the pick object's centre standing on the top rack
    assert place[2] - pick.size[2] == pytest.approx(1.05, abs=0.005)


def test_start_state_is_at_rest_and_collision_free(scene):
    model = scene.model
    data = scene.start_data()
    robot_bodies = {model.body(n).id for n in scene.robot.body_names}
    for c in data.contact[: data.ncon]:
        bodies = {model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]}
        assert not (bodies & robot_bodies), "robot touches something at the start"
    start = data.qpos.copy()
    for _ in range(1000):  # 2 s holding the start keyframe's ctrl
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos - start).max() < 1e-3


def test_scene_names_its_task(scene):
    assert scene.pick_object == "juice_box"
    assert scene.place_target == "place_target"
    assert scene.pick_object in scene.object_names()
    np.testing.assert_allclose(scene.q_start, [0, 0, 0, 0, 0, 0, -1.57, 0])
    key = scene.model.key("start")
    lift = key.qpos[scene.model.joint("arm_lift_joint").qposadr[0]]
    assert key.qpos[scene.model.joint("torso_lift_joint").qposadr[0]] == pytest.approx(0.5 * lift)


def test_missing_scene_file(tmp_path):
    with pytest.raises(jaxplan.SceneError, match="does not exist"):
        jaxplan.load_scene(tmp_path / "nope.xml")


def test_malformed_scene_file(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text("<mujoco><worldbody><body><geom type='nonsense'/></body></worldbody></mujoco>")
    with pytest.raises(jaxplan.SceneError, match="could not be loaded"):
        jaxplan.load_scene(path)


def test_scene_without_robot(tmp_path):
    path = tmp_path / "empty.xml"
    path.write_text("<mujoco><worldbody><geom type='plane' size='1 1 1'/></worldbody></mujoco>")
    with pytest.raises(jaxplan.SceneError, match="no robot"):
        jaxplan.load_scene(path)


def test_scene_with_unknown_pick_object_lists_bodies():
    with pytest.raises(jaxplan.FrameNotFoundError, match=r"available: .*juice_box"):
        jaxplan.load_scene(pick_object="banana")


def test_pick_object_must_be_free():
    with pytest.raises(jaxplan.SceneError, match="no free joint"):
        jaxplan.load_scene(pick_object="table")
