"""Shared fixtures. Precision checks run in float64."""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# the persistent compilation cache (plan() turns it on) in a folder of this session's own:
# every session compiles from scratch and the user's cache is left alone, while the processes
# the tests start (the Ray workers, command-line runs) load what this process compiled, as the
# processes of a user's cluster share a cache
os.environ.pop("JAXPLAN_NO_CACHE", None)
os.environ["JAXPLAN_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxplan-test-cache-")
atexit.register(shutil.rmtree, os.environ["JAXPLAN_CACHE_DIR"], ignore_errors=True)

import jax  # noqa: E402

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
