"""Rollout throughput of the C (``mujoco.rollout``), MJX and Warp (MuJoCo Warp) backends, the
time to evaluate a batch of full pick-and-place candidates, and the backends' agreement.

Candidates: the planned default-scene trajectories of ``tests/data/rollout_plans.json`` (both
planners' seeds with a straight final approach, ten in all), each executed one-step (grasp speed
0.005 m/s) and two-step, with Gaussian noise (``--noise``, metres / radians) on the waypoints that
are neither the start, the pre-grasp, the pick nor the place, so that every candidate differs.

- **throughput**: physics steps per second (candidates x steps / wall time) of a warm call, for
  each backend and candidate count, on the first ``--ticks`` control ticks of the executions (5
  physics steps per tick). A rollout's cost is linear in its horizon, so the throughput of a
  capped horizon is that of the whole execution; MJX and Warp on the CPU use a shorter horizon
  (``--mjx-ticks``) at the large counts. MJX's compile time is reported separately.
- **full**: the time to build (time-parameterise), simulate and judge ``--full`` candidates of the
  whole pick-and-place (``--full-backend``; MJX and Warp after a first call that compiles), and
  how many are executable. A backend's ``rollout_s`` includes the controls' inverse-dynamics
  feed-forward (``Simulator.tick_controls``: ``mj_inverse`` at every tick, in Python on the
  host).
- **agreement** (``--agreement N``): N full candidates (another noise seed) simulated by C and
  by each other backend of ``--backends``: the candidates whose verdicts differ, and the largest
  differences of what both measured.

Run from the repository root::

    python scripts/bench_rollout.py                       # CPU: results/bench_rollout.json
    python scripts/bench_rollout.py --quick               # a minute; results/bench_rollout_quick.json
    python scripts/bench_rollout.py --device gpu --backends c warp mjx --sizes 8 64 1024 \
        --full 1024 --full-backend warp --agreement 64    # the three side by side (warp extra)
    python scripts/bench_rollout.py --device gpu          # MJX 1,024-8,192 candidates and the
                                                          # 1,024-candidate full evaluation;
                                                          # results/bench_rollout_gpu.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import jax
import numpy as np

import jaxplan
from jaxplan import execution, rollout
from jaxplan.results import run_metadata, write_json_atomic

FIXTURE = Path(__file__).resolve().parent.parent / "tests" / "data" / "rollout_plans.json"
PICK = 5
GRASP_SPEED = execution.GRASP_SPEED  # the default, as plan() uses it
FIXED = (0, PICK - 1, PICK)  # start, pre-grasp, pick; the place (last) too


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    parser.add_argument("--backends", nargs="+", default=None, help="default: c mjx (cpu), mjx")
    parser.add_argument("--sizes", type=int, nargs="+", default=None)
    parser.add_argument("--ticks", type=int, default=100, help="throughput horizon [ticks]")
    parser.add_argument("--mjx-ticks", type=int, nargs=2, default=(10, 3),
                        help="CPU MJX horizon below / from 256 candidates [ticks]")  # fmt: skip
    parser.add_argument("--full", type=int, default=None, help="full pick-and-place candidates")
    parser.add_argument("--full-backend", default=None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--noise", type=float, default=0.002)
    parser.add_argument("--x64", action="store_true", help="MJX in float64 (C is always)")
    parser.add_argument("--agreement", type=int, default=0,
                        help="full candidates simulated by C and by each other backend of "
                             "--backends, their verdicts compared (default 0: none)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    gpu = args.device == "gpu"
    if args.backends is None:
        args.backends = ["mjx"] if gpu else ["c", "mjx"]
    if args.sizes is None:
        args.sizes = [1024, 2048, 4096, 8192] if gpu else [1, 4, 16, 64, 256, 1024]
    if args.full is None:
        args.full = 1024 if gpu else 256
    if args.full_backend is None:
        args.full_backend = "mjx" if gpu else "c"
    if args.quick:
        args.sizes, args.ticks, args.full, args.repeats = [1, 16], 20, 16, 1
        args.mjx_ticks = (3, 3)
    if args.out is None:
        name = "bench_rollout" + ("_gpu" if gpu else "") + ("_quick" if args.quick else "")
        args.out = Path("results") / f"{name}.json"
    return args


def candidates(robot, count: int, noise: float, seed: int = 0) -> execution.Execution:
    """``count`` distinct executions: the fixture's plans in both modes, perturbed."""
    plans = json.loads(FIXTURE.read_text())["approach"]["plans"]
    base = np.concatenate([np.array(p["waypoints"]) for p in plans.values()])
    rng = np.random.default_rng(seed)
    w = base[np.arange(count) % len(base)].copy()
    free = [k for k in range(1, w.shape[1] - 1) if k not in FIXED]
    w[:, free] += noise * rng.standard_normal((count, len(free), w.shape[2]))
    half = count // 2
    parts = []
    if half:
        parts.append(
            execution.build_executions(
                robot, w[:half], mode="one-step", pick_waypoint=PICK, grasp_speed=GRASP_SPEED
            )
        )
    parts.append(execution.build_executions(robot, w[half:], mode="two-step", pick_waypoint=PICK))
    return execution.concatenate_executions(parts)


