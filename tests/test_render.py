"""Renders: a plan.json replayed to a GIF and a PNG strip offscreen (EGL), the planned palm path
drawn in; the replay follows the timed waypoints and carries the object from the pick; bad input and a missing OpenGL context give clear errors.

The plan is built by straight-line interpolation from the start configuration (the renderer
replays what it is given and does not judge it), so no planning is needed.
"""

from __future__ import annotations

import json
import os

import mujoco
import numpy as np
import pytest
from PIL import Image

from jaxplan import frame_pose, render
from jaxplan.errors import ConfigurationError

PICK, PLACE = 2, 4
SIZE = (64, 48)


@pytest.fixture
def gl(monkeypatch):
    """Offscreen rendering through EGL (headless); skipped only if no OpenGL backend works."""
    monkeypatch.setenv("MUJOCO_GL", "egl")
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    try:
        renderer, backend = render.make_renderer(model, 8, 8)
    except render.RenderError as err:
        monkeypatch.setenv("MUJOCO_GL", "osmesa")
        try:
            renderer, backend = render.make_renderer(model, 8, 8)
        except render.RenderError:
            pytest.skip(f"no OpenGL backend for offscreen rendering works here: {err}")
    renderer.close()
    return backend


def make_record(scene, mode="one-step") -> dict:
    """Start -> (2 steps) -> pick-like configuration -> (2 steps) -> place-like configuration."""
    q0 = scene.q_start
    q1 = q0 + np.array([0.2, 0.05, 0.2, 0.25, -0.6, 0.0, 0.2, 0.0])
    q2 = q0 + np.array([0.05, 0.3, 1.0, 0.4, -0.4, 0.0, 0.4, 0.0])
    w = np.vstack([q0, 0.5 * (q0 + q1), q1, 0.5 * (q1 + q2), q2])
    return {
        "scene": str(scene.path),
        "mode": mode,
        "status": "success",
        "joint_names": list(scene.robot.planning_joint_names),
        "waypoints": w.tolist(),
        "pick_waypoint": PICK,
        "place_waypoint": PLACE,
    }


def write(tmp_path, record, name="plan.json"):
    path = tmp_path / name
    path.write_text(json.dumps(record))
    return path


def test_render_writes_a_gif_and_a_strip_with_the_palm_path(tmp_path, scene, gl):
    plan = write(tmp_path, make_record(scene))
    out = tmp_path / "out" / "plan.gif"
    result = render.render_plan(
        plan, out, fps=2.0, width=SIZE[0], height=SIZE[1], strip_frames=3, shadows=False
    )
    assert result.animation == out and result.strip == tmp_path / "out" / "plan_strip.png"
    assert result.source == "waypoints" and result.gl_backend in ("egl", "osmesa")
    # a frame every 0.5 s from the start, and the end state
    assert int(result.duration_s * 2.0) + 1 <= result.frames <= int(result.duration_s * 2.0) + 2
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.size == SIZE
        assert gif.n_frames == result.frames
        meta = json.loads(gif.info["comment"])
        assert meta["jaxplan_revision"] and meta["mujoco_version"] == mujoco.__version__
        assert meta["plan"] == str(plan) and meta["command"]
    with Image.open(result.strip) as strip:
        assert strip.size == (3 * SIZE[0] + 2 * 4, SIZE[1])
        assert strip.text["jaxplan_revision"] == meta["jaxplan_revision"]
        pixels = np.asarray(strip.convert("RGB")).astype(int)
    assert pixels.std() > 10  # an image of the scene, not a blank frame
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    assert np.sum((b > 150) & (b > r + 60) & (b > g + 20)) > 0  # the blue palm path
    assert not list(out.parent.glob("*.tmp"))


