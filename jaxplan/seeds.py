"""Seeds: batched inverse kinematics for the pick and place poses, and trajectories through them.

IK is the planner's own problem with one waypoint (``T = 1``): the pose equality, the joint
limits and the collision rows at that configuration, the cost pulling towards the start. It is
solved from random restarts that place the base around the target (facing it, at arm's length)
with random arm joints (the planner solves all restarts of all grasps in one vmapped call). Trajectory seeds interpolate linearly
from the start through the pre-pick, pick, pre-place and place configurations, plus Gaussian
noise off them; where the straight line of the base between two anchors crosses furniture (a
table between the pick and the shelf, say), the free waypoints between them take the base
around it instead (``BaseRouter``: the shortest path around the furniture's floor footprints,
inflated by the base's reach; the solver only pushes a seed out of a shallow collision, and a
base seeded through a table top stays stuck in it). A pre-pose is its pose moved by a
translation at the same orientation; the planner's IK solves each pose together with its
pre-pose (a two-waypoint problem, restarted from the pose's guess and that guess moved by the
translation, ``translated``), so every pose equality of a seed holds from the start, both
configurations are clear, and the solver works on the collisions between them and the tilt.
"""

from __future__ import annotations

import itertools

import numpy as np

from .collision import Obstacles
from .kinematics import Robot

REACH = (0.45, 0.75)
"""Distance range of the base centre behind the palm target along the approach [m]."""
SHOULDER_OFFSET = 0.078
"""The shoulder's lateral offset (+y of the base) [m]."""


def ik_restarts(
    robot: Robot,
    target_pos: np.ndarray,
    target_rot: np.ndarray,
    count: int,
    rng: np.random.Generator,
    yaw_reference: float,
) -> np.ndarray:
    """Random initial configurations for IK towards one palm pose (host-side)."""
    approach = target_rot[:, 2].copy()
    approach[2] = 0.0
    if np.linalg.norm(approach) < 1e-6:  # vertical approach: any heading
        heading = rng.uniform(-np.pi, np.pi, count)
    else:
        heading = np.full(count, np.arctan2(approach[1], approach[0]))
    heading = heading + rng.normal(0.0, 0.3, count)
    distance = rng.uniform(*REACH, count)
    lateral = SHOULDER_OFFSET + rng.normal(0.0, 0.05, count)
    fwd = np.stack([np.cos(heading), np.sin(heading)], 1)
    left = np.stack([-np.sin(heading), np.cos(heading)], 1)
    base = target_pos[:2] - distance[:, None] * fwd - lateral[:, None] * left
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, 0.0)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, 0.0)
    q = rng.uniform(lo, hi, size=(count, robot.num_q))
    q[:, 0:2] = base
    q[:, 2] = wrap_near(heading, yaw_reference)
    return q


BASE_X, BASE_Y, ARM_LIFT = "base_x", "base_y", "arm_lift_joint"
"""The planning joints that translate the palm in the world without turning it: the omni
base's x and y (world axes) and the arm lift (world z)."""


