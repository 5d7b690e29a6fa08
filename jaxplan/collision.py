"""Sphere-approximated collision model: obstacles, exact signed distances, clearances, penalties.

Every obstacle is a *rounded box* (a box of half extents ``half`` grown by ``radius``) or a
plane. A rounded box is exactly a box (radius 0), a capsule (half extents (0, 0, L/2)) or a sphere
(half extents 0), so one vectorised signed-distance function serves them all, and the distance of a
sphere of radius r centred at c is ``sd(c) - r`` (exact for convex shapes, penetration included).
MuJoCo cylinders become their bounding box, ellipsoids their bounding box, meshes the oriented
bounding box of their convex hull: conservative, never smaller than the real geometry.

The robot carries its spheres (``Robot.sphere_*``, fitted by ``scripts/make_spheres.py``);
``robot_spheres`` places them in the world. An object held in the hand is a ``SphereSet`` in the
palm frame (``attach_object``).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ._pytree import static_field as _static
from .errors import FrameNotFoundError
from .kinematics import Robot, _batched, _fk_one

_GEOM = mujoco.mjtGeom


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Obstacles:
    """Scene obstacles as rounded boxes and planes, in the world frame."""

    names: tuple[str, ...] = _static()
    """Name of each obstacle (the MuJoCo geom's name)."""
    body_names: tuple[str, ...] = _static()
    """Name of the body each obstacle belongs to (objects are bodies with a free joint)."""
    center: Float[Array, "O 3"]
    """Centre of the box (a point on the plane for planes) [m]."""
    rot: Float[Array, "O 3 3"]
    """Orientation; for planes the third column is the normal."""
    half: Float[Array, "O 3"]
    """Half extents of the inner box [m]."""
    radius: Float[Array, " O"]
    """Rounding radius [m] (0 for boxes; the radius for spheres and capsules)."""
    is_plane: Bool[Array, " O"]
    """True for half-spaces (MuJoCo planes)."""
    active: Bool[Array, " O"]
    """False for obstacles that are ignored (e.g. the object being carried)."""

    def __len__(self) -> int:
        return len(self.names)

    def without(self, *body_or_geom: str) -> Obstacles:
        """The same obstacles with those of the named bodies or geoms switched off (same shapes,
        so jitted code does not recompile)."""
        known = set(self.names) | set(self.body_names)
        for name in body_or_geom:
            if name not in known:
                raise FrameNotFoundError("obstacle", name, sorted(known))
        off = np.array(
            [
                n in body_or_geom or b in body_or_geom
                for n, b in zip(self.names, self.body_names, strict=True)
            ]
        )
        return dataclasses.replace(self, active=jnp.logical_and(self.active, ~off))

    def index(self, name: str) -> int:
        """Index of an obstacle by geom name."""
        if name not in self.names:
            raise FrameNotFoundError("obstacle", name, self.names)
        return self.names.index(name)

    def concatenate(self, other: Obstacles) -> Obstacles:
        """These obstacles followed by ``other`` (e.g. objects added to a scene)."""
        return Obstacles(
            names=self.names + other.names,
            body_names=self.body_names + other.body_names,
            **{
                f.name: jnp.concatenate([getattr(self, f.name), getattr(other, f.name)])
                for f in dataclasses.fields(self)
                if not f.metadata.get("static")
            },
        )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SphereSet:
    """Spheres rigidly attached to one frame (e.g. a carried object in the palm frame)."""

    center: Float[Array, "K 3"]
    """Sphere centres in the frame [m]."""
    radius: Float[Array, " K"]
    """Sphere radii [m]."""


def rounded_box(half: np.ndarray, radius: float, pos, rot, name: str, body: str) -> dict:
    """One obstacle's fields on the host (for building ``Obstacles``)."""
    return {
        "name": name,
        "body": body,
        "center": np.asarray(pos, dtype=np.float64),
        "rot": np.asarray(rot, dtype=np.float64).reshape(3, 3),
        "half": np.asarray(half, dtype=np.float64),
        "radius": float(radius),
        "is_plane": False,
    }


def geom_as_rounded_box(model: mujoco.MjModel, geom: int) -> tuple[np.ndarray, float]:
    """Half extents and radius of the rounded box that is (or conservatively bounds) a geom."""
    kind, size = int(model.geom_type[geom]), np.array(model.geom_size[geom])
    if kind == _GEOM.mjGEOM_BOX:
        return size.copy(), 0.0
    if kind == _GEOM.mjGEOM_SPHERE:
        return np.zeros(3), float(size[0])
    if kind == _GEOM.mjGEOM_CAPSULE:
        return np.array([0.0, 0.0, size[1]]), float(size[0])
    if kind == _GEOM.mjGEOM_CYLINDER:  # its bounding box (conservative)
        return np.array([size[0], size[0], size[1]]), 0.0
    if kind == _GEOM.mjGEOM_ELLIPSOID:
        return size.copy(), 0.0
    if kind == _GEOM.mjGEOM_MESH:  # oriented bounding box of the convex hull, in the geom frame
        return _mesh_half_extents(model, geom), 0.0
    raise ValueError(f"geom {model.geom(geom).name!r}: type {kind} has no rounded-box form")


def _mesh_half_extents(model: mujoco.MjModel, geom: int) -> np.ndarray:
    mesh = int(model.geom_dataid[geom])
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    vertices = np.array(model.mesh_vert[start : start + count])
    # MuJoCo already expresses mesh vertices in the geom frame (centred on the mesh's inertia
    # frame); the axis-aligned box there bounds the convex hull.
    return np.max(np.abs(vertices), axis=0)


def obstacles_from_model(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    exclude_bodies: tuple[str, ...] = (),
) -> Obstacles:
    """Every collidable geom of the model that is not on an excluded body (the robot's bodies are
    passed here), at its pose in ``data`` (run ``mj_forward`` or ``mj_kinematics`` first)."""
    entries = []
    excluded = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in exclude_bodies}
    for g in range(model.ngeom):
        if not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        if int(model.geom_bodyid[g]) in excluded:
            continue
        name = model.geom(g).name or f"geom_{g}"
        body = model.body(model.geom_bodyid[g]).name
        pos, rot = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        if model.geom_type[g] == _GEOM.mjGEOM_PLANE:
            entry = rounded_box(np.zeros(3), 0.0, pos, rot, name, body)
            entry["is_plane"] = True
        elif model.geom_type[g] == _GEOM.mjGEOM_MESH:
            offset = np.zeros(3)  # mesh vertices are centred on the geom frame already
            entry = rounded_box(
                geom_as_rounded_box(model, g)[0], 0.0, pos + rot @ offset, rot, name, body
            )
        else:
            half, radius = geom_as_rounded_box(model, g)
            entry = rounded_box(half, radius, pos, rot, name, body)
        entries.append(entry)
    return obstacles_from_entries(entries)


