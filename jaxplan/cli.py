"""The ``jaxplan`` command line."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .errors import JaxplanError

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
