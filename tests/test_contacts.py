"""``jaxplan.contacts``: the one contact rule, segment by segment, for the paper's one-step
layout and the two-step plans; the hand it names is the robot subtree the simulation watches;
the support finder on the built-in scene."""

import numpy as np
import pytest

from jaxplan import rollout
from jaxplan.contacts import Allowed, ContactRules, support_below
from jaxplan.errors import SceneError

RULES = ContactRules("juice_box", "table_top", "shelf_board_3", ("hand_palm_link",))


def test_one_step_rule_segment_by_segment():
    """T = 10, pick at 5: approach, final approach into the pick, lift-off, carry, set-down."""
    p, T = 5, 10
    nothing = Allowed(False, False, True, False, False)
    for a in range(4):
        assert RULES.at(a, a + 1, p, T) == nothing
        assert RULES.at(a + 1, a + 1, p, T) == nothing  # waypoints 1..4
    final_approach = Allowed(False, True, True, False, False)
    assert RULES.at(4, 5, p, T) == final_approach
    assert RULES.at(5, 5, p, T) == final_approach  # the pick waypoint itself
    assert RULES.at(5, 6, p, T) == Allowed(True, True, False, True, False)  # lift-off
    for a in range(6, 9):
        assert RULES.at(a, a + 1, p, T) == Allowed(True, True, False, False, False)
        assert RULES.at(a, a, p, T) == Allowed(True, True, False, False, False)
    set_down = Allowed(True, True, False, False, True)
    assert RULES.at(9, 10, p, T) == set_down and RULES.at(10, 10, p, T) == set_down


def test_two_step_plans():
    """The pick plan alone never carries; the place plan carries from its start (pick 0)."""
    for a in range(5):
        assert not RULES.at(a, a + 1, 5, None).carrying
    assert not RULES.at(4, 5, 5, None).place_support
    assert RULES.at(0, 1, 0, 5) == Allowed(True, True, False, True, False)
    assert RULES.at(4, 5, 0, 5).place_support and not RULES.at(3, 4, 0, 5).place_support


def test_the_hand_is_the_subtree_the_simulation_watches(scene):
    sim = rollout.simulator(scene)
    model = scene.model
    hand = set(scene.spheres.hand_links)
    with_geoms = {model.body(b).name for b in sim.hand_bodies if model.body_geomnum[b] > 0}
    assert with_geoms == hand
    assert sim.hand_root in hand


def test_support_finder_on_the_built_in_scene(scene):
    obstacles = scene.obstacles()
    pos, _ = scene.body_pose("juice_box")
    half = scene.model.geom("juice_box").size
    assert support_below(obstacles, pos - [0, 0, half[2] + 1e-3], "juice_box") == "table_top"
    target, _ = scene.site_pose(scene.place_target)
    assert support_below(obstacles, target - [0, 0, half[2] + 1e-3], "juice_box") == "shelf_board_3"
    with pytest.raises(SceneError, match="nothing supports"):
        support_below(obstacles, np.array([0.0, -2.0, 1.5]), "juice_box")
