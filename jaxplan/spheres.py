"""Fitting spheres to collision geometry (host-side, numpy + trimesh).

``fit_spheres`` covers the surface of a set of primitives (boxes, capsules, spheres: rounded
boxes) with spheres whose protrusion beyond the geometry is bounded:

1. sample every primitive's surface (trimesh, fixed seed: the same output on every run);
2. candidate centres on a grid inside the union, each with the largest radius that protrudes at
   most ``max_protrusion`` (radius = depth of the centre + max_protrusion);
3. greedy set cover: take the candidate that covers the most uncovered samples until all are
   covered, drop the spheres that later ones made redundant; then shrink each radius to the farthest sample it is responsible for, plus
   ``inflation``; then check on a denser, independent sample set and grow spheres where a
   point is missed (samples are discrete).

Used by ``scripts/make_spheres.py`` for the robot and by the planner for a grasped object.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import trimesh

from .collision import geom_as_rounded_box


@dataclasses.dataclass(frozen=True)
class Primitive:
    """A rounded box in some frame: box of half extents ``half`` grown by ``radius``."""

    half: np.ndarray
    """Half extents of the inner box, (3,) [m]."""
    radius: float
    """Rounding radius [m]."""
    pos: np.ndarray
    """Centre in the frame, (3,) [m]."""
    rot: np.ndarray
    """Orientation in the frame, (3, 3)."""
    name: str = ""
    """Name of the geom it comes from."""


@dataclasses.dataclass(frozen=True)
class FittedSpheres:
    """Spheres covering a set of primitives, and how well they do it."""

    centers: np.ndarray
    """(K, 3) centres in the primitives' frame [m]."""
    radii: np.ndarray
    """(K,) radii [m]."""
    coverage_gap: float
    """Largest distance of a surface sample outside every sphere [m] (0 when all covered)."""
    protrusion_bound: float
    """Largest radius minus depth of its centre: no sphere point is farther outside [m]."""
    protrusion_sampled: float
    """Largest distance outside the geometry of points sampled on the spheres [m]."""
    num_samples: int
    """Number of surface samples that were covered."""


def body_primitives(model: mujoco.MjModel, body: int) -> list[Primitive]:
    """The collidable geoms of a body as primitives in the body frame."""
    prims = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        half, radius = geom_as_rounded_box(model, g)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        prims.append(
            Primitive(
                half, radius, np.array(model.geom_pos[g]), rot.reshape(3, 3), model.geom(g).name
            )
        )
    return prims


def signed_distance(points: np.ndarray, prims: list[Primitive]) -> np.ndarray:
    """Signed distance to the union of primitives (exact outside, a bound inside) [m]."""
    out = np.full(len(points), np.inf)
    for p in prims:
        local = (points - p.pos) @ p.rot
        q = np.abs(local) - p.half
        d = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0) - p.radius
        out = np.minimum(out, d)
    return out


def _mesh(p: Primitive) -> trimesh.Trimesh:
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = p.rot, p.pos
    if p.radius == 0.0:
        return trimesh.creation.box(extents=2 * p.half, transform=transform)
    if np.count_nonzero(p.half) == 0:
        mesh = trimesh.creation.icosphere(subdivisions=4, radius=p.radius)
    elif p.half[0] == 0.0 and p.half[1] == 0.0:
        mesh = trimesh.creation.capsule(height=2 * p.half[2], radius=p.radius, count=[48, 48])
    else:
        raise ValueError(f"primitive {p.name!r}: only boxes, spheres and capsules are sampled")
    mesh.apply_transform(transform)
    return mesh


def surface_samples(prims: list[Primitive], spacing: float, seed: int = 0) -> np.ndarray:
    """Points on every primitive's surface, about one per ``spacing``^2, reproducibly. Curved
    surfaces are meshed finely and the samples pushed back onto the exact surface."""
    rng = np.random.default_rng(seed)
    chunks = []
    for p in prims:
        mesh = _mesh(p)
        count = max(64, int(np.ceil(mesh.area / spacing**2)))
        points, _ = trimesh.sample.sample_surface(mesh, count, seed=int(rng.integers(2**31)))
        if p.radius > 0.0:  # project onto the exact rounded surface
            local = (points - p.pos) @ p.rot
            core = np.clip(local, -p.half, p.half)
            direction = local - core
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            points = (core + p.radius * direction) @ p.rot.T + p.pos
        chunks.append(points)
    return np.concatenate(chunks)


