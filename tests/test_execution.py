"""``jaxplan.execution``'s measures of how a timed execution moves: the motion profile (base
and palm speed, time the base is slow, stops of the whole robot) and the palm's motion while
the gripper closes, on executions built by hand whose answers are known, the palm positions
checked against MuJoCo's own kinematics."""

import mujoco
import numpy as np
import pytest

from jaxplan.errors import ConfigurationError
from jaxplan.execution import (
    GRASP_DIRECTIONS,
    MIN_STOP_S,
    SLOW_FRACTION,
    Execution,
    motion_profile,
    palm_motion_at_grasp,
)

RATE = 100.0


def hand_made(q0, qd, close_tick=0, approach=(1.0, 0.0, 0.0), mode="one-step") -> Execution:
    """An execution of B candidates from velocities qd (B, K, 8), positions integrated from q0
    (exactly: the tick's position is the sum of the earlier ticks' steps), released at the last
    tick, the grasp's palm z along ``approach``."""
    qd = np.asarray(qd, float)
    batch, ticks, _ = qd.shape
    q = q0 + np.concatenate([np.zeros((batch, 1, 8)), np.cumsum(qd[:, :-1], axis=1) / RATE], 1)
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    rot = np.stack([x, np.cross(z, x), z], axis=1)
    full = np.full(batch, ticks - 1)
    return Execution(
        rate=RATE, mode=mode, q_ref=q, qd_ref=qd, gripper=np.zeros((batch, ticks)),
        close_tick=np.full(batch, close_tick), release_tick=full, end_tick=full,
        pick_support_until=np.zeros(batch), place_support_from=np.zeros(batch),
        palm_pick_pos=np.zeros((batch, 3)), palm_pick_rot=np.broadcast_to(rot, (batch, 3, 3)),
        motion_time=full / RATE, ok=np.ones(batch, bool), monotone=np.zeros(batch, bool),
    )  # fmt: skip


def trapezoid(duration: float, peak: float, ramp: float) -> np.ndarray:
    """Speeds at the ticks of a rest-to-rest trapezoid: ``ramp`` s up to ``peak``, cruise, down."""
    t = np.arange(round(duration * RATE)) / RATE
    return peak * np.clip(np.minimum(t, duration - t) / ramp, 0.0, 1.0)


def test_the_profile_finds_the_stop_between_two_moves_and_the_slow_time(scene):
    """Two rest-to-rest moves of the base along x with a 0.5 s rest between them: one stop of
    0.5 s; the base is below 10 % of its 0.2 m/s peak during the first and last tenth of each
    1 s ramp and the rest; a pure translation moves the palm at the base's speed."""
    move = trapezoid(4.0, 0.2, 1.0)
    speed = np.concatenate([move, np.zeros(50), move])
    qd = np.zeros((1, len(speed), 8))
    qd[0, :, 0] = speed
    profile = motion_profile(scene.robot, hand_made(scene.q_start, qd))
    assert profile.peak_base_speed == pytest.approx(0.2)
    assert profile.stops == 1
    # the rest and the first and last tick of each ramp at zero speed: 50 + 2 ticks
    assert profile.stop_time_s == pytest.approx(0.52, abs=1.01 / RATE)
    slow = np.sum(speed[:-1] < SLOW_FRACTION * 0.2) / RATE
    assert profile.slow_time_s == pytest.approx(slow)
    assert slow == pytest.approx(4 * 0.1 + 0.5, abs=0.05)
    inner = slice(5, len(speed) - 6)
    np.testing.assert_allclose(profile.palm_speed[inner], profile.base_speed[inner], atol=2e-3)


def test_a_motion_that_never_rests_has_no_stop_and_short_rests_are_not_stops(scene):
    """A rest shorter than ``MIN_STOP_S`` (one joint reversing, the others moving on) is no
    stop; nor are the rests at the start and at the end."""
    move = trapezoid(3.0, 0.1, 0.5)
    short = int(MIN_STOP_S * RATE) - 2
    speed = np.concatenate([np.zeros(20), move, np.zeros(short), move, np.zeros(20)])
    qd = np.zeros((1, len(speed), 8))
    qd[0, :, 1] = speed
    assert motion_profile(scene.robot, hand_made(scene.q_start, qd)).stops == 0
    with pytest.raises(ConfigurationError, match="no motion"):
        motion_profile(scene.robot, hand_made(scene.q_start, np.zeros((1, 1, 8))))


def mujoco_palm(scene, q) -> np.ndarray:
    data = mujoco.MjData(scene.model)
    data.qpos[:] = scene.qpos_start
    for name, value in zip(scene.robot.planning_joint_names, q, strict=True):
        data.qpos[scene.model.jnt_qposadr[scene.model.joint(name).id]] = value
    mujoco.mj_kinematics(scene.model, data)
    return data.xpos[scene.model.body("hand_palm_link").id].copy()


def test_the_palm_motion_while_the_gripper_closes_is_classed_by_its_direction(scene):
    """The palm driven along the grasp's approach (the base along x, approach +x), up (the arm's
    lift joint) and sideways (the base along y): the displacement over the closing time is
    MuJoCo's, split into parts that add up to it, and the class is the right one."""
    ticks, close = 200, 50
    qd = np.zeros((3, ticks, 8))
    qd[0, :, 0] = 0.1  # base x: along the approach
    qd[1, :, 3] = 0.1  # arm lift: up
    qd[2, :, 1] = 0.1  # base y: sideways
    ex = hand_made(scene.q_start, qd, close_tick=close)
    motions = palm_motion_at_grasp(scene.robot, ex, close_s=0.5)
    assert [m["direction"] for m in motions] == list(GRASP_DIRECTIONS)
    for i, m in enumerate(motions):
        q = np.asarray(ex.q_ref[i])
        expected = mujoco_palm(scene, q[close + 50]) - mujoco_palm(scene, q[close])
        assert m["displacement"] == pytest.approx(np.linalg.norm(expected), abs=1e-6)
        assert m["displacement"] == pytest.approx(0.05, abs=1e-6)
        parts = np.array([m["along_approach"], m["vertical"], m["sideways"]])
        assert np.linalg.norm(parts) == pytest.approx(m["displacement"], abs=1e-6)
        assert m["speed_at_close"] == pytest.approx(0.1, abs=1e-4)
    assert motions[0]["along_approach"] == pytest.approx(0.05, abs=1e-6)
    assert motions[1]["vertical"] == pytest.approx(0.05, abs=1e-6)
