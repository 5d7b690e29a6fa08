"""Simulated execution: the timed execution plan, the C backend against MuJoCo stepped from Python,
and the verdicts (an executable pick-and-place, a trajectory through the table, a grasp too fast
to hold the object, one-step against two-step); MJX against C: ``tests/test_rollout_mjx.py``.

The trajectories are ``tests/data/rollout_plans.json`` (made by
``tests/data/make_rollout_fixture.py`` from the planner's output, with a straight final approach).
"""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

import jaxplan
from jaxplan import execution, rollout
from jaxplan.scenarios import random_scene
from jaxplan.timing import TimingLimits

FIXTURE = Path(__file__).resolve().parent / "data" / "rollout_plans.json"
PICK = 5
SLOW_GRASP = 0.005
"""A palm speed at the pick that the gripper can close around [m/s]."""


@pytest.fixture(scope="module")
def plans() -> dict:
    return json.loads(FIXTURE.read_text())


@pytest.fixture(scope="module")
def waypoints(plans) -> np.ndarray:
    """The first two-step plan with a straight final approach (start, 4, pick, 4, place)."""
    return np.array(plans["approach"]["plans"]["two-step"]["waypoints"][0])


@pytest.fixture(scope="module")
def sim(scene) -> rollout.Simulator:
    return rollout.simulator(scene)


@pytest.fixture(scope="module")
def two_step(robot, waypoints) -> execution.Execution:
    return execution.build_executions(robot, waypoints, mode="two-step", pick_waypoint=PICK)


@pytest.fixture(scope="module")
def two_step_c(sim, two_step) -> rollout.Summary:
    return rollout.run(sim, two_step, "c")


def through_table(robot, waypoints: np.ndarray) -> np.ndarray:
    """The plan with its second carry waypoint put back at the pick, 12 cm lower: the hand and the
    object go down through the table top."""
    w = waypoints.copy()
    w[PICK + 2] = w[PICK]
    w[PICK + 2, 3] -= 0.12  # arm_lift
    return w


# --------------------------------------------------------------------------- execution plan


def test_execution_timeline(robot, waypoints, two_step):
    ex = two_step
    rate = ex.rate
    close, release, end = int(ex.close_tick[0]), int(ex.release_tick[0]), int(ex.end_tick[0])
    assert 0 < close < release < end < ex.num_ticks
    g = np.asarray(ex.gripper[0])
    assert np.all(g[:close] == execution.GRIPPER_OPEN)
    assert np.all(g[close:release] == execution.GRIPPER_CLOSED)
    assert np.all(g[release:] == execution.GRIPPER_OPEN)
    # two-step: the robot stands at the pick while the gripper closes, then the second plan
    dwell = round(execution.CLOSE_TIME_S * rate)
    np.testing.assert_allclose(ex.q_ref[0, close : close + dwell] - waypoints[PICK], 0.0, atol=1e-9)
    np.testing.assert_allclose(ex.qd_ref[0, close : close + dwell], 0.0, atol=1e-12)
    np.testing.assert_allclose(ex.q_ref[0, release:] - waypoints[-1], 0.0, atol=1e-9)
    assert end - release == round(execution.OPEN_TIME_S * rate)
    assert ex.execution_time[0] == pytest.approx(end / rate)
    assert ex.pick_support_until[0] > close / rate
    assert ex.place_support_from[0] < release / rate
    # the grasp pose defaults to the palm pose of the pick waypoint
    pos, _ = jaxplan.frame_pose(robot, waypoints[PICK], "hand_palm_link")
    np.testing.assert_allclose(ex.palm_pick_pos[0], pos, atol=1e-12)


@pytest.mark.parametrize("mode", execution.MODES)
def test_motion_times_equal_the_executions_motion_time(robot, waypoints, mode):
    """``motion_times`` (used to rank thousands of candidates) times the motion exactly as
    ``build_executions`` does."""
    batch = np.stack([waypoints, waypoints[::-1]])
    ex = execution.build_executions(robot, batch, mode=mode, pick_waypoint=PICK)
    times = execution.motion_times(robot, batch, mode=mode, pick_waypoint=PICK)
    np.testing.assert_allclose(times, ex.motion_time, rtol=1e-12)
    assert np.all(np.isfinite(times)) and np.all(ex.execution_time > times)
    slow = execution.motion_times(
        robot, batch, mode=mode, pick_waypoint=PICK, limits=TimingLimits.from_robot(robot, 0.5)
    )
    assert np.all(slow > times)  # half the limits: slower


