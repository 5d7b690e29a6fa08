"""Fit collision spheres to the HSR's links and compute the self-collision pairs to check.

Writes ``models/hsr/spheres.json``:

- ``spheres``: ``{link, center (link frame, m), radius (m)}``, fitted by
  ``jaxplan.spheres.fit_spheres`` to each link's collision geoms in ``hsr.xml`` (surface samples
  of every geom covered; protrusion beyond the geometry bounded per link, see ``PROTRUSION``);
- ``self_collision_pairs``: link pairs checked for self-collision, computed as MoveIt's setup
  assistant does: all pairs of links with spheres, less adjacent links (parent and child), less
  the pairs the MJCF excludes, less pairs that never collide (and pairs that always collide)
  over ``--samples`` random configurations of every joint of the robot;
- ``self_collision_sphere_pairs``: the sphere pairs of those link pairs that came within
  ``SPHERE_PAIR_RANGE`` of each other in the samples (the others are never near: not checked);
- ``skip_planes`` (links not checked against planes: the base drives on the floor) and
  ``hand_links`` (links that hold a carried object: the one definition of the hand, read as
  ``jaxplan.collision.RobotSpheres.hand_links``);
- ``report``: per link the sphere count, coverage and protrusion; per candidate pair why it was
  kept or dropped, with its collision rate.

Reproducible: fixed seeds throughout (the same file on every run). Run from the repository root::

    python scripts/make_spheres.py              # about a minute on 2 cores
"""

from __future__ import annotations

import argparse
import itertools
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import jaxplan
from jaxplan.collision import sphere_pair_clearance
from jaxplan.kinematics import Robot, forward_kinematics
from jaxplan.results import write_json_atomic
from jaxplan.spheres import body_primitives, fit_spheres

# Largest protrusion of the spheres beyond the geometry, per link [m]. About 2 cm where it
# matters most (arm, hand: they work close to the table, the shelf and the object; the upper arm
# 1.2 cm, as many spheres, so that the folded arm of the start pose, close to the base column,
# stays clear of the base's spheres by the planner's margin); the large boxy links would need
# hundreds of spheres at 2 cm (box corners), so they get more, for about 100 spheres in all.
PROTRUSION = {
    "base_link": 0.05,
    "torso_lift_link": 0.06,
    "head_tilt_link": 0.09,
    "arm_lift_link": 0.06,
    "arm_flex_link": 0.012,
    "wrist_roll_link": 0.023,
}
DEFAULT_PROTRUSION = 0.02
SKIP_PLANES = ("base_link",)
# sphere pairs of checked link pairs that never come this close in the samples are not checked
SPHERE_PAIR_RANGE = 0.05
# the links around a held object (the wrist box ends where the palm begins)
HAND_LINKS = ("wrist_roll_link", "hand_palm_link", "hand_l_finger_link", "hand_r_finger_link")


def fit_links(model: mujoco.MjModel, robot: Robot) -> tuple[list[dict], dict]:
    spheres, report = [], {}
    for name in robot.body_names:
        prims = body_primitives(model, model.body(name).id)
        if not prims:
            continue
        protrusion = PROTRUSION.get(name, DEFAULT_PROTRUSION)
        fit = fit_spheres(
            prims, max_protrusion=protrusion, sample_spacing=0.012, grid_spacing=0.015
        )
        for c, r in zip(fit.centers, fit.radii, strict=True):
            spheres.append(
                {
                    "link": name,
                    "center": [round(float(x), 6) for x in c],
                    "radius": round(float(r), 6),
                }
            )
        report[name] = {
            "geoms": [p.name for p in prims],
            "spheres": len(fit.radii),
            "surface_samples": fit.num_samples,
            "coverage_gap_m": fit.coverage_gap,
            "max_protrusion_setting_m": protrusion,
            "protrusion_bound_m": round(fit.protrusion_bound, 6),
            "protrusion_sampled_m": round(fit.protrusion_sampled, 6),
        }
        print(
            f"  {name:22s} {len(fit.radii):3d} spheres, protrusion {fit.protrusion_sampled * 1e3:5.1f} mm"
        )
    return spheres, report


