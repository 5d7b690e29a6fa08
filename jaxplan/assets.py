"""Where the bundled models live, and the planner limits recorded beside the robot model.

In a source checkout (or an editable install) the models are the top-level ``models/`` folder; a
wheel carries the same folder as ``jaxplan/models``.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

from .errors import SceneError

PLANNING_JOINTS: tuple[str, ...] = (
    "base_x",
    "base_y",
    "base_yaw",
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
"""The HSR's 8-DoF whole-body planning chain, in the order of every ``q`` jaxplan takes."""


@functools.cache
def models_dir() -> Path:
    """The folder holding ``hsr/`` and ``scenes/``."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "models", here.parent / "models"):
        if (candidate / "hsr" / "hsr.xml").is_file():
            return candidate
    raise SceneError(f"jaxplan's bundled models were not found next to {here}")


def hsr_xml() -> Path:
    """The HSR-B MJCF model."""
    return models_dir() / "hsr" / "hsr.xml"


def hsr_urdf() -> Path:
    """The independently written URDF of the same kinematics (the FK oracle's input)."""
    return models_dir() / "hsr" / "hsr.urdf"


def hsr_spheres() -> Path:
    """The robot's collision spheres and checked self-collision link pairs
    (written by ``scripts/make_spheres.py``)."""
    return models_dir() / "hsr" / "spheres.json"


def default_scene_xml() -> Path:
    """The paper's pick-and-place scene: table, groceries, shelf, and the robot."""
    return models_dir() / "scenes" / "pick_place.xml"


@functools.cache
def planner_limits() -> dict[str, dict[str, float]]:
    """Velocity and acceleration limits of the planning joints, from ``models/hsr/limits.json``.

    Returns ``{joint: {"velocity": v, "acceleration": a}}`` for every name in ``PLANNING_JOINTS``.
    """
    path = models_dir() / "hsr" / "limits.json"
    joints = json.loads(path.read_text())["joints"]
    missing = [name for name in PLANNING_JOINTS if name not in joints]
    if missing:
        raise SceneError(f"{path} lacks limits for {', '.join(missing)}")
    return {
        name: {
            "velocity": float(joints[name]["velocity"]),
            "acceleration": float(joints[name]["acceleration"]),
        }
        for name in PLANNING_JOINTS
    }
