"""The task a scene asks for, resolved on the host: the pick box, the place pose, the obstacles,
the grasps, the carried object's spheres and the contact rule.

``resolve_task(scene)`` reads it from the scene model (the truth); ``jaxplan.perception``'s
``perceived_task`` builds the same ``Task`` from what the head camera sees, with the true task
attached for verification.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np

from .collision import Obstacles, SphereSet, point_obstacle_distance
from .contacts import ContactRules, support_below
from .errors import SceneError
from .grasps import Grasp, grasp_candidates
from .scene import Scene


@dataclasses.dataclass(frozen=True)
class Task:
    """What is planned: where the object is, where it goes, what is in the way, how to hold it."""

    scene: Scene
    obstacles: Obstacles
    """The scene's obstacles as the planner models them."""
    grasps: tuple[Grasp, ...]
    """Every admissible grasp, best first (``jaxplan.grasps``)."""
    object_spheres: SphereSet
    """Spheres covering the pick object, in its own frame (carried with it)."""
    contacts: ContactRules
    """Which contacts are intended (pick object, its supports, the hand)."""
    object_pos: np.ndarray
    """(3,) centre of the pick object's box, world frame [m]."""
    object_rot: np.ndarray
    """(3, 3) its principal axes (columns)."""
    object_half: np.ndarray
    """(3,) its half extents along them [m]."""
    place_pos: np.ndarray
    """(3,) where the object's centre goes, world frame [m]."""
    place_rot: np.ndarray
    """(3, 3) the place frame (+x into the rack, +z up)."""
    truth: Task | None = None
    """The scene's true task when this one was perceived: verification and simulation run on
    the real geometry and names of ``truth`` (the poses aimed at stay the perceived ones)."""

    @property
    def pick_object(self) -> str:
        return self.contacts.pick_object

    @property
    def pick_support(self) -> str:
        return self.contacts.pick_support

    @property
    def place_support(self) -> str:
        return self.contacts.place_support

    @property
    def real(self) -> Task:
        """The task on the real geometry (``truth`` when perceived, else this one)."""
        return self.truth or self


def pick_box(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, rotation and half extents of the pick object's box at the start state."""
    model = scene.model
    body = model.body(scene.pick_object).id
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
    if len(geoms) != 1 or model.geom_type[geoms[0]] != mujoco.mjtGeom.mjGEOM_BOX:
        raise SceneError(
            f"pick object {scene.pick_object!r} must be one box geom (its principal axes)"
        )
    data = scene.start_data()
    g = geoms[0]
    return (
        data.geom_xpos[g].copy(),
        data.geom_xmat[g].reshape(3, 3).copy(),
        np.array(model.geom_size[g]),
    )


def rules_for(obstacles: Obstacles, pick_object: str, hand_links, object_pos, object_half,
              place_pos) -> ContactRules:  # fmt: skip
    """The contact rule of a pick-and-place: the supports below the object and below the place
    target (one support finder, ``contacts.support_below``)."""
    drop = np.array([0.0, 0.0, float(object_half[2]) + 0.001])
    return ContactRules(
        pick_object=pick_object,
        pick_support=support_below(obstacles, np.asarray(object_pos) - drop, pick_object),
        place_support=support_below(obstacles, np.asarray(place_pos) - drop, pick_object),
        hand_links=tuple(hand_links),
    )


def resolve_task(scene: Scene) -> Task:
    """The task of a scene from its model: the pick box, the place site, obstacles, grasps,
    supports."""
    obstacles = scene.obstacles()
    obj_pos, obj_rot, half = pick_box(scene)
    place_pos, place_rot = scene.site_pose(scene.place_target)
    inside = np.asarray(point_obstacle_distance(jnp.asarray(place_pos), obstacles)) < 0
    for i in np.flatnonzero(inside):  # the place target must be free space
        if obstacles.body_names[i] != scene.pick_object and not bool(obstacles.is_plane[i]):
            raise SceneError(
                f"place target {scene.place_target!r} lies inside obstacle {obstacles.names[i]!r}"
            )
    grasps = grasp_candidates(obj_pos, obj_rot, half, scene.q_start[:2], place_pos, place_rot)
    return Task(
        scene=scene,
        obstacles=obstacles,
        grasps=tuple(grasps),
        object_spheres=scene.object_spheres(scene.pick_object),
        contacts=rules_for(
            obstacles, scene.pick_object, scene.spheres.hand_links, obj_pos, half, place_pos
        ),
        object_pos=obj_pos,
        object_rot=obj_rot,
        object_half=half,
        place_pos=place_pos,
        place_rot=place_rot,
    )