def test_gripper_closes_and_grips_within_the_two_step_dwell(robot, sim, waypoints):
    """MuJoCo as the oracle of ``CLOSE_TIME_S``: the robot held at the pick configuration, the
    gripper commanded closed; both pads touch the object, and the pads have stopped (the grip
    is built), before the dwell is over."""
    model = sim.model
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, sim.start_data)
    adr = robot.qpos_addresses(model)
    joints = np.asarray(jaxplan.joint_values(robot, waypoints[PICK]))
    data.qpos[adr] = joints
    data.qvel[:] = 0.0
    data.ctrl[:] = sim.ctrl_start
    data.ctrl[sim.act_q] = waypoints[PICK]
    data.ctrl[sim.act_gripper] = execution.GRIPPER_CLOSED
    pads = [b for b in sim.hand_bodies if "finger" in model.body(b).name]
    assert len(pads) >= 2
    hand_dof = model.jnt_dofadr[model.joint("hand_motor_joint").id]
    touched: dict[int, float] = {}
    still_from = None
    for _ in range(round(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        for c in data.contact[: data.ncon]:
            bodies = {model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]}
            if sim.obj in bodies:
                for b in bodies & set(pads):
                    touched.setdefault(b, data.time)
        moving = abs(data.qvel[hand_dof]) > 0.05
        still_from = None if moving else (still_from if still_from is not None else data.time)
    assert len(touched) == len(pads), "a pad never touched the object"
    assert max(touched.values()) < execution.CLOSE_TIME_S
    assert still_from is not None and still_from < execution.CLOSE_TIME_S


def test_one_step_grasps_on_the_move(robot, waypoints):
    ex = execution.build_executions(
        robot, waypoints, mode="one-step", pick_waypoint=PICK, grasp_speed=0.05
    )
    close = int(ex.close_tick[0])
    q, qd = np.asarray(ex.q_ref[0, close]), np.asarray(ex.qd_ref[0, close])
    jac = np.asarray(jaxplan.frame_jacobian(robot, q, "hand_palm_link"))[:3]
    speed = float(np.linalg.norm(jac @ qd))
    assert 0.0 < speed < 0.06  # still moving, near the bound, one tick after the pick
    assert np.linalg.norm(q - waypoints[PICK]) < 0.01


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mode": "three-step"}, "unknown mode"),
        ({"pick_waypoint": 0}, "pick_waypoint must be in"),
        ({"place_waypoint": 7}, "place waypoint must be the last"),
        ({"num_ticks": 10}, "too few"),
        ({"open_s": -1.0}, "open_s must be"),
    ],
)
def test_execution_errors(robot, waypoints, kwargs, match):
    args = {"mode": "two-step", "pick_waypoint": PICK, **kwargs}
    with pytest.raises(jaxplan.ConfigurationError, match=match):
        execution.build_executions(robot, waypoints, **args)


# --------------------------------------------------------------------------- C backend


def python_stepping(sim: rollout.Simulator, ex: execution.Execution):
    """The oracle: MuJoCo's ``mj_step`` on the scene model from Python, contacts classified from
    MuJoCo's own contact list at every tick."""
    model = sim.model
    sub = sim.substeps_for(ex.rate)
    ctrl = sim.step_controls(sim.tick_controls(ex), sub)[0]
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, sim.start_data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    first = np.full(len(rollout.CATEGORIES), -1)
    robot_bodies = sim.robot_bodies
    for k in range(ex.num_ticks):
        t = k / ex.rate
        for j in range(sub):
            data.ctrl[:] = ctrl[k * sub + j]
            mujoco.mj_step(model, data)
            if j:
                continue
            for c in data.contact[: data.ncon]:  # computed for the state at time t
                b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
                hand_obj = {b1, b2} & sim.hand_bodies and sim.obj in (b1, b2)
                if hand_obj:
                    continue
                if b1 in robot_bodies or b2 in robot_bodies:
                    cat = 0
                elif sim.obj in (b1, b2):
                    other = c.geom2 if b1 == sim.obj else c.geom1
                    if other == sim.pick_support:
                        cat = 2 if t > ex.pick_support_until[0] else None
                    elif other == sim.place_support:
                        cat = 3 if t < ex.place_support_from[0] else None
                    else:
                        cat = 1
                else:
                    cat = None
                if cat is not None and cat >= 2 and k > ex.end_tick[0]:
                    cat = None
                if cat is not None and first[cat] < 0:
                    first[cat] = k
    return data, first


def test_c_backend_matches_mujoco_stepped_from_python(robot, sim, waypoints):
    """Sensors, state bookkeeping and thread pool against plain ``mj_step``, on a trajectory
    with disallowed contacts (through the table)."""
    ex = execution.build_executions(
        robot, through_table(robot, waypoints), mode="two-step", pick_waypoint=PICK
    )
    summary = rollout.run(sim, ex, "c", nthread=2)
    data, first = python_stepping(sim, ex)
    np.testing.assert_array_equal(summary.first_contact_tick[0], first)
    assert first[0] >= 0  # the oracle saw the hand in the table
    adr = sim.obj_qadr
    np.testing.assert_allclose(summary.object_qpos[0], data.qpos[adr : adr + 7], atol=1e-9)
    assert summary.steps == ex.num_ticks * 5


