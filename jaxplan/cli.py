"""The ``jaxplan`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .batch import add_batch_command
from .choices import AXES, MODES, STUDY_AXES
from .command_line import (
    add_command,
    backend_option,
    cache_option,
    device_option,
    enable_caching,
    select_device,
    writable_folder,
)
from .errors import ConfigurationError, JaxplanError
from .viewer import add_view_command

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


def _reporter(args: argparse.Namespace):
    from .progress import StatusLine

    return StatusLine(verbose=getattr(args, "verbose", False), quiet=getattr(args, "quiet", False))


def _start(args: argparse.Namespace, counts: tuple[str, ...], out) -> Path:
    """What every planning command checks and sets up before it plans: its count options at
    least 1, its output folder writable, the device, the compilation cache. Returns the
    folder."""
    for option in counts:
        _at_least_one(args, option)
    folder = writable_folder(out)
    select_device(args.device)
    enable_caching(args)
    return folder


def _at_least_one(args: argparse.Namespace, option: str) -> None:
    """A clear error unless the count option ``--<option>`` is at least 1."""
    value = getattr(args, option)
    if value < 1:
        raise ConfigurationError(f"--{option} must be at least 1; got {value}")


def _plan(args: argparse.Namespace) -> int:
    from .config import PlanConfig
    from .perception import perceived_task
    from .pipeline import plan
    from .plan_file import plan_record, write_plan
    from .scene import load_scene

    out = _start(args, ("seeds",), args.out)
    progress = _reporter(args)
    scene = load_scene(args.scene)
    if args.perceive:
        progress("perceive", "sensing the scene with the head camera and modelling it")
    task = perceived_task(scene, seed=args.seed) if args.perceive else None
    settings = dict(simulate=not args.no_simulate, backend=args.backend)
    if args.grasp_speed is not None:
        settings["grasp_speed"] = args.grasp_speed
    config = PlanConfig().replace(**settings)
    try:
        result = plan(
            scene, mode=args.mode, num_seeds=args.seeds, key=args.seed, task=task, config=config,
            progress=progress,
        )  # fmt: skip
    finally:
        progress.close()
    record = plan_record(result, scene, out, perceived=args.perceive)
    path = write_plan(out / "plan.json", record)
    counts = ", ".join(f"{n} {k}" for k, n in record["seed_status_counts"].items())
    print(
        f"{args.mode} plan on {scene.path.name}: {record['status']} ({counts} of {args.seeds} seeds)"
    )
    if result.best is not None:
        print(
            f"  best seed {result.best}: cost {record['cost']:.3f}, path length {record['path_length']:.3f}, "
            f"grasp {record['grasp']['label']}"
        )
        if result.fallback:
            print(
                f"  (a fallback seed: not converged on the sphere model; verified on the real "
                f"geometry {result.fallback_clearance * 1e3:g} mm clear of everything it may not touch)"
            )
    if result.execution_time_s is not None:
        print(
            f"  simulated execution {result.execution_time_s:.2f} s (fastest executable of "
            f"{len(result.candidate_seeds)} candidates, {len(result.simulated_seeds)} simulated "
            f"quickest first; lowest-cost seed {result.lowest_cost})"
        )
        if result.spline == "monotone":
            print("  (timed on the shape-preserving spline: no candidate executed on the C2 one)")
    print(f"  planning time {result.planning_time_s:.2f} s -> {path}")
    if result.task_time_s is not None:
        place = result.place_planning_time_s
        print(
            f"  task time {result.task_time_s:.2f} s: planning, simulated selection "
            f"{result.simulation_time_s:.2f} s and execution"
            + ("" if place is None else f" (the place planned at the pick: {place:.2f} s)")
        )
    return 0 if result.best is not None else 1


def _experiment(args: argparse.Namespace) -> int:
    from .config import PlanConfig
    from .experiments import results_dir, run_paper_experiment, stderr_progress

    _start(args, ("trials", "seeds"), results_dir(args.out or args.name))
    summary = run_paper_experiment(
        args.out or args.name,
        trials=args.trials,
        num_seeds=args.seeds,
        config=PlanConfig().replace(backend=args.backend),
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
    from .config import PlanConfig
    from .experiments import results_dir, run_sweep, stderr_progress

    _start(args, ("tasks", "seeds"), results_dir(args.out or f"sweep_{args.axis}"))
    if args.first_task < 0:
        raise ConfigurationError(f"--first-task must be >= 0; got {args.first_task}")
    tasks = args.task_ids or list(range(args.first_task, args.first_task + args.tasks))
    if args.axis == "grasp-speed":
        from .grasp_speed import run_grasp_speed_study

        _at_least_one(args, "candidates")
        if args.mode != "one-step":
            raise ConfigurationError(
                "the grasp-speed study is of one-step plans (a two-step plan stops at the pick); "
                f"got --mode {args.mode}"
            )
        summary = run_grasp_speed_study(
            args.out or f"sweep_{args.axis}",
            args.values,
            tasks,
            generator=args.generator,
            num_seeds=args.seeds,
            candidates=args.candidates,
            key=args.seed,
            base_config=PlanConfig().replace(backend=args.backend),
            progress=stderr_progress,
        )
        columns = ("grasp_speed", "candidates", "executable_share", "grasp_held_share",
                   "tasks_executable", "paired_execution_time_s_mean")  # fmt: skip
        print(_table([{c: r[c] for c in columns} for r in summary["rows"]]))
        print(f"recommended grasp speed: {summary['recommended']} m/s ({summary['rule']})")
        return 0
    summary = run_sweep(
        args.out or f"sweep_{args.axis}",
        args.axis,
        args.values,
        tasks,
        PlanConfig().replace(backend=args.backend),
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
    writable_folder(out.parent)
    result = render_plan(plan_json, out, fps=args.fps, width=args.width, height=args.height)
    print(f"{result.frames} frames ({result.duration_s:.1f} s) -> {result.animation}")
    if result.strip is not None:
        print(f"strip -> {result.strip}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from .plan_file import read_plan, ros_joint_trajectory
    from .results import write_json_atomic

    trajectory = ros_joint_trajectory(read_plan(args.plan))
    writable_folder(Path(args.ros).parent, "--ros")
    path = write_json_atomic(args.ros, trajectory)
    print(
        f"{len(trajectory['points'])} points of {len(trajectory['joint_names'])} joints -> {path}"
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    import time

    from .pipeline import plan
    from .results import run_metadata, write_json_atomic
    from .scene import load_scene

    if not args.seeds or min(args.seeds) < 1:
        raise ConfigurationError(f"--seeds must be positive integers; got {args.seeds}")
    _start(args, ("repeats",), args.out)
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
    """The command line's parser (imports nothing heavy: ``--help`` answers at once)."""
    parser = argparse.ArgumentParser(
        prog="jaxplan",
        description="JAX batch trajectory optimisation for one-step pick-and-place (Toyota HSR).",
        epilog="examples:\n  jaxplan plan\n  jaxplan plan --mode two-step --seeds 64\n"
        "  jaxplan render results/plan/plan.json\n\nEach command has its own --help.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    summary = add_command(
        sub, "summary",
        "load the robot and a scene, print a summary and check the forward kinematics",
        "Load the robot model and a scene, print a summary, and check jaxplan's forward "
        "kinematics against MuJoCo and Toyota's published values.",
        ["jaxplan summary", "jaxplan summary --scene my_scene.xml"],
    )  # fmt: skip
    _scene_option(summary)
    summary.set_defaults(func=_summary)

    planp = add_command(
        sub, "plan", "plan a pick-and-place in a scene and write plan.json",
        "Plan the scene's pick-and-place (one trajectory, or two for two-step) over many seeds, "
        "verify the candidates in MuJoCo, execute the fastest in simulation, and write "
        "DIR/plan.json (jaxplan export turns it into a ROS JointTrajectory). The first plan in a "
        "process compiles the solver; the persistent compilation cache keeps it for later runs.",
        ["jaxplan plan", "jaxplan plan --mode two-step --seeds 64 --out results/two_step",
         "jaxplan plan --perceive --device cpu", "jaxplan plan --no-simulate -v"],
    )  # fmt: skip
    _scene_option(planp)
    planp.add_argument("--mode", default="one-step", choices=MODES, help="planning mode")
    planp.add_argument(
        "--seeds", type=int, default=16, metavar="N", help="seeds optimised in parallel"
    )
    planp.add_argument("--seed", type=int, default=0, help="random seed of the seed generation")
    planp.add_argument("--out", default="results/plan", metavar="DIR", help="output folder")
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
    planp.add_argument(
        "--grasp-speed",
        type=float,
        default=None,
        metavar="M_PER_S",
        help="one-step: the palm's largest speed at the pick [m/s] (default: "
        "jaxplan.config.GRASP_SPEED)",
    )
    device_option(planp)
    backend_option(planp)
    _run_options(planp)
    planp.set_defaults(
        func=_plan, interrupted="nothing was written (an earlier plan.json is unchanged)"
    )

    exp = add_command(
        sub, "experiment", "the paper's experiment: one-step against two-step, N trials each",
        "The paper's protocol: model the scene once (perception), then plan and execute "
        "one-step and two-step N times each; report planning time, path length and execution "
        "time (mean, std) beside the paper's numbers, and redraw its Figure 2. Resumes an "
        "interrupted run.",
        ["jaxplan experiment paper", "jaxplan experiment paper --trials 3 --out results/paper_quick"],
    )  # fmt: skip
    exp.add_argument("name", choices=["paper"], help="which experiment (only: paper)")
    exp.add_argument("--trials", type=int, default=15, help="trials per mode")
    exp.add_argument("--seeds", type=int, default=16, help="seeds per plan")
    exp.add_argument("--seed", type=int, default=0, help="first trial key and perception noise")
    exp.add_argument(
        "--no-perception", action="store_true", help="plan on the scene file's true poses"
    )
    exp.add_argument(
        "--out", default=None, metavar="DIR", help="results folder (default: results/paper)"
    )
    device_option(exp)
    backend_option(exp)
    _run_options(exp)
    exp.set_defaults(
        func=_experiment,
        interrupted="the finished trials are kept; rerun the same command to resume",
    )

    sweep = add_command(
        sub, "sweep", "success, execution and planning time against one setting",
        "Plan randomised tasks for each value of one setting and report success rate, best "
        "execution time and planning time (JSON, CSV, PNG under results/NAME). Resumes an "
        "interrupted run.",
        ["jaxplan sweep seeds 1 16 64 --tasks 8", "jaxplan sweep solver gauss-newton lbfgs",
         "jaxplan sweep interp 2 5 8 --tasks 4 --out results/my_sweep",
         "jaxplan sweep grasp-speed 0.005 0.01 0.02 0.05 0.1 --tasks 20"],
    )  # fmt: skip
    sweep.add_argument("axis", choices=AXES + STUDY_AXES, help="the setting to vary")
    sweep.add_argument(
        "values",
        nargs="+",
        help="its values (seeds: 1-4096; solver: gauss-newton lbfgs; "
        "waypoints: T >= 2; interp: >= 0; grasp-speed: palm speeds at the pick in m/s)",
    )
    sweep.add_argument("--tasks", type=int, default=8, help="randomised tasks")
    sweep.add_argument(
        "--first-task", type=int, default=0, help="seed of the first task (tasks N..N+tasks-1)"
    )
    sweep.add_argument(
        "--task-ids", type=int, nargs="+", default=None, metavar="SEED",
        help="these task seeds instead of --first-task and --tasks",
    )  # fmt: skip
    sweep.add_argument(
        "--generator",
        default="random",
        choices=("random", "varied"),
        help="grasp-speed: the tasks (random: random_scene; varied: varied_task, the harder ones)",
    )
    sweep.add_argument(
        "--candidates", type=int, default=8, help="grasp-speed: candidates executed per task"
    )
    sweep.add_argument("--seeds", type=int, default=16, help="seeds when not swept")
    sweep.add_argument("--mode", default="one-step", choices=MODES, help="planning mode")
    sweep.add_argument("--seed", type=int, default=0, help="planner key")
    sweep.add_argument(
        "--out", default=None, metavar="DIR", help="results folder (default: results/sweep_AXIS)"
    )
    device_option(sweep)
    backend_option(sweep)
    _run_options(sweep)
    sweep.set_defaults(
        func=_sweep, interrupted="the finished trials are kept; rerun the same command to resume"
    )

    bench = add_command(
        sub, "bench", "time planning on a scene for several seed counts",
        "Plan the scene once per seed count to compile, then --repeats times warm; print the "
        "median planning time and write DIR/bench.json. The full benchmarks are the "
        "scripts/bench_*.py of the repository.",
        ["jaxplan bench", "jaxplan bench --seeds 1 16 64 --repeats 5"],
    )  # fmt: skip
    _scene_option(bench)
    bench.add_argument("--seeds", type=int, nargs="+", default=[16], help="seed counts")
    bench.add_argument("--mode", default="one-step", choices=MODES, help="planning mode")
    bench.add_argument("--repeats", type=int, default=3, help="warm calls per seed count")
    bench.add_argument("--out", default="results/bench", metavar="DIR", help="output folder")
    device_option(bench)
    _run_options(bench)
    bench.set_defaults(func=_bench, interrupted="nothing was written")

    render = add_command(
        sub, "render", "render a plan.json's execution to a GIF and a PNG strip",
        "Replay a plan (its timed trajectory if recorded, else its waypoints timed as the "
        "execution times them) with MuJoCo's offscreen renderer, the planned palm path drawn "
        "in. Without a display set MUJOCO_GL=egl (or osmesa) for offscreen OpenGL.",
        ["MUJOCO_GL=egl jaxplan render results/plan/plan.json",
         "MUJOCO_GL=egl jaxplan render results/plan/plan.json --out plan.mp4 --fps 25"],
    )  # fmt: skip
    render.add_argument("plan", metavar="PLAN_JSON", help="a plan.json written by jaxplan plan")
    render.add_argument(
        "--out", default=None, help="GIF or MP4 path (default: beside plan.json, .gif)"
    )
    render.add_argument("--fps", type=float, default=10.0, help="frames per second")
    render.add_argument("--width", type=int, default=480, help="frame width in pixels")
    render.add_argument("--height", type=int, default=360, help="frame height in pixels")
    render.set_defaults(func=_render, interrupted="no animation was written")

    export = add_command(
        sub, "export", "export a plan.json's timed trajectory as a ROS JointTrajectory",
        "Write the plan's timed trajectory as a ROS trajectory_msgs/JointTrajectory (JSON: "
        "joint_names and points), the gripper (hand_motor_joint) as one more joint.",
        ["jaxplan export results/plan/plan.json --ros results/plan/trajectory_ros.json"],
    )  # fmt: skip
    export.add_argument("plan", metavar="PLAN_JSON", help="a plan.json written by jaxplan plan")
    export.add_argument(
        "--ros", required=True, metavar="OUT_JSON", help="where to write the JointTrajectory"
    )
    export.set_defaults(func=_export, interrupted="nothing was written")
    add_batch_command(sub, add_command)
    add_view_command(sub, add_command)
    return parser


def _scene_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scene",
        default=None,
        metavar="PATH",
        help="scene MJCF file (default: the built-in scene)",
    )


def _run_options(parser: argparse.ArgumentParser) -> None:
    cache_option(parser)
    loud = parser.add_mutually_exclusive_group()
    loud.add_argument(
        "-q", "--quiet", action="store_true", help="no progress lines (only the result)"
    )
    loud.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="one progress line per phase, also when the output is not a terminal",
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except JaxplanError as err:
        print(f"jaxplan: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\njaxplan: interrupted; {args.interrupted}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
