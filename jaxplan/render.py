"""Renders of a planned pick-and-place: a GIF (or MP4) and a PNG strip, the planned palm path drawn in.

``render_plan("results/plan/plan.json", "results/plan/plan.gif")`` replays the plan in the scene
with MuJoCo's offscreen renderer (``mujoco.Renderer``) and writes the animation and, beside it,
``<stem>_strip.png`` with a few frames side by side. What is replayed, in order of preference:

1. ``trajectory``: the timed reference of the planning joints, ``{"t": [...], "q": [[...8], ...]}``;
2. otherwise the waypoints, timed as the simulated execution times them
   (``jaxplan.execution.build_executions``: one-step grasps on the move, two-step stops at the
   pick while the gripper closes) and sampled at 100 Hz.

The pick object is carried kinematically: from the moment the replay is nearest
the pick waypoint, it keeps its pose relative to the palm (there is no physics in the replay; the
gripper stays as it starts). The planned palm path (``hand_palm_link`` along the timed waypoints,
or the recorded trajectory) is drawn as a blue line with a sphere at every waypoint: green at the
pick, red at the place. These are user geoms added to the renderer's scene (``mjv_initGeom``).

Offscreen OpenGL: MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is imported. On a
Linux machine without a display and without ``MUJOCO_GL`` (GLFW, which needs a display), this
module switches the process to EGL, or OSMesa if EGL is missing; with ``MUJOCO_GL`` set, it uses
that backend even if ``mujoco`` was imported before the variable was set. If no context can be made
it raises ``RenderError`` saying to set ``MUJOCO_GL=egl`` or ``osmesa``.

Output formats: GIF (Pillow) always; MP4 only when an ``ffmpeg`` executable is on ``PATH`` (frames
are piped to it; H.264). Every file records the run metadata (jaxplan revision, jax and mujoco
versions, device, command): the GIF in its comment, the PNG in text chunks, the MP4 in its
``comment`` tag.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import itertools
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np

from .errors import ConfigurationError, JaxplanError
from .execution import build_executions
from .kinematics import frame_pose, joint_values, mat_to_quat
from .plan_file import read_plan
from .results import atomic_output, run_metadata
from .scene import Scene, load_scene
from .timing import CONTROL_RATE_HZ, PALM_FRAME

FORMATS = (".gif", ".mp4")
"""Animation formats by file suffix."""
GL_BACKENDS = ("egl", "osmesa", "glfw")
PATH_RGBA = (0.1, 0.45, 1.0, 0.9)
WAYPOINT_RGBA = (1.0, 0.8, 0.1, 0.9)
PICK_RGBA = (0.1, 0.8, 0.2, 0.95)
PLACE_RGBA = (0.9, 0.15, 0.15, 0.95)
MAX_PATH_SEGMENTS = 300
"""The drawn palm path is resampled to at most this many line segments."""


class RenderError(JaxplanError, RuntimeError):
    """Offscreen rendering or encoding is not possible here (no OpenGL context, no encoder)."""


@dataclasses.dataclass(frozen=True)
class RenderResult:
    """What ``render_plan`` wrote."""

    animation: Path
    """The GIF or MP4."""
    strip: Path | None
    """The PNG strip (None if not asked for)."""
    frames: int
    """Frames in the animation."""
    duration_s: float
    """Replayed time span [s] (the execution's duration)."""
    source: str
    """What was replayed: ``trajectory`` or ``waypoints``."""
    gl_backend: str
    """The OpenGL backend that rendered it."""


# --------------------------------------------------------------------------- OpenGL


def _gl_module():
    from mujoco.rendering.classic import gl_context

    return gl_context


def _current_backend(gl_context) -> str:
    cls = getattr(gl_context, "GLContext", None)
    module = getattr(cls, "__module__", "") or ""
    for name in GL_BACKENDS:
        if module.startswith(f"mujoco.{name}"):
            return name
    return "none" if cls is None else module


def select_gl_backend() -> str:
    """Make MuJoCo's offscreen renderer use the backend ``MUJOCO_GL`` names (``egl``,
    ``osmesa``, ``glfw``), or, when it is unset on Linux without a display, EGL (OSMesa if EGL
    cannot be loaded). Returns the backend in use; process-wide."""
    gl_context = _gl_module()
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    current = _current_backend(gl_context)
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if wanted in GL_BACKENDS:
        choices = [wanted]
    elif wanted in ("", "enable", "enabled", "on", "true", "1") and headless:
        choices = ["egl", "osmesa"]
    else:
        return current
    if current in choices:
        return current
    errors = []
    for name in choices:
        try:
            module = importlib.import_module(f"mujoco.{name}")
        except Exception as err:  # a missing library raises ImportError, OSError or others
            errors.append(f"{name}: {err}")
            continue
        gl_context.GLContext = module.GLContext
        return name
    raise RenderError(
        "no OpenGL backend for offscreen rendering could be loaded "
        f"({'; '.join(errors)}); set MUJOCO_GL=egl (headless, GPU or Mesa EGL) or "
        "MUJOCO_GL=osmesa (software) and install its library (libegl1 or libosmesa6)"
    )


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> tuple[mujoco.Renderer, str]:
    """An offscreen ``mujoco.Renderer`` and the backend it uses; ``RenderError`` if impossible."""
    backend = select_gl_backend()
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except ValueError as err:  # larger than the model's offscreen buffer
        raise ConfigurationError(str(err).strip()) from err
    except Exception as err:  # mujoco.FatalError, RuntimeError, ImportError, AttributeError
        raise RenderError(
            f"offscreen rendering failed with the {backend!r} OpenGL backend "
            f"(MUJOCO_GL={os.environ.get('MUJOCO_GL', '<unset>')}): {err}. Set MUJOCO_GL=egl "
            "(headless, GPU or Mesa EGL) or MUJOCO_GL=osmesa (software rendering) before "
            "starting Python"
        ) from err
    return renderer, backend


# --------------------------------------------------------------------------- the plan


def _waypoints(record: dict, scene: Scene) -> np.ndarray:
    robot = scene.robot
    names = tuple(record.get("joint_names") or robot.planning_joint_names)
    if names != tuple(robot.planning_joint_names):
        raise ConfigurationError(
            f"plan joint names {list(names)} differ from the scene robot's "
            f"{list(robot.planning_joint_names)}"
        )
    w = np.asarray(record["waypoints"], dtype=float)
    if w.ndim != 2 or w.shape[1] != robot.num_q or w.shape[0] < 2:
        raise ConfigurationError(
            f"plan waypoints must have shape (K + 1, {robot.num_q}) with K >= 1; got {w.shape}"
        )
    if not np.all(np.isfinite(w)):
        raise ConfigurationError("plan waypoints must be finite")
    if (
        not 0 < record["pick_waypoint"] < w.shape[0]
        or not 0 < record["place_waypoint"] < w.shape[0]
    ):
        raise ConfigurationError(
            f"pick_waypoint {record['pick_waypoint']} and place_waypoint "
            f"{record['place_waypoint']} must index the {w.shape[0]} waypoints"
        )
    return w


def time_waypoints(
    scene: Scene, waypoints: np.ndarray, mode: str, pick_waypoint: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """Time waypoints as the simulated execution does (``execution.build_executions``: one-step
    passes the pick at its grasp speed, two-step stops there while the gripper closes) and
    sample the motion at the controller's rate: times (S,), joint values (S, 8) and the time
    the gripper is told to close [s]."""
    ex = build_executions(scene.robot, waypoints, mode=mode, pick_waypoint=pick_waypoint)
    if not bool(ex.ok[0]):
        raise ConfigurationError("the plan's waypoints could not be timed (non-finite result)")
    count = int(ex.release_tick[0]) + 1  # until the robot arrives at the place
    t = np.arange(count) / ex.rate
    return t, np.asarray(ex.q_ref[0, :count]), int(ex.close_tick[0]) / ex.rate


def _block(record: dict, name: str) -> dict | None:
    block = record.get(name)
    return block if isinstance(block, dict) else None


def _times(block: dict, count: int, what: str) -> np.ndarray:
    if block.get("t") is not None:
        t = np.asarray(block["t"], dtype=float)
        if t.shape != (count,) or not np.all(np.diff(t) >= 0):
            raise ConfigurationError(f"{what}.t must be {count} non-decreasing times")
        return t
    rate = float(block.get("rate_hz", block.get("rate", CONTROL_RATE_HZ)))
    return np.arange(count) / rate


@dataclasses.dataclass(frozen=True)
class Replay:
    """The states to show, and the planned palm path to draw."""

    t: np.ndarray
    """(S,) sample times [s]."""
    qpos: np.ndarray
    """(S, nq) full state at each sample."""
    palm_path: np.ndarray
    """(P, 3) the planned palm path [m]."""
    palm_waypoints: np.ndarray
    """(K + 1, 3) palm at each waypoint [m]."""
    source: str
    """What ``qpos`` comes from: ``trajectory`` or ``waypoints``."""


def _free_adr(model: mujoco.MjModel, body: str) -> int:
    b = model.body(body).id
    return int(model.jnt_qposadr[model.body_jntadr[b]])


def _robot_qpos(scene: Scene, q: np.ndarray) -> np.ndarray:
    """Full qpos (S, nq) with the robot's joints at q (S, 8), the carried object not yet set."""
    qpos = np.tile(scene.qpos_start, (len(q), 1))
    qpos[:, scene.robot.qpos_addresses(scene.model)] = np.asarray(
        joint_values(scene.robot, jnp.asarray(q))
    )
    return qpos


def _carry(scene: Scene, qpos: np.ndarray, q: np.ndarray, pick_index: int) -> None:
    """Put the pick object in the palm from sample ``pick_index`` on (its start pose relative to
    the palm at that sample), in place."""
    robot = scene.robot
    palm_p, palm_r = (np.asarray(x) for x in frame_pose(robot, jnp.asarray(q), PALM_FRAME))
    obj_p, obj_r = scene.body_pose(scene.pick_object)
    rel_r = palm_r[pick_index].T @ obj_r
    rel_p = palm_r[pick_index].T @ (obj_p - palm_p[pick_index])
    adr = _free_adr(scene.model, scene.pick_object)
    for k in range(pick_index, len(q)):
        qpos[k, adr : adr + 3] = palm_p[k] + palm_r[k] @ rel_p
        qpos[k, adr + 3 : adr + 7] = mat_to_quat(palm_r[k] @ rel_r)


def replay_plan(record: dict, scene: Scene) -> Replay:
    """The states of a plan record's replay (see the module docstring for the sources) and its
    planned palm path."""
    robot = scene.robot
    w = _waypoints(record, scene)
    pick = int(record["pick_waypoint"])
    mode = str(record.get("mode", "one-step"))
    palm_waypoints = np.asarray(frame_pose(robot, jnp.asarray(w), PALM_FRAME)[0])
    trajectory = _block(record, "trajectory")
    if trajectory is not None and trajectory.get("q") is not None:
        q = np.asarray(trajectory["q"], dtype=float)
        if q.ndim != 2 or q.shape[1] != robot.num_q or len(q) < 1:
            raise ConfigurationError(f"trajectory.q must have shape (S, {robot.num_q})")
        t = _times(trajectory, len(q), "trajectory")
        source = "trajectory"
        pick_index = int(np.argmin(np.linalg.norm(q - w[pick], axis=1)))
    else:
        t, q, t_pick = time_waypoints(scene, w, mode, pick)
        source = "waypoints"
        pick_index = int(np.searchsorted(t, t_pick - 1e-9))
    palm_path = np.asarray(frame_pose(robot, jnp.asarray(q), PALM_FRAME)[0])
    qpos = _robot_qpos(scene, q)
    _carry(scene, qpos, q, min(pick_index, len(q) - 1))
    return Replay(t, qpos, palm_path, palm_waypoints, source)


# --------------------------------------------------------------------------- drawing


def _add_geom(scn: mujoco.MjvScene, kind, size, pos, rgba) -> mujoco.MjvGeom | None:
    if scn.ngeom >= scn.maxgeom:
        return None
    geom = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(
        geom,
        kind,
        np.asarray(size, dtype=np.float64),
        np.asarray(pos, dtype=np.float64),
        np.eye(3).reshape(-1),
        np.asarray(rgba, dtype=np.float32),
    )
    scn.ngeom += 1
    return geom


def _draw_path(
    scn: mujoco.MjvScene, palm_path: np.ndarray, palm_waypoints: np.ndarray, pick: int, place: int
) -> None:
    """The planned palm path as a line (3 px) and its waypoints as spheres (user geoms)."""
    step = max(1, int(np.ceil((len(palm_path) - 1) / MAX_PATH_SEGMENTS)))
    points = palm_path[::step]
    if len(palm_path) and not np.array_equal(points[-1], palm_path[-1]):
        points = np.vstack([points, palm_path[-1]])
    for a, b in itertools.pairwise(points):
        if np.linalg.norm(b - a) < 1e-6:
            continue
        geom = _add_geom(scn, mujoco.mjtGeom.mjGEOM_CAPSULE, (0.004, 0, 0), a, PATH_RGBA)
        if geom is None:
            return
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, 3.0, a, b)
    for i, p in enumerate(palm_waypoints):
        rgba, radius = WAYPOINT_RGBA, 0.012
        if i == pick:
            rgba, radius = PICK_RGBA, 0.022
        elif i == place:
            rgba, radius = PLACE_RGBA, 0.022
        _add_geom(scn, mujoco.mjtGeom.mjGEOM_SPHERE, (radius, 0, 0), p, rgba)


def _free_camera(
    model: mujoco.MjModel, replay: Replay, azimuth: float, elevation: float
) -> mujoco.MjvCamera:
    """A free camera looking at the motion (the robot's base and the palm path) from
    ``azimuth`` and ``elevation`` [deg]."""
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    camera.azimuth, camera.elevation = float(azimuth), float(elevation)
    base_adr = [int(model.jnt_qposadr[model.joint(n).id]) for n in ("base_x", "base_y")]
    base = np.column_stack([replay.qpos[:, base_adr], np.full(len(replay.qpos), 0.5)])
    points = np.vstack([replay.palm_path, replay.palm_waypoints, base])
    low, high = points.min(axis=0), points.max(axis=0)
    camera.lookat[:] = 0.5 * (low + high)
    camera.distance = float(max(2.2, 1.9 * np.max(high - low)))
    return camera


def _camera(model: mujoco.MjModel, camera: str | None, replay: Replay, azimuth, elevation):
    if camera is None:
        return _free_camera(model, replay, azimuth, elevation)
    names = [model.camera(i).name for i in range(model.ncam)]
    if camera not in names:
        raise ConfigurationError(
            f"camera {camera!r} not found; available: {', '.join(names) or 'none'} "
            "(or leave it unset for a free camera on the motion)"
        )
    return camera


def _frame_indices(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Sample index shown in each frame: the last sample at or before each frame's time."""
    duration = float(t[-1] - t[0])
    count = max(1, int(np.floor(duration * fps / speed + 1e-9)) + 1)
    times = t[0] + np.arange(count) * speed / fps
    index = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)
    if index[-1] != len(t) - 1:
        index = np.append(index, len(t) - 1)
    return index


# --------------------------------------------------------------------------- writing


def _meta_text(meta: dict) -> str:
    return json.dumps(meta, sort_keys=True)


class _GifWriter:
    """Frames quantised as they come (256-colour palettes), written at ``close``."""

    def __init__(self, path: Path, fps: float, meta: dict):
        self.path, self.fps, self.meta, self.images = path, fps, meta, []

    def add(self, frame: np.ndarray) -> None:
        from PIL import Image

        image = Image.fromarray(frame)
        self.images.append(image.quantize(colors=255, method=Image.Quantize.MEDIANCUT))

    def close(self) -> None:
        with atomic_output(self.path) as tmp:
            self.images[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=self.images[1:],
                duration=max(20, round(1000.0 / self.fps)),
                loop=0,
                comment=_meta_text(self.meta).encode(),
            )


class _Mp4Writer:
    """Frames piped to ffmpeg (H.264) as they come."""

    def __init__(self, path: Path, fps: float, meta: dict, ffmpeg: str, width: int, height: int):
        self.path = path
        self._output = atomic_output(path)
        tmp = self._output.__enter__()
        cmd = [
            ffmpeg,
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{width}x{height}",
            "-r",
            f"{fps:g}",
            "-i",
            "-",
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-metadata",
            f"comment={_meta_text(meta)}",
            "-f",
            "mp4",
            str(tmp),
        ]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        self._stderr: bytes | None = None
        self._open = True

    def _finish(self) -> str:
        """Close ffmpeg's input, wait for it; what it said on stderr."""
        if self._stderr is None:
            if self.proc.stdin is not None:
                with contextlib.suppress(BrokenPipeError):
                    self.proc.stdin.close()
                self.proc.stdin = None
            self._stderr = self.proc.communicate()[1] or b""
        return self._stderr.decode(errors="replace")[-500:]

    def _release(self, ok: bool) -> None:
        if self._open:
            self._open = False
            if ok:
                self._output.__exit__(None, None, None)
            else:
                self._output.__exit__(RenderError, RenderError("not written"), None)

    def add(self, frame: np.ndarray) -> None:
        try:
            self.proc.stdin.write(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
        except BrokenPipeError:
            message = self._finish()
            self._release(ok=False)
            raise RenderError(
                f"ffmpeg stopped reading frames ({self.proc.returncode}): {message}"
            ) from None

    def close(self) -> None:
        message = self._finish()
        ok = self.proc.returncode == 0
        self._release(ok)
        if not ok:
            raise RenderError(f"ffmpeg failed ({self.proc.returncode}): {message}")

    def abort(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self._finish()
        self._release(ok=False)


def _write_strip(path: Path, frames: list, times: list[float], meta: dict) -> None:
    from PIL import Image, ImageDraw
    from PIL.PngImagePlugin import PngInfo

    height, width = frames[0].shape[:2]
    gap = 4
    strip = Image.new("RGB", (len(frames) * width + (len(frames) - 1) * gap, height), "white")
    draw = ImageDraw.Draw(strip)
    for i, (frame, t) in enumerate(zip(frames, times, strict=True)):
        x = i * (width + gap)
        strip.paste(Image.fromarray(frame), (x, 0))
        draw.text((x + 4, 3), f"t = {t:.1f} s", fill=(0, 0, 0))
    info = PngInfo()
    info.add_text("Software", f"jaxplan {meta.get('jaxplan_revision', 'unknown')}")
    for key, value in meta.items():
        info.add_text(str(key), str(value))
    with atomic_output(path) as tmp:
        strip.save(tmp, format="PNG", pnginfo=info)


def strip_path(out_path: str | os.PathLike) -> Path:
    """Where ``render_plan`` puts the PNG strip of an animation: ``<stem>_strip.png`` beside it."""
    out = Path(out_path)
    return out.with_name(f"{out.stem}_strip.png")


def render_plan(
    plan_json_path: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    fps: float = 10.0,
    width: int = 480,
    height: int = 360,
    strip_png: bool = True,
    strip_frames: int = 6,
    speed: float = 1.0,
    camera: str | None = None,
    azimuth: float = 120.0,
    elevation: float = -25.0,
    shadows: bool = True,
    scene: Scene | None = None,
) -> RenderResult:
    """Render the execution of a plan.json to a GIF or MP4 (by ``out_path``'s suffix) and a PNG
    strip (``strip_path(out_path)``), the planned palm path drawn in.

    Args:
        plan_json_path: the plan (``jaxplan plan``'s ``plan.json``; fields ``scene``,
            ``joint_names``, ``waypoints``, ``pick_waypoint``, ``place_waypoint``, ``mode``, and
            optionally ``trajectory``: see the module docstring).
        out_path: ``.gif`` or ``.mp4`` (MP4 needs ``ffmpeg`` on ``PATH``).
        fps: frames per second of the animation.
        width, height: image size in pixels (at most the scene's offscreen buffer, 1280 x 960
            for the built-in scene).
        strip_png: also write the PNG strip.
        strip_frames: frames in the strip (evenly spaced, first and last included).
        speed: playback speed (2: twice as fast as real time).
        camera: a camera of the model (e.g. ``head_rgbd``); default a free camera on the motion.
        azimuth, elevation: the free camera's direction [deg] (the default 120, -25 sees the
            robot from its front left, the table and the shelf behind it).
        shadows: render shadows (about twice as slow with software OpenGL); floor reflections
            are always off.
        scene: the scene to replay in (default: load the plan's ``scene`` file; pass it for a
            randomised scene, which shares its base's file).
    """
    out = Path(out_path)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ConfigurationError(
            f"unknown animation format {out.suffix or '(none)'!r} of {str(out)!r}; valid "
            f"choices: {', '.join(FORMATS)}"
        )
    for name, value in (("fps", fps), ("speed", speed)):
        if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
            raise ConfigurationError(f"{name} must be a positive number; got {value!r}")
    for name, value in (("width", width), ("height", height), ("strip_frames", strip_frames)):
        if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 1:
            raise ConfigurationError(f"{name} must be a positive integer; got {value!r}")
    ffmpeg = shutil.which("ffmpeg") if suffix == ".mp4" else None
    if suffix == ".mp4" and ffmpeg is None:
        raise RenderError(
            f"writing {str(out)!r} as MP4 needs an ffmpeg executable on PATH, and there is none "
            "here; write a .gif instead (or install ffmpeg)"
        )
    record = read_plan(plan_json_path)
    if scene is None:
        if not record.get("scene"):
            raise ConfigurationError(f"plan file {str(plan_json_path)!r} does not name its scene")
        scene = load_scene(record["scene"])
    replay = replay_plan(record, scene)
    model = scene.model
    view = _camera(model, camera, replay, azimuth, elevation)
    indices = _frame_indices(replay.t, float(fps), float(speed))
    strip_at = set()
    if strip_png:
        picks = np.linspace(0, len(indices) - 1, min(strip_frames, len(indices)))
        strip_at = set(np.rint(picks).astype(int).tolist())
    meta = {**run_metadata(), "plan": str(plan_json_path), "source": replay.source}
    renderer, backend = make_renderer(model, int(width), int(height))
    data = mujoco.MjData(model)
    strip, strip_times = [], []
    writer: _GifWriter | _Mp4Writer | None = None
    try:
        if suffix == ".gif":
            writer = _GifWriter(out, float(fps), meta)
        else:
            writer = _Mp4Writer(out, float(fps), meta, ffmpeg, int(width), int(height))
        for n, k in enumerate(indices):
            data.qpos[:] = replay.qpos[k]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=view)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            _draw_path(
                renderer.scene,
                replay.palm_path,
                replay.palm_waypoints,
                int(record["pick_waypoint"]),
                int(record["place_waypoint"]),
            )
            image = renderer.render().copy()
            writer.add(image)
            if n in strip_at:
                strip.append(image)
                strip_times.append(float(replay.t[k] - replay.t[0]))
    except BaseException:
        if isinstance(writer, _Mp4Writer):
            writer.abort()
        raise
    finally:
        renderer.close()
    writer.close()
    strip_file = None
    if strip_png:
        strip_file = strip_path(out)
        _write_strip(strip_file, strip, strip_times, meta)
    return RenderResult(
        animation=out,
        strip=strip_file,
        frames=len(indices),
        duration_s=float(replay.t[-1] - replay.t[0]),
        source=replay.source,
        gl_backend=backend,
    )
