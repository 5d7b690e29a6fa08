"""Time parameterisation: the spline against SciPy, the joint range on waypoints at and near the
limits, durations against toppra's time-optimal parameterisation of the same path, limits at
1 kHz, the 100 Hz samples, batching, the grasp-speed bound and input errors."""

import dataclasses
import json
import logging
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
import scipy.interpolate
from conftest import SHORT_BESIDE_LONG

import jaxplan
from jaxplan import timing
from jaxplan.benchmarking import HSR_EXAMPLE_PATHS

ta = pytest.importorskip("toppra")
logging.getLogger("toppra").setLevel(logging.WARNING)

PICK = 2
"""Index of the pick waypoint in the HSR-like paths."""
RANDOM_SEEDS = (0, 1, 2)
NUM_WAYPOINTS = 5
EXECUTION_KNOTS = timing.PATH_KNOTS_PER_SEGMENT
"""Spline knots per planned segment of an execution (``jaxplan.execution``)."""
NEAR_LIMIT_JOINTS = {
    # a waypoint at a limit between two higher ones (the arm_lift 1 mm below 0)
    "lift_at_0_between_higher": {"arm_lift_joint": [0.3, 0.2, 0.0, 0.25, 0.4]},
    # the arm_roll 3.846 > 3.84
    "roll_at_upper": {"arm_roll_joint": [1.0, 3.0, 3.84, 2.5, 2.0]},
    # the wrist_roll below -1.92 and above 3.67: from one end of the range to the other
    "wrist_roll_both_ends": {"wrist_roll_joint": [0.0, -1.92, 3.67, 3.0, 1.0]},
    # to the limit and back: the arm straight up and down again; the lift down to 0, staying
    # there for a segment (the natural spline dips below 0 between the two: 1 cm with the
    # midpoints as knots, 5 cm without), then up
    "to_the_limit_and_back": {
        "arm_flex_joint": [-1.5, -0.5, 0.0, -0.6, -1.5],
        "arm_lift_joint": [0.3, 0.0, 0.0, 0.3, 0.35],
    },
    # near the limits but not on them
    "near_limits": {
        "arm_lift_joint": [0.25, 0.1, 0.002, 0.3, 0.5],
        "arm_roll_joint": [2.0, 3.2, 3.83, 3.0, 2.0],
        "wrist_roll_joint": [1.0, 3.0, 3.669, 2.0, -1.9],
    },
}
"""Waypoints at or near joint limits, on which the natural spline leaves the joint range; the base
and the arm flex move as well (the joints not named)."""


def random_path(robot: jaxplan.Robot, seed: int) -> np.ndarray:
    """Waypoints uniform in the joint limits; base within 1 m and yaw within pi of the origin."""
    lower = np.where(np.isfinite(robot.q_lower), robot.q_lower, [-1.0, -1.0, -np.pi, 0, 0, 0, 0, 0])
    upper = np.where(np.isfinite(robot.q_upper), robot.q_upper, [1.0, 1.0, np.pi, 0, 0, 0, 0, 0])
    return np.random.default_rng(seed).uniform(lower, upper, size=(NUM_WAYPOINTS, robot.num_q))


@pytest.fixture(scope="module")
def paths(robot) -> dict[str, np.ndarray]:
    named = {name: np.array(w) for name, w in HSR_EXAMPLE_PATHS.items()}
    named.update({f"random_{seed}": random_path(robot, seed) for seed in RANDOM_SEEDS})
    return named


@pytest.fixture(scope="module")
def batch(paths) -> np.ndarray:
    return np.stack(list(paths.values()))


@pytest.fixture(scope="module")
def timed(robot, batch) -> timing.TimedPath:
    return timing.time_parameterize(robot, batch)


@pytest.fixture(scope="module")
def limits(robot) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(robot.velocity_limit), np.asarray(robot.acceleration_limit)


@pytest.fixture(scope="module")
def joint_range(robot) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(robot.q_lower), np.asarray(robot.q_upper)


@pytest.fixture(scope="module")
def near_limit(robot, joint_range) -> dict[str, np.ndarray]:
    """``NEAR_LIMIT_JOINTS`` as (5, 8) waypoints; every waypoint is in the joint range."""
    home = np.array([0.0, 0.0, 0.0, 0.2, -0.5, 0.0, -1.0, 0.0])
    named = {}
    for name, joints in NEAR_LIMIT_JOINTS.items():
        w = np.tile(home, (5, 1))
        w[:, 0] = [0.0, 0.05, 0.1, 0.15, 0.2]
        w[:, 4] = [-0.3, -0.8, -1.2, -0.9, -0.6]
        for joint, values in joints.items():
            w[:, robot.planning_joint_names.index(joint)] = values
        lower, upper = joint_range
        # the values are the model's limits; the planner's range is them rounded inward to
        # float32 (a few 1e-8 rad inside): a waypoint at a limit sits on the planner's
        clipped = np.clip(w, lower, upper)
        assert np.max(np.abs(clipped - w)) < 1e-6, name
        named[name] = clipped
    return named


@pytest.fixture(scope="module", params=[1, EXECUTION_KNOTS], ids=lambda k: f"{k}_knots")
def near_limit_knots(request, near_limit) -> tuple[np.ndarray, int]:
    """Spline knots through the near-limit waypoints as ``jaxplan.execution`` makes them
    (``path_knots``), and the grid intervals per spline segment that it times them with."""
    count = request.param
    knots = np.asarray(timing.path_knots(np.stack(list(near_limit.values())), count))
    return knots, max(2, math.ceil(100 / count))


