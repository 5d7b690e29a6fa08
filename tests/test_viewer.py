"""The browser viewer (``jaxplan view``), tested as a person would use it: the viewer serves a
plan on a free port, headless Chromium (Debian's ``chromium``, driven by Playwright, no browser
download) opens it, waits for the scene, scrubs the time slider and picks another seed; the page's
own state panel and the screenshots' pixels must show the robot moved and the seed's path changed.

The plans are made here without planning: waypoints interpolated from the start configuration,
timed by the execution's own timing (``build_executions``) and recorded with
``plan_file.trajectory_record``, so they are schema-valid version 2 files. The simulated execution
is checked against ``jaxplan.rollout``'s C backend on the same execution.
"""

from __future__ import annotations

import argparse
import io
import json
import re
import shutil
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import sync_playwright

from jaxplan import frame_pose, rollout
from jaxplan.command_line import add_command
from jaxplan.errors import ConfigurationError
from jaxplan.execution import build_executions
from jaxplan.plan_file import FRAMES, UNITS, scene_reference, trajectory_record
from jaxplan.scene import load_scene
from jaxplan.viewer import (
    CHROMIUM_FLAGS,
    DEFAULT_HOST,
    SEED_PATH_RGB,
    add_view_command,
    find_plans,
    load_plan,
    serve,
    simulate_execution,
)

ROOT = Path(__file__).resolve().parent.parent
PICK, PLACE, K = 5, 10, 10
MOVED = (0.8, 0.1, 0.48)
"""Where task_000 (a batch task) puts the pick object (the scene file has it at 0.78, 0.05)."""
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


# --------------------------------------------------------------------------- plans made here


def _waypoints(scene, delta: dict[str, float], bend: dict[str, float]) -> np.ndarray:
    """(K + 1, 8): the start, moved by ``delta`` along the way, bowed by ``bend`` midway."""
    names = scene.robot.planning_joint_names
    d, b = np.zeros(8), np.zeros(8)
    for name, value in delta.items():
        d[names.index(name)] = value
    for name, value in bend.items():
        b[names.index(name)] = value
    s = np.linspace(0.0, 1.0, K + 1)[:, None]
    return np.asarray(scene.q_start) + s * d + np.sin(np.pi * s) * b


SEED_0 = dict(
    delta={"base_x": -0.3, "base_y": -0.3, "base_yaw": 0.8, "arm_lift_joint": 0.4,
           "arm_flex_joint": -0.5, "wrist_flex_joint": 0.5},
    bend={"arm_roll_joint": 0.6},
)  # fmt: skip
SEED_1 = dict(
    delta={"base_x": -0.1, "base_y": 0.4, "base_yaw": -0.7, "arm_lift_joint": 0.6,
           "arm_flex_joint": -1.2},
    bend={"wrist_flex_joint": 0.8, "base_x": -0.3},
)  # fmt: skip


def _seed(index, status, w, cost, verified=None, verdict=None) -> dict:
    return {
        "seed": index,
        "status": status,
        "cost": cost,
        "grasp": 0,
        "waypoints": [[None if not np.isfinite(x) else float(x) for x in row] for row in w],
        "verification": None if verified is None else {"ok": verified, "problems": []},
        "verdict": verdict,
    }


