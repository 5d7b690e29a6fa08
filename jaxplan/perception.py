"""Perception for pick-and-place: support planes, objects and the planning scene from depth frames.

``perceive(scene, seed)`` senses the scene with the head camera (``jaxplan.sensing``: the
simulator's part) and hands the depth frames to ``perceive_frames``, which sees nothing but the
frames and the robot's own kinematics (never the simulator's ground truth):

1. **Cloud.** Each frame's valid pixels become world points through the camera pose given by the
   robot's forward kinematics at the joint values of that frame; the frames are fused.
2. **Planes.** Sequential RANSAC (``ransac_plane``, hypotheses scored together as one matrix)
   finds the near-horizontal planes, largest first; each plane's inliers are split into connected
   patches (``Surface``), and each patch is seen from above (a support) or from below.
3. **Roles.** The floor is the upward surface at the height of the robot's base (the robot stands
   on it); the table is the largest other upward surface; the racks are the remaining upward
   surfaces of at least ``PerceptionConfig.rack_min_area`` outside the table's footprint (shelf
   boards), ordered by height; the top rack is the highest.
4. **Objects.** The points above the table top, inside its footprint, are clustered by radius
   connectivity (k-d tree). Each cluster gets an oriented box (``fit_object``) in its principal
   frame: the vertical axis is the table normal; the horizontal axes (the yaw) are those of the
   minimum-area rectangle of the points projected on the table (every visible face lies over the
   footprint, so a box seen from one side is not biased the way a plain PCA of its points is);
   each edge is the median of its side face's points where the camera sees that face (the
   extreme of noisy points is biased outwards), else the extent of the top face; the bottom is
   the table and the top the median height of the top face. A round footprint (hull area well
   below the rectangle's) gives a vertical capsule instead.
5. **Pick and place.** The object to pick is chosen by a rule that sees only the detections
   (``nearest_to_robot`` by default, ``matching_size`` for a known object model, or any callable);
   the place pose is the object upright in the middle of the top rack, the hand moving along the
   rack's short (depth) axis away from the robot, as the scene's place target is defined.
6. **Scene model.** ``Perception.obstacles`` holds the floor (a plane), the table (a box from the
   floor to its top), the racks (boards of ``rack_thickness`` below their top) and the objects
   (boxes or capsules) in the planner's ``Obstacles`` pytree; the pick object's entry is named
   ``pick_name`` (default: the scene's pick-object name, so the planner can exclude it as usual).

``task_from_perception(perception, scene)`` gives the planner's ``Task`` (obstacles, grasps,
carried object spheres, contact rule) from a perception; ``perceived_task(scene, seed)`` senses,
perceives and attaches the scene's true task for verification. Frames: world frame of the scene; units: metres, radians.

Limitations: only horizontal surfaces and the objects on the table are modelled; vertical
structure (the shelf's side panels and back, table legs) and what is never seen from the head
(the underside of the shelf's top, seen edge-on) are not obstacles of the perceived scene.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import jax.numpy as jnp
import mujoco
import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree

from .collision import Obstacles, SphereSet, obstacles_from_entries, rounded_box
from .contacts import ContactRules
from .errors import ConfigurationError, JaxplanError
from .grasps import grasp_candidates
from .kinematics import Robot, forward_kinematics
from .scene import Scene
from .sensing import (
    DEFAULT_VIEWS,
    DepthCamera,
    DepthFrame,
    NoiseModel,
    View,
    camera_pose,
    depth_to_points,
    sense,
)
from .spheres import Primitive, fit_spheres
from .task import Task, resolve_task

UP = np.array([0.0, 0.0, 1.0])
"""The world's vertical (the robot stands on a level floor)."""


class PerceptionError(JaxplanError, ValueError):
    """The depth frames do not show what the task needs (no valid depth, no table, no object)."""