def range_violation(q: np.ndarray, joint_range) -> np.ndarray:
    """How far each path (leading axis) leaves the joint range [m or rad]; <= 0 inside."""
    lower, upper = joint_range
    return np.maximum(lower - q, q - upper).reshape(len(q), -1).max(axis=1)


def unbounded(robot) -> timing.TimingLimits:
    """The robot's velocity and acceleration limits without a joint range: the timing of the
    natural spline, as before the range was kept."""
    inf = np.full(robot.num_q, np.inf)
    return timing.TimingLimits(robot.velocity_limit, robot.acceleration_limit, -inf, inf)


class HermitePath(ta.interpolator.AbstractGeometricPath):
    """A toppra path: SciPy's piecewise cubic Hermite interpolant of knots and knot tangents."""

    def __init__(self, knots: np.ndarray, tangents: np.ndarray):
        s = np.arange(len(knots), dtype=float)
        self._spline = scipy.interpolate.CubicHermiteSpline(s, knots, tangents)
        self._dof, self._end = knots.shape[1], s[-1]

    def __call__(self, path_positions, order=0):
        return self._spline(path_positions, order)

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self._end])


def candidate(tree, index: int):
    """Candidate ``index`` of a batched pytree (a spline, a timed path)."""
    return jax.tree_util.tree_map(lambda x: x[index], tree)


def spline_path(spline: timing.Spline, knots: np.ndarray) -> HermitePath:
    """The toppra path of one candidate's spline, rebuilt from its knots and knot tangents."""
    s = np.arange(len(knots), dtype=float)
    return HermitePath(knots, np.asarray(timing.evaluate_spline(spline, s)[1]))


def toppra_duration(path: HermitePath, vlim: np.ndarray, alim: np.ndarray) -> float:
    """toppra's time-optimal rest-to-rest duration of the same path, 200 grid points per
    segment."""
    end = float(path.path_interval[1])
    instance = ta.algorithm.TOPPRA(
        [
            ta.constraint.JointVelocityConstraint(np.stack([-vlim, vlim], axis=1)),
            ta.constraint.JointAccelerationConstraint(np.stack([-alim, alim], axis=1)),
        ],
        path,
        gridpoints=np.linspace(0.0, end, 200 * round(end) + 1),
        parametrizer="ParametrizeConstAccel",
    )
    trajectory = instance.compute_trajectory(0.0, 0.0)
    assert trajectory is not None, "toppra found no parameterisation"
    return float(trajectory.duration)


