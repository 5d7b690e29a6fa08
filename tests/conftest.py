"""Shared fixtures. Precision checks run in float64."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxplan  # noqa: E402


@pytest.fixture(scope="session")
def scene() -> jaxplan.Scene:
    return jaxplan.default_scene()


@pytest.fixture(scope="session")
def robot(scene) -> jaxplan.Robot:
    return scene.robot


def random_configurations(robot: jaxplan.Robot, count: int, seed: int = 0) -> np.ndarray:
    """In-limit configurations of the planning joints; the unlimited base within a few metres."""
    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(robot.q_lower), robot.q_lower, [-3.0, -3.0, -np.pi, 0, 0, 0, 0, 0])
    upper = np.where(np.isfinite(robot.q_upper), robot.q_upper, [3.0, 3.0, np.pi, 0, 0, 0, 0, 0])
    return rng.uniform(lower, upper, size=(count, robot.num_q))