def translated(robot: Robot, q: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Configurations ``q`` (..., N) with the palm moved by the world translation ``offset``
    (3,) or one per configuration (..., 3) [m] at the same orientation: the base takes the
    horizontal part, the arm lift the vertical part (clipped to its limits, where the move is
    then not exact)."""
    names = robot.planning_joint_names
    x, y, lift = (names.index(n) for n in (BASE_X, BASE_Y, ARM_LIFT))
    offset = np.asarray(offset, dtype=float)
    lo, hi = (float(np.asarray(limit)[lift]) for limit in (robot.q_lower, robot.q_upper))
    out = np.array(q, dtype=float, copy=True)
    out[..., x] += offset[..., 0]
    out[..., y] += offset[..., 1]
    out[..., lift] = np.clip(out[..., lift] + offset[..., 2], lo, hi)
    return out


def wrap_near(angle: np.ndarray, reference: float) -> np.ndarray:
    """``angle`` shifted by multiples of 2 pi to within pi of ``reference``."""
    return reference + (np.asarray(angle) - reference + np.pi) % (2 * np.pi) - np.pi


FOOTPRINT_INFLATION = 0.32
"""How far the base centre keeps off a furniture footprint in a seed [m]: the base column's far
corner is 0.26 m from it, plus room for the solver's margin."""
ROBOT_HEIGHT = 1.4
"""Furniture entirely above this [m] (or within 2 cm of the floor) does not block the base."""


class BaseRouter:
    """Shortest base paths in the floor plane around the furniture of a scene: every obstacle
    (boxes, not planes) that spans the robot's height, projected to the floor as a rectangle
    and inflated by ``FOOTPRINT_INFLATION``; the paths run through the rectangles' corners (a
    visibility graph). A footprint that holds either end of a path is ignored for it (the base
    at the pick reaches under a table top)."""

    def __init__(self, obstacles: Obstacles, inflation: float = FOOTPRINT_INFLATION):
        frames = []  # (centre (2,), axes (2, 2) rows u and v, half extents (2,))
        self._routes: dict[tuple[bytes, bytes], np.ndarray] = {}  # route's answers
        center, rot, half = (
            np.asarray(x, float) for x in (obstacles.center, obstacles.rot, obstacles.half)
        )
        radius, plane, active = (
            np.asarray(x) for x in (obstacles.radius, obstacles.is_plane, obstacles.active)
        )
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        for o in range(len(center)):
            if plane[o] or not active[o]:
                continue
            corners = center[o] + (signs * half[o]) @ rot[o].T  # (8, 3)
            low, high = corners[:, 2].min() - radius[o], corners[:, 2].max() + radius[o]
            if high < 0.02 or low > ROBOT_HEIGHT:
                continue
            x_axis = rot[o][:2, 0]
            if np.linalg.norm(x_axis) < 1e-6:
                x_axis = rot[o][:2, 1]
            u = x_axis / np.linalg.norm(x_axis)
            axes = np.array([u, [-u[1], u[0]]])
            flat = corners[:, :2] - center[o][:2]
            extent = np.abs(flat @ axes.T).max(axis=0) + radius[o] + inflation
            frames.append((center[o][:2], axes, extent))
        # the footprints as arrays (K, 2), (K, 2, 2), (K, 2): every test is one numpy expression
        self._centre = np.array([f[0] for f in frames]).reshape(-1, 2)
        self._axes = np.array([f[1] for f in frames]).reshape(-1, 2, 2)
        self._extent = np.array([f[2] for f in frames]).reshape(-1, 2)
        nodes = []
        for c, axes, extent in frames:
            for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
                nodes.append(c + (np.array([sx, sy]) * extent * 1.001) @ axes)
        self.nodes = np.array([n for n in nodes if not self._inside_any(n)]).reshape(-1, 2)
        m = len(self.nodes)
        self.edges = np.full((m, m), np.inf)
        i, j = np.triu_indices(m, 1)
        clear = self._clear_many(self.nodes[i], self.nodes[j], ())
        i, j = i[clear], j[clear]
        self.edges[i, j] = self.edges[j, i] = np.linalg.norm(self.nodes[i] - self.nodes[j], axis=1)

    def _local(self, p: np.ndarray) -> np.ndarray:
        """Points (M, 2) in every footprint's frame (M, K, 2)."""
        rel = np.asarray(p, float).reshape(-1, 1, 2) - self._centre[None]
        return np.einsum("kij,mkj->mki", self._axes, rel)

    def _holding(self, p: np.ndarray) -> np.ndarray:
        """Per footprint (K,), whether it holds the point ``p`` (2,)."""
        return np.all(np.abs(self._local(p)[0]) < self._extent, axis=1)

    def _inside_any(self, p: np.ndarray) -> bool:
        return bool(np.any(self._holding(p)))

    def _clear(self, a: np.ndarray, b: np.ndarray, ignore) -> bool:
        """Whether the segment a-b misses every footprint (but those in ``ignore``)."""
        return bool(self._clear_many(a, b, ignore)[0])

    def _clear_many(self, a: np.ndarray, b: np.ndarray, ignore) -> np.ndarray:
        """Per segment a_m-b_m (a and b (M, 2), or one of them (2,)), whether it misses every
        footprint (but those in ``ignore``): Liang-Barsky against each box [-extent, extent]
        in its frame, every segment and footprint at once."""
        a, b = np.broadcast_arrays(np.atleast_2d(a), np.atleast_2d(b))
        if not len(self._extent):
            return np.ones(len(a), bool)
        p = self._local(a)  # (M, K, 2)
        d = np.einsum("kij,mj->mki", self._axes, b - a)
        extent = self._extent[None]
        parallel = np.abs(d) < 1e-12
        step = np.where(parallel, 1.0, d)
        t_a, t_b = (-extent - p) / step, (extent - p) / step
        t0 = np.where(parallel, -np.inf, np.minimum(t_a, t_b))
        t1 = np.where(parallel, np.inf, np.maximum(t_a, t_b))
        lo, hi = np.maximum(0.0, t0.max(axis=2)), np.minimum(1.0, t1.min(axis=2))
        miss = np.any(parallel & (np.abs(p) >= extent), axis=2) | (lo >= hi)
        hit = ~miss
        hit[:, list(ignore)] = False
        return ~np.any(hit, axis=1)

    def _out_of(self, p: np.ndarray) -> np.ndarray:
        """``p`` moved out of the footprints that hold it, each time to the nearest side."""
        for _ in range(3):
            holding = np.flatnonzero(self._holding(p))
            if not len(holding):
                break
            k = holding[0]
            c, axes, extent = self._centre[k], self._axes[k], self._extent[k]
            local = axes @ (p - c)
            i = int(np.argmin(extent - np.abs(local)))
            local[i] = np.copysign(extent[i] * 1.001, local[i])
            p = c + local @ axes
        return p

    def route(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The corners (K, 2) of the shortest path from ``a`` to ``b`` (2,) around the
        footprints, ends excluded; none where the straight line is clear or no path is found.
        An end inside a footprint (the base at a pick reaches under a table top) first moves
        straight out of it."""
        key = (np.asarray(a, float).tobytes(), np.asarray(b, float).tobytes())
        if key not in self._routes:  # seeds share their anchors' IK solutions: route each once
            path = self._route(np.asarray(a, float), np.asarray(b, float))
            path.flags.writeable = False
            self._routes[key] = path
        return self._routes[key]

    def _route(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if self._clear(a, b, ()):
            return np.zeros((0, 2))
        a_out, b_out = self._out_of(a), self._out_of(b)
        ignore = tuple(int(k) for k in np.flatnonzero(self._holding(a_out) | self._holding(b_out)))
        if self._clear(a_out, b_out, ignore):
            corners = np.zeros((0, 2))
        else:
            corners = self._corners(a_out, b_out, ignore)
            if corners is None:
                return np.zeros((0, 2))
        head = [a_out] if not np.allclose(a_out, a) else []
        tail = [b_out] if not np.allclose(b_out, b) else []
        return np.array([*head, *corners, *tail]).reshape(-1, 2)

    def _corners(self, a: np.ndarray, b: np.ndarray, ignore) -> np.ndarray | None:
        """Dijkstra over the corner nodes from ``a`` to ``b``; None where no path is found."""
        if not len(self.nodes):
            return None
        m = len(self.nodes)
        nodes = self.nodes
        reach_a = np.where(
            self._clear_many(a, nodes, ignore), np.linalg.norm(nodes - a, axis=1), np.inf
        )
        reach_b = np.where(
            self._clear_many(nodes, b, ignore), np.linalg.norm(nodes - b, axis=1), np.inf
        )
        dist, prev, done = reach_a.copy(), np.full(m, -1), np.zeros(m, bool)
        for _ in range(m):
            i = int(np.argmin(np.where(done, np.inf, dist)))
            if not np.isfinite(dist[i]):
                break
            done[i] = True
            better = dist[i] + self.edges[i] < dist
            dist[better], prev[better] = dist[i] + self.edges[i][better], i
        total = dist + reach_b
        end = int(np.argmin(total))
        if not np.isfinite(total[end]):
            return None
        path = [end]
        while prev[path[-1]] >= 0:
            path.append(int(prev[path[-1]]))
        return self.nodes[path[::-1]]


def _along(a: np.ndarray, corners: np.ndarray, b: np.ndarray, count: int) -> np.ndarray:
    """``count`` points (count, 2) on the polyline a, corners..., b, in order: its corners
    first (when they fit), the rest splitting the longest legs."""
    if len(corners) > count:  # too few waypoints for every corner: spread them by length
        line = np.vstack([a, corners, b])
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        at = length[-1] * np.arange(1, count + 1) / (count + 1)
        return np.stack([np.interp(at, length, line[:, i]) for i in range(2)], axis=1)
    points = [a, *corners, b]
    splits = [1] * (len(points) - 1)  # sub-legs per leg
    for _ in range(count - len(corners)):
        lengths = [
            np.linalg.norm(points[i + 1] - points[i]) / splits[i] for i in range(len(splits))
        ]
        splits[int(np.argmax(lengths))] += 1
    out = []
    for i, n in enumerate(splits):
        out += [points[i] + (points[i + 1] - points[i]) * k / n for k in range(1, n)]
        if i < len(splits) - 1:
            out.append(points[i + 1])  # a corner
    return np.array(out)


def route_bases(
    seeds: np.ndarray, q_start: np.ndarray, anchor_ts: list[int], router: BaseRouter
) -> np.ndarray:
    """The seeds (S, T, N) with the base (x, y: the first two joints) of the free waypoints
    between consecutive anchors (and between the start and the first anchor) moved onto the
    router's path between the anchors' bases, where the straight line crosses furniture."""
    out = np.array(seeds, copy=True)
    knots = [0, *sorted(anchor_ts)]
    for s in range(out.shape[0]):
        for t0, t1 in itertools.pairwise(knots):
            count = t1 - t0 - 1
            if count < 1:
                continue
            a = (q_start if t0 == 0 else out[s, t0 - 1])[:2]
            b = out[s, t1 - 1, :2]
            corners = router.route(a, b)
            if len(corners):
                out[s, t0 : t1 - 1, :2] = _along(a, corners, b, count)
    return out


def interpolate_seeds(
    q_start: np.ndarray,
    anchors: list[tuple[int, np.ndarray]],
    num_waypoints: int,
    noise: np.ndarray,
    rng: np.random.Generator,
    router: BaseRouter | None = None,
) -> np.ndarray:
    """Waypoints q_1..q_T (S, T, N): piecewise linear from ``q_start`` through the anchor
    configurations ``(waypoint, q (S, N))``, the base routed around furniture (``router``,
    ``route_bases``), plus noise (per-joint std) off the anchors."""
    count = anchors[0][1].shape[0]
    knots_t = [0] + [t for t, _ in anchors]
    knots_q = [np.broadcast_to(q_start, (count, q_start.shape[0]))] + [q for _, q in anchors]
    out = np.empty((count, num_waypoints, q_start.shape[0]))
    for t in range(1, num_waypoints + 1):
        k = (
            max(i for i, kt in enumerate(knots_t) if kt <= t)
            if t < knots_t[-1]
            else len(knots_t) - 2
        )
        t0, t1 = knots_t[k], knots_t[min(k + 1, len(knots_t) - 1)]
        frac = 1.0 if t1 == t0 else (t - t0) / (t1 - t0)
        out[:, t - 1] = (1 - frac) * knots_q[k] + frac * knots_q[min(k + 1, len(knots_q) - 1)]
    anchor_ts = {t for t, _ in anchors}
    if router is not None:
        out = route_bases(out, q_start, sorted(anchor_ts), router)
    for t in range(1, num_waypoints + 1):
        if t not in anchor_ts:
            out[:, t - 1] += rng.normal(0.0, 1.0, size=(count, q_start.shape[0])) * noise
    return out