def palm_speed(robot, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    jac = np.asarray(jaxplan.frame_jacobian(robot, q, "hand_palm_link"))[..., :3, :]
    return np.linalg.norm(np.einsum("...ij,...j->...i", jac, qd), axis=-1)


# --- spline ---------------------------------------------------------------------------------


def test_spline_is_scipys_natural_spline_through_the_waypoints_and_c2(batch):
    spline = timing.natural_spline(batch)
    num_segments = NUM_WAYPOINTS - 1
    assert spline.coefficients.shape == (len(batch), num_segments, 4, 8)
    knots = np.arange(NUM_WAYPOINTS, dtype=float)
    q, _, ddq = (np.asarray(x) for x in timing.evaluate_spline(spline, knots))
    np.testing.assert_allclose(q, batch, atol=1e-12)
    np.testing.assert_allclose(ddq[:, [0, -1]], 0.0, atol=1e-12)  # natural ends

    s = np.linspace(0.0, num_segments, 401)
    values = [np.asarray(x) for x in timing.evaluate_spline(spline, s)]
    for path, w in enumerate(batch):
        reference = scipy.interpolate.CubicSpline(knots, w, bc_type="natural")
        toppra_path = ta.SplineInterpolator(knots, w, bc_type="natural")
        for order in range(3):
            np.testing.assert_allclose(values[order][path], reference(s, order), atol=1e-10)
            np.testing.assert_allclose(values[order][path], toppra_path(s, order), atol=1e-10)

    # C2 by finite differences: one-sided differences from the left and from the right of each
    # interior knot (and inside the segments) agree with the analytic derivatives
    h = 1e-6
    s = np.concatenate([knots[1:-1], np.linspace(0.05, num_segments - 0.05, 9)])
    q0, dq0, ddq0 = (np.asarray(x) for x in timing.evaluate_spline(spline, s))
    for side in (h, -h):
        q1, dq1, _ = (np.asarray(x) for x in timing.evaluate_spline(spline, s + side))
        np.testing.assert_allclose((q1 - q0) / side, dq0, atol=1e-5)
        np.testing.assert_allclose((dq1 - dq0) / side, ddq0, atol=1e-4)


# --- joint range ----------------------------------------------------------------------------


def dense(num_segments: int, per_segment: int = 1000) -> np.ndarray:
    """Path parameters: ``per_segment`` intervals per segment, the knots included."""
    return np.linspace(0.0, num_segments, per_segment * num_segments + 1)


def test_natural_spline_leaves_the_range_at_near_limit_waypoints(
    robot, near_limit, near_limit_knots, joint_range
):
    """The defect that the bounded spline repairs: the natural spline (the path before the range
    was kept) overshoots waypoints on or near a limit, and so does its timed trajectory."""
    knots, n = near_limit_knots
    s = dense(knots.shape[1] - 1)
    q = np.asarray(timing.evaluate_spline(timing.natural_spline(knots), s)[0])
    violation = range_violation(q, joint_range)
    print(
        "natural spline outside the range:", dict(zip(near_limit, violation.round(5), strict=True))
    )
    assert np.all(violation > 1e-4), violation
    old = timing.time_parameterize(robot, knots, limits=unbounded(robot), points_per_segment=n)
    q = np.asarray(timing.sample_trajectory(old, rate=1000.0).q)
    assert np.all(range_violation(q, joint_range) > 1e-4)


def test_bounded_spline_keeps_the_range_and_is_c1_through_the_knots(near_limit_knots, joint_range):
    knots, _ = near_limit_knots
    lower, upper = joint_range
    spline = timing.bounded_spline(knots, lower, upper)
    num_segments = knots.shape[1] - 1
    s = dense(num_segments)
    q, dq, ddq = (np.asarray(x) for x in timing.evaluate_spline(spline, s))
    assert range_violation(q, joint_range).max() <= 1e-12
    at_knots = np.arange(0, len(s), 1000)
    np.testing.assert_allclose(q[:, at_knots], knots, atol=1e-12)

    # a piecewise cubic through the knots with the knot tangents: SciPy's Hermite interpolant
    tangents = dq[:, at_knots]
    for path, w in enumerate(knots):
        reference = scipy.interpolate.CubicHermiteSpline(
            np.arange(num_segments + 1), w, tangents[path]
        )
        for order, values in enumerate((q, dq, ddq)):
            np.testing.assert_allclose(values[path], reference(s, order), atol=1e-9)

    # a knot inside the path that sits on a limit is passed at zero speed (else the path leaves
    # the range on one side of it)
    inner = knots[:, 1:-1]
    on_limit = (inner == lower) | (inner == upper)
    assert on_limit.any()
    np.testing.assert_allclose(tangents[:, 1:-1][on_limit], 0.0, atol=1e-12)

    # C1 at every knot, by one-sided finite differences from either side (h small: the second
    # derivative beside a clamped knot reaches 34 rad per unit s squared)
    h = 1e-7
    knot_s = np.arange(1, num_segments, dtype=float)
    q0, dq0, _ = (np.asarray(x) for x in timing.evaluate_spline(spline, knot_s))
    for side in (h, -h):
        q1 = np.asarray(timing.evaluate_spline(spline, knot_s + side)[0])
        np.testing.assert_allclose((q1 - q0) / side, dq0, atol=1e-5)

    # C2 except where a knot's tangent is clamped to its bound, 3 times the distance to the
    # nearer limit (the Bernstein control points beside the knot then sit on the limit)
    coef = np.asarray(spline.coefficients)
    ddq_left = 2.0 * coef[:, :-1, 2] + 6.0 * coef[:, :-1, 3]  # segment k - 1 at r = 1
    ddq_right = 2.0 * coef[:, 1:, 2]  # segment k at r = 0
    jump = np.abs(ddq_right - ddq_left) > 1e-9
    bound = 3.0 * np.minimum(upper - inner, inner - lower)
    assert jump.any()
    np.testing.assert_allclose(np.abs(tangents[:, 1:-1][jump]), bound[jump], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("knots_per_segment", [1, EXECUTION_KNOTS])
def test_bounded_spline_is_the_natural_spline_where_that_keeps_the_range(
    batch, joint_range, knots_per_segment
):
    knots = np.asarray(timing.path_knots(batch, knots_per_segment))
    natural = timing.natural_spline(knots)
    bounded = timing.bounded_spline(knots, *joint_range)
    s = dense(knots.shape[1] - 1)
    q = np.asarray(timing.evaluate_spline(natural, s)[0])
    kept = range_violation(q, joint_range) <= 0.0
    assert kept.any() and not kept.all(), kept  # both kinds among the test paths
    np.testing.assert_allclose(
        np.asarray(bounded.coefficients)[kept], np.asarray(natural.coefficients)[kept], atol=1e-12
    )
    q = np.asarray(timing.evaluate_spline(bounded, s)[0])
    assert range_violation(q, joint_range).max() <= 1e-12


def keeps_limits_between_samples_and_passes_the_knots(
    timed: timing.TimedPath, knots: np.ndarray, n: int, limits, joint_range
) -> None:
    """The range, velocity and acceleration limits at random times between the samples, and
    the path through every knot at the times of the knots' grid points (``n`` per segment)."""
    vlim, alim = limits
    t = np.random.default_rng(1).uniform(0.0, 1.0, size=(len(knots), 20000))
    q, qd, qdd = (
        np.asarray(x)
        for x in timing.evaluate_trajectory(timed, t * np.asarray(timed.duration)[:, None])
    )
    assert range_violation(q, joint_range).max() <= 1e-9
    assert np.abs(qd / vlim).max() <= 1.0 + 1e-9
    assert np.abs(qdd / alim).max() <= 1.0 + 1e-9
    q = np.asarray(timing.evaluate_trajectory(timed, np.asarray(timed.t)[:, ::n])[0])
    np.testing.assert_allclose(q, knots, atol=1e-9)


def test_timed_near_limit_paths_keep_the_range_and_every_limit(
    robot, near_limit, near_limit_knots, joint_range, limits
):
    knots, n = near_limit_knots
    vlim, alim = limits
    timed = timing.time_parameterize(robot, knots, points_per_segment=n)
    assert np.all(np.asarray(timed.ok))
    samples = timing.sample_trajectory(timed, rate=1000.0)
    q, qd, qdd = (np.asarray(x) for x in (samples.q, samples.qd, samples.qdd))
    assert range_violation(q, joint_range).max() <= 1e-9
    assert np.abs(qd / vlim).max() <= 1.0 + 1e-9
    assert np.abs(qdd / alim).max() <= 1.0 + 1e-9
    keeps_limits_between_samples_and_passes_the_knots(timed, knots, n, limits, joint_range)

    # time-optimal for its path, as toppra times it
    ratios = {}
    for path, name in enumerate(near_limit):
        one = candidate(timed.spline, path)
        ratios[name] = float(timed.duration[path]) / toppra_duration(
            spline_path(one, knots[path]), vlim, alim
        )
    print("duration / toppra:", {k: round(v, 4) for k, v in ratios.items()})
    assert all(0.99 <= ratio <= 1.10 for ratio in ratios.values()), ratios
    old = timing.time_parameterize(robot, knots, limits=unbounded(robot), points_per_segment=n)
    change = np.asarray(timed.duration) / np.asarray(old.duration)
    print("duration / natural spline's:", dict(zip(near_limit, change.round(4), strict=True)))

    # a TimingLimits without a range keeps the robot's
    default_range = timing.TimingLimits(robot.velocity_limit, robot.acceleration_limit)
    same = timing.time_parameterize(robot, knots, limits=default_range, points_per_segment=n)
    np.testing.assert_array_equal(same.duration, timed.duration)


# --- duration and limits --------------------------------------------------------------------


def test_duration_within_10_percent_of_toppra(paths, timed, limits):
    ratios = {}
    for i, (name, duration) in enumerate(zip(paths, np.asarray(timed.duration), strict=True)):
        one = candidate(timed.spline, i)
        ratios[name] = duration / toppra_duration(spline_path(one, paths[name]), *limits)
    print("duration / toppra:", {k: round(float(v), 4) for k, v in ratios.items()})
    assert np.all(np.asarray(timed.ok))
    for name, ratio in ratios.items():
        # toppra is time-optimal on its grid: much faster would mean a limit is broken
        assert 0.99 <= ratio <= 1.10, f"{name}: {ratio:.4f}"


def test_limits_hold_at_1khz_and_are_reached(batch, timed, limits, joint_range):
    vlim, alim = limits
    samples = timing.sample_trajectory(timed, rate=1000.0)
    qd, qdd = np.asarray(samples.qd), np.asarray(samples.qdd)
    assert range_violation(np.asarray(samples.q), joint_range).max() <= 1e-9
    assert np.abs(qd / vlim).max() <= 1.0 + 1e-9
    assert np.abs(qdd / alim).max() <= 1.0 + 1e-9
    # time-optimal: every trajectory runs at a limit somewhere
    usage = np.maximum(np.abs(qd / vlim).max(axis=(1, 2)), np.abs(qdd / alim).max(axis=(1, 2)))
    assert np.all(usage >= 0.999), usage

    # between the samples too: dense random times on the first two candidates
    t = (
        np.random.default_rng(0).uniform(0.0, 1.0, size=(2, 20000))
        * np.asarray(timed.duration[:2])[:, None]
    )
    two = jax.tree_util.tree_map(lambda x: x[:2], timed)
    _, qd, qdd = (np.asarray(x) for x in timing.evaluate_trajectory(two, t))
    assert np.abs(qd / vlim).max() <= 1.0 + 1e-9
    assert np.abs(qdd / alim).max() <= 1.0 + 1e-9


def test_samples_at_100hz_are_consistent(batch, timed, limits):
    _, alim = limits
    samples = timing.sample_trajectory(timed)
    t, q, qd, qdd = (np.asarray(x) for x in (samples.t, samples.q, samples.qd, samples.qdd))
    count = np.asarray(samples.count)
    h = 1.0 / timing.CONTROL_RATE_HZ
    np.testing.assert_allclose(np.diff(t, axis=-1), h, atol=1e-12)
    duration = np.asarray(timed.duration)
    np.testing.assert_array_equal(count, np.ceil(duration / h).astype(int) + 1)
    assert np.all(t[np.arange(len(t)), count - 1] >= duration)
    assert np.all(t[np.arange(len(t)), count - 2] < duration)
    for path in range(len(batch)):
        end = count[path]
        np.testing.assert_allclose(q[path, 0], batch[path, 0], atol=1e-12)
        np.testing.assert_allclose(q[path, end - 1 :] - batch[path, -1], 0.0, atol=1e-9)
        np.testing.assert_allclose(qd[path, [0, -1]], 0.0, atol=1e-12)
        # qd is alim-Lipschitz, so a central difference of q is within alim h / 2 of it
        fd_q = (q[path, 2:end] - q[path, : end - 2]) / (2 * h)
        assert np.all(np.abs(fd_q - qd[path, 1 : end - 1]) <= alim * h / 2 + 1e-9)
        # qdd jumps at the grid points; away from them a central difference of qd matches it
        fd_qd = (qd[path, 2:end] - qd[path, : end - 2]) / (2 * h)
        close = np.all(np.abs(fd_qd - qdd[path, 1 : end - 1]) <= 0.02 * alim, axis=-1)
        assert close.mean() >= 0.9, close.mean()

    # qd is the integral of qdd: each 10 ms step against the trapezoid rule on a 20 kHz grid
    fine = 200
    dense_t = t[:, :-1, None] + np.linspace(0.0, h, fine + 1)
    two = jax.tree_util.tree_map(lambda x: x[:2], timed)
    _, _, dense_qdd = (
        np.asarray(x) for x in timing.evaluate_trajectory(two, dense_t[:2].reshape(2, -1))
    )
    dense_qdd = dense_qdd.reshape(2, t.shape[1] - 1, fine + 1, -1)
    integral = np.trapezoid(dense_qdd, dx=h / fine, axis=2)
    np.testing.assert_allclose(np.diff(qd[:2], axis=1), integral, atol=2 * alim.max() * h / fine)


# --- batching and compilation ---------------------------------------------------------------


def test_batch_equals_single_candidates_and_numbers_do_not_recompile(robot, batch, timed):
    single = timing.time_parameterize(robot, batch[1])
    for name in ("sdot", "sddot", "t", "duration"):
        np.testing.assert_allclose(getattr(single, name), getattr(timed, name)[1], rtol=1e-12)
    np.testing.assert_allclose(single.spline.coefficients, timed.spline.coefficients[1], atol=1e-14)

    compiled = timing.time_parameterize_flat._cache_size()
    slower = timing.time_parameterize(
        robot,
        batch + 0.01,
        limits=timing.TimingLimits.from_robot(robot, scale=0.5),
        grasp_index=np.array([1, 2, 3, 2, 1]),
        grasp_speed=0.05,
    )
    assert np.all(np.asarray(slower.duration) > np.asarray(timed.duration))
    wider = dataclasses.replace(timing.TimingLimits.from_robot(robot), lower=robot.q_lower - 0.1)
    for other in (wider, unbounded(robot)):  # a new joint range is a number too
        timing.time_parameterize(robot, batch, limits=other)
    assert timing.time_parameterize_flat._cache_size() == compiled


# --- grasp on the move ----------------------------------------------------------------------


@pytest.mark.parametrize("bound", [0.01, 0.0])
def test_grasp_speed_bound_slows_the_palm_just_enough(robot, paths, limits, bound):
    w = paths["table_to_shelf"]
    n = 100
    # the same path (a grasp knot shapes it: grasp_knot_tangents) without a speed bound
    free = timing.time_parameterize(robot, w, grasp_index=PICK, grasp_speed=np.inf)
    bounded = timing.time_parameterize(robot, w, grasp_index=PICK, grasp_speed=bound)
    loose = timing.time_parameterize(robot, w, grasp_index=PICK, grasp_speed=10.0)

    def palm_speed_at_pick(tp):
        t_pick = np.asarray(tp.t)[PICK * n]
        q, qd, _ = (np.asarray(x) for x in timing.evaluate_trajectory(tp, np.array([t_pick])))
        np.testing.assert_allclose(q[0], w[PICK], atol=1e-9)  # it passes the pick waypoint
        return float(palm_speed(robot, q[0], qd[0])), qd[0]

    free_speed, _ = palm_speed_at_pick(free)
    speed, qd = palm_speed_at_pick(bounded)
    assert free_speed > 0.01  # the bound is active
    assert speed <= bound + 1e-12
    if bound > 0:
        assert speed >= 0.999 * bound  # not slower than needed there
    else:
        np.testing.assert_allclose(qd, 0.0, atol=1e-12)
        assert float(bounded.sdot[PICK * n]) == 0.0
    assert float(bounded.duration) >= float(free.duration)
    np.testing.assert_allclose(loose.duration, free.duration, rtol=1e-12)

    vlim, alim = limits
    samples = timing.sample_trajectory(bounded, rate=1000.0)
    assert np.abs(np.asarray(samples.qd) / vlim).max() <= 1.0 + 1e-9
    assert np.abs(np.asarray(samples.qdd) / alim).max() <= 1.0 + 1e-9


def test_a_joint_that_turns_at_the_grasp_turns_there_not_beyond(robot, paths):
    # The lift comes down to the object and goes back up: the natural spline carries it on
    # below the pick (a closing hand pressing the object into the table); with the grasp knot
    # it turns at the pick. The joints that keep their direction through the pick follow the
    # natural spline exactly (each joint's spline is its own).
    w = np.array(paths["table_to_shelf"])
    lift = 3
    w[PICK - 1, lift], w[PICK, lift], w[PICK + 1, lift] = 0.30, 0.10, 0.12
    knots = np.asarray(timing.path_knots(w))
    k = PICK * EXECUTION_KNOTS
    s = np.linspace(k - 1, k + 1, 401)
    free = unbounded(robot)  # no joint range: the natural spline, but for the grasp knot
    natural = timing.time_parameterize(robot, knots, limits=free)
    grasp = timing.time_parameterize(robot, knots, limits=free, grasp_index=k, grasp_speed=np.inf)
    q_nat = np.asarray(timing.evaluate_spline(natural.spline, s)[0])
    q_grasp, dq_grasp, _ = (np.asarray(x) for x in timing.evaluate_spline(grasp.spline, s))
    assert q_nat[:, lift].min() < 0.10 - 0.002  # the natural spline overshoots the pick
    assert q_grasp[:, lift].min() >= 0.10 - 1e-12
    np.testing.assert_allclose(dq_grasp[200, lift], 0.0, atol=1e-12)
    steps_in, steps_out = knots[k] - knots[k - 1], knots[k + 1] - knots[k]
    kept = steps_in * steps_out > 0
    assert kept.any()  # the path has a joint that keeps its direction
    np.testing.assert_allclose(q_grasp[:, kept], q_nat[:, kept], atol=1e-12)
    dq_nat = np.asarray(timing.evaluate_spline(natural.spline, s)[1])
    assert np.linalg.norm(dq_grasp[200, kept]) > 0  # still on the move there
    np.testing.assert_allclose(dq_grasp[200, kept], dq_nat[200, kept], atol=1e-12)


def test_stopping_costs_more_than_slowing(robot, paths):
    w = paths["turn_around"]
    durations = [
        float(timing.time_parameterize(robot, w, grasp_index=PICK, grasp_speed=v).duration)
        for v in (np.inf, 0.1, 0.02, 0.0)
    ]
    assert durations == sorted(durations)
    assert durations[-1] > durations[0]


# --- errors ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"waypoints": np.zeros((3, 7))}, r"8 joint values .* got shape \(3, 7\)"),
        ({"waypoints": np.zeros((1, 8))}, r"at least 2 waypoints; got shape \(1, 8\)"),
        ({"waypoints": np.zeros(8)}, r"at least 2 waypoints"),
        ({"waypoints": np.full((3, 8), np.nan)}, r"finite"),
        ({"grasp_index": 3}, r"grasp_index needs grasp_speed"),
        ({"grasp_speed": 0.1}, r"grasp_speed needs grasp_index"),
        ({"grasp_index": 3, "grasp_speed": 0.1}, r"grasp_index must be in \[0, 2\]"),
        ({"grasp_index": 1, "grasp_speed": -0.1}, r"grasp_speed must be >= 0"),
        ({"grasp_index": 1.0, "grasp_speed": 0.1}, r"grasp_index must be an integer"),
        ({"points_per_segment": 1}, r"points_per_segment must be an integer >= 2"),
    ],
)
def test_bad_input_raises_configuration_error(robot, kwargs, message):
    kwargs = {"waypoints": np.zeros((3, 8)), **kwargs}
    with pytest.raises(jaxplan.ConfigurationError, match=message):
        timing.time_parameterize(robot, **kwargs)


