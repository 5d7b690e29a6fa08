"""The ``jaxplan`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import ConfigurationError, JaxplanError

# hsr.md's check values: configuration (unlisted joints 0) -> palm position in base_link, palm +z.
HSR_CHECK_VALUES: tuple[tuple[str, dict[str, float], tuple[float, ...], tuple[float, ...]], ...] = (
    ("all zero", {}, (0.158, 0.078, 0.8255), (0.0, 0.0, 1.0)),
    ("arm_lift 0.69", {"arm_lift_joint": 0.69}, (0.158, 0.078, 1.5155), (0.0, 0.0, 1.0)),
    (
        "arm forward, hand down",
        {"arm_flex_joint": -np.pi / 2, "wrist_flex_joint": -np.pi / 2},
        (0.474, 0.078, 0.1945),
        (0.0, 0.0, -1.0),
    ),
)


def _fmt(vector) -> str:
    return "(" + ", ".join(f"{float(x):.4f}" for x in np.asarray(vector).reshape(-1)) + ")"


def _summary(args: argparse.Namespace) -> int:
    import mujoco

    from .kinematics import frame_pose
    from .scene import load_scene

    scene = load_scene(args.scene)
    model, robot = scene.model, scene.robot
    print(f"scene        {scene.path}")
    print(
        f"model        nq={model.nq} nv={model.nv} nu={model.nu} bodies={model.nbody} geoms={model.ngeom}"
    )
    print(
        f"robot        {len(robot.body_names)} bodies, {len(robot.joint_names)} joints, "
        f"aux joints: {', '.join(robot.aux_joint_names)}"
    )
    print("planning joints (range, planner velocity / acceleration limits):")
    for i, name in enumerate(robot.planning_joint_names):
        lo, hi = float(robot.q_lower[i]), float(robot.q_upper[i])
        rng = "unlimited" if not np.isfinite(lo) else f"[{lo:+.3f}, {hi:+.3f}]"
        print(
            f"  {name:18s} {rng:18s} v {float(robot.velocity_limit[i]):.3f}  "
            f"a {float(robot.acceleration_limit[i]):.3f}"
        )
    print(f"objects      {', '.join(scene.object_names())}")
    pick_pos, _ = scene.body_pose(scene.pick_object)
    place_pos, _ = scene.site_pose(scene.place_target)
    print(f"pick object  {scene.pick_object} at {_fmt(pick_pos)}")
    print(f"place target {scene.place_target} at {_fmt(place_pos)}")

    # FK check 1: jaxplan against MuJoCo's own kinematics at the start state.
    data = scene.start_data()
    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hand_palm_link")
    pos, rot = frame_pose(robot, scene.q_start, "hand_palm_link")
    err_pos = float(np.abs(np.asarray(pos) - data.xpos[palm]).max())
    err_rot = float(np.abs(np.asarray(rot) - data.xmat[palm].reshape(3, 3)).max())
    print(
        f"FK check     palm at start {_fmt(pos)}; "
        f"vs mj_kinematics: {err_pos:.1e} m, {err_rot:.1e} (rotation)"
    )
    # FK check 2: Toyota's check values (hsr.md).
    worst = 0.0
    for label, values, want_pos, want_z in HSR_CHECK_VALUES:
        q = np.array([values.get(n, 0.0) for n in robot.planning_joint_names])
        p, r = frame_pose(robot, q, "hand_palm_link")
        err = max(
            np.abs(np.asarray(p) - want_pos).max(), np.abs(np.asarray(r)[:, 2] - want_z).max()
        )
        worst = max(worst, float(err))
        print(f"  {label:24s} palm {_fmt(p)} (Toyota {list(want_pos)})")
    ok = worst < 1e-4 and err_pos < 1e-4
    print(
        f"FK check     {'passed' if ok else 'FAILED'} (largest deviation from Toyota's values {worst:.1e})"
    )
    return 0 if ok else 1


def _quat_wxyz(rot: np.ndarray) -> list[float]:
    import mujoco

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rot, dtype=np.float64).reshape(-1))
    return [float(x) for x in quat]


def trajectory_record(result) -> dict | None:
    """The returned seed's timed trajectory at the control rate (the planning joints in
    ``joint_names`` order), the gripper command timeline and a ROS JointTrajectory-shaped
    export; None if it was not simulated."""
    ex = result.best_execution
    if ex is None:
        return None
    dt = 1.0 / ex.rate
    end = int(np.asarray(ex.end_tick)[0]) + 1
    q = np.asarray(ex.q_ref[0])[:end]
    qd = np.asarray(ex.qd_ref[0])[:end]
    qdd = np.gradient(qd, dt, axis=0)  # of the 100 Hz reference (the spline's own, sampled)
    t = np.arange(end) * dt
    gripper = np.asarray(ex.gripper[0])[:end]
    changes = [0] + [int(k) for k in np.flatnonzero(np.diff(gripper)) + 1]
    names = list(result.joint_names)
    return {
        "rate_hz": ex.rate,
        "t": t.tolist(),
        "q": q.tolist(),
        "qd": qd.tolist(),
        "qdd": qdd.tolist(),
        "gripper": [{"t": float(t[k]), "hand_motor_joint": float(gripper[k])} for k in changes],
        "ros_joint_trajectory": {
            "joint_names": names,
            "points": [
                {
                    "positions": q[k].tolist(),
                    "velocities": qd[k].tolist(),
                    "accelerations": qdd[k].tolist(),
                    "time_from_start": {"sec": int(t[k]), "nanosec": round(float(t[k] % 1) * 1e9)},
                }
                for k in range(end)
            ],
        },
    }


def plan_record(result, scene, perceived: bool = False) -> dict:
    """The JSON record of a plan (``plan.json``)."""
    from .results import run_metadata

    best = result.best
    shown = best if best is not None else int(np.argmin(result.cost))
    grasp = result.grasps[result.grasp[shown]]
    statuses = result.status_names()
    return {
        "scene": str(scene.path),
        "mode": result.mode,
        "status": "success" if best is not None else "infeasible",
        "joint_names": list(result.joint_names),
        "waypoints": result.waypoints[best].tolist() if best is not None else None,
        "pick_waypoint": result.pick_waypoint,
        "place_waypoint": result.place_waypoint,
        "pick_pose": {
            "position": grasp.pick_pos.tolist(),
            "quaternion_wxyz": _quat_wxyz(grasp.pick_rot),
        },
        "place_pose": {
            "position": grasp.place_pos.tolist(),
            "quaternion_wxyz": _quat_wxyz(grasp.place_rot),
        },
        "grasp": grasp.label,
        "planning_time_s": result.planning_time_s,
        "path_length": result.path_length() if best is not None else None,
        "cost": float(result.cost[best]) if best is not None else None,
        "num_seeds": len(result.status),
        "best_seed": best,
        "seed_status_counts": {name: statuses.count(name) for name in sorted(set(statuses))},
        "verification": {str(k): v for k, v in result.verified.items()},
        "perceived": perceived,
        "execution_time_s": result.execution_time_s,
        "simulation": {
            "verdict": result.simulated.get(best) if best is not None else None,
            "candidates": {str(k): v for k, v in result.simulated.items()},
            "lowest_cost_seed": result.lowest_cost,
            "simulation_time_s": result.simulation_time_s,
        },
        "trajectory": trajectory_record(result),
        "meta": run_metadata(),
    }


DEVICES = ("cpu", "gpu")


def _select_device(device: str | None) -> None:
    """Make JAX use ``device`` (before any computation); a clear error if there is none."""
    if device is None:
        return
    import jax

    if device not in DEVICES:
        raise ConfigurationError(f"unknown device {device!r}; valid: {', '.join(DEVICES)}")
    platform = "cuda" if device == "gpu" else "cpu"
    try:
        jax.config.update("jax_platforms", platform)
        jax.devices()
    except RuntimeError as err:
        raise ConfigurationError(
            f"--device {device}: JAX finds no {device.upper()} ({err}); install jaxplan[cuda] "
            "on a machine with an NVIDIA GPU, or use --device cpu"
        ) from err


def _at_least_one(args: argparse.Namespace, option: str) -> None:
    """A clear error unless the count option ``--<option>`` is at least 1."""
    value = getattr(args, option)
    if value < 1:
        raise ConfigurationError(f"--{option} must be at least 1; got {value}")


def _plan(args: argparse.Namespace) -> int:
    from .planner import PlanConfig, perceived_task, plan
    from .results import write_json_atomic
    from .scene import load_scene

    _at_least_one(args, "seeds")
    _select_device(args.device)
    scene = load_scene(args.scene)
    task = perceived_task(scene, seed=args.seed) if args.perceive else None
    config = PlanConfig(simulate=not args.no_simulate, backend=args.backend)
    result = plan(
        scene, mode=args.mode, num_seeds=args.seeds, key=args.seed, task=task, config=config
    )
    record = plan_record(result, scene, perceived=args.perceive)
    path = write_json_atomic(Path(args.out) / "plan.json", record)
    counts = ", ".join(f"{n} {k}" for k, n in record["seed_status_counts"].items())
    print(
        f"{args.mode} plan on {scene.path.name}: {record['status']} ({counts} of {args.seeds} seeds)"
    )
    if result.best is not None:
        print(
            f"  best seed {result.best}: cost {record['cost']:.3f}, path length {record['path_length']:.3f}, "
            f"grasp {record['grasp']}"
        )
    if result.execution_time_s is not None:
        print(
            f"  simulated execution {result.execution_time_s:.2f} s (fastest executable of "
            f"{len(result.simulated)} simulated; lowest-cost seed {result.lowest_cost})"
        )
    print(f"  planning time {result.planning_time_s:.2f} s -> {path}")
    return 0 if result.best is not None else 1


def _experiment(args: argparse.Namespace) -> int:
    from .experiments import run_paper_experiment, stderr_progress
    from .planner import PlanConfig

    _at_least_one(args, "trials")
    _at_least_one(args, "seeds")
    _select_device(args.device)
    summary = run_paper_experiment(
        args.out or args.name,
        trials=args.trials,
        num_seeds=args.seeds,
        config=PlanConfig(backend=args.backend),
        perceive=not args.no_perception,
        perception_seed=args.seed,
        first_key=args.seed,
        progress=stderr_progress,
    )
    rows = []
    for mode, stats in summary["modes_summary"].items():
        row = {"mode": mode}
        for name, value in stats.items():
            if isinstance(value, dict) and "mean" in value:
                mean, std = value["mean"], value.get("std")
                row[name] = "-" if mean is None else f"{mean:.3g} +- {std or 0:.2g}"
            elif isinstance(value, int | float | str):
                row[name] = value
        paper = summary["paper"].get(mode, {}).get("execution_time_s")
        row["paper_execution_time_s"] = paper if paper is not None else "-"
        rows.append(row)
    print(_table(rows))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .experiments import run_sweep, stderr_progress
    from .planner import PlanConfig

    _at_least_one(args, "tasks")
    _at_least_one(args, "seeds")
    _select_device(args.device)
    summary = run_sweep(
        args.out or f"sweep_{args.axis}",
        args.axis,
        args.values,
        args.tasks,
        PlanConfig(backend=args.backend),
        mode=args.mode,
        num_seeds=args.seeds,
        key=args.seed,
        progress=stderr_progress,
    )
    print(_table(summary.get("rows", [])))
    if "recommended" in summary:
        print(f"recommended {args.axis}: {summary['recommended']}")
    return 0


def _render(args: argparse.Namespace) -> int:
    from .render import render_plan

    plan_json = Path(args.plan)
    out = Path(args.out) if args.out else plan_json.with_suffix(".gif")
    result = render_plan(plan_json, out, fps=args.fps, width=args.width, height=args.height)
    print(f"{result.frames} frames ({result.duration_s:.1f} s) -> {result.animation}")
    if result.strip is not None:
        print(f"strip -> {result.strip}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    import time

    from .planner import plan
    from .results import run_metadata, write_json_atomic
    from .scene import load_scene

    if not args.seeds or min(args.seeds) < 1:
        raise ConfigurationError(f"--seeds must be positive integers; got {args.seeds}")
    _select_device(args.device)
    scene = load_scene(args.scene)
    rows = []
    for seeds in args.seeds:
        start = time.perf_counter()
        plan(scene, mode=args.mode, num_seeds=seeds, key=0)  # compiles
        cold = time.perf_counter() - start
        times, successes = [], 0
        for k in range(args.repeats):
            result = plan(scene, mode=args.mode, num_seeds=seeds, key=1 + k)
            times.append(result.planning_time_s)
            successes += result.success
        rows.append(
            {
                "num_seeds": seeds,
                "first_call_s": round(cold, 3),
                "warm_median_s": round(float(np.median(times)), 3),
                "success": f"{successes}/{args.repeats}",
            }
        )
        print(f"  {seeds} seeds: warm median {rows[-1]['warm_median_s']} s", file=sys.stderr)
    path = write_json_atomic(
        Path(args.out) / "bench.json", {"meta": run_metadata(), "mode": args.mode, "rows": rows}
    )
    print(_table(rows))
    print(f"-> {path}")
    return 0


def _table(rows: list[dict]) -> str:
    """A plain text table of dict rows (the keys of the first row are the columns)."""
    if not rows:
        return "(no rows)"
    columns = list(rows[0])

    def cell(v):
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    widths = [max(len(c), *(len(cell(r.get(c, ""))) for r in rows)) for c in columns]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True))]
    for r in rows:
        lines.append(
            "  ".join(cell(r.get(c, "")).ljust(w) for c, w in zip(columns, widths, strict=True))
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxplan",
        description="JAX batch trajectory optimisation for one-step pick-and-place (Toyota HSR).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    summary = sub.add_parser(
        "summary",
        help="load the robot and a scene, print a summary and check the forward kinematics",
        description="Load the robot model and a scene, print a summary, and check jaxplan's forward "
        "kinematics against MuJoCo and Toyota's published values.",
    )
    _scene_option(summary)
    summary.set_defaults(func=_summary)

    from .planner import MODES

    planp = sub.add_parser(
        "plan",
        help="plan a pick-and-place in a scene and write plan.json",
        description="Plan the scene's pick-and-place (one trajectory, or two for two-step) over "
        "many seeds, verify the best in MuJoCo, and write DIR/plan.json.",
    )
    _scene_option(planp)
    planp.add_argument(
        "--mode",
        default="one-step",
        choices=MODES,
        help="one-step (the paper's) or two-step planning",
    )
    planp.add_argument(
        "--seeds",
        type=int,
        default=16,
        metavar="N",
        help="number of seeds optimised in parallel (default 16)",
    )
    planp.add_argument(
        "--seed", type=int, default=0, help="random seed of the seed generation (default 0)"
    )
    planp.add_argument(
        "--out", default="results/plan", metavar="DIR", help="output folder (default results/plan)"
    )
    planp.add_argument(
        "--perceive",
        action="store_true",
        help="model the scene from the head camera's simulated depth images (RANSAC planes, "
        "clusters, box fits) and plan on that; verification stays on the real scene",
    )
    planp.add_argument(
        "--no-simulate",
        action="store_true",
        help="skip the simulated execution of the candidates: return the cheapest verified seed "
        "(no trajectory, no execution time)",
    )
    _device_option(planp)
    _backend_option(planp)
    planp.set_defaults(func=_plan)

    from .experiments import AXES

    exp = sub.add_parser(
        "experiment",
        help="the paper's experiment: one-step against two-step, N trials each",
        description="The paper's protocol: model the scene once (perception), then plan and "
        "execute one-step and two-step N times each; report planning time, path length and "
        "execution time (mean, std) beside the paper's numbers, and redraw its Figure 2. "
        "Resumes an interrupted run.",
    )
    exp.add_argument("name", choices=["paper"], help="which experiment (only: paper)")
    exp.add_argument("--trials", type=int, default=15, help="trials per mode (default 15)")
    exp.add_argument("--seeds", type=int, default=16, help="seeds per plan (default 16)")
    exp.add_argument("--seed", type=int, default=0, help="first trial key and perception noise")
    exp.add_argument(
        "--no-perception", action="store_true", help="plan on the scene file's true poses"
    )
    exp.add_argument(
        "--out", default=None, metavar="DIR", help="results folder (default results/paper)"
    )
    _device_option(exp)
    _backend_option(exp)
    exp.set_defaults(func=_experiment)

    sweep = sub.add_parser(
        "sweep",
        help="success, execution and planning time against one setting",
        description="Plan randomised tasks for each value of one setting and report success "
        "rate, best execution time and planning time (JSON, CSV, PNG under results/NAME). "
        "Resumes an interrupted run.",
    )
    sweep.add_argument("axis", choices=AXES, help="the setting to vary")
    sweep.add_argument(
        "values",
        nargs="+",
        help="its values (seeds: 1-4096; solver: gauss-newton lbfgs; "
        "waypoints: T >= 2; interp: >= 0)",
    )
    sweep.add_argument("--tasks", type=int, default=8, help="randomised tasks (default 8)")
    sweep.add_argument("--seeds", type=int, default=16, help="seeds when not swept (default 16)")
    sweep.add_argument("--mode", default="one-step", choices=MODES, help="planning mode")
    sweep.add_argument("--seed", type=int, default=0, help="planner key")
    sweep.add_argument("--out", default=None, metavar="DIR", help="results folder")
    _device_option(sweep)
    _backend_option(sweep)
    sweep.set_defaults(func=_sweep)

    bench = sub.add_parser(
        "bench",
        help="time planning on a scene for several seed counts",
        description="Plan the scene once per seed count to compile, then --repeats times warm; "
        "print the median planning time and write DIR/bench.json. The full benchmarks are "
        "the scripts/bench_*.py of the repository.",
    )
    _scene_option(bench)
    bench.add_argument("--seeds", type=int, nargs="+", default=[16], help="seed counts")
    bench.add_argument("--mode", default="one-step", choices=MODES, help="planning mode")
    bench.add_argument("--repeats", type=int, default=3, help="warm calls per seed count")
    bench.add_argument("--out", default="results/bench", metavar="DIR", help="output folder")
    _device_option(bench)
    bench.set_defaults(func=_bench)

    render = sub.add_parser(
        "render",
        help="render a plan.json's execution to a GIF and a PNG strip",
        description="Replay a plan (its simulated execution if recorded, else its timed "
        "trajectory) with MuJoCo's offscreen renderer, the planned palm path drawn in.",
    )
    render.add_argument("plan", metavar="PLAN_JSON", help="a plan.json written by jaxplan plan")
    render.add_argument("--out", default=None, help="GIF or MP4 path (default: beside plan.json)")
    render.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    render.add_argument("--width", type=int, default=480, help="frame width in pixels")
    render.add_argument("--height", type=int, default=360, help="frame height in pixels")
    render.set_defaults(func=_render)
    return parser


def _scene_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scene",
        default=None,
        metavar="PATH",
        help="scene MJCF file (default: the built-in scene)",
    )


def _device_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--device",
        choices=DEVICES,
        default=None,
        help="run JAX on the CPU or the GPU (default: JAX's choice, a GPU if there is one)",
    )


def _backend_option(parser: argparse.ArgumentParser) -> None:
    from .rollout import BACKENDS

    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="simulated execution: c (MuJoCo's multi-threaded mujoco.rollout) or mjx (MJX, "
        "jitted); default: mjx when JAX runs on a GPU, else c",
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except JaxplanError as err:
        print(f"jaxplan: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jaxplan: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
