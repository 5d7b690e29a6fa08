"""An interactive browser viewer of plans: ``jaxplan view PLAN_JSON_OR_DIR [--port N]``.

``serve("results/plan/plan.json")`` starts a local web viewer (`viser <https://viser.studio>`_, the
``viewer`` extra: ``pip install -e ".[viewer]"``) and returns a ``PlanViewer``; open the URL it
prints (``http://127.0.0.1:8080`` by default) in a browser. It shows:

- the scene and the robot from the MJCF as MuJoCo compiles them (every geom of groups 0-2:
  boxes, spheres, capsules, cylinders, ellipsoids, meshes; planes as a floor grid), the pick
  object (labelled), the place target (a green ball) and the planned pick and place palm poses
  (axes); the robot's collision spheres (``models/hsr/spheres.json``) on demand;
- the returned trajectory (the plan's ``trajectory``, else its waypoints timed as the execution
  times them: ``render.replay_plan``), played and scrubbed on a time slider: the robot moves,
  the pick object rides in the palm from the pick on, and the fingers follow the gripper
  command (closing over ``CLOSE_TIME_S`` until the pads touch the object, opening over
  ``OPEN_TIME_S``); the planned palm path is drawn in blue, its waypoints as balls (green at
  the pick, red at the place);
- the simulated execution on demand ("simulated execution" box): the plan's recorded
  trajectory run in MuJoCo with ``jaxplan.rollout``'s own controls (``Simulator.tick_controls``,
  the C backend's: servos, feed-forward, the gripper command timeline; the object held by
  friction), drawn as an orange see-through robot and objects over the planned motion on the
  same time axis, its palm path in orange; if the object ends elsewhere than the plan's
  recorded verdict says (jaxplan's simulation changed since the plan was made), the state panel
  says so;
- every seed of the plan: its solver status, cost, MuJoCo verification, simulated verdict
  (executable, execution time, why not), in a table and a drop-down; the selected seed's palm
  path (the straight-line interpolation of its waypoints, which the verification checks) in
  magenta; the winner (the returned seed) starred;
- for a batch or sweep folder (``DIR/<task>/plan.json``, any folder of plan files one level
  down, with an optional ``DIR/summary.json``), a task list with each task's success, planning
  and execution time, to pick from.

The "state" panel shows what is on screen (time, gripper, palm position, the seed shown);
``PlanViewer.state()`` returns the same as a dict.

It reads plans and never writes them. A plan is validated before anything of it is shown: a
version 2 file against ``jaxplan/schemas/plan.schema.json`` (``plan_file.validate``) and every
file for the shapes that the schema cannot say (``load_plan``); a malformed one raises
``ConfigurationError`` naming the file and the field (for a batch, the task's panel says so and
shows nothing of it). It serves on ``127.0.0.1`` unless another host is asked for
(``--host 0.0.0.0``: anyone who can reach the machine can then see the plans); with ``--port 0``
or a port in use, it takes a free one and prints it.

``screenshot(plan, "viewer.png")`` saves what a browser shows (Playwright and a Chromium
executable, e.g. Debian's ``chromium``): ``jaxplan view PLAN --screenshot PNG``.

The lights are a hemisphere and a directional light without shadows (no image-based lighting):
a browser without a GPU (software WebGL) then draws the first frame in a fraction of a second
instead of tens of seconds.

This module imports only the standard library and NumPy at import time, so that the command
line's ``--help`` stays fast; viser, MuJoCo and JAX are imported when a viewer starts.
"""

from __future__ import annotations

import dataclasses
import html
import itertools
import json
import math
import os
import shutil
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigurationError, JaxplanError

DEFAULT_HOST = "127.0.0.1"
"""Loopback only: binding to other interfaces must be asked for (``--host``)."""
DEFAULT_PORT = 8080
SUMMARY_FILE = "summary.json"
PLAN_FILE = "plan.json"
SEED_TABLE_ROWS = 64
"""The seed table lists at most this many seeds (the winner and the best first)."""
PATH_POINTS_PER_SEGMENT = 8
"""Samples of each straight joint-space segment of a seed's path."""
MAX_DRAWN_POINTS = 400
"""A drawn path is resampled to at most this many points."""
VISIBLE_GROUPS = (0, 1, 2)
"""Geom groups shown (MuJoCo's viewer shows these by default)."""
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)
"""Chromium's flags for ``screenshot`` (no network use of its own, no GPU)."""

PLAN_PATH_RGB = (26, 115, 255)
SEED_PATH_RGB = (230, 30, 200)
ALL_SEEDS_RGB = (150, 150, 160)
SIM_RGB = (255, 140, 0)
WAYPOINT_RGB = (255, 204, 26)
PICK_RGB = (26, 204, 51)
PLACE_RGB = (230, 38, 38)
SPHERE_RGB = (60, 200, 255)
SIM_OPACITY = 0.4


# --------------------------------------------------------------------------- finding and reading plans


@dataclasses.dataclass(frozen=True)
class PlanEntry:
    """One plan file of what the viewer was given, as the task list shows it."""

    name: str
    """The task's name: its folder's name in a batch (the plan's folder for one plan)."""
    path: Path
    """The plan file."""
    status: str
    """``success`` or ``infeasible`` as the file says; ``unreadable``; or, for a task that left
    no plan file, the status its batch's ``summary.json`` gives (``error``, ``pending``)."""
    executable: bool | None
    """Whether the returned seed's simulated execution is executable (None: not simulated)."""
    planning_time_s: float | None
    """Planning time [s]."""
    execution_time_s: float | None
    """The returned seed's simulated execution time [s]."""
    problem: str | None = None
    """Why the file cannot be read or is missing (None if it can be read)."""
    reason: str | None = None
    """Why the task failed, as the batch's ``summary.json`` says (None if it does not)."""

    def label(self) -> str:
        """The task list's line: name, outcome and times."""
        if self.problem is not None:
            return f"{self.name} ✗ {self.status}"
        parts = [self.name, "✓" if self.status == "success" else "✗", self.status]
        if self.executable is not None:
            parts.append("executable" if self.executable else "not executable")
        if self.execution_time_s is not None:
            parts.append(f"exec {self.execution_time_s:.2f} s")
        if self.planning_time_s is not None:
            parts.append(f"plan {self.planning_time_s:.2f} s")
        return " ".join(parts[:2]) + " " + ", ".join(parts[2:])


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _entry(name: str, path: Path) -> PlanEntry:
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        return PlanEntry(name, path, "unreadable", None, None, None, f"not readable JSON: {err}")
    if not isinstance(record, dict):
        return PlanEntry(name, path, "unreadable", None, None, None, "not a JSON object")
    verdict = (record.get("simulation") or {}).get("verdict")
    executable = verdict.get("executable") if isinstance(verdict, dict) else None
    status = record.get("status")
    if status is None:  # version 1 files have no status: they hold a plan or nothing
        status = "success" if record.get("waypoints") is not None else "infeasible"
    return PlanEntry(
        name=name,
        path=path,
        status=str(status),
        executable=executable if isinstance(executable, bool) else None,
        planning_time_s=_number(record.get("planning_time_s")),
        execution_time_s=_number(record.get("execution_time_s")),
    )


def find_plans(path: str | os.PathLike) -> tuple[list[PlanEntry], dict | None]:
    """The plan files that ``path`` names and the folder's ``summary.json`` (None if there is
    none or it is not a JSON object).

    ``path`` is a plan file, a folder holding ``plan.json``, or a folder of task folders that
    hold one each (a batch or sweep: ``DIR/<task>/plan.json``, one level down, sorted by name).
    """
    path = Path(path)
    if path.is_file():
        return [_entry(path.parent.name or path.stem, path)], None
    if not path.is_dir():
        raise ConfigurationError(
            f"{str(path)!r} does not exist; give a plan.json or a folder of task folders "
            "holding plan.json files"
        )
    summary = None
    summary_path = path / SUMMARY_FILE
    if summary_path.is_file():
        try:
            loaded = json.loads(summary_path.read_text(encoding="utf-8"))
            summary = loaded if isinstance(loaded, dict) else None
        except (OSError, ValueError):
            summary = None
    if (path / PLAN_FILE).is_file():
        return [_entry(path.name, path / PLAN_FILE)], summary
    tasks = sorted(p for p in path.iterdir() if p.is_dir() and (p / PLAN_FILE).is_file())
    if not tasks:
        raise ConfigurationError(
            f"folder {str(path)!r} holds no {PLAN_FILE}, neither itself nor in a folder one "
            f"level down (DIR/<task>/{PLAN_FILE}); give a plan file or a batch folder"
        )
    entries = {p.name: _entry(p.name, p / PLAN_FILE) for p in tasks}
    # a batch's summary rows (jaxplan batch): the failure reasons, and the tasks that left no
    # plan file (an exception, or not planned yet)
    rows = summary.get("tasks") if summary else None
    for row in rows if isinstance(rows, list) else []:
        name = row.get("task") if isinstance(row, dict) else None
        if not isinstance(name, str) or not name:
            continue
        reason = row.get("reason") if isinstance(row.get("reason"), str) else None
        if name in entries:
            entries[name] = dataclasses.replace(entries[name], reason=reason)
        else:
            status = str(row.get("status") or "missing")
            entries[name] = PlanEntry(
                name, path / name / PLAN_FILE, status, None,
                _number(row.get("planning_time_s")), None,
                problem=f"no {PLAN_FILE} ({status}{': ' + reason if reason else ''})",
                reason=reason,
            )  # fmt: skip
    return [entries[n] for n in sorted(entries)], summary