@dataclasses.dataclass(frozen=True)
class PerceptionConfig:
    """Thresholds of the perception pipeline (host-side; metres, degrees)."""

    max_depth: float = 2.0
    """Points farther from their camera are ignored (the workspace; far floor is mostly noise)."""
    plane_threshold: float = 0.006
    """RANSAC inlier distance to a plane [m] (about 3 sigma of the sensor at 1.5 m)."""
    plane_max_tilt_deg: float = 3.0
    """Only planes whose normal is within this of the vertical are sought (supports are level)."""
    level_planes: bool = True
    """Make the planes found exactly horizontal (the robot's world is level; gravity is known)."""
    plane_min_points: int = 300
    """RANSAC stops when the best plane has fewer inliers."""
    max_planes: int = 16
    """At most this many planes."""
    ransac_patience: int = 3
    """RANSAC stops after this many rounds in a row without a plane of ``plane_min_points``."""
    ransac_hypotheses: int = 512
    """Plane hypotheses per RANSAC round (scored together)."""
    ransac_score_points: int = 8000
    """Random points the hypotheses are scored on (the winner is refined on all)."""
    ransac_neighbours: int = 48
    """A hypothesis is a point and two of its this-many nearest scoring points (local sampling)."""
    patch_cell: float = 0.03
    """Grid cell in which a plane's inliers are joined into patches (8-connected cells) [m]."""
    surface_min_coverage: float = 0.5
    """Smallest fraction of a patch's footprint rectangle its occupied cells must cover."""
    surface_min_points: int = 100
    """Smaller patches are dropped."""
    surface_min_area: float = 0.02
    """Patches of a smaller convex-hull area are dropped [m^2]."""
    rack_min_area: float = 0.05
    """Smallest area of a rack (a shelf board) [m^2]."""
    floor_tolerance: float = 0.03
    """The floor is the upward surface within this of the robot's base height [m]."""
    object_min_height: float = 0.01
    """Points less than this above the table belong to the table [m]."""
    object_max_height: float = 0.5
    """Points more than this above the table are not objects on it [m]."""
    table_margin: float = 0.01
    """Objects are sought within the table's footprint grown by this [m]."""
    cluster_radius: float = 0.02
    """Radius of the connectivity that groups object points [m]."""
    cluster_min_points: int = 40
    """Smaller clusters are noise, not objects."""
    cluster_min_size: float = 0.015
    """Clusters smaller than this in height or footprint are noise, not objects [m]."""
    footprint_trim: float = 0.005
    """Fraction of points ignored at each end of an object's footprint (outliers)."""
    top_band: float = 0.008
    """Points within this of an object's highest points are its top face [m]."""
    face_band: float = 0.008
    """Side points within this of a footprint edge belong to that edge's side face [m]."""
    face_min_points: int = 20
    """A side face with fewer points is not used to place its edge."""
    roundness_ratio: float = 0.88
    """A footprint whose hull fills less than this of its rectangle is round (a circle: 0.79)."""
    rack_thickness: float = 0.02
    """Thickness of a rack's board below its top (only the top is seen) [m]."""
    place_clearance: float = 0.001
    """Gap between the placed object's bottom and the rack [m]."""

    def __post_init__(self):
        positive = [f.name for f in dataclasses.fields(self) if getattr(self, f.name) <= 0]
        positive = [n for n in positive if n not in ("footprint_trim", "place_clearance")]
        if positive:
            raise ConfigurationError(f"perception settings must be positive: {', '.join(positive)}")
        if not 0 <= self.footprint_trim < 0.5:
            raise ConfigurationError(
                f"footprint_trim must be in [0, 0.5); got {self.footprint_trim}"
            )


@dataclasses.dataclass(frozen=True)
class Cloud:
    """A fused point cloud in the world frame."""

    points: np.ndarray
    """(N, 3) points [m]."""
    origins: np.ndarray
    """(N, 3) position of the camera that saw each point [m]."""
    view: np.ndarray
    """(N,) index of the frame each point comes from."""

    def __len__(self) -> int:
        return len(self.points)


@dataclasses.dataclass(frozen=True)
class Plane:
    """A plane ``normal . x = offset`` (world frame), normal pointing up."""

    normal: np.ndarray
    """(3,) unit normal."""
    offset: float
    """Signed distance of the plane from the origin along the normal [m]."""
    num_inliers: int

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of points above the plane [m]."""
        return points @ self.normal - self.offset


@dataclasses.dataclass(frozen=True)
class Surface:
    """A connected planar patch: its plane, footprint rectangle and role."""

    kind: str
    """``"floor"``, ``"table"``, ``"rack"`` or ``"other"``."""
    plane: Plane
    center: np.ndarray
    """(3,) centre of the footprint rectangle, on the plane [m]."""
    rot: np.ndarray
    """(3, 3) columns: the rectangle's long axis, its short axis, the plane normal."""
    half: np.ndarray
    """(2,) half extents of the rectangle along its long and short axes [m]."""
    area: float
    """Area of the convex hull of its points [m^2]."""
    num_points: int
    facing_up: bool
    """True when seen from above (a support), False when seen from below (an underside)."""

    @property
    def height(self) -> float:
        """Height of the footprint centre [m]."""
        return float(self.center[2])

    def contains_xy(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points' xy lie over the footprint grown by ``margin``."""
        local = (np.atleast_2d(xy)[:, :2] - self.center[:2]) @ self.rot[:2, :2]
        return np.all(np.abs(local) <= self.half + margin, axis=1)


@dataclasses.dataclass(frozen=True)
class DetectedObject:
    """An object found on the table, as an oriented box or a vertical capsule (world frame)."""

    center: np.ndarray
    """(3,) centre [m]."""
    rot: np.ndarray
    """(3, 3) columns: the short horizontal axis (pointing away from the robot), the long
    horizontal axis, the table normal."""
    half: np.ndarray
    """(3,) half extents along the columns of ``rot`` [m] (a capsule: radius, radius, half
    height)."""
    shape: str
    """``"box"`` or ``"capsule"`` (round footprint)."""
    num_points: int
    """Points of its cluster."""

    @property
    def yaw(self) -> float:
        """Angle of the first axis about the vertical, from world +x [rad]."""
        return float(np.arctan2(self.rot[1, 0], self.rot[0, 0]))


PickRule = Callable[[Sequence[DetectedObject], np.ndarray], int]
"""Chooses the object to pick: (detections, robot base xy) -> index."""


def nearest_to_robot(objects: Sequence[DetectedObject], robot_xy: np.ndarray) -> int:
    """The object whose centre is nearest the robot's base (horizontally)."""
    return int(np.argmin([np.linalg.norm(o.center[:2] - robot_xy) for o in objects]))


def matching_size(half_extents: Sequence[float]) -> PickRule:
    """A rule picking the object whose sorted half extents are closest to those of a known object
    model (e.g. the task names the object and its catalogue dimensions are known)."""
    target = np.sort(np.asarray(half_extents, dtype=np.float64))
    if target.shape != (3,) or np.any(target <= 0):
        raise ConfigurationError(f"half_extents must be 3 positive numbers; got {half_extents!r}")

    def rule(objects: Sequence[DetectedObject], robot_xy: np.ndarray) -> int:
        return int(np.argmin([np.linalg.norm(np.sort(o.half) - target) for o in objects]))

    return rule


def matching_scene_object(scene: Scene) -> PickRule:
    """``matching_size`` for the scene's pick object: the half extents of its box geom in the
    scene file, i.e. the catalogue dimensions of the object the task names (not its pose, which
    perception never reads)."""
    model = scene.model
    body = model.body(scene.pick_object).id
    boxes = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
    ]
    if len(boxes) != 1:
        raise ConfigurationError(
            f"pick object {scene.pick_object!r} must be one box geom to match its size; "
            f"it has {len(boxes)}"
        )
    return matching_size(model.geom_size[boxes[0]])


