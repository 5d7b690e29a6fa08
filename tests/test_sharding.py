"""Sharding the seed/task axis over several devices gives the single-device results.

JAX fixes its device count when it starts, so the multi-device run is a fresh process with four
host CPU devices (``--xla_force_host_platform_device_count=4``).
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from jaxplan.errors import ConfigurationError
from jaxplan.sharding import batch_mesh, shard_leading

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np, jax.numpy as jnp
    import jaxplan
    from jaxplan import collision
    from jaxplan.planner import solve_seeds
    from jaxplan.problem import build_problem
    from jaxplan.sharding import batch_mesh, map_sharded
    from jaxplan.solver import SolverConfig

    assert len(jax.devices()) == 4, jax.devices()
    scene = jaxplan.default_scene()
    robot, q0 = scene.robot, scene.q_start
    far = collision.obstacles_from_entries(
        [collision.rounded_box(np.zeros(3), 0.1, [20.0, 20.0, 0.5], np.eye(3), "far", "far")]
    )
    rng = np.random.default_rng(0)
    problems, seeds = [], []
    for k in range(6):  # 6 seeds over 4 devices: padded to 8
        goal = q0 + rng.normal(0, 0.2, 8)
        pos, rot = jaxplan.frame_pose(robot, goal, "hand_palm_link")
        problems.append(build_problem(robot, scene.spheres, far, q0, 3,
                                      [(3, np.asarray(pos), np.asarray(rot))], interp_points=1))
        seeds.append(np.linspace(q0, goal, 4)[1:] + rng.normal(0, 0.02, (3, 8)))
    batch = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *problems)
    seeds = jnp.asarray(np.stack(seeds))
    config = SolverConfig(outer_iterations=4, inner_iterations=8)
    one = solve_seeds(robot, batch, seeds, config)
    mesh = batch_mesh()
    many = map_sharded(solve_seeds, (robot,), (batch, seeds), mesh, (config,))
    print(json.dumps({
        "devices": int(mesh.devices.size),
        "shape": list(many.waypoints.shape),
        "max_diff": float(jnp.max(jnp.abs(one.waypoints - many.waypoints))),
        "status_equal": bool(jnp.all(one.status == many.status)),
        "spread": sorted({str(d) for d in many.waypoints.sharding.device_set}) if hasattr(
            many.waypoints, "sharding") else [],
    }))
    """
)


def test_sharded_seeds_equal_single_device_results(tmp_path):
    script = tmp_path / "sharded.py"
    script.write_text(SCRIPT)
    env = dict(
        os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu"
    )
    result = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=600, env=env
    )
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["devices"] == 4
    assert report["shape"] == [6, 3, 8]  # padding dropped
    assert report["status_equal"]
    assert report["max_diff"] < 1e-9


def test_shard_leading_rejects_ragged_batches():
    mesh = batch_mesh()
    with pytest.raises(ConfigurationError, match="same leading size"):
        shard_leading({"a": np.zeros((3, 2)), "b": np.zeros((4, 2))}, mesh)
    with pytest.raises(ConfigurationError, match="at least one device"):
        batch_mesh([])