def _record(scene, folder: Path, seeds: list[dict], best: int | None, trajectory) -> dict:
    obj_pos, _ = scene.body_pose(scene.pick_object)
    place_pos, _ = scene.site_pose(scene.place_target)
    statuses = [s["status"] for s in seeds]
    best_seed = seeds[best] if best is not None else None
    verdict = None if best_seed is None else best_seed["verdict"]
    return {
        "schema_version": 2,
        "units": UNITS,
        "frames": FRAMES,
        "scene": scene_reference(scene.path, folder),
        "pick_object": scene.pick_object,
        "place_target": scene.place_target,
        "mode": "one-step",
        "status": "success" if best is not None else "infeasible",
        "joint_names": list(scene.robot.planning_joint_names),
        "waypoints": None if best_seed is None else best_seed["waypoints"],
        "pick_waypoint": PICK,
        "place_waypoint": PLACE,
        "pick_pose": {"position": obj_pos.tolist(), "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]},
        "place_pose": {"position": place_pos.tolist(), "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]},
        "grasp": {
            "label": "made by the test",
            "approach_world": [1.0, 0.0, 0.0],
            "finger_axis_world": [0.0, 1.0, 0.0],
        },
        "planning_time_s": 1.25,
        "path_length": None,
        "cost": None if best_seed is None else best_seed["cost"],
        "num_seeds": len(seeds),
        "best_seed": best,
        "lowest_cost_seed": best,
        "seed_status_counts": {n: statuses.count(n) for n in sorted(set(statuses))},
        "seeds": seeds,
        "perceived": False,
        "execution_time_s": None if verdict is None else verdict["execution_time_s"],
        "simulation": {
            "verdict": verdict,
            "simulated_seeds": [] if best is None else [best],
            "simulation_time_s": 0.5,
        },
        "trajectory": trajectory,
        "meta": {"made_by": "tests/test_viewer.py"},
    }


@pytest.fixture(scope="module")
def batch(scene, tmp_path_factory) -> Path:
    """A batch folder: task_000 (a plan of three seeds, the first returned, with its timed
    trajectory), task_001 (a failed plan), a summary.json and a folder that is no task."""
    root = tmp_path_factory.mktemp("batch")
    w0 = _waypoints(scene, **SEED_0)
    w1 = _waypoints(scene, **SEED_1)
    w2 = w1.copy()
    w2[3:] = np.nan  # a diverged seed
    ex = build_executions(scene.robot, w0, mode="one-step", pick_waypoint=PICK)
    trajectory = trajectory_record(types.SimpleNamespace(best_execution=ex))
    duration = float(trajectory["t"][-1])
    executable = {"executable": True, "reasons": [], "execution_time_s": duration}
    contact = {
        "executable": False,
        "reasons": ["disallowed contact: robot: upper_arm / table_top at 3.1 s"],
        "execution_time_s": None,
    }
    seeds = [
        _seed(0, "converged", w0, 2.5, True, executable),
        _seed(1, "converged", w1, 1.9, True, contact),
        _seed(2, "iteration_limit", w2, None),
    ]
    task = root / "task_000"
    task.mkdir()
    record = _record(scene, task, seeds, 0, trajectory)
    # as jaxplan batch writes it: the task's settings (here the pick object moved a little)
    record["batch"] = {
        "task": "task_000",
        "source": "tasks.jsonl:1",
        "settings": {"objects": {scene.pick_object: {"position": list(MOVED)}}, "mode": "one-step",
                     "seeds": 3, "key": 0, "scene_sha256": "builtin"},
    }  # fmt: skip
    (task / "plan.json").write_text(json.dumps(record))
    failed = root / "task_001"
    failed.mkdir()
    seeds = [_seed(0, "infeasible", w1, 40.0), _seed(1, "iteration_limit", w0, 9.0)]
    (failed / "plan.json").write_text(json.dumps(_record(scene, failed, seeds, None, None)))
    (root / "not_a_task").mkdir()
    rows = [
        {"task": "task_000", "status": "success", "reason": None, "planning_time_s": 1.25},
        {"task": "task_001", "status": "infeasible", "reason": "no seed converged"},
        {"task": "task_002", "status": "error", "reason": "ValueError: bad scene"},
    ]
    (root / "summary.json").write_text(json.dumps({"counts": {"success": 1}, "tasks": rows}))
    return root


# --------------------------------------------------------------------------- the command


def test_view_command_serves_localhost_unless_told_and_imports_nothing_heavy():
    parser = argparse.ArgumentParser(prog="jaxplan")
    sub = parser.add_subparsers(dest="command", required=True)
    view = add_view_command(sub, add_command)
    args = parser.parse_args(["view", "results/plan/plan.json"])
    assert args.host == DEFAULT_HOST == "127.0.0.1" and args.port == 8080
    assert callable(args.func) and "unchanged" in args.interrupted
    args = parser.parse_args(["view", "DIR", "--port", "0", "--host", "0.0.0.0", "--seed", "3"])
    assert (args.host, args.port, args.seed) == ("0.0.0.0", 0, 3)
    assert "PLAN_JSON_OR_BATCH_DIR" in view.format_help()
    assert "jaxplan view results/plan/plan.json" in view.format_help()
    # building the command imports neither viser nor MuJoCo nor JAX (--help stays fast)
    code = (
        "import argparse, sys; from jaxplan.viewer import add_view_command; "
        "p = argparse.ArgumentParser(); s = p.add_subparsers(); "
        "add_view_command(s, lambda sub, name, help, description, examples: "
        "sub.add_parser(name, help=help, description=description)); "
        "print(sorted(m for m in ('viser', 'mujoco', 'jax') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


# --------------------------------------------------------------------------- reading plans


def _broken(batch: Path, tmp_path: Path, change) -> Path:
    record = json.loads((batch / "task_000" / "plan.json").read_text())
    change(record)
    path = tmp_path / "task_000" / "plan.json"
    path.parent.mkdir(exist_ok=True)
    record["scene"] = scene_reference((batch / "task_000" / record["scene"]).resolve(), path.parent)
    path.write_text(json.dumps(record))
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r["seeds"][1].update(cost="cheap"), "seeds/1/cost"),
        (lambda r: r.pop("seeds"), "'seeds' is a required property"),
        (lambda r: r["seeds"][1]["waypoints"][4].pop(), "seeds/1/waypoints"),
        (lambda r: r["trajectory"]["t"].pop(), "trajectory/t"),
        (lambda r: r.update(best_seed=7), "best_seed 7"),
        (lambda r: r.update(pick_waypoint=11), "pick_waypoint 11"),
        (lambda r: r.update(scene="no_such_scene.xml"), "does not exist"),
        (lambda r: r.update(schema_version=3), "schema_version 3"),
    ],
)
def test_a_malformed_plan_is_refused_before_anything_is_served(batch, tmp_path, change, message):
    path = _broken(batch, tmp_path, change)
    with pytest.raises(ConfigurationError, match=re.escape(message)):
        load_plan(path)
    with pytest.raises(ConfigurationError, match=re.escape(message)):
        serve(path, port=0)