def _matrix(value: Any, what: str, columns: int, rows: int | None = None, finite: bool = True):
    """``value`` as a float matrix of ``columns`` columns (and ``rows`` rows); None entries
    become NaN unless ``finite``."""
    if not isinstance(value, list) or not all(isinstance(r, list) for r in value):
        raise ConfigurationError(f"{what} must be a list of rows")
    if any(len(r) != columns for r in value):
        raise ConfigurationError(f"{what} must have {columns} values in every row")
    if rows is not None and len(value) != rows:
        raise ConfigurationError(f"{what} must have {rows} rows; got {len(value)}")
    try:
        out = np.array([[np.nan if x is None else x for x in r] for r in value], dtype=float)
    except (TypeError, ValueError) as err:
        raise ConfigurationError(f"{what} must hold numbers") from err
    out = out.reshape(len(value), columns)
    if finite and not np.all(np.isfinite(out)):
        raise ConfigurationError(f"{what} must be finite")
    return out


def _check_record(record: dict) -> None:
    """What the schema does not say: consistent shapes and indices."""
    names = record.get("joint_names")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ConfigurationError("joint_names must be a non-empty list of joint names")
    n = len(names)
    waypoints = record.get("waypoints")
    rows = None
    if waypoints is not None:
        w = _matrix(waypoints, "waypoints", n)
        rows = len(w)
        if rows < 2:
            raise ConfigurationError("waypoints must hold the start and at least one waypoint")
        for field in ("pick_waypoint", "place_waypoint"):
            if not 0 < record[field] < rows:
                raise ConfigurationError(
                    f"{field} {record[field]} must index the {rows} waypoints (1..{rows - 1})"
                )
    seeds = record.get("seeds") or []
    if not isinstance(seeds, list):
        raise ConfigurationError("seeds must be a list")
    if record.get("num_seeds") is not None and len(seeds) and record["num_seeds"] != len(seeds):
        raise ConfigurationError(
            f"num_seeds is {record['num_seeds']} but seeds lists {len(seeds)} seeds"
        )
    for i, seed in enumerate(seeds):
        if not isinstance(seed, dict):
            raise ConfigurationError(f"seeds/{i} must be an object")
        if seed.get("seed") != i:
            raise ConfigurationError(f"seeds/{i} has seed {seed.get('seed')!r}; expected {i}")
        w = _matrix(seed.get("waypoints"), f"seeds/{i}/waypoints", n, rows, finite=False)
        rows = len(w) if rows is None else rows
    for field in ("best_seed", "lowest_cost_seed"):
        value = record.get(field)
        if value is not None and seeds and not 0 <= value < len(seeds):
            raise ConfigurationError(f"{field} {value} is not one of the {len(seeds)} seeds")
    trajectory = record.get("trajectory")
    if isinstance(trajectory, dict) and trajectory.get("q") is not None:
        q = _matrix(trajectory["q"], "trajectory/q", n)
        if len(q) < 1:
            raise ConfigurationError("trajectory/q must hold at least one sample")
        for field in ("qd", "qdd"):
            if trajectory.get(field) is not None:
                _matrix(trajectory[field], f"trajectory/{field}", n, len(q))
        t = trajectory.get("t")
        if t is not None:
            t = np.asarray(t, dtype=float)
            if t.shape != (len(q),) or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
                raise ConfigurationError(
                    f"trajectory/t must be {len(q)} finite non-decreasing times (one per sample "
                    "of trajectory/q)"
                )
        events = trajectory.get("gripper") or []
        times = [e.get("t") for e in events if isinstance(e, dict)]
        if len(times) != len(events) or np.any(np.diff(np.asarray(times, dtype=float)) < 0):
            raise ConfigurationError("trajectory/gripper must be events in time order")
    scene = record.get("scene")
    if not isinstance(scene, str) or not scene:
        raise ConfigurationError("the plan does not name its scene")
    if not Path(scene).is_file():
        raise ConfigurationError(
            f"the plan's scene file {scene!r} does not exist (the scene is recorded relative "
            "to the plan file: keep them where they were written, or plan again)"
        )


def load_plan(path: str | os.PathLike) -> dict[str, Any]:
    """A plan file read (``plan_file.read_plan``; a failed version 2 plan too, whose seeds can
    still be shown), validated against the schema when it is version 2 (``plan_file.validate``)
    and checked for consistent shapes; ``ConfigurationError`` naming the file and the field if
    anything is wrong. The file is only read."""
    from .plan_file import read_plan, validate

    path = Path(path)
    record = read_plan(path, infeasible=True)
    try:
        if record["schema_version"] == 2:
            validate(record)
        _check_record(record)
    except ConfigurationError as err:
        raise ConfigurationError(f"plan file {str(path)!r} is malformed: {err}") from None
    except ImportError as err:
        raise ConfigurationError(
            f"validating plan files needs the jsonschema package ({err}); install the viewer "
            'extra: pip install -e ".[viewer]"'
        ) from err
    return record


# --------------------------------------------------------------------------- what is shown


@dataclasses.dataclass(frozen=True)
class SeedView:
    """One seed of a plan, as the viewer lists and draws it."""

    index: int
    status: str
    """The solver's status (``converged``, ``iteration_limit``, ``infeasible``, ...)."""
    cost: float | None
    verified: bool | None
    """MuJoCo's verification on the real geometry (None: not verified)."""
    executable: bool | None
    """The simulated verdict (None: not simulated)."""
    execution_time_s: float | None
    why: str
    """Why it was not returned: the first failing stage, or ``""`` for an executable seed."""
    palm_path: np.ndarray | None
    """(P, 3) palm along the straight joint-space interpolation of its waypoints [m]; None if
    its waypoints are not finite."""
    palm_waypoints: np.ndarray | None
    """(K + 1, 3) palm at its waypoints [m]."""
    winner: bool
    """The returned seed."""

    def label(self) -> str:
        """Its line in the seed drop-down."""
        star = " ★" if self.winner else ""
        if self.executable:
            text = "executable"
            if self.execution_time_s is not None:
                text += f" {self.execution_time_s:.2f} s"
        elif self.executable is False:
            text = "not executable"
        elif self.verified is False:
            text = "fails verification"
        elif self.verified:
            text = "verified, not simulated"
        elif self.status == "converged":
            text = "converged, not verified"
        else:
            text = self.status
        cost = "" if self.cost is None else f", cost {self.cost:.2f}"
        return f"seed {self.index}{star}: {text}{cost}"


@dataclasses.dataclass(frozen=True)
class PlanView:
    """A plan prepared for showing: per sample, every body's pose (NumPy, host side)."""

    name: str
    record: dict
    scene: Any
    """The ``jaxplan.scene.Scene`` it was planned in."""
    t: np.ndarray
    """(S,) sample times [s]."""
    qpos: np.ndarray
    """(S, nq) the state shown at each sample (gripper and carried object included)."""
    xpos: np.ndarray
    """(S, nbody, 3) body positions [m]."""
    xquat: np.ndarray
    """(S, nbody, 4) body orientations (w, x, y, z)."""
    gripper_command: np.ndarray
    """(S,) the gripper (hand_motor_joint) command [rad]."""
    palm_path: np.ndarray
    """(P, 3) the returned trajectory's palm path [m] (empty for a failed plan)."""
    palm_waypoints: np.ndarray
    """(K + 1, 3) the returned plan's palm at its waypoints [m] (empty for a failed plan)."""
    seeds: tuple[SeedView, ...]
    winner: int | None
    """The returned seed."""
    source: str
    """What the motion comes from: ``trajectory``, ``waypoints`` or ``start`` (a failed plan)."""
    notes: tuple[str, ...]
    """Things the viewer could not show or has to say."""


def _gripper_index(robot) -> int:
    return list(robot.aux_joint_names).index("hand_motor_joint")


def _robot_qpos(scene, q: np.ndarray, motor: np.ndarray | None = None, base=None) -> np.ndarray:
    """Full qpos (S, nq): ``base`` rows (default the start state) with the robot's joints at q
    (S, 8) and the gripper motor at ``motor`` (S,), couplings applied (``joint_values``)."""
    import jax.numpy as jnp

    from .kinematics import joint_values

    robot = scene.robot
    q = np.asarray(q, dtype=float).reshape(-1, robot.num_q)
    qpos = np.tile(scene.qpos_start, (len(q), 1)) if base is None else np.array(base, copy=True)
    aux = np.tile(np.asarray(robot.aux_default, dtype=float), (len(q), 1))
    if motor is not None:
        aux[:, _gripper_index(robot)] = motor
    values = np.asarray(joint_values(robot, jnp.asarray(q), jnp.asarray(aux)))
    qpos[:, robot.qpos_addresses(scene.model)] = values
    return qpos


