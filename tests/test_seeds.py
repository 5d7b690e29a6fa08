"""``jaxplan.seeds``' base routing: seeds take the base around furniture, not through it."""

import itertools

import numpy as np

from jaxplan.collision import obstacles_from_entries, rounded_box
from jaxplan.seeds import FOOTPRINT_INFLATION, BaseRouter, route_bases


def _yaw(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _table(center_xy, yaw=0.0, half=(0.4, 0.3), height=0.7, name="table_top"):
    return rounded_box(np.array([*half, 0.02]), 0.0, [*center_xy, height], _yaw(yaw), name, "table")


def _distance_to_box(points, center_xy, yaw, half):
    """Floor-plane distance of points (K, 2) to a rotated rectangle, sampled brute force."""
    u = np.linspace(-1, 1, 81)
    grid = np.stack(np.meshgrid(u * half[0], u * half[1]), -1).reshape(-1, 2)
    world = grid @ _yaw(yaw)[:2, :2].T + center_xy
    return np.min(np.linalg.norm(points[:, None] - world[None], axis=2), axis=1)


def _polyline(a, corners, b, samples=100):
    line = np.vstack([a, corners, b])
    return np.concatenate([np.linspace(p, q, samples) for p, q in itertools.pairwise(line)])


def test_a_table_in_the_way_is_passed_around_at_the_inflation():
    for yaw in (0.0, 0.4, -1.1):
        router = BaseRouter(obstacles_from_entries([_table((2.0, 0.1), yaw)]))
        a, b = np.array([0.0, 0.0]), np.array([4.0, 0.2])
        corners = router.route(a, b)
        assert 1 <= len(corners) <= 2
        clearance = _distance_to_box(_polyline(a, corners, b), (2.0, 0.1), yaw, (0.4, 0.3))
        assert clearance.min() > FOOTPRINT_INFLATION * 0.99
        # and not a long way round: within the rectangle's half perimeter plus the inflation
        length = np.sum(np.linalg.norm(np.diff(np.vstack([a, corners, b]), axis=0), axis=1))
        assert length < 4.0 + 2 * (0.5 + FOOTPRINT_INFLATION)


def test_a_clear_line_a_table_above_the_robot_and_the_floor_change_nothing():
    floor = rounded_box(np.zeros(3), 0.0, [0, 0, 0], np.eye(3), "floor", "world")
    floor["is_plane"] = True
    high = _table((2.0, 0.0), height=2.0, name="high_shelf")
    router = BaseRouter(obstacles_from_entries([floor, high, _table((2.0, 3.0))]))
    assert len(router.route(np.array([0.0, 0.0]), np.array([4.0, 0.0]))) == 0


def test_an_end_inside_a_footprint_is_reached_straight_from_its_nearest_side():
    router = BaseRouter(obstacles_from_entries([_table((2.0, 0.0))]))
    a, b = np.array([0.0, 0.0]), np.array([2.0, -0.55])  # the base at a pick, under the top
    corners = router.route(a, b)
    np.testing.assert_allclose(corners[-1], [2.0, -(0.3 + FOOTPRINT_INFLATION)], atol=1e-3)
    clearance = _distance_to_box(
        _polyline(a, corners[:-1], corners[-1]), (2.0, 0.0), 0.0, (0.4, 0.3)
    )
    assert clearance.min() > FOOTPRINT_INFLATION * 0.99  # around the table up to that side


def test_seeds_between_anchors_go_around_and_the_anchors_stay():
    router = BaseRouter(obstacles_from_entries([_table((2.0, 0.0))]))
    q0 = np.zeros(8)
    goal = np.zeros(8)
    goal[0] = 4.0
    seeds = np.linspace(q0, goal, 5)[1:][None].repeat(3, axis=0)  # (3, 4, 8): through the table
    out = route_bases(seeds, q0, [4], router)
    np.testing.assert_array_equal(out[:, -1], seeds[:, -1])  # the anchor
    np.testing.assert_array_equal(out[:, :, 2:], seeds[:, :, 2:])  # only the base moves
    for s in range(3):
        path = _polyline(q0[:2], out[s, :-1, :2], goal[:2])
        assert _distance_to_box(path, (2.0, 0.0), 0.0, (0.4, 0.3)).min() > 0.2


def test_a_segment_is_clear_exactly_when_no_point_of_it_is_in_a_footprint():
    """``BaseRouter``'s segment test (every segment against every footprint at once) against
    points sampled along random segments among three rotated tables: a segment called clear
    has no sample inside a footprint, one called blocked has a sample inside the footprints
    grown by 1 mm (a sample can step over the clipped corner of a box)."""
    boxes = [((2.0, 0.1), 0.3, (0.4, 0.3)), ((0.5, 1.5), -0.8, (0.4, 0.3)),
             ((1.2, -1.0), 1.2, (0.2, 0.5))]  # fmt: skip
    tables = [_table(c, yaw, half, name=f"table{i}") for i, (c, yaw, half) in enumerate(boxes)]
    router = BaseRouter(obstacles_from_entries(tables))
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-1.0, 3.5, (2, 400, 2))
    clear = router._clear_many(a, b, ())
    assert 40 < clear.sum() < 360  # both kinds are tested
    t = np.linspace(0.0, 1.0, 4001)[None, :, None]
    points = a[:, None] + t * (b - a)[:, None]  # (400, 4001, 2)

    def inside(grow):  # in a table's floor rectangle grown by the inflation (and grow)
        hit = np.zeros(points.shape[:2], bool)
        for c, yaw, half in boxes:
            local = (points - np.array(c)) @ _yaw(yaw)[:2, :2]  # rows: R^T (p - c)
            hit |= np.all(np.abs(local) < np.array(half) + FOOTPRINT_INFLATION + grow, axis=2)
        return hit.any(axis=1)

    assert not np.any(clear & inside(0.0))
    assert np.all(clear | inside(1e-3))
    # one footprint ignored: only the segments it alone blocked become clear
    ignored = router._clear_many(a, b, (1,))
    others = BaseRouter(obstacles_from_entries([tables[0], tables[2]]))
    np.testing.assert_array_equal(ignored, others._clear_many(a, b, ()))
