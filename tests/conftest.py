"""Shared fixtures. Precision checks run in float64."""

from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import fcntl
import gc
import json
import os
import shutil
import tempfile
import time
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    import numpy as np

    import jaxplan

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# the persistent compilation cache (plan() turns it on) in a folder of this session's own:
# every session compiles from scratch and the user's cache is left alone, while the
# processes the tests start (the Ray workers, command-line runs) load what this process compiled,
# as the processes of a user's cluster share a cache. Under pytest-xdist the controller makes
# the folder and its workers (started with its environment) share it.
os.environ.pop("JAXPLAN_NO_CACHE", None)
if "PYTEST_XDIST_WORKER" in os.environ and os.environ.get("JAXPLAN_TEST_SESSION_CACHE"):
    os.environ["JAXPLAN_CACHE_DIR"] = os.environ["JAXPLAN_TEST_SESSION_CACHE"]
else:
    os.environ["JAXPLAN_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxplan-test-cache-")
    os.environ["JAXPLAN_TEST_SESSION_CACHE"] = os.environ["JAXPLAN_CACHE_DIR"]
    atexit.register(shutil.rmtree, os.environ["JAXPLAN_CACHE_DIR"], ignore_errors=True)
# MuJoCo Warp's compiled kernels (the warp rollout backend) in the same session folder
os.environ["WARP_CACHE_PATH"] = os.path.join(os.environ["JAXPLAN_CACHE_DIR"], "warp")

# jax is set up by the processes that run tests (``pytest_configure``) and jaxplan imported
# inside the fixtures, not by pytest-xdist's controller, which runs none: it would hold their
# 0.2 GiB beside the workers for the whole suite.

# The suite runs on pytest-xdist workers (pyproject's addopts: ``-n auto --dist loadgroup``),
# each test file whole on one worker (its module fixtures are built once). The files whose
# compiled programs peak highest in memory share one group (``PEAK_MEMORY_FILES``: one worker,
# one after the other), so that their peaks never add up. The files are handed out in the order
# of ``SCHEDULE_FIRST``, ``SCHEDULE``, the others, ``SCHEDULE_LAST``: the long ones first, so
# that the workers end together (the peak-memory group first; then the files that plan
# nothing: the Warp and MJX rollouts, Warp's the lighter beside the pipeline's first plans; the
# collision kernel), the short ones last. Timings per
# file: ``--durations=0``; the suite's time and memory: ``scripts/bench_suite.py``.
SCHEDULE = (
    "test_pipeline.py",
    "test_rollout_warp.py",
    "test_rollout.py",
    "test_collision.py",
    "test_kinematics.py",
    "test_batch.py",
    "test_grasp_speed.py",
    "test_cli.py",
    "test_program_store.py",
    "test_viewer.py",
    "test_render.py",
)
SCHEDULE_FIRST = ("test_batch_ray.py", "test_rollout_mjx.py")
"""Handed out before every other file, each with an ``alone`` test: the Ray test (a cluster of
two planner processes) and MJX's compilation of the scene's step (2.4 GiB in its process) run
one after the other while the other workers are fresh, and every other file waits for them
(``FileTurns``): beside workers that have imported and compiled nothing yet, not beside a
planner or the 0.7-1.3 GiB that a worker keeps after a dozen files (imports, heap it does not
give back)."""
SCHEDULE_LAST = ("test_sharding.py",)
"""After every other file: the sharding test's child process (1 GB) runs last in the
peak-memory group, once that worker's planners are released, beside the other worker's short
files."""
PEAK_MEMORY_FILES = frozenset(
    {"test_pipeline.py", "test_solver.py", "test_timing.py", "test_sharding.py"}
)
WORKERS_AT_MOST = 4
WORKER_MEMORY_BYTES = 4 << 30


def _runs_tests(config) -> bool:
    """Whether this process runs tests: a pytest-xdist worker, or pytest without workers (not
    the controller of ``-n N``)."""
    if hasattr(config, "workerinput"):
        return True
    workers = config.getoption("numprocesses", default=None)
    return not workers or config.getoption("dist", default="no") == "no"