@dataclasses.dataclass(frozen=True)
class Perception:
    """What the robot knows of the scene after looking at it."""

    cloud: Cloud
    floor: Surface | None
    """The floor (None if not seen)."""
    table: Surface
    racks: tuple[Surface, ...]
    """Shelf racks, lowest first (empty if no shelf was seen)."""
    surfaces: tuple[Surface, ...]
    """Every planar patch found, the ones above included."""
    objects: tuple[DetectedObject, ...]
    """Objects on the table."""
    pick_index: int
    """Index into ``objects`` of the object to pick (chosen by the pick rule)."""
    pick_name: str
    """Name of the pick object's entry in ``obstacles``."""
    place_pos: np.ndarray | None
    """(3,) where the pick object's centre goes: the middle of the top rack [m]; None if no rack."""
    place_rot: np.ndarray | None
    """(3, 3) place frame: +x into the rack (away from the robot), +z up; None if no rack."""
    obstacles: Obstacles
    """The perceived scene in the planner's obstacle pytree."""
    robot_xy: np.ndarray
    """(2,) the robot's base position when it looked [m]."""

    @property
    def pick(self) -> DetectedObject:
        return self.objects[self.pick_index]

    @property
    def top_rack(self) -> Surface | None:
        return self.racks[-1] if self.racks else None


# --------------------------------------------------------------------------- cloud


def fuse_frames(frames: Sequence[DepthFrame], robot: Robot, max_depth: float = np.inf) -> Cloud:
    """World points of every frame, the camera pose of each from the robot's kinematics. Points
    farther than ``max_depth`` from their camera are dropped. Raises ``PerceptionError`` when
    there is nothing to perceive (no frame, or no finite depth at all)."""
    if not frames:
        raise PerceptionError("no depth frame to perceive from: pass at least one frame")
    points, origins, view = [], [], []
    for i, frame in enumerate(frames):
        depth = np.asarray(frame.depth, dtype=np.float64)
        if depth.size == 0:
            raise PerceptionError(f"depth image of view {frame.view.name!r} is empty (size 0)")
        depth = np.where(depth <= max_depth, depth, np.nan)
        pos, rot = camera_pose(robot, frame.mount, frame.q, frame.aux)
        p = depth_to_points(depth, frame.intrinsics, pos, rot)
        points.append(p)
        origins.append(np.broadcast_to(pos, p.shape))
        view.append(np.full(len(p), i))
    cloud = Cloud(np.concatenate(points), np.concatenate(origins), np.concatenate(view))
    if len(cloud) == 0:
        raise PerceptionError(
            f"the {len(frames)} depth image(s) hold no valid depth (all NaN, non-positive or "
            f"beyond {max_depth} m): the camera sees nothing to perceive"
        )
    return cloud


# --------------------------------------------------------------------------- planes