def timed(fn, repeats: int) -> tuple[float, list[float]]:
    """First call (compilation for MJX) and the warm calls' times [s]."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if times[-1] > 60.0:
            break
    return first, times


def agreement(sim, robot, backends: list[str], count: int, noise: float) -> dict:
    """``count`` full candidates (seed 2) simulated by C and by each other backend: per backend
    the candidates whose verdict differs (executable or not, and the reasons) and the largest
    differences of what both measured."""
    ex = candidates(robot, count, noise, seed=2)
    reference = rollout.run(sim, ex, "c")
    ref_verdicts = rollout.judge(sim, ex, reference)
    out = {"candidates": count, "c_executable": int(sum(v.executable for v in ref_verdicts))}
    for backend in backends:
        if backend == "c":
            continue
        rollout.run(sim, ex.head(2), backend)  # compile or load the kernels first
        t0 = time.perf_counter()
        summary = rollout.run(sim, ex, backend)
        wall = time.perf_counter() - t0
        verdicts = rollout.judge(sim, ex, summary)
        differ = [
            i for i, (a, b) in enumerate(zip(ref_verdicts, verdicts, strict=True))
            if a.executable != b.executable or a.reasons != b.reasons
        ]  # fmt: skip
        both = [i for i, v in enumerate(verdicts) if v.executable and ref_verdicts[i].executable]
        pos = np.linalg.norm(summary.object_qpos[:, :3] - reference.object_qpos[:, :3], axis=1)
        out[backend] = {
            "executable": int(sum(v.executable for v in verdicts)),
            "verdicts_differ": differ,
            "verdicts_differ_detail": [
                {
                    "candidate": i,
                    "c": list(ref_verdicts[i].reasons),
                    backend: list(verdicts[i].reasons),
                }
                for i in differ
            ],
            "max_object_final_distance_m_both_executable": float(pos[both].max()) if both else None,
            "max_tracking_error_difference": float(
                np.abs(summary.tracking_error - reference.tracking_error).max()
            ),
            "first_contact_ticks_equal": int(
                np.all(summary.first_contact_tick == reference.first_contact_tick, axis=1).sum()
            ),
            "wall_time_s": wall,
        }
        print(f"agreement {backend} vs c on {count} candidates: {len(differ)} verdicts differ; "
              f"executable {out[backend]['executable']} vs {out['c_executable']}", flush=True)  # fmt: skip
    return out


def main() -> None:
    args = parse_args()
    if args.x64:
        jax.config.update("jax_enable_x64", True)
    if args.device == "gpu" and jax.default_backend() != "gpu":
        raise SystemExit(f"--device gpu but JAX's default backend is {jax.default_backend()!r}")
    scene = jaxplan.default_scene()
    robot = scene.robot
    sim = rollout.Simulator(scene)
    nthread = os.cpu_count() or 1
    load_start = os.getloadavg()
    largest = max([*args.sizes, args.full])
    t0 = time.perf_counter()
    pool = candidates(robot, largest, args.noise)
    build_all_s = time.perf_counter() - t0
    sub = sim.substeps_for(pool.rate)
    cells = []
    for backend in args.backends:
        for size in args.sizes:
            ticks = args.ticks
            if backend in ("mjx", "warp") and args.device == "cpu":
                ticks = args.mjx_ticks[0] if size < 256 else args.mjx_ticks[1]
            ex = pool[np.arange(size)].head(ticks)

            def call(ex=ex, backend=backend):
                return rollout.run(sim, ex, backend, nthread=nthread)

            repeats = args.repeats if size * ticks <= 64 * 100 or backend == "c" else 1
            first, times = timed(call, repeats)
            median = statistics.median(times)
            steps = size * ticks * sub
            cell = {
                "backend": backend,
                "candidates": size,
                "horizon_ticks": ticks,
                "physics_steps_per_candidate": ticks * sub,
                "first_call_s": first,
                "repeats": len(times),
                "median_s": median,
                "max_s": max(times),
                "steps_per_s": steps / median,
                "nthread": nthread if backend == "c" else None,
            }
            cells.append(cell)
            print(
                f"{backend:3s} {size:5d} candidates x {ticks * sub:4d} steps: "
                f"{cell['steps_per_s']:12,.0f} steps/s (first call {first:.1f} s)",
                flush=True,
            )

    # the whole pick-and-place for args.full candidates: timing, simulation, verdicts
    t0 = time.perf_counter()
    ex = candidates(robot, args.full, args.noise, seed=1)
    build_s = time.perf_counter() - t0
    if args.full_backend in ("mjx", "warp"):  # compile on a first call of the same shapes
        t0 = time.perf_counter()
        rollout.run(sim, ex, args.full_backend)
        compile_and_run_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    summary = rollout.run(sim, ex, args.full_backend, nthread=nthread)
    rollout_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    verdicts = rollout.judge(sim, ex, summary)
    judge_s = time.perf_counter() - t0
    executable = [v.executable for v in verdicts]
    modes = ["one-step"] * (args.full // 2) + ["two-step"] * (args.full - args.full // 2)
    full = {
        "backend": args.full_backend,
        "candidates": args.full,
        "ticks": ex.num_ticks,
        "physics_steps_per_candidate": ex.num_ticks * sub,
        "build_s": build_s,
        "rollout_s": rollout_s,
        "judge_s": judge_s,
        "total_s": build_s + rollout_s + judge_s,
        "steps_per_s": args.full * ex.num_ticks * sub / rollout_s,
        "executable": {
            m: int(sum(e for e, mm in zip(executable, modes, strict=True) if mm == m))
            for m in ("one-step", "two-step")
        },
        "candidates_per_mode": {m: modes.count(m) for m in ("one-step", "two-step")},
        "fastest_executable_s": min(
            (v.execution_time_s for v in verdicts if v.executable), default=None
        ),
    }
    if args.full_backend in ("mjx", "warp"):
        full["first_call_s"] = compile_and_run_s
    print(
        f"full pick-and-place, {args.full} candidates ({args.full_backend}): build {build_s:.1f} s, "
        f"rollout {rollout_s:.1f} s, judge {judge_s:.1f} s; executable {full['executable']}",
        flush=True,
    )
    agree = (
        agreement(sim, robot, args.backends, args.agreement, args.noise) if args.agreement else None
    )
    payload = {
        "meta": run_metadata(),
        "settings": {
            "device": args.device,
            "physics_timestep_s": float(scene.model.opt.timestep),
            "control_rate_hz": pool.rate,
            "substeps": sub,
            "mjx_dtype": "float64" if args.x64 else "float32",
            "c_dtype": "float64",
            "noise": args.noise,
            "grasp_speed_one_step": GRASP_SPEED,
            "candidate_build_s": build_all_s,
            "load_average_start_end": [list(load_start), list(os.getloadavg())],
        },
        "notes": [
            "steps_per_s = candidates x physics steps / median wall time of warm calls.",
            "Throughput horizons are the first ticks of the executions (approach); a rollout's "
            "cost is linear in its horizon. MJX on the CPU: 10 ticks below 256 candidates, "
            "3 ticks from 256 on (extrapolate the whole execution at the same steps_per_s).",
            "MJX: a physics model with the task's 44 contact slots plus collision detection on "
            "the full model (1,574 slots) at every tick; C: the full model, contact sensors.",
            "The development CPU is shared: load_average_start_end records the load (2 cores).",
        ],
        "throughput": cells,
        "full_pick_and_place": full,
        "agreement": agree,
    }
    write_json_atomic(args.out, payload)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