def test_unknown_palm_frame_lists_the_frames(robot):
    with pytest.raises(jaxplan.FrameNotFoundError, match=r"frame 'palm' not found; .*hand_palm"):
        timing.time_parameterize(robot, np.zeros((3, 8)), palm_frame="palm")


@pytest.mark.parametrize("bad", [0.0, -1.0, np.inf, np.nan])
def test_bad_limits_raise_configuration_error(robot, bad):
    velocity = np.array(robot.velocity_limit)
    velocity[3] = bad
    limits = timing.TimingLimits(velocity, np.asarray(robot.acceleration_limit))
    with pytest.raises(
        jaxplan.ConfigurationError, match=r"velocity limits must be positive .*\[3\]"
    ):
        timing.time_parameterize(robot, np.zeros((3, 8)), limits=limits)
    short = timing.TimingLimits(velocity[:7], np.asarray(robot.acceleration_limit))
    with pytest.raises(jaxplan.ConfigurationError, match=r"shape \(8,\); got \(7,\)"):
        timing.time_parameterize(robot, np.zeros((3, 8)), limits=short)


@pytest.mark.parametrize(
    ("lower", "upper", "message"),
    [
        (0.5, 0.4, r"lower <= upper; got lower \[0.5\], upper \[0.4\] at joint indices \[3\]"),
        (np.nan, 0.4, r"lower <= upper; .* at joint indices \[3\]"),
        (np.inf, np.inf, r"numbers \(or -inf/inf\) .* at joint indices \[3\]"),
    ],
)
def test_bad_joint_range_raises_configuration_error(robot, lower, upper, message):
    lo, hi = np.array(robot.q_lower), np.array(robot.q_upper)
    lo[3], hi[3] = lower, upper
    limits = dataclasses.replace(timing.TimingLimits.from_robot(robot), lower=lo, upper=hi)
    with pytest.raises(jaxplan.ConfigurationError, match=message):
        timing.time_parameterize(robot, np.zeros((3, 8)), limits=limits)
    with pytest.raises(jaxplan.ConfigurationError, match=message):
        timing.bounded_spline(np.zeros((3, 8)), lo, hi)
    with pytest.raises(jaxplan.ConfigurationError, match=r"lower joint limits .* got \(7,\)"):
        timing.bounded_spline(np.zeros((3, 8)), lo[:7], hi)


