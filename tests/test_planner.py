"""``jaxplan.planner``: tasks whose problems differ in structure are solved in separate calls,
each task's results back in its place."""

import numpy as np

from jaxplan import planner
from jaxplan.solver import SolverConfig


def test_tasks_of_different_structures_are_solved_in_separate_calls(monkeypatch):
    calls = []

    def fake_group(robot, batches, seeds, solver, mesh, progress):
        calls.append([b["x"].shape for b in batches])
        return [{"task": b["id"]} for b in batches]

    monkeypatch.setattr(planner, "solve_group", fake_group)
    shapes = [(2, 113), (2, 113), (2, 129), (2, 113), (2, 129)]
    batches = [{"x": np.zeros(s), "id": np.full(2, i)} for i, s in enumerate(shapes)]
    seeds = [np.zeros((2, 10, 8))] * len(batches)
    results = planner.solve_stacked(None, batches, seeds, SolverConfig(), None)
    assert calls == [[(2, 113)] * 3, [(2, 129)] * 2]  # one call per structure, in order
    assert [int(r["task"][0]) for r in results] == [0, 1, 2, 3, 4]  # each task's own result


def test_ik_solves_each_pose_with_its_pre_pose_both_clear_in_mujoco(scene):
    """With pre-poses, IK solves the pre-pose and the pose together (K = 2): both palms at
    their targets in MuJoCo's kinematics, and no robot contact with the scene at either (the
    hand may touch only the pick object, only at the pick)."""
    import mujoco

    from jaxplan.config import PlanConfig
    from jaxplan.kinematics import joint_values
    from jaxplan.task import resolve_task

    config = PlanConfig()  # the default shapes: the pipeline tests' compiled IK
    task = planner.fixed_shapes(resolve_task(scene), config)
    problems = [
        planner.trajectory_problems(task, g, config, scene.q_start, "one-step") for g in task.grasps
    ]
    model, data = scene.model, mujoco.MjData(scene.model)
    palm = model.body("hand_palm_link").id
    robot_bodies = {model.body(b).id for b in scene.robot.body_names}
    adr = scene.robot.qpos_addresses(model)
    hand = {model.body(b).id for b in task.contacts.hand_links}
    obj = model.body(scene.pick_object).id
    checked = 0
    for target in ("pick", "place"):
        solutions, converged = planner.ik_solutions(
            task, problems, config, target, np.random.default_rng(0)
        )
        for g, (grasp, sols) in enumerate(zip(task.grasps, solutions, strict=True)):
            assert sols.shape[1:] == (2, 8)
            goals = (
                [(grasp.pre_pick_pos, grasp.pick_rot), (grasp.pick_pos, grasp.pick_rot)]
                if target == "pick"
                else [(grasp.pre_place_pos, grasp.place_rot), (grasp.place_pos, grasp.place_rot)]
            )
            for q in sols[: converged[g]]:
                for k, (pos, rot) in enumerate(goals):
                    data.qpos[:] = scene.qpos_start
                    data.qpos[adr] = np.asarray(joint_values(scene.robot, q[k]))
                    mujoco.mj_kinematics(model, data)
                    assert np.linalg.norm(data.xpos[palm] - pos) < 2e-3
                    assert np.allclose(data.xmat[palm].reshape(3, 3), rot, atol=2e-2)
                    if target == "place":
                        continue  # the object is in the hand there: the verifier's case
                    mujoco.mj_collision(model, data)
                    for c in data.contact[: data.ncon]:
                        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
                        if c.dist >= 0 or not ({b1, b2} & robot_bodies):
                            continue
                        other = b2 if b1 in robot_bodies else b1
                        mine = b1 if b1 in robot_bodies else b2
                        assert k == 1 and other == obj and mine in hand, (target, k, c.dist)
                    checked += 1
    assert checked > 4


def test_a_pre_pose_keeps_the_yaw_of_its_pose_across_the_wrap():
    """IK solutions whose pose and pre-pose headings straddle +-pi from the reference (the same
    heading, 2 pi apart as numbers) are paired with the pre-pose's yaw next to its pose's: the
    seed does not spin the base a full turn between them."""
    yaw0 = 0.0
    pick = np.zeros((1, 2, 8))
    pick[0, :, 2] = [np.pi + 0.01, np.pi - 0.01]  # pre-pose, pose: 0.02 rad apart
    place = np.zeros((1, 2, 8))
    place[0, :, 2] = [-np.pi + 0.01, np.pi - 0.02]
    rng = np.random.default_rng(0)
    a, b = planner.pair_solutions({0: pick}, {0: place}, np.zeros(3, int), rng, yaw0)
    assert np.all(np.abs(a[:, 0, 2] - a[:, 1, 2]) < 0.1)
    assert np.all(np.abs(b[:, 0, 2] - b[:, 1, 2]) < 0.1)
    assert np.all(np.abs(b[:, 1, 2] - a[:, 1, 2]) < 0.1)  # the place near the pick
    assert np.all(np.abs(a[:, 1, 2] - yaw0) <= np.pi)
