"""The sphere collision model against MuJoCo's own collision detection and finite differences.

Every number here comes from the collision kernel the solver runs (``jaxplan.collision``):
``box_distance_and_gradient`` against ``mj_geomDistance``, ``min_clearance`` against MuJoCo's
contacts, and the reference clearances against the solver's rows.
"""

import dataclasses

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
    box_distance_and_gradient,
    box_distance_and_slopes,
    check_everything,
    checked_distances,
    clearances,
    collision_residual_one,
    collision_rows,
    collision_rows_and_jacobian,
    obstacles_from_entries,
    obstacles_from_model,
    robot_spheres,
    rounded_box,
    sphere_centres,
    sphere_model,
    sphere_pair_clearance,
)
from jaxplan.kinematics import fk_one
from jaxplan.problem import (
    build_problem,
    check_configurations,
    chord_bounds,
    collision_rows_at,
    min_clearance_at,
    swept_bound,
    swept_clearance,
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
        obstacles = obstacles_from_model(model, data, exclude_bodies=("probe",))
        fromto = np.zeros(6)
        want = mujoco.mj_geomDistance(model, data, probe, goal, 10.0, fromto)
        distance, gradient = box_distance_and_gradient(
            jnp.asarray(data.geom_xpos[probe])[None], obstacles
        )
        got = distance[0, obstacles.index(target)] - radius
        assert abs(float(got) - want) < 1e-6, (target, float(got), want)
        if want > 0.01:  # apart: the gradient points from the target's nearest point to the probe
            away = fromto[:3] - fromto[3:]
            np.testing.assert_allclose(
                gradient[0, obstacles.index(target)], away / np.linalg.norm(away), atol=1e-4
            )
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
    """Wherever the solver's kernel reports every clearance >= 0 (the minimum of its
    ``checked_distances``, what the solver's success test takes), MuJoCo's collision detection on the real geoms finds no
    robot-scene or robot-robot contact (its excluded pairs are the allowed ones)."""
    count = 10_000
    rng = np.random.default_rng(11)
    qs = random_configurations(robot, count, seed=12)
    qs[:, 0] = rng.uniform(-0.3, 0.9, count)  # around the table and the shelf
    qs[:, 1] = rng.uniform(-0.6, 1.0, count)
    aux_range = np.array([scene.model.joint(n).range for n in robot.aux_joint_names])
    auxes = rng.uniform(aux_range[:, 0], aux_range[:, 1], size=(count, len(aux_range)))
    obstacles = scene.obstacles()
    check = check_everything(sphere_model(scene.spheres, robot), obstacles)
    minimum = np.asarray(
        jax.jit(jax.vmap(lambda q, a: checked_distances(robot, check, q, a).minimum()))(qs, auxes)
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

    spheres = scene.spheres
    for b, name in enumerate(robot.body_names):
        prims = body_primitives(scene.model, scene.model.body(name).id)
        if not prims:
            continue
        samples = surface_samples(prims, spacing=0.01, seed=123)  # not the fitting's samples
        mine = np.asarray(spheres.body) == b
        centers, radii = np.asarray(spheres.center)[mine], np.asarray(spheres.radius)[mine]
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


def test_self_collision_pairs_are_computed_not_adjacent(scene, robot):
    import json

    data = json.loads(jaxplan.hsr_spheres().read_text())
    decisions = {k: v["decision"] for k, v in data["report"]["pairs"].items()}
    assert decisions["base_link / arm_lift_link"] == "adjacent"
    assert decisions["arm_flex_link / torso_lift_link"] == "never collides"
    for a, b in data["self_collision_pairs"]:
        assert decisions[f"{a} / {b}"] == "checked"
    assert scene.spheres.self_pairs.shape[0] > 0
    body = np.asarray(scene.spheres.body)
    pairs = np.asarray(scene.spheres.self_pairs)
    for a, b in body[pairs]:
        assert robot.body_parent[a] != b and robot.body_parent[b] != a


def test_robot_spheres_follow_the_links(scene, robot):
    spheres = scene.spheres
    qs = random_configurations(robot, 5, seed=13)
    centers, radii = robot_spheres(robot, spheres, qs)
    positions, rotations = jaxplan.forward_kinematics(robot, qs)
    body = np.asarray(spheres.body)
    want = np.asarray(positions)[:, body] + np.einsum(
        "bsij,sj->bsi", np.asarray(rotations)[:, body], np.asarray(spheres.center)
    )
    np.testing.assert_allclose(centers, want, atol=1e-12)
    np.testing.assert_allclose(radii[0], spheres.radius)


def test_hand_is_the_spheres_of_the_hand_links(scene, robot):
    """``RobotSpheres.hand_links`` (the file's ``hand_links``) is the one definition of the
    hand: its spheres are those on these links, and they form the kernel's hand group."""
    spheres = scene.spheres
    assert spheres.hand_links == (
        "wrist_roll_link", "hand_palm_link", "hand_l_finger_link", "hand_r_finger_link"
    )  # fmt: skip
    links = np.array(robot.body_names)[np.asarray(spheres.body)]
    np.testing.assert_array_equal(spheres.in_hand, np.isin(links, spheres.hand_links))
    assert 0 < int(np.sum(spheres.in_hand)) < len(links)
    model = sphere_model(spheres, robot)
    np.testing.assert_array_equal(np.asarray(model.group) == collision.GROUP_HAND, spheres.in_hand)
    with pytest.raises(jaxplan.FrameNotFoundError, match="available"):
        collision.RobotSpheres.from_file(robot, {"spheres": [{"link": "tail", "center": [0, 0, 0],
                                                             "radius": 0.1}],
                                                 "self_collision_sphere_pairs": []})  # fmt: skip


def test_excluding_and_adding_objects(scene, robot):
    obstacles = scene.obstacles()
    without = obstacles.without(scene.pick_object)
    c = clearances(robot, scene.spheres, scene.q_start, without)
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
    c = clearances(robot, scene.spheres, scene.q_start, more)
    assert float(np.min(np.asarray(c.robot_scene)[:, more.index("crate")])) < 0  # it is in the hand


def test_carried_object_moves_with_the_hand_and_skips_the_fingers(scene, robot):
    """Attach the juice box 6 cm in front of the palm, as held between the pads; its spheres
    move with the hand, are checked against the scene and the arm, not against the hand."""
    spheres = scene.object_spheres(scene.pick_object)
    carried = attach_object(spheres, (np.array([0.0, 0.0, 0.06]), np.eye(3)))
    obstacles = scene.obstacles().without(scene.pick_object)
    q = scene.q_start
    c = clearances(robot, scene.spheres, q, obstacles, carried)
    hand = np.asarray(scene.spheres.in_hand)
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
    c2 = clearances(robot, scene.spheres, q2, obstacles, carried)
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
    check = check_everything(sphere_model(scene.spheres, robot), obstacles)
    qs = random_configurations(robot, 10, seed=14)
    qs[:, 0], qs[:, 1] = 0.35, 0.0  # near the table

    def residual(q):
        return collision_residual_one(robot, check, q, 0.05, smooth=smooth)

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


def test_per_sphere_rows_have_the_same_penalty(scene, robot):
    """The kernel's rows (one per sphere, everything checked) carry the penalty of the per-pair
    residual, carrying or not, and have finite gradients."""
    obstacles = scene.obstacles()
    carried = attach_object(
        scene.object_spheres(scene.pick_object), (np.array([0, 0, 0.06]), np.eye(3))
    )
    held = check_everything(
        sphere_model(scene.spheres, robot, carried), obstacles.without("juice_box")
    )
    free = check_everything(sphere_model(scene.spheres, robot), obstacles)
    for q in random_configurations(robot, 20, seed=15):
        q[:2] = 0.35, 0.0
        full = collision_residual_one(robot, held, q, 0.05)
        folded = collision_rows(robot, held, q, 0.05)
        np.testing.assert_allclose(
            np.sum(np.square(folded)), np.sum(np.square(full)), rtol=1e-10, atol=1e-14
        )
        g = jax.grad(lambda x: jnp.sum(collision_rows(robot, free, x, 0.05) ** 2))(q)
        assert np.all(np.isfinite(np.asarray(g)))


def test_distance_slopes_are_the_directional_derivatives(scene):
    """``box_distance_and_slopes``: the distance of ``box_distance_and_gradient`` and, per
    direction, its derivative along it, against central differences of the distance (points
    off every box's kinks)."""
    obstacles = scene.obstacles()
    rng = np.random.default_rng(8)
    points = jnp.asarray(rng.uniform([-0.5, -1.0, 0.0], [1.5, 1.0, 1.2], (200, 3)))
    directions = [jnp.asarray(rng.normal(size=(200, 3))) for _ in range(2)]
    d, slopes = box_distance_and_slopes(points, obstacles, directions)
    np.testing.assert_array_equal(
        np.asarray(d), np.asarray(box_distance_and_gradient(points, obstacles)[0])
    )
    h = 1e-6
    for v, slope in zip(directions, slopes, strict=True):
        ahead = np.asarray(box_distance_and_gradient(points + h * v, obstacles)[0])
        behind = np.asarray(box_distance_and_gradient(points - h * v, obstacles)[0])
        fd = (ahead - behind) / (2 * h)
        smooth = np.abs(fd - np.asarray(slope)) < 1e-3  # a kink between the two probes
        assert np.mean(smooth) > 0.99
        np.testing.assert_allclose(np.asarray(slope)[smooth], fd[smooth], atol=1e-6)


def test_a_given_obstacle_clearance_is_hinged_with_the_own_clearance_gradient(scene, robot):
    """``collision_rows(..., obstacle_clearance=b)`` (the solver's swept bound) hinges ``b``
    in place of each sphere's own obstacle clearances (its pairs' unchanged), and the closed-form
    Jacobian is that of the rows with ``b`` moving with the own clearances (``b - own`` held
    constant): against the rows assembled by hand from ``checked_distances`` and against
    forward-mode autodiff of the same rows."""
    check = check_everything(sphere_model(scene.spheres, robot), scene.obstacles())
    margin = 0.05
    num = check.spheres.radius.shape[0]
    shift = jnp.asarray(np.random.default_rng(3).uniform(0.0, 0.02, (num, len(check.obstacles))))
    compared = 0
    for q in random_configurations(robot, 8, seed=21):
        q[:2] = 0.35, 0.0
        q = jnp.asarray(q)

        def rows_moving(x):
            own = checked_distances(robot, check, x).obstacle
            return collision_rows(robot, check, x, margin, obstacle_clearance=own - shift)

        own = checked_distances(robot, check, q)
        bound = own.obstacle - shift
        obstacle_hinge = np.where(np.isfinite(bound), np.maximum(margin - bound, 0.0), 0.0)
        pair_hinge = np.where(np.isfinite(own.pair), np.maximum(margin - own.pair, 0.0), 0.0)
        by_hand = np.sqrt(np.sum(obstacle_hinge**2, 1) + np.sum(pair_hinge**2, 1))
        rows = collision_rows(robot, check, q, margin, obstacle_clearance=bound)
        np.testing.assert_allclose(np.asarray(rows), by_hand, rtol=1e-10, atol=1e-12)
        # every row and pair in the Jacobian's budget: exact
        rows2, jac = collision_rows_and_jacobian(robot, check, q, margin, num, 10**4,
                                                 obstacle_clearance=bound)  # fmt: skip
        np.testing.assert_allclose(np.asarray(rows2), by_hand, rtol=1e-10, atol=1e-12)
        active = by_hand > 1e-6  # a zero row has no derivative (its kink)
        compared += np.count_nonzero(active)
        np.testing.assert_allclose(np.asarray(jac)[active],
                                   np.asarray(jax.jacfwd(rows_moving)(q))[active],
                                   rtol=1e-8, atol=1e-10)  # fmt: skip
        # the own clearances given: the rows and Jacobian without any
        plain, plain_jac = collision_rows_and_jacobian(robot, check, q, margin, num, 10**4)
        same, same_jac = collision_rows_and_jacobian(robot, check, q, margin, num, 10**4,
                                                     obstacle_clearance=own.obstacle)  # fmt: skip
        np.testing.assert_allclose(np.asarray(same), np.asarray(plain), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(np.asarray(same_jac), np.asarray(plain_jac), rtol=1e-10,
                                   atol=1e-12)  # fmt: skip
    assert compared > 20


def _rows_from_reference(c, spheres, model, margin: float) -> np.ndarray:
    """Per sphere of ``model``, sqrt of the summed squared hinges of its pairs, assembled from
    the reference clearances ``c`` (by pair kind) and the partner table's pair owners."""
    num_robot = spheres.radius.shape[0]
    pair = {tuple(sorted(map(int, p))): float(d)
            for p, d in zip(np.asarray(spheres.self_pairs), np.asarray(c.self_pairs), strict=True)}  # fmt: skip
    object_robot = np.asarray(c.object_robot)
    for k, s in np.ndindex(*object_robot.shape):
        pair[s, num_robot + k] = float(object_robot[k, s])
    scene_part = np.concatenate([np.asarray(c.robot_scene), np.asarray(c.object_scene)])
    squares = np.sum(np.maximum(margin - scene_part, 0.0) ** 2, axis=1)
    partner, valid = np.asarray(model.partner), np.asarray(model.partner_valid)
    for s, k in zip(*np.nonzero(valid), strict=True):
        squares[s] += max(margin - pair[tuple(sorted((int(s), int(partner[s, k]))))], 0.0) ** 2
    return np.sqrt(squares)


@pytest.mark.parametrize("carrying", [False, True])
def test_reference_clearances_and_solver_rows_are_one_kernel(scene, robot, carrying):
    """On random configurations near the table, the solver's rows (``collision_rows_at`` of a
    problem that checks everything) equal sqrt(sum of squared hinges) of the reference per-pair
    clearances (``clearances``), row by row, and its smallest clearance is theirs."""
    margin = 0.05
    obstacles = scene.obstacles().without(scene.pick_object)
    carried = None
    if carrying:
        carried = attach_object(
            scene.object_spheres(scene.pick_object), (np.array([0, 0, 0.06]), np.eye(3))
        )
    problem = build_problem(robot, scene.spheres, obstacles, scene.q_start, 1, [],
                            interp_points=0, margin=margin, carried=carried,
                            pick_waypoint=0 if carrying else None)  # fmt: skip
    assert bool(problem.carrying[0]) == carrying
    qs = random_configurations(robot, 40, seed=16)
    qs[:, 0], qs[:, 1] = 0.35, 0.0
    c = clearances(robot, scene.spheres, qs, obstacles, carried)
    solver = jax.jit(
        jax.vmap(
            lambda q: (
                collision_rows_at(robot, problem, q, 0),
                min_clearance_at(robot, problem, q, 0),
            )
        )
    )
    rows, smallest = (np.asarray(x) for x in solver(jnp.asarray(qs)))
    for i in range(len(qs)):
        one = jax.tree_util.tree_map(lambda x, i=i: x[i], c)
        want = _rows_from_reference(one, scene.spheres, problem.spheres, margin)
        np.testing.assert_allclose(rows[i, :-1], want, rtol=1e-12, atol=1e-14)  # last: tilt
        assert smallest[i] == pytest.approx(float(one.minimum()), abs=1e-14)
    if not carrying:  # the tilt row bounds only what is carried
        assert np.all(rows[:, -1] == 0)
    active = int(np.sum(rows[:, :-1] > 0))
    assert active > 40  # many rows in contact: the comparison has something to compare
    if carrying:  # and the carried pairs are there
        assert np.all(
            np.isfinite(np.asarray(c.object_robot)[..., ~np.asarray(scene.spheres.in_hand)])
        )


def test_obstacles_in_slots_change_no_clearance_and_share_one_structure(scene, robot):
    """Padding the obstacles (``obstacle_slots``) leaves every row and clearance as it is, and
    problems of scenes whose obstacles differ in number and name get one pytree structure and
    the same leaf shapes (so one compiled solver)."""
    obstacles = scene.obstacles().without(scene.pick_object)
    crate = obstacles_from_entries(
        [rounded_box(np.full(3, 0.1), 0.0, [0.6, 0.4, 0.4], np.eye(3), "crate", "crate")]
    )
    more = obstacles.concatenate(crate)

    def problem(obs, slots):
        return build_problem(robot, scene.spheres, obs, scene.q_start, 1, [], interp_points=0,
                             margin=0.05, obstacle_slots=slots)  # fmt: skip

    plain, padded, padded_more = problem(obstacles, None), problem(obstacles, 8), problem(more, 8)
    assert (len(obstacles), len(more)) == (18, 19)  # the default scene's, and one more
    assert len(padded.obstacles) == len(padded_more.obstacles) == 24
    structure = jax.tree_util.tree_structure
    assert structure(problem(more, None)) != structure(plain)  # unpadded: a new program
    assert structure(padded_more) == structure(padded)
    shapes = [[np.shape(x) for x in jax.tree_util.tree_leaves(p)] for p in (padded, padded_more)]
    assert shapes[0] == shapes[1]
    qs = jnp.asarray(random_configurations(robot, 20, seed=3))
    rows = jax.jit(jax.vmap(lambda p, q: (collision_rows_at(robot, p, q, 0),
                                          min_clearance_at(robot, p, q, 0)),
                            in_axes=(None, 0)))  # fmt: skip
    for a, b in zip(rows(plain, qs), rows(padded, qs), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_the_swept_bound_is_below_the_clearance_all_along_each_chord(scene, robot):
    """``problem.chord_bounds``: for random waypoints near the table, each sphere's bound on
    its clearance to each obstacle along the straight line of its centre to the next check
    point is at most the clearance at 201 points of that line (ground truth by sampling), and
    it is tight for some (the bound is not vacuous)."""
    obstacles = scene.obstacles().without(scene.pick_object)
    problem = build_problem(robot, scene.spheres, obstacles, scene.q_start, 3, [],
                            interp_points=2, margin=0.005, sweep=1)  # fmt: skip
    Q = random_configurations(robot, 3, seed=5)
    Q[:, 0], Q[:, 1] = np.array([0.3, 0.45, 0.4]), np.array([0.0, 0.1, -0.1])
    Q = jnp.asarray(Q)
    here, low = (np.asarray(x) for x in chord_bounds(robot, problem, Q))
    configs = np.asarray(check_configurations(problem, Q))
    centres = np.stack([
        np.asarray(sphere_centres(problem.spheres, *fk_one(robot, jnp.asarray(q), robot.aux_default)))
        for q in configs
    ])  # fmt: skip
    radius = np.asarray(problem.spheres.radius)
    t = np.linspace(0.0, 1.0, 201)[:, None, None]
    tight = 0
    for c, after in enumerate(problem.check_after):
        if after == c:
            continue
        line = (1 - t) * centres[c][None] + t * centres[after][None]  # (201, S, 3)
        d, _ = box_distance_and_gradient(jnp.asarray(line.reshape(-1, 3)), problem.obstacles)
        d = np.asarray(d).reshape(len(t), len(radius), -1) - radius[None, :, None]
        checked = np.isfinite(here[c])
        truth = d.min(axis=0)[checked]
        bound = low[1, c][checked]
        assert np.all(bound <= truth + 1e-9)
        tight += int(np.sum(np.abs(bound - truth) < 1e-3))
        assert np.all(bound <= here[c][checked] + 1e-12)
    assert tight > 100
    # the solver's bound: the lower of the two chords' where checked, +inf elsewhere
    bound = np.asarray(swept_bound(robot, problem, Q))
    checked = np.isfinite(here)
    assert bound.shape == here.shape and np.array_equal(np.isfinite(bound), checked)
    np.testing.assert_array_equal(bound[checked], np.minimum(low[0], low[1])[checked])
    assert np.all(bound[checked] <= here[checked])
    assert np.min(bound[checked]) == float(swept_clearance(robot, problem, Q))
    off = dataclasses.replace(problem, sweep=0)
    assert swept_bound(robot, off, Q) is None