def test_sampling_errors(robot, timed):
    with pytest.raises(jaxplan.ConfigurationError, match="positive number of Hz"):
        timing.sample_trajectory(timed, rate=0.0)
    with pytest.raises(jaxplan.ConfigurationError, match="num_samples=10 is too few"):
        timing.sample_trajectory(timed, num_samples=10)


def test_path_knots_keep_the_waypoints_and_lie_on_the_segments():
    rng = np.random.default_rng(3)
    w = rng.normal(size=(2, 5, 8))
    knots = np.asarray(timing.path_knots(w, 3))
    assert knots.shape == (2, 13, 8)
    np.testing.assert_allclose(knots[:, ::3], w, atol=1e-6)  # waypoint i is knot 3 i
    for j in (1, 2):  # the inserted knots are on the straight segments, evenly spaced
        np.testing.assert_allclose(
            knots[:, j::3], w[:, :-1] + j / 3 * (w[:, 1:] - w[:, :-1]), atol=1e-6
        )
    np.testing.assert_allclose(np.asarray(timing.path_knots(w, 1)), w)
    # the spline through the midpoints stays closer to the straight segments than the spline
    # through the waypoints alone (here a short segment between long ones, as a pre-grasp)
    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.1, 0.0], [1.1, 1.0]])
    line = np.pad(line, ((0, 0), (0, 6)))

    def bulge(points):
        spline = timing.natural_spline(points)
        s = np.linspace(0, len(points) - 1, 2001)
        q = np.asarray(timing.evaluate_spline(spline, s)[0])
        return np.abs(q[:, 1][q[:, 0] < 1.0]).max()  # off the first segment (y = 0)

    assert bulge(np.asarray(timing.path_knots(line, 2))) < 0.5 * bulge(line)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_path_knots_rejects_a_bad_count(bad):
    with pytest.raises(jaxplan.ConfigurationError, match="knots_per_segment must be an integer"):
        timing.path_knots(np.zeros((3, 8)), bad)