def pytest_configure(config):
    if _runs_tests(config):
        import jax

        jax.config.update("jax_enable_x64", True)
    config.addinivalue_line(
        "markers",
        "alone: the test runs while no test file runs on another pytest-xdist worker (a test "
        "that starts processes of its own, planners or a browser, whose memory would add to "
        "theirs)",
    )


@pytest.hookimpl(trylast=True)  # after ``-k``/``-m`` have deselected theirs
def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(SCHEDULE)}
    rank.update({name: -len(SCHEDULE_FIRST) + i for i, name in enumerate(SCHEDULE_FIRST)})
    rank.update({name: len(SCHEDULE) + 1 + i for i, name in enumerate(SCHEDULE_LAST)})
    items.sort(key=lambda item: rank.get(item.path.name, len(SCHEDULE)))  # stable: files whole
    for item in items:
        name = item.path.name
        group = "peak-memory" if name in PEAK_MEMORY_FILES else name
        item.add_marker(pytest.mark.xdist_group(name=group))
    chosen = {
        item.path.name
        for item in items
        if item.path.name in SCHEDULE_FIRST and item.get_closest_marker("alone")
    }
    _TURNS.first_files = tuple(name for name in SCHEDULE_FIRST if name in chosen)


def _available_memory() -> int:
    """Bytes of memory available to new processes (Linux's MemAvailable; elsewhere the
    physical memory)."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: a worker per core, at most ``WORKERS_AT_MOST`` (the peak-memory group is a
    large share of the suite's time, so more do not help) and one per
    ``WORKER_MEMORY_BYTES`` of available memory (a worker peaks at about 2.5 GiB, the Ray test's
    processes add about 2 GiB): on a machine with less than 8 GB free the suite runs in one
    worker. ``PYTEST_XDIST_AUTO_NUM_WORKERS`` or ``-n N`` choose another count, ``-n 0`` none."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None  # the user's count, as pytest-xdist reads it
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, WORKERS_AT_MOST, _available_memory() // WORKER_MEMORY_BYTES))


def _status_megabytes(field: str) -> int:
    """A memory field of this process's ``/proc/self/status`` (``VmRSS``, ``VmHWM``) in MiB;
    0 where there is none (not Linux)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) // 1024
    except OSError:
        pass
    return 0


def _return_freed_memory() -> None:
    """Give the heap's free pages back to the system (glibc's ``malloc_trim``; elsewhere a
    no-op)."""
    name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(name) if name else None
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


def _release_compiled_programs() -> None:
    """Drop the programs this process compiled (jit's caches, the program store's loaded
    programs) and return their memory: a later call loads them from this session's persistent
    compilation cache (a load, not a compilation)."""
    import jax

    from jaxplan import program_store

    jax.clear_caches()
    program_store.forget()
    gc.collect()
    _return_freed_memory()


@pytest.fixture(autouse=True, scope="module")
def release_compiled_programs():
    """After each test file, its programs released (``_release_compiled_programs``), so that
    the suite's memory peak is about one file's, not every file's programs at once (when it
    came in, 15adc23's README: the largest process 3.2 GB at most, 5.8 GB before)."""
    yield
    _release_compiled_programs()


RELEASE_ABOVE_MB = 1536
"""A test process holding more than this (MiB resident) after a test releases its compiled
programs then, not only when its file ends: a file whose tests each compile programs of their
own (the pipeline's: other configurations, other scenes) would otherwise hold them all, and
the next test's compilation comes on top."""


@pytest.fixture(autouse=True)
def release_compiled_programs_above_the_cap():
    """After each test, its process's programs released if it holds more than
    ``RELEASE_ABOVE_MB`` (Linux's ``VmRSS``; elsewhere never)."""
    yield
    if _status_megabytes("VmRSS") > RELEASE_ABOVE_MB:
        _release_compiled_programs()


@pytest.fixture
def planner_released():
    """Before the test, the programs that this process's earlier tests and fixtures compiled
    released: for a test whose planning runs in other processes (the Ray cluster's workers),
    so that this one does not hold its own planner's memory beside theirs."""
    _release_compiled_programs()


