"""Task files: the pick-and-place tasks that ``jaxplan batch`` plans, one per JSON or YAML file, or
many per JSONL file (one JSON object a line).

A task is a scene MJCF file and what to change in it (schema version 1; its JSON Schema is
``jaxplan/schemas/task.schema.json``; every field but ``schema_version`` is optional)::

    {
      "schema_version": 1,
      "name": "shelf_left",                 # default: the file stem (JSONL: stem-LINE)
      "scene": "../scenes/pick_place.xml",  # relative to the task file; default: the built-in one
      "pick_object": "cracker_box",         # a body with a free joint
      "place_target": {"position": [0.2, 1.1, 1.16], "yaw": 1.5708},  # or a site's name
      "start": {"base_x": 0.1, "base_yaw": 0.2},         # planning joints at the start [m, rad]
      "objects": {"juice_box": {"position": [0.8, 0.1, 0.48], "yaw": 0.3}},
      "bodies": {"shelf": {"position": [0.4, 1.15, 0.0]}},  # jointless bodies on the world
      "mode": "one-step", "seeds": 16, "key": 0
    }

Poses are in the scene's world frame: ``position`` [m] and either ``yaw`` (about the world z
axis, [rad]) or ``quaternion_wxyz``; a pose that gives only one keeps the other as the scene has
it. The place target is the frame the pick object's centre is placed at (+x: into the rack, +z
up; the default scene's site has yaw pi/2): a site's name, or ``{"site": NAME, "position": ...,
"yaw" | "quaternion_wxyz": ...}`` (``site`` defaults to the scene's own place target), which
moves that site. ``objects`` sets the start pose of free bodies; ``bodies`` moves the fixed
bodies that hang from the world (furniture: what stands on them does not move with them).
``mode``, ``seeds`` (seeds per plan) and ``key`` (the planner's random seed) override the
command line's ``--mode``, ``--seeds`` and ``--seed`` for this task.

Reading checks every field before anything is planned and raises ``TaskFileError`` with every
problem of every task, each naming its file (and line), the field and the valid choices
(``read_tasks``, then ``build_scene`` for the names that only the scene can check).
``task_record(scene)`` writes a scene made by ``jaxplan.scenarios`` (or any scene whose bodies,
sites and start state differ from its file) as a task.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import glob
import hashlib
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .choices import MODES
from .errors import ConfigurationError, SceneError

SCHEMA_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("schemas") / "task.schema.json"
MAX_SEEDS = 4096
"""Most seeds a task may ask for (as ``jaxplan.experiments.MAX_SEEDS``)."""
SUFFIXES = {".json": "json", ".jsonl": "jsonl", ".yaml": "yaml", ".yml": "yaml"}
"""Task file name endings and their formats."""
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+-]{0,127}$")
"""A task name: also its output folder's name."""
RESERVED_NAMES = ("summary.json", "summary.csv")
"""Names of the files ``jaxplan batch`` writes beside the task folders."""

FIELDS: dict[str, str] = {
    "schema_version": "the task format's version (1)",
    "name": "the task's name and output folder (default: the file stem; JSONL: stem-LINE)",
    "scene": "scene MJCF file, relative to the task file (default: the built-in scene)",
    "pick_object": "the body to pick: one with a free joint (default: the scene's)",
    "place_target": "a site's name, or {site, position, yaw | quaternion_wxyz} to move it",
    "start": "planning joint name -> its start value [m or rad]",
    "objects": "free body name -> its start pose {position, yaw | quaternion_wxyz}",
    "bodies": "fixed body on the world -> its pose {position, yaw | quaternion_wxyz}",
    "mode": "planning mode (default: --mode)",
    "seeds": "seeds per plan (default: --seeds)",
    "key": "the planner's random seed (default: --seed)",
}
"""Every field of a task, as the JSON Schema has them."""
POSE_FIELDS = ("position", "yaw", "quaternion_wxyz")
PLACE_FIELDS = ("site", *POSE_FIELDS)
QUATERNION_TOLERANCE = 1e-3
"""How far from 1 a quaternion's norm may be (it is normalised)."""