def test_sensor_model_carries_an_edited_scene(robot):
    """A randomised scene (bodies moved in the compiled model) simulates the same in the C
    backend's sensor model as in the scene's own model."""
    scene = random_scene(3)
    sim = rollout.Simulator(scene)
    np.testing.assert_array_equal(sim.model_c.body_pos, scene.model.body_pos)
    np.testing.assert_array_equal(sim.model_c.geom_friction, scene.model.geom_friction)
    ex = execution.build_executions(robot, np.stack([scene.q_start] * 3), pick_waypoint=1)
    summary = rollout.run(sim, ex, "c")
    data, _ = python_stepping(sim, ex)
    np.testing.assert_allclose(summary.object_qpos[0], data.qpos[sim.obj_qadr : sim.obj_qadr + 7])
    np.testing.assert_allclose(summary.object_qpos[0, :3], sim.obj_start[:3], atol=2e-3)


# --------------------------------------------------------------------------- verdicts


def test_planned_pick_and_place_is_executable(sim, two_step, two_step_c):
    (verdict,) = rollout.judge(sim, two_step, two_step_c)
    assert verdict.executable, verdict.reasons
    # the wrist roll lags most (8 mrad) as it starts its half turn to the side grasp
    assert verdict.tracking_error < 0.01
    assert verdict.palm_error_at_close[0] < 1e-3
    assert verdict.place_error < 0.01
    assert verdict.tilt_deg < 2.0
    assert verdict.execution_time_s == pytest.approx(float(two_step.execution_time[0]))


def test_trajectory_through_an_obstacle_is_rejected(scene, robot, sim, waypoints):
    bad = through_table(robot, waypoints)
    # independent check that the waypoint is inside the table: MuJoCo's collision detection
    data = mujoco.MjData(scene.model)
    data.qpos[:] = scene.qpos_start
    data.qpos[robot.qpos_addresses(scene.model)] = np.asarray(
        jaxplan.joint_values(robot, bad[PICK + 2])
    )
    mujoco.mj_forward(scene.model, data)
    table = scene.model.geom("table_top").id
    assert any(
        table in (c.geom1, c.geom2) and c.dist < -0.005 and sim.category[c.geom1, c.geom2] == 0
        for c in data.contact[: data.ncon]
    )
    ex = execution.build_executions(robot, np.stack([waypoints, bad]), mode="two-step",
                                    pick_waypoint=PICK)  # fmt: skip
    good, rejected = rollout.simulate(sim, ex, "c")
    assert good.executable, good.reasons
    assert not rejected.executable
    # on its way down the hand first strikes the soup can beside the pick (the first contact of
    # each kind is reported), and the carried box is pressed into the table top
    contacts = rejected.disallowed_contacts
    assert any(c.startswith("robot:") for c in contacts), contacts
    assert any("table_top" in c for c in contacts), contacts
    assert rollout.fastest_executable([good, rejected]) == 0


def test_grasp_too_fast_to_hold_fails_and_is_not_selected(robot, sim, waypoints):
    ex = execution.build_executions(
        robot,
        np.stack([waypoints, waypoints]),
        mode="one-step",
        pick_waypoint=PICK,
        grasp_speed=np.array([SLOW_GRASP, np.inf]),
    )
    slow, fast = rollout.simulate(sim, ex, "c")
    assert fast.execution_time_s < slow.execution_time_s
    assert slow.executable, slow.reasons
    assert not fast.executable
    # it fails in simulation: the palm pushes the object and it slips in the closing gripper
    assert fast.palm_error_at_close[0] < 0.005  # the palm was at the grasp pose in time
    assert fast.tracking_error > 0.01 or fast.place_error > 0.02 or fast.object_speed > 0.01
    assert rollout.fastest_executable([slow, fast]) == 0


def test_one_step_beats_two_step(robot, sim, waypoints, two_step, two_step_c):
    one = execution.build_executions(
        robot, waypoints, mode="one-step", pick_waypoint=PICK, grasp_speed=SLOW_GRASP
    )
    (v_one,) = rollout.simulate(sim, one, "c")
    (v_two,) = rollout.judge(sim, two_step, two_step_c)
    assert v_one.executable and v_two.executable, (v_one.reasons, v_two.reasons)
    assert v_one.execution_time_s < v_two.execution_time_s - 0.3


def test_unknown_backend(scene, two_step):
    with pytest.raises(jaxplan.ConfigurationError, match="valid choices: c, mjx, warp"):
        rollout.simulate(scene, two_step, "bullet")
