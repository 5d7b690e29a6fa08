"""The sphere collision model against MuJoCo's own collision detection and finite differences."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import random_configurations

import jaxplan
from jaxplan import collision
from jaxplan.collision import (
    attach_object,
    clearances,
    collision_residual_one,
    collision_residual_per_sphere_one,
    obstacles_from_model,
    robot_spheres,
    sphere_obstacle_clearance,
    sphere_pair_clearance,
)

SHAPES_XML = """
<mujoco>
  <worldbody>
    <body name="probe" mocap="true"><geom name="probe" type="sphere" size="{radius}"/></body>
    <body name="target" mocap="true">
      <geom name="box" type="box" size="0.12 0.05 0.2"/>
    </body>
    <body name="target_capsule" mocap="true" pos="5 0 0">
      <geom name="capsule" type="capsule" size="0.04 0.15"/>
    </body>
    <body name="target_sphere" mocap="true" pos="-5 0 0">
      <geom name="sphere" type="sphere" size="0.07"/>
    </body>
    <geom name="plane" type="plane" size="0 0 1" pos="0 0 -3" zaxis="0.3 -0.2 1"/>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("target", ["box", "capsule", "sphere", "plane"])
def test_sphere_distances_match_mj_geom_distance(target):
    radius = 0.05
    model = mujoco.MjModel.from_xml_string(SHAPES_XML.format(radius=radius))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(["box", "capsule", "sphere", "plane"].index(target))
    probe, goal = model.geom("probe").id, model.geom(target).id
    body = model.geom_bodyid[goal]
    mocap = model.body_mocapid[body]
    checked = penetrating = 0
    for _ in range(300):
        if mocap >= 0:
            quat = rng.normal(size=4)
            data.mocap_quat[mocap] = quat / np.linalg.norm(quat)
        anchor = data.mocap_pos[mocap] if mocap >= 0 else np.array([0.0, 0.0, -3.0])
        data.mocap_pos[0] = anchor + rng.uniform(-0.3, 0.3, size=3)
        mujoco.mj_kinematics(model, data)
        want = mujoco.mj_geomDistance(model, data, probe, goal, 10.0, None)
        obstacles = obstacles_from_model(model, data, exclude_bodies=("probe",))
        got = sphere_obstacle_clearance(
            jnp.asarray(data.geom_xpos[probe]), jnp.asarray(radius), obstacles
        )[obstacles.index(target)]
        assert abs(float(got) - want) < 1e-6, (target, float(got), want)
        checked += 1
        penetrating += want < 0
    assert penetrating > 10  # both sides of the surface were exercised
    assert checked - penetrating > 10


def _planning_state(scene, q, aux):
    model, robot = scene.model, scene.robot
    data = mujoco.MjData(model)
    data.qpos[:] = scene.qpos_start
    values = np.asarray(jaxplan.joint_values(robot, q, aux))
    data.qpos[robot.qpos_addresses(model)] = values
    mujoco.mj_forward(model, data)
    return data


def _robot_contacts(scene, data):
    robot_bodies = {scene.model.body(n).id for n in scene.robot.body_names}
    hits = []
    for c in data.contact[: data.ncon]:
        b1, b2 = scene.model.geom_bodyid[c.geom1], scene.model.geom_bodyid[c.geom2]
        if c.dist < 0 and (b1 in robot_bodies or b2 in robot_bodies):
            hits.append((scene.model.geom(c.geom1).name, scene.model.geom(c.geom2).name, c.dist))
    return hits


def test_no_false_free_on_10000_random_configurations(scene, robot):
    """Wherever jaxplan reports every clearance >= 0, MuJoCo's collision detection on the real
    geoms finds no robot-scene or robot-robot contact (its excluded pairs are the allowed ones)."""
    count = 10_000
    rng = np.random.default_rng(11)
    qs = random_configurations(robot, count, seed=12)
    qs[:, 0] = rng.uniform(-0.3, 0.9, count)  # around the table and the shelf
    qs[:, 1] = rng.uniform(-0.6, 1.0, count)
    aux_range = np.array([scene.model.joint(n).range for n in robot.aux_joint_names])
    auxes = rng.uniform(aux_range[:, 0], aux_range[:, 1], size=(count, len(aux_range)))
    obstacles = scene.obstacles()
    minimum = np.asarray(
        jax.vmap(lambda c: c.minimum())(clearances(robot, qs, obstacles, aux=auxes))
    )
    free = np.flatnonzero(minimum >= 0.0)
    false_free, near = [], 0
    for i in free:
        data = _planning_state(scene, qs[i], auxes[i])
        hits = _robot_contacts(scene, data)
        if hits:
            false_free.append((i, hits))
        near += minimum[i] < 0.05
    assert not false_free, false_free[:5]
    assert len(free) > 1000, len(free)  # the test must see many free configurations...
    assert near > 200, near  # ...and many that pass close to something
    # and MuJoCo does find contacts among the others, so the test could fail
    colliding = sum(
        bool(_robot_contacts(scene, _planning_state(scene, qs[i], auxes[i]))) for i in range(300)
    )
    assert colliding > 30


