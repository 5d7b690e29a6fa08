"""The ``warp`` rollout backend (MuJoCo Warp) against the C backend, on Warp's CPU device where
there is no CUDA GPU (whole pick-and-place candidates: ``scripts/bench_rollout.py --agreement``,
``results/bench_rollout_warp_cpu.json``).

Warp's CPU device runs about 60 physics steps a second for one world here (that JSON), so the
candidates are the first ``TICKS`` control ticks of three executions of the default scene: the
planned two-step pick-and-place, the same with its first waypoints perturbed, and one whose
first waypoint bends the arm down until a finger pad touches the floor (a disallowed robot
contact)."""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxplan import execution, rollout

FIXTURE = Path(__file__).resolve().parent / "data" / "rollout_plans.json"
PICK = 5
TICKS = 300


@pytest.fixture(scope="module")
def candidates(robot) -> execution.Execution:
    planned = np.array(
        json.loads(FIXTURE.read_text())["approach"]["plans"]["two-step"]["waypoints"][0]
    )
    perturbed = planned.copy()
    perturbed[1:4] += 0.01 * np.random.default_rng(0).standard_normal((3, planned.shape[1]))
    to_floor = planned.copy()
    to_floor[1, 4] = -2.5  # arm_flex_joint
    waypoints = np.stack([planned, perturbed, to_floor])
    ex = execution.build_executions(robot, waypoints, mode="two-step", pick_waypoint=PICK)
    return ex.head(TICKS)


@pytest.fixture(scope="module")
def both(scene, candidates):
    sim = rollout.simulator(scene)
    c = rollout.run(sim, candidates, "c")
    warp = rollout.run(sim, candidates, "warp")
    return sim, c, warp


def test_warp_measures_what_c_measures(both):
    """Float32 against float64: the joints' tracking within 0.05 mm, the objects within 1 mm."""
    _, c, warp = both
    assert warp.backend == "warp" and warp.steps == c.steps
    assert warp.finite.all()
    np.testing.assert_allclose(warp.tracking_error, c.tracking_error, atol=5e-5)
    np.testing.assert_allclose(warp.object_qpos[:, :3], c.object_qpos[:, :3], atol=1e-3)
    np.testing.assert_allclose(warp.others_qpos[..., :3], c.others_qpos[..., :3], atol=1e-3)
    np.testing.assert_allclose(warp.carry_up_z, c.carry_up_z, atol=1e-4)


def test_warp_finds_the_contacts_c_finds(both):
    """The same classes of disallowed contact, within two ticks, between the same geoms; the
    floor contact is found (the test would pass vacuously without it)."""
    _, c, warp = both
    assert c.first_contact_tick[2, 0] > 0  # the pad on the floor: a robot contact
    assert ((warp.first_contact_tick >= 0) == (c.first_contact_tick >= 0)).all()
    found = c.first_contact_tick >= 0
    assert np.abs(warp.first_contact_tick - c.first_contact_tick)[found].max() <= 2
    np.testing.assert_array_equal(warp.contact_geoms, c.contact_geoms)


def test_warp_verdicts_equal_c(both, candidates):
    sim, c, warp = both
    v_c = rollout.judge(sim, candidates, c)
    v_w = rollout.judge(sim, candidates, warp)
    assert [v.executable for v in v_w] == [v.executable for v in v_c]
    assert [len(v.reasons) for v in v_w] == [len(v.reasons) for v in v_c]
    assert [bool(v.disallowed_contacts) for v in v_c] == [False, False, True]
    assert [bool(v.disallowed_contacts) for v in v_w] == [False, False, True]