def test_not_json_and_no_plans_are_refused(tmp_path):
    bad = tmp_path / "plan.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigurationError, match="not valid JSON"):
        serve(bad, port=0)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ConfigurationError, match=r"holds no plan\.json"):
        find_plans(empty)
    with pytest.raises(ConfigurationError, match="does not exist"):
        find_plans(tmp_path / "missing")


def test_batch_folder_lists_its_tasks_and_shows_a_failed_plan(batch):
    entries, summary = find_plans(batch)
    assert [e.name for e in entries] == ["task_000", "task_001", "task_002"]
    assert summary["counts"] == {"success": 1}
    ok, failed, error = entries
    assert (ok.status, ok.executable, ok.planning_time_s) == ("success", True, 1.25)
    assert ok.execution_time_s > 3.0 and ok.problem is None
    assert (failed.status, failed.executable, failed.execution_time_s) == ("infeasible", None, None)
    assert failed.reason == "no seed converged"
    assert error.status == "error" and "ValueError: bad scene" in error.problem
    assert "✓" in ok.label() and "exec" in ok.label() and "✗" in failed.label()
    with serve(batch, port=0) as viewer:
        state = viewer.state()
        assert state["task"] == "task_000" and state["winner"] == 0
        # the batch task's own scene: the pick object where the task put it
        scene = load_scene(None)
        adr = scene.model.jnt_qposadr[scene.model.body(scene.pick_object).jntadr[0]]
        assert np.allclose(state["qpos"][adr : adr + 3], MOVED)
        viewer.select_task("task_001")
        state = viewer.state()
        assert state["task"] == "task_001" and state["problem"] is None
        assert state["winner"] is None and state["source"] == "start"
        assert state["seed"] == 1 and state["seed_path"] is not None  # the cheaper seed first
        assert any("planning failed" in note for note in state["notes"])
        viewer.select_task("task_002")
        assert "no plan.json (error: ValueError: bad scene)" in viewer.state()["problem"]
        with pytest.raises(ConfigurationError, match="unknown task"):
            viewer.select_task("task_003")