def _body_poses(model, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S, nbody, 3) positions and (S, nbody, 4) quaternions of every body (``mj_kinematics``)."""
    import mujoco

    data = mujoco.MjData(model)
    xpos = np.empty((len(qpos), model.nbody, 3))
    xquat = np.empty((len(qpos), model.nbody, 4))
    for k, row in enumerate(qpos):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        xpos[k], xquat[k] = data.xpos, data.xquat
    return xpos, xquat


def _palm_points(scene, q: np.ndarray) -> np.ndarray:
    """(S, 3) palm positions at joint values q (S, 8), by MuJoCo's kinematics."""
    from .timing import PALM_FRAME

    palm = scene.model.body(PALM_FRAME).id
    qpos = _robot_qpos(scene, q)
    return _body_poses(scene.model, qpos)[0][:, palm]


def _interpolate(waypoints: np.ndarray, per_segment: int = PATH_POINTS_PER_SEGMENT) -> np.ndarray:
    """Straight joint-space segments between waypoints (K + 1, n), sampled."""
    s = np.linspace(0.0, 1.0, per_segment + 1)[:-1]
    pieces = [a + s[:, None] * (b - a) for a, b in itertools.pairwise(waypoints)]
    return np.vstack([*pieces, waypoints[-1:]])


def _seed_views(record: dict, scene) -> tuple[SeedView, ...]:
    seeds = record.get("seeds") or []
    winner = record.get("best_seed")
    finite = []
    for seed in seeds:
        w = np.array(
            [[np.nan if x is None else x for x in r] for r in seed["waypoints"]], dtype=float
        )
        finite.append(w if np.all(np.isfinite(w)) else None)
    # every seed's path in one kinematics pass
    paths = [_interpolate(w) for w in finite if w is not None]
    points = _palm_points(scene, np.vstack(paths)) if paths else np.zeros((0, 3))
    views, offset = [], 0
    for seed, w in zip(seeds, finite, strict=True):
        path = way = None
        if w is not None:
            count = (len(w) - 1) * PATH_POINTS_PER_SEGMENT + 1
            path = points[offset : offset + count]
            way = path[::PATH_POINTS_PER_SEGMENT]
            offset += count
        check, verdict = seed.get("verification"), seed.get("verdict")
        verified = None if check is None else bool(check["ok"])
        executable = None if verdict is None else bool(verdict["executable"])
        if seed["status"] != "converged":
            why = f"solver: {seed['status']}"
        elif verified is False:
            why = "verification: " + ("; ".join(check["problems"]) or "failed")
        elif executable is False:
            why = "simulation: " + ("; ".join(verdict["reasons"]) or "failed")
        elif verified is None:
            why = "not verified (not among the candidates checked)"
        elif executable is None:
            why = "not simulated"
        else:
            why = ""
        if w is None:
            why = (why + "; " if why else "") + "waypoints not finite"
        views.append(
            SeedView(
                index=int(seed["seed"]),
                status=str(seed["status"]),
                cost=_number(seed.get("cost")),
                verified=verified,
                executable=executable,
                execution_time_s=None if verdict is None else _number(verdict["execution_time_s"]),
                why=why,
                palm_path=path,
                palm_waypoints=way,
                winner=winner is not None and int(seed["seed"]) == int(winner),
            )
        )
    return tuple(views)


def _gripper_events(record: dict, t: np.ndarray, t_pick: float) -> list[tuple[float, float]]:
    from .execution import GRIPPER_CLOSED, GRIPPER_OPEN

    trajectory = record.get("trajectory")
    if isinstance(trajectory, dict) and trajectory.get("gripper"):
        return [(float(e["t"]), float(e["hand_motor_joint"])) for e in trajectory["gripper"]]
    # timed from the waypoints: the gripper closes at the pick and the replay ends at the place
    return [(float(t[0]), GRIPPER_OPEN), (float(t_pick), GRIPPER_CLOSED)]


def _command_at(events: list[tuple[float, float]], t: np.ndarray) -> np.ndarray:
    times = np.array([e[0] for e in events])
    values = np.array([e[1] for e in events])
    return values[np.clip(np.searchsorted(times, t + 1e-9, side="right") - 1, 0, None)]


def _moving_bodies(model, qpos_a: np.ndarray, qpos_b: np.ndarray) -> list[int]:
    xa = _body_poses(model, qpos_a[None])[0][0]
    xb = _body_poses(model, qpos_b[None])[0][0]
    return [b for b in range(model.nbody) if np.linalg.norm(xa[b] - xb[b]) > 1e-6]


def touch_value(scene, qpos: np.ndarray) -> float | None:
    """The gripper motor value [rad] at which the finger geoms first touch the pick object when
    the gripper closes in state ``qpos`` (MuJoCo's ``mj_geomDistance`` on the real geometry, by
    bisection); None if closing fully touches nothing (or the fingers touch it already open)."""
    import mujoco

    from .execution import GRIPPER_CLOSED, GRIPPER_OPEN

    model = scene.model
    robot = scene.robot
    q_adr = [int(model.jnt_qposadr[model.joint(n).id]) for n in robot.planning_joint_names]
    q = qpos[q_adr][None]
    open_qpos = _robot_qpos(scene, q, np.array([GRIPPER_OPEN]), base=qpos[None])[0]
    closed_qpos = _robot_qpos(scene, q, np.array([GRIPPER_CLOSED]), base=qpos[None])[0]
    fingers = set(_moving_bodies(model, open_qpos, closed_qpos))
    obj = model.body(scene.pick_object).id
    finger_geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in fingers]
    object_geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == obj]
    if not finger_geoms or not object_geoms:
        return None
    data = mujoco.MjData(model)

    def distance(motor: float) -> float:
        row = _robot_qpos(scene, q, np.array([motor]), base=qpos[None])[0]
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        return min(
            mujoco.mj_geomDistance(model, data, a, b, 0.2, None)
            for a in finger_geoms
            for b in object_geoms
        )

    lo, hi = GRIPPER_CLOSED, GRIPPER_OPEN  # distance(lo) <= 0 < distance(hi) after the checks
    if distance(lo) > 0 or distance(hi) <= 0:
        return None
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if distance(mid) > 0:
            hi = mid
        else:
            lo = mid
    return hi


def _displayed_gripper(
    events: list[tuple[float, float]], t: np.ndarray, hold: float | None
) -> np.ndarray:
    """(S,) the motor value shown: each command reached linearly (closing over
    ``CLOSE_TIME_S``, opening over ``OPEN_TIME_S``), a closing one stopped where the pads touch
    the object (``hold``)."""
    from .config import CLOSE_TIME_S, OPEN_TIME_S

    shown = np.full(len(t), events[0][1], dtype=float)
    current = events[0][1]
    for i, (t0, value) in enumerate(events[1:], start=1):
        t1 = events[i + 1][0] if i + 1 < len(events) else np.inf
        closing = value < current
        target = max(value, hold) if closing and hold is not None else value
        ramp = CLOSE_TIME_S if closing else OPEN_TIME_S
        during = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        frac = np.clip((t[during] - t0) / ramp, 0.0, 1.0)
        shown[during] = current + frac * (target - current)
        end = min(1.0, (t1 - t0) / ramp) if np.isfinite(t1) else 1.0
        current = current + end * (target - current)
    return shown


def plan_scene(record: dict, cache: dict | None = None) -> tuple[Any, str | None]:
    """The scene a plan was made in, and a note (None if there is nothing to say): its scene file
    as it is, or, for a task of ``jaxplan batch`` (a ``batch`` block with the task's
    ``settings``), that file changed as the task says (``task_file.build_scene``: moved objects,
    furniture, start, place target). ``cache``: base scenes by path, kept between calls."""
    from .scene import load_scene

    batch = record.get("batch")
    settings = batch.get("settings") if isinstance(batch, dict) else None
    if not isinstance(settings, dict):
        if cache is None:
            return load_scene(record["scene"]), None
        if record["scene"] not in cache:
            cache[record["scene"]] = load_scene(record["scene"])
        return cache[record["scene"]], None
    from .task_file import TaskSpec, build_scene, scene_digest

    fields = {k: v for k, v in settings.items() if k != "scene_sha256"}
    note = None
    if "scene" in fields:  # relative to the task file, which the plan does not locate
        fields["scene"] = record["scene"]
        digest = settings.get("scene_sha256")
        if digest and digest != scene_digest(Path(record["scene"])):
            note = "the scene file has changed since this task was planned"
    spec = TaskSpec(
        name=str(batch.get("task", "task")),
        source=str(batch.get("source", "plan.json")),
        fields=fields,
        folder=str(Path(record["scene"]).parent),
    )
    return build_scene(spec, cache), note


