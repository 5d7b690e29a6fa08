"""Time parameterisation: a cubic spline through the waypoints that keeps the joint range, timed
as fast as the joint limits allow.

The geometric path ``q(s)`` is a piecewise cubic through the ``K + 1`` waypoints with knots at
``s = 0, 1, ..., K`` (``bounded_spline``). If the natural cubic spline (C2, second derivative zero
at both ends; the same curve as SciPy's ``CubicSpline(range(K + 1), waypoints,
bc_type="natural")``) stays inside the joint range, the path is that spline. But the natural
spline overshoots its knots, and a waypoint on (or near) a joint limit then puts the path outside
the range, which a trajectory controller rejects. The fix clamps knot tangents:

- Written in Bernstein form, segment k of joint j has the control points ``y_k``,
  ``y_k + m_k / 3``, ``y_{k+1} - m_{k+1} / 3``, ``y_{k+1}`` (``m`` the tangents dq/ds at the
  knots), and a cubic lies in the convex hull of its control points. So if every control point is
  in ``[lower, upper]``, the whole segment is, at every ``s``, not only at the knots. For the
  tangent at knot k that is ``|m_k| <= 3 min(upper - y_k, y_k - lower)`` (at the two end knots
  only the side that has a segment counts). A knot on a limit gets a zero tangent, which is also
  necessary: a nonzero one leaves the range on one side of the knot.
- The tangents start as the natural spline's. Per joint, a segment that leaves the range has an
  end tangent outside its bound (else the hull keeps it inside); those tangents are clamped to
  their bounds, and the C2 conditions are solved again at the other knots with the clamped ones
  fixed (a clamped spline between them). This repeats until no segment leaves the range: at most
  ``K + 1`` rounds, since a clamped knot stays clamped and every round clamps another. Whether a
  segment leaves the range is decided exactly, from its values at its ends and at the roots of
  its derivative, so a segment that stays inside is never clamped for the hull's sake.
- Knots the repair never touches keep C2 continuity; at a clamped knot the path is C1 (the second
  derivative jumps there). A path that the natural spline keeps in range is exactly the natural
  spline, so its timing is unchanged. Otherwise it is the piecewise cubic through the knots with
  continuous tangents and the clamped ones that bends least (integral of ``|q''|^2``: its
  stationarity conditions are the C2 conditions at the free knots and natural free ends).
- Waypoints outside the range (by a rounding error of the planner, say) get a zero tangent: the
  path then strays no further outside than they do.

Only the joints whose natural spline leaves the range change, mostly next to the clamped knots
(the change decays by about 0.27 per knot away from them). The limit forces the joint to slow
down at such a knot (to rest at a knot on a limit) and the C2 neighbours catch up, so the path can
deviate more or less from the straight segments between the knots than the natural spline did:
on the near-limit cases of ``tests/test_timing.py`` with the segment midpoints as knots
(``path_knots``), the largest per-joint deviation at equal ``s`` grows by up to 25% (0.104 to
0.130 rad), and from 0.375 to 0.538 rad where wrist_roll sweeps its whole range between two
waypoints on its two limits (without the midpoints it shrinks there, from 0.937 to 0.538 rad).
A monotone (shape-preserving, e.g. PCHIP) spline would also keep the range, but it changes every
path, also far from any limit, and is only C1 everywhere: on the HSR-like and random test paths
it is up to 8% slower, and it follows the HSR-like paths' straight segments less closely
(0.085 -> 0.116 rad on ``turn_around``).

The path is timed by TOPP-RA's reachability analysis on a fixed grid of ``points_per_segment``
intervals per segment: a backward pass computes the largest reachable path speed at every grid
point, a forward pass takes the largest admissible path acceleration, and the trajectory starts and
ends at rest.

The path acceleration is constant on each grid interval, so ``sdot**2`` is linear there; the
velocity and acceleration limits are imposed on the whole interval, not only at the grid points:
both interval ends are constrained, with a margin equal to the exact bound on how far the
(quadratic) joint velocity and acceleration of a cubic segment can bulge between them. Each
interval's ends are evaluated on its own segment (one-sided at knots), so a second derivative that
jumps at a clamped knot is bounded on both sides. The timed trajectory therefore never exceeds a
limit at any time, whatever rate it is sampled at, and it converges to the time-optimal one as the
grid is refined (at 100 points per segment, 0.04-0.4% longer than toppra's time-optimal
parameterisation of the same path on HSR-like and random paths, up to 0.8% on paths with clamped
knots, where toppra, which checks the grid points only, sees one side of the jump).

A bound on the Cartesian speed of the palm at one waypoint (grasping on the move) caps the path
speed at that knot; a bound of 0 stops the robot there (as two-step planning does between its two
plans). At that grasp knot every joint that turns back there gets a zero tangent
(``grasp_knot_tangents``; C1 there, C2 elsewhere), so it turns at the grasp and not beyond, and
the joints that keep their direction keep the natural spline: the hand passes the grasp on the
move without running on into the object or its support. Everything is written for one
candidate and batched with ``vmap``; limits, grasp index and grasp speed are array leaves, so
changing them never recompiles.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._pytree import static_field as _static
from .errors import ConfigurationError
from .kinematics import Robot, frame_index, frame_jacobian

CONTROL_RATE_HZ = 100.0
"""The HSR controller's rate, the default rate of ``sample_trajectory`` [Hz]."""
PALM_FRAME = "hand_palm_link"
"""The frame whose linear speed the grasp-speed bound limits."""
_X_MAX = 1e10
"""Largest squared path speed [1/s^2]; only reached on segments along which nothing moves."""
_SAMPLE_BLOCK = 128
"""Default sample counts are rounded up to a multiple of this, to share compiled shapes."""
MONOTONE_KNOTS_PER_SEGMENT = 4
"""Spline knots per planned segment of an execution's path on the shape-preserving spline
(``monotone``): each of its segments keeps within the box of its two knots, so more knots hold
it closer to the straight lines (unlike the C2 spline, whose swing keeps the ratio of the
steps): on ``random_scene(41)`` a fallback seed executes with 4 and cuts a neighbour with 2."""
PATH_KNOTS_PER_SEGMENT = 2
"""Spline knots per planned segment in an execution's path (``path_knots``): the waypoints and
the middle of every straight segment between them. A spline through the waypoints alone bulges
off the checked straight lines where short and long segments meet (on the default scene the
open fingers swept into the table between the pre-grasp and the grasp); the midpoints, which the
planner checks for collision, hold it closer to the lines (``tests/test_timing.py``: under half
the bulge) at the cost of sharper turns at the waypoints, i.e. slightly longer executions."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TimingLimits:
    """Joint limits that the timed trajectory keeps: symmetric velocity and acceleration bounds,
    and the position range. Build it with ``from_robot``."""

    velocity: Float[Array, " N"]
    """Largest joint speed [m/s or rad/s], positive."""
    acceleration: Float[Array, " N"]
    """Largest joint acceleration [m/s^2 or rad/s^2], positive."""
    lower: Float[Array, " N"] | None = None
    """Lowest joint position [m or rad], ``-inf`` for none; ``None``: the robot's
    ``q_lower`` (resolved by ``time_parameterize``)."""
    upper: Float[Array, " N"] | None = None
    """Highest joint position [m or rad], ``inf`` for none; ``None``: the robot's ``q_upper``."""

    @classmethod
    def from_robot(cls, robot: Robot, scale: float = 1.0) -> TimingLimits:
        """The robot's planner limits (``robot.velocity_limit``, ``robot.acceleration_limit``),
        times ``scale`` (e.g. 0.9 to leave headroom for tracking), and its joint range
        (``robot.q_lower``, ``robot.q_upper``, not scaled)."""
        if not scale > 0:
            raise ConfigurationError(f"limit scale must be positive; got {scale}")
        return cls(
            velocity=jnp.asarray(robot.velocity_limit) * scale,
            acceleration=jnp.asarray(robot.acceleration_limit) * scale,
            lower=jnp.asarray(robot.q_lower),
            upper=jnp.asarray(robot.q_upper),
        )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Spline:
    """A piecewise cubic path ``q(s)``, ``s`` in [0, K], one segment per unit of ``s``."""

    coefficients: Float[Array, "*batch K 4 N"]
    """Segment k is ``c0 + c1*r + c2*r**2 + c3*r**3`` with ``r = s - k`` in [0, 1] [m or rad]."""

    @property
    def num_segments(self) -> int:
        """K, the number of segments (one fewer than the waypoints)."""
        return self.coefficients.shape[-3]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TimedPath:
    """A spline path and its time scaling on a grid of ``K * points_per_segment + 1`` points."""

    points_per_segment: int = _static()
    """Grid intervals per spline segment; grid point i is at ``s = i / points_per_segment``."""
    spline: Spline
    """The geometric path."""
    sdot: Float[Array, "*batch M"]
    """Path speed ds/dt at each grid point [1/s]; 0 at both ends."""
    sddot: Float[Array, "*batch M-1"]
    """Path acceleration, constant on each grid interval [1/s^2]."""
    t: Float[Array, "*batch M"]
    """Time at which the trajectory passes each grid point [s]."""
    duration: Float[Array, " *batch"]
    """Total duration [s]."""
    ok: Bool[Array, " *batch"]
    """Whether the result is finite (false for non-finite input)."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Samples:
    """A timed trajectory sampled at a fixed rate; samples after the end hold the final state."""

    t: Float[Array, "*batch S"]
    """Sample times ``i / rate`` [s]."""
    q: Float[Array, "*batch S N"]
    """Joint positions [m or rad]."""
    qd: Float[Array, "*batch S N"]
    """Joint velocities [m/s or rad/s]."""
    qdd: Float[Array, "*batch S N"]
    """Joint accelerations [m/s^2 or rad/s^2]."""
    count: Int[Array, " *batch"]
    """Samples that make up the trajectory: up to and including the first at or after its end."""


# --- spline ---------------------------------------------------------------------------------


def _spline_one(waypoints: Array) -> Array:
    """Natural cubic spline coefficients (K, 4, N) through (K + 1, N) waypoints, unit knot spacing."""
    y = waypoints
    num_segments = y.shape[0] - 1
    if num_segments == 1:
        m = jnp.zeros_like(y)
    else:
        # M[k-1] + 4 M[k] + M[k+1] = 6 (y[k+1] - 2 y[k] + y[k-1]), M[0] = M[K] = 0
        size = num_segments - 1
        ones = jnp.ones(size, dtype=y.dtype)
        inner = jax.lax.linalg.tridiagonal_solve(
            ones.at[0].set(0.0),
            4.0 * ones,
            ones.at[-1].set(0.0),
            6.0 * (y[2:] - 2.0 * y[1:-1] + y[:-2]),
        )
        m = jnp.pad(inner, ((1, 1), (0, 0)))
    c1 = y[1:] - y[:-1] - (2.0 * m[:-1] + m[1:]) / 6.0
    return jnp.stack([y[:-1], c1, 0.5 * m[:-1], (m[1:] - m[:-1]) / 6.0], axis=1)


def _tangent_bounds(y: Array, lower: Array, upper: Array) -> tuple[Array, Array]:
    """Range (K + 1, N) of knot tangents dq/ds that keep the Bernstein control points next to
    each knot, ``y_k - m_k / 3`` (segment k - 1) and ``y_k + m_k / 3`` (segment k), within
    each segment's range [lower, upper] ((K, N), or (N,) for all segments alike); it always
    holds 0 (a knot outside the range gets a zero tangent)."""
    lo = jnp.broadcast_to(lower, (y.shape[0] - 1, y.shape[1]))
    hi = jnp.broadcast_to(upper, lo.shape)
    none = jnp.full_like(y[:1], jnp.inf)
    lo_next, hi_next = jnp.concatenate([lo, -none]), jnp.concatenate([hi, none])
    lo_prev, hi_prev = jnp.concatenate([-none, lo]), jnp.concatenate([none, hi])
    m_lo = jnp.maximum(3.0 * (lo_next - y), 3.0 * (y - hi_prev))
    m_hi = jnp.minimum(3.0 * (hi_next - y), 3.0 * (y - lo_prev))
    return jnp.minimum(m_lo, 0.0), jnp.maximum(m_hi, 0.0)


def segment_ranges(
    waypoints: Array, lower: Array, upper: Array, monotone: Array
) -> tuple[Array, Array]:
    """The range (K, N) each segment of the spline through (K + 1, N) ``waypoints`` keeps: the
    joint range [``lower``, ``upper``]; with ``monotone`` also the interval between the
    segment's two knots, so that no joint overshoots a knot or turns between two (a
    shape-preserving spline: C1 where that clamps a tangent). The C2 spline through knots at
    unit spacing swings back and forth on a short step beside a long one (a large tangent at
    the end of a small step): on random tasks the open fingers swung 3 cm off the short chord
    from the grasp to the lift and into a neighbouring object; more knots per segment keep the
    ratio of steps, so they do not help, while the interval bound does."""
    y = waypoints
    low = jnp.maximum(lower, jnp.minimum(y[:-1], y[1:]))
    high = jnp.minimum(upper, jnp.maximum(y[:-1], y[1:]))
    low = jnp.where(monotone, low, jnp.broadcast_to(lower, low.shape))
    high = jnp.where(monotone, high, jnp.broadcast_to(upper, high.shape))
    return low, high


def _c2_tangents(y: Array, fixed: Array, value: Array) -> Array:
    """Knot tangents (K + 1, N) of the cubic spline through ``y`` (K + 1, N) that is C2 at every
    knot but the ``fixed`` ones, where the tangent is ``value``; natural (zero second derivative)
    at a free end. Rows: m[k-1] + 4 m[k] + m[k+1] = 3 (y[k+1] - y[k-1]) inside, 2 m[0] + m[1] =
    3 (y[1] - y[0]) and m[K-1] + 2 m[K] = 3 (y[K] - y[K-1]) at the ends, m[k] = value[k] where
    fixed. Strictly diagonally dominant, so the solve needs no pivoting."""
    num_knots = y.shape[0]
    knot = jnp.arange(num_knots)[:, None]
    inside = (knot > 0) & (knot < num_knots - 1)
    step = y[1:] - y[:-1]
    zero = jnp.zeros_like(y[:1])
    rhs = 3.0 * (jnp.concatenate([zero, step]) + jnp.concatenate([step, zero]))
    free = ~fixed
    ones = jnp.ones_like(y)
    dl = jnp.where(free & (knot > 0), ones, 0.0)
    du = jnp.where(free & (knot < num_knots - 1), ones, 0.0)
    d = jnp.where(free, jnp.where(inside, 4.0, 2.0), 1.0) * ones
    b = jnp.where(free, rhs, value)
    # one system per joint: (N, K + 1) diagonals, (N, K + 1, 1) right-hand sides
    m = jax.lax.linalg.tridiagonal_solve(dl.T, d.T, du.T, b.T[..., None])
    return m[..., 0].T


def _hermite(y: Array, m: Array) -> Array:
    """Coefficients (K, 4, N) of the piecewise cubic through knots ``y`` (K + 1, N) with
    tangents ``m`` (K + 1, N)."""
    step = y[1:] - y[:-1]
    c2 = 3.0 * step - 2.0 * m[:-1] - m[1:]
    c3 = m[:-1] + m[1:] - 2.0 * step
    return jnp.stack([y[:-1], m[:-1], c2, c3], axis=1)


def _leaves_range(coef: Array, lower: Array, upper: Array) -> Array:
    """Whether each segment (K, N) leaves [lower, upper] anywhere on r in [0, 1]: its values at
    both ends and at the roots of dq/dr (clipped into [0, 1]; every point evaluated is on the
    segment, so a root that rounding moves only moves where it looks)."""
    c0, c1, c2, c3 = coef[:, 0], coef[:, 1], coef[:, 2], coef[:, 3]
    # dq/dr = a r^2 + b r + c; the roots without cancellation: t = -(b + sign(b) sqrt(disc)) / 2
    a, b, c = 3.0 * c3, 2.0 * c2, c1
    sq = jnp.sqrt(jnp.maximum(b * b - 4.0 * a * c, 0.0))
    t = -0.5 * (b + jnp.where(b >= 0, sq, -sq))
    r1 = jnp.where(a != 0, t / jnp.where(a != 0, a, 1.0), 0.0)
    r2 = jnp.where(t != 0, c / jnp.where(t != 0, t, 1.0), 0.0)
    r = jnp.stack([jnp.zeros_like(c0), jnp.ones_like(c0), r1, r2])
    r = jnp.clip(jnp.where(jnp.isfinite(r), r, 0.0), 0.0, 1.0)
    q = c0 + r * (c1 + r * (c2 + r * c3))
    return jnp.any((q < lower) | (q > upper), axis=0)


def _bounded_spline_one(
    waypoints: Array,
    lower: Array,
    upper: Array,
    zero: Array | None = None,
    monotone: Array | bool = False,
) -> Array:
    """Coefficients (K, 4, N) of the spline through (K + 1, N) waypoints that keeps each joint
    within [lower, upper] (N,): the natural spline, with the tangents of the knots where it
    would leave the range clamped (module docstring). ``zero`` (K + 1, N): knot tangents that
    are zero from the start (``grasp_knot_tangents``). ``monotone``: every segment also keeps
    between its two knots (``segment_ranges``)."""
    y = waypoints
    lower, upper = segment_ranges(y, lower.astype(y.dtype), upper.astype(y.dtype), monotone)
    m_lo, m_hi = _tangent_bounds(y, lower, upper)
    fixed = jnp.zeros(y.shape, dtype=bool) if zero is None else zero
    value = jnp.zeros_like(y)

    def to_clamp(fixed, m):
        """Free knots whose tangent breaks its bound, next to a segment that leaves the range."""
        bad = _leaves_range(_hermite(y, m), lower, upper)
        no = jnp.zeros_like(bad[:1])
        near_bad = jnp.concatenate([bad, no]) | jnp.concatenate([no, bad])
        return ~fixed & near_bad & ((m < m_lo) | (m > m_hi))

    def clamp(state):
        fixed, value, m, new = state
        value = jnp.where(new, jnp.clip(m, m_lo, m_hi), value)
        fixed = fixed | new
        m = _c2_tangents(y, fixed, value)
        return fixed, value, m, to_clamp(fixed, m)

    # A segment whose two tangents keep their bounds stays in the range (the hull argument), so
    # each round clamps at least one more knot of every joint that still leaves the range, and a
    # joint whose knots are all clamped keeps it: at most K + 1 rounds (NaN clamps nothing). The
    # knots to clamp are computed once per round and carried: the loop's condition reads them
    # (recomputed there, a comparison on the edge of a bound could come out otherwise than in
    # the round, and a batched loop then ran forever without clamping), so every round that
    # runs fixes at least one more knot.
    m = _c2_tangents(y, fixed, value)
    state = (fixed, value, m, to_clamp(fixed, m))
    _, _, m, _ = jax.lax.while_loop(lambda st: jnp.any(st[3]), clamp, state)
    return _hermite(y, m)


def grasp_knot_tangents(waypoints: Array, grasp_index: Array) -> Array:
    """The knot tangents (K + 1, N) that ``_bounded_spline_one`` sets to zero: at the grasp
    knot, a zero tangent for every joint that turns back there (its steps into and out of
    the knot have opposite signs, or one is zero), so that it turns at the grasp waypoint, not
    beyond it. The natural spline carries such a joint on past its turning point: where the
    hand comes down to the object and lifts it away, the closing hand then ran on down and
    pressed the object into its support (varied tasks: 2-3 mm into the table, found by
    ``verify.verify_execution``). The joints that keep their direction through the grasp keep
    their natural tangents, so the hand still passes the grasp on the move. Nothing is fixed
    when ``grasp_index`` is not an inner knot."""
    y = waypoints
    num_knots = y.shape[0]
    k = jnp.clip(grasp_index, 1, num_knots - 2)
    turns = (y[k] - y[k - 1]) * (y[k + 1] - y[k]) <= 0.0
    inner = (grasp_index > 0) & (grasp_index < num_knots - 1)
    return (jnp.arange(num_knots)[:, None] == grasp_index) & inner & turns[None, :]


def _eval_segments(coef: Array, seg: Array, r: Array) -> tuple[Array, Array, Array]:
    """q, dq/ds, d2q/ds2 at local coordinates ``r`` of segments ``seg``."""
    c = coef[seg]
    c0, c1, c2, c3 = c[..., 0, :], c[..., 1, :], c[..., 2, :], c[..., 3, :]
    r = r[..., None]
    q = c0 + r * (c1 + r * (c2 + r * c3))
    dq = c1 + r * (2.0 * c2 + 3.0 * r * c3)
    ddq = 2.0 * c2 + 6.0 * r * c3
    return q, dq, ddq


def _eval_one(coef: Array, s: Array) -> tuple[Array, Array, Array]:
    seg = jnp.clip(jnp.floor(s), 0, coef.shape[0] - 1).astype(jnp.int32)
    return _eval_segments(coef, seg, s - seg)


def _over_batch(fn, *core_ndims: int):
    """Apply ``fn`` written for one candidate to every candidate of the leading batch axes of its
    first argument; argument k has ``core_ndims[k]`` trailing axes of its own and the others
    broadcast over the batch."""

    def wrapper(*args):
        first = args[0]
        batch = first.shape[: first.ndim - core_ndims[0]]
        flat = []
        for x, core in zip(args, core_ndims, strict=True):
            x = jnp.broadcast_to(x, (*batch, *x.shape[x.ndim - core :]))
            flat.append(x.reshape(-1, *x.shape[len(batch) :]))
        out = jax.vmap(fn)(*flat)
        return jax.tree_util.tree_map(lambda x: x.reshape(*batch, *x.shape[1:]), out)

    return wrapper


def _check_waypoints(waypoints, num_q: int | None) -> Array:
    waypoints = jnp.asarray(waypoints)
    if not jnp.issubdtype(waypoints.dtype, jnp.floating):
        waypoints = waypoints.astype(jnp.result_type(float))
    if waypoints.ndim < 2 or waypoints.shape[-2] < 2:
        raise ConfigurationError(
            "waypoints must have shape (*batch, K + 1, N) with at least 2 waypoints; "
            f"got shape {tuple(waypoints.shape)}"
        )
    if num_q is not None and waypoints.shape[-1] != num_q:
        raise ConfigurationError(
            f"waypoints must have {num_q} joint values in their last axis; "
            f"got shape {tuple(waypoints.shape)}"
        )
    if not isinstance(waypoints, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(waypoints))):
        raise ConfigurationError("waypoints must be finite; got NaN or inf entries")
    return waypoints


@jax.jit
def _natural_spline(waypoints: Array) -> Spline:
    return Spline(_over_batch(_spline_one, 2)(waypoints))


def natural_spline(waypoints: Float[ArrayLike, "*batch K+1 N"]) -> Spline:
    """The natural cubic spline (C2, zero second derivative at the ends) through ``waypoints``,
    with knots at ``s = 0, 1, ..., K``."""
    return _natural_spline(_check_waypoints(waypoints, None))


@jax.jit
def _bounded_spline(waypoints: Array, lower: Array, upper: Array, monotone: Array) -> Spline:
    def one(w, lo, hi, m):
        return _bounded_spline_one(w, lo, hi, None, m)

    return Spline(_over_batch(one, 2, 1, 1, 0)(waypoints, lower, upper, monotone))


def bounded_spline(
    waypoints: Float[ArrayLike, "*batch K+1 N"],
    lower: Float[ArrayLike, " N"],
    upper: Float[ArrayLike, " N"],
    monotone: bool = False,
) -> Spline:
    """The cubic spline through ``waypoints`` (knots at ``s = 0, 1, ..., K``) that keeps every
    joint within [``lower``, ``upper``] at every ``s`` (``-inf``/``inf`` for an unbounded joint):
    the natural spline if that keeps the range; else the tangents beside the segments that would
    leave it are clamped (C1 there) and the others solved again for C2 (module docstring).
    Waypoints outside the range are passed through with a zero tangent. ``monotone``: every
    segment also keeps between its two knots, joint by joint (``segment_ranges``)."""
    waypoints = _check_waypoints(waypoints, None)
    lower, upper = _check_range(lower, upper, waypoints.shape[-1])
    return _bounded_spline(waypoints, lower, upper, jnp.asarray(bool(monotone)))


def path_knots(
    waypoints: Float[ArrayLike, "*batch K+1 N"], knots_per_segment: int = PATH_KNOTS_PER_SEGMENT
) -> Float[Array, "*batch K*k+1 N"]:
    """The waypoints with ``knots_per_segment - 1`` evenly spaced points of the straight line
    between consecutive waypoints inserted: waypoint ``i`` becomes knot ``i * knots_per_segment``.
    A spline through them follows the planned (checked) straight segments more closely."""
    count = knots_per_segment
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ConfigurationError(f"knots_per_segment must be an integer >= 1; got {count!r}")
    w = _check_waypoints(waypoints, None)
    if knots_per_segment == 1:
        return w
    frac = jnp.arange(knots_per_segment, dtype=w.dtype) / knots_per_segment
    start, step = w[..., :-1, None, :], (w[..., 1:, :] - w[..., :-1, :])[..., None, :]
    inner = start + frac[:, None] * step  # (..., K, k, N)
    inner = inner.reshape(*w.shape[:-2], -1, w.shape[-1])
    return jnp.concatenate([inner, w[..., -1:, :]], axis=-2)


@jax.jit
def evaluate_spline(
    spline: Spline, s: Float[ArrayLike, "*batch P"]
) -> tuple[Float[Array, "*batch P N"], Float[Array, "*batch P N"], Float[Array, "*batch P N"]]:
    """Path position, first and second derivative with respect to ``s`` at path parameters ``s``
    (clamped segment choice: ``s`` outside [0, K] extrapolates the end segments)."""
    s = jnp.asarray(s, dtype=spline.coefficients.dtype)
    return _over_batch(_eval_one, 3, 1)(spline.coefficients, s)


# --- time-optimal parameterisation ----------------------------------------------------------


def _grid(coef: Array, n: int) -> tuple[Array, Array, Array, Array, Array]:
    """dq/ds and d2q/ds2 at the start and at the end of each of the M - 1 = K n grid intervals,
    both from the interval's own segment (one-sided at the knots, where a clamped tangent makes
    d2q/ds2 jump), and |d3q/ds3| on each interval."""
    num_segments = coef.shape[0]
    i = np.arange(num_segments * n)
    seg = jnp.asarray(i // n)
    r0 = jnp.asarray((i % n) / n, dtype=coef.dtype)
    r1 = jnp.asarray((i % n + 1) / n, dtype=coef.dtype)
    _, dq0, ddq0 = _eval_segments(coef, seg, r0)
    _, dq1, ddq1 = _eval_segments(coef, seg, r1)
    jerk = jnp.abs(6.0 * coef[:, 3])[seg]
    return dq0, ddq0, dq1, ddq1, jerk


def _palm_speed_cap(
    robot: Robot, coef: Array, grasp_index: Array, grasp_speed: Array, palm_frame: str
) -> Array:
    """Largest squared path speed at each knot (K + 1,) that keeps the palm within
    ``grasp_speed`` at knot ``grasp_index``; inf at the other knots."""
    q_knots = jnp.concatenate([coef[:, 0], jnp.sum(coef[-1:], axis=1)])
    dq_knots = jnp.concatenate(
        [coef[:, 1], (coef[-1, 1] + 2.0 * coef[-1, 2] + 3.0 * coef[-1, 3])[None]]
    )
    jac = frame_jacobian(robot, q_knots, palm_frame)[:, :3, :]
    palm_per_sdot_sq = jnp.sum(jnp.einsum("kij,kj->ki", jac, dq_knots) ** 2, axis=-1)
    tiny = jnp.finfo(coef.dtype).tiny
    cap = jnp.where(
        grasp_speed > 0, grasp_speed**2 / jnp.maximum(palm_per_sdot_sq, tiny), 0.0
    ).astype(coef.dtype)
    knots = jnp.arange(q_knots.shape[0])
    return jnp.where(knots == grasp_index, cap, jnp.inf)


def _time_one(
    robot: Robot,
    waypoints: Array,
    limits: TimingLimits,
    grasp_index: Array,
    grasp_speed: Array,
    monotone: Array,
    n: int,
    palm_frame: str,
):
    """Time-optimal rest-to-rest scaling of the spline through one candidate's waypoints."""
    dtype = waypoints.dtype
    zero = grasp_knot_tangents(waypoints, grasp_index)
    coef = _bounded_spline_one(waypoints, limits.lower, limits.upper, zero, monotone)
    dq0, ddq0, dq1, ddq1, jerk = _grid(coef, n)
    delta = 1.0 / n
    two_delta = 2.0 * delta
    vlim = limits.velocity.astype(dtype)
    alim = limits.acceleration.astype(dtype)

    # Velocity: on interval i, |dq_j(s)| <= max of its ends + |d3q_j| delta^2 / 8 (dq_j is
    # quadratic) and sdot^2 is linear, so bounding sdot^2 at both ends bounds the interval.
    dq_bound = jnp.maximum(jnp.abs(dq0), jnp.abs(dq1)) + jerk * (delta**2 / 8.0)
    x_interval = jnp.min(
        jnp.where(dq_bound > 0, vlim**2 / jnp.where(dq_bound > 0, dq_bound, 1.0) ** 2, jnp.inf),
        axis=-1,
    )
    inf = jnp.full((1,), jnp.inf, dtype)
    x_bound = jnp.minimum(jnp.concatenate([x_interval, inf]), jnp.concatenate([inf, x_interval]))
    cap = (
        jnp.full(x_bound.shape, jnp.inf, dtype)
        .at[::n]
        .set(_palm_speed_cap(robot, coef, grasp_index, grasp_speed, palm_frame))
    )
    x_bound = jnp.minimum(jnp.minimum(x_bound, cap), _X_MAX).at[-1].set(0.0)

    # Acceleration on interval i (x = sdot^2 at its start, u = sddot on it): the joint
    # acceleration g(s) = dq(s) u + ddq(s) x(s) is quadratic in s with g'' = 5 u d3q, so
    # |g| <= a on the interval if |g| + gamma |u| <= a at both ends, gamma = 5/8 delta^2 |d3q|.
    # Each end e gives |(alpha_e +- gamma) u + beta_e x| <= a: rows |P u + Q x| <= a.
    gamma = (5.0 / 8.0) * delta**2 * jerk
    alpha = jnp.concatenate([dq0, dq1 + two_delta * ddq1], axis=-1)
    beta = jnp.concatenate([ddq0, ddq1], axis=-1)
    gamma = jnp.concatenate([gamma, gamma], axis=-1)
    p = jnp.concatenate([alpha + gamma, alpha - gamma], axis=-1)
    q = jnp.concatenate([beta, beta], axis=-1)
    a = jnp.tile(alim, 4)
    # Normalised: upper bound |P| u + Qn x <= a, lower bound -|P| u - Qn x <= a.
    qn = jnp.where(p >= 0, q, -q)
    pa = jnp.abs(p)

    def backward(hi_next, row):
        """Largest controllable sdot^2 at point i (Fourier-Motzkin on the (x, u) polygon)."""
        pa_i, qn_i, bound_i = row
        # lower row m against upper row n: x (Qn_n |P_m| - Qn_m |P_n|) <= a_n |P_m| + a_m |P_n|
        c_pair = qn_i[None, :] * pa_i[:, None] - qn_i[:, None] * pa_i[None, :]
        d_pair = a[None, :] * pa_i[:, None] + a[:, None] * pa_i[None, :]
        # lower row m against x + 2 delta u <= hi_next; u >= -x / (2 delta) against upper row n
        c_reach = jnp.concatenate([pa_i - two_delta * qn_i, two_delta * qn_i - pa_i])
        d_reach = jnp.concatenate([two_delta * a + hi_next * pa_i, two_delta * a])
        c = jnp.concatenate([c_pair.ravel(), c_reach])
        d = jnp.concatenate([d_pair.ravel(), d_reach])
        hi = jnp.minimum(bound_i, jnp.min(jnp.where(c > 0, d / jnp.where(c > 0, c, 1.0), jnp.inf)))
        return hi, hi

    _, hi = jax.lax.scan(backward, x_bound[-1], (pa, qn, x_bound[:-1]), reverse=True)
    hi = jnp.concatenate([hi, x_bound[-1:]])

    def forward(x, row):
        """Largest admissible path acceleration from sdot^2 = x (greedy, as TOPP-RA)."""
        pa_i, qn_i, hi_next = row
        safe = jnp.where(pa_i > 0, pa_i, 1.0)
        u_upper = jnp.where(pa_i > 0, (a - qn_i * x) / safe, jnp.inf)
        u_lower = jnp.where(pa_i > 0, -(a + qn_i * x) / safe, -jnp.inf)
        u = jnp.minimum(jnp.min(u_upper), (hi_next - x) / two_delta)
        # x is controllable, so u >= every lower bound up to rounding; keep it so
        u = jnp.maximum(u, jnp.maximum(jnp.max(u_lower), -x / two_delta))
        x_next = jnp.clip(x + two_delta * u, 0.0, hi_next)
        return x_next, x_next

    _, x_rest = jax.lax.scan(forward, jnp.zeros((), dtype), (pa, qn, hi[1:]))
    x = jnp.concatenate([jnp.zeros((1,), dtype), x_rest])
    sdot = jnp.sqrt(x)
    sddot = (x[1:] - x[:-1]) / two_delta
    dt = two_delta / (sdot[:-1] + sdot[1:])
    t = jnp.concatenate([jnp.zeros((1,), dtype), jnp.cumsum(dt)])
    duration = t[-1]
    ok = jnp.isfinite(duration) & jnp.all(jnp.isfinite(coef))
    return coef, sdot, sddot, t, duration, ok