class FileTurns:
    """The test files' turns among the pytest-xdist workers: a file runs (its first test's
    setup to its last test's teardown, where its programs are released) beside the other
    workers' files, and an ``alone`` test waits until no file is running on another worker and
    lets none start until its own file ends: the processes it starts then run beside idle
    workers that hold no compiled programs, not beside a worker's planner (in the suite's runs
    of ``scripts/bench_suite.py``, the Ray test took 31 s alone against 86 s beside another
    file, and the suite's peak came down from 5.50 to 4.63 GiB: ``results/bench_suite_4cc6a37``
    and ``results/bench_suite_54e0518``, ``.json`` and ``.log``). Two locks in the
    session's folder, shared by the workers: the running files' lock, and a gate that the alone
    test holds, so that new files cannot keep it waiting. The session's first files
    (``first_files``: those of ``SCHEDULE_FIRST`` with an alone test, in its order) run before
    any other, in their order: a first file waits until those before it have ended, another
    file until all of them have (a mark file each; at most ``FIRST_TIMEOUT_S``), so that no file
    started at the same moment on another worker comes before them (the Ray test first: its
    cluster beside idle workers, which hold nothing yet; after MJX's comparison its worker held
    0.75 GiB, and the suite's peak was 3.80 GiB against 3.68: ``results/bench_suite_mjx_first``
    and ``results/bench_suite.json``). One process (``-n 0``): no locks."""

    FIRST_TIMEOUT_S = 900.0

    def __init__(self, first_files=()):
        self.files = None
        self.module = None
        self.first_files = tuple(first_files)
        self.first_ended = False

    @staticmethod
    def path(name: str) -> str:
        """The file of lock ``name`` (``gate``, ``running``) or of a first file's end mark
        (``ended.test_x.py``) in the session's folder."""
        return os.path.join(os.environ["JAXPLAN_TEST_SESSION_CACHE"], f"tests.{name}")

    def _lock(self, name: str):
        if self.files is None:
            self.files = {n: open(self.path(n), "a") for n in ("gate", "running")}
        return self.files[name]

    def _wait_for_the_end_of(self, names) -> None:
        deadline = time.monotonic() + self.FIRST_TIMEOUT_S
        while time.monotonic() < deadline and not all(
            os.path.exists(self.path(f"ended.{name}")) for name in names
        ):
            time.sleep(0.1)

    def begin(self, module, alone: bool, name: str = "") -> None:
        if self.first_files and not self.first_ended:
            if name not in self.first_files:
                self._wait_for_the_end_of(self.first_files)
                self.first_ended = True  # (or given up on): no more waiting
            elif module is not self.module:  # a first file's start: those before it ended
                self._wait_for_the_end_of(self.first_files[: self.first_files.index(name)])
        if module is not self.module:
            self.module = module
            fcntl.flock(self._lock("gate"), fcntl.LOCK_SH)
            fcntl.flock(self._lock("running"), fcntl.LOCK_SH)
            fcntl.flock(self._lock("gate"), fcntl.LOCK_UN)
        if alone:  # both held until the file ends
            # its own file's share let go first: two alone tests on two workers then wait at the
            # gate one for the other, never each for the other's share
            fcntl.flock(self._lock("running"), fcntl.LOCK_UN)
            fcntl.flock(self._lock("gate"), fcntl.LOCK_EX)
            fcntl.flock(self._lock("running"), fcntl.LOCK_EX)

    def end(self, module, next_module, name: str = "") -> None:
        if next_module is not module:
            self.module = None
            if name in self.first_files:
                open(self.path(f"ended.{name}"), "a").close()
            fcntl.flock(self._lock("running"), fcntl.LOCK_UN)
            fcntl.flock(self._lock("gate"), fcntl.LOCK_UN)

    def close(self) -> None:
        for lock in (self.files or {}).values():
            lock.close()
        self.files = None


_TURNS = FileTurns()


def pytest_sessionfinish(session, exitstatus):
    _TURNS.close()