def build_view(record: dict, scene, name: str = "plan", note: str | None = None) -> PlanView:
    """The plan ``record`` (from ``load_plan``) prepared for showing in ``scene``."""
    from .render import replay_plan

    robot = scene.robot
    names = tuple(record["joint_names"])
    if names != tuple(robot.planning_joint_names):
        raise ConfigurationError(
            f"the plan's joint_names {list(names)} differ from the scene robot's planning "
            f"joints {list(robot.planning_joint_names)}"
        )
    notes = [] if note is None else [note]
    model = scene.model
    if record.get("waypoints") is not None:
        replay = replay_plan(record, scene)
        t, qpos, source = replay.t - replay.t[0], replay.qpos, replay.source
        palm_path, palm_waypoints = replay.palm_path, replay.palm_waypoints
        q_adr = [int(model.jnt_qposadr[model.joint(n).id]) for n in robot.planning_joint_names]
        w = np.asarray(record["waypoints"], dtype=float)
        pick_index = int(
            np.argmin(np.linalg.norm(qpos[:, q_adr] - w[record["pick_waypoint"]], axis=1))
        )
        events = _gripper_events(record, t, float(t[pick_index]))
        command = _command_at(events, t)
        closes = [k for k in range(1, len(events)) if events[k][1] < events[k - 1][1]]
        hold = None
        if closes:
            at = int(np.searchsorted(t, events[closes[0]][0] - 1e-9))
            base = qpos[min(at, len(t) - 1)].copy()
            obj_adr = int(model.jnt_qposadr[model.body_jntadr[model.body(scene.pick_object).id]])
            base[obj_adr : obj_adr + 7] = scene.qpos_start[obj_adr : obj_adr + 7]
            hold = touch_value(scene, base)
        motor = _displayed_gripper(events, t, hold)
        qpos = _robot_qpos(scene, qpos[:, q_adr], motor, base=qpos)
        if source == "waypoints":
            notes.append(
                "no recorded trajectory (planned with --no-simulate): the waypoints are timed "
                "as the execution times them, and there is no simulated execution to show"
            )
        pick_pos = np.asarray(record["pick_pose"]["position"], dtype=float)
        obj_pos = scene.body_pose(scene.pick_object)[0]
        if np.linalg.norm(pick_pos - obj_pos) > 0.15:
            notes.append(
                f"the plan's pick pose is {np.linalg.norm(pick_pos - obj_pos):.2f} m from "
                f"{scene.pick_object} in the scene shown: the plan may have been made in a "
                "changed copy of the scene (e.g. jaxplan.scenarios) that its file does not record"
            )
    else:
        t = np.zeros(1)
        qpos = scene.qpos_start[None].copy()
        palm_path = palm_waypoints = np.zeros((0, 3))
        command = np.full(1, float(robot.aux_default[_gripper_index(robot)]))
        source = "start"
        notes.append("planning failed: no trajectory to play; the seeds' paths are shown")
    xpos, xquat = _body_poses(model, qpos)
    winner = record.get("best_seed")
    return PlanView(
        name=name,
        record=record,
        scene=scene,
        t=t,
        qpos=qpos,
        xpos=xpos,
        xquat=xquat,
        gripper_command=command,
        palm_path=np.asarray(palm_path, dtype=float),
        palm_waypoints=np.asarray(palm_waypoints, dtype=float),
        seeds=_seed_views(record, scene),
        winner=None if winner is None else int(winner),
        source=source,
        notes=tuple(notes),
    )


@dataclasses.dataclass(frozen=True)
class SimulatedExecution:
    """The returned trajectory run in MuJoCo (``simulate_execution``)."""

    t: np.ndarray
    """(N,) control tick times [s]."""
    qpos: np.ndarray
    """(N, nq) simulated state at each tick."""
    xpos: np.ndarray
    """(N, nbody, 3) body positions [m]."""
    xquat: np.ndarray
    """(N, nbody, 4) body orientations."""
    palm_path: np.ndarray
    """(N, 3) the simulated palm [m]."""
    tracking_error: float
    """Largest |simulated - reference| of a planning joint over the trajectory [m or rad]."""
    object_end: np.ndarray
    """(3,) the pick object's centre at the end [m]."""
    wall_time_s: float


def recorded_execution(record: dict, scene):
    """The plan's recorded trajectory as a ``jaxplan.execution.Execution`` of one candidate:
    the waypoints re-timed by ``build_executions`` (grasp pose from ``pick_pose``, as ``plan()``
    passes it) for its layout, with the reference (``trajectory``: joints, velocities, gripper
    command timeline) and the closing, release and end ticks replaced by the recorded ones,
    held for ``SETTLE_TIME_S`` after the end. ``ConfigurationError`` without a recorded
    trajectory."""
    import mujoco

    from .config import SETTLE_TIME_S
    from .execution import GRIPPER_OPEN, build_executions

    trajectory = record.get("trajectory")
    if not isinstance(trajectory, dict) or trajectory.get("q") is None:
        raise ConfigurationError(
            "the plan has no recorded trajectory to simulate (it was planned with "
            "--no-simulate); plan again with simulation on"
        )
    rate = float(trajectory["rate_hz"])
    q = np.asarray(trajectory["q"], dtype=float)
    qd = np.asarray(trajectory["qd"], dtype=float)
    end = len(q) - 1
    extra = int(np.ceil(SETTLE_TIME_S * rate - 1e-9))
    q = np.vstack([q, np.repeat(q[-1:], extra, axis=0)])
    qd = np.vstack([qd, np.zeros((extra, qd.shape[1]))])
    events = [(float(e["t"]), float(e["hand_motor_joint"])) for e in trajectory["gripper"]]
    gripper = _command_at(events, np.arange(len(q)) / rate)
    closed = np.flatnonzero(gripper < GRIPPER_OPEN - 1e-9)
    close = int(closed[0]) if len(closed) else len(q)
    release = int(closed[-1]) + 1 if len(closed) else len(q)
    pose = record["pick_pose"]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(pose["quaternion_wxyz"], dtype=float))
    layout = build_executions(
        scene.robot,
        np.asarray(record["waypoints"], dtype=float)[None],
        mode=str(record.get("mode", "one-step")),
        pick_waypoint=int(record["pick_waypoint"]),
        place_waypoint=int(record["place_waypoint"]),
        palm_pick_pose=(np.asarray(pose["position"], dtype=float), rot.reshape(3, 3)),
        rate=rate,
        monotone=trajectory.get("spline", "natural") == "monotone",
    )
    return dataclasses.replace(
        layout,
        q_ref=q[None],
        qd_ref=qd[None],
        gripper=gripper[None],
        close_tick=np.array([close]),
        release_tick=np.array([release]),
        end_tick=np.array([end]),
    )


def simulate_execution(record: dict, scene) -> SimulatedExecution:
    """Run the plan's recorded trajectory (``recorded_execution``) in MuJoCo from the scene's
    start state with ``jaxplan.rollout``'s controls (``Simulator.tick_controls`` and
    ``step_controls``, the C backend's), keeping every tick's state. ``ConfigurationError`` if
    the plan has no recorded trajectory."""
    import mujoco
    from mujoco import rollout as mj_rollout

    from .rollout import simulator
    from .timing import PALM_FRAME

    ex = recorded_execution(record, scene)
    sim = simulator(scene)
    model = sim.model
    sub = sim.substeps_for(ex.rate)
    control = np.ascontiguousarray(sim.step_controls(sim.tick_controls(ex), sub))
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, sim.start_data, state0, full)
    start = time.perf_counter()
    state, _ = mj_rollout.rollout(
        model,
        mujoco.MjData(model),
        state0[None],
        control,
        initial_warmstart=np.zeros((1, model.nv)),
    )
    wall = time.perf_counter() - start
    off = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    ticks = np.concatenate([state0[None], state[0, sub - 1 :: sub][:-1]], axis=0)
    qpos = ticks[:, off : off + model.nq]
    xpos, xquat = _body_poses(model, qpos)
    q_adr = [int(model.jnt_qposadr[model.joint(n).id]) for n in scene.robot.planning_joint_names]
    reference = int(np.asarray(ex.end_tick)[0]) + 1
    error = float(np.abs(qpos[:reference, q_adr] - np.asarray(ex.q_ref)[0, :reference]).max())
    return SimulatedExecution(
        t=np.arange(len(qpos)) / ex.rate,
        qpos=qpos,
        xpos=xpos,
        xquat=xquat,
        palm_path=xpos[:, model.body(PALM_FRAME).id],
        tracking_error=error,
        object_end=xpos[-1, model.body(scene.pick_object).id].copy(),
        wall_time_s=wall,
    )


# --------------------------------------------------------------------------- drawing helpers


def _rgb(rgba) -> tuple[tuple[int, int, int], float | None]:
    rgba = np.clip(np.asarray(rgba, dtype=float), 0.0, 1.0)
    colour = tuple(round(255 * float(c)) for c in rgba[:3])
    return colour, (None if rgba[3] >= 1.0 else float(rgba[3]))


def _resample(points: np.ndarray, count: int = MAX_DRAWN_POINTS) -> np.ndarray:
    if len(points) <= count:
        return points
    keep = np.unique(np.rint(np.linspace(0, len(points) - 1, count)).astype(int))
    return points[keep]


def _segments(points: np.ndarray) -> np.ndarray:
    """(N - 1, 2, 3) line segments joining consecutive points."""
    points = _resample(np.asarray(points, dtype=float))
    return np.stack([points[:-1], points[1:]], axis=1)