@functools.partial(jax.jit, static_argnames=("points_per_segment", "palm_frame"))
def time_parameterize_flat(
    robot: Robot,
    waypoints: Array,
    limits: TimingLimits,
    grasp_index: Array,
    grasp_speed: Array,
    monotone: Array,
    points_per_segment: int,
    palm_frame: str,
) -> TimedPath:
    """One compiled call for a flat batch (B, K + 1, N) of candidates, with a grasp index, a
    grasp speed and a spline choice each, the arguments already checked:
    ``time_parameterize`` checks, broadcasts and flattens them, then calls this (one compiled
    program per shape, not per number)."""

    def one(w, i, v, m):
        return _time_one(robot, w, limits, i, v, m, points_per_segment, palm_frame)

    coef, sdot, sddot, t, duration, ok = jax.vmap(one)(
        waypoints, grasp_index, grasp_speed, monotone
    )
    return TimedPath(points_per_segment, Spline(coef), sdot, sddot, t, duration, ok)


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check_range(lower, upper, num_q: int) -> tuple[Array, Array]:
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    for name, value in (("lower", lower), ("upper", upper)):
        if value.shape != (num_q,):
            raise ConfigurationError(
                f"{name} joint limits must have shape ({num_q},); got {tuple(value.shape)}"
            )
    if _concrete(lower) and _concrete(upper):
        lo, hi = np.asarray(lower), np.asarray(upper)
        bad = np.flatnonzero(~(lo <= hi) | (lo == np.inf) | (hi == -np.inf))
        if bad.size:
            raise ConfigurationError(
                "joint limits must be numbers (or -inf/inf) with lower <= upper; got lower "
                f"{lo[bad]}, upper {hi[bad]} at joint indices {bad.tolist()}"
            )
    return lower, upper


