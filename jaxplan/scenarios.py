"""Randomised pick-and-place tasks: the built-in scene with its objects and shelf moved.

``random_scene(seed)`` draws a task the way the benchmarks and experiments need many of them: the
pick object at a random position and yaw on the reachable front half of the table, the other
groceries scattered on the table without overlapping (and never between the robot and the pick
object's front face), and the shelf shifted along the wall. The same seed always gives the same
scene. The randomised scene shares the base scene's robot and file; only the compiled model's
body positions and the start ``qpos`` of the free objects differ.
"""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np

from .errors import ConfigurationError
from .scene import Scene, default_scene


@dataclasses.dataclass(frozen=True)
class ScenarioRanges:
    """Ranges of the randomisation (world frame of the built-in scene, metres and radians)."""

    pick_x: tuple[float, float] = (0.72, 0.84)
    """Pick object centre x (the table top spans 0.65-1.05; the robot stands at x = 0)."""
    pick_y: tuple[float, float] = (-0.25, 0.25)
    pick_yaw: tuple[float, float] = (-0.6, 0.6)
    """Pick object yaw about the vertical [rad] (0: its narrow side faces the robot)."""
    object_x: tuple[float, float] = (0.72, 1.0)
    object_y: tuple[float, float] = (-0.5, 0.5)
    shelf_dx: tuple[float, float] = (-0.15, 0.15)
    """Shift of the shelf along the wall [m]."""
    shelf_dy: tuple[float, float] = (-0.05, 0.10)
    """Shift of the shelf away from / towards the robot [m]."""
    gap: float = 0.04
    """Smallest gap between two objects' bounding circles [m]."""


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _footprint_radius(model: mujoco.MjModel, body: int) -> float:
    """Radius of the smallest vertical cylinder about the body origin that holds its geoms."""
    radius = 0.0
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == body:
            size = model.geom_size[g]
            radius = max(
                radius, float(np.hypot(size[0], size[1])) + float(np.hypot(*model.geom_pos[g][:2]))
            )
    return radius


def random_scene(
    seed: int, base: Scene | None = None, ranges: ScenarioRanges | None = None
) -> Scene:
    """A randomised copy of ``base`` (default: the built-in scene), reproducible from ``seed``.

    Objects keep their height (they stand on the table as in the base scene); only x, y and yaw
    change. Raises ConfigurationError if the objects cannot be placed without overlap."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigurationError(f"seed must be a non-negative integer; got {seed!r}")
    base = base or default_scene()
    ranges = ranges or ScenarioRanges()
    rng = np.random.default_rng(int(seed))
    model = copy.deepcopy(base.model)
    qpos = base.qpos_start.copy()

    shelf = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "shelf")
    if shelf >= 0:
        model.body_pos[shelf, 0] += rng.uniform(*ranges.shelf_dx)
        model.body_pos[shelf, 1] += rng.uniform(*ranges.shelf_dy)

    placed: list[tuple[np.ndarray, float]] = []
    names = [base.pick_object] + [n for n in base.object_names() if n != base.pick_object]
    for name in names:
        body = model.body(name).id
        adr = model.jnt_qposadr[model.body_jntadr[body]]
        radius = _footprint_radius(model, body)
        for _ in range(1000):
            if name == base.pick_object:
                xy = np.array([rng.uniform(*ranges.pick_x), rng.uniform(*ranges.pick_y)])
                yaw = rng.uniform(*ranges.pick_yaw)
            else:
                xy = np.array([rng.uniform(*ranges.object_x), rng.uniform(*ranges.object_y)])
                yaw = rng.uniform(-np.pi, np.pi)
                pick_xy, pick_r = placed[0]
                # keep the corridor in front of the pick object free (the hand comes from -x)
                if xy[0] < pick_xy[0] and abs(xy[1] - pick_xy[1]) < radius + pick_r + ranges.gap:
                    continue
            if all(np.linalg.norm(xy - p) >= radius + r + ranges.gap for p, r in placed):
                break
        else:
            raise ConfigurationError(f"could not place {name!r} without overlap (seed {seed})")
        placed.append((xy, radius))
        qpos[adr : adr + 2] = xy
        qpos[adr + 3 : adr + 7] = _yaw_quat(yaw)
    return dataclasses.replace(base, model=model, qpos_start=qpos)


def random_scenes(count: int, first_seed: int = 0, base: Scene | None = None) -> list[Scene]:
    """``count`` randomised scenes with seeds ``first_seed, first_seed + 1, ...``."""
    if not isinstance(count, int | np.integer) or count < 1:
        raise ConfigurationError(f"count must be a positive integer; got {count!r}")
    base = base or default_scene()
    return [random_scene(first_seed + i, base) for i in range(count)]