def obstacles_from_entries(entries: list[dict]) -> Obstacles:
    """Build ``Obstacles`` from host dicts made by ``rounded_box`` (planes: ``is_plane=True``)."""
    if not entries:
        return Obstacles(
            names=(), body_names=(), center=jnp.zeros((0, 3)), rot=jnp.zeros((0, 3, 3)),
            half=jnp.zeros((0, 3)), radius=jnp.zeros(0), is_plane=jnp.zeros(0, bool),
            active=jnp.zeros(0, bool),
        )  # fmt: skip
    return Obstacles(
        names=tuple(e["name"] for e in entries),
        body_names=tuple(e["body"] for e in entries),
        center=jnp.asarray(np.stack([e["center"] for e in entries])),
        rot=jnp.asarray(np.stack([e["rot"] for e in entries])),
        half=jnp.asarray(np.stack([e["half"] for e in entries])),
        radius=jnp.asarray(np.array([e["radius"] for e in entries])),
        is_plane=jnp.asarray(np.array([e["is_plane"] for e in entries])),
        active=jnp.ones(len(entries), dtype=bool),
    )


# --------------------------------------------------------------------------- signed distances


def _safe_sqrt(x: Array) -> Array:
    """Square root with a finite (zero) gradient at 0."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def _safe_norm(x: Array) -> Array:
    """Euclidean norm over the last axis with a finite (zero) gradient at the origin."""
    return _safe_sqrt(jnp.sum(x * x, axis=-1))


def rounded_box_distance(
    point: Float[Array, "*b 3"],
    center: Float[Array, "*b 3"],
    rot: Float[Array, "*b 3 3"],
    half: Float[Array, "*b 3"],
    radius: Float[Array, "*b"],
) -> Float[Array, "*b"]:
    """Exact signed distance from a point to a rounded box (negative inside) [m]."""
    local = jnp.einsum("...ji,...j->...i", rot, point - center)
    q = jnp.abs(local) - half
    outside = _safe_norm(jnp.maximum(q, 0.0))
    inside = jnp.minimum(jnp.max(q, axis=-1), 0.0)
    return outside + inside - radius


def point_obstacle_distance(
    point: Float[Array, "*b 3"], obstacles: Obstacles
) -> Float[Array, "*b O"]:
    """Signed distance from points to every obstacle (+inf for inactive ones) [m]."""
    p = point[..., None, :]
    box = rounded_box_distance(p, obstacles.center, obstacles.rot, obstacles.half, obstacles.radius)
    plane = jnp.einsum("...oi,oi->...o", p - obstacles.center, obstacles.rot[..., 2])
    d = jnp.where(obstacles.is_plane, plane, box)
    return jnp.where(obstacles.active, d, jnp.inf)


def sphere_obstacle_clearance(
    centers: Float[Array, "*b 3"], radii: Float[Array, "*b"], obstacles: Obstacles
) -> Float[Array, "*b O"]:
    """Signed clearance between spheres and every obstacle [m] (negative: penetration)."""
    return point_obstacle_distance(centers, obstacles) - radii[..., None]


def sphere_pair_clearance(
    c1: Float[Array, "*b 3"],
    r1: Float[Array, "*b"],
    c2: Float[Array, "*b 3"],
    r2: Float[Array, "*b"],
) -> Float[Array, "*b"]:
    """Signed clearance between pairs of spheres [m]; finite gradient at coincident centres."""
    return _safe_norm(c1 - c2) - r1 - r2


# --------------------------------------------------------------------------- robot spheres


def _spheres_one(robot: Robot, q: Array, aux: Array) -> tuple[Array, Array]:
    pos, rot = _fk_one(robot, q, aux)
    body = robot.sphere_body
    centers = pos[body] + jnp.einsum("sij,sj->si", rot[body], robot.sphere_center)
    return centers, robot.sphere_radius


@jax.jit
@_batched
def robot_spheres(
    robot: Robot, q: Float[Array, "*batch N"], aux: Float[Array, "*batch A"] | None = None
) -> tuple[Float[Array, "*batch S 3"], Float[Array, "*batch S"]]:
    """World centres and radii of the robot's collision spheres."""
    return _spheres_one(robot, q, aux)


