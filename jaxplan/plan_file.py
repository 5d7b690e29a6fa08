"""The plan file (``plan.json``): one module owns its schema, writing, reading and export.

Version 2 (``SCHEMA_VERSION``) carries a ``units`` and ``frames`` block that says what its
numbers are, the scene path relative to the plan file, every seed's outcome, the returned seed's
timed trajectory once (``trajectory``: the planning joints at the control rate and the gripper
command as a timeline), the grasp in words and vectors, and, from ``jaxplan batch``, a
``batch`` block (the task, its settings and their hash, the chunk that planned it).
``jaxplan/schemas/plan.schema.json`` is its JSON Schema (``validate``); it names every field.
Files without ``schema_version`` are version 1 (written before it existed): ``read_plan``
still reads them for what they share with version 2 (waypoints, the trajectory), and says so
for anything newer it cannot read. ``ros_joint_trajectory`` exports
the trajectory as a ROS ``trajectory_msgs/JointTrajectory`` with the gripper as a joint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigurationError
from .results import atomic_output, jsonable, run_metadata

SCHEMA_VERSION = 2
SCHEMA_PATH = Path(__file__).with_name("schemas") / "plan.schema.json"
GRIPPER_JOINT = "hand_motor_joint"

UNITS = {
    "length": "m",
    "angle": "rad",
    "time": "s",
    "joint_values": "m for base_x, base_y, arm_lift_joint (prismatic); rad for the others",
    "cost": "sum over the waypoint steps of the squared joint steps [m^2 and rad^2 added]",
    "path_length": "sum over the waypoint steps of the joint-space step norm [m and rad added]",
    "tracking_error": "largest |simulated - reference| of any planning joint [m or rad]",
    "gripper": "hand_motor_joint command [rad]: 1.24 open, -0.798 grasp with effort",
}
FRAMES = {
    "world": "the scene's MJCF world frame, z up",
    "base": "base_x, base_y [m] and base_yaw [rad]: the robot base's planar pose in the world "
    "frame (the base_link origin, on the floor)",
    "poses": "pick_pose and place_pose: hand_palm_link in the world frame (its +z is the "
    "approach direction, its +-y the fingers' closing axis); quaternions w, x, y, z",
}


def _pose(pos, rot) -> dict:
    from .kinematics import mat_to_quat  # JAX: only when a plan is recorded, not read

    return {
        "position": np.asarray(pos, dtype=float).tolist(),
        "quaternion_wxyz": mat_to_quat(rot).tolist(),
    }


def _grasp_record(grasp) -> dict:
    rot = np.asarray(grasp.pick_rot)
    return {
        "label": grasp.label,
        "approach_world": rot[:, 2].tolist(),
        "finger_axis_world": rot[:, 1].tolist(),
    }


def trajectory_record(result) -> dict | None:
    """The returned seed's timed trajectory at the control rate (the planning joints in
    ``joint_names`` order) and the gripper command timeline; None if it was not simulated."""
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
    return {
        "rate_hz": float(ex.rate),
        "t": t.tolist(),
        "q": q.tolist(),
        "qd": qd.tolist(),
        "qdd": qdd.tolist(),
        "spline": "monotone" if bool(np.asarray(ex.monotone)[0]) else "natural",
        "gripper": [{"t": float(t[k]), GRIPPER_JOINT: float(gripper[k])} for k in changes],
    }


def scene_reference(scene_path: str | os.PathLike, plan_dir: str | os.PathLike) -> str:
    """The scene path as the plan file records it: relative to the plan file's folder."""
    return os.path.relpath(Path(scene_path).resolve(), Path(plan_dir).resolve())


def plan_record(result, scene, plan_dir: str | os.PathLike, perceived: bool = False) -> dict:
    """The JSON record of a plan (``plan.json`` in ``plan_dir``), schema version 2."""
    best = result.best
    shown = best if best is not None else int(np.argmin(result.cost))
    grasp = result.grasps[result.grasp[shown]]
    statuses = result.status_names()
    verdict = result.best_verdict
    seeds = []
    for s in range(len(result.status)):
        v, check = (result.verdicts[s] if result.verdicts else None), result.verifications[s]
        seeds.append(
            {
                "seed": s,
                "status": statuses[s],
                "cost": jsonable(float(result.cost[s])),
                "grasp": int(result.grasp[s]),
                "waypoints": jsonable(result.waypoints[s]),
                "verification": None if check is None else jsonable(check),
                "verdict": None if v is None else jsonable(v),
            }
        )
    return {
        "schema_version": SCHEMA_VERSION,
        "units": UNITS,
        "frames": FRAMES,
        "scene": scene_reference(scene.path, plan_dir),
        "pick_object": scene.pick_object,
        "place_target": scene.place_target,
        "mode": result.mode,
        "status": "success" if best is not None else "infeasible",
        "joint_names": list(result.joint_names),
        "waypoints": result.waypoints[best].tolist() if best is not None else None,
        "pick_waypoint": result.pick_waypoint,
        "place_waypoint": result.place_waypoint,
        "pick_pose": _pose(grasp.pick_pos, grasp.pick_rot),
        "place_pose": _pose(grasp.place_pos, grasp.place_rot),
        "grasp": _grasp_record(grasp),
        "planning_time_s": result.planning_time_s,
        "path_length": result.path_length() if best is not None else None,
        "cost": float(result.cost[best]) if best is not None else None,
        "num_seeds": len(result.status),
        "best_seed": best,
        "lowest_cost_seed": result.lowest_cost,
        "fallback_seeds": [int(x) for x in result.fallback_seeds],
        "fallback_clearance_m": result.fallback_clearance,
        "seed_status_counts": {name: statuses.count(name) for name in sorted(set(statuses))},
        "seeds": seeds,
        "perceived": perceived,
        "execution_time_s": result.execution_time_s,
        "simulation": {
            "verdict": None if verdict is None else jsonable(verdict),
            "candidate_seeds": list(result.candidate_seeds),
            "simulated_seeds": list(result.simulated_seeds),
            "simulation_time_s": result.simulation_time_s,
        },
        "trajectory": trajectory_record(result),
        "meta": run_metadata(),
    }


