"""Throughput of batched planning on 1, 2, 4, ... devices of one host (tasks planned per second).

Every device count runs in a fresh process (JAX fixes its devices when it starts): it plans
``--tasks`` randomised tasks with ``--seeds`` seeds each in one ``plan_many`` call whose seeds are
sharded over the first N devices (``jaxplan.sharding``), once to compile and then ``--repeats``
times warm, and reports the median warm time. On a CPU, ``--cpu-devices N`` makes N host
devices (``--xla_force_host_platform_device_count``); they share the same cores, so that run
checks the mechanics, not the scaling. Scaling efficiency is throughput(N) / (N *
throughput(1)); the goal is at least 0.85 at 8 GPUs. JSON: ``results/bench_scaling.json``::

    python scripts/bench_scaling.py --devices 1 2 4 8              # on a host with 8 GPUs
    python scripts/bench_scaling.py --devices 1 2 4 --cpu-devices 4 --tasks 2 --seeds 4
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--cpu-devices", type=int, default=0, help="force N CPU host devices")
    parser.add_argument("--tasks", type=int, default=16)
    parser.add_argument("--seeds", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/bench_scaling.json"))
    parser.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    return parser.parse_args()


def child(args) -> None:
    import jax

    import jaxplan
    from jaxplan import PlanConfig, plan_many
    from jaxplan.sharding import batch_mesh

    devices = jax.devices()
    if len(devices) < args.child:
        raise SystemExit(f"asked for {args.child} devices, JAX sees {len(devices)}")
    mesh = batch_mesh(devices[: args.child])
    scenes = [jaxplan.random_scene(i) for i in range(args.tasks)]
    config = PlanConfig().replace(simulate=False)
    plan_many(scenes, num_seeds=args.seeds, key=0, config=config, mesh=mesh)  # compile
    times, successes = [], 0
    for k in range(args.repeats):
        start = time.perf_counter()
        plans = plan_many(scenes, num_seeds=args.seeds, key=1 + k, config=config, mesh=mesh)
        times.append(time.perf_counter() - start)
        successes += sum(p.success for p in plans)
    median = statistics.median(times)
    print(
        json.dumps(
            {
                "devices": args.child,
                "device_kind": str(devices[0].device_kind),
                "warm_s": times,
                "median_s": median,
                "tasks_per_s": args.tasks / median,
                "success_rate": successes / (args.tasks * args.repeats),
            }
        )
    )


def main() -> None:
    args = parse_args()
    if args.child:
        child(args)
        return
    from jaxplan.results import run_metadata, write_json_atomic

    env = dict(os.environ)
    if args.cpu_devices:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={args.cpu_devices}"
        env["JAX_PLATFORMS"] = "cpu"
    rows = []
    for n in args.devices:
        cmd = [sys.executable, __file__, "--child", str(n)]
        cmd += ["--tasks", str(args.tasks), "--seeds", str(args.seeds)]
        cmd += ["--repeats", str(args.repeats)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if proc.returncode != 0:
            rows.append({"devices": n, "error": proc.stderr.strip().splitlines()[-1:]})
            print(f"{n} devices: failed: {rows[-1]['error']}", flush=True)
            continue
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        print(f"{n} devices: {rows[-1]['tasks_per_s']:.2f} tasks/s", flush=True)
    base = next((r for r in rows if r.get("devices") == 1 and "tasks_per_s" in r), None)
    for r in rows:
        if base and "tasks_per_s" in r:
            r["scaling_efficiency"] = r["tasks_per_s"] / (r["devices"] * base["tasks_per_s"])
    payload = {
        "meta": run_metadata(),
        "settings": {
            "tasks": args.tasks,
            "seeds_per_task": args.seeds,
            "repeats": args.repeats,
            "cpu_host_devices": args.cpu_devices,
            "note": "forced CPU host devices share the same cores: mechanics, not scaling"
            if args.cpu_devices
            else "",
        },
        "results": rows,
    }
    write_json_atomic(args.out, payload)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
