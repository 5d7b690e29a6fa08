"""Sensing and perception against the simulator's ground truth (MuJoCo poses, sizes, geometry)."""

import dataclasses

import mujoco
import numpy as np
import pytest

from jaxplan import perception as P
from jaxplan import sensing as S
from jaxplan.collision import point_obstacle_distance
from jaxplan.errors import ConfigurationError
from jaxplan.grasps import CLEARANCE, MIN_CLEARANCE, PAD_TIP_MARGIN, default_hand
from jaxplan.scenarios import random_scene

ACCURACY_SEEDS = (3, 17, 42)
"""Random scenes checked against the goals here (scripts/bench_perception.py checks 50+)."""


def true_objects(scene) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Centre, rotation and half extents of every free object's box geom in the start state."""
    data, model = scene.start_data(), scene.model
    out = {}
    for name in scene.object_names():
        (g,) = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(name).id]
        out[name] = (data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3), model.geom_size[g])
    return out


def true_table_height(scene) -> float:
    g = scene.model.geom("table_top").id
    return float(scene.start_data().geom_xpos[g][2] + scene.model.geom_size[g][2])


def yaw_error_deg(detected: P.DetectedObject, rot: np.ndarray, half: np.ndarray) -> float:
    """Yaw error modulo the footprint's symmetry (180 deg, or 90 deg for a square footprint),
    comparing the short horizontal axes."""
    symmetry = np.pi / 2 if abs(half[0] - half[1]) < 1e-3 else np.pi
    short = rot[:, int(np.argmin(half[:2]))]
    error = (detected.yaw - np.arctan2(short[1], short[0])) % symmetry
    return float(np.rad2deg(min(error, symmetry - error)))


@pytest.fixture(scope="module")
def sensing(scene):
    return S.sensing_model(scene)


@pytest.fixture(scope="module")
def default_perception(scene):
    return P.perceive(scene, 0, pick_rule=P.matching_scene_object(scene))


# --------------------------------------------------------------------------- sensing


def test_camera_pose_from_kinematics_matches_simulator(scene, sensing):
    camera = S.DepthCamera(width=4, height=3)
    mount = S.CameraMount.from_model(scene.model, camera.name)
    for view in S.DEFAULT_VIEWS:
        q, aux = S.view_joints(scene, view, scene.qpos_start)
        hits = S.cast_rays(sensing, scene, camera, q, aux, scene.qpos_start)
        pos, rot = S.camera_pose(scene.robot, mount, q, aux)
        np.testing.assert_allclose(pos, hits.camera_pos, atol=1e-9)
        np.testing.assert_allclose(rot, hits.camera_rot, atol=1e-9)


def test_noiseless_points_lie_on_the_geoms_hit(scene, sensing):
    """Back-projected exact depth lands on the surface of the geom MuJoCo says the ray hit, and
    never on the robot."""
    camera = S.DepthCamera(width=64, height=48)
    mount = S.CameraMount.from_model(scene.model, camera.name)
    robot_bodies = {scene.model.body(b).id for b in scene.robot.body_names}
    data = scene.start_data()
    for view in S.DEFAULT_VIEWS:
        q, aux = S.view_joints(scene, view, scene.qpos_start)
        hits = S.cast_rays(sensing, scene, camera, q, aux, scene.qpos_start)
        intr = camera.intrinsics(scene.model)
        pos, rot = S.camera_pose(scene.robot, mount, q, aux)
        points = S.depth_to_points(hits.depth, intr, pos, rot)
        geoms = hits.geom[np.isfinite(hits.depth)]
        assert len(points) > 1000
        assert not any(int(scene.model.geom_bodyid[g]) in robot_bodies for g in geoms)
        for g in np.unique(geoms):
            on = points[geoms == g]
            if scene.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                dist = on[:, 2] - data.geom_xpos[g][2]
            else:  # on a box's surface the largest |local coordinate| - half extent is 0
                assert scene.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
                local = (on - data.geom_xpos[g]) @ data.geom_xmat[g].reshape(3, 3)
                dist = np.max(np.abs(local) - scene.model.geom_size[g], axis=1)
            np.testing.assert_allclose(dist, 0.0, atol=1e-6)