def ransac_plane(
    points: np.ndarray,
    rng: np.random.Generator,
    *,
    threshold: float,
    hypotheses: int = 256,
    score_points: int = 8000,
    neighbours: int = 48,
    max_tilt_deg: float = 90.0,
    level: bool = False,
    active: np.ndarray | None = None,
) -> tuple[Plane, np.ndarray] | None:
    """The plane with the most inliers (within ``threshold``) among ``hypotheses`` random ones,
    refined by least squares on its inliers; None if no hypothesis is valid.

    The hypotheses are drawn and scored on a random subset of ``score_points`` points: each is a
    random point and two of its ``neighbours`` nearest points in the subset (local sampling
    finds small planes among big ones), and all are scored at once, as one (hypotheses x
    score_points) residual matrix. Only planes whose normal is within ``max_tilt_deg`` of the
    vertical are kept. With ``level``, the refined plane is made horizontal at the median height
    of its inliers (robust to the fringe of walls and edges that a tilt would fit at grazing
    views). ``active`` (N,) restricts the search to some of the points. Returns the plane and
    the mask of its inliers among the active points."""
    active = np.ones(len(points), dtype=bool) if active is None else active
    pool = np.flatnonzero(active)
    if len(pool) < 3:
        return None
    sample = points[rng.choice(pool, size=min(score_points, len(pool)), replace=False)]
    seeds = rng.integers(0, len(sample), hypotheses)
    k = min(neighbours + 1, len(sample))
    _, near = cKDTree(sample).query(sample[seeds], k=k)  # the seed first, then its neighbours
    pair = near[np.arange(hypotheses)[:, None], rng.integers(1, k, (hypotheses, 2))]
    p0, p1, p2 = sample[seeds], sample[pair[:, 0]], sample[pair[:, 1]]
    normals = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(normals, axis=1)
    normals = normals / np.maximum(norm, 1e-300)[:, None]
    normals *= np.where(normals[:, 2] < 0, -1.0, 1.0)[:, None]
    valid = (norm > 1e-6) & (normals[:, 2] >= np.cos(np.deg2rad(max_tilt_deg)))
    if not valid.any():
        return None
    normals, p0 = normals[valid], p0[valid]
    offsets = np.sum(normals * p0, axis=1)
    residuals = sample.astype(np.float32) @ normals.T.astype(np.float32) - offsets.astype(
        np.float32
    )
    scores = np.count_nonzero(np.abs(residuals) < threshold, axis=0)
    best = int(np.argmax(scores))
    normal, offset = normals[best], float(offsets[best])
    candidates = points[pool]
    inliers = np.abs(candidates @ normal - offset) < threshold
    for _ in range(2):  # least-squares refinement on the inliers
        if np.count_nonzero(inliers) < 3:
            break
        centroid = candidates[inliers].mean(axis=0)
        _, _, vt = np.linalg.svd(candidates[inliers] - centroid, full_matrices=False)
        normal = vt[2] * (1.0 if vt[2, 2] >= 0 else -1.0)
        offset = float(normal @ centroid)
        inliers = np.abs(candidates @ normal - offset) < threshold
    if normal[2] < np.cos(np.deg2rad(max_tilt_deg)):
        return None
    if level and np.any(inliers):
        normal = UP.copy()
        offset = float(np.median(candidates[inliers, 2]))
        inliers = np.abs(candidates[:, 2] - offset) < threshold
    mask = np.zeros(len(points), dtype=bool)
    mask[pool[inliers]] = True
    return Plane(normal=normal, offset=offset, num_inliers=int(inliers.sum())), mask


def segment_planes(
    cloud: Cloud, rng: np.random.Generator, config: PerceptionConfig
) -> list[tuple[Plane, np.ndarray]]:
    """Near-horizontal planes of the cloud, largest first (sequential RANSAC): each plane's
    inlier indices into the cloud. Points within twice the threshold of a found plane are taken
    out before the next round, so that its noisy fringe is not found again."""
    active = np.ones(len(cloud), dtype=bool)
    planes = []
    misses = 0
    while len(planes) < config.max_planes and misses < config.ransac_patience:
        if np.count_nonzero(active) < config.plane_min_points:
            break
        found = ransac_plane(
            cloud.points,
            rng,
            threshold=config.plane_threshold,
            hypotheses=config.ransac_hypotheses,
            score_points=config.ransac_score_points,
            neighbours=config.ransac_neighbours,
            max_tilt_deg=config.plane_max_tilt_deg,
            level=config.level_planes,
            active=active,
        )
        if found is None or found[0].num_inliers < config.plane_min_points:
            misses += 1
            continue
        misses = 0
        plane, inliers = found
        planes.append((plane, np.flatnonzero(inliers)))
        active &= np.abs(plane.distance(cloud.points)) >= 2 * config.plane_threshold
    return planes


def radius_clusters(points: np.ndarray, radius: float) -> list[np.ndarray]:
    """Connected components of the graph linking points closer than ``radius`` (k-d tree),
    largest first, as index arrays."""
    if len(points) == 0:
        return []
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix(
        (np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
        shape=(len(points), len(points)),
    )
    count, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(labels, minlength=count))[:-1])
    return sorted(groups, key=len, reverse=True)


def _hull_area(xy: np.ndarray) -> float:
    try:
        return float(ConvexHull(xy).volume) if len(xy) >= 3 else 0.0
    except QhullError:  # collinear points
        return 0.0


