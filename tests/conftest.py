"""Shared fixtures. Precision checks run in float64."""

import atexit
import ctypes
import ctypes.util
import gc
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
from jaxplan import program_store  # noqa: E402


def _return_freed_memory() -> None:
    """Give the heap's free pages back to the system (glibc's ``malloc_trim``; elsewhere a
    no-op)."""
    name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(name) if name else None
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


@pytest.fixture(autouse=True, scope="module")
def release_compiled_programs():
    """After each test file, drop the programs it compiled (jit's caches, the program store's
    loaded programs) and return the memory: a later file that needs one loads it from this
    session's persistent compilation cache (a load, not a compilation) instead of every file's
    programs staying resident, so the suite's memory peak is about one file's, not their sum
    (470 passed with 3.2 GB at most, 5.8 GB before; README)."""
    yield
    jax.clear_caches()
    program_store.forget()
    gc.collect()
    _return_freed_memory()


@pytest.fixture(scope="session")
def scene() -> jaxplan.Scene:
    return jaxplan.default_scene()


@pytest.fixture(scope="session")
def robot(scene) -> jaxplan.Robot:
    return scene.robot


def random_configurations(robot: jaxplan.Robot, count: int, seed: int = 0) -> np.ndarray:
    """In-limit configurations of the planning joints; the unlimited base within a few metres."""
    return jaxplan.sample_configurations(robot, count, seed)