def _add_geom(scene_api, name: str, model, g: int, colour=None, opacity=None) -> Any | None:
    """A geom of the compiled model as a viser node in its body's frame; None for a type that is
    not drawn (height fields, SDFs)."""
    import mujoco
    import trimesh

    kind = int(model.geom_type[g])
    size = np.asarray(model.geom_size[g], dtype=float)
    rgba = model.mat_rgba[model.geom_matid[g]] if model.geom_matid[g] >= 0 else model.geom_rgba[g]
    own_colour, own_opacity = _rgb(rgba)
    colour = own_colour if colour is None else colour
    opacity = own_opacity if opacity is None else opacity
    pose = dict(position=tuple(model.geom_pos[g]), wxyz=tuple(model.geom_quat[g]))
    look = dict(color=colour, opacity=opacity)
    T = mujoco.mjtGeom
    if kind == T.mjGEOM_PLANE:
        width = 2 * size[0] if size[0] > 0 else 10.0
        height = 2 * size[1] if size[1] > 0 else 10.0
        return scene_api.add_grid(
            name, width=width, height=height, cell_size=0.25, section_size=1.0,
            plane_color=colour, plane_opacity=0.35, **pose,
        )  # fmt: skip
    if kind == T.mjGEOM_BOX:
        return scene_api.add_box(name, dimensions=tuple(2 * size), **look, **pose)
    if kind == T.mjGEOM_SPHERE:
        return scene_api.add_icosphere(name, radius=float(size[0]), **look, **pose)
    if kind == T.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 16])
    elif kind == T.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    elif kind == T.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=3)
        mesh.apply_scale(size)
    elif kind == T.mjGEOM_MESH:
        m = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        mesh = trimesh.Trimesh(model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf])
    else:
        return None
    return scene_api.add_mesh_simple(
        name, vertices=np.asarray(mesh.vertices, dtype=np.float32),
        faces=np.asarray(mesh.faces, dtype=np.uint32), **look, **pose,
    )  # fmt: skip


_TABLE_BOX = "font-size: 0.72em; line-height: 1.25; max-height: 22em; overflow-y: auto"


def _html_table(header: Sequence[str], rows: Sequence[Sequence[str]], marked: set[int]) -> str:
    """A compact HTML table; rows in ``marked`` highlighted (the winner)."""
    cell = "padding: 1px 4px; text-align: left; vertical-align: top"
    head = "".join(f'<th style="{cell}">{html.escape(h)}</th>' for h in header)
    body = []
    for i, row in enumerate(rows):
        style = ' style="background: #fff3bf; font-weight: 600"' if i in marked else ""
        cells = "".join(f'<td style="{cell}">{html.escape(str(c))}</td>' for c in row)
        body.append(f"<tr{style}>{cells}</tr>")
    return (
        f'<table style="border-collapse: collapse; width: 100%"><tr>{head}</tr>'
        + "".join(body)
        + "</table>"
    )


def _md_cell(text: str) -> str:
    return str(text).replace("|", "/").replace("\n", " ")


# --------------------------------------------------------------------------- the viewer


