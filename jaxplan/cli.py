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


def plan_record(result, scene) -> dict:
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
        "meta": run_metadata(),
    }


def _plan(args: argparse.Namespace) -> int:
    from .planner import plan
    from .results import write_json_atomic
    from .scene import load_scene

    if args.seeds < 1:
        raise ConfigurationError(f"--seeds must be at least 1; got {args.seeds}")
    scene = load_scene(args.scene)
    result = plan(scene, mode=args.mode, num_seeds=args.seeds, key=args.seed)
    record = plan_record(result, scene)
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
    print(f"  planning time {result.planning_time_s:.2f} s -> {path}")
    return 0 if result.best is not None else 1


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
    summary.add_argument(
        "--scene",
        default=None,
        metavar="PATH",
        help="scene MJCF file (default: the built-in scene)",
    )
    summary.set_defaults(func=_summary)

    from .planner import MODES

    planp = sub.add_parser(
        "plan",
        help="plan a pick-and-place in a scene and write plan.json",
        description="Plan the scene's pick-and-place (one trajectory, or two for two-step) over "
        "many seeds, verify the best in MuJoCo, and write DIR/plan.json.",
    )
    planp.add_argument(
        "--scene",
        default=None,
        metavar="PATH",
        help="scene MJCF file (default: the built-in scene)",
    )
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
    planp.set_defaults(func=_plan)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except JaxplanError as err:
        print(f"jaxplan: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
