"""Sphere-approximated collision model: obstacles, the robot's spheres, and the one collision
kernel that the solver, the reference clearances, the tests and the benchmarks all run.

Obstacles. Every obstacle is a *rounded box* (a box of half extents ``half`` grown by ``radius``)
or a plane. A rounded box is exactly a box (radius 0), a capsule (half extents (0, 0, L/2)) or a
sphere (half extents 0), so one signed-distance function serves them all, and the distance of a
sphere of radius r centred at c is ``sd(c) - r`` (exact for convex shapes, penetration included).
MuJoCo cylinders become their bounding box, ellipsoids their bounding box, meshes the oriented
bounding box of their convex hull: conservative, never smaller than the real geometry.

Spheres. ``RobotSpheres`` is the robot's sphere model apart from its kinematics (as pyroki keeps
``RobotCollision`` apart from ``Robot``): each sphere's link, centre and radius, the checked
self-collision pairs and the hand's links, from ``models/hsr/spheres.json`` (fitted by
``scripts/make_spheres.py``). An object held in the hand is a ``SphereSet`` in the palm frame
(``attach_object``). ``sphere_model`` joins both on the host into the kernel's ``SphereModel``:
every sphere on its body and in its group (robot, hand, carried), and every checked sphere pair
listed once, in a padded partner table.

The kernel, for one configuration ``q`` (vmap it from outside): the spheres' world centres
(``sphere_centres``), their signed distances to every obstacle with the gradient in closed form
(``box_distance_and_gradient``) and the sphere pairs' distances, restricted to what is checked
(a ``CollisionCheck``: the spheres, the obstacles and the masks that ``collision_check`` makes,
per sphere group the obstacles that are active, planes skipped where the spheres ask; pairs by
validity and carrying). From them ``checked_distances`` (every checked clearance, and their
``minimum()``), ``collision_rows`` (one row per sphere: the root of the summed squared hinges of
its pairs) and ``collision_rows_and_jacobian`` (their Jacobian in closed form, the virtual work of
each hinge's force through the bodies' Jacobians). ``jaxplan.problem`` calls them at its check
points with its masks; the reference path (``clearances``, ``collision_residual_one``:
everything checked, ``check_everything``) calls them too.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from ._pytree import static_field as _static
from .assets import hsr_spheres
from .errors import ConfigurationError, FrameNotFoundError, SceneError
from .kinematics import Robot, angular_jacobian, batched, fk_one

_GEOM = mujoco.mjtGeom


FAR_AWAY = (1.0e3, 1.0e3, 1.0e3)
"""Where padding obstacles sit [m] (they are inactive as well)."""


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

    def in_slots(self, slots: int) -> Obstacles:
        """The obstacles as a compiled solver sees them: padded with inactive obstacles (far
        away, never checked) to a multiple of ``slots``, and named by slot (``slot0``, ...).
        Names and counts are part of a pytree's structure, so two scenes whose obstacles differ
        in name or number would otherwise compile separate programs."""
        if slots < 1:
            raise ConfigurationError(f"obstacle_slots must be at least 1; got {slots}")
        n = len(self)
        total = max(slots, -(-n // slots) * slots)
        pad = total - n

        def padded(x, fill):  # on the host, then one array (eager JAX: a dispatch an op)
            x = np.asarray(x)
            fill = np.broadcast_to(np.asarray(fill, x.dtype), (pad, *x.shape[1:]))
            return jnp.asarray(np.concatenate([x, fill]))

        return Obstacles(
            names=tuple(f"slot{i}" for i in range(total)),
            body_names=tuple(f"slot{i}" for i in range(total)),
            center=padded(self.center, FAR_AWAY),
            rot=padded(self.rot, np.eye(3)),
            half=padded(self.half, 0.0),
            radius=padded(self.radius, 0.0),
            is_plane=padded(self.is_plane, False),
            active=padded(self.active, False),
        )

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


# --------------------------------------------------------------------------- the robot's spheres


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RobotSpheres:
    """The robot's collision spheres and checked self-collision pairs, on the links of a
    ``Robot``. Load it with ``RobotSpheres.from_file``."""

    hand_links: tuple[str, ...] = _static()
    """The links around a held object (wrist, palm, fingers): "the hand" of the sphere model.
    Its spheres are not checked against a carried object, and may touch the pick object on the
    final approach."""
    body: Int[Array, " S"]
    """Index into ``robot.body_names`` of each sphere's link."""
    center: Float[Array, "S 3"]
    """Sphere centres in their link frames [m]."""
    radius: Float[Array, " S"]
    """Sphere radii [m]."""
    skip_planes: Bool[Array, " S"]
    """Spheres not checked against planes (the base, which drives on the floor)."""
    in_hand: Bool[Array, " S"]
    """Spheres on one of ``hand_links``."""
    self_pairs: Int[Array, "P 2"]
    """Sphere index pairs checked for self-collision (from the link pairs that can meet)."""

    @classmethod
    def from_file(cls, robot: Robot, spheres: str | Path | dict = "default") -> RobotSpheres:
        """The sphere model of ``robot`` from a ``spheres.json`` (a path, its parsed dict, or
        ``"default"``: the packaged ``models/hsr/spheres.json``; see ``scripts/make_spheres.py``
        for the format)."""
        if isinstance(spheres, str) and spheres == "default":
            spheres = hsr_spheres()
        if not isinstance(spheres, dict):
            path = Path(spheres)
            if not path.is_file():
                raise SceneError(
                    f"sphere model {str(path)!r} does not exist (scripts/make_spheres.py writes it)"
                )
            spheres = json.loads(path.read_text())
        names = robot.body_names
        entries = spheres["spheres"]
        hand = tuple(spheres.get("hand_links", ()))
        skip = set(spheres.get("skip_planes", ()))
        for link in [e["link"] for e in entries] + list(hand) + list(skip):
            if link not in names:
                raise FrameNotFoundError("sphere link", link, names)
        pairs = np.array(spheres["self_collision_sphere_pairs"], dtype=np.int32).reshape(-1, 2)
        if pairs.size and (pairs.min() < 0 or pairs.max() >= len(entries)):
            raise ConfigurationError(
                f"self_collision_sphere_pairs index spheres 0..{len(entries) - 1}; got "
                f"{pairs.min()}..{pairs.max()}"
            )
        links = [e["link"] for e in entries]
        return cls(
            hand_links=hand,
            body=jnp.asarray(np.array([names.index(x) for x in links], dtype=np.int32)),
            center=jnp.asarray(np.array([e["center"] for e in entries]).reshape(-1, 3)),
            radius=jnp.asarray(np.array([e["radius"] for e in entries], dtype=np.float64)),
            skip_planes=jnp.asarray(np.array([x in skip for x in links], dtype=bool)),
            in_hand=jnp.asarray(np.array([x in hand for x in links], dtype=bool)),
            self_pairs=jnp.asarray(pairs),
        )