class PlanViewer:
    """A running viewer (see the module docstring). ``serve`` starts one."""

    def __init__(
        self,
        entries: Sequence[PlanEntry],
        summary: dict | None,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        first: PlanView | None = None,
    ):
        import viser

        self.entries = list(entries)
        self.summary = summary
        self._lock = threading.RLock()
        self._scenes: dict[str, Any] = {}
        self._view: PlanView | None = None
        self._problem: str | None = None
        self._task = 0
        self._index = 0
        self._seed: int | None = None
        self._sim: SimulatedExecution | None = None
        self._sim_cache: dict[int, SimulatedExecution] = {}
        self._nodes: list[Any] = []
        self._task_nodes: dict[str, Any] = {}
        self._playing = False
        self._stop = threading.Event()
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self._light()
        self._build_gui()
        self._show_task(0, first)
        self._player = threading.Thread(target=self._play_loop, name="jaxplan-view", daemon=True)
        self._player.start()

    # ------------------------------------------------------------------- public face

    @property
    def url(self) -> str:
        """Where a browser opens the viewer."""
        host = self.server.get_host()
        shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
        shown = f"[{shown}]" if ":" in shown else shown
        return f"http://{shown}:{self.server.get_port()}"

    @property
    def port(self) -> int:
        return self.server.get_port()

    def set_time(self, t: float) -> None:
        """Show the plan at time ``t`` [s] (as the slider does)."""
        # assigning a GUI value runs its callback (here, in this thread) as a click would
        self._time_slider.value = float(np.clip(t, self._time_slider.min, self._time_slider.max))

    def select_seed(self, seed: int) -> None:
        """Draw seed ``seed``'s path (as the seed drop-down does)."""
        view = self._require_view()
        labels = {s.index: s.label() for s in view.seeds}
        if seed not in labels:
            raise ConfigurationError(
                f"seed {seed} is not one of the plan's seeds 0..{len(view.seeds) - 1}"
            )
        self._seed_dropdown.value = labels[seed]

    def select_task(self, task: int | str) -> None:
        """Show task ``task`` (its index or name) of a batch."""
        names = [e.name for e in self.entries]
        index = names.index(task) if isinstance(task, str) and task in names else task
        if not isinstance(index, int) or not 0 <= index < len(self.entries):
            raise ConfigurationError(f"unknown task {task!r}; valid: {', '.join(names)}")
        if self._task_dropdown is not None:
            self._task_dropdown.value = self.entries[index].label()
        elif index != self._task:
            self._show_task(index)

    def show_simulation(self, on: bool = True) -> None:
        """Show (or hide) the simulated execution over the planned motion."""
        self._sim_box.value = bool(on)

    def state(self) -> dict[str, Any]:
        """What is on screen: task, time, sample, gripper, palm, seed shown, simulation."""
        with self._lock:
            view = self._view
            out: dict[str, Any] = {
                "task": self.entries[self._task].name,
                "problem": self._problem,
                "time_s": float(self._time_slider.value),
            }
            if view is None:
                return out
            from .timing import PALM_FRAME

            k = self._index
            palm = view.scene.model.body(PALM_FRAME).id
            seed = self._seed_view()
            out.update(
                sample=k,
                duration_s=float(view.t[-1]),
                source=view.source,
                notes=list(view.notes),
                palm=view.xpos[k, palm].tolist(),
                qpos=view.qpos[k].tolist(),
                gripper_command=float(view.gripper_command[k]),
                seed=None if seed is None else seed.index,
                winner=view.winner,
                seed_path=None
                if seed is None or seed.palm_path is None
                else seed.palm_path.tolist(),
                simulation=self._sim is not None,
                spheres=bool(self._spheres_box.value),
            )
            if self._sim is not None:
                j = min(
                    int(np.searchsorted(self._sim.t, view.t[k] + 1e-9) - 1), len(self._sim.t) - 1
                )
                out["simulated_palm"] = self._sim.palm_path[max(j, 0)].tolist()
                out["simulation_differs_m"] = self._sim_differs(view, self._sim)
            return out

    def state_summary(self) -> dict[str, str]:
        """The state in a few words (task, time, seed shown, simulation), for a figure's record."""
        state = self.state()
        keys = ("task", "time_s", "seed", "winner", "simulation", "spheres")
        return {k: str(state.get(k)) for k in keys}

    def close(self) -> None:
        """Stop the server and the player."""
        self._stop.set()
        self.server.stop()
        self._player.join(timeout=2.0)

    def __enter__(self) -> PlanViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _light(self) -> None:
        """Plain lights instead of viser's image-based lighting, whose prefiltering takes tens
        of seconds in a browser without a GPU (software WebGL)."""
        api = self.server.scene
        api.configure_environment_map(None)
        api.configure_default_lights(False)
        api.add_light_hemisphere(
            "/lights/sky", sky_color=(255, 255, 255), ground_color=(140, 130, 120), intensity=2.2,
            wxyz=(0.7071068, 0.7071068, 0.0, 0.0),
        )  # fmt: skip
        api.add_light_directional(
            "/lights/sun", intensity=1.6, cast_shadow=False, position=(1.5, -2.0, 4.0)
        )

    # ------------------------------------------------------------------- GUI

    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", dark_mode=False, show_share_button=False)
        self._task_dropdown = None
        if len(self.entries) > 1:
            with gui.add_folder("Tasks"):
                self._task_dropdown = gui.add_dropdown(
                    "task", [e.label() for e in self.entries], initial_value=self.entries[0].label()
                )
                self._task_dropdown.on_update(lambda _: self._on_task())
                self._tasks_html = gui.add_html(self._tasks_table())
        with gui.add_folder("Plan"):
            self._plan_md = gui.add_markdown("loading ...")
        with gui.add_folder("Playback"):
            self._time_slider = gui.add_slider(
                "time [s]", min=0.0, max=1.0, step=0.01, initial_value=0.0
            )
            self._time_slider.on_update(lambda _: self._update_time(self._time_slider.value))
            self._play_button = gui.add_button("play")
            self._play_button.on_click(lambda _: self._toggle_play())
            self._speed = gui.add_slider("speed", min=0.25, max=4.0, step=0.25, initial_value=1.0)
        with gui.add_folder("Seeds"):
            self._seed_dropdown = gui.add_dropdown("seed", ["(none)"])
            self._seed_dropdown.on_update(lambda _: self._on_seed())
            self._all_seeds_box = gui.add_checkbox("all seeds' paths", False)
            self._all_seeds_box.on_update(lambda _: self._update_all_seeds())
            self._seeds_html = gui.add_html("")
        with gui.add_folder("Show"):
            self._spheres_box = gui.add_checkbox("collision spheres", False)
            self._spheres_box.on_update(lambda _: self._update_spheres())
            self._sim_box = gui.add_checkbox("simulated execution", False)
            self._sim_box.on_update(lambda _: self._update_sim(self._sim_box.value))
        with gui.add_folder("State"):
            self._state_md = gui.add_markdown("")

    def _tasks_table(self) -> str:
        rows = []
        for e in self.entries:
            ex = "" if e.executable is None else ("yes" if e.executable else "no")
            pt = "" if e.planning_time_s is None else f"{e.planning_time_s:.2f}"
            et = "" if e.execution_time_s is None else f"{e.execution_time_s:.2f}"
            rows.append([e.name, e.status, ex, pt, et, e.problem or e.reason or ""])
        ok = sum(e.status == "success" for e in self.entries)
        text = f"<p>{ok} of {len(self.entries)} tasks planned</p>" + _html_table(
            ["task", "plan", "executable", "planning [s]", "execution [s]", "why not"], rows, set()
        )
        if self.summary:
            scalars = [
                f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                for k, v in self.summary.items()
                if isinstance(v, int | float | str) and not isinstance(v, bool) and len(str(v)) < 40
            ]
            if scalars:
                text += f"<p>{SUMMARY_FILE}: " + html.escape("; ".join(scalars[:12])) + "</p>"
        return f'<div style="{_TABLE_BOX}">{text}</div>'

    def _on_task(self) -> None:
        labels = [e.label() for e in self.entries]
        self._show_task(labels.index(self._task_dropdown.value))

    def _on_seed(self) -> None:
        view = self._view
        if view is None:
            return
        for s in view.seeds:
            if s.label() == self._seed_dropdown.value:
                self._update_seed(s.index)
                return

    def _toggle_play(self) -> None:
        with self._lock:
            self._playing = not self._playing
            if self._playing and self._time_slider.value >= self._time_slider.max - 1e-9:
                self._time_slider.value = 0.0
            self._play_button.label = "pause" if self._playing else "play"

    def _play_loop(self) -> None:
        period = 0.05
        while not self._stop.wait(period):
            if not self._playing:
                continue
            with self._lock:
                t = self._time_slider.value + period * float(self._speed.value)
                if t >= self._time_slider.max:
                    t = self._time_slider.max
                    self._playing = False
                    self._play_button.label = "play"
                self._time_slider.value = round(t, 2)

    # ------------------------------------------------------------------- loading a task

    def _require_view(self) -> PlanView:
        if self._view is None:
            raise ConfigurationError(f"task {self.entries[self._task].name!r}: {self._problem}")
        return self._view

    def _load(self, index: int) -> PlanView:
        entry = self.entries[index]
        if entry.problem is not None:
            raise ConfigurationError(f"plan file {str(entry.path)!r} is {entry.problem}")
        record = load_plan(entry.path)
        scene, note = _scene_and_note(record, self._scenes)
        return build_view(record, scene, entry.name, note)

    def _show_task(self, index: int, view: PlanView | None = None) -> None:
        with self._lock:
            self._playing = False
            self._sim_box.value = False
            self._view, self._task, self._index, self._seed = None, index, 0, None
            self._sim = None
            self._sim_cache.clear()
            self._clear()
            try:
                view = view if view is not None else self._load(index)
                self._problem = None
            except JaxplanError as err:
                self._problem = str(err)
                self._plan_md.content = (
                    f"**{_md_cell(self.entries[index].name)}: not shown.** {err}"
                )
                self._seeds_html.content = ""
                self._seed_dropdown.options = ["(none)"]
                self._state_md.content = "nothing shown"
                return
            self._view = view
            self._draw_scene(view)
            self._plan_md.content = self._plan_text(view)
            self._seeds_html.content = self._seeds_table(view)
            order = self._seed_order(view)
            self._seed_dropdown.options = [s.label() for s in order] or ["(none)"]
            self._time_slider.max = max(float(view.t[-1]), 0.01)
            self._time_slider.disabled = len(view.t) < 2
            self._sim_box.disabled = not isinstance(view.record.get("trajectory"), dict)
            self._time_slider.value = 0.0
            if order:
                self._seed_dropdown.value = order[0].label()
                self._update_seed(order[0].index)
            self._update_all_seeds()
            self._update_time(0.0)
            self._set_camera(view)

    def _clear(self) -> None:
        for node in reversed(self._nodes):  # children before their parent frames
            node.remove()
        self._nodes.clear()
        self._task_nodes.clear()

    def _drop(self, which: Callable[[str], bool]) -> None:
        """Remove the nodes whose keys ``which`` accepts, children before their parents."""
        gone = {id(self._task_nodes.pop(key)) for key in list(self._task_nodes) if which(key)}
        for node in reversed(self._nodes):  # handles compare by value: go by identity
            if id(node) in gone:
                node.remove()
        self._nodes = [n for n in self._nodes if id(n) not in gone]

    def _node(self, handle, key: str | None = None):
        if handle is not None:
            self._nodes.append(handle)
            if key is not None:
                self._task_nodes[key] = handle
        return handle

    def _draw_scene(self, view: PlanView) -> None:
        scene = view.scene
        model = scene.model
        api = self.server.scene
        self._body_frames: dict[int, Any] = {}
        self._moving = [b for b in range(1, model.nbody) if int(model.body_weldid[b]) != 0]
        for b in range(model.nbody):
            name = f"/bodies/b{b}"
            frame = self._node(api.add_frame(name, show_axes=False))
            frame.position, frame.wxyz = view.xpos[0, b], view.xquat[0, b]
            self._body_frames[b] = frame
        for g in range(model.ngeom):
            if int(model.geom_group[g]) not in VISIBLE_GROUPS:
                continue
            rgba = (
                model.mat_rgba[model.geom_matid[g]]
                if model.geom_matid[g] >= 0
                else model.geom_rgba[g]
            )
            if rgba[3] <= 0:
                continue
            self._node(_add_geom(api, f"/bodies/b{int(model.geom_bodyid[g])}/g{g}", model, g))
        # the robot's collision spheres, hidden until asked for
        spheres = scene.spheres
        self._sphere_nodes = []
        bodies = [model.body(n).id for n in scene.robot.body_names]
        for i, (link, centre, radius) in enumerate(
            zip(
                np.asarray(spheres.body),
                np.asarray(spheres.center),
                np.asarray(spheres.radius),
                strict=True,
            )
        ):
            node = api.add_icosphere(
                f"/bodies/b{bodies[int(link)]}/sphere{i}", radius=float(radius),
                color=SPHERE_RGB, opacity=0.45, subdivisions=2, position=tuple(centre),
                visible=bool(self._spheres_box.value), cast_shadow=False,
            )  # fmt: skip
            self._sphere_nodes.append(self._node(node))
        # task markers: place target, pick object label, pick and place palm poses
        record = view.record
        place = scene.site_pose(scene.place_target)[0]
        self._node(api.add_icosphere("/markers/place_target", radius=0.03, color=PICK_RGB, opacity=0.5, position=tuple(place), cast_shadow=False))  # fmt: skip
        self._node(api.add_label("/markers/place_target/label", f"place target ({scene.place_target})", position=(0, 0, 0.05)))  # fmt: skip
        obj = model.body(scene.pick_object).id
        self._node(api.add_label(f"/bodies/b{obj}/label", f"pick object ({scene.pick_object})", position=(0, 0, 0.12)))  # fmt: skip
        for key in ("pick_pose", "place_pose"):
            pose = record.get(key)
            if isinstance(pose, dict):
                self._node(api.add_frame(
                    f"/markers/{key}", axes_length=0.08, axes_radius=0.004,
                    position=tuple(pose["position"]), wxyz=tuple(pose["quaternion_wxyz"]),
                ))  # fmt: skip
        # the returned plan's palm path and waypoints
        if len(view.palm_path) > 1:
            self._node(api.add_line_segments("/paths/plan", _segments(view.palm_path), PLAN_PATH_RGB, thickness=4.0, thickness_units="screen"))  # fmt: skip
        pick, place_k = record.get("pick_waypoint"), record.get("place_waypoint")
        for i, p in enumerate(view.palm_waypoints):
            colour, radius = WAYPOINT_RGB, 0.012
            if i == pick:
                colour, radius = PICK_RGB, 0.022
            elif i == place_k:
                colour, radius = PLACE_RGB, 0.022
            self._node(api.add_icosphere(f"/paths/plan_waypoints/w{i}", radius=radius, color=colour, position=tuple(p), cast_shadow=False))  # fmt: skip

    def _set_camera(self, view: PlanView) -> None:
        model = view.scene.model
        base = view.xpos[:, model.body(view.scene.robot.body_names[0]).id]
        points = np.vstack([view.palm_path.reshape(-1, 3), base + np.array([0.0, 0.0, 0.5])])
        for s in view.seeds:
            if s.palm_path is not None and s.winner:
                points = np.vstack([points, s.palm_path])
        low, high = points.min(axis=0), points.max(axis=0)
        look = 0.5 * (low + high)
        distance = float(max(2.4, 1.9 * np.max(high - low)))
        az, el = np.radians(120.0), np.radians(-25.0)
        forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        position = look - distance * forward
        self.server.initial_camera.position = tuple(position)
        self.server.initial_camera.look_at = tuple(look)
        for client in self.server.get_clients().values():
            client.camera.position = tuple(position)
            client.camera.look_at = tuple(look)

    # ------------------------------------------------------------------- text

    def _plan_text(self, view: PlanView) -> str:
        r = view.record
        lines = [
            f"**{_md_cell(view.name)}**: {r.get('mode', '?')} plan, **{r.get('status', '?')}**"
        ]
        lines.append(
            f"scene {_md_cell(Path(r['scene']).name)}: pick "
            f"{_md_cell(view.scene.pick_object)} to {_md_cell(view.scene.place_target)}"
        )
        if view.winner is not None:
            lines.append(f"returned seed **{view.winner} ★**")
        facts = []
        for key, label, unit in (
            ("planning_time_s", "planning", " s"),
            ("execution_time_s", "simulated execution", " s"),
            ("cost", "cost", ""),
            ("path_length", "path length", ""),
        ):
            value = _number(r.get(key))
            if value is not None:
                facts.append(f"{label} {value:.2f}{unit}")
        if facts:
            lines.append(", ".join(facts))
        counts = r.get("seed_status_counts")
        if isinstance(counts, dict) and counts:
            lines.append("seeds: " + ", ".join(f"{n} {k}" for k, n in counts.items()))
        verdict = (r.get("simulation") or {}).get("verdict")
        if isinstance(verdict, dict):
            why = "; ".join(verdict.get("reasons") or [])
            lines.append(
                "simulated: "
                + ("executable" if verdict.get("executable") else f"not executable ({why})")
            )
        if isinstance(r.get("grasp"), dict):
            lines.append(f"grasp: {_md_cell(r['grasp'].get('label', ''))}")
        lines.append(f"motion shown: {view.source}")
        lines += [f"*{_md_cell(n)}*" for n in view.notes]
        return "\n\n".join(lines)

    @staticmethod
    def _seed_order(view: PlanView) -> list[SeedView]:
        def rank(s: SeedView):
            return (
                not s.winner,
                s.executable is not True,
                s.execution_time_s if s.execution_time_s is not None else math.inf,
                s.verified is not True,
                s.status != "converged",
                s.cost if s.cost is not None else math.inf,
                s.index,
            )

        return sorted(view.seeds, key=rank)

    def _seeds_table(self, view: PlanView) -> str:
        if not view.seeds:
            return "<p>the plan file lists no seeds (schema version 1)</p>"
        order = self._seed_order(view)
        yes = {True: "yes", False: "no", None: "–"}
        rows = []
        for s in order[:SEED_TABLE_ROWS]:
            cost = "–" if s.cost is None else f"{s.cost:.2f}"
            ex = "–" if s.execution_time_s is None else f"{s.execution_time_s:.2f}"
            rows.append(
                [f"{s.index} ★" if s.winner else str(s.index), s.status, cost,
                 yes[s.verified], yes[s.executable], ex, s.why]
            )  # fmt: skip
        winner = {i for i, s in enumerate(order[:SEED_TABLE_ROWS]) if s.winner}
        text = _html_table(
            ["seed", "solver", "cost", "verified", "executable", "exec [s]", "why not"],
            rows,
            winner,
        )
        if len(order) > SEED_TABLE_ROWS:
            text += f"<p>{len(order) - SEED_TABLE_ROWS} more seeds in the drop-down</p>"
        return f'<div style="{_TABLE_BOX}">{text}</div>'

    def _seed_view(self) -> SeedView | None:
        view = self._view
        if view is None or self._seed is None:
            return None
        return next((s for s in view.seeds if s.index == self._seed), None)

    def _update_state_text(self) -> None:
        view = self._view
        if view is None:
            return
        from .execution import GRIPPER_OPEN
        from .timing import PALM_FRAME

        k = self._index
        palm = view.xpos[k, view.scene.model.body(PALM_FRAME).id]
        command = float(view.gripper_command[k])
        gripper = "open" if command >= GRIPPER_OPEN - 1e-6 else "closed"
        seed = self._seed_view()
        seed_text = (
            "none" if seed is None else f"{seed.index}{' ★ (returned)' if seed.winner else ''}"
        )
        lines = [
            f"**t = {view.t[k]:.2f} s** of {view.t[-1]:.2f} s (sample {k})",
            f"gripper: {gripper} (command {command:+.3f} rad)",
            f"palm: ({palm[0]:.3f}, {palm[1]:.3f}, {palm[2]:.3f}) m",
            f"seed shown: {seed_text}",
        ]
        if self._sim is not None:
            j = int(
                np.clip(np.searchsorted(self._sim.t, view.t[k] + 1e-9) - 1, 0, len(self._sim.t) - 1)
            )
            off = np.linalg.norm(self._sim.palm_path[j] - palm)
            lines.append(
                f"simulated execution: shown, palm {1000 * off:.1f} mm from the plan (largest "
                f"joint tracking error {self._sim.tracking_error:.4f})"
            )
            differs = self._sim_differs(view, self._sim)
            if differs is not None:
                lines.append(
                    f"*this simulation differs from the one recorded in the plan: the object ends "
                    f"{differs:.3f} m from where it did then (jaxplan's simulation has changed "
                    "since the plan was made)*"
                )
        else:
            lines.append("simulated execution: off")
        self._state_md.content = "\n\n".join(lines)

    @staticmethod
    def _sim_differs(view: PlanView, sim: SimulatedExecution) -> float | None:
        """How far [m] the simulated object ends from where the plan's recorded verdict says
        it ended, if more than 1 cm; None if as recorded (or nothing was recorded)."""
        verdict = (view.record.get("simulation") or {}).get("verdict")
        end = verdict.get("final_object_pos") if isinstance(verdict, dict) else None
        if not isinstance(end, list) or len(end) != 3 or any(x is None for x in end):
            return None
        distance = float(np.linalg.norm(sim.object_end - np.asarray(end, dtype=float)))
        return distance if distance > 0.01 else None

    # ------------------------------------------------------------------- updates

    def _update_time(self, value: float) -> None:
        with self._lock:
            view = self._view
            if view is None:
                return
            k = int(np.clip(np.searchsorted(view.t, float(value) + 1e-9) - 1, 0, len(view.t) - 1))
            self._index = k
            with self.server.atomic():
                for b in self._moving:
                    frame = self._body_frames[b]
                    frame.position, frame.wxyz = view.xpos[k, b], view.xquat[k, b]
                if self._sim is not None:
                    sim = self._sim
                    j = int(
                        np.clip(np.searchsorted(sim.t, view.t[k] + 1e-9) - 1, 0, len(sim.t) - 1)
                    )
                    for b, frame in self._sim_frames.items():
                        frame.position, frame.wxyz = sim.xpos[j, b], sim.xquat[j, b]
            self._update_state_text()

    def _update_seed(self, seed: int) -> None:
        with self._lock:
            view = self._view
            if view is None:
                return
            self._seed = seed
            self._drop(lambda key: key in ("seed_path", "seed_waypoints"))
            s = self._seed_view()
            api = self.server.scene
            if s is not None and s.palm_path is not None:
                self._node(api.add_line_segments("/paths/seed", _segments(s.palm_path), SEED_PATH_RGB, thickness=3.0, thickness_units="screen"), "seed_path")  # fmt: skip
                colours = np.tile(
                    np.array(SEED_PATH_RGB, dtype=np.uint8), (len(s.palm_waypoints), 1)
                )
                self._node(api.add_point_cloud("/paths/seed_waypoints", points=s.palm_waypoints.astype(np.float32), colors=colours, point_size=0.025, point_shape="circle"), "seed_waypoints")  # fmt: skip
            self._update_state_text()

    def _update_all_seeds(self) -> None:
        with self._lock:
            self._drop(lambda key: key == "all_seeds")
            view = self._view
            if view is None or not self._all_seeds_box.value:
                return
            segments = [_segments(s.palm_path) for s in view.seeds if s.palm_path is not None]
            if segments:
                self._node(self.server.scene.add_line_segments("/paths/all_seeds", np.concatenate(segments), ALL_SEEDS_RGB, thickness=1.5, thickness_units="screen"), "all_seeds")  # fmt: skip

    def _update_spheres(self) -> None:
        with self._lock, self.server.atomic():
            for node in getattr(self, "_sphere_nodes", []):
                node.visible = bool(self._spheres_box.value)

    def _update_sim(self, on: bool) -> None:
        with self._lock:
            self._drop(lambda key: key.startswith("sim"))
            self._sim = None
            self._sim_frames = {}
            view = self._view
            if not on or view is None:
                self._update_state_text()
                return
            try:
                if self._task not in self._sim_cache:
                    self._state_md.content = "simulating the execution in MuJoCo ..."
                    self._sim_cache[self._task] = simulate_execution(view.record, view.scene)
            except JaxplanError as err:
                self._state_md.content = f"simulated execution not shown: {err}"
                return
            sim = self._sim_cache[self._task]
            model = view.scene.model
            api = self.server.scene
            for b in self._moving:
                frame = self._node(api.add_frame(f"/sim/b{b}", show_axes=False), f"sim_frame{b}")
                self._sim_frames[b] = frame
            for g in range(model.ngeom):
                b = int(model.geom_bodyid[g])
                if b in self._sim_frames and int(model.geom_group[g]) in VISIBLE_GROUPS:
                    self._node(_add_geom(api, f"/sim/b{b}/g{g}", model, g, SIM_RGB, SIM_OPACITY), f"sim_geom{g}")  # fmt: skip
            self._node(api.add_line_segments("/paths/sim", _segments(sim.palm_path), SIM_RGB, thickness=3.0, thickness_units="screen"), "sim_path")  # fmt: skip
            self._sim = sim
            self._update_time(self._time_slider.value)