def min_area_rectangle(
    xy: np.ndarray, trim: float = 0.0, step_deg: float = 1.0, fine_step_deg: float = 0.05
) -> tuple[np.ndarray, float, np.ndarray]:
    """Smallest-area rectangle around 2-D points: centre (2,), angle of its first axis [rad, near
    [0, pi/2)] and half extents (2,) along its first and second axes. ``trim`` ignores that
    fraction of the points at each end of each axis (robust to outliers). All angles of a coarse
    grid, then of a fine grid around the best, are evaluated at once."""
    mean = xy.mean(axis=0)
    centred = xy - mean

    def rectangles(angles: np.ndarray):
        axes = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (A, 2)
        u = axes @ centred.T  # (A, N)
        v = np.stack([-axes[:, 1], axes[:, 0]], axis=-1) @ centred.T
        lo = np.stack([np.quantile(u, trim, axis=1), np.quantile(v, trim, axis=1)], -1)
        hi = np.stack([np.quantile(u, 1 - trim, axis=1), np.quantile(v, 1 - trim, axis=1)], -1)
        return lo, hi, np.prod(hi - lo, axis=1)

    coarse = np.deg2rad(np.arange(0.0, 90.0, step_deg))
    best = coarse[int(np.argmin(rectangles(coarse)[2]))]
    fine = best + np.deg2rad(np.arange(-step_deg, step_deg + 1e-9, fine_step_deg))
    lo, hi, area = rectangles(fine)
    i = int(np.argmin(area))
    c, s = np.cos(fine[i]), np.sin(fine[i])
    mid = 0.5 * (lo[i] + hi[i])
    centre = mean + mid[0] * np.array([c, s]) + mid[1] * np.array([-s, c])
    return centre, float(fine[i]), 0.5 * (hi[i] - lo[i])


