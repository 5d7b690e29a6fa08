"""jaxplan: JAX-accelerated batch trajectory optimisation for one-step pick-and-place.

The stack, each layer importing only those to its left (the README's Layout section places
every module): models (``assets``) -> ``kinematics`` -> ``collision`` -> ``problem`` ->
``solver`` -> ``task`` (with ``grasps``, ``contacts``) -> ``planner`` (candidates) and
``verify`` -> ``execution`` / ``rollout`` (simulation) -> ``pipeline`` (``plan``) ->
``perception`` -> ``experiments`` -> ``batch`` / ``viewer`` -> ``cli``.

The public names are imported on first use (``jaxplan.plan`` imports the planner, JAX and
MuJoCo then), so that ``import jaxplan`` and the command line's ``--help`` stay fast.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

_EXPORTS = {
    "ConfigurationError": "errors",
    "ContactRules": "contacts",
    "ExecutionConfig": "config",
    "FrameNotFoundError": "errors",
    "JaxplanError": "errors",
    "MODES": "choices",
    "PLANNING_JOINTS": "assets",
    "Plan": "pipeline",
    "PlanConfig": "config",
    "ProblemConfig": "config",
    "Robot": "kinematics",
    "Scene": "scene",
    "SceneError": "errors",
    "SeedingConfig": "config",
    "SolverConfig": "solver",
    "Status": "solver",
    "Task": "task",
    "Verdict": "rollout",
    "Verification": "verify",
    "VerificationConfig": "config",
    "batch_mesh": "sharding",
    "default_scene": "scene",
    "default_scene_xml": "assets",
    "forward_kinematics": "kinematics",
    "frame_index": "kinematics",
    "frame_jacobian": "kinematics",
    "frame_pose": "kinematics",
    "hsr_spheres": "assets",
    "hsr_urdf": "assets",
    "hsr_xml": "assets",
    "joint_values": "kinematics",
    "load_scene": "scene",
    "perceived_task": "perception",
    "plan": "pipeline",
    "plan_many": "pipeline",
    "planner_limits": "assets",
    "random_scene": "scenarios",
    "resolve_task": "task",
    "sample_configurations": "kinematics",
    "solve_seeds": "solver",
    "verify_trajectory": "verify",
}
"""Public name -> the module that defines it."""

if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from .assets import (
        PLANNING_JOINTS,
        default_scene_xml,
        hsr_spheres,
        hsr_urdf,
        hsr_xml,
        planner_limits,
    )
    from .choices import MODES
    from .config import (
        ExecutionConfig,
        PlanConfig,
        ProblemConfig,
        SeedingConfig,
        VerificationConfig,
    )
    from .contacts import ContactRules
    from .errors import ConfigurationError, FrameNotFoundError, JaxplanError, SceneError
    from .kinematics import (
        Robot,
        forward_kinematics,
        frame_index,
        frame_jacobian,
        frame_pose,
        joint_values,
        sample_configurations,
    )
    from .perception import perceived_task
    from .pipeline import Plan, plan, plan_many
    from .rollout import Verdict
    from .scenarios import random_scene
    from .scene import Scene, default_scene, load_scene
    from .sharding import batch_mesh
    from .solver import SolverConfig, Status, solve_seeds
    from .task import Task, resolve_task
    from .verify import Verification, verify_trajectory


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'jaxplan' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "MODES",
    "PLANNING_JOINTS",
    "ConfigurationError",
    "ContactRules",
    "ExecutionConfig",
    "FrameNotFoundError",
    "JaxplanError",
    "Plan",
    "PlanConfig",
    "ProblemConfig",
    "Robot",
    "Scene",
    "SceneError",
    "SeedingConfig",
    "SolverConfig",
    "Status",
    "Task",
    "Verdict",
    "Verification",
    "VerificationConfig",
    "batch_mesh",
    "default_scene",
    "default_scene_xml",
    "forward_kinematics",
    "frame_index",
    "frame_jacobian",
    "frame_pose",
    "hsr_spheres",
    "hsr_urdf",
    "hsr_xml",
    "joint_values",
    "load_scene",
    "perceived_task",
    "plan",
    "plan_many",
    "planner_limits",
    "random_scene",
    "resolve_task",
    "sample_configurations",
    "solve_seeds",
    "verify_trajectory",
]
