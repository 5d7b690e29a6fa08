"""Compiled programs kept on disk, so that a new process neither traces nor compiles them again.

JAX's persistent compilation cache (``compile_cache``) saves XLA's compilation, but a new
process still traces a program to find its cache key, and for the solver (its scalar forward
kinematics traced under vmap and jacfwd) the tracing is most of a cached first plan's time.
``scripts/bench_plan.py``'s cold runs measure what the store gives: the default scene's first
plan in a fresh process with and without the cache. ``stored(fn, name)`` keeps the compiled
executable itself (``jax.experimental.serialize_executable``) in ``<cache folder>/programs``,
keyed by everything the program depends on: the function's name, the arguments' pytree
structure (static fields included) and leaf shapes and dtypes, jaxplan's source, the JAX and
jaxlib versions, the device and the CPU's instruction set, and the JAX settings that change a
program (x64, matmul precision, ``XLA_FLAGS``). A later process with the same key loads it
instead of tracing and compiling it.

Only single-device calls are stored (a call with arguments sharded over several devices runs
``fn`` as usual), and nothing is stored while the compilation cache is off
(``JAXPLAN_NO_CACHE=1``, the command line's ``--no-cache``). A stored program that cannot be
read or loaded (another JAX, a damaged file) is compiled again and replaced. Files are
written atomically; processes running at once may each compile a program, the last one
written is kept.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import platform
import warnings
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import compile_cache

events: Counter = Counter()
"""How each call was served in this process: ``compiled``, ``loaded`` (from disk),
``memory`` (compiled or loaded earlier in this process), ``unstored`` (run as ``fn``)."""

_LOADED: dict[str, tuple[Any, Any]] = {}
"""Key -> (compiled executable, result pytree structure), this process."""


def forget() -> None:
    """Drop the programs this process compiled or loaded (its memory tier): their next call
    loads them from disk again. For a long process that plans many problem structures one
    after the other (the test suite releases every file's programs this way)."""
    _LOADED.clear()


def folder() -> Path | None:
    """Where programs are stored: ``programs`` in the compilation cache's folder (the one
    configured in JAX itself, if any, as ``compile_cache.enable`` keeps it), or None while the
    cache is off."""
    base = compile_cache.cache_dir()
    if base is None:
        return None
    configured = jax.config.jax_compilation_cache_dir
    return (Path(configured) if configured else base) / "programs"


def stored(fn: Callable, name: str) -> Callable:
    """``fn`` (a jitted function of pytrees of arrays) run through the store: the same results,
    without tracing or compiling in a process that finds the program on disk. ``name`` names
    the program in the key (a different function must have a different name)."""

    @functools.wraps(fn)
    def call(*args):
        return _call(fn, name, args)

    return call


def _call(fn: Callable, name: str, args: tuple):
    directory = folder()
    leaves, in_tree = jax.tree_util.tree_flatten(args)
    if directory is None or _sharded(leaves):
        events["unstored"] += 1
        return fn(*args)
    key = program_key(name, in_tree, leaves)
    if key in _LOADED:
        events["memory"] += 1
        executable, out_tree = _LOADED[key]
    else:
        executable, out_tree = _load(directory / f"{key}.bin")
        if executable is None:
            executable, out_tree = _compile(fn, in_tree, leaves, directory / f"{key}.bin")
        _LOADED[key] = executable, out_tree
    return jax.tree_util.tree_unflatten(out_tree, executable(*leaves))


def _sharded(leaves: list) -> bool:
    return any(isinstance(x, jax.Array) and len(x.sharding.device_set) > 1 for x in leaves)


def _aval(x) -> tuple:
    weak = getattr(x, "weak_type", isinstance(x, bool | int | float | complex))
    return np.shape(x), str(jnp.result_type(x)), bool(weak)


def program_key(name: str, in_tree, leaves: list) -> str:
    """The digest of everything a compiled program depends on (see the module docstring)."""
    device = jax.devices()[0]
    parts = [
        name,
        str(in_tree),
        repr([_aval(x) for x in leaves]),
        _source_digest(),
        jax.__version__,
        _jaxlib_version(),
        device.platform,
        getattr(device, "device_kind", ""),
        str(getattr(device.client, "platform_version", "")),
        _cpu_digest(),
        str(jax.config.jax_enable_x64),
        str(jax.config.jax_default_matmul_precision),
        os.environ.get("XLA_FLAGS", ""),
    ]
    return hashlib.sha256("\x1f".join(parts).encode()).hexdigest()[:40]


def _jaxlib_version() -> str:
    import jaxlib

    return str(getattr(jaxlib, "__version__", ""))


@functools.cache
def _source_digest() -> str:
    """jaxplan's own source: a changed planner never runs an older program."""
    digest = hashlib.sha256()
    package = Path(__file__).parent
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


@functools.cache
def _cpu_digest() -> str:
    """The host CPU's model and instruction-set flags (a CPU executable uses them)."""
    text = platform.machine() + platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "model name", "Features")):
                text += line
    except OSError:
        pass
    return hashlib.sha256(text.encode()).hexdigest()