class FileMemoryLog:
    """With ``JAXPLAN_TEST_MEMORY_LOG`` set (``scripts/bench_suite.py`` sets it), a JSON line per
    test file appended to that file: the worker, the file, its start and end times, this
    process's resident memory when it started, its peak while it ran (Linux's ``VmHWM``, reset
    at the file's start) and what was left after its programs were released: which files make
    the suite's memory peaks, and what each leaves behind. Linux only; otherwise nothing."""

    def __init__(self):
        self.path = os.environ.get("JAXPLAN_TEST_MEMORY_LOG")
        self.started = None

    def begin(self) -> None:
        """At each test's start: a file's first test (none started since the last file ended)
        starts its record."""
        if not self.path or self.started is not None:
            return
        try:
            with open("/proc/self/clear_refs", "w") as refs:
                refs.write("5")  # VmHWM from here
            self.started = (time.time(), _status_megabytes("VmRSS"))
        except OSError:
            self.path = None

    def end(self, module, next_module) -> None:
        if not self.path or next_module is module or self.started is None:
            return
        start, resident = self.started
        self.started = None
        record = {
            "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"),
            "file": os.path.basename(module.__file__),
            "start": start,
            "end": time.time(),
            "start_mb": resident,
            "peak_mb": _status_megabytes("VmHWM"),
            "end_mb": _status_megabytes("VmRSS"),
        }
        with open(self.path, "a") as log:
            log.write(json.dumps(record) + "\n")


_MEMORY_LOG = FileMemoryLog()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Every test's setup, call and teardown (its file's fixtures built or torn down with it)
    in its file's turn (``FileTurns``), and each file's memory logged (``FileMemoryLog``)."""
    next_module = nextitem.module if nextitem is not None else None
    workers = "PYTEST_XDIST_WORKER" in os.environ
    if workers:
        _TURNS.begin(
            item.module, alone=item.get_closest_marker("alone") is not None, name=item.path.name
        )
    _MEMORY_LOG.begin()
    try:
        yield
    finally:
        _MEMORY_LOG.end(item.module, next_module)
        if workers:
            _TURNS.end(item.module, next_module, name=item.path.name)


@pytest.fixture(scope="session")
def scene() -> jaxplan.Scene:
    import jaxplan

    return jaxplan.default_scene()


@pytest.fixture(scope="session")
def robot(scene) -> jaxplan.Robot:
    return scene.robot


SHORT_BESIDE_LONG = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.57, 0.0],
    [0.0178, 0.0991, -0.1857, 0.0088, -0.3388, 0.307, -1.3665, 0.5066],
    [0.0357, 0.1982, -0.3726, 0.0184, -0.6649, 0.6122, -1.1584, 1.0138],
    [0.0541, 0.2971, -0.5611, 0.0294, -0.9734, 0.9147, -0.9441, 1.5222],
    [0.0728, 0.3959, -0.7509, 0.0415, -1.2705, 1.2145, -0.7259, 2.0326],
    [0.1923, 0.3857, -0.7498, 0.0406, -1.2679, 1.2108, -0.7258, 2.037],
    [0.1922, 0.3846, -0.7479, 0.0686, -1.2617, 1.2031, -0.7263, 2.0465],
    [0.2745, 0.5494, -0.2815, 0.3093, -0.7864, 1.1837, -1.1386, 2.2022],
    [0.1547, 0.6258, 0.0291, 0.5092, -0.6168, 1.1146, -1.3048, 2.4963],
    [0.0678, 0.729, 0.3629, 0.5191, -0.4358, 1.2392, -1.4203, 2.731],
    [0.0533, 0.8143, 0.3907, 0.4902, -0.5047, 1.2248, -1.3856, 2.6693],
]
"""A one-step plan of ``random_scene(61)`` (a fallback seed of its second round; 4 decimals): the
pick at waypoint 5, the lift to 6 a step of 3 cm beside long ones. The C2 spline swung the
open fingers off that short segment into a neighbouring soup can
(``tests/test_timing.py``, ``tests/test_pipeline.py``)."""


def random_configurations(robot: jaxplan.Robot, count: int, seed: int = 0) -> np.ndarray:
    """In-limit configurations of the planning joints; the unlimited base within a few metres."""
    import jaxplan

    return jaxplan.sample_configurations(robot, count, seed)