# --------------------------------------------------------------------------- entry points


def _scene_and_note(record: dict, cache: dict | None) -> tuple[Any, str | None]:
    """``plan_scene``, its errors in a plan viewer's words."""
    try:
        return plan_scene(record, cache)
    except JaxplanError as err:
        raise ConfigurationError(f"the plan's scene could not be built: {err}") from err


def _require_viser() -> None:
    try:
        import viser  # noqa: F401
    except ImportError as err:
        raise ConfigurationError(
            f"the viewer needs viser ({err}); install the viewer extra: "
            'pip install -e ".[viewer]"  (or pip install "jaxplan[viewer]")'
        ) from err


def serve(
    path: str | os.PathLike, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT
) -> PlanViewer:
    """Start a viewer of a plan file or a batch folder (see ``find_plans``) and return it
    (non-blocking; ``close()`` stops it). A single plan is read and validated before the server
    starts, so a malformed one raises ``ConfigurationError`` and serves nothing."""
    if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
        raise ConfigurationError(f"port must be an integer from 0 to 65535; got {port!r}")
    _require_viser()
    entries, summary = find_plans(path)
    first = None
    if len(entries) == 1:
        entry = entries[0]
        record = load_plan(entry.path)
        scene, note = _scene_and_note(record, None)
        first = build_view(record, scene, entry.name, note)
    return PlanViewer(entries, summary, host=host, port=port, first=first)