def random_joint_configurations(model: mujoco.MjModel, robot: Robot, count: int, seed: int):
    """Planning joints and auxiliary joints uniform in their ranges (base at the origin)."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.q_lower), robot.q_lower, 0.0)
    hi = np.where(np.isfinite(robot.q_upper), robot.q_upper, 0.0)
    q = rng.uniform(lo, hi, size=(count, robot.num_q))
    aux_range = np.array([model.joint(n).range for n in robot.aux_joint_names])
    aux = rng.uniform(aux_range[:, 0], aux_range[:, 1], size=(count, len(aux_range)))
    return q, aux


def candidate_pairs(model: mujoco.MjModel, robot: Robot, links: list[str]) -> dict:
    """Every link pair with its reason to be skipped, or None when it is a candidate."""
    excluded = set()
    for sig in model.exclude_signature:
        a, b = int(sig) >> 16, int(sig) & 0xFFFF
        excluded.add(frozenset((model.body(a).name, model.body(b).name)))
    out = {}
    for a, b in itertools.combinations(links, 2):
        ia, ib = robot.body_names.index(a), robot.body_names.index(b)
        if robot.body_parent[ib] == ia or robot.body_parent[ia] == ib:
            out[(a, b)] = "adjacent"
        elif frozenset((a, b)) in excluded:
            out[(a, b)] = "excluded in hsr.xml"
        else:
            out[(a, b)] = None
    return out


def collision_rates(
    robot: Robot, spheres: list[dict], pairs: list[tuple[str, str]], q, aux
) -> dict:
    """Fraction of configurations in which each link pair's spheres intersect."""
    link = np.array([robot.body_names.index(s["link"]) for s in spheres])
    center = jnp.asarray(np.array([s["center"] for s in spheres]))
    radius = jnp.asarray(np.array([s["radius"] for s in spheres]))
    index_pairs = [
        (
            np.flatnonzero(link == robot.body_names.index(a)),
            np.flatnonzero(link == robot.body_names.index(b)),
        )
        for a, b in pairs
    ]
    flat_i = np.concatenate([np.repeat(i, len(j)) for i, j in index_pairs])
    flat_j = np.concatenate([np.tile(j, len(i)) for i, j in index_pairs])
    owner = np.concatenate([np.full(len(i) * len(j), k) for k, (i, j) in enumerate(index_pairs)])

    @jax.jit
    def pair_hits(qb, ab):
        pos, rot = forward_kinematics(robot, qb, ab)
        world = pos[:, link] + jnp.einsum("nsij,sj->nsi", rot[:, link], center)
        d = sphere_pair_clearance(
            world[:, flat_i], radius[flat_i], world[:, flat_j], radius[flat_j]
        )
        hit = jax.vmap(lambda x: jax.ops.segment_min(x, owner, num_segments=len(pairs)) < 0.0)(d)
        return jnp.sum(hit, axis=0), jnp.min(d, axis=0)

    hits = np.zeros(len(pairs))
    closest = np.full(len(flat_i), np.inf)
    for start in range(0, len(q), 5000):
        h, m = pair_hits(q[start : start + 5000], aux[start : start + 5000])
        hits += np.asarray(h)
        closest = np.minimum(closest, np.asarray(m))
    rates = {pair: float(h / len(q)) for pair, h in zip(pairs, hits, strict=True)}
    return rates, (flat_i, flat_j, closest)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--samples", type=int, default=100_000, help="random configurations for the pair analysis"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(jaxplan.hsr_spheres()))
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)

    start = time.time()
    model = mujoco.MjModel.from_xml_path(str(jaxplan.hsr_xml()))
    bare = Robot.from_model(model)
    print("fitting spheres:")
    spheres, link_report = fit_links(model, bare)
    links = list(link_report)

    candidates = candidate_pairs(model, bare, links)
    to_test = [p for p, reason in candidates.items() if reason is None]
    q, aux = random_joint_configurations(model, bare, args.samples, args.seed)
    rates, (sphere_i, sphere_j, closest) = collision_rates(bare, spheres, to_test, q, aux)
    kept, pair_report = [], {}
    for pair, reason in candidates.items():
        rate = rates.get(pair)
        if reason is None:
            reason = (
                "never collides" if rate == 0.0 else "always collides" if rate == 1.0 else "checked"
            )
        if reason == "checked":
            kept.append(list(pair))
        pair_report[f"{pair[0]} / {pair[1]}"] = {"decision": reason, "collision_rate": rate}
    print(f"self-collision: {len(kept)} of {len(candidates)} link pairs checked")
    # within the checked link pairs, sphere pairs that never came within SPHERE_PAIR_RANGE
    kept_set = {tuple(p) for p in kept}
    link_of = [s["link"] for s in spheres]
    sphere_pairs = [
        [int(i), int(j)]
        for i, j, d in zip(sphere_i, sphere_j, closest, strict=True)
        if (link_of[i], link_of[j]) in kept_set and d < SPHERE_PAIR_RANGE
    ]
    print(f"  {len(sphere_pairs)} sphere pairs came within {SPHERE_PAIR_RANGE} m")

    payload = {
        "description": "Collision spheres of the HSR-B (link frames, metres) and the link pairs "
        "checked for self-collision. Generated by scripts/make_spheres.py; do not edit by hand.",
        "settings": {
            "protrusion_m": {n: PROTRUSION.get(n, DEFAULT_PROTRUSION) for n in links},
            "pair_samples": args.samples,
            "seed": args.seed,
        },
        "spheres": spheres,
        "self_collision_pairs": kept,
        "self_collision_sphere_pairs": sphere_pairs,
        "skip_planes": list(SKIP_PLANES),
        "hand_links": list(HAND_LINKS),
        "report": {
            "total_spheres": len(spheres),
            "links": link_report,
            "pairs": pair_report,
        },
    }
    write_json_atomic(args.out, payload)
    print(f"{len(spheres)} spheres -> {args.out} ({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