def palm_pose_one(robot: Robot, q: Array, aux: Array) -> tuple[Array, Array]:
    """World pose of the frame carried objects are attached to (``hand_palm_link``)."""
    pos, rot = _fk_one(robot, q, aux)
    i = robot.body_names.index("hand_palm_link")
    return pos[i], rot[i]


# --------------------------------------------------------------------------- clearances


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Clearances:
    """Every checked clearance of one configuration [m]; negative means penetration."""

    robot_scene: Float[Array, "S O"]
    """Robot sphere s against obstacle o (+inf where the pair is not checked)."""
    self_pairs: Float[Array, " P"]
    """The robot's checked sphere pairs (``robot.self_pairs``)."""
    object_scene: Float[Array, "K O"]
    """Carried-object sphere against obstacle (empty when nothing is carried)."""
    object_robot: Float[Array, "K S"]
    """Carried-object sphere against robot sphere (+inf for the hand that holds it)."""

    def minimum(self) -> Array:
        """The smallest clearance of all."""
        parts = [jnp.min(x, initial=jnp.inf) for x in dataclasses.astuple(self)]
        return jnp.min(jnp.stack(parts))

    def vector(self) -> Array:
        """All clearances as one flat vector (unchecked pairs at +inf)."""
        return jnp.concatenate([x.reshape(-1) for x in dataclasses.astuple(self)])


def _clearances_one(
    robot: Robot,
    q: Array,
    aux: Array,
    obstacles: Obstacles,
    carried: SphereSet | None,
) -> Clearances:
    centers, radii = _spheres_one(robot, q, aux)
    robot_scene = sphere_obstacle_clearance(centers, radii, obstacles)
    # links that never touch planes (the base drives on the floor)
    robot_scene = jnp.where(
        robot.sphere_skip_planes[:, None] & obstacles.is_plane[None, :], jnp.inf, robot_scene
    )
    i, j = robot.self_pairs[:, 0], robot.self_pairs[:, 1]
    self_pairs = sphere_pair_clearance(centers[i], radii[i], centers[j], radii[j])
    if carried is None:
        k = 0
        object_scene = jnp.zeros((k, len(obstacles)), dtype=centers.dtype)
        object_robot = jnp.zeros((k, centers.shape[0]), dtype=centers.dtype)
    else:
        palm_pos, palm_rot = palm_pose_one(robot, q, aux)
        obj_centers = palm_pos + carried.center @ palm_rot.T
        object_scene = sphere_obstacle_clearance(obj_centers, carried.radius, obstacles)
        object_robot = sphere_pair_clearance(
            obj_centers[:, None, :], carried.radius[:, None], centers[None, :, :], radii[None, :]
        )
        object_robot = jnp.where(robot.sphere_holds_object[None, :], jnp.inf, object_robot)
    return Clearances(robot_scene, self_pairs, object_scene, object_robot)


