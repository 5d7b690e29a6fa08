"""Timed execution plans: what the robot's controller is told to do, tick by tick, for a planned
pick-and-place (the input of ``jaxplan.rollout.simulate``).

An execution is the reference trajectory of the 8 planning joints sampled at the controller's
100 Hz and the gripper command at the same ticks:

- **one-step**: one trajectory through all waypoints, timed by ``jaxplan.timing`` with the palm
  speed at the pick waypoint bounded by ``grasp_speed`` (grasping on the move). The gripper is
  commanded closed at the first tick at or after the reference passes the pick waypoint and the
  robot carries on.
- **two-step**: two rest-to-rest trajectories, start -> pick and pick -> place (the two plans),
  each timed on its own; between them the robot stands still at the pick for ``dwell_s`` while the
  gripper closes, then runs the second plan.

In both modes the gripper is commanded open at the first tick at or after the robot arrives at the
place waypoint (at rest), the robot holds still while it opens (``open_s``), and the execution is
complete then (``end_tick``): the object is released and the robot has finished. The horizon goes
on for ``settle_s`` more, holding still, so that the simulator can check that the object is at
rest. Every candidate of a batch shares the horizon (the longest candidate's); shorter ones hold
still longer.

The gripper rule follows the paper's "close when the palm is at the grasp pose" as an open-loop
timeline: the closing instant is where the *planned* palm passes the grasp pose; the simulator
checks that the *simulated* palm is within a tolerance of the grasp pose at that instant (so the
same rule holds in every backend, without a closed-loop watcher inside the rollout).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ._pytree import static_field as _static
from .choices import MODES
from .config import CLOSE_TIME_S, GRASP_SPEED, OPEN_TIME_S, SETTLE_TIME_S
from .errors import ConfigurationError, choose
from .kinematics import Robot, frame_pose
from .timing import (
    CONTROL_RATE_HZ,
    MONOTONE_KNOTS_PER_SEGMENT,
    PALM_FRAME,
    PATH_KNOTS_PER_SEGMENT,
    TimingLimits,
    evaluate_trajectory,
    path_knots,
)
from .timing import time_parameterize as _time_parameterize

GRIPPER_OPEN = 1.24
"""``hand_motor_joint`` command of the open gripper [rad] (the start keyframe's; 0.137 m pads)."""
GRIPPER_CLOSED = -0.798
"""``hand_motor_joint`` command to grasp [rad]: the joint's lower limit, so the pads squeeze the
object with the actuator's force limit (``forcerange`` 2.5 N m, about 23 N per pad) whatever its
width, as the HSR's grasp-with-effort command does."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Execution:
    """A batch of timed pick-and-place executions at the control rate. Build with
    ``build_executions``; index a sub-batch with ``execution[i]``."""

    rate: float = _static()
    """Control rate [Hz]: tick k is at time ``k / rate``."""
    mode: str = _static()
    """``one-step`` or ``two-step``."""
    q_ref: Float[Array, "B N 8"]
    """Reference positions of the planning joints at each tick [m or rad]."""
    qd_ref: Float[Array, "B N 8"]
    """Reference velocities at each tick [m/s or rad/s] (the controllers' feed-forward)."""
    gripper: Float[Array, "B N"]
    """``hand_motor_joint`` command at each tick [rad]."""
    close_tick: Int[Array, " B"]
    """First tick with the gripper commanded closed (the planned palm is at the grasp pose)."""
    release_tick: Int[Array, " B"]
    """First tick with the gripper commanded open again (the robot is at the place, at rest)."""
    end_tick: Int[Array, " B"]
    """Tick at which the place is complete (object released, robot done)."""
    pick_support_until: Float[Array, " B"]
    """Time until which the object may touch its pick support (the reference reaches the
    waypoint after the pick) [s]."""
    place_support_from: Float[Array, " B"]
    """Time from which the object may touch the place support (the reference leaves the waypoint
    before the place) [s]."""
    palm_pick_pos: Float[Array, "B 3"]
    """Grasp pose of the palm, position in the world [m]."""
    palm_pick_rot: Float[Array, "B 3 3"]
    """Grasp pose of the palm, rotation in the world."""
    motion_time: Float[Array, " B"]
    """Duration of the planned motion, dwell included, gripper opening not [s]."""
    ok: Bool[Array, " B"]
    """Whether the timing succeeded (finite durations)."""
    monotone: Bool[Array, " B"]
    """Whether the path is the shape-preserving spline (``build_executions``' ``monotone``, on
    ``MONOTONE_KNOTS_PER_SEGMENT`` knots per planned segment) rather than the C2 one."""

    @property
    def num_candidates(self) -> int:
        return self.q_ref.shape[0]

    @property
    def num_ticks(self) -> int:
        return self.q_ref.shape[1]

    @property
    def execution_time(self) -> np.ndarray:
        """(B,) time at which each place is complete [s]."""
        return np.asarray(self.end_tick) / self.rate

    def head(self, num_ticks: int) -> Execution:
        """The first ``num_ticks`` ticks only (a shorter horizon, e.g. to measure throughput);
        the events after it (release, end) keep their ticks."""
        if not 1 <= num_ticks <= self.num_ticks:
            raise ConfigurationError(f"num_ticks must be in 1..{self.num_ticks}; got {num_ticks}")
        return dataclasses.replace(
            self,
            q_ref=self.q_ref[:, :num_ticks],
            qd_ref=self.qd_ref[:, :num_ticks],
            gripper=self.gripper[:, :num_ticks],
        )

    def __getitem__(self, index) -> Execution:
        index = np.atleast_1d(np.arange(self.num_candidates)[index])
        return jax.tree_util.tree_map(lambda x: x[index], self)


def concatenate_executions(parts: Sequence[Execution]) -> Execution:
    """The candidates of several batches as one (in order), the shorter horizons held at their
    last tick to the longest one (as ``build_executions`` lays out a longer horizon: the
    reference at rest, its gripper as commanded last). Batches of both modes make a ``mixed``
    one (the simulation does not depend on the mode)."""
    if not parts:
        raise ConfigurationError("no executions to concatenate")
    rates = {ex.rate for ex in parts}
    if len(rates) > 1:
        raise ConfigurationError(f"executions at different control rates {sorted(rates)} Hz")
    modes = {ex.mode for ex in parts}
    mode = modes.pop() if len(modes) == 1 else "mixed"
    ticks = max(ex.num_ticks for ex in parts)

    def held(x, zero: bool = False):
        x = np.asarray(x)
        pad = np.repeat(x[:, -1:], ticks - x.shape[1], axis=1)
        return np.concatenate([x, np.zeros_like(pad) if zero else pad], axis=1)

    padded = [
        dataclasses.replace(
            ex,
            mode=mode,
            q_ref=held(ex.q_ref),
            qd_ref=held(ex.qd_ref, zero=True),
            gripper=held(ex.gripper),
        )
        for ex in parts
    ]
    return jax.tree_util.tree_map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *padded)


def _path_shape(monotone, knots_per_segment) -> tuple[bool, int]:
    """The spline choice and its knots per planned segment (default: ``PATH_KNOTS_PER_SEGMENT``
    for the C2 spline, ``MONOTONE_KNOTS_PER_SEGMENT`` for the monotone one); clear errors."""
    if not isinstance(monotone, bool | np.bool_):
        raise ConfigurationError(f"monotone must be True or False; got {monotone!r}")
    if knots_per_segment is None:
        knots_per_segment = MONOTONE_KNOTS_PER_SEGMENT if monotone else PATH_KNOTS_PER_SEGMENT
    return bool(monotone), knots_per_segment


def _knot_times(timed, points_per_segment: int, knots_per_segment: int = 1) -> np.ndarray:
    """(B, K + 1) time at which each candidate's reference passes each waypoint."""
    return np.asarray(timed.t)[:, :: points_per_segment * knots_per_segment]


@dataclasses.dataclass(frozen=True)
class _Timing:
    """The timed motion of a batch of candidates, before it is laid out in ticks."""

    ok: np.ndarray
    t_pick: np.ndarray
    motion: np.ndarray
    pick_until: np.ndarray
    place_from: np.ndarray
    dwell: np.ndarray
    timed: object = None
    """One-step: the timed path."""
    first: object = None
    """Two-step: the timed pick plan (it ends at ``t_pick``)."""
    second: object = None
    """Two-step: the timed place plan (it starts at ``t_pick + dwell``)."""


def _time(
    robot, waypoints, mode, pick_waypoint, place_waypoint, limits, grasp_speed, dwell_s,
    points_per_segment, knots_per_segment, monotone,
) -> tuple[np.ndarray, _Timing]:  # fmt: skip
    """Checked (B, K + 1, 8) waypoints and their timed motion (``build_executions``' modes)."""
    choose("mode", mode, MODES)
    w = np.asarray(waypoints, dtype=float)
    if w.ndim == 2:
        w = w[None]
    if w.ndim != 3 or w.shape[-1] != robot.num_q:
        raise ConfigurationError(
            f"waypoints must have shape (B, K + 1, {robot.num_q}); got {np.shape(waypoints)}"
        )
    num_knots = w.shape[1]
    place_waypoint = num_knots - 1 if place_waypoint is None else place_waypoint
    if place_waypoint != num_knots - 1:
        raise ConfigurationError(
            f"the place waypoint must be the last one ({num_knots - 1}); got {place_waypoint}"
        )
    if not 1 <= pick_waypoint < place_waypoint:
        raise ConfigurationError(
            f"pick_waypoint must be in 1..{place_waypoint - 1}; got {pick_waypoint}"
        )
    if not dwell_s >= 0:
        raise ConfigurationError(f"dwell_s must be >= 0 s; got {dwell_s}")
    batch = w.shape[0]
    kps = knots_per_segment
    path = np.asarray(path_knots(w, kps))
    n = max(2, math.ceil(points_per_segment / kps))  # grid intervals per spline segment
    p = pick_waypoint
    if mode == "one-step":
        timed = _time_parameterize(
            robot,
            path,
            limits=limits,
            grasp_index=p * kps,
            grasp_speed=grasp_speed,
            monotone=monotone,
            points_per_segment=n,
        )
        knots = _knot_times(timed, n, kps)
        durations = np.asarray(timed.duration)
        return w, _Timing(
            ok=np.asarray(timed.ok),
            t_pick=knots[:, p],
            motion=durations,
            pick_until=knots[:, p + 1],
            place_from=knots[:, -2],
            dwell=np.zeros(batch),
            timed=timed,
        )
    first = _time_parameterize(
        robot, path[:, : p * kps + 1], limits=limits, monotone=monotone, points_per_segment=n
    )
    second = _time_parameterize(
        robot, path[:, p * kps :], limits=limits, monotone=monotone, points_per_segment=n
    )
    d1, d2 = np.asarray(first.duration), np.asarray(second.duration)
    dwell = np.full(batch, float(dwell_s))
    k2 = _knot_times(second, n, kps)
    return w, _Timing(
        ok=np.asarray(first.ok) & np.asarray(second.ok),
        t_pick=d1,
        motion=d1 + dwell + d2,
        pick_until=d1 + dwell + k2[:, 1],
        place_from=d1 + dwell + k2[:, -2],
        dwell=dwell,
        first=first,
        second=second,
    )


def motion_times(
    robot: Robot,
    waypoints: Float[Array, "B K+1 8"],
    *,
    mode: str = "one-step",
    pick_waypoint: int,
    place_waypoint: int | None = None,
    limits: TimingLimits | None = None,
    grasp_speed: float | np.ndarray = GRASP_SPEED,
    dwell_s: float = CLOSE_TIME_S,
    points_per_segment: int = 100,
    knots_per_segment: int | None = None,
    monotone: bool = False,
) -> np.ndarray:
    """(B,) duration of each candidate's timed motion, as ``build_executions`` times it (dwell
    included, gripper opening not; inf where the timing fails), without sampling the ticks:
    cheap enough to rank thousands of candidates by how fast they would run."""
    monotone, knots_per_segment = _path_shape(monotone, knots_per_segment)
    _, timing = _time(
        robot, waypoints, mode, pick_waypoint, place_waypoint, limits, grasp_speed, dwell_s,
        points_per_segment, knots_per_segment, monotone,
    )  # fmt: skip
    return np.where(timing.ok & np.isfinite(timing.motion), timing.motion, np.inf)


def build_executions(
    robot: Robot,
    waypoints: Float[Array, "B K+1 8"],
    *,
    mode: str = "one-step",
    pick_waypoint: int,
    place_waypoint: int | None = None,
    limits: TimingLimits | None = None,
    grasp_speed: float | np.ndarray = GRASP_SPEED,
    palm_pick_pose: tuple[np.ndarray, np.ndarray] | None = None,
    rate: float = CONTROL_RATE_HZ,
    dwell_s: float = CLOSE_TIME_S,
    open_s: float = OPEN_TIME_S,
    settle_s: float = SETTLE_TIME_S,
    num_ticks: int | None = None,
    points_per_segment: int = 100,
    knots_per_segment: int | None = None,
    monotone: bool = False,
) -> Execution:
    """Time planned waypoints (batched, start included) and lay out the controller's ticks.

    Args:
        robot: the robot (limits, palm kinematics).
        waypoints: (B, K + 1, 8) or (K + 1, 8) planned waypoints, the start first.
        mode: ``one-step`` (grasp on the move at ``grasp_speed``) or ``two-step`` (stop at the
            pick, close for ``dwell_s``, then the second plan).
        pick_waypoint: index of the pick waypoint (the grasp pose).
        place_waypoint: index of the place waypoint; must be the last (the default).
        limits: joint limits of the timing (default the robot's planner limits).
        grasp_speed: one-step only: the largest palm speed at the pick [m/s] (0 stops there).
        palm_pick_pose: (position (3,) or (B, 3), rotation (3, 3) or (B, 3, 3)) of the palm at the
            grasp; default the palm pose of the pick waypoint.
        rate: control rate [Hz].
        dwell_s: two-step only: standing time at the pick while the gripper closes [s].
        open_s: standing time at the place while the gripper opens [s].
        settle_s: simulated time after the place is complete [s].
        num_ticks: horizon in ticks (default: what the longest candidate needs).
        points_per_segment: the timing's grid resolution (intervals per planned segment).
        knots_per_segment: spline knots per planned segment (``jaxplan.timing.path_knots``):
            1 is the spline through the waypoints alone; 2 adds the segments' midpoints; default
            ``PATH_KNOTS_PER_SEGMENT`` (2), with ``monotone`` ``MONOTONE_KNOTS_PER_SEGMENT`` (4).
        monotone: the shape-preserving spline, every joint between its values at the two knots
            of each segment (``jaxplan.timing.segment_ranges``), instead of the C2 one, which
            can swing off a short segment beside a long one.
    """
    for name, value in (("open_s", open_s), ("settle_s", settle_s)):
        if not value >= 0:
            raise ConfigurationError(f"{name} must be >= 0 s; got {value}")
    if not rate > 0:
        raise ConfigurationError(f"rate must be positive [Hz]; got {rate}")
    monotone, knots_per_segment = _path_shape(monotone, knots_per_segment)
    w, timing = _time(
        robot, waypoints, mode, pick_waypoint, place_waypoint, limits, grasp_speed, dwell_s,
        points_per_segment, knots_per_segment, monotone,
    )  # fmt: skip
    batch, p = w.shape[0], pick_waypoint
    finite = timing.ok & np.isfinite(timing.motion)
    motion = np.where(finite, timing.motion, 0.0)
    close_tick = np.ceil(np.where(finite, timing.t_pick, 0.0) * rate - 1e-9).astype(np.int64)
    release_tick = np.ceil(motion * rate - 1e-9).astype(np.int64)
    open_ticks = int(np.ceil(open_s * rate - 1e-9))
    end_tick = release_tick + open_ticks
    needed = int(end_tick.max(initial=0)) + int(np.ceil(settle_s * rate - 1e-9)) + 1
    if num_ticks is None:
        num_ticks = needed
    elif num_ticks < needed:
        raise ConfigurationError(f"num_ticks={num_ticks} is too few: the executions need {needed}")
    t = np.arange(num_ticks) / rate

    tt = np.broadcast_to(t, (batch, num_ticks))
    if mode == "one-step":
        q, qd, _ = evaluate_trajectory(timing.timed, tt)
        q, qd = np.asarray(q), np.asarray(qd)
    else:
        q1, qd1, _ = (np.asarray(x) for x in evaluate_trajectory(timing.first, tt))
        t2 = tt - (timing.t_pick + timing.dwell)[:, None]
        q2, qd2, _ = (np.asarray(x) for x in evaluate_trajectory(timing.second, t2))
        in_first = (t2 < 0)[..., None]
        q, qd = np.where(in_first, q1, q2), np.where(in_first, qd1, qd2)
    # a failed timing holds the start
    q = np.where(finite[:, None, None], q, w[:, :1])
    qd = np.where(finite[:, None, None], qd, 0.0)

    k = np.arange(num_ticks)
    closed = (k[None] >= close_tick[:, None]) & (k[None] < release_tick[:, None])
    gripper = np.where(closed, GRIPPER_CLOSED, GRIPPER_OPEN)

    if palm_pick_pose is None:
        pos, rot = frame_pose(robot, jnp.asarray(w[:, p]), PALM_FRAME)
    else:
        pos, rot = palm_pick_pose
    pos = np.broadcast_to(np.asarray(pos, dtype=float), (batch, 3))
    rot = np.broadcast_to(np.asarray(rot, dtype=float), (batch, 3, 3))
    return Execution(
        rate=float(rate),
        mode=mode,
        q_ref=q,
        qd_ref=qd,
        gripper=gripper,
        close_tick=close_tick,
        release_tick=release_tick,
        end_tick=end_tick,
        pick_support_until=np.where(finite, timing.pick_until, 0.0),
        place_support_from=np.where(finite, timing.place_from, 0.0),
        palm_pick_pos=np.array(pos),
        palm_pick_rot=np.array(rot),
        motion_time=motion,
        ok=finite,
        monotone=np.full(batch, monotone),
    )


# --------------------------------------------------------------------------- how it moves

SLOW_FRACTION = 0.1
"""``motion_profile``: the base counts as slow below this fraction of its peak speed."""
REST_SPEED = 1e-3
"""``motion_profile``: every planning joint's reference speed below this is at rest [m/s or
rad/s]."""
MIN_STOP_S = 0.1
"""``motion_profile``: a stop is a rest of at least this long between start and place [s]."""


@dataclasses.dataclass(frozen=True)
class MotionProfile:
    """How one timed execution moves: the commanded reference from the start until the robot
    arrives at the place (the release tick), at the control rate."""

    time_s: np.ndarray
    """(K,) tick times [s]."""
    base_speed: np.ndarray
    """(K,) the base's planar speed [m/s]."""
    palm_speed: np.ndarray
    """(K,) the palm's speed in the world [m/s]."""
    peak_base_speed: float
    """Largest base speed [m/s]."""
    slow_time_s: float
    """Time the base moves below ``SLOW_FRACTION`` of its peak speed (the start and the end
    included) [s]."""
    stops: int
    """Rests of the whole robot (every planning joint below ``REST_SPEED``) of at least
    ``MIN_STOP_S``, between the start and the arrival at the place."""
    stop_time_s: float
    """Their total duration [s]."""
    motion_time_s: float
    """Duration of the motion (to the release tick) [s]."""

    def record(self, rate_hz: float = 10.0) -> dict:
        """Its numbers and the two speed curves resampled at ``rate_hz`` (a small JSON
        record)."""
        tick = float(self.time_s[1] - self.time_s[0])
        step = max(1, round(1.0 / (tick * rate_hz)))
        return {
            "peak_base_speed": self.peak_base_speed,
            "slow_time_s": self.slow_time_s,
            "stops": self.stops,
            "stop_time_s": self.stop_time_s,
            "motion_time_s": self.motion_time_s,
            "slow_fraction": SLOW_FRACTION,
            "curve_time_s": self.time_s[::step].round(3).tolist(),
            "base_speed": self.base_speed[::step].round(4).tolist(),
            "palm_speed": self.palm_speed[::step].round(4).tolist(),
        }


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of each run of True in a 1-D boolean array (end exclusive)."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def motion_profile(robot: Robot, ex: Execution, index: int = 0) -> MotionProfile:
    """The motion profile of candidate ``index`` of ``ex`` (see ``MotionProfile``): base and
    palm speed along the reference, the time the base spends below ``SLOW_FRACTION`` of its
    peak, and the stops of the whole robot between the start and the place (two-step stands
    at the pick while the gripper closes; one-step passes it moving)."""
    end = int(np.asarray(ex.release_tick)[index])
    if end < 2:
        raise ConfigurationError(f"candidate {index} has no motion to profile (timing failed)")
    q = np.asarray(ex.q_ref[index])[:end]
    qd = np.asarray(ex.qd_ref[index])[:end]
    t = np.arange(end) / ex.rate
    base = np.hypot(qd[:, 0], qd[:, 1])
    palm, _ = frame_pose(robot, jnp.asarray(q), PALM_FRAME)
    palm = np.asarray(palm)
    palm_speed = np.linalg.norm(np.gradient(palm, 1.0 / ex.rate, axis=0), axis=1)
    peak = float(base.max())
    slow = float(np.sum(base < SLOW_FRACTION * peak)) / ex.rate if peak > 0 else end / ex.rate
    rest = np.max(np.abs(qd), axis=1) < REST_SPEED
    shortest = int(np.ceil(MIN_STOP_S * ex.rate - 1e-9))
    stops = [(a, b) for a, b in _runs(rest) if a > 0 and b < end and b - a >= shortest]
    return MotionProfile(
        time_s=t,
        base_speed=base,
        palm_speed=palm_speed,
        peak_base_speed=peak,
        slow_time_s=slow,
        stops=len(stops),
        stop_time_s=float(sum(b - a for a, b in stops)) / ex.rate,
        motion_time_s=end / ex.rate,
    )


GRASP_DIRECTIONS = ("along the approach", "lifting", "sideways")
"""``palm_motion_at_grasp``: the classes of the palm's motion while the gripper closes."""


def palm_motion_at_grasp(robot: Robot, ex: Execution, close_s: float = CLOSE_TIME_S) -> list[dict]:
    """Per candidate: how the commanded palm moves while the gripper closes (from the closing
    tick for ``close_s``): its speed at the closing tick [m/s], its displacement over the
    closing time [m] split into the component along the grasp's approach (the palm's z at the
    grasp pose, towards the object), the vertical one (world z, perpendicular to the approach)
    and the sideways rest, and the class (``GRASP_DIRECTIONS``) of the largest of the three."""
    rate = ex.rate
    ticks = round(close_s * rate)
    out = []
    for i in range(ex.num_candidates):
        k = int(np.asarray(ex.close_tick)[i])
        last = min(k + ticks, ex.num_ticks - 1)
        window = np.asarray(ex.q_ref[i])[[max(k - 1, 0), k, min(k + 1, ex.num_ticks - 1), last]]
        pos, _ = frame_pose(robot, jnp.asarray(window), PALM_FRAME)
        pos = np.asarray(pos)
        speed = float(np.linalg.norm(pos[2] - pos[0]) * rate / 2.0)
        move = pos[3] - pos[1]
        approach = np.asarray(ex.palm_pick_rot)[i][:, 2]
        up = np.array([0.0, 0.0, 1.0]) - approach * approach[2]  # vertical, across the approach
        up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-6 else np.zeros(3)
        along, lift = float(move @ approach), float(move @ up)
        side = float(np.linalg.norm(move - along * approach - lift * up))
        parts = (abs(along), abs(lift), side)
        out.append(
            {
                "speed_at_close": speed,
                "displacement": float(np.linalg.norm(move)),
                "along_approach": along,
                "vertical": lift,
                "sideways": side,
                "direction": GRASP_DIRECTIONS[int(np.argmax(parts))],
            }
        )
    return out
