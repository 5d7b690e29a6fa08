"""Randomised tasks: ``random_scene`` as it was measured, ``varied_task`` varied and solvable.

The checks of the varied scenes read the compiled model with MuJoCo (``mj_forward``'s contacts,
``mj_geomDistance``, forward kinematics) and name furniture by its geoms in
``models/scenes/pick_place.xml``, not through the generator's own helpers.
"""

import copy
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from jaxplan.grasps import grasp_candidates
from jaxplan.scenarios import (
    PLACE_GAP,
    REASONS,
    NoSolvableTaskError,
    VariedRanges,
    random_scene,
    varied_scene,
    varied_task,
)

SEEDS = range(50)
CLEARANCE = VariedRanges().clearance
START_GAP = VariedRanges().start_gap


# ----------------------------------------------------------------------- random_scene unchanged

# computed with random_scene of commit 5a34041 (before varied_task was added): the shelf body's
# position and the free objects' qpos (juice_box, cracker_box, soup_can, mustard_bottle)
RANDOM_SCENE_REFERENCE = {
    0: (
        [0.39108850619643626, 1.1404680070645805, 0.0],
        [0.7249168228723434, -0.24173618223573545, 0.48, 0.9823870631119166, 0.0, 0.0, 0.18685732051579704,
         0.975571561637762, 0.10663577576717986, 0.505, 0.751156062062326, 0.0, 0.0, 0.6601246627925812,
         0.8722149976103184, 0.4350724237877682, 0.45, 0.5467796131795579, 0.0, 0.0, 0.8372765699643177,
         0.7207667800476414, 0.35740427658756935, 0.495, 0.10531653081411525, 0.0, 0.0, -0.9944387504201954],
    ),
    7: (
        [0.3875286399814001, 1.2345820701454362, 0.0],
        [0.8130822828294232, -0.13739640500470407, 0.48, 0.9928205747127749, 0.0, 0.0, -0.11961315323573546,
         0.9645949647109533, -0.4947346954344253, 0.505, 0.5325643909167367, 0.0, 0.0, 0.8463894904401196,
         0.943179440050573, -0.032065047156279225, 0.45, 0.8145798222182826, 0.0, 0.0, -0.5800514746424071,
         0.9419453373798509, 0.12217922944116266, 0.495, 0.03467576610245773, 0.0, 0.0, 0.9993986147905187],
    ),
    123: (
        [0.40470555897444305, 1.1080731528203334, 0.0],
        [0.7464431847327133, -0.15781409465066515, 0.48, 0.9811528446143388, 0.0, 0.0, -0.19323326707684457,
         0.9473864618636166, 0.4233449980270564, 0.505, 0.7636088969518868, 0.0, 0.0, -0.6456790630769459,
         0.788590088299263, 0.3242415960974113, 0.45, 0.6222049829263921, 0.0, 0.0, -0.7828543665469128,
         0.9276107746257187, 0.1299402045896808, 0.495, 0.22608508848015213, 0.0, 0.0, 0.9741075570833653],
    ),
}  # fmt: skip