@jax.jit
def clearances(
    robot: Robot,
    q: Float[Array, "*batch N"],
    obstacles: Obstacles,
    carried: SphereSet | None = None,
    aux: Float[Array, "*batch A"] | None = None,
) -> Clearances:
    """Every checked clearance for configurations of any batch shape."""
    return _batched(lambda r, qq, aa: _clearances_one(r, qq, aa, obstacles, carried))(robot, q, aux)


# --------------------------------------------------------------------------- penalties


def hinge(clearance: Array, margin: Array | float) -> Array:
    """The solver's hinge ``max(0, margin - d)`` [m]; zero where the pair is clear by the margin."""
    return jnp.maximum(margin - clearance, 0.0)


def smooth_hinge(clearance: Array, margin: Array | float, width: Array | float = 0.01) -> Array:
    """A C1 hinge: quadratic over ``width`` below the margin, then linear; equals ``hinge`` minus
    ``width / 2`` far inside, zero where clear [m]."""
    x = margin - clearance
    return jnp.where(x <= 0.0, 0.0, jnp.where(x < width, x * x / (2.0 * width), x - 0.5 * width))


def collision_residual_one(
    robot: Robot,
    q: Float[Array, " N"],
    obstacles: Obstacles,
    margin: Array | float,
    carried: SphereSet | None = None,
    aux: Array | None = None,
    smooth: bool = False,
) -> Float[Array, " R"]:
    """Hinge residual of every checked pair of one configuration, one flat vector [m]. Its
    squared norm is the collision penalty; all zero iff every pair is clear by ``margin``."""
    aux = robot.aux_default if aux is None else aux
    c = _clearances_one(robot, q, aux, obstacles, carried).vector()
    c = jnp.where(jnp.isfinite(c), c, 1e3)  # unchecked pairs: far away, zero residual, finite grads
    return smooth_hinge(c, margin) if smooth else hinge(c, margin)


def collision_residual_per_sphere_one(
    robot: Robot,
    q: Float[Array, " N"],
    obstacles: Obstacles,
    margin: Array | float,
    carried: SphereSet | None = None,
    aux: Array | None = None,
) -> Float[Array, " R"]:
    """The same penalty folded per sphere: r_s = sqrt(sum of squared hinges of sphere s), one
    entry per robot sphere and carried sphere (self pairs are charged to their first sphere).
    ``sum(r_s^2)`` equals ``sum(collision_residual_one^2)``; far fewer rows for the solver."""
    aux = robot.aux_default if aux is None else aux
    c = _clearances_one(robot, q, aux, obstacles, carried)

    def sq(x):
        x = jnp.where(jnp.isfinite(x), x, 1e3)
        return hinge(x, margin) ** 2

    per_sphere = jnp.sum(sq(c.robot_scene), axis=1)
    per_sphere = per_sphere.at[robot.self_pairs[:, 0]].add(sq(c.self_pairs))
    rows = [per_sphere]
    if c.object_scene.shape[0]:
        rows.append(jnp.sum(sq(c.object_scene), axis=1) + jnp.sum(sq(c.object_robot), axis=1))
    return _safe_sqrt(jnp.concatenate(rows))


# --------------------------------------------------------------------------- carried objects


def attach_object(
    spheres_in_object: SphereSet,
    T_palm_object: tuple[np.ndarray, np.ndarray],
) -> SphereSet:
    """Express an object's spheres (given in the object's frame) in the palm frame, for a grasp
    whose object pose relative to the palm is ``(p_palm_object, R_palm_object)``."""
    p, rot = (np.asarray(x, dtype=np.float64) for x in T_palm_object)
    centers = np.asarray(spheres_in_object.center) @ rot.T + p
    return SphereSet(center=jnp.asarray(centers), radius=jnp.asarray(spheres_in_object.radius))


def sphere_indices_of_links(robot: Robot, links: tuple[str, ...]) -> Int[Array, " K"]:
    """Indices of the robot spheres on the named links."""
    for link in links:
        if link not in robot.body_names:
            raise FrameNotFoundError("link", link, robot.body_names)
    ids = [robot.body_names.index(link) for link in links]
    return jnp.asarray(np.flatnonzero(np.isin(np.asarray(robot.sphere_body), ids)))