def test_noise_model_statistics_and_dropouts(scene, sensing):
    camera = S.DepthCamera(width=160, height=120)
    noise = S.NoiseModel()
    view = S.TABLE_VIEWS[0]
    q, aux = S.view_joints(scene, view, scene.qpos_start)
    hits = S.cast_rays(sensing, scene, camera, q, aux, scene.qpos_start)
    noisy = S.add_noise(hits, noise, np.random.default_rng(1))
    np.testing.assert_array_equal(noisy, S.add_noise(hits, noise, np.random.default_rng(1)))
    assert not np.array_equal(
        noisy, S.add_noise(hits, noise, np.random.default_rng(2)), equal_nan=True
    )
    valid = np.isfinite(noisy)
    # no return at grazing incidence or in occlusion shadows
    with np.errstate(invalid="ignore"):
        grazing = hits.incidence > np.deg2rad(noise.max_incidence_deg)
    assert grazing.any() and not valid[grazing].any()
    assert not valid[S.occlusion_shadow(hits.depth, noise.edge_jump)].any()
    # random dropouts at the configured rate, far from edges and grazing
    plain = np.isfinite(hits.depth) & ~grazing & (hits.depth < noise.max_range)
    plain &= ~S.occlusion_shadow(hits.depth, noise.edge_jump)
    assert 1 - valid[plain].mean() == pytest.approx(noise.random_dropout, abs=0.005)
    # normalised residuals are standard normal: the model's sigma grows with depth squared
    z = (noisy - hits.depth)[plain & valid] / noise.axial_sigma(
        hits.depth[plain & valid], hits.incidence[plain & valid]
    )
    assert abs(z.mean()) < 0.02 and z.std() == pytest.approx(1.0, abs=0.02)
    assert noise.axial_sigma(np.array(2.0), np.array(0.3)) > 3 * noise.axial_sigma(
        np.array(0.7), np.array(0.3)
    )
    # the noiseless model returns the exact depth of every hit (NaN where nothing is hit)
    exact = S.add_noise(hits, S.NOISELESS, np.random.default_rng(0))
    np.testing.assert_array_equal(exact, hits.depth)


def test_sense_is_reproducible_and_leaves_the_scene_alone(scene):
    before = scene.qpos_start.copy()
    views = S.TABLE_VIEWS[:1]
    camera = S.DepthCamera(width=80, height=60)
    a = S.sense(scene, 5, views=views, camera=camera)[0]
    b = S.sense(scene, 5, views=views, camera=camera)[0]
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(scene.qpos_start, before)
    assert a.depth.shape == (60, 80) and np.isfinite(a.depth).mean() > 0.4


def test_view_outside_joint_range_is_refused(scene):
    with pytest.raises(ConfigurationError, match="head_tilt_joint"):
        S.sense(scene, views=(S.View("up", head_pan=0.0, head_tilt=2.0),))
    with pytest.raises(ConfigurationError, match="arm_lift"):
        S.sense(scene, views=(S.View("high", head_pan=0.0, head_tilt=0.0, arm_lift=1.0),))


# --------------------------------------------------------------------------- building blocks


