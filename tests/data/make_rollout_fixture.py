"""Write ``tests/data/rollout_plans.json``: planned pick-and-place trajectories for the rollout tests.

Two parts, both computed, nothing typed by hand:

- ``plans``: for each mode (one-step, two-step), ``jaxplan.plan`` on the default scene
  (8 seeds, key 0): the best seed's waypoints (start included), the pick and place waypoint
  indices, its grasp, and every converged seed's waypoints and grasps.
- ``approach``: the same converged seeds with a straight final approach. In simulation the
  planner's own candidates knock the object over on the way in: its problem lets the hand touch the
  pick object on the segment that reaches the pick, and the hand still turns by 25-50 deg there, so
  the fingers sweep into the object. Until the planner has an approach constraint, this fixture
  replaces waypoints 1-4 (the pick is waypoint 5) by the start-to-pre-grasp line and two pre-grasp
  poses with the grasp's orientation: waypoint 4 with the palm ``APPROACH[0]`` back along the
  approach axis, waypoint 3 ``APPROACH[1]`` back and ``LIFT`` higher (IK from the pick
  configuration), waypoints 1-2 a third and two thirds of the way from the start to waypoint 3.
  The rest of each plan (pick, carry, place) is the planner's.

Run from the repository root (``--reuse-plans`` keeps ``plans`` and recomputes ``approach``)::

    python tests/data/make_rollout_fixture.py            # about 1-2 minutes on 2 cores
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxplan  # noqa: E402
from jaxplan.results import run_metadata, write_json_atomic  # noqa: E402

OUT = Path(__file__).resolve().parent / "rollout_plans.json"
APPROACH = (0.08, 0.16)
"""Palm distance behind the grasp pose along the approach axis at waypoints 4 and 3 [m]."""
LIFT = 0.04
"""Extra height of the palm at waypoint 3 [m]."""
PICK = 5


def _grasp_dict(grasp) -> dict:
    return {
        "label": grasp.label,
        "pick_pos": grasp.pick_pos.tolist(),
        "pick_rot": grasp.pick_rot.tolist(),
        "place_pos": grasp.place_pos.tolist(),
        "place_rot": grasp.place_rot.tolist(),
        "palm_T_object": [grasp.palm_T_object[0].tolist(), grasp.palm_T_object[1].tolist()],
    }


def _log_rotation(r: np.ndarray) -> np.ndarray:
    angle = np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return angle / (2.0 * np.sin(angle)) * axis


def palm_ik(robot, q: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Minimum-norm Gauss-Newton steps from ``q`` to the palm pose (pos, rot)."""
    q = np.array(q, dtype=float)
    for _ in range(100):
        p, r = (np.asarray(x) for x in jaxplan.frame_pose(robot, q, "hand_palm_link"))
        err = np.concatenate([pos - p, r @ _log_rotation(r.T @ rot)])
        if np.linalg.norm(err) < 1e-12:
            break
        jac = np.asarray(jaxplan.frame_jacobian(robot, q, "hand_palm_link"))
        q = q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-12 * np.eye(6), err)
    if np.linalg.norm(err) > 1e-9:
        raise SystemExit(f"pre-grasp IK did not converge (error {np.linalg.norm(err):.2e})")
    return q


def with_approach(robot, waypoints: np.ndarray, grasp: dict) -> np.ndarray:
    """``waypoints`` with waypoints 1-4 replaced by a straight approach (module docstring)."""
    w = np.array(waypoints, dtype=float)
    pos, rot = np.array(grasp["pick_pos"]), np.array(grasp["pick_rot"])
    approach = rot[:, 2]
    w[PICK - 1] = palm_ik(robot, w[PICK], pos - APPROACH[0] * approach, rot)
    w[PICK - 2] = palm_ik(
        robot, w[PICK - 1], pos - APPROACH[1] * approach + np.array([0.0, 0.0, LIFT]), rot
    )
    for k in range(1, PICK - 2):
        w[k] = w[0] + k / (PICK - 2) * (w[PICK - 2] - w[0])
    return w


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--reuse-plans", action="store_true", help="keep the stored plans")
    args = parser.parse_args()
    scene = jaxplan.default_scene()
    robot = scene.robot
    if args.reuse_plans:
        payload = json.loads(args.out.read_text())
        payload["meta"] = run_metadata()
    else:
        from jaxplan import plan
        from jaxplan.solver import Status

        payload = {"meta": run_metadata(), "num_seeds": args.seeds, "plans": {}}
        for mode in ("one-step", "two-step"):
            result = plan(scene, mode=mode, num_seeds=args.seeds, key=0)
            if result.best is None:
                raise SystemExit(f"{mode}: no seed passed verification; cannot write the fixture")
            if result.pick_waypoint != PICK:
                raise SystemExit(f"{mode}: the pick is waypoint {result.pick_waypoint}, not {PICK}")
            converged = [int(s) for s in np.flatnonzero(result.status == Status.CONVERGED)]
            payload["plans"][mode] = {
                "best": int(result.best),
                "pick_waypoint": int(result.pick_waypoint),
                "place_waypoint": int(result.place_waypoint),
                "waypoints": result.waypoints[result.best].tolist(),
                "grasp": _grasp_dict(result.grasps[result.grasp[result.best]]),
                "converged_seeds": converged,
                "converged_waypoints": result.waypoints[converged].tolist(),
                "converged_grasps": [
                    _grasp_dict(result.grasps[result.grasp[s]]) for s in converged
                ],
                "planning_time_s": result.planning_time_s,
            }
            print(f"{mode}: best seed {result.best}, {len(converged)} converged")
    payload["approach"] = {
        "pre_grasp_distances_m": list(APPROACH),
        "lift_m": LIFT,
        "plans": {
            mode: {
                "seeds": p["converged_seeds"],
                "waypoints": [
                    with_approach(robot, np.array(w), g).tolist()
                    for w, g in zip(p["converged_waypoints"], p["converged_grasps"], strict=True)
                ],
                "grasps": p["converged_grasps"],
            }
            for mode, p in payload["plans"].items()
        },
    }
    write_json_atomic(args.out, payload)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