# --------------------------------------------------------------------------- the simulation


def test_simulated_execution_matches_the_rollout_backend(scene, batch):
    """The viewer's re-run of the recorded trajectory is the C backend's execution of it."""
    record = load_plan(batch / "task_000" / "plan.json")
    w0 = np.asarray(record["waypoints"])
    pick_pose = (np.asarray(record["pick_pose"]["position"]), np.eye(3))
    ex = build_executions(
        scene.robot, w0, mode="one-step", pick_waypoint=PICK, palm_pick_pose=pick_pose
    )
    summary = rollout.run(scene, ex, backend="c")
    sim = simulate_execution(record, scene)
    assert len(sim.t) == ex.num_ticks
    assert sim.tracking_error == pytest.approx(float(summary.tracking_error.max()), abs=1e-9)
    q_adr = [scene.model.joint(n).qposadr[0] for n in scene.robot.planning_joint_names]
    assert np.abs(sim.qpos[-1, q_adr] - np.asarray(ex.q_ref[0, -1])).max() < 0.02
    palm, _ = frame_pose(scene.robot, np.asarray(ex.q_ref[0]), "hand_palm_link")
    assert np.linalg.norm(sim.palm_path - np.asarray(palm), axis=1).max() < 0.03
    no_trajectory = load_plan(batch / "task_001" / "plan.json")
    with pytest.raises(ConfigurationError, match="no recorded trajectory"):
        simulate_execution(no_trajectory, scene)


# --------------------------------------------------------------------------- in the browser

STATE_TIME = re.compile(r"t = ([0-9.]+) s of ([0-9.]+) s")
STATE_PALM = re.compile(r"palm: \(([-0-9.]+), ([-0-9.]+), ([-0-9.]+)\) m")
STATE_SEED = re.compile(r"seed shown: (\d+)")


def _pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _settled(page, timeout_s: float = 30.0) -> np.ndarray:
    """The page's picture once two screenshots in a row are (almost) the same."""
    deadline = time.monotonic() + timeout_s
    previous = _pixels(page.screenshot())
    while time.monotonic() < deadline:
        time.sleep(0.4)
        image = _pixels(page.screenshot())
        if (np.abs(image - previous).sum(axis=-1) > 30).mean() < 1e-4:
            return image
        previous = image
    raise AssertionError("the page kept changing for 30 s")


def _state(page) -> str:
    return page.get_by_text("seed shown:").locator("xpath=../..").inner_text()


def _wait_for_state(page, pattern: str, timeout_s: float = 20.0) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = _state(page)
        if re.search(pattern, text):
            return text
        time.sleep(0.1)
    raise AssertionError(f"the state panel never showed {pattern!r}; it shows {_state(page)!r}")


def _magenta(image: np.ndarray) -> np.ndarray:
    """Pixels of the selected seed's path colour."""
    r, g, b = (image[..., i] for i in range(3))
    want = SEED_PATH_RGB
    return (abs(r - want[0]) < 45) & (g < 110) & (abs(b - want[2]) < 55) & (r - g > 90)