def test_spheres_cover_their_links(scene, robot):
    """Every surface sample of every robot collision geom lies inside a sphere of its link."""
    from jaxplan.spheres import body_primitives, surface_samples

    for b, name in enumerate(robot.body_names):
        prims = body_primitives(scene.model, scene.model.body(name).id)
        if not prims:
            continue
        samples = surface_samples(prims, spacing=0.01, seed=123)  # not the fitting's samples
        mine = np.asarray(robot.sphere_body) == b
        centers, radii = (
            np.asarray(robot.sphere_center)[mine],
            np.asarray(robot.sphere_radius)[mine],
        )
        gap = np.min(np.linalg.norm(samples[:, None] - centers[None], axis=2) - radii[None], axis=1)
        assert gap.max() <= 0.002, (name, gap.max())


def test_sphere_count_and_protrusion_report():
    import json

    data = json.loads(jaxplan.hsr_spheres().read_text())
    assert (
        30 <= len(data["spheres"]) <= 100
    )  # the issue asks for about 30-100; see spheres.json settings
    for link, report in data["report"]["links"].items():
        # the final coverage check may grow a sphere by up to half the 12 mm sample spacing
        assert report["protrusion_sampled_m"] <= report["max_protrusion_setting_m"] + 0.006, link
    links = {s["link"] for s in data["spheres"]}
    assert {"hand_l_finger_link", "hand_r_finger_link"} <= links


def test_self_collision_pairs_are_computed_not_adjacent(robot):
    import json

    data = json.loads(jaxplan.hsr_spheres().read_text())
    decisions = {k: v["decision"] for k, v in data["report"]["pairs"].items()}
    assert decisions["base_link / arm_lift_link"] == "adjacent"
    assert decisions["arm_flex_link / torso_lift_link"] == "never collides"
    for a, b in data["self_collision_pairs"]:
        assert decisions[f"{a} / {b}"] == "checked"
    assert robot.self_pairs.shape[0] > 0
    body = np.asarray(robot.sphere_body)
    pairs = np.asarray(robot.self_pairs)
    for a, b in body[pairs]:
        assert robot.body_parent[a] != b and robot.body_parent[b] != a


def test_robot_spheres_follow_the_links(robot):
    qs = random_configurations(robot, 5, seed=13)
    centers, radii = robot_spheres(robot, qs)
    positions, rotations = jaxplan.forward_kinematics(robot, qs)
    body = np.asarray(robot.sphere_body)
    want = np.asarray(positions)[:, body] + np.einsum(
        "bsij,sj->bsi", np.asarray(rotations)[:, body], np.asarray(robot.sphere_center)
    )
    np.testing.assert_allclose(centers, want, atol=1e-12)
    np.testing.assert_allclose(radii[0], robot.sphere_radius)


def test_excluding_and_adding_objects(scene, robot):
    obstacles = scene.obstacles()
    without = obstacles.without(scene.pick_object)
    c = clearances(robot, scene.q_start, without)
    assert np.all(np.isinf(np.asarray(c.robot_scene)[:, without.index("juice_box")]))
    assert np.all(np.isfinite(np.asarray(c.robot_scene)[:, without.index("soup_can")]))
    with pytest.raises(jaxplan.FrameNotFoundError, match="available"):
        obstacles.without("banana")
    extra = collision.obstacles_from_entries(
        [
            collision.rounded_box(
                np.array([0.05, 0.05, 0.05]), 0.0, [0.3, 0.0, 0.7], np.eye(3), "crate", "crate"
            )
        ]
    )
    more = obstacles.concatenate(extra)
    assert len(more) == len(obstacles) + 1
    c = clearances(robot, scene.q_start, more)
    assert float(np.min(np.asarray(c.robot_scene)[:, more.index("crate")])) < 0  # it is in the hand