# --------------------------------------------------------------------------- signed distances


def _safe_sqrt(x: Array) -> Array:
    """Square root with a finite (zero) gradient at 0."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


@jax.custom_jvp
def _sqrt0(x: Array) -> Array:
    """``jnp.sqrt`` whose derivative at 0 is 0 instead of infinite, so that the distance outside
    a box stays differentiable at points on or inside it (undifferentiated it is ``jnp.sqrt``,
    the same compiled code)."""
    return jnp.sqrt(x)


@_sqrt0.defjvp
def _sqrt0_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    y = jnp.sqrt(x)
    positive = x > 0
    return y, jnp.where(positive, dx / (2.0 * jnp.where(positive, y, 1.0)), 0.0)


def _dot3(a: list, b: list):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: list, b: list) -> list:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _rounded_box(rel: list, rot: Array, half: Array, radius: Array) -> tuple[Array, list]:
    """Signed distance to rounded boxes and its gradient w.r.t. the point (world frame), from
    the three coordinates of ``point - centre`` (``rel``, arrays of one broadcast shape ``b``),
    ``rot`` (b, 3, 3), ``half`` (b, 3), ``radius`` (b). Written coordinate by coordinate, so that
    XLA fuses it into a few elementwise loops."""
    local = [_dot3(rel, [rot[..., j, i] for j in range(3)]) for i in range(3)]  # R^T rel
    q = [jnp.abs(local[i]) - half[..., i] for i in range(3)]
    outside = [jnp.maximum(x, 0.0) for x in q]
    norm_out = _sqrt0(_dot3(outside, outside))
    is_out = norm_out > 0
    q_max = jnp.maximum(jnp.maximum(q[0], q[1]), q[2])
    d = norm_out + jnp.minimum(q_max, 0.0) - radius
    # inside: the gradient is the outward normal of the nearest face (argmax of q, first wins)
    nearest = [
        (q[0] >= q[1]) & (q[0] >= q[2]),
        (q[1] > q[0]) & (q[1] >= q[2]),
        (q[2] > q[0]) & (q[2] > q[1]),
    ]
    inv_out = 1.0 / jnp.where(is_out, norm_out, 1.0)
    grad_local = [
        jnp.where(local[i] >= 0, 1.0, -1.0)
        * jnp.where(is_out, outside[i] * inv_out, nearest[i].astype(d.dtype))
        for i in range(3)
    ]
    return d, [_dot3(grad_local, [rot[..., i, j] for j in range(3)]) for i in range(3)]


def rounded_box_distance(
    point: Float[Array, "*b 3"],
    center: Float[Array, "*b 3"],
    rot: Float[Array, "*b 3 3"],
    half: Float[Array, "*b 3"],
    radius: Float[Array, "*b"],
) -> Float[Array, "*b"]:
    """Exact signed distance from a point to a rounded box (negative inside) [m]: the kernel's
    distance (``box_distance_and_gradient``) for one box per point."""
    point, center = jnp.asarray(point), jnp.asarray(center)
    rel = [point[..., i] - center[..., i] for i in range(3)]
    return _rounded_box(rel, jnp.asarray(rot), jnp.asarray(half), radius)[0]


def _box_distance_and_gradient(points: Array, obstacles: Obstacles) -> tuple[Array, list]:
    """``box_distance_and_gradient`` with the gradient as its three coordinates (P, O)."""
    rel = [points[:, None, i] - obstacles.center[None, :, i] for i in range(3)]
    rot = obstacles.rot[None]  # (1, O, 3, 3)
    d_box, g_box = _rounded_box(rel, rot, obstacles.half[None], obstacles.radius[None])
    normal = [rot[..., i, 2] for i in range(3)]  # planes: the third column
    plane = obstacles.is_plane[None]
    d = jnp.where(plane, _dot3(rel, normal), d_box)
    return d, [jnp.where(plane, normal[i], g_box[i]) for i in range(3)]


def box_distance_and_gradient(
    points: Float[Array, "P 3"], obstacles: Obstacles
) -> tuple[Float[Array, "P O"], Float[Array, "P O 3"]]:
    """Signed distance from points to every obstacle [m] (rounded boxes; planes: the height
    above them) and its gradient w.r.t. the point, in closed form. The collision kernel's
    distance: inactive obstacles are not masked here (see ``collision_check``)."""
    d, g = _box_distance_and_gradient(points, obstacles)
    return d, jnp.stack(g, axis=-1)


def box_distance_and_slopes(
    points: Float[Array, "P 3"], obstacles: Obstacles, directions: list[Float[Array, "P 3"]]
) -> tuple[Float[Array, "P O"], list[Float[Array, "P O"]]]:
    """``box_distance_and_gradient``'s distance and, for each of ``directions`` (a vector per
    point), the gradient dotted with it: the distance's slope along it. The gradient is dotted
    where it is made, coordinate by coordinate, never stored (XLA fuses each output into one
    elementwise loop; a stored (P, O, 3) gradient costs several times the distance)."""
    d, g = _box_distance_and_gradient(points, obstacles)
    return d, [_dot3(g, [v[:, None, i] for i in range(3)]) for v in directions]


def point_obstacle_distance(
    point: Float[Array, "*b 3"], obstacles: Obstacles
) -> Float[Array, "*b O"]:
    """Signed distance from points to every obstacle (+inf for inactive ones) [m]."""
    point = jnp.asarray(point)
    d, _ = box_distance_and_gradient(point.reshape(-1, 3), obstacles)
    d = jnp.where(obstacles.active, d, jnp.inf)
    return d.reshape(*point.shape[:-1], d.shape[-1])


def _pair_distance(diff: list) -> tuple[Array, Array]:
    """Distance between sphere centres from the three coordinates of their difference, and the
    unit direction (..., 3) from the second to the first (zero, with a zero gradient of the
    distance, at coincident centres)."""
    dist2 = diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2
    apart = dist2 > 0
    dist = jnp.sqrt(jnp.where(apart, dist2, 1.0)) * apart
    inv = 1.0 / jnp.where(apart, dist, 1.0)
    return dist, jnp.stack([x * inv for x in diff], axis=-1)


def sphere_pair_clearance(
    c1: Float[Array, "*b 3"],
    r1: Float[Array, "*b"],
    c2: Float[Array, "*b 3"],
    r2: Float[Array, "*b"],
) -> Float[Array, "*b"]:
    """Signed clearance between pairs of spheres [m] (the kernel's pair distance); finite
    gradient at coincident centres."""
    c1, c2 = jnp.asarray(c1), jnp.asarray(c2)
    return _pair_distance([c1[..., i] - c2[..., i] for i in range(3)])[0] - r1 - r2


# --------------------------------------------------------------------------- the sphere model

GROUP_ROBOT, GROUP_HAND, GROUP_CARRIED = 0, 1, 2
"""``SphereModel.group``: the robot's spheres off the hand, the hand's, a carried object's."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SphereModel:
    """Every sphere the kernel checks, on its body: the robot's, then a carried object's (on
    the palm), and every checked sphere pair once, as a padded partner table. Build it on the
    host with ``sphere_model``."""

    body: Int[Array, " S"]
    """Index into ``robot.body_names`` of each sphere's body."""
    center: Float[Array, "S 3"]
    """Sphere centres in their bodies' frames [m]."""
    radius: Float[Array, " S"]
    """Sphere radii [m]."""
    group: Int[Array, " S"]
    """``GROUP_ROBOT``, ``GROUP_HAND`` (on ``RobotSpheres.hand_links``) or ``GROUP_CARRIED``."""
    skip_planes: Bool[Array, " S"]
    """Spheres not checked against planes (the base on the floor)."""
    partner: Int[Array, "S K"]
    """Sphere pairs, as a padded partner table: row s lists the spheres paired with s."""
    partner_valid: Bool[Array, "S K"]
    """Which partner slots hold a pair."""
    partner_needs_carry: Bool[Array, "S K"]
    """Pairs with a carried sphere (checked only while carrying)."""


def _balanced_owners(
    pairs: list[tuple[int, int, bool]], num_spheres: int
) -> list[list[tuple[int, bool]]]:
    """Each pair listed under one of its two spheres, so that the longest list (the width of
    the padded partner table, i.e. the pair work per evaluation) is short: greedily, then
    pairs moved off the longest lists while that shortens them."""
    lists: list[list[tuple[int, bool]]] = [[] for _ in range(num_spheres)]
    for i, j, needs in pairs:
        owner, other = (i, j) if len(lists[i]) <= len(lists[j]) else (j, i)
        lists[owner].append((other, needs))
    moved = True
    while moved:
        moved = False
        width = max((len(x) for x in lists), default=0)
        for s in range(num_spheres):
            if len(lists[s]) < width:
                continue
            for k, (other, needs) in enumerate(lists[s]):
                if len(lists[other]) + 1 < width:
                    lists[other].append((s, needs))
                    del lists[s][k]
                    moved = True
                    break
    return lists


@functools.lru_cache(maxsize=32)
def _model_partner_table(
    self_pairs: bytes, hand: bytes, num_carried: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sphere_model``'s partner table from its pairs' arrays (``np.int64`` self pairs (P, 2)
    and the robot spheres' in-hand mask, as bytes): the robot's self pairs, then each of
    ``num_carried`` carried spheres against each robot sphere off the hand."""
    in_hand = np.frombuffer(hand, bool)
    num_robot = len(in_hand)
    pairs = [(int(i), int(j), False) for i, j in np.frombuffer(self_pairs, np.int64).reshape(-1, 2)]
    pairs += [
        (s, num_robot + o, True)
        for o in range(num_carried)
        for s in range(num_robot)
        if not in_hand[s]
    ]
    return _partner_table(pairs, num_robot + num_carried)


def _partner_table(
    pairs: list[tuple[int, int, bool]], num_spheres: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The padded partner table of ``pairs`` (``_balanced_owners``): partner, valid and
    needs-carry arrays (S, K), read-only (``_model_partner_table`` keeps them: a task's
    problems, every grasp's, share one robot and one carried sphere count, so one table)."""
    lists = _balanced_owners(pairs, num_spheres)
    width = max(1, max(len(x) for x in lists))
    partner = np.zeros((num_spheres, width), np.int32)
    valid = np.zeros((num_spheres, width), bool)
    needs_carry = np.zeros((num_spheres, width), bool)
    for s, items in enumerate(lists):
        for k, (other, needs) in enumerate(items):
            partner[s, k], valid[s, k], needs_carry[s, k] = other, True, needs
    for table in (partner, valid, needs_carry):
        table.flags.writeable = False
    return partner, valid, needs_carry


def sphere_model(
    spheres: RobotSpheres,
    robot: Robot,
    carried: SphereSet | None = None,
    palm_frame: str = "hand_palm_link",
) -> SphereModel:
    """The robot's spheres and a carried object's (``carried``, in the frame of the body
    ``palm_frame``), with every checked pair: the robot's self pairs, and each carried sphere
    against each robot sphere off the hand (host-side)."""
    body = np.asarray(spheres.body)
    center = np.asarray(spheres.center)
    radius = np.asarray(spheres.radius)
    hand = np.asarray(spheres.in_hand)
    group = np.where(hand, GROUP_HAND, GROUP_ROBOT)
    skip = np.asarray(spheres.skip_planes)
    self_pairs = np.ascontiguousarray(np.asarray(spheres.self_pairs, np.int64))
    k = 0
    if carried is not None and carried.radius.shape[0]:
        if palm_frame not in robot.body_names:
            raise FrameNotFoundError("palm body", palm_frame, robot.body_names)
        palm = robot.body_names.index(palm_frame)
        k = carried.radius.shape[0]
        body = np.concatenate([body, np.full(k, palm)])
        center = np.concatenate([center, np.asarray(carried.center)])
        radius = np.concatenate([radius, np.asarray(carried.radius)])
        group = np.concatenate([group, np.full(k, GROUP_CARRIED)])
        skip = np.concatenate([skip, np.zeros(k, bool)])
    # the table depends on the pairs alone: keyed by their arrays' bytes (a tuple of every
    # pair, hashed at each call, cost more than the rest of the model)
    key = (self_pairs.tobytes(), np.ascontiguousarray(hand, bool).tobytes(), k)
    partner, valid, needs_carry = _model_partner_table(*key)
    return SphereModel(
        body=jnp.asarray(body.astype(np.int32)),
        center=jnp.asarray(center),
        radius=jnp.asarray(radius),
        group=jnp.asarray(group.astype(np.int32)),
        skip_planes=jnp.asarray(skip),
        partner=jnp.asarray(partner),
        partner_valid=jnp.asarray(valid),
        partner_needs_carry=jnp.asarray(needs_carry),
    )


def sphere_centres(
    spheres: SphereModel | RobotSpheres, pos: Float[Array, "B 3"], rot: Float[Array, "B 3 3"]
) -> Float[Array, "S 3"]:
    """World centres of spheres from their bodies' world poses (``forward_kinematics``)."""
    body, local = spheres.body, spheres.center
    rot_s = rot[body]
    # R @ c written out: an einsum over 3x3 blocks is a batched dot, which XLA:CPU neither
    # fuses nor vectorises well; three multiply-adds fuse with their neighbours
    offset = rot_s[..., 0] * local[:, None, 0] + rot_s[..., 1] * local[:, None, 1]
    return pos[body] + offset + rot_s[..., 2] * local[:, None, 2]


# --------------------------------------------------------------------------- what is checked


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CollisionCheck:
    """What one evaluation of the kernel checks: spheres, obstacles, and which of their pairs.
    Build it with ``collision_check`` (a problem's check point) or ``check_everything``."""

    spheres: SphereModel
    """The spheres and their partner table."""
    obstacles: Obstacles
    """The obstacles."""
    obstacle_mask: Bool[Array, "S O"]
    """Sphere s is checked against obstacle o."""
    pair_mask: Bool[Array, "S K"]
    """Partner slot (s, k) holds a checked sphere pair."""


def collision_check(
    spheres: SphereModel,
    obstacles: Obstacles,
    robot_active: Bool[Array, " O"],
    hand_active: Bool[Array, " O"],
    carried_active: Bool[Array, " O"],
    carrying: Bool[Array, ""],
) -> CollisionCheck:
    """The masks, from the obstacles each sphere group sees (the robot's spheres off the hand,
    the hand's, the carried object's: the latter only while ``carrying``): a sphere against an
    obstacle of its group that is active in the scene, unless the obstacle is a plane and the
    sphere skips planes; every pair of the partner table, those with a carried sphere only
    while ``carrying``."""
    active = jnp.stack([robot_active, hand_active, carried_active & carrying])
    obstacle = active[spheres.group] & ~(spheres.skip_planes[:, None] & obstacles.is_plane[None])
    obstacle = obstacle & obstacles.active[None]
    pair = spheres.partner_valid & (~spheres.partner_needs_carry | carrying)
    return CollisionCheck(spheres, obstacles, obstacle_mask=obstacle, pair_mask=pair)


def check_everything(spheres: SphereModel, obstacles: Obstacles) -> CollisionCheck:
    """The reference check: every active obstacle against every sphere (planes skipped where
    the spheres ask), every pair of the partner table (a carried object is carried)."""
    active = obstacles.active
    return collision_check(spheres, obstacles, active, active, active, jnp.asarray(True))


# --------------------------------------------------------------------------- the kernel


def hinge(clearance: Array, margin: Array | float) -> Array:
    """The solver's hinge ``max(0, margin - d)`` [m]; zero where the pair is clear by the margin."""
    return jnp.maximum(margin - clearance, 0.0)


def smooth_hinge(clearance: Array, margin: Array | float, width: Array | float = 0.01) -> Array:
    """A C1 hinge: quadratic over ``width`` below the margin, then linear; equals ``hinge`` minus
    ``width / 2`` far inside, zero where clear [m]."""
    x = margin - clearance
    return jnp.where(x <= 0.0, 0.0, jnp.where(x < width, x * x / (2.0 * width), x - 0.5 * width))


def _aux(robot: Robot, aux: Array | None) -> Array:
    return robot.aux_default if aux is None else aux


def _distances(centres: Array, radius: Array, obstacles: Obstacles, own, partners, own_radius):
    """Of some spheres (centres ``own`` (n, 3), radii ``own_radius``, partner rows ``partners``
    (n, K)): their clearances to every obstacle (n, O) with the gradients (n, O, 3), and to
    their partners (n, K) with the unit directions from the partners (n, K, 3), given every
    sphere's ``centres`` and ``radius``."""
    d, grad = box_distance_and_gradient(own, obstacles)
    # coordinate by coordinate (as in box_distance_and_gradient): one fused loop
    dist, u = _pair_distance([own[:, None, i] - centres[:, i][partners] for i in range(3)])
    return d - own_radius[:, None], grad, dist - own_radius[:, None] - radius[partners], u


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CheckedDistances:
    """Every checked clearance of one configuration [m] (negative: penetration), +inf where a
    pair is not checked."""

    obstacle: Float[Array, "S O"]
    """Sphere s against obstacle o."""
    pair: Float[Array, "S K"]
    """Sphere s against its partner in slot k (``SphereModel.partner``)."""

    def minimum(self) -> Float[Array, ""]:
        """The smallest checked clearance (no margin subtracted)."""
        return jnp.minimum(jnp.min(self.obstacle), jnp.min(self.pair))


def checked_distances(
    robot: Robot,
    check: CollisionCheck,
    q: Float[Array, " N"],
    aux: Float[Array, " A"] | None = None,
) -> CheckedDistances:
    """Every clearance ``check`` checks at one configuration [m]; ``.minimum()`` is the
    smallest."""
    model = check.spheres
    centres = sphere_centres(model, *fk_one(robot, q, _aux(robot, aux)))
    d, _, d_pair, _ = _distances(centres, model.radius, check.obstacles, centres, model.partner,
                                 model.radius)  # fmt: skip
    return CheckedDistances(
        obstacle=jnp.where(check.obstacle_mask, d, jnp.inf),
        pair=jnp.where(check.pair_mask, d_pair, jnp.inf),
    )


def _body_jacobians(robot: Robot, q: Array, aux: Array) -> tuple[Array, Array, Array, Array]:
    """Bodies' world positions (B, 3) and rotations (B, 3, 3), and the Jacobians of their
    origins' positions (B, 3, N) and of their angular velocities (B, 3, N): a point p fixed
    to body b moves with ``dp/dq = jv[b] + jw[b] x (p - pos[b])``."""

    def fk(x):
        poses = fk_one(robot, x, aux)
        return poses, poses

    (dpos, drot), (pos, rot) = jax.jacfwd(fk, has_aux=True)(q)
    return pos, rot, dpos, angular_jacobian(rot, drot)


def _generalised_force(force: Array, point: Array, body: Array, pos, jv, jw) -> Array:
    """``force . dpoint/dq`` (..., N) for each force (..., 3) acting at a point (..., 3) fixed
    to a body (...,): the force's virtual work, from the body's linear and angular Jacobians
    and the moment about its origin, written out coordinate by coordinate (no per-point
    Jacobians gathered, no batched dots)."""
    f = [force[..., i] for i in range(3)]
    lever = [point[..., i] - pos[body, i] for i in range(3)]
    moment = _cross(lever, f)
    jv_b, jw_b = jv[body], jw[body]  # (..., 3, N)
    return sum(f[i][..., None] * jv_b[..., i, :] + moment[i][..., None] * jw_b[..., i, :]
               for i in range(3))  # fmt: skip


def _collision_terms(robot, check, q, margin, aux, budgets, obstacle_clearance=None):
    """The rows of one configuration and, when ``budgets`` = (jacobian_rows, jacobian_pairs)
    is given, their Jacobian (else None); ``obstacle_clearance`` (S, O), if given, is the
    clearance of each sphere to each obstacle that its hinge is taken of (not its sphere
    pairs') in place of the configuration's own, a constant of the linearisation whose
    gradient is taken to be the own clearance's (then the kernel computes the obstacle
    distances of the Jacobian's rows alone)."""
    model, obstacles = check.spheres, check.obstacles
    aux = _aux(robot, aux)
    if budgets is not None:
        pos, rot, jv, jw = _body_jacobians(robot, q, aux)
        body_motion = (pos, jv, jw)  # what _generalised_force needs of the bodies
    else:
        pos, rot = fk_one(robot, q, aux)
    centres = sphere_centres(model, pos, rot)
    radius = model.radius

    def hinges(own, partners, own_radius, own_clearance, obstacle_mask, pair_mask):
        """Obstacle and pair hinges of some spheres, and what their gradients need."""
        d, grad, d_pair, u = _distances(centres, radius, obstacles, own, partners, own_radius)
        d = d if own_clearance is None else own_clearance
        h = jnp.where(obstacle_mask, hinge(d, margin), 0.0)
        return grad, h, u, jnp.where(pair_mask, hinge(d_pair, margin), 0.0)

    _, h, _, hp = hinges(
        centres, model.partner, radius, obstacle_clearance, check.obstacle_mask, check.pair_mask
    )
    rows = _safe_sqrt(jnp.sum(h**2, axis=1) + jnp.sum(hp**2, axis=1))
    if budgets is None:
        return rows, None
    jacobian_rows, jacobian_pairs = budgets
    k = min(jacobian_rows, rows.shape[0])
    _, sel = jax.lax.top_k(rows, k)
    partners = model.partner[sel]
    obstacle_mask, pair_mask = check.obstacle_mask[sel], check.pair_mask[sel]
    own_clearance = None if obstacle_clearance is None else obstacle_clearance[sel]
    g, h, u, hp = hinges(centres[sel], partners, radius[sel], own_clearance, obstacle_mask,
                         pair_mask)  # fmt: skip
    body = model.body
    a_vec = -jnp.sum(h[..., None] * g, axis=1)  # d(row^2 / 2)/d centre_s from obstacles
    grad = _generalised_force(a_vec, centres[sel], body[sel], *body_motion)
    # pairs: only the jacobian_pairs largest hinges of the selected rows (few pairs are within
    # the margin at once; the others have zero gradient)
    num_pairs = min(jacobian_pairs, hp.size)
    _, top = jax.lax.top_k(hp.reshape(-1), num_pairs)
    row, slot = top // hp.shape[1], top % hp.shape[1]
    b_vec = -hp[row, slot][:, None] * u[row, slot]  # d(row^2 / 2)/d centre_s (minus partner)
    own, other = sel[row], partners[row, slot]
    pair_grad = _generalised_force(b_vec, centres[own], body[own], *body_motion)
    pair_grad = pair_grad - _generalised_force(b_vec, centres[other], body[other], *body_motion)
    grad = grad.at[row].add(pair_grad)
    jac_sel = grad / jnp.where(rows[sel] > 0, rows[sel], 1.0)[:, None]
    jac = jnp.zeros((rows.shape[0], q.shape[0]), q.dtype).at[sel].set(jac_sel)
    return rows, jac


def collision_rows(
    robot: Robot,
    check: CollisionCheck,
    q: Float[Array, " N"],
    margin: Float[Array, ""] | float,
    aux: Float[Array, " A"] | None = None,
    obstacle_clearance: Float[Array, "S O"] | None = None,
) -> Float[Array, " S"]:
    """One row per sphere: ``sqrt`` of the summed squared hinges of its checked pairs (its
    obstacles and its partner slots); all zero iff every checked pair is clear by ``margin``
    [m]. ``obstacle_clearance`` (S, O), if given, is each sphere's clearance to each obstacle
    to hinge (e.g. a lower bound on it along a path) in place of the configuration's own."""
    return _collision_terms(robot, check, q, margin, aux, None, obstacle_clearance)[0]


def collision_rows_and_jacobian(
    robot: Robot,
    check: CollisionCheck,
    q: Float[Array, " N"],
    margin: Float[Array, ""] | float,
    jacobian_rows: int = 16,
    jacobian_pairs: int = 32,
    aux: Float[Array, " A"] | None = None,
    obstacle_clearance: Float[Array, "S O"] | None = None,
) -> tuple[Float[Array, " S"], Float[Array, "S N"]]:
    """The rows and their Jacobian w.r.t. q, in closed form: each hinge's force (the distance
    gradient times the hinge) and its moment through the bodies' linear and angular Jacobians,
    no differentiation through the distances.

    Only the ``jacobian_rows`` largest rows get a Jacobian (the others are left zero), from
    their obstacle hinges and their ``jacobian_pairs`` largest sphere-pair hinges: a row or
    hinge is zero, with zero gradient, unless its pair is within the margin, and few are at
    once, so this keeps the exact Gauss-Newton terms (exact while the budgets cover every
    nonzero hinge) at a fraction of the cost. ``obstacle_clearance``: as in
    ``collision_rows``, held constant: its hinges' gradients are those of the configuration's
    own clearances (a bound that moves with the configuration)."""
    budgets = (jacobian_rows, jacobian_pairs)
    return _collision_terms(robot, check, q, margin, aux, budgets, obstacle_clearance)


# --------------------------------------------------------------------------- reference path


def _robot_spheres_one(robot: Robot, q: Array, aux: Array, spheres: RobotSpheres):
    return sphere_centres(spheres, *fk_one(robot, q, aux)), spheres.radius


_robot_spheres = jax.jit(batched(_robot_spheres_one))


def robot_spheres(
    robot: Robot,
    spheres: RobotSpheres,
    q: Float[Array, "*batch N"],
    aux: Float[Array, "*batch A"] | None = None,
) -> tuple[Float[Array, "*batch S 3"], Float[Array, "*batch S"]]:
    """World centres and radii of the robot's collision spheres."""
    return _robot_spheres(robot, q, aux, spheres)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Clearances:
    """Every checked clearance of one configuration [m]; negative means penetration."""

    robot_scene: Float[Array, "S O"]
    """Robot sphere s against obstacle o (+inf where the pair is not checked)."""
    self_pairs: Float[Array, " P"]
    """The robot's checked sphere pairs (``RobotSpheres.self_pairs``)."""
    object_scene: Float[Array, "K O"]
    """Carried-object sphere against obstacle (empty when nothing is carried)."""
    object_robot: Float[Array, "K S"]
    """Carried-object sphere against robot sphere (+inf for the hand that holds it)."""

    def minimum(self) -> Array:
        """The smallest clearance of all."""
        parts = [jnp.min(x, initial=jnp.inf) for x in dataclasses.astuple(self)]
        return jnp.min(jnp.stack(parts))


def _reference_slots(spheres: RobotSpheres, model: SphereModel) -> np.ndarray:
    """Where each partner slot of ``model`` goes in the pairs of ``Clearances``, flat: the self
    pairs in ``spheres.self_pairs`` order, then carried sphere k against robot sphere s at
    ``P + k S + s``; padding slots point past the end (host-side)."""
    num_robot, num_self = spheres.radius.shape[0], spheres.self_pairs.shape[0]
    end = num_self + (model.radius.shape[0] - num_robot) * num_robot
    index = {tuple(sorted(map(int, p))): n for n, p in enumerate(np.asarray(spheres.self_pairs))}
    partner, valid = np.asarray(model.partner), np.asarray(model.partner_valid)
    needs_carry = np.asarray(model.partner_needs_carry)
    slots = np.full(partner.shape, end, np.int32)
    for s, k in zip(*np.nonzero(valid), strict=True):
        i, j = sorted((int(s), int(partner[s, k])))
        slots[s, k] = (
            num_self + (j - num_robot) * num_robot + i if needs_carry[s, k] else index[i, j]
        )
    return slots


@jax.jit
@batched
def _clearances(robot, q, aux, spheres, model, slots, obstacles) -> Clearances:
    checked = checked_distances(robot, check_everything(model, obstacles), q, aux)
    d, d_pair = checked.obstacle, checked.pair
    num_robot, num_self = spheres.radius.shape[0], spheres.self_pairs.shape[0]
    num_carried = model.radius.shape[0] - num_robot
    flat = jnp.full(num_self + num_carried * num_robot, jnp.inf, d_pair.dtype)
    flat = flat.at[slots].set(d_pair, mode="drop")
    return Clearances(
        robot_scene=d[:num_robot],
        self_pairs=flat[:num_self],
        object_scene=d[num_robot:],
        object_robot=flat[num_self:].reshape(num_carried, num_robot),
    )


def clearances(
    robot: Robot,
    spheres: RobotSpheres,
    q: Float[Array, "*batch N"],
    obstacles: Obstacles,
    carried: SphereSet | None = None,
    aux: Float[Array, "*batch A"] | None = None,
) -> Clearances:
    """Every checked clearance for configurations of any batch shape, by pair kind: the
    kernel's ``checked_distances`` with everything checked (``check_everything``)."""
    model = sphere_model(spheres, robot, carried)
    slots = jnp.asarray(_reference_slots(spheres, model))
    return _clearances(robot, q, aux, spheres, model, slots, obstacles)


def collision_residual_one(
    robot: Robot,
    check: CollisionCheck,
    q: Float[Array, " N"],
    margin: Array | float,
    aux: Array | None = None,
    smooth: bool = False,
) -> Float[Array, " R"]:
    """Hinge residual of every pair of one configuration, one flat vector [m]: of the kernel's
    ``checked_distances`` (sphere-obstacle pairs, then the partner slots; unchecked ones are
    zero; pass ``check_everything`` for the whole model). Its squared norm is the collision
    penalty, the summed squares of ``collision_rows``; all zero iff every checked pair is clear
    by ``margin``."""
    checked = checked_distances(robot, check, q, aux)
    c = jnp.concatenate([checked.obstacle.reshape(-1), checked.pair.reshape(-1)])
    c = jnp.where(jnp.isfinite(c), c, 1e3)  # unchecked pairs: far away, zero residual, finite grads
    return smooth_hinge(c, margin) if smooth else hinge(c, margin)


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
