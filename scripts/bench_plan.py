"""Planning time and outcome of one-step and two-step planning on the default scene (CPU).

For each mode and seed count: the first call in the process (cold: compilation included,
optionally with JAX's persistent compilation cache) and a second call with a different random
key (warm). Records planning time, how many seeds the solver reports converged, whether the best
one passed MuJoCo's verification, and its cost and path length. JSON: ``results/bench_plan.json``.

This is the first, small version of the issue's benchmark: no randomised tasks, no Drake
comparison yet. Run from the repository root::

    python scripts/bench_plan.py                 # 8 seeds, both modes, a few minutes
    python scripts/bench_plan.py --seeds 8 16 --cache .jax_cache
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax

import jaxplan
from jaxplan.planner import MODES, plan
from jaxplan.results import run_metadata, write_json_atomic


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[8], help="seed counts")
    parser.add_argument("--modes", nargs="+", default=list(MODES))
    parser.add_argument("--cache", default=None, help="persistent compilation cache folder")
    parser.add_argument("--out", type=Path, default=Path("results/bench_plan.json"))
    return parser.parse_args()


def outcome(result, wall_s: float) -> dict:
    names = result.status_names()
    return {
        "wall_s": wall_s,
        "planning_time_s": result.planning_time_s,
        "converged_seeds": names.count("converged"),
        "num_seeds": len(names),
        "verified_success": result.success,
        "best_cost": float(result.cost[result.best]) if result.success else None,
        "best_path_length": result.path_length() if result.success else None,
    }


def main() -> None:
    args = parse_args()
    if args.cache:
        jax.config.update("jax_compilation_cache_dir", args.cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    scene = jaxplan.default_scene()
    rows = []
    for mode in args.modes:
        for seeds in args.seeds:
            row = {"mode": mode, "num_seeds": seeds}
            for label, key in (("cold", 0), ("warm", 1)):
                start = time.perf_counter()
                result = plan(scene, mode=mode, num_seeds=seeds, key=key)
                row[label] = outcome(result, time.perf_counter() - start)
            rows.append(row)
            cold, warm = row["cold"], row["warm"]
            print(
                f"{mode:9s} {seeds:5d} seeds: cold {cold['wall_s']:7.1f} s, warm "
                f"{warm['wall_s']:7.1f} s, converged {warm['converged_seeds']}/{seeds}, "
                f"verified {warm['verified_success']}"
            )
    payload = {
        "meta": run_metadata(),
        "settings": {"scene": str(scene.path), "persistent_cache": args.cache},
        "results": rows,
    }
    write_json_atomic(args.out, payload)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