def _load(path: Path):
    """The program stored at ``path`` (executable, result structure), or (None, None)."""
    if not path.is_file():
        return None, None
    try:
        from jax.experimental import serialize_executable

        _prepare_custom_calls()
        record = pickle.loads(path.read_bytes())
        executable = serialize_executable.deserialize_and_load(
            record["payload"], record["in_tree"], record["out_tree"]
        )
    except Exception as err:  # another JAX, a damaged file: compile again
        warnings.warn(
            f"stored program {path.name} not loaded ({err}); compiled again", stacklevel=4
        )
        return None, None
    events["loaded"] += 1
    return executable, record["result_tree"]


@functools.cache
def _prepare_custom_calls() -> None:
    """Load what a program's library calls need before running one that was not lowered in
    this process: jaxlib binds LAPACK (the solver's linear solves on a CPU) only while lowering
    a linear-algebra operation, and a stored program calling unbound LAPACK crashes the process.
    Lowering a small solve binds it (public API)."""
    jax.jit(jnp.linalg.solve).lower(np.eye(2, dtype=np.float32), np.ones(2, dtype=np.float32))


@contextlib.contextmanager
def _past_jax_cache():
    """Compile past JAX's own persistent cache: an executable that JAX's cache hands back
    serialises without its compiled functions on a CPU, and the next process to load it fails
    ("Function ... not found"). JAX decides once per process whether its cache is used, so it
    cannot be switched off here; instead nothing is written to it meanwhile (its minimum
    compile time is read at each write), and the program's own module name
    (``jit_stored_program``) is one that nothing else compiles, so JAX's cache never holds it."""
    minimum = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float("inf"))
    try:
        yield
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", minimum)


def _compile(fn: Callable, in_tree, leaves: list, path: Path):
    """Trace and compile ``fn`` on flat arguments, store it at ``path`` (best effort)."""
    result_tree = []

    def stored_program(*xs):
        out = fn(*jax.tree_util.tree_unflatten(in_tree, xs))
        out_leaves, tree = jax.tree_util.tree_flatten(out)
        result_tree.append(tree)
        return tuple(out_leaves)

    lowered = jax.jit(stored_program).lower(*leaves)
    with _past_jax_cache():
        executable = lowered.compile()
    events["compiled"] += 1
    try:
        from jax.experimental import serialize_executable

        payload, flat_in, flat_out = serialize_executable.serialize(executable)
        record = {"payload": payload, "in_tree": flat_in, "out_tree": flat_out}
        blob = pickle.dumps({**record, "result_tree": result_tree[0]})
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(blob)
        os.replace(tmp, path)
    except Exception as err:  # a backend that cannot serialise, a read-only folder: run unstored
        warnings.warn(f"compiled program not stored ({err})", stacklevel=4)
    return executable, result_tree[0]