def _plane_basis(normal: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal in-plane axes: world x projected on the plane, then normal x it."""
    e1 = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(normal, e1)])


def raster_patches(xy: np.ndarray, cell: float) -> tuple[list[np.ndarray], list[int]]:
    """Connected patches of 2-D points on a grid of ``cell`` (8-connected occupied cells),
    largest first: the point indices of each and its number of occupied cells."""
    ij = np.floor((xy - xy.min(axis=0)) / cell).astype(np.int64)
    grid = np.zeros(ij.max(axis=0) + 1, dtype=bool)
    grid[ij[:, 0], ij[:, 1]] = True
    labels, count = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    point_label = labels[ij[:, 0], ij[:, 1]] - 1
    cells = np.bincount(labels[grid] - 1, minlength=count)
    order = np.argsort(point_label, kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(point_label, minlength=count))[:-1])
    ranked = sorted(range(count), key=lambda c: len(groups[c]), reverse=True)
    return [groups[c] for c in ranked], [int(cells[c]) for c in ranked]


def plane_surfaces(
    cloud: Cloud, plane: Plane, inliers: np.ndarray, config: PerceptionConfig
) -> list[Surface]:
    """The connected patches of one plane's inliers that are large and solid enough (at least
    ``surface_min_coverage`` of their footprint rectangle covered: a tilted plane cutting walls
    gives thin bands, not a surface), unclassified."""
    basis = _plane_basis(plane.normal)
    xy_all = (cloud.points[inliers] - plane.offset * plane.normal) @ basis
    surfaces = []
    groups, cells = raster_patches(xy_all, config.patch_cell)
    for group, occupied in zip(groups, cells, strict=True):
        if len(group) < config.surface_min_points:
            break  # groups come largest first
        xy = xy_all[group]
        try:
            hull = ConvexHull(xy)
        except QhullError:  # collinear points
            continue
        area = float(hull.volume)
        centre2, angle, half = min_area_rectangle(xy[hull.vertices], step_deg=2.0)
        rect_area = 4 * half[0] * half[1]
        coverage = occupied * config.patch_cell**2 / max(rect_area, config.patch_cell**2)
        if area < config.surface_min_area or coverage < config.surface_min_coverage:
            continue
        axes2 = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        if half[1] > half[0]:  # long axis first, keeping the frame right-handed
            axes2, half = axes2[:, ::-1] * np.array([1.0, -1.0]), half[::-1]
        rot = np.column_stack([basis @ axes2[:, 0], basis @ axes2[:, 1], plane.normal])
        idx = inliers[group]
        facing_up = bool(np.mean(cloud.origins[idx] @ plane.normal > plane.offset) > 0.5)
        surfaces.append(
            Surface(
                kind="other",
                plane=plane,
                center=plane.offset * plane.normal + basis @ centre2,
                rot=rot,
                half=np.asarray(half, dtype=np.float64),
                area=area,
                num_points=len(idx),
                facing_up=facing_up,
            )
        )
    return surfaces


def classify_surfaces(
    surfaces: Sequence[Surface], floor_height: float, config: PerceptionConfig
) -> tuple[Surface | None, Surface, tuple[Surface, ...], tuple[Surface, ...]]:
    """Floor, table, racks (lowest first) and all surfaces with their roles (see the module
    docstring). Raises ``PerceptionError`` when no table is found."""
    up = [s for s in surfaces if s.facing_up]
    floors = [s for s in up if abs(s.height - floor_height) <= config.floor_tolerance]
    floor = max(floors, key=lambda s: s.area) if floors else None
    supports = [
        s for s in up if s is not floor and s.height > floor_height + config.floor_tolerance
    ]
    if not supports:
        raise PerceptionError(
            "no table found: no horizontal surface seen from above other than the floor "
            f"(found {len(surfaces)} planar patch(es)); aim a view at the table"
        )
    table = max(supports, key=lambda s: s.area)
    racks = sorted(
        (
            s
            for s in supports
            if s is not table
            and s.area >= config.rack_min_area
            and not table.contains_xy(s.center[None], margin=0.0)[0]
        ),
        key=lambda s: s.height,
    )
    kind = {id(table): "table", **{id(r): "rack" for r in racks}}
    if floor is not None:
        kind[id(floor)] = "floor"
    labelled = {id(s): dataclasses.replace(s, kind=kind.get(id(s), "other")) for s in surfaces}
    return (
        labelled[id(floor)] if floor is not None else None,
        labelled[id(table)],
        tuple(labelled[id(r)] for r in racks),
        tuple(labelled[id(s)] for s in surfaces),
    )


# --------------------------------------------------------------------------- objects


def object_points(cloud: Cloud, table: Surface, config: PerceptionConfig) -> np.ndarray:
    """Indices of the points above the table top and over its footprint (the objects on it)."""
    height = table.plane.distance(cloud.points)
    above = (height > config.object_min_height) & (height < config.object_max_height)
    idx = np.flatnonzero(above)
    return idx[table.contains_xy(cloud.points[idx], margin=config.table_margin)]


def box_edges(
    uv: np.ndarray,
    is_side: np.ndarray,
    camera_uv: np.ndarray,
    trim: float,
    face_band: float,
    face_min_points: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper edges (2,) each of a box footprint along the axes of ``uv`` (points in
    the footprint's frame; ``camera_uv``, the camera's position in it).

    An edge whose side face the camera sees (the camera is outside the face's plane) and that
    has at least ``face_min_points`` side points is the median of the side points near it: the
    sensor's noise spreads a face's points to both sides of it, so their extreme is biased
    outwards and their median is not. Any other edge is the (trimmed) extreme of the top face's
    points, which the camera sees whole."""
    top = uv[~is_side] if np.count_nonzero(~is_side) >= 3 else uv
    edges = np.stack([np.quantile(top, trim, axis=0), np.quantile(top, 1 - trim, axis=0)])
    side = uv[is_side]
    for k in range(2):
        for end, sign in ((0, -1.0), (1, 1.0)):
            if sign * camera_uv[k] <= sign * edges[end, k]:
                continue  # the camera is inside this face's plane: the face is not seen
            edge = edges[end, k]
            for _ in range(3):  # median of the side points near the edge, re-centred
                near = side[np.abs(side[:, k] - edge) < face_band, k]
                if len(near) < face_min_points:
                    break
                edge = float(np.median(near))
            else:
                edges[end, k] = edge
    return edges[0], edges[1]


def fit_object(
    points: np.ndarray,
    camera: np.ndarray,
    table: Plane,
    robot_xy: np.ndarray,
    config: PerceptionConfig,
) -> DetectedObject | None:
    """An oriented box (or vertical capsule) for one cluster of points standing on ``table``;
    None when the cluster is too small to be an object. ``camera`` (3,) is where it was seen
    from (the mean camera position of its points). The yaw is that of the minimum-area rectangle
    of the points projected on the table; the edges come from the visible side faces
    (``box_edges``); the bottom is the table, the top the median height of the top face."""
    normal = table.normal
    basis = _plane_basis(normal)
    height = table.distance(points)
    xy = (points - table.offset * normal) @ basis
    top_guess = np.quantile(height, 0.995)
    is_side = height < top_guess - config.top_band
    top = float(np.median(height[~is_side]))
    centre2, angle, half2 = min_area_rectangle(xy, trim=config.footprint_trim)
    if top < config.cluster_min_size or 2 * half2.max() < config.cluster_min_size:
        return None
    round_ = _hull_area(xy) < config.roundness_ratio * 4 * half2[0] * half2[1]
    axes2 = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    if not round_:  # a box: its edges from the visible faces
        camera_uv = ((camera - table.offset * normal) @ basis) @ axes2
        lo, hi = box_edges(
            xy @ axes2,
            is_side,
            camera_uv,
            config.footprint_trim,
            config.face_band,
            config.face_min_points,
        )
        centre2, half2 = axes2 @ (0.5 * (lo + hi)), 0.5 * (hi - lo)
    if half2[0] > half2[1]:  # short axis first
        axes2, half2 = axes2[:, ::-1], half2[::-1]
    short_axis = basis @ axes2[:, 0]
    base = table.offset * normal + basis @ centre2
    if short_axis[:2] @ (base[:2] - robot_xy) < 0:  # point away from the robot
        short_axis = -short_axis
    rot = np.column_stack([short_axis, np.cross(normal, short_axis), normal])
    if round_:  # a vertical cylinder: the footprint's square gives centre and radius
        half = np.array([np.mean(half2), np.mean(half2), 0.5 * top])
    else:
        half = np.array([half2[0], half2[1], 0.5 * top])
    return DetectedObject(
        center=base + 0.5 * top * normal,
        rot=rot,
        half=half,
        shape="capsule" if round_ else "box",
        num_points=len(points),
    )