class TaskFileError(ConfigurationError):
    """Task files with bad fields: every problem, each naming the file, the field and the valid
    choices (``problems``)."""

    def __init__(self, problems: Sequence[str]):
        self.problems = tuple(problems)
        shown = "\n  ".join(self.problems[:20])
        more = f"\n  ... and {len(self.problems) - 20} more" if len(self.problems) > 20 else ""
        count = len(self.problems)
        super().__init__(f"{count} problem{'s' * (count != 1)} in the task files:\n  {shown}{more}")


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One task as read from its file: checked fields, not yet a scene."""

    name: str
    """Unique, file-name safe: the output folder ``DIR/<name>``."""
    source: str
    """Where it was read: the file as given, with ``:LINE`` for JSONL."""
    fields: dict[str, Any]
    """The task's fields as written, without ``schema_version`` and ``name``."""
    folder: str
    """The task file's folder (absolute): ``scene`` is relative to it."""

    @property
    def scene_path(self) -> Path | None:
        """The scene file (absolute), or None for the built-in scene."""
        scene = self.fields.get("scene")
        if scene is None:
            return None
        path = Path(scene).expanduser()
        return path if path.is_absolute() else (Path(self.folder) / path).resolve()

    def settings(self, mode: str, num_seeds: int, key: int) -> dict[str, Any]:
        """What the task's plan depends on (besides the planner's settings): its fields with
        ``mode``, ``seeds`` and ``key`` filled in from the given defaults, and a digest of the
        scene file's bytes (a changed scene plans again)."""
        out = dict(self.fields)
        out["mode"] = out.get("mode", mode)
        out["seeds"] = out.get("seeds", num_seeds)
        out["key"] = out.get("key", key)
        out["scene_sha256"] = scene_digest(self.scene_path)
        return out


def scene_digest(path: Path | None) -> str:
    """The first 16 hex digits of the SHA-256 of a scene file (``builtin`` for the default)."""
    if path is None:
        return "builtin"
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    except OSError:
        return "unreadable"