def _resolve_limits(limits: TimingLimits | None, robot: Robot) -> TimingLimits:
    """``limits`` (default the robot's) with the robot's joint range where it has none, checked."""
    limits = TimingLimits.from_robot(robot) if limits is None else limits
    lower = robot.q_lower if limits.lower is None else limits.lower
    upper = robot.q_upper if limits.upper is None else limits.upper
    lower, upper = _check_range(lower, upper, robot.num_q)
    limits = dataclasses.replace(limits, lower=lower, upper=upper)
    _check_limits(limits, robot.num_q)
    return limits


def _check_limits(limits: TimingLimits, num_q: int) -> None:
    for name in ("velocity", "acceleration"):
        value = getattr(limits, name)
        if jnp.shape(value) != (num_q,):
            raise ConfigurationError(
                f"{name} limits must have shape ({num_q},); got {tuple(jnp.shape(value))}"
            )
        if _concrete(value):
            bad = np.flatnonzero(~(np.isfinite(value) & (np.asarray(value) > 0)))
            if bad.size:
                raise ConfigurationError(
                    f"{name} limits must be positive and finite; got {np.asarray(value)[bad]} "
                    f"at joint indices {bad.tolist()}"
                )


def _check_grasp(grasp_index, grasp_speed, num_knots: int) -> None:
    index, speed = jnp.asarray(grasp_index), jnp.asarray(grasp_speed)
    if not jnp.issubdtype(index.dtype, jnp.integer):
        raise ConfigurationError(f"grasp_index must be an integer; got dtype {index.dtype}")
    if _concrete(index) and np.any((np.asarray(index) < 0) | (np.asarray(index) >= num_knots)):
        raise ConfigurationError(
            f"grasp_index must be in [0, {num_knots - 1}] (one of the {num_knots} waypoints); "
            f"got {np.asarray(index).tolist()}"
        )
    if _concrete(speed) and np.any(~(np.asarray(speed) >= 0)):
        raise ConfigurationError(
            "grasp_speed must be >= 0 m/s (0 stops at the waypoint, inf is no bound); "
            f"got {np.asarray(speed).tolist()}"
        )


