"""jaxplan: JAX-accelerated batch trajectory optimisation for one-step pick-and-place."""

from .assets import (
    PLANNING_JOINTS,
    default_scene_xml,
    hsr_spheres,
    hsr_urdf,
    hsr_xml,
    planner_limits,
)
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
from .planner import Plan, PlanConfig, plan, plan_many
from .scenarios import random_scene
from .scene import Scene, default_scene, load_scene
from .sharding import batch_mesh

__all__ = [
    "PLANNING_JOINTS",
    "ConfigurationError",
    "FrameNotFoundError",
    "JaxplanError",
    "Plan",
    "PlanConfig",
    "Robot",
    "Scene",
    "SceneError",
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
    "plan",
    "plan_many",
    "planner_limits",
    "random_scene",
    "sample_configurations",
]