def test_ransac_plane_recovers_a_small_plane_among_clutter():
    rng = np.random.default_rng(0)
    big = np.column_stack([rng.uniform(-2, 2, (20000, 2)), rng.normal(0.0, 0.002, 20000)])
    small_tilt = np.deg2rad(2.0)
    xy = rng.uniform(-0.2, 0.2, (1500, 2))
    small = np.column_stack([xy + np.array([1.0, 1.0]), 0.8 + np.tan(small_tilt) * xy[:, 0]])
    small[:, 2] += rng.normal(0.0, 0.001, len(small))
    wall = np.column_stack([rng.uniform(-1, 1, 5000), np.full(5000, 1.5), rng.uniform(0, 1, 5000)])
    points = np.concatenate([big, small, wall])
    active = np.ones(len(points), dtype=bool)
    active[:20000] = False  # the big plane found already
    plane, inliers = P.ransac_plane(
        points, rng, threshold=0.006, max_tilt_deg=3.0, active=active, hypotheses=256
    )
    assert np.rad2deg(np.arccos(plane.normal[2])) == pytest.approx(2.0, abs=0.3)
    assert inliers[20000:21500].mean() > 0.99 and not inliers[:20000].any()
    assert inliers[21500:].mean() < 0.02


def test_min_area_rectangle_of_a_rotated_rectangle():
    rng = np.random.default_rng(1)
    angle, half, centre = 0.4, np.array([0.05, 0.02]), np.array([0.3, -0.1])
    uv = rng.uniform(-1, 1, (3000, 2)) * half
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    c, a, h = P.min_area_rectangle(uv @ rot.T + centre)
    np.testing.assert_allclose(c, centre, atol=1e-3)
    assert np.rad2deg(abs(a - angle)) < 0.5
    np.testing.assert_allclose(h, half, atol=1e-3)


def _surface_samples(shape: str, centre, rng, count=4000):
    """Points on the top and the sides of a box 6 x 10 x 12 cm or a cylinder r 4 cm, h 12 cm
    standing on z = 0, as seen from everywhere."""
    h = 0.12
    if shape == "box":
        half = np.array([0.03, 0.05])
        top = np.column_stack([rng.uniform(-1, 1, (count, 2)) * half, np.full(count, h)])
        side_u = rng.uniform(-1, 1, count)
        face = rng.integers(0, 4, count)
        xy = np.where(
            (face < 2)[:, None],
            np.column_stack([np.where(face == 0, -1, 1) * half[0], side_u * half[1]]),
            np.column_stack([side_u * half[0], np.where(face == 2, -1, 1) * half[1]]),
        )
    else:
        r = np.sqrt(rng.uniform(0, 1, count)) * 0.04
        t = rng.uniform(0, 2 * np.pi, count)
        top = np.column_stack([r * np.cos(t), r * np.sin(t), np.full(count, h)])
        t = rng.uniform(0, 2 * np.pi, count)
        xy = 0.04 * np.column_stack([np.cos(t), np.sin(t)])
    side = np.column_stack([xy, rng.uniform(0.0, h, count)])
    return np.concatenate([top, side]) + np.append(centre, 0.0)


@pytest.mark.parametrize("shape", ["box", "capsule"])
def test_fit_object_on_synthetic_clouds(shape):
    rng = np.random.default_rng(2)
    centre = np.array([0.8, 0.1])
    points = _surface_samples("box" if shape == "box" else "cylinder", centre, rng)
    table = P.Plane(normal=np.array([0.0, 0.0, 1.0]), offset=0.0, num_inliers=0)
    camera = np.array([0.0, 0.0, 1.0])
    obj = P.fit_object(points, camera, table, np.zeros(2), P.PerceptionConfig())
    assert obj.shape == shape
    np.testing.assert_allclose(obj.center, [*centre, 0.06], atol=1e-3)
    expected = [0.03, 0.05, 0.06] if shape == "box" else [0.04, 0.04, 0.06]
    np.testing.assert_allclose(obj.half, expected, atol=1.5e-3)
    np.testing.assert_allclose(obj.rot.T @ obj.rot, np.eye(3), atol=1e-12)
    assert np.linalg.det(obj.rot) == pytest.approx(1.0)
    assert obj.rot[:2, 0] @ centre > 0  # the first axis points away from the robot