def detect_objects(
    cloud: Cloud, table: Surface, robot_xy: np.ndarray, config: PerceptionConfig
) -> tuple[DetectedObject, ...]:
    """Every object on the table (clusters of the points above it), nearest the robot first."""
    idx = object_points(cloud, table, config)
    objects = []
    for group in radius_clusters(cloud.points[idx], config.cluster_radius):
        if len(group) < config.cluster_min_points:
            break
        members = idx[group]
        camera = cloud.origins[members].mean(axis=0)
        fitted = fit_object(cloud.points[members], camera, table.plane, robot_xy, config)
        if fitted is not None:
            objects.append(fitted)
    return tuple(sorted(objects, key=lambda o: float(np.linalg.norm(o.center[:2] - robot_xy))))


# --------------------------------------------------------------------------- scene model


def place_pose(
    rack: Surface, object_half_height: float, robot_xy: np.ndarray, clearance: float = 0.001
) -> tuple[np.ndarray, np.ndarray]:
    """The pick object's centre pose upright in the middle of a rack: (3,) position and (3, 3)
    rotation with +x along the rack's short (depth) axis, away from the robot, +z up."""
    into = rack.rot[:, 1].copy()
    if into[:2] @ (rack.center[:2] - robot_xy) < 0:
        into = -into
    normal = rack.plane.normal
    rot = np.column_stack([into, np.cross(normal, into), normal])
    return rack.center + (object_half_height + clearance) * normal, rot


def scene_obstacles(
    floor: Surface | None,
    table: Surface,
    racks: Sequence[Surface],
    objects: Sequence[DetectedObject],
    pick_index: int,
    pick_name: str,
    floor_height: float,
    rack_thickness: float,
) -> Obstacles:
    """The perceived scene as planner obstacles: ``floor`` (a plane), ``table`` (a box from the
    floor up to its top: what is under the top is not seen, so it counts as occupied),
    ``rack_<i>`` (boards of ``rack_thickness``, lowest first) and the objects (``pick_name`` for
    the pick object, ``object_<i>`` for the others)."""
    entries = []
    if floor is not None:
        entry = rounded_box(np.zeros(3), 0.0, floor.center, floor.rot, "floor", "floor")
        entry["is_plane"] = True
        entries.append(entry)
    depth = max(table.height - floor_height, rack_thickness)
    entries.append(
        rounded_box(
            np.append(table.half, 0.5 * depth),
            0.0,
            table.center - 0.5 * depth * table.rot[:, 2],
            table.rot,
            "table",
            "table",
        )
    )
    for i, rack in enumerate(racks):
        name = f"rack_{i}"
        entries.append(
            rounded_box(
                np.append(rack.half, 0.5 * rack_thickness),
                0.0,
                rack.center - 0.5 * rack_thickness * rack.rot[:, 2],
                rack.rot,
                name,
                name,
            )
        )
    for i, obj in enumerate(objects):
        name = pick_name if i == pick_index else f"object_{i}"
        if obj.shape == "capsule":
            half, radius = np.array([0.0, 0.0, obj.half[2]]), float(obj.half[0])
        else:
            half, radius = obj.half, 0.0
        entries.append(rounded_box(half, radius, obj.center, obj.rot, name, name))
    return obstacles_from_entries(entries)


# --------------------------------------------------------------------------- entry points