def find_chromium(executable: str | None = None) -> str:
    """A Chromium executable: ``executable``, else ``$JAXPLAN_CHROMIUM``, else ``chromium`` or
    ``chromium-browser`` or ``google-chrome`` on ``PATH``; ``ConfigurationError`` if none."""
    candidates = [executable] if executable else []
    if os.environ.get("JAXPLAN_CHROMIUM"):
        candidates.append(os.environ["JAXPLAN_CHROMIUM"])
    candidates += ["chromium", "chromium-browser", "google-chrome"]
    for name in candidates:
        found = shutil.which(name) if name else None
        if found:
            return found
    raise ConfigurationError(
        "no Chromium executable found (tried " + ", ".join(c for c in candidates if c) + "); "
        "install one (Debian: apt-get install chromium) or set JAXPLAN_CHROMIUM"
    )


def screenshot(
    path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    time_s: float | None = None,
    seed: int | None = None,
    task: int | str | None = None,
    spheres: bool = False,
    simulation: bool = False,
    width: int = 1400,
    height: int = 850,
    browser: str | None = None,
) -> Path:
    """Save a PNG of the viewer of ``path`` as headless Chromium shows it (Playwright, the
    ``test`` extra, driving a local Chromium: ``find_chromium``), at ``time_s`` (default: the
    pick), ``seed`` drawn (default: the returned one), a batch's ``task``."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as err:
        raise ConfigurationError(
            f"screenshots need Playwright ({err}): pip install playwright (no browser download "
            "needed: a local Chromium is used)"
        ) from err
    executable = find_chromium(browser)
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ConfigurationError(f"the screenshot {str(out)!r} must be a .png file")
    viewer = serve(path, host=DEFAULT_HOST, port=0)
    try:
        if task is not None:
            viewer.select_task(task)
        view = viewer._require_view()
        if seed is not None:
            viewer.select_seed(seed)
        if time_s is None:
            events = (view.record.get("trajectory") or {}).get("gripper") or []
            time_s = events[1]["t"] + 0.6 if len(events) > 1 else 0.5 * float(view.t[-1])
        viewer.set_time(float(time_s))
        if spheres:
            viewer._spheres_box.value = True
        if simulation:
            viewer.show_simulation(True)
        with sync_playwright() as pw:
            chromium = pw.chromium.launch(executable_path=executable, args=list(CHROMIUM_FLAGS))
            try:
                page = chromium.new_page(viewport={"width": width, "height": height})
                page.goto(viewer.url)
                page.get_by_text("seed shown:").wait_for(timeout=60_000)
                _settle(page)
                png = page.screenshot(type="png")
            finally:
                chromium.close()
        _write_png(out, png, {"plan": Path(path).name, **viewer.state_summary()})
    finally:
        viewer.close()
    return out


def _write_png(out: Path, png: bytes, facts: dict) -> None:
    """The screenshot with the run's provenance in PNG text chunks (as ``render`` writes)."""
    import io

    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    from .results import atomic_output, run_metadata

    info = PngInfo()
    meta = {**run_metadata(), **facts}
    info.add_text("Software", f"jaxplan {meta.get('jaxplan_revision', 'unknown')} (jaxplan view)")
    for key, value in meta.items():
        info.add_text(str(key), str(value))
    with atomic_output(out) as tmp:
        Image.open(io.BytesIO(png)).save(tmp, format="PNG", pnginfo=info)


def _settle(page, timeout_s: float = 30.0) -> None:
    """Close the page's notifications and wait until what it shows stops changing (the scene
    has arrived and rendered): two screenshots in a row with almost no pixel changed."""
    import io

    from PIL import Image

    deadline = time.monotonic() + timeout_s
    previous = None
    while time.monotonic() < deadline:
        close = page.locator(".mantine-Notification-closeButton")
        for i in range(close.count()):
            try:
                close.nth(i).click(timeout=1000)
            except Exception:  # a notification that went away meanwhile
                pass
        time.sleep(0.5)
        image = np.asarray(Image.open(io.BytesIO(page.screenshot(type="png"))).convert("RGB"))
        if previous is not None and previous.shape == image.shape:
            changed = np.abs(image.astype(int) - previous).sum(axis=-1) > 30
            if changed.mean() < 1e-4:
                return
        previous = image.astype(int)


# --------------------------------------------------------------------------- the command


def _view(args) -> int:
    _require_viser()
    if args.screenshot:
        out = screenshot(
            args.plan, args.screenshot, time_s=args.time, seed=args.seed, task=args.task
        )
        print(f"screenshot -> {out}")
        return 0
    viewer = serve(args.plan, host=args.host, port=args.port)
    try:
        if args.task is not None:
            viewer.select_task(args.task)
        if args.seed is not None:
            viewer.select_seed(args.seed)
        if args.time is not None:
            viewer.set_time(args.time)
        print(f"jaxplan view: {len(viewer.entries)} plan(s) at {viewer.url} (Ctrl-C to stop)")
        if args.port and viewer.port != args.port:
            print(f"  port {args.port} was taken; serving on {viewer.port}")
        if args.host not in ("127.0.0.1", "localhost", "::1"):
            print(f"  serving on {args.host}: anyone who can reach this machine can see the plans")
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            print("\njaxplan view: stopped")
    finally:
        import signal

        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C while stopping
        try:
            viewer.close()
        finally:
            signal.signal(signal.SIGINT, previous)
    return 0


def _task_arg(text: str) -> int | str:
    return int(text) if text.isdigit() else text


def add_view_command(sub, command: Callable[..., Any]):
    """Add the ``view`` subcommand to ``sub`` (an argparse subparsers object); ``command`` makes
    the parser (``command_line.add_command(sub, name, help, description, examples)``).
    Nothing heavy is imported until it runs."""
    view = command(
        sub, "view", "open plans, their seeds and executions in an interactive browser viewer",
        "Serve a local web viewer (viser; pip install -e \".[viewer]\") of a plan.json or a batch "
        "folder (DIR/<task>/plan.json, DIR/summary.json): the scene and the robot, the returned "
        "trajectory on a time slider with the gripper and the palm path, the simulated "
        "execution over it, every seed's status, cost and path. It serves on 127.0.0.1 only "
        "unless --host says otherwise, and never writes to the plans.",
        ["jaxplan view results/plan/plan.json", "jaxplan view results/batch --port 8090",
         "jaxplan view results/plan/plan.json --host 0.0.0.0",
         "jaxplan view results/plan/plan.json --screenshot viewer.png --seed 3"],
    )  # fmt: skip
    view.add_argument(
        "plan", metavar="PLAN_JSON_OR_BATCH_DIR", help="a plan.json, or a folder of task folders"
    )
    view.add_argument(
        "--port", type=int, default=DEFAULT_PORT,
        help="port to serve on (0: any free one; a taken port moves to the next free one)",
    )  # fmt: skip
    view.add_argument(
        "--host", default=DEFAULT_HOST,
        help="interface to bind (0.0.0.0: every interface, for other machines to see the plans)",
    )  # fmt: skip
    view.add_argument("--seed", type=int, default=None, help="seed whose path to draw first")
    view.add_argument("--time", type=float, default=None, help="time to show first [s]")
    view.add_argument(
        "--task", type=_task_arg, default=None, help="a batch's task to show first (name or index)"
    )
    view.add_argument(
        "--screenshot", default=None, metavar="PNG",
        help="save what headless Chromium shows to PNG and exit (needs playwright and chromium)",
    )  # fmt: skip
    view.set_defaults(func=_view, interrupted="the viewer stopped; the plan files are unchanged")
    return view
