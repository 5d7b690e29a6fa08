"""Which contacts a pick-and-place intends: one rule for problem building, verification and
simulation.

A trajectory has waypoints ``0 .. T``; the pick pose is at waypoint ``p`` and the place pose at
``T`` (a two-step pick plan alone has no place). Every checked point lies on a *segment*
``(a, b)`` of the waypoint path (``b = a + 1``) or is a waypoint ``t`` itself (written
``(t, t)``). On each of them ``ContactRules.at`` says which contacts of the pick object are
intended:

- **carrying**: the object is in the hand on segments that start at or after the pick
  (``a >= p``) and at waypoints after it (``t > p``);
- **hand with object**: on the final approach (the segment into the pick and the pick waypoint)
  and while carrying; the hand is ``ContactRules.hand_links`` (wrist, palm, fingers: the links
  around a held object, ``models/hsr/spheres.json``'s ``hand_links``);
- **object resting**: before it is carried the object stands where it is (its contacts with the
  scene are not the robot's doing);
- **pick support**: on the first carried segment (lifting it off);
- **place support**: on the last segment and at the place waypoint (setting it down).

Every other contact of a robot link or of the pick object is disallowed. The simulation applies
the same rule in time (``jaxplan.execution``: the pick support until the reference reaches the
waypoint after the pick, the place support from the waypoint before the place on).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import SceneError


@dataclasses.dataclass(frozen=True)
class Allowed:
    """The pick object's intended contacts at one checked point."""

    carrying: bool
    """The object is in the hand."""
    hand_object: bool
    """The hand may touch the object (final approach, carrying)."""
    object_rests: bool
    """The object may touch the scene where it stands (not yet carried)."""
    pick_support: bool
    """The carried object may touch its pick support (lift-off)."""
    place_support: bool
    """The carried object may touch its place support (set-down)."""


@dataclasses.dataclass(frozen=True)
class ContactRules:
    """The names a task's contact rule needs (resolved on the host, see ``jaxplan.task``)."""

    pick_object: str
    """The body to pick (a free body)."""
    pick_support: str
    """Geom (obstacle) the object stands on before the pick."""
    place_support: str
    """Geom (obstacle) it is set down on."""
    hand_links: tuple[str, ...]
    """Robot links that may touch the object (the hand around it)."""

    def at(self, a: int, b: int, pick_waypoint: int | None, place_waypoint: int | None) -> Allowed:
        """The intended contacts on segment ``(a, b)`` or at waypoint ``(t, t)``
        (``allowed_at``)."""
        return allowed_at(a, b, pick_waypoint, place_waypoint)


def allowed_at(a: int, b: int, pick_waypoint: int | None, place_waypoint: int | None) -> Allowed:
    """The intended contacts on segment ``(a, b)`` (``b = a + 1``) or at waypoint ``(t, t)``.

    ``pick_waypoint``: where the object is grasped (0: the path starts with it in the hand, as a
    two-step place plan does; None: nothing is picked on this path); ``place_waypoint``: where
    it is set down (None: nothing is placed, as in a two-step pick plan)."""
    p = pick_waypoint
    carrying = p is not None and (a > p or (a == p and b > a))
    return Allowed(
        carrying=carrying,
        hand_object=carrying or (p is not None and b == p),
        object_rests=not carrying,
        pick_support=carrying and a == p,
        place_support=carrying and place_waypoint is not None and b == place_waypoint,
    )


def support_below(obstacles, point: np.ndarray, exclude_body: str) -> str:
    """The obstacle directly below a point that the point rests on (within -1 cm .. +2 cm of its
    top face): the surface an object stands on. The one support finder of the planner, the
    verifier and the simulation (they take the supports of the task's ``ContactRules``)."""
    best, best_gap = None, np.inf
    # the obstacles' arrays on the host once (indexing a JAX array is a dispatch each time)
    centers, rots, halves, radii, planes, active = (np.asarray(x) for x in (
        obstacles.center, obstacles.rot, obstacles.half, obstacles.radius, obstacles.is_plane,
        obstacles.active))  # fmt: skip
    for i, name in enumerate(obstacles.names):
        if obstacles.body_names[i] == exclude_body or bool(planes[i]):
            continue
        if not bool(active[i]):
            continue
        center, rot, half = centers[i], rots[i], halves[i]
        local = rot.T @ (np.asarray(point) - center)
        if np.all(np.abs(local[:2]) <= half[:2]):
            gap = local[2] - half[2] - float(radii[i])
            if -0.01 <= gap <= 0.02 and gap < best_gap:  # it rests there
                best, best_gap = name, gap
    if best is None:
        raise SceneError(f"nothing supports the point {np.round(point, 3).tolist()}")
    return best