def perceive_frames(
    frames: Sequence[DepthFrame],
    robot: Robot,
    *,
    seed: int = 0,
    pick_rule: PickRule = nearest_to_robot,
    pick_name: str = "pick_object",
    config: PerceptionConfig | None = None,
) -> Perception:
    """Perception from depth frames and the robot's kinematics alone (no ground truth): see the
    module docstring. ``seed`` drives RANSAC; ``pick_rule`` chooses the object to pick.

    Raises ``PerceptionError`` for frames without valid depth, when no table is seen or when
    nothing stands on the table."""
    config = PerceptionConfig() if config is None else config
    cloud = fuse_frames(frames, robot, config.max_depth)
    q0 = np.asarray(frames[0].q, dtype=np.float64)
    base_pos, _ = forward_kinematics(robot, q0, np.asarray(frames[0].aux, dtype=np.float64))
    base = np.asarray(base_pos[0])
    robot_xy, floor_height = base[:2], float(base[2])
    rng = np.random.default_rng(seed)
    surfaces = [
        s
        for plane, inliers in segment_planes(cloud, rng, config)
        for s in plane_surfaces(cloud, plane, inliers, config)
    ]
    floor, table, racks, surfaces = classify_surfaces(surfaces, floor_height, config)
    objects = detect_objects(cloud, table, robot_xy, config)
    if not objects:
        raise PerceptionError(
            f"no object on the table: no cluster of at least {config.cluster_min_points} points "
            f"stands {config.object_min_height}-{config.object_max_height} m above the table top "
            f"at {table.height:.3f} m"
        )
    pick_index = int(pick_rule(objects, robot_xy))
    if not 0 <= pick_index < len(objects):
        raise ConfigurationError(
            f"pick rule returned {pick_index}; valid: 0..{len(objects) - 1} ({len(objects)} objects)"
        )
    place_pos = place_rot = None
    if racks:
        place_pos, place_rot = place_pose(
            racks[-1], objects[pick_index].half[2], robot_xy, config.place_clearance
        )
    obstacles = scene_obstacles(
        floor, table, racks, objects, pick_index, pick_name, floor_height, config.rack_thickness
    )
    return Perception(
        cloud=cloud,
        floor=floor,
        table=table,
        racks=racks,
        surfaces=surfaces,
        objects=objects,
        pick_index=pick_index,
        pick_name=pick_name,
        place_pos=place_pos,
        place_rot=place_rot,
        obstacles=obstacles,
        robot_xy=robot_xy,
    )


def perceive(
    scene: Scene,
    seed: int = 0,
    *,
    noise: NoiseModel | None = None,
    views: tuple[View, ...] = DEFAULT_VIEWS,
    camera: DepthCamera | None = None,
    qpos: np.ndarray | None = None,
    pick_rule: PickRule = nearest_to_robot,
    pick_name: str | None = None,
    config: PerceptionConfig | None = None,
) -> Perception:
    """Look at the scene (``jaxplan.sensing.sense``: the robot turns its head to each of
    ``views``, noise from ``seed``) and perceive it (``perceive_frames``). ``qpos`` is the state
    looked at (default: the start state); ``pick_name`` names the pick object's obstacle entry
    (default: the scene's pick-object name, so that the planner excludes it as usual)."""
    frames = sense(scene, seed, views=views, noise=noise, camera=camera, qpos=qpos)
    return perceive_frames(
        frames,
        scene.robot,
        seed=seed,
        pick_rule=pick_rule,
        pick_name=scene.pick_object if pick_name is None else pick_name,
        config=config,
    )


def task_from_perception(
    perception: Perception, scene: Scene, max_protrusion: float = 0.02
) -> Task:
    """The planner's task from a perception alone: obstacles, the pick box, the place pose, the
    grasps (``grasps.grasp_candidates``), spheres covering the perceived box (``max_protrusion``
    [m]) and the contact rule (the table and the top rack as supports; the hand links of the
    scene's robot). Raises ``PerceptionError`` when no rack was seen."""
    if perception.place_pos is None or perception.place_rot is None:
        raise PerceptionError(
            "no shelf rack was seen, so there is no place pose: add a view of the shelf"
        )
    obj = perception.pick
    half = obj.half.copy()
    grasps = grasp_candidates(
        obj.center, obj.rot, half, perception.robot_xy, perception.place_pos, perception.place_rot
    )
    fit = fit_spheres(
        [
            Primitive(
                half=half, radius=0.0, pos=np.zeros(3), rot=np.eye(3), name=perception.pick_name
            )
        ],
        max_protrusion=max_protrusion,
        sample_spacing=0.005,
        grid_spacing=0.005,
    )
    return Task(
        scene=scene,
        obstacles=perception.obstacles,
        grasps=tuple(grasps),
        object_spheres=SphereSet(center=jnp.asarray(fit.centers), radius=jnp.asarray(fit.radii)),
        contacts=ContactRules(
            pick_object=perception.pick_name,
            pick_support="table",
            place_support=f"rack_{len(perception.racks) - 1}",
            hand_links=scene.spheres.hand_links,
        ),
        object_pos=obj.center.copy(),
        object_rot=obj.rot.copy(),
        object_half=half,
        place_pos=perception.place_pos.copy(),
        place_rot=perception.place_rot.copy(),
    )


def perceived_task(scene: Scene, seed: int = 0) -> Task:
    """The task as the robot's head camera sees it: obstacles, grasps and supports from a noisy
    depth point cloud (noise from ``seed``), nothing from the scene file's poses, with the
    scene's true task attached (``Task.truth``: verification and simulation run on the real
    geometry). The pick object is recognised by its size (the scene file's box dimensions:
    which object to fetch is the user's instruction, not a pose)."""
    seen = perceive(scene, seed, pick_rule=matching_scene_object(scene))
    return dataclasses.replace(task_from_perception(seen, scene), truth=resolve_task(scene))