def test_radius_clusters_separate_what_is_apart():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 0.01, (500, 3))
    b = rng.normal(0, 0.01, (300, 3)) + np.array([0.2, 0.0, 0.0])
    groups = P.radius_clusters(np.concatenate([a, b]), 0.02)
    assert [len(g) for g in groups[:2]] == [500, 300]
    assert set(groups[0]) == set(range(500))


# --------------------------------------------------------------------------- against ground truth


@pytest.mark.parametrize("seed", ACCURACY_SEEDS)
def test_perception_matches_ground_truth(seed):
    scene = random_scene(seed)
    perception = P.perceive(scene, seed, pick_rule=P.matching_scene_object(scene))
    truth = true_objects(scene)
    assert abs(perception.table.height - true_table_height(scene)) < 0.005
    assert len(perception.objects) == len(truth)  # every object found, no phantom
    matched = set()
    for name, (pos, rot, half) in truth.items():
        errors = [np.linalg.norm(o.center - pos) for o in perception.objects]
        i = int(np.argmin(errors))
        matched.add(i)
        assert errors[i] < 0.01, name
        assert yaw_error_deg(perception.objects[i], rot, half) < 5.0, name
        np.testing.assert_allclose(np.sort(perception.objects[i].half), np.sort(half), atol=0.006)
        if name == scene.pick_object:
            assert i == perception.pick_index
    assert len(matched) == len(truth)
    place_pos, place_rot = scene.site_pose(scene.place_target)
    np.testing.assert_allclose(perception.place_pos, place_pos, atol=0.015)
    np.testing.assert_allclose(perception.place_rot, place_rot, atol=0.02)
    floor = perception.floor
    assert floor is not None and abs(floor.height) < 0.005
    model, data = scene.model, scene.start_data()
    boards = [g for g in range(model.ngeom) if model.geom(g).name.startswith("shelf_board")]
    tops = [data.geom_xpos[g][2] + model.geom_size[g][2] for g in boards]
    for rack in perception.racks:  # every rack is a real board
        assert min(abs(rack.height - t) for t in tops) < 0.005
    assert perception.top_rack.height == pytest.approx(max(tops), abs=0.005)


def test_default_scene_model_for_planning(scene, default_perception):
    perception = default_perception
    obstacles = perception.obstacles
    assert obstacles.names[:2] == ("floor", "table")
    assert perception.pick_name == scene.pick_object
    assert obstacles.body_names.count(scene.pick_object) == 1
    truth = true_objects(scene)
    # the true centre of every object is inside its perceived obstacle; the place target is
    # free space (only planes below it)
    centres = np.stack([pos for pos, _, _ in truth.values()])
    dist = np.asarray(point_obstacle_distance(centres, obstacles))
    assert np.all(dist.min(axis=1) < 0)
    place = scene.site_pose(scene.place_target)[0]
    clearance = np.asarray(point_obstacle_distance(place, obstacles))
    assert np.all(clearance[~np.asarray(obstacles.is_plane)] > 0.05)
    # the table's top is the perceived top, its box reaches the floor
    t = obstacles.index("table")
    top = float(obstacles.center[t][2] + obstacles.half[t][2])
    assert top == pytest.approx(true_table_height(scene), abs=0.005)
    assert float(obstacles.center[t][2] - obstacles.half[t][2]) == pytest.approx(0.0, abs=0.005)
    # switching the pick object off keeps the shapes
    off = obstacles.without(scene.pick_object)
    assert len(off) == len(obstacles) and int(np.sum(~np.asarray(off.active))) == 1