def write_plan(path: str | os.PathLike, record: dict) -> Path:
    """Write a plan record atomically (compact JSON: the trajectory is long)."""
    path = Path(path)
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(record, separators=(",", ":")) + "\n", encoding="utf-8")
    return path


def schema() -> dict:
    """The committed JSON Schema of plan files (version 2)."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


def validate(record: dict) -> None:
    """Raise ``ConfigurationError`` naming the first field that breaks the schema (needs the
    ``jsonschema`` package, in the test extra)."""
    import jsonschema

    try:
        jsonschema.validate(record, schema())
    except jsonschema.ValidationError as err:
        where = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        raise ConfigurationError(
            f"plan record breaks the schema at {where}: {err.message}"
        ) from err


def read_plan(path: str | os.PathLike, infeasible: bool = False) -> dict[str, Any]:
    """A plan file as a dict with ``schema_version`` set (1 for files without one) and
    ``scene`` resolved to a path; ``ConfigurationError`` if missing, not JSON, of an unknown
    version, or without waypoints (an infeasible plan has no trajectory to show or export),
    unless ``infeasible`` and it is a version 2 plan whose planning failed (its seeds can
    still be shown)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigurationError(f"plan file {str(path)!r} does not exist")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as err:
        raise ConfigurationError(f"plan file {str(path)!r} is not valid JSON: {err}") from err
    if not isinstance(record, dict):
        raise ConfigurationError(f"plan file {str(path)!r} must hold a JSON object")
    version = record.setdefault("schema_version", 1)
    if version not in (1, SCHEMA_VERSION):
        raise ConfigurationError(
            f"plan file {str(path)!r} has schema_version {version!r}; this jaxplan reads "
            f"versions 1 and {SCHEMA_VERSION}: update jaxplan"
        )
    failed = version == SCHEMA_VERSION and record.get("status") == "infeasible"
    if record.get("waypoints") is None and not (infeasible and failed):
        status = record.get("status", "unknown")
        raise ConfigurationError(
            f"plan file {str(path)!r} has no waypoints (status {status!r}): there is no plan to "
            "show; plan again (e.g. with more seeds) until it succeeds"
        )
    for field in ("pick_waypoint", "place_waypoint"):
        if not isinstance(record.get(field), int):
            raise ConfigurationError(f"plan file {str(path)!r} lacks the integer {field!r}")
    scene = record.get("scene")
    if isinstance(scene, str) and version >= 2 and not Path(scene).is_absolute():
        record["scene"] = str((path.parent / scene).resolve())
    return record


def ros_joint_trajectory(record: dict) -> dict:
    """The plan's timed trajectory as a ROS ``trajectory_msgs/JointTrajectory`` (a dict with
    ``joint_names`` and ``points``), the gripper (``hand_motor_joint``) as one more joint whose
    position is the command held since its last change (velocity and acceleration 0)."""
    trajectory = record.get("trajectory")
    if not isinstance(trajectory, dict) or trajectory.get("q") is None:
        raise ConfigurationError(
            "the plan has no timed trajectory to export (it was planned with --no-simulate); "
            "plan again with simulation on"
        )
    q = np.asarray(trajectory["q"], dtype=float)
    qd = np.asarray(trajectory["qd"], dtype=float)
    qdd = np.asarray(trajectory["qdd"], dtype=float)
    t = np.asarray(trajectory["t"], dtype=float)
    events = trajectory["gripper"]
    change_t = np.array([e["t"] for e in events])
    values = np.array([e[GRIPPER_JOINT] for e in events])
    gripper = values[np.clip(np.searchsorted(change_t, t + 1e-9, side="right") - 1, 0, None)]
    names = [*record["joint_names"], GRIPPER_JOINT]
    return {
        "joint_names": names,
        "points": [
            {
                "positions": [*q[k].tolist(), float(gripper[k])],
                "velocities": [*qd[k].tolist(), 0.0],
                "accelerations": [*qdd[k].tolist(), 0.0],
                "time_from_start": {"sec": int(t[k]), "nanosec": round(float(t[k] % 1) * 1e9)},
            }
            for k in range(len(t))
        ],
    }