WILD_PATH = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.5700000524520874, 0.0],
    [-1.9262588024139404, -6.1294684410095215, 6.549935340881348, 0.0, 0.0, -2.0899999141693115, -1.9199999570846558, 3.669999837875366],
    [-3.8566105365753174, -12.271320343017578, 13.112858772277832, 0.0, 0.0, 3.8399999141693115, -1.9199999570846558, 3.669999837875366],
    [-5.79509973526001, -18.437705993652344, 19.702922821044922, 0.0, 0.0, -2.0899999141693115, -1.9199999570846558, 3.669999837875366],
    [4.358652114868164, -24.641225814819336, 20.444644927978516, 0.0, 0.0, 3.8399999141693115, -1.9199999570846558, 3.669999837875366],
    [3.4600088596343994, -4.995558261871338, 32.44192123413086, 0.6899999976158142, -2.619999885559082, -2.0899999141693115, 1.2199997901916504, 3.669999837875366],
    [2.1005873680114746, 1.1542562246322632, -0.558342456817627, 0.6899999976158142, -2.619999885559082, 3.8399999141693115, 1.21999990940094, 3.669999837875366],
    [0.8385681509971619, -1.3915188312530518, -5.2375664710998535, 0.5391601920127869, -2.619999885559082, -2.0899999141693115, 1.21999990940094, -1.9199999570846558],
    [0.17456375062465668, -0.2663617432117462, -3.5088021755218506, 0.4930014908313751, -1.4647084474563599, 3.8399999141693115, 1.21999990940094, -1.9199999570846558],
    [7.36826753616333, -11.12472152709961, 23.082042694091797, 0.550273597240448, 0.0, -2.0899999141693115, 1.21999990940094, 3.669999837875366],
    [3.4871273040771484, 1.0650023221969604, 1.9315853118896484, 0.5574209690093994, 0.0, -1.8265876770019531, 1.21999990940094, 3.669999837875366],
]  # fmt: skip
"""A diverged seed of a random task (``random_scene(2)``, the second round's seeds): the base
25 m away and back, the arm's joints on their limits from knot to knot."""


