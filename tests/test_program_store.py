"""The program store: a compiled program written by one process is loaded by the next (no
tracing, no compiling) and gives the same results; a damaged file is compiled again; the key
follows everything the program depends on."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import program_store
from jaxplan.solver import SolverConfig

# A program with the solver's ingredients: a pytree with static fields, a linear solve (LAPACK
# on a CPU: a stored program calling LAPACK before this process bound it crashed), a loop.
PROGRAM = textwrap.dedent(
    """
    import json, sys
    import jax, jax.numpy as jnp, numpy as np
    from jaxplan import compile_cache, program_store
    from jaxplan.solver import SolverConfig

    compile_cache.enable()  # as plan() does: JAX's own cache on as well
    jnp.zeros(3).block_until_ready()  # JAX decides once per process whether its cache is used

    @jax.jit
    def program(config, a, b):
        def body(_, x):
            return x + config.damping * jnp.linalg.solve(a, b - a @ x)
        return {"x": jax.lax.fori_loop(0, config.inner_iterations, body, jnp.zeros_like(b))}

    a = np.array([[4.0, 1.0], [1.0, 3.0]], np.float32)
    b = np.array([1.0, 2.0], np.float32)
    out = program_store.stored(program, "test.program")(SolverConfig(inner_iterations=5, damping=0.5), a, b)
    print(json.dumps({"x": np.asarray(out["x"]).tolist(), "events": dict(program_store.events),
                      "direct": np.asarray(program(SolverConfig(inner_iterations=5, damping=0.5), a, b)["x"]).tolist()}))
    """
)


def _run(cache, **env) -> dict:
    environment = {**os.environ, "JAXPLAN_CACHE_DIR": str(cache), "JAX_PLATFORMS": "cpu", **env}
    environment.pop("JAXPLAN_NO_CACHE", None)
    environment.update(env)
    done = subprocess.run(
        [sys.executable, "-c", PROGRAM], env=environment, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def test_a_second_process_loads_the_program_and_gets_the_same_result(tmp_path):
    first, _ = _run(tmp_path)
    assert first["events"] == {"compiled": 1}
    stored = list((tmp_path / "programs").glob("*.bin"))
    assert len(stored) == 1
    second, _ = _run(tmp_path)
    assert second["events"] == {"loaded": 1}
    assert second["x"] == first["x"] == first["direct"]
    # the oracle: numpy's solve of the same system; each step halves the error (damping 0.5)
    exact = np.linalg.solve([[4.0, 1.0], [1.0, 3.0]], [1.0, 2.0])
    assert np.allclose(second["x"], (1 - 0.5**5) * exact, rtol=1e-5)

    stored[0].write_bytes(b"not a program")
    third, log = _run(tmp_path)
    assert third["events"] == {"compiled": 1}
    assert "not loaded" in log
    assert third["x"] == first["x"]


def test_a_program_compiled_again_beside_jax_own_cache_is_stored_whole(tmp_path):
    # The stored file is gone but JAX's own persistent cache (on in the same folder, as plan()
    # turns it on) has seen the program: an executable JAX's cache hands back serialises without
    # its compiled functions on a CPU, and the next process failed to run it ("Function ... not
    # found"). The store compiles its programs past JAX's cache.
    first, _ = _run(tmp_path)
    for path in (tmp_path / "programs").glob("*.bin"):
        path.unlink()
    second, _ = _run(tmp_path)
    assert second["events"] == {"compiled": 1}
    third, _ = _run(tmp_path)
    assert third["events"] == {"loaded": 1}
    assert third["x"] == second["x"] == first["x"]
    assert not list(tmp_path.glob("jit_stored_program-*")), "JAX's cache kept the program"


def test_nothing_is_stored_with_the_cache_off(tmp_path):
    out, _ = _run(tmp_path, JAXPLAN_NO_CACHE="1")
    assert out["events"] == {"unstored": 1}
    assert not (tmp_path / "programs").exists()


def test_the_key_follows_structure_shapes_and_dtypes():
    def key(*args):
        leaves, tree = jax.tree_util.tree_flatten(args)
        return program_store.program_key("k", tree, leaves)

    x = np.zeros((3, 2), np.float32)
    base = key(SolverConfig(), x)
    assert key(SolverConfig(), np.ones((3, 2), np.float32)) == base  # values do not matter
    assert key(SolverConfig(damping=2.0), x) == base  # array leaves do not either
    assert key(SolverConfig(inner_iterations=3), x) != base  # a static field does
    assert key(SolverConfig(), np.zeros((4, 2), np.float32)) != base
    assert key(SolverConfig(), np.zeros((3, 2), np.float64)) != base
    assert key(SolverConfig(), jnp.zeros((3, 2), jnp.float32)) == base
    leaves, tree = jax.tree_util.tree_flatten((SolverConfig(), x))
    assert program_store.program_key("other", tree, leaves) != base


@pytest.fixture
def jax_cache_dir():
    """Sets JAX's own compilation cache folder for a test (this test session's tests configure
    one as soon as they plan) and restores it after."""
    configured = jax.config.jax_compilation_cache_dir
    yield lambda path: jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_compilation_cache_dir", configured)


@pytest.mark.parametrize("value", ["1", "yes"])
def test_the_folder_follows_the_cache_switch(monkeypatch, tmp_path, value, jax_cache_dir):
    jax_cache_dir(None)
    monkeypatch.setenv("JAXPLAN_CACHE_DIR", str(tmp_path / "ours"))
    monkeypatch.delenv("JAXPLAN_NO_CACHE", raising=False)
    assert program_store.folder() == tmp_path / "ours" / "programs"
    jax_cache_dir(str(tmp_path / "jax"))  # a folder the user configured in JAX itself wins
    assert program_store.folder() == tmp_path / "jax" / "programs"
    monkeypatch.setenv("JAXPLAN_NO_CACHE", value)
    assert program_store.folder() is None