def _broadcast_batch(name: str, value: Array, batch: tuple[int, ...]) -> Array:
    try:
        return jnp.broadcast_to(value, batch)
    except ValueError:
        raise ConfigurationError(
            f"{name} must be a scalar or have the batch shape {batch}; "
            f"got shape {tuple(value.shape)}"
        ) from None


def time_parameterize(
    robot: Robot,
    waypoints: Float[ArrayLike, "*batch K+1 N"],
    *,
    limits: TimingLimits | None = None,
    grasp_index: int | Int[ArrayLike, " *batch"] | None = None,
    grasp_speed: float | Float[ArrayLike, " *batch"] | None = None,
    monotone: bool | Bool[ArrayLike, " *batch"] = False,
    points_per_segment: int = 100,
    palm_frame: str = PALM_FRAME,
) -> TimedPath:
    """Shortest rest-to-rest timing of the cubic spline through ``waypoints`` that keeps every
    joint within ``limits`` at all times: within its position range (the path is
    ``bounded_spline``, the natural spline unless that leaves the range, or with ``monotone``
    the shape-preserving one) and within its velocity and acceleration bounds.

    Args:
        robot: the robot (its planner limits are the default ``limits``; its kinematics give the
            palm speed for the grasp bound).
        waypoints: joint configurations to pass through, in ``robot.planning_joint_names`` order,
            with any leading batch shape (one candidate per batch entry).
        limits: joint velocity and acceleration limits and position range (default
            ``TimingLimits.from_robot``; a range left ``None`` is the robot's ``q_lower`` and
            ``q_upper``).
        grasp_index: waypoint (knot) at which the palm speed is bounded, per candidate or shared;
            ``None`` for no bound.
        grasp_speed: the bound on the linear speed of ``palm_frame`` at ``grasp_index`` [m/s];
            0 stops the robot there; ``inf`` is no bound.
        points_per_segment: grid intervals per spline segment (static; finer is closer to the
            time-optimal duration and slower to compute).
        monotone: per candidate or shared: every joint keeps between its values at the two
            knots of each segment (``segment_ranges``: no overshoot, C1 where that clamps)
            instead of the C2 spline.
        palm_frame: the body or site whose speed ``grasp_speed`` bounds.
    """
    waypoints = _check_waypoints(waypoints, robot.num_q)
    num_knots = waypoints.shape[-2]
    batch = waypoints.shape[:-2]
    limits = _resolve_limits(limits, robot)
    if not isinstance(points_per_segment, int | np.integer) or points_per_segment < 2:
        raise ConfigurationError(
            f"points_per_segment must be an integer >= 2; got {points_per_segment!r}"
        )
    frame_index(robot, palm_frame)
    if grasp_index is None:
        if grasp_speed is not None:
            raise ConfigurationError("grasp_speed needs grasp_index (the waypoint it applies to)")
        grasp_index, grasp_speed = -1, jnp.inf
    elif grasp_speed is None:
        raise ConfigurationError(
            "grasp_index needs grasp_speed: the palm speed bound there [m/s] (0 stops there)"
        )
    else:
        _check_grasp(grasp_index, grasp_speed, num_knots)
    grasp_index = _broadcast_batch("grasp_index", jnp.asarray(grasp_index), batch)
    grasp_speed = _broadcast_batch(
        "grasp_speed", jnp.asarray(grasp_speed, dtype=waypoints.dtype), batch
    )
    if jnp.asarray(monotone).dtype != jnp.bool_:
        raise ConfigurationError(f"monotone must be True or False; got {monotone!r}")
    monotone = _broadcast_batch("monotone", jnp.asarray(monotone), batch)
    flat = waypoints.reshape(-1, num_knots, robot.num_q)
    size = flat.shape[0]
    out = time_parameterize_flat(
        robot,
        flat,
        limits,
        grasp_index.reshape(size).astype(jnp.int32),
        grasp_speed.reshape(size),
        monotone.reshape(size),
        points_per_segment,
        palm_frame,
    )
    return jax.tree_util.tree_map(lambda x: x.reshape(*batch, *x.shape[1:]), out)