def test_carried_object_moves_with_the_hand_and_skips_the_fingers(scene, robot):
    """Attach the juice box 6 cm in front of the palm, as held between the pads; its spheres
    move with the hand, are checked against the scene and the arm, not against the hand."""
    spheres = scene.object_spheres(scene.pick_object)
    carried = attach_object(spheres, (np.array([0.0, 0.0, 0.06]), np.eye(3)))
    obstacles = scene.obstacles().without(scene.pick_object)
    q = scene.q_start
    c = clearances(robot, q, obstacles, carried)
    hand = np.asarray(robot.sphere_holds_object)
    assert np.all(np.isinf(np.asarray(c.object_robot)[:, hand]))
    assert np.all(np.isfinite(np.asarray(c.object_robot)[:, ~hand]))
    # compare with MuJoCo: put the real box where the carried spheres say it is
    palm_pos, palm_rot = (np.asarray(x) for x in jaxplan.frame_pose(robot, q, "hand_palm_link"))
    model = scene.model
    data = scene.start_data()
    adr = model.joint(f"{scene.pick_object}_joint").qposadr[0]
    data.qpos[adr : adr + 3] = palm_pos + palm_rot @ [0.0, 0.0, 0.06]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, palm_rot.reshape(-1))
    data.qpos[adr + 3 : adr + 7] = quat
    mujoco.mj_kinematics(model, data)
    box = model.geom(scene.pick_object).id
    for name in ("table_top", "shelf_board_3", "soup_can"):
        true = mujoco.mj_geomDistance(model, data, box, model.geom(name).id, 10.0, None)
        ours = float(np.min(np.asarray(c.object_scene)[:, obstacles.index(name)]))
        assert ours <= true + 1e-9  # conservative
        assert ours >= true - 0.021  # within the protrusion
    # moving the arm moves the object
    q2 = q.copy()
    q2[robot.planning_joint_names.index("arm_lift_joint")] += 0.2
    c2 = clearances(robot, q2, obstacles, carried)
    lift = (
        np.asarray(c2.object_scene)[:, obstacles.index("floor")]
        - np.asarray(c.object_scene)[:, obstacles.index("floor")]
    )
    np.testing.assert_allclose(lift, 0.2, atol=1e-9)


def test_hinge_and_smooth_hinge():
    d = jnp.array([-0.1, 0.0, 0.005, 0.015, 0.05])
    np.testing.assert_allclose(collision.hinge(d, 0.02), [0.12, 0.02, 0.015, 0.005, 0.0])
    smooth = collision.smooth_hinge(d, 0.02, width=0.01)
    np.testing.assert_allclose(smooth, [0.115, 0.015, 0.01, 0.00125, 0.0], atol=1e-15)
    grad = jax.grad(lambda x: collision.smooth_hinge(x, 0.02, 0.01).sum())(d)
    np.testing.assert_allclose(grad, [-1.0, -1.0, -1.0, -0.5, 0.0])


def test_gradients_are_finite_at_contact_and_coincident_centres():
    c = jnp.array([0.1, 0.2, 0.3])
    g = jax.grad(lambda x: sphere_pair_clearance(x, 0.05, c, 0.05))(c)
    assert np.all(np.isfinite(g))
    rot, half = jnp.eye(3), jnp.array([0.1, 0.2, 0.3])
    for point in (jnp.zeros(3), jnp.array([0.1, 0.0, 0.0]), jnp.array([0.1, 0.2, 0.3])):
        g = jax.grad(lambda p: collision.rounded_box_distance(p, jnp.zeros(3), rot, half, 0.0))(
            point
        )
        assert np.all(np.isfinite(g)), point


@pytest.mark.parametrize("smooth", [True, False])
def test_residual_gradient_against_central_differences(scene, robot, smooth):
    obstacles = scene.obstacles()
    qs = random_configurations(robot, 10, seed=14)
    qs[:, 0], qs[:, 1] = 0.35, 0.0  # near the table

    def residual(q):
        return collision_residual_one(robot, q, obstacles, 0.05, smooth=smooth)

    jac = jax.jit(jax.jacfwd(residual))
    h = 1e-6
    for q in qs:
        r0 = np.asarray(residual(q))
        assert np.all(np.isfinite(np.asarray(jac(q))))
        active = r0 > 1e-3  # away from the hinge's kink, where the derivative is defined
        for k in range(8):
            e = np.zeros(8)
            e[k] = h
            fd = (np.asarray(residual(q + e)) - np.asarray(residual(q - e))) / (2 * h)
            np.testing.assert_allclose(np.asarray(jac(q))[active, k], fd[active], atol=1e-6)


def test_per_sphere_residual_has_the_same_penalty(scene, robot):
    obstacles = scene.obstacles()
    carried = attach_object(
        scene.object_spheres(scene.pick_object), (np.array([0, 0, 0.06]), np.eye(3))
    )
    for q in random_configurations(robot, 20, seed=15):
        q[:2] = 0.35, 0.0
        full = collision_residual_one(robot, q, obstacles.without("juice_box"), 0.05, carried)
        folded = collision_residual_per_sphere_one(
            robot, q, obstacles.without("juice_box"), 0.05, carried
        )
        np.testing.assert_allclose(
            np.sum(np.square(folded)), np.sum(np.square(full)), rtol=1e-10, atol=1e-14
        )
        g = jax.grad(
            lambda x: jnp.sum(collision_residual_per_sphere_one(robot, x, obstacles, 0.05) ** 2)
        )(q)
        assert np.all(np.isfinite(np.asarray(g)))