def test_perceived_task_for_the_planner(scene, default_perception):
    task = P.task_from_perception(default_perception, scene)
    obj = default_perception.pick
    assert task.pick_object == scene.pick_object
    assert {task.pick_support, task.place_support} <= set(task.obstacles.names)
    assert task.grasps
    hand = default_hand()
    for grasp in task.grasps:  # the perceived box's centre between the pads, the palm off it
        offset = grasp.pick_rot.T @ (obj.center - grasp.pick_pos)  # in the palm frame
        deepest = hand.pad_depth[1] - PAD_TIP_MARGIN
        assert hand.pad_depth[0] <= offset[2] <= deepest + 1e-9
        assert abs(offset[1]) < 1e-9  # midway between the pads
        # the palm the clearance off the box, closer only to keep a deep box inside the pads
        near = MIN_CLEARANCE if offset[2] > deepest - 1e-9 else CLEARANCE
        assert grasp.standoff >= near - 1e-9
        if grasp.kind == "side":  # approached from the robot's side
            assert grasp.pick_pos[0] < obj.center[0]
    # the carried spheres cover the perceived box's corners
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * task.object_half
    centres, radii = np.asarray(task.object_spheres.center), np.asarray(task.object_spheres.radius)
    gaps = np.linalg.norm(corners[:, None] - centres[None], axis=-1) - radii
    assert np.all(gaps.min(axis=1) <= 1e-3)


def test_pick_rules(scene, default_perception):
    objects, robot_xy = default_perception.objects, default_perception.robot_xy
    nearest = P.nearest_to_robot(objects, robot_xy)
    distances = [np.linalg.norm(o.center[:2] - robot_xy) for o in objects]
    assert nearest == int(np.argmin(distances))
    size = scene.model.geom_size[scene.model.geom("cracker_box").id]
    cracker = P.matching_size(size)(objects, robot_xy)
    assert np.linalg.norm(objects[cracker].center - true_objects(scene)["cracker_box"][0]) < 0.01
    with pytest.raises(ConfigurationError, match="pick rule returned"):
        P.perceive(scene, 0, views=S.TABLE_VIEWS, pick_rule=lambda objs, xy: len(objs))


# --------------------------------------------------------------------------- degenerate input


def _empty_table(scene):
    """The scene with every object moved off the table, far across the room on the floor."""
    qpos = scene.qpos_start.copy()
    for i, name in enumerate(scene.object_names()):
        adr = scene.model.jnt_qposadr[scene.model.body_jntadr[scene.model.body(name).id]]
        qpos[adr : adr + 3] = [4.0 + 0.3 * i, -3.0, 0.2]
    return dataclasses.replace(scene, qpos_start=qpos)


def test_no_object_on_the_table_is_a_clear_error(scene):
    with pytest.raises(P.PerceptionError, match="no object on the table"):
        P.perceive(_empty_table(scene), 0, views=S.TABLE_VIEWS)


@pytest.mark.parametrize("fill", ["nan", "empty", "zero"])
def test_empty_or_invalid_depth_is_a_clear_error(scene, fill):
    frame = S.sense(scene, 0, views=S.TABLE_VIEWS[:1], camera=S.DepthCamera(width=8, height=6))[0]
    if fill == "empty":
        frame = dataclasses.replace(frame, depth=np.zeros((0, 0)))
        match = "empty"
    else:
        value = np.nan if fill == "nan" else 0.0
        frame = dataclasses.replace(frame, depth=np.full_like(frame.depth, value))
        match = "no valid depth"
    with pytest.raises(P.PerceptionError, match=match):
        P.perceive_frames([frame, frame], scene.robot)
    with pytest.raises(P.PerceptionError, match="at least one frame"):
        P.perceive_frames([], scene.robot)


def test_no_table_and_no_rack_are_clear_errors(scene):
    sky = S.View("sky", head_pan=0.0, head_tilt=0.5)
    with pytest.raises(P.PerceptionError, match=r"no table found|no valid depth"):
        P.perceive(scene, 0, views=(sky,), camera=S.DepthCamera(width=40, height=30))
    table_only = P.perceive(scene, 0, views=S.TABLE_VIEWS)
    assert table_only.racks == () and table_only.place_pos is None
    with pytest.raises(P.PerceptionError, match="no shelf rack"):
        P.task_from_perception(table_only, scene)