# --- evaluation and sampling ----------------------------------------------------------------


def _evaluate_one(coef, sdot, sddot, t_grid, duration, t, n: int):
    num_intervals = sddot.shape[0]
    i = jnp.clip(jnp.searchsorted(t_grid, t, side="right") - 1, 0, num_intervals - 1)
    tau = jnp.clip(t - t_grid[i], 0.0, t_grid[i + 1] - t_grid[i])
    u = sddot[i]
    sd = jnp.maximum(sdot[i] + u * tau, 0.0)
    # on the interval's own segment, so that the end of an interval at a knot (where d2q/ds2
    # may jump) is evaluated on the side that the interval's constraints bounded
    seg = i // n
    r_start = (i - seg * n).astype(coef.dtype) / n
    r = jnp.clip(r_start + 0.5 * (sdot[i] + sd) * tau, r_start, r_start + 1.0 / n)
    q, dq, ddq = _eval_segments(coef, seg, r)
    moving = (t <= duration)[..., None]
    qd = jnp.where(moving, dq * sd[..., None], 0.0)
    qdd = jnp.where(moving, dq * u[..., None] + ddq * (sd**2)[..., None], 0.0)
    return q, qd, qdd


@jax.jit
def evaluate_trajectory(
    timed: TimedPath, t: Float[ArrayLike, "*batch P"]
) -> tuple[Float[Array, "*batch P N"], Float[Array, "*batch P N"], Float[Array, "*batch P N"]]:
    """Joint positions, velocities and accelerations at times ``t`` [s] (exact, not
    interpolated). Before 0 and after the end the robot is at rest at the first or last
    waypoint; the acceleration is one-sided where it jumps (at grid points)."""
    coef = timed.spline.coefficients
    t = jnp.asarray(t, dtype=coef.dtype)
    n = timed.points_per_segment

    def one(c, sd, sdd, tg, dur, tt):
        return _evaluate_one(c, sd, sdd, tg, dur, tt, n)

    return _over_batch(one, 3, 1, 1, 1, 0, 1)(
        coef, timed.sdot, timed.sddot, timed.t, timed.duration, t
    )


