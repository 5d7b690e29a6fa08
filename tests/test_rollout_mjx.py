"""MJX against MuJoCo's C rollout on the whole two-step pick-and-place of the default scene
(``tests/test_rollout.py``'s trajectory, ``tests/data/rollout_plans.json``).

MJX's compilation of the scene's step is the suite's largest (its process peaks at 2.4 GiB): the
file runs first and alone (``tests/conftest.py``: ``SCHEDULE_FIRST``, the ``alone`` marker),
while the other worker is fresh."""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxplan import execution, rollout

FIXTURE = Path(__file__).resolve().parent / "data" / "rollout_plans.json"
PICK = 5


@pytest.fixture(scope="module")
def sim(scene) -> rollout.Simulator:
    return rollout.simulator(scene)


@pytest.fixture(scope="module")
def two_step(robot) -> execution.Execution:
    """The first two-step plan with a straight final approach (start, 4, pick, 4, place)."""
    plans = json.loads(FIXTURE.read_text())
    waypoints = np.array(plans["approach"]["plans"]["two-step"]["waypoints"][0])
    return execution.build_executions(robot, waypoints, mode="two-step", pick_waypoint=PICK)


@pytest.mark.alone
def test_mjx_agrees_with_c_on_the_default_scene(sim, two_step):
    """The whole two-step pick-and-place in MJX (float64): the same verdict, the object's final
    pose within 1 cm and 0.05 rad, tracking errors within 1 mm."""
    two_step_c = rollout.run(sim, two_step, "c")
    mjx = rollout.run(sim, two_step, "mjx")
    (v_c,) = rollout.judge(sim, two_step, two_step_c)
    (v_mjx,) = rollout.judge(sim, two_step, mjx)
    assert v_mjx.executable == v_c.executable, (v_c.reasons, v_mjx.reasons)
    assert v_mjx.reasons == v_c.reasons
    np.testing.assert_allclose(mjx.object_qpos[0, :3], two_step_c.object_qpos[0, :3], atol=0.01)
    q_c, q_m = two_step_c.object_qpos[0, 3:], mjx.object_qpos[0, 3:]
    assert 2 * np.arccos(min(1.0, abs(float(q_c @ q_m)))) < 0.05
    np.testing.assert_allclose(mjx.tracking_error, two_step_c.tracking_error, atol=1e-3)
    np.testing.assert_array_equal(mjx.first_contact_tick, two_step_c.first_contact_tick)