@pytest.mark.alone  # Chromium (1 GB) beside a planner file passed 4 GB: results/bench_suite_ordered
def test_browser_scrubs_the_plan_and_selects_another_seed(batch, tmp_path):
    plan = batch / "task_000" / "plan.json"
    before = (plan.read_bytes(), plan.stat().st_mtime_ns)
    assert Path(CHROMIUM).is_file(), (
        "the viewer's test needs Chromium: apt-get install chromium (.ci/run installs it)"
    )
    viewer = serve(plan, port=0)
    try:
        assert viewer.server.get_host() == "127.0.0.1" and viewer.port > 0
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_FLAGS))
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(viewer.url)
                page.get_by_text("seed shown:").wait_for(timeout=60_000)
                for button in page.locator(".mantine-Notification-closeButton").all():
                    button.click()  # "software WebGL" notice
                assert page.locator("canvas").first.is_visible()
                text = _wait_for_state(page, r"t = 0\.00 s")
                start_palm = np.array(STATE_PALM.search(text).groups(), dtype=float)
                duration = float(STATE_TIME.search(text).group(2))
                assert int(STATE_SEED.search(text).group(1)) == 0  # the winner first
                path_0 = np.asarray(viewer.state()["seed_path"])
                shot_start = _settled(page)
                label = page.locator("label", has_text="time [s]")
                panel_left = int(label.bounding_box()["x"]) - 30  # the scene is left of it

                # scrub: click the time slider's track at 60 %
                slider = page.locator(f"[id='{label.get_attribute('for')}']")
                track = slider.locator(".mantine-Slider-track")
                box = track.bounding_box()
                page.mouse.click(box["x"] + 0.6 * box["width"], box["y"] + box["height"] / 2)
                text = _wait_for_state(page, r"t = (?!0\.00 )")
                t_shown = float(STATE_TIME.search(text).group(1))
                assert abs(t_shown - 0.6 * duration) < 0.05 * duration
                palm = np.array(STATE_PALM.search(text).groups(), dtype=float)
                assert np.linalg.norm(palm - start_palm) > 0.1  # the page says the palm moved
                state = viewer.state()
                assert state["time_s"] == pytest.approx(t_shown, abs=0.006)
                assert np.allclose(state["palm"], palm, atol=1e-3)
                shot_scrubbed = _settled(page)
                moved = np.abs(shot_scrubbed - shot_start).sum(axis=-1) > 60
                assert moved[:, :panel_left].mean() > 0.003, "the robot did not move on screen"

                # select seed 1 from the drop-down
                seed_label = page.locator("label", has_text=re.compile(r"^seed$"))
                page.locator(f"[id='{seed_label.get_attribute('for')}']").click()
                page.get_by_role("option", name=re.compile(r"^seed 1:")).click()
                text = _wait_for_state(page, r"seed shown: 1\b")
                assert re.search(r"t = ([0-9.]+) s", text).group(1) == f"{t_shown:.2f}"
                state = viewer.state()
                assert state["seed"] == 1 and state["winner"] == 0
                path_1 = np.asarray(state["seed_path"])
                shot_seed = _settled(page)
                Image.fromarray(shot_seed.astype(np.uint8)).save(tmp_path / "viewer.png")
            finally:
                browser.close()
    finally:
        viewer.close()
    # the seed's path changed: in the viewer's state and on screen
    assert path_1.shape == path_0.shape and np.abs(path_1 - path_0).max() > 0.2
    before_px, after_px = (
        _magenta(shot_scrubbed[:, :panel_left]),
        _magenta(shot_seed[:, :panel_left]),
    )
    assert before_px.sum() > 100 and after_px.sum() > 100, (before_px.sum(), after_px.sum())
    overlap = (before_px & after_px).sum() / min(before_px.sum(), after_px.sum())
    assert overlap < 0.5, f"the magenta path hardly moved on screen (overlap {overlap:.2f})"
    # and the plan file was only read
    assert (plan.read_bytes(), plan.stat().st_mtime_ns) == before
