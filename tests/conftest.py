"""Shared fixtures. Precision checks run in float64."""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# a fresh persistent compilation cache per test session (plan() turns one on by default), shared
# with the command-line processes the tests start: the suite measures a cold start, and leaves
# the user's own cache alone
if "JAXPLAN_CACHE_DIR" not in os.environ:
    os.environ["JAXPLAN_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxplan-test-cache-")
    atexit.register(shutil.rmtree, os.environ["JAXPLAN_CACHE_DIR"], ignore_errors=True)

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
