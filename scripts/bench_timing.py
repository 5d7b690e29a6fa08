"""Benchmark the time parameterisation against toppra: durations, limits and speed on the CPU.

For HSR-like pick-and-place waypoints and random in-limit waypoints, ``jaxplan.timing`` and toppra
(``TOPPRA`` with ``ParametrizeConstAccel``, 200 grid points per segment) time the same natural
cubic spline under the HSR planner limits. Reported per path: the duration ratio jaxplan / toppra
(goal: at most 1.10) and the largest velocity and acceleration over their limits when jaxplan's
trajectory is sampled at 1 kHz (goal: at most 1). Speed: warm batched ``time_parameterize`` calls
for several batch sizes (median and p95 seconds per call) against toppra's per-path time.

Run from the repository root::

    python scripts/bench_timing.py            # results/bench_timing.json
    python scripts/bench_timing.py --quick    # seconds; results/bench_timing_quick.json
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time
from pathlib import Path

import jax
import numpy as np
import toppra as ta

import jaxplan
from jaxplan import timing
from jaxplan.benchmarking import HSR_EXAMPLE_PATHS, time_calls
from jaxplan.results import run_metadata, write_json_atomic

jax.config.update("jax_enable_x64", True)
logging.getLogger("toppra").setLevel(logging.WARNING)

GOAL_RATIO = 1.10
TOPPRA_POINTS_PER_SEGMENT = 200


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-random", type=int, default=20, help="random paths per size")
    parser.add_argument("--waypoints", type=int, nargs="+", default=[5, 9])
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    parser.add_argument("--points-per-segment", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="few paths and batches")
    args = parser.parse_args()
    if args.quick:
        args.num_random, args.waypoints, args.batch_sizes, args.repeats = 3, [5], [1, 16], 3
    if args.out is None:
        args.out = Path("results") / (
            "bench_timing_quick.json" if args.quick else "bench_timing.json"
        )
    return args


def random_paths(robot: jaxplan.Robot, count: int, num_waypoints: int, seed: int) -> np.ndarray:
    """Waypoints uniform in the joint limits; base within 1 m and yaw within pi of the origin."""
    return jaxplan.sample_configurations(
        robot, (count, num_waypoints), seed, (-1.0, 1.0), (-1.0, 1.0)
    )


def toppra_duration(waypoints: np.ndarray, vlim: np.ndarray, alim: np.ndarray) -> float:
    knots = np.arange(len(waypoints), dtype=float)
    instance = ta.algorithm.TOPPRA(
        [
            ta.constraint.JointVelocityConstraint(np.stack([-vlim, vlim], axis=1)),
            ta.constraint.JointAccelerationConstraint(np.stack([-alim, alim], axis=1)),
        ],
        ta.SplineInterpolator(knots, waypoints, bc_type="natural"),
        gridpoints=np.linspace(0.0, knots[-1], TOPPRA_POINTS_PER_SEGMENT * int(knots[-1]) + 1),
        parametrizer="ParametrizeConstAccel",
    )
    return float(instance.compute_trajectory(0.0, 0.0).duration)


def compare(robot, named: dict[str, np.ndarray], args) -> list[dict]:
    """Duration ratio and 1 kHz limit usage of each path (paths of one size share one call)."""
    vlim, alim = np.asarray(robot.velocity_limit), np.asarray(robot.acceleration_limit)
    names, batch = list(named), np.stack(list(named.values()))
    timed = timing.time_parameterize(robot, batch, points_per_segment=args.points_per_segment)
    samples = timing.sample_trajectory(timed, rate=1000.0)
    qd, qdd = np.asarray(samples.qd), np.asarray(samples.qdd)
    rows = []
    for i, name in enumerate(names):
        t0 = time.perf_counter()
        reference = toppra_duration(batch[i], vlim, alim)
        toppra_s = time.perf_counter() - t0
        duration = float(timed.duration[i])
        rows.append(
            {
                "path": name,
                "num_waypoints": batch.shape[1],
                "duration_s": duration,
                "toppra_duration_s": reference,
                "ratio": duration / reference,
                "max_velocity_over_limit": float(np.abs(qd[i] / vlim).max()),
                "max_acceleration_over_limit": float(np.abs(qdd[i] / alim).max()),
                "toppra_time_s": toppra_s,
            }
        )
    return rows


def speed(robot, args) -> list[dict]:
    rows = []
    for num_waypoints in args.waypoints:
        for batch in args.batch_sizes:
            w = random_paths(robot, batch, num_waypoints, args.seed + 1)

            def call(w=w):
                return jax.block_until_ready(
                    timing.time_parameterize(robot, w, points_per_segment=args.points_per_segment)
                )

            times = time_calls(call, args.repeats, budget_s=float("inf"))
            median = statistics.median(times)
            rows.append(
                {
                    "num_waypoints": num_waypoints,
                    "batch": batch,
                    "repeats": len(times),
                    "median_s": median,
                    "p95_s": float(np.percentile(times, 95)),
                    "ms_per_path": median / batch * 1e3,
                }
            )
    return rows


def main() -> None:
    args = parse_args()
    wall = time.perf_counter()
    robot = jaxplan.default_scene().robot
    comparisons = compare(robot, {k: np.array(v) for k, v in HSR_EXAMPLE_PATHS.items()}, args)
    for num_waypoints in args.waypoints:
        paths = random_paths(robot, args.num_random, num_waypoints, args.seed)
        named = {f"random_{num_waypoints}_{i}": w for i, w in enumerate(paths)}
        comparisons += compare(robot, named, args)
    ratios = np.array([r["ratio"] for r in comparisons])
    usage = max(
        max(r["max_velocity_over_limit"], r["max_acceleration_over_limit"]) for r in comparisons
    )
    goals = {
        "ratio_max": float(ratios.max()),
        "ratio_median": float(np.median(ratios)),
        "ratio_min": float(ratios.min()),
        "ratio_target": GOAL_RATIO,
        "ratio_passed": bool(ratios.max() <= GOAL_RATIO),
        "max_limit_usage_1khz": usage,
        "limits_passed": bool(usage <= 1.0 + 1e-9),
    }
    speeds = speed(robot, args)
    toppra_ms = statistics.median(r["toppra_time_s"] for r in comparisons) * 1e3
    payload = {
        "meta": run_metadata(),
        "settings": {
            "points_per_segment": args.points_per_segment,
            "toppra_points_per_segment": TOPPRA_POINTS_PER_SEGMENT,
            "toppra_version": getattr(ta, "__version__", "unknown"),
            "jax_x64": bool(jax.config.jax_enable_x64),
            "num_random": args.num_random,
            "waypoints": args.waypoints,
            "seed": args.seed,
        },
        "notes": [
            "Both time the natural cubic spline with knots at 0..K under the HSR planner limits.",
            "ratio = jaxplan duration / toppra duration; usage = max |qd|/vlim, |qdd|/alim at 1 kHz.",
            "speed: warm time_parameterize calls (block_until_ready), random paths.",
        ],
        "comparisons": comparisons,
        "goals": goals,
        "speed": speeds,
        "toppra_median_ms_per_path": toppra_ms,
        "wall_time_s": time.perf_counter() - wall,
    }
    path = write_json_atomic(args.out, payload)
    print(
        f"ratio jaxplan/toppra over {len(ratios)} paths: min {ratios.min():.4f} "
        f"median {np.median(ratios):.4f} max {ratios.max():.4f} (target <= {GOAL_RATIO})"
    )
    print(f"largest limit usage at 1 kHz: {usage:.12f}")
    for r in speeds:
        print(
            f"K+1={r['num_waypoints']:>2} batch {r['batch']:>4}: median {r['median_s'] * 1e3:8.2f} ms"
            f" p95 {r['p95_s'] * 1e3:8.2f} ms ({r['ms_per_path']:.3f} ms/path)"
        )
    print(f"toppra: {toppra_ms:.2f} ms/path (median); wrote {path}")


if __name__ == "__main__":
    main()