def test_replay_follows_the_timed_waypoints_and_carries_the_object(scene):
    record = make_record(scene, mode="two-step")
    replay = render.replay_plan(record, scene)
    assert replay.source == "waypoints"
    model, robot = scene.model, scene.robot
    w = np.asarray(record["waypoints"])
    adr = [model.jnt_qposadr[model.joint(n).id] for n in robot.planning_joint_names]
    np.testing.assert_allclose(replay.qpos[0, adr], w[0], atol=1e-9)
    np.testing.assert_allclose(replay.qpos[-1, adr], w[-1], atol=1e-6)
    assert np.allclose(np.diff(replay.t), 0.01)  # the controller's 100 Hz
    # every waypoint is passed: the replay comes within half a 100 Hz tick of each (a joint
    # at its velocity limit moves that much between two samples)
    v = np.asarray(robot.velocity_limit)
    for q in w:
        assert np.min(np.max(np.abs(replay.qpos[:, adr] - q) / v, axis=1)) <= 0.5 / 100 + 1e-9
    # the object stays put until the pick, then keeps its pose relative to the palm
    body = model.body(scene.pick_object).id
    obj = model.jnt_qposadr[model.body_jntadr[body]]
    pos = replay.qpos[:, obj : obj + 3]
    k_pick = int(np.argmin(np.max(np.abs(replay.qpos[:, adr] - w[PICK]), axis=1)))
    before = pos[: k_pick - 1]
    np.testing.assert_allclose(
        before, np.broadcast_to(scene.qpos_start[obj : obj + 3], before.shape), atol=1e-12
    )
    palm_p, palm_r = (
        np.asarray(x) for x in frame_pose(robot, replay.qpos[:, adr], "hand_palm_link")
    )
    rel = np.einsum("kji,kj->ki", palm_r, pos - palm_p)[k_pick + 1 :]
    np.testing.assert_allclose(rel, np.broadcast_to(rel[0], rel.shape), atol=1e-9)
    assert np.linalg.norm(pos[-1] - pos[0]) > 0.1  # it was carried
    np.testing.assert_allclose(replay.palm_path[-1], palm_p[-1], atol=1e-9)
    assert replay.palm_waypoints.shape == (len(w), 3)


def test_bad_render_input_gives_clear_errors(tmp_path, scene, monkeypatch):
    good = write(tmp_path, make_record(scene))
    with pytest.raises(ConfigurationError, match="does not exist"):
        render.render_plan(tmp_path / "missing.json", tmp_path / "x.gif")
    infeasible = write(
        tmp_path, {**make_record(scene), "status": "infeasible", "waypoints": None}, "bad.json"
    )
    with pytest.raises(ConfigurationError, match=r"no waypoints.*'infeasible'"):
        render.render_plan(infeasible, tmp_path / "x.gif")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(ConfigurationError, match="not valid JSON"):
        render.render_plan(tmp_path / "broken.json", tmp_path / "x.gif")
    with pytest.raises(ConfigurationError, match=r"valid choices: \.gif, \.mp4"):
        render.render_plan(good, tmp_path / "x.avi")
    with pytest.raises(ConfigurationError, match="fps must be a positive number"):
        render.render_plan(good, tmp_path / "x.gif", fps=0)
    with pytest.raises(ConfigurationError, match="camera 'nose' not found; available: head_rgbd"):
        render.render_plan(good, tmp_path / "x.gif", camera="nose")
    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    with pytest.raises(render.RenderError, match="needs an ffmpeg executable"):
        render.render_plan(good, tmp_path / "x.mp4")
    assert not list(tmp_path.glob("x.*"))


def test_a_missing_opengl_context_says_how_to_get_one(tmp_path, scene, monkeypatch):
    def no_context(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded")

    monkeypatch.setattr(render.mujoco, "Renderer", no_context)
    with pytest.raises(render.RenderError, match=r"MUJOCO_GL=egl.*MUJOCO_GL=osmesa"):
        render.render_plan(write(tmp_path, make_record(scene)), tmp_path / "x.gif")
    assert not (tmp_path / "x.gif").exists()


def test_mp4_frames_are_piped_to_ffmpeg(tmp_path, scene, gl, monkeypatch):
    """The MP4 path with a stand-in ffmpeg that stores its raw input (this machine has no
    encoder): the frames arrive as rgb24 of the stated size and the file appears atomically."""
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text(
        '#!/bin/sh\nprintf "%s\\n" "$@" > "$0.args"\nfor a; do out="$a"; done\ncat > "$out"\n'
    )
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{os.environ['PATH']}")
    out = tmp_path / "plan.mp4"
    result = render.render_plan(
        write(tmp_path, make_record(scene)), out, fps=2.0, width=32, height=24, shadows=False
    )
    assert out.stat().st_size == result.frames * 32 * 24 * 3
    args = (tmp_path / "bin" / "ffmpeg.args").read_text().split("\n")
    assert args[args.index("-s") + 1] == "32x24" and args[args.index("-pix_fmt") + 1] == "rgb24"
    assert any(a.startswith("comment=") and "jaxplan_revision" in a for a in args)
    assert result.strip.is_file() and not list(tmp_path.glob(".plan.mp4.*"))


def test_a_failing_ffmpeg_is_reported_and_leaves_no_file(tmp_path, scene, gl, monkeypatch):
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text('#!/bin/sh\necho "no such encoder" >&2\nexit 3\n')
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{os.environ['PATH']}")
    with pytest.raises(render.RenderError, match=r"ffmpeg (failed|stopped).*no such encoder"):
        render.render_plan(
            write(tmp_path, make_record(scene)), tmp_path / "plan.mp4", fps=2.0, width=32,
            height=24, shadows=False,
        )  # fmt: skip
    assert not list(tmp_path.glob("*plan.mp4*"))