@functools.partial(jax.jit, static_argnames="num_samples")
def _sample(timed: TimedPath, rate: Array, num_samples: int) -> Samples:
    t = jnp.arange(num_samples, dtype=rate.dtype) / rate
    t = jnp.broadcast_to(t, (*timed.duration.shape, num_samples))
    q, qd, qdd = evaluate_trajectory(timed, t)
    count = jnp.minimum(jnp.ceil(timed.duration * rate).astype(jnp.int32) + 1, num_samples)
    return Samples(t, q, qd, qdd, count)


def sample_trajectory(
    timed: TimedPath, rate: float = CONTROL_RATE_HZ, num_samples: int | None = None
) -> Samples:
    """Sample a timed path at ``rate`` [Hz] (default the controller's 100 Hz): t, q, qd, qdd.

    ``num_samples`` (static) fixes the sample axis; by default it is the longest candidate's
    count rounded up to a multiple of 128 (so that similar durations share one compiled shape).
    """
    if not (isinstance(rate, int | float | np.floating) and math.isfinite(rate) and rate > 0):
        raise ConfigurationError(f"sample rate must be a positive number of Hz; got {rate!r}")
    durations = np.asarray(timed.duration)
    if not np.all(np.isfinite(durations)):
        raise ConfigurationError("cannot sample a trajectory whose duration is not finite")
    needed = int(np.ceil(durations.max(initial=0.0) * rate)) + 1
    if num_samples is None:
        num_samples = -(-needed // _SAMPLE_BLOCK) * _SAMPLE_BLOCK
    elif num_samples < needed:
        raise ConfigurationError(
            f"num_samples={num_samples} is too few: the longest trajectory "
            f"({durations.max():.3f} s at {rate:g} Hz) needs {needed}"
        )
    dtype = timed.spline.coefficients.dtype
    return _sample(timed, jnp.asarray(rate, dtype=dtype), int(num_samples))