def test_a_wild_path_on_its_limits_is_timed_in_finite_time():
    """The range repair's loop on a path whose knots sit on the joint limits: before the loop
    carried its knots to clamp, a comparison on the edge of a bound came out otherwise in the
    loop's condition than in its round, and timing this path (as the pipeline times every
    seed to rank them) never returned. Timed in a child process, so a hang fails the test."""
    code = (
        "import json, sys, numpy as np, jaxplan\n"
        "from jaxplan import execution\n"
        "w = np.array(json.loads(sys.stdin.read()))[None]\n"
        "t = execution.motion_times(jaxplan.default_scene().robot, w, mode='one-step',\n"
        "                           pick_waypoint=5, place_waypoint=10)\n"
        "print('duration', float(t[0]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    proc = subprocess.run(
        [sys.executable, "-c", code], input=json.dumps(WILD_PATH), capture_output=True,
        text=True, timeout=300, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    duration = float(proc.stdout.split("duration")[-1])
    assert np.isfinite(duration) and duration > 0.0


# --- the shape-preserving spline ------------------------------------------------------------


def chord_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance (joint space) of each row of ``q`` from the straight segment a-b."""
    d = b - a
    t = np.clip((q - a) @ d / max(float(d @ d), 1e-300), 0.0, 1.0)
    return np.linalg.norm(q - (a + t[:, None] * d), axis=1)


def test_the_monotone_spline_keeps_every_joint_between_its_knots_and_is_c1(batch, joint_range):
    """Each joint stays within the interval of its two knots on every segment (no overshoot,
    no turn between knots) and within its range; through the knots, C1 (left and right
    tangents from the coefficients agree); where a joint turns at a knot its tangent is 0."""
    lower, upper = joint_range
    knots = np.asarray(
        timing.path_knots(np.concatenate([batch[:, :5], [SHORT_BESIDE_LONG[:5]]]), 2)
    )
    spline = timing.bounded_spline(knots, lower, upper, monotone=True)
    num_segments = knots.shape[1] - 1
    s = dense(num_segments, 200)
    q = np.asarray(timing.evaluate_spline(spline, s)[0])
    seg = np.minimum(s.astype(int), num_segments - 1)
    low = np.minimum(knots[:, :-1], knots[:, 1:])[:, seg]
    high = np.maximum(knots[:, :-1], knots[:, 1:])[:, seg]
    assert np.max(np.maximum(low - q, q - high)) <= 1e-12
    assert range_violation(q, joint_range).max() <= 1e-12
    coef = np.asarray(spline.coefficients)
    right = coef[:, 1:, 1]  # dq/ds at the start of segments 1..K-1
    left = coef[:, :-1, 1] + 2 * coef[:, :-1, 2] + 3 * coef[:, :-1, 3]  # at the ends before
    np.testing.assert_allclose(left, right, atol=1e-9)
    step = np.diff(knots, axis=1)
    turns = step[:, :-1] * step[:, 1:] <= 0.0
    assert np.abs(right[turns]).max() <= 1e-12


def test_the_monotone_spline_holds_a_short_segment_beside_long_ones(robot, joint_range):
    """On the random task's path the C2 spline (as executions time it: the segments'
    midpoints as knots) leaves the short pick-to-lift segment by over 2 cm in joint space, and
    twice the knots per segment by over 1 cm still (the ratio of the steps stays); the
    monotone one keeps within 3 mm of it and of the approach before it, and on its own knots
    (``MONOTONE_KNOTS_PER_SEGMENT``) closer on every segment, within 1 mm of those two."""
    w = np.asarray(SHORT_BESIDE_LONG)
    lower, upper = joint_range

    def off_chords(knots_per_segment: int, monotone: bool) -> np.ndarray:
        knots = np.asarray(timing.path_knots(w, knots_per_segment))
        spline = timing.bounded_spline(knots, lower, upper, monotone=monotone)
        off = []
        for i in range(len(w) - 1):
            s = np.linspace(i, i + 1, 401) * knots_per_segment
            q = np.asarray(timing.evaluate_spline(spline, s)[0])
            off.append(chord_distance(q, w[i], w[i + 1]).max())
        return np.array(off)

    natural = {k: off_chords(k, False) for k in (EXECUTION_KNOTS, 2 * EXECUTION_KNOTS)}
    monotone = {
        k: off_chords(k, True) for k in (EXECUTION_KNOTS, timing.MONOTONE_KNOTS_PER_SEGMENT)
    }
    print("off the chords, C2:", {k: v.round(4) for k, v in natural.items()})
    print("off the chords, monotone:", {k: v.round(4) for k, v in monotone.items()})
    assert natural[EXECUTION_KNOTS][5] > 0.02 and natural[2 * EXECUTION_KNOTS][5] > 0.01
    assert monotone[EXECUTION_KNOTS][4] < 0.003 and monotone[EXECUTION_KNOTS][5] < 0.003
    # its knots hold it closer still, on every segment (the boxes of its knots shrink)
    closer = monotone[timing.MONOTONE_KNOTS_PER_SEGMENT]
    assert np.all(closer <= monotone[EXECUTION_KNOTS] + 1e-6) and closer[4:6].max() < 0.001


def test_timed_monotone_paths_keep_every_limit_near_toppra(robot, batch, limits, joint_range):
    """Timed on the monotone spline (one-step's grasp bound at the pick): velocity and
    acceleration limits at 1 kHz and between the samples, the range, through every knot, and
    time-optimal for its path within 10 % of toppra; per candidate, mixed in one batch."""
    vlim, alim = limits
    paths = np.concatenate([batch[:, :5], [SHORT_BESIDE_LONG[:5]]])
    knots = np.asarray(timing.path_knots(paths, 2))
    mixed = np.arange(len(knots)) % 2 == 0
    timed = timing.time_parameterize(
        robot, knots, grasp_index=2 * PICK, grasp_speed=0.1, monotone=mixed, points_per_segment=50
    )
    assert np.all(np.asarray(timed.ok))
    keeps_limits_between_samples_and_passes_the_knots(timed, knots, 50, limits, joint_range)
    for path in np.flatnonzero(mixed):
        alone = timing.time_parameterize(
            robot, knots[path], grasp_index=2 * PICK, grasp_speed=0.1, monotone=True,
            points_per_segment=50,
        )  # fmt: skip
        assert float(alone.duration) == pytest.approx(float(timed.duration[path]), rel=1e-6)
    unbounded_grasp = timing.time_parameterize(robot, knots, monotone=mixed, points_per_segment=50)
    for path in np.flatnonzero(mixed):
        one = candidate(unbounded_grasp.spline, path)
        ratio = float(unbounded_grasp.duration[path]) / toppra_duration(
            spline_path(one, knots[path]), vlim, alim
        )
        assert 0.99 <= ratio <= 1.10, (path, ratio)


def test_a_bad_monotone_choice_is_an_error(robot):
    with pytest.raises(jaxplan.ConfigurationError, match="monotone must be True or False"):
        timing.time_parameterize(robot, np.zeros((3, 8)), monotone=1)
    with pytest.raises(jaxplan.ConfigurationError, match="monotone must be a scalar or have"):
        timing.time_parameterize(robot, np.zeros((2, 3, 8)), monotone=np.array([True] * 3))