def schema() -> dict:
    """The committed JSON Schema of task files."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


# =============================================================================== the checks


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _unknown(where: str, key: str, valid: Sequence[str], field: str | None = None) -> str:
    close = difflib.get_close_matches(key, valid, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    inside = f"field {field!r}: " if field else ""
    return f"{where}: {inside}unknown field {key!r}{hint}; valid fields: {', '.join(valid)}"


def _check_vector(where: str, field: str, value: Any, size: int) -> list[str]:
    if not isinstance(value, list) or len(value) != size or not all(map(_number, value)):
        return [f"{where}: field {field!r} must be a list of {size} finite numbers; got {value!r}"]
    return []


def _check_quaternion(where: str, field: str, value: Any) -> list[str]:
    problems = _check_vector(where, field, value, 4)
    if not problems:
        norm = float(np.linalg.norm(value))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            problems.append(
                f"{where}: field {field!r} must be a unit quaternion (w, x, y, z); its norm is "
                f"{norm:.6g}"
            )
    return problems


def _check_pose(where: str, field: str, value: Any, keys: Sequence[str] = POSE_FIELDS) -> list[str]:
    """Problems of a pose object (``position``, ``yaw`` or ``quaternion_wxyz``) at ``field``."""
    if not isinstance(value, dict):
        return [f"{where}: field {field!r} must be an object with {', '.join(keys)}; got {value!r}"]
    problems = [_unknown(where, k, keys, field) for k in value if k not in keys]
    if not any(k in value for k in keys):
        problems.append(f"{where}: field {field!r}: give at least one of {', '.join(keys)}")
    if "yaw" in value and "quaternion_wxyz" in value:
        problems.append(f"{where}: field {field!r}: give yaw or quaternion_wxyz, not both")
    if "position" in value:
        problems += _check_vector(where, f"{field}.position", value["position"], 3)
    if "yaw" in value and not _number(value["yaw"]):
        problems.append(
            f"{where}: field '{field}.yaw' must be a finite number [rad]; got {value['yaw']!r}"
        )
    if "quaternion_wxyz" in value:
        problems += _check_quaternion(where, f"{field}.quaternion_wxyz", value["quaternion_wxyz"])
    return problems


def _check_names(where: str, field: str, value: Any) -> list[str]:
    if not isinstance(value, dict):
        return [f"{where}: field {field!r} must be an object (name -> value); got {value!r}"]
    return [f"{where}: field {field!r}: names must be non-empty strings" for k in value if not k][
        :1
    ]


def check_task(data: Any, where: str) -> list[str]:
    """Every problem of one task's fields that needs no scene (``where``: its file and line)."""
    if not isinstance(data, dict):
        return [f"{where}: a task must be a JSON object; got {type(data).__name__}"]
    problems = [_unknown(where, k, list(FIELDS)) for k in data if k not in FIELDS]
    version = data.get("schema_version")
    if "schema_version" not in data:
        problems.append(f"{where}: field 'schema_version' is missing; valid: {SCHEMA_VERSION}")
    elif version != SCHEMA_VERSION or isinstance(version, bool):
        problems.append(
            f"{where}: field 'schema_version' is {version!r}; this jaxplan reads task files of "
            f"schema_version {SCHEMA_VERSION} (a newer file needs a newer jaxplan)"
        )
    if "name" in data:
        problems += _check_name(f"{where}: field 'name'", data["name"])
    for key in ("scene", "pick_object"):
        if key in data and (not isinstance(data[key], str) or not data[key]):
            problems.append(f"{where}: field {key!r} must be a non-empty string; got {data[key]!r}")
    if "place_target" in data:
        target = data["place_target"]
        if isinstance(target, str):
            if not target:
                problems.append(f"{where}: field 'place_target' must not be empty")
        else:
            problems += _check_pose(where, "place_target", target, PLACE_FIELDS)
            if isinstance(target, dict) and "site" in target:
                site = target["site"]
                if not isinstance(site, str) or not site:
                    problems.append(
                        f"{where}: field 'place_target.site' must be a site's name; got {site!r}"
                    )
    if "start" in data:
        start = data["start"]
        problems += _check_names(where, "start", start)
        if isinstance(start, dict):
            from .assets import PLANNING_JOINTS

            for joint, value in start.items():
                if joint not in PLANNING_JOINTS:
                    problems.append(
                        f"{where}: field 'start': unknown joint {joint!r}; valid: "
                        f"{', '.join(PLANNING_JOINTS)}"
                    )
                elif not _number(value):
                    problems.append(
                        f"{where}: field 'start.{joint}' must be a finite number; got {value!r}"
                    )
    for key in ("objects", "bodies"):
        if key in data:
            problems += _check_names(where, key, data[key])
            if isinstance(data[key], dict):
                for name, pose in data[key].items():
                    problems += _check_pose(where, f"{key}.{name}", pose)
    if "mode" in data and data["mode"] not in MODES:
        problems.append(
            f"{where}: field 'mode' is {data['mode']!r}; valid choices: {', '.join(MODES)}"
        )
    if "seeds" in data and (not _integer(data["seeds"]) or not 1 <= data["seeds"] <= MAX_SEEDS):
        problems.append(
            f"{where}: field 'seeds' must be an integer in 1..{MAX_SEEDS}; got {data['seeds']!r}"
        )
    if "key" in data and (not _integer(data["key"]) or data["key"] < 0):
        problems.append(f"{where}: field 'key' must be a non-negative integer; got {data['key']!r}")
    return problems


def _check_name(where: str, name: Any) -> list[str]:
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        return [
            f"{where} {name!r} is not a safe file name: 1-128 of the letters, digits and "
            "_ . = + - (not first: . _ = + -)"
        ]
    if name in RESERVED_NAMES:
        return [f"{where} {name!r} is reserved (a file jaxplan batch writes): choose another"]
    return []


# =============================================================================== reading


def task_paths(inputs: Iterable[str | os.PathLike]) -> list[Path]:
    """The task files of command-line arguments: files, folders (their task files, sorted, not
    recursive) and glob patterns (``**`` recursive); ``TaskFileError`` for an argument that
    names none."""
    paths: list[Path] = []
    problems = []
    for given in inputs:
        text = os.fspath(given)
        path = Path(text).expanduser()
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix in SUFFIXES and p.is_file())
            if not found:
                problems.append(f"{text}: the folder holds no task file ({', '.join(SUFFIXES)})")
            paths += found
        elif path.is_file():
            paths.append(path)
        elif glob.has_magic(text):
            found = sorted(
                Path(p) for p in glob.glob(os.path.expanduser(text), recursive=True)
                if Path(p).is_file() and Path(p).suffix in SUFFIXES
            )  # fmt: skip
            if not found:
                problems.append(f"{text}: the pattern matches no task file")
            paths += found
        else:
            problems.append(f"{text}: no such task file, folder or pattern")
    if problems:
        raise TaskFileError(problems)
    unique, seen = [], set()
    for p in paths:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique


def _documents(path: Path) -> list[tuple[int | None, Any]] | str:
    """(line or None, parsed object) of a task file, or why it cannot be read."""
    kind = SUFFIXES.get(path.suffix)
    if kind is None:
        return f"unknown file type {path.suffix!r}; task files end in {', '.join(SUFFIXES)}"
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        return f"cannot be read: {err}"
    if kind == "json":
        try:
            return [(None, json.loads(text))]
        except ValueError as err:
            return f"is not valid JSON: {err}"
    if kind == "yaml":
        try:
            import yaml
        except ImportError:
            return "YAML task files need PyYAML (pip install pyyaml); or write JSON"
        try:
            return [(None, yaml.safe_load(text))]
        except yaml.YAMLError as err:
            return f"is not valid YAML: {err}"
    out: list[tuple[int | None, Any]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if line.strip():
            try:
                out.append((number, json.loads(line)))
            except ValueError as err:
                out.append((number, _Invalid(f"is not valid JSON: {err}")))
    if not out:
        return "holds no task (JSONL: one JSON object a line)"
    return out


@dataclasses.dataclass(frozen=True)
class _Invalid:
    why: str


def read_tasks(inputs: Iterable[str | os.PathLike]) -> list[TaskSpec]:
    """Every task of the given files, folders and patterns (``task_paths``), in order, each
    checked (``check_task``) and named; ``TaskFileError`` with every problem found (bad fields,
    duplicate or unsafe names) if any."""
    from .results import portable_path

    problems: list[str] = []
    specs: list[TaskSpec] = []
    for path in task_paths(inputs):
        shown = portable_path(str(path))
        documents = _documents(path)
        if isinstance(documents, str):
            problems.append(f"{shown}: {documents}")
            continue
        for line, data in documents:
            where = shown if line is None else f"{shown}:{line}"
            if isinstance(data, _Invalid):
                problems.append(f"{where}: {data.why}")
                continue
            found = check_task(data, where)
            problems += found
            if found:
                continue
            default = path.stem if line is None else f"{path.stem}-{line}"
            name = data.get("name", default)
            if "name" not in data:
                named = _check_name(f"{where}: the task name (from the file name)", name)
                if named:
                    problems += [p + "; give it a 'name'" for p in named]
                    continue
            fields = {k: v for k, v in data.items() if k not in ("schema_version", "name")}
            specs.append(TaskSpec(name, where, fields, str(path.resolve().parent)))
    by_name: dict[str, list[str]] = {}
    for spec in specs:
        by_name.setdefault(spec.name, []).append(spec.source)
    for name, sources in by_name.items():
        if len(sources) > 1:
            problems.append(
                f"task name {name!r} is used by {len(sources)} tasks ({', '.join(sources)}); "
                "names must be unique: give each a 'name'"
            )
    if problems:
        raise TaskFileError(problems)
    return specs


# =============================================================================== scenes


def _quat(value: Sequence[float]) -> np.ndarray:
    q = np.asarray(value, dtype=np.float64)
    norm = float(np.linalg.norm(q))
    return q if abs(norm - 1.0) < 1e-12 else q / norm


def _pose_quat(pose: Mapping[str, Any]) -> np.ndarray | None:
    from .kinematics import yaw_quat  # JAX: only when a scene is built, not when tasks are read

    if "yaw" in pose:
        return yaw_quat(float(pose["yaw"]))
    if "quaternion_wxyz" in pose:
        return _quat(pose["quaternion_wxyz"])
    return None


def _names(model, kind, count: int, keep=lambda i: True) -> list[str]:
    import mujoco

    return [mujoco.mj_id2name(model, kind, i) or "" for i in range(count) if keep(i)]


def _base_scene(path: Path | None, cache: dict | None):
    from .scene import default_scene, load_scene

    key = None if path is None else str(path)
    if cache is not None and key in cache:
        return cache[key]
    scene = default_scene() if path is None else load_scene(path)
    if cache is not None:
        cache[key] = scene
    return scene


def build_scene(spec: TaskSpec, cache: dict | None = None):
    """The task's ``Scene``: its scene file (loaded once per path into ``cache``), the model
    copied and changed as the fields say. ``TaskFileError`` names any field whose names or
    values the scene rejects (with the valid choices)."""
    import mujoco

    fields, where = spec.fields, spec.source
    try:
        base = _base_scene(spec.scene_path, cache)
    except SceneError as err:
        raise TaskFileError([f"{where}: field 'scene': {err}"]) from err
    model = copy.deepcopy(base.model)
    qpos = base.qpos_start.copy()
    robot_bodies = set(base.robot.body_names)
    problems: list[str] = []

    objects = base.object_names()
    pick = fields.get("pick_object", base.pick_object)
    if pick not in objects:
        problems.append(
            f"{where}: field 'pick_object' is {pick!r}; valid choices (bodies with a free "
            f"joint): {', '.join(objects)}"
        )

    movable = [
        model.body(b).name
        for b in range(1, model.nbody)
        if model.body_parentid[b] == 0
        and model.body_jntnum[b] == 0
        and model.body(b).name not in robot_bodies
    ]
    for name, pose in fields.get("bodies", {}).items():
        if name not in movable:
            problems.append(
                f"{where}: field 'bodies': {name!r} is not a fixed body on the world; valid "
                f"choices: {', '.join(movable) or '(none)'}"
            )
            continue
        b = model.body(name).id
        if "position" in pose:
            model.body_pos[b] = pose["position"]
        quat = _pose_quat(pose)
        if quat is not None:
            model.body_quat[b] = quat

    for name, pose in fields.get("objects", {}).items():
        if name not in objects:
            problems.append(
                f"{where}: field 'objects': {name!r} is not a body with a free joint; valid "
                f"choices: {', '.join(objects)}"
            )
            continue
        adr = int(model.jnt_qposadr[model.body_jntadr[model.body(name).id]])
        if "position" in pose:
            qpos[adr : adr + 3] = pose["position"]
        quat = _pose_quat(pose)
        if quat is not None:
            qpos[adr + 3 : adr + 7] = quat

    for joint, value in fields.get("start", {}).items():
        j = model.joint(joint).id
        lo, hi = model.jnt_range[j]
        if model.jnt_limited[j] and not lo <= value <= hi:
            problems.append(
                f"{where}: field 'start.{joint}' is {value!r}, outside the joint's range "
                f"[{lo:.4g}, {hi:.4g}]"
            )
            continue
        qpos[model.jnt_qposadr[j]] = value

    target = fields.get("place_target", base.place_target)
    pose = target if isinstance(target, dict) else {}
    site_name = target if isinstance(target, str) else target.get("site", base.place_target)
    sites = _names(
        model,
        mujoco.mjtObj.mjOBJ_SITE,
        model.nsite,
        lambda s: model.body(model.site_bodyid[s]).name not in robot_bodies,
    )
    if site_name not in sites:
        problems.append(
            f"{where}: field 'place_target' names site {site_name!r}; valid choices (sites "
            f"off the robot): {', '.join(sites) or '(none)'}"
        )
    elif pose:
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        parent = int(model.site_bodyid[site])
        rot = data.xmat[parent].reshape(3, 3)
        if "position" in pose:
            local = rot.T @ (np.asarray(pose["position"], dtype=np.float64) - data.xpos[parent])
            model.site_pos[site] = local
        quat = _pose_quat(pose)
        if quat is not None:
            inverse = np.zeros(4)
            mujoco.mju_negQuat(inverse, data.xquat[parent])
            local_quat = np.zeros(4)
            mujoco.mju_mulQuat(local_quat, inverse, quat)
            model.site_quat[site] = local_quat
    if problems:
        raise TaskFileError(problems)
    return dataclasses.replace(
        base, model=model, qpos_start=qpos, pick_object=pick, place_target=site_name
    )


# =============================================================================== writing


def _round_trip(value: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(value, dtype=np.float64)]


def task_record(scene, base=None, name: str | None = None, **settings: Any) -> dict[str, Any]:
    """A task (a dict in the task format) that rebuilds ``scene`` from its scene file: the
    fixed bodies on the world that moved, the free objects' start poses, the planning joints'
    start values and the place target's world pose where they differ from ``base`` (default:
    the scene file as loaded), the pick object if it differs. ``settings``: more fields
    (``mode``, ``seeds``, ``key``). ``ConfigurationError`` if the scene differs from its file
    in a way a task cannot say (another body, site or geom changed)."""
    import mujoco

    from .assets import PLANNING_JOINTS, default_scene_xml
    from .kinematics import mat_to_quat

    path = Path(scene.path)
    builtin = path.resolve() == Path(default_scene_xml()).resolve()
    base = base or _base_scene(None if builtin else path, None)
    model, ref = scene.model, base.model
    record: dict[str, Any] = {"schema_version": SCHEMA_VERSION}
    if name is not None:
        record["name"] = name
    if not builtin:
        record["scene"] = str(path)
    for field in ("geom_size", "geom_pos", "geom_quat", "body_mass"):
        if not np.array_equal(getattr(model, field), getattr(ref, field)):
            raise ConfigurationError(
                f"the scene's {field} differs from its file's: a task file cannot say that"
            )
    if scene.pick_object != base.pick_object:
        record["pick_object"] = scene.pick_object
    robot = set(base.robot.body_names)
    bodies = {}
    for b in range(1, model.nbody):
        name_b = model.body(b).name
        moved = not (
            np.array_equal(model.body_pos[b], ref.body_pos[b])
            and np.array_equal(model.body_quat[b], ref.body_quat[b])
        )
        if not moved:
            continue
        if model.body_parentid[b] != 0 or model.body_jntnum[b] != 0 or name_b in robot:
            raise ConfigurationError(
                f"body {name_b!r} moved in the scene, but a task can only move fixed bodies on "
                "the world"
            )
        bodies[name_b] = {
            "position": _round_trip(model.body_pos[b]),
            "quaternion_wxyz": _round_trip(model.body_quat[b]),
        }
    if bodies:
        record["bodies"] = bodies
    objects = {}
    for obj in scene.object_names():
        adr = int(model.jnt_qposadr[model.body_jntadr[model.body(obj).id]])
        if not np.array_equal(scene.qpos_start[adr : adr + 7], base.qpos_start[adr : adr + 7]):
            objects[obj] = {
                "position": _round_trip(scene.qpos_start[adr : adr + 3]),
                "quaternion_wxyz": _round_trip(scene.qpos_start[adr + 3 : adr + 7]),
            }
    if objects:
        record["objects"] = objects
    start = {}
    for joint in PLANNING_JOINTS:
        adr = int(model.jnt_qposadr[model.joint(joint).id])
        if scene.qpos_start[adr] != base.qpos_start[adr]:
            start[joint] = float(scene.qpos_start[adr])
    if start:
        record["start"] = start
    settable = {int(model.jnt_qposadr[model.joint(j).id]) for j in PLANNING_JOINTS}
    for obj in scene.object_names():
        adr = int(model.jnt_qposadr[model.body_jntadr[model.body(obj).id]])
        settable.update(range(adr, adr + 7))
    changed = np.flatnonzero(scene.qpos_start != base.qpos_start)
    if any(int(i) not in settable for i in changed):
        raise ConfigurationError(
            "the scene's start state differs from its file's in joints a task cannot set "
            "(only the planning joints and the free objects)"
        )
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, scene.place_target)
    moved_site = not (
        np.array_equal(model.site_pos[site], ref.site_pos[site])
        and np.array_equal(model.site_quat[site], ref.site_quat[site])
    )
    for s in range(model.nsite):
        if s != site and not (
            np.array_equal(model.site_pos[s], ref.site_pos[s])
            and np.array_equal(model.site_quat[s], ref.site_quat[s])
        ):
            raise ConfigurationError(
                f"site {model.site(s).name!r} moved in the scene; a task can only move the "
                "place target"
            )
    if moved_site:
        pos, rot = scene.site_pose(scene.place_target)
        quat = mat_to_quat(rot)
        record["place_target"] = {
            "site": scene.place_target,
            "position": _round_trip(pos),
            "quaternion_wxyz": _round_trip(quat),
        }
    elif scene.place_target != base.place_target:
        record["place_target"] = scene.place_target
    record.update(settings)
    return record


def write_tasks(path: str | os.PathLike, records: Sequence[Mapping[str, Any]]) -> Path:
    """Write tasks atomically: one per line for ``.jsonl``, else a single task as JSON."""
    from .results import atomic_output

    path = Path(path)
    if path.suffix == ".jsonl":
        text = "".join(json.dumps(r, separators=(",", ":")) + "\n" for r in records)
    elif len(records) == 1:
        text = json.dumps(records[0], indent=2) + "\n"
    else:
        raise ConfigurationError(
            f"{len(records)} tasks cannot go into {str(path)!r}: one task per JSON file; "
            "write many into a .jsonl file"
        )
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