@pytest.mark.parametrize("seed", sorted(RANDOM_SCENE_REFERENCE))
def test_random_scene_is_unchanged(scene, seed):
    shelf_pos, objects_qpos = RANDOM_SCENE_REFERENCE[seed]
    task = random_scene(seed, scene)
    nq_robot = scene.model.nq - len(objects_qpos)
    np.testing.assert_allclose(
        task.model.body_pos[task.model.body("shelf").id], shelf_pos, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(task.qpos_start[nq_robot:], objects_qpos, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(task.qpos_start[:nq_robot], scene.qpos_start[:nq_robot])
    moved = [scene.model.body("shelf").id]
    others = [b for b in range(scene.model.nbody) if b not in moved]
    np.testing.assert_array_equal(task.model.body_pos[others], scene.model.body_pos[others])
    assert task.pick_object == scene.pick_object
    np.testing.assert_array_equal(task.model.site_pos, scene.model.site_pos)


# ----------------------------------------------------------------------- varied tasks


@pytest.fixture(scope="module")
def tasks(scene):
    return [varied_task(seed, scene) for seed in SEEDS]


def _model_state(task_scene):
    m = task_scene.model
    return (
        task_scene.pick_object,
        task_scene.qpos_start.copy(),
        m.body_pos.copy(),
        m.body_quat.copy(),
        m.site_pos.copy(),
        m.site_quat.copy(),
    )


def test_same_seed_same_task(scene, tasks):
    for seed in (0, 1, 17):
        again = varied_task(seed, scene)
        first = tasks[seed]
        for a, b in zip(_model_state(first.scene), _model_state(again.scene), strict=True):
            np.testing.assert_array_equal(a, b)
        assert again.rack == first.rack
        assert [(r.draw, r.reason) for r in again.rejections] == [
            (r.draw, r.reason) for r in first.rejections
        ]
    # the default base scene is the built-in one
    for a, b in zip(_model_state(varied_scene(5)), _model_state(tasks[5].scene), strict=True):
        np.testing.assert_array_equal(a, b)
    # and other seeds give other tasks
    assert not np.array_equal(tasks[0].scene.qpos_start, tasks[1].scene.qpos_start)


def _yaw(quat):
    return 2.0 * math.atan2(quat[3], quat[0])


def _wrap(angle):
    return (angle + math.pi) % (2 * math.pi) - math.pi


def test_distribution_varies(scene, tasks):
    table, shelf = scene.model.body("table").id, scene.model.body("shelf").id
    adr = [
        scene.model.jnt_qposadr[scene.model.joint(n).id] for n in ("base_x", "base_y", "base_yaw")
    ]
    start = np.array([t.scene.qpos_start[adr] for t in tasks])
    table_pos = np.array([t.scene.model.body_pos[table] for t in tasks])
    table_yaw = np.array([_yaw(t.scene.model.body_quat[table]) for t in tasks])
    shelf_pos = np.array([t.scene.model.body_pos[shelf] for t in tasks])
    shelf_yaw = np.array([_yaw(t.scene.model.body_quat[shelf]) for t in tasks])
    heading = np.arctan2(table_pos[:, 1] - start[:, 1], table_pos[:, 0] - start[:, 0])
    turn = np.array([_wrap(a) for a in start[:, 2] - heading])

    assert np.ptp(start[:, 0]) > 0.3 and np.ptp(start[:, 1]) > 0.5
    assert np.ptp(turn) > 4.0  # turned away from the table by up to +-pi
    assert np.ptp(table_pos[:, 0]) > 0.15 and np.ptp(table_pos[:, 1]) > 0.3
    assert np.ptp(table_yaw) > 1.0
    assert np.ptp(shelf_pos[:, 0]) > 0.5
    assert (shelf_pos[:, 1] > 0).sum() >= 10 and (shelf_pos[:, 1] < 0).sum() >= 10  # both sides
    side_yaw = np.array(
        [
            _wrap(y - (0 if p > 0 else math.pi))
            for y, p in zip(shelf_yaw, shelf_pos[:, 1], strict=True)
        ]
    )
    assert np.ptp(side_yaw) > 1.0
    assert len({t.scene.pick_object for t in tasks}) == 4
    assert len({t.rack for t in tasks}) == 4
    assert np.all(table_pos[:, 2] == 0) and np.all(shelf_pos[:, 2] == 0)  # on the floor


def _robot_and_hand(model):
    root = model.body("base_link").id
    hand = {model.body("wrist_roll_link").id}
    for b in range(model.nbody):
        if model.body_parentid[b] in hand:
            hand.add(b)
    collides = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
    robot = [g for g in collides if model.body_rootid[model.geom_bodyid[g]] == root]
    return (
        robot,
        {g for g in robot if model.geom_bodyid[g] in hand},
        [g for g in collides if g not in robot],
    )


def _box_corners(data, g, size):
    signs = np.array(np.meshgrid(*[(-1.0, 1.0)] * 3)).reshape(3, -1)
    return (
        data.geom_xpos[g][:, None] + data.geom_xmat[g].reshape(3, 3) @ (signs * size[:, None])
    ).T


def _boards(model):
    """(geom, bottom, top) of the shelf's horizontal boards, lowest first, by name."""
    names = [model.geom(g).name for g in range(model.ngeom)]
    names = [*sorted(n for n in names if n.startswith("shelf_board_")), "shelf_top"]
    out = []
    for name in names:
        g = model.geom(name).id
        z, h = model.geom_pos[g][2], model.geom_size[g][2]
        out.append((g, z - h, z + h))
    return out


def test_start_state_is_consistent(tasks):
    for task in tasks:
        model, data = task.scene.model, task.scene.start_data()
        robot, _, env = _robot_and_hand(model)
        objects = [model.body(n).id for n in task.scene.object_names()]
        table_top = model.geom("table_top").id
        # the only contacts: groceries on the table top, none penetrating (one standing at exactly
        # zero distance need not make a contact: resting is checked below from the geometry)
        for c in data.contact[: data.ncon]:
            g1, g2 = sorted((int(c.geom[0]), int(c.geom[1])))
            assert table_top in (g1, g2), (model.geom(g1).name, model.geom(g2).name)
            assert model.geom_bodyid[g1 if g2 == table_top else g2] in objects
            assert c.dist > -1e-9
        # every grocery upright on the table top, inside its edges
        top_z = data.geom_xpos[table_top][2] + model.geom_size[table_top][2]
        top_rot = data.geom_xmat[table_top].reshape(3, 3)
        for b in objects:
            (g,) = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b]
            np.testing.assert_allclose(data.xmat[b].reshape(3, 3)[:, 2], [0, 0, 1], atol=1e-12)
            corners = _box_corners(data, g, model.geom_size[g])
            assert abs(corners[:, 2].min() - top_z) < 1e-9
            local = (corners - data.geom_xpos[table_top]) @ top_rot
            assert np.all(np.abs(local[:, :2]) < model.geom_size[table_top][:2])
        # the robot starts clear of everything but the floor
        for r in robot:
            for e in env:
                if model.geom_type[e] != mujoco.mjtGeom.mjGEOM_PLANE:
                    assert mujoco.mj_geomDistance(model, data, r, e, 1.0, None) > START_GAP - 1e-6


def test_place_target_is_inside_a_free_rack(tasks):
    for task in tasks:
        model, data = task.scene.model, task.scene.start_data()
        shelf = model.body("shelf").id
        site = model.site(task.scene.place_target).id
        pick = model.body(task.scene.pick_object).id
        (g_pick,) = [g for g in range(model.ngeom) if model.geom_bodyid[g] == pick]
        half = model.geom_size[g_pick]
        rot = data.xmat[shelf].reshape(3, 3)
        local = rot.T @ (data.site_xpos[site] - data.xpos[shelf])
        boards = _boards(model)
        below = max(i for i, (_, _, top) in enumerate(boards) if top < local[2])
        assert below == task.rack
        assert abs(local[2] - (boards[below][2] + half[2] + PLACE_GAP)) < 1e-9  # resting height
        assert local[2] + half[2] < boards[below + 1][1]  # under the board above
        board = boards[below][0]
        np.testing.assert_allclose(local[:2], model.geom_pos[board][:2], atol=1e-12)  # centred
        # the site keeps its orientation in the shelf: +x into the rack (the shelf's +y)
        np.testing.assert_allclose(data.site_xmat[site].reshape(3, 3)[:, 0], rot[:, 1], atol=1e-12)
        # the object at the target, as the witness holds it, is clear of every geom
        d = mujoco.MjData(model)
        d.qpos[:] = task.witness.qpos["place"]
        mujoco.mj_forward(model, d)
        np.testing.assert_allclose(d.geom_xpos[g_pick], data.site_xpos[site], atol=1e-9)
        _, _, env = _robot_and_hand(model)
        for e in env:
            if e != g_pick:
                assert (
                    mujoco.mj_geomDistance(model, d, g_pick, e, 1.0, None) > 0.5 * PLACE_GAP - 1e-9
                )


def test_witnesses_reach_the_grasp_poses_without_collision(tasks):
    palm_name = "hand_palm_link"
    for task in tasks:
        model = task.scene.model
        grasp, qpos = task.witness.grasp, task.witness.qpos
        robot, hand, env = _robot_and_hand(model)
        pick = model.body(task.scene.pick_object).id
        (g_pick,) = [g for g in range(model.ngeom) if model.geom_bodyid[g] == pick]
        poses = {
            "pre_pick": (grasp.pre_pick_pos, grasp.pick_rot),
            "pick": (grasp.pick_pos, grasp.pick_rot),
            "pre_place": (grasp.pre_place_pos, grasp.place_rot),
            "place": (grasp.place_pos, grasp.place_rot),
        }
        d = mujoco.MjData(model)
        for key, (pos, rot) in poses.items():
            d.qpos[:] = qpos[key]
            mujoco.mj_forward(model, d)
            palm = model.body(palm_name).id
            np.testing.assert_allclose(d.xpos[palm], pos, atol=1e-9)
            np.testing.assert_allclose(d.xmat[palm].reshape(3, 3), rot, atol=1e-9)
            for j in range(model.njnt):
                if model.jnt_limited[j]:
                    value = d.qpos[model.jnt_qposadr[j]]
                    assert model.jnt_range[j][0] - 1e-9 <= value <= model.jnt_range[j][1] + 1e-9
            holds = key != "pre_pick"
            for r in robot:
                for e in env:
                    if holds and e == g_pick and r in hand:
                        continue
                    assert mujoco.mj_geomDistance(model, d, r, e, 1.0, None) > CLEARANCE - 1e-6, (
                        task.seed,
                        key,
                        model.geom(r).name,
                        model.geom(e).name,
                    )
            if key in ("pre_place", "place"):  # the carried object clear of the scene
                for e in env:
                    if e != g_pick:
                        assert (
                            mujoco.mj_geomDistance(model, d, g_pick, e, 1.0, None)
                            > 0.5 * PLACE_GAP - 1e-9
                        )


def test_witness_grasp_is_one_the_planner_would_see(tasks):
    """The solvability check asks jaxplan.grasps with the inputs the planner gives it (the
    object's box pose, the robot's start x, y and the place target's pose)."""
    for task in tasks[:10]:
        s, data = task.scene, task.scene.start_data()
        (g,) = [
            g
            for g in range(s.model.ngeom)
            if s.model.geom_bodyid[g] == s.model.body(s.pick_object).id
        ]
        site = s.model.site(s.place_target).id
        grasps = grasp_candidates(
            data.geom_xpos[g],
            data.geom_xmat[g].reshape(3, 3),
            s.model.geom_size[g],
            s.q_start[:2],
            data.site_xpos[site],
            data.site_xmat[site].reshape(3, 3),
        )
        assert task.witness.grasp.label in [gr.label for gr in grasps]


def test_rejections_are_recorded_with_reasons(tasks):
    rejected = [r for t in tasks for r in t.rejections]
    assert len(rejected) >= 10
    for task in tasks:
        assert [r.draw for r in task.rejections] == list(range(len(task.rejections)))
    assert all(r.reason in REASONS and r.detail for r in rejected)
    assert len({r.reason for r in rejected}) >= 4


def test_object_too_tall_for_the_allowed_rack_is_rejected(scene):
    # the cracker box is 0.21 m tall; entering rack 2 (boards' faces 0.80 .. 1.03 m, 0.23 m apart)
    # it stands 1 mm above the board and is lifted 0.04 m: 0.251 m > 0.23 m
    ranges = VariedRanges(pick_objects=("cracker_box",), racks=(2,), max_draws=30)
    with pytest.raises(NoSolvableTaskError, match="rack_clearance") as err:
        varied_task(3, scene, ranges)
    reasons = [r.reason for r in err.value.rejections]
    assert len(reasons) == 30 and "rack_clearance" in reasons
    later = list(REASONS)[list(REASONS).index("rack_clearance") + 1 :]
    assert not set(reasons) & set(later)  # every draw that got that far failed there
    # the next rack is 0.28 m high: the cracker box fits
    task = varied_task(3, scene, dataclasses.replace(ranges, racks=(1,)))
    assert task.scene.pick_object == "cracker_box" and task.rack == 1


def test_rack_out_of_reach_is_rejected(scene):
    # the shelf raised by 0.4 m: the top rack's board at 1.45 m puts the palm (a side grasp holds
    # the object at the palm's height) above 1.45 m, beyond the palm's highest horizontal pose,
    # 0.34 + 0.69 (lift) + 0.345 (upper arm) - 0.012 = 1.363 m (hsr.md's chain)
    model = copy.deepcopy(scene.model)
    model.body_pos[model.body("shelf").id, 2] += 0.4
    raised = dataclasses.replace(scene, model=model)
    ranges = VariedRanges(pick_objects=("juice_box",), racks=(3,), max_draws=20)
    with pytest.raises(NoSolvableTaskError) as err:
        varied_task(0, raised, ranges)
    reasons = {r.reason for r in err.value.rejections}
    assert "reach" in reasons and not reasons & {
        "place_blocked",
        "pick_unreachable",
        "place_unreachable",
    }
    task = varied_task(0, raised, dataclasses.replace(ranges, racks=(1,)))  # board at 0.90 m
    assert task.rack == 1


def test_invalid_requests_raise(scene):
    from jaxplan.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match="non-negative"):
        varied_task(-1, scene)
    with pytest.raises(ConfigurationError, match="valid choices: juice_box"):
        varied_task(0, scene, VariedRanges(pick_objects=("banana",)))
    with pytest.raises(ConfigurationError, match=r"valid racks 0 \.\. 3"):
        varied_task(0, scene, VariedRanges(racks=(4,)))
    with pytest.raises(ConfigurationError, match="table_x"):
        varied_task(0, scene, VariedRanges(table_x=(1.0, 0.5)))


def test_groceries_that_do_not_fit_the_table_are_rejected(scene):
    # the table top is 0.40 m deep; the cracker box's bounding circle (radius 0.085 m) kept 0.15 m
    # from both edges would need 0.47 m
    ranges = VariedRanges(object_edge=0.15, max_draws=10)
    with pytest.raises(NoSolvableTaskError, match="objects") as err:
        varied_task(0, scene, ranges)
    assert {r.reason for r in err.value.rejections} <= {"layout", "start", "objects"}
    assert any(r.reason == "objects" and "table top" in r.detail for r in err.value.rejections)