def _fibonacci_sphere(count: int) -> np.ndarray:
    i = np.arange(count) + 0.5
    phi = np.arccos(1 - 2 * i / count)
    theta = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def fit_spheres(
    prims: list[Primitive],
    max_protrusion: float = 0.02,
    sample_spacing: float = 0.008,
    grid_spacing: float = 0.01,
    inflation: float = 0.001,
    seed: int = 0,
) -> FittedSpheres:
    """Cover the surface of ``prims`` with spheres protruding at most ``max_protrusion``."""
    samples = surface_samples(prims, sample_spacing, seed)
    lo = np.min([p.pos - np.abs(p.rot) @ (p.half + p.radius) for p in prims], axis=0)
    hi = np.max([p.pos + np.abs(p.rot) @ (p.half + p.radius) for p in prims], axis=0)
    axes = [np.arange(a, b + grid_spacing, grid_spacing) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    # centres inside the geometry, plus the primitives' own centre lines (thin parts)
    centres = [grid[signed_distance(grid, prims) < 0.0]]
    for p in prims:  # along each primitive's longest axis
        axis = np.zeros(3)
        axis[int(np.argmax(p.half))] = 1.0
        for t in np.linspace(-1.0, 1.0, 17):
            centres.append((p.pos + p.rot @ (p.half * axis * t))[None])
    candidates = np.unique(np.concatenate(centres).round(9), axis=0)
    depth = _union_depth(candidates, prims, samples, sample_spacing)
    keep = depth > 0.0
    candidates, depth = candidates[keep], depth[keep]
    # leave room for the growth of the final check (a fraction of the sample spacing)
    reach = depth + max(max_protrusion - 0.25 * sample_spacing, 0.5 * max_protrusion)

    covers = _coverage(candidates, reach, samples)
    uncovered = np.ones(len(samples), dtype=bool)
    gains = covers.sum(axis=1).astype(np.int64)
    chosen: list[int] = []
    while uncovered.any():
        best = int(np.argmax(gains))
        if gains[best] == 0:
            break
        chosen.append(best)
        newly = covers[best] & uncovered
        uncovered &= ~newly
        gains -= covers[:, newly].sum(axis=1)
    # drop spheres made redundant by later choices (smallest first)
    counts = covers[chosen].sum(axis=0)
    for k in sorted(chosen, key=lambda c: covers[c].sum()):
        if np.all(counts[covers[k]] >= 2):
            counts -= covers[k]
            chosen.remove(k)
    gap = 0.0
    if uncovered.any():  # cannot happen with centre-line candidates, but report it honestly
        d = np.linalg.norm(samples[uncovered, None] - candidates[chosen][None], axis=2)
        gap = float(np.min(d - reach[chosen], axis=1).max())

    centers = candidates[chosen]
    # each sample is charged to the chosen sphere with the most slack; radii shrink to fit
    dist = np.linalg.norm(samples[:, None, :] - centers[None, :, :], axis=2)
    slack = np.where(dist <= reach[chosen][None], reach[chosen][None] - dist, -np.inf)
    owner = np.argmax(slack, axis=1)
    radii = np.array(
        [
            dist[owner == k, k].max(initial=0.0) + inflation if np.any(owner == k) else 0.0
            for k in range(len(chosen))
        ]
    )
    radii = np.minimum(radii, reach[chosen] + inflation)
    # the samples are discrete: check on a denser, independent set and grow the sphere that
    # needs the least growth wherever a point is missed
    check = surface_samples(prims, sample_spacing / 2, seed + 1)
    for _ in range(10):
        dist = np.linalg.norm(check[:, None, :] - centers[None, :, :], axis=2)
        missed = np.all(dist > radii[None], axis=1)
        if not missed.any():
            break
        need = dist[missed] - radii[None]
        growth = np.full(len(radii), 0.0)
        np.maximum.at(growth, np.argmin(need, axis=1), need.min(axis=1) + inflation)
        radii = radii + growth
    used = radii > 0
    centers, radii, sphere_depth = centers[used], radii[used], depth[chosen][used]

    on_spheres = (
        centers[:, None, :] + radii[:, None, None] * _fibonacci_sphere(256)[None]
    ).reshape(-1, 3)
    return FittedSpheres(
        centers=centers,
        radii=radii,
        coverage_gap=max(gap, 0.0),
        protrusion_bound=float(np.max(radii - sphere_depth)),
        protrusion_sampled=float(np.max(signed_distance(on_spheres, prims), initial=0.0)),
        num_samples=len(samples),
    )


def _union_depth(
    points: np.ndarray, prims: list[Primitive], samples: np.ndarray, spacing: float
) -> np.ndarray:
    """Depth of points inside the union of primitives (negative outside). The max over single
    primitives is a lower bound; where primitives overlap (e.g. boxes forming an octagon) the
    union is deeper: the distance to the nearest sample of the union's outer surface, less the
    sampling spacing, is then used if larger."""
    bound = -signed_distance(points, prims)
    if len(prims) == 1:
        return bound
    outer = samples[signed_distance(samples, prims) >= -1e-6]  # not inside another primitive
    nearest = np.full(len(points), np.inf)
    for start in range(0, len(points), 2048):
        block = points[start : start + 2048]
        d2 = ((block[:, None, :] - outer[None, :, :]) ** 2).sum(axis=2)
        nearest[start : start + 2048] = np.sqrt(d2.min(axis=1))
    return np.where(bound > 0, np.maximum(bound, nearest - spacing), bound)


def _coverage(candidates: np.ndarray, reach: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """(C, M) booleans: candidate sphere c (radius reach[c]) contains sample m."""
    out = np.zeros((len(candidates), len(samples)), dtype=bool)
    step = max(1, int(2e7 // max(len(samples), 1)))
    for start in range(0, len(candidates), step):
        block = candidates[start : start + step]
        d2 = ((block[:, None, :] - samples[None, :, :]) ** 2).sum(axis=2)
        out[start : start + step] = d2 <= reach[start : start + step, None] ** 2
    return out
