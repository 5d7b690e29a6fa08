"""Shared fixtures. Precision checks run in float64."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# no persistent compilation cache in the tests (plan() turns one on by default): every test
# session compiles from scratch, in this process and in the command-line processes it starts,
# and the user's own cache is left alone
os.environ["JAXPLAN_NO_CACHE"] = "1"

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
    return jaxplan.sample_configurations(robot, count, seed)
