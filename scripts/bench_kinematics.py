"""Benchmark batched forward kinematics (FK) and FK + Jacobian on the CPU.

Three implementations run on the same random in-limit HSR configurations, float32 for JAX and
pytorch-kinematics (MuJoCo computes in float64):

* ``jax``: ``jaxplan.forward_kinematics`` (every robot body) and, for FK + Jacobian, one jitted
  function returning that plus ``jaxplan.frame_jacobian(..., "hand_palm_link")``. Compiled
  before timing; each call ends with ``jax.block_until_ready``.
* ``mujoco_loop``: a Python loop over configurations that writes the joint values into
  ``data.qpos`` and calls ``mujoco.mj_kinematics`` (FK + Jacobian adds ``mj_comPos`` and
  ``mj_jacBody`` for hand_palm_link). Joint values (couplings applied) are precomputed with
  ``jaxplan.joint_values`` outside the timed region. Large batches are timed on a subset of the
  configurations and extrapolated per configuration.
* ``pytorch_kinematics``: ``chain.forward_kinematics`` of the URDF's full chain (all links), under
  ``torch.no_grad``, and for FK + Jacobian also ``SerialChain.jacobian`` to hand_palm_link.

Each (method, operation, batch) cell is warmed up once, then repeated until about ``--budget``
seconds have passed (at least 3 and at most ``--repeats`` times). The JSON under ``results/`` holds
median and p95 seconds per call, configurations per second and microseconds per configuration, and
the two goals at batch 4,096: JAX FK at least 10x faster per configuration than the MuJoCo loop and
at least 5x faster than pytorch-kinematics.

Run from the repository root::

    python scripts/bench_kinematics.py            # full run, results/bench_kinematics.json
    python scripts/bench_kinematics.py --quick    # seconds; results/bench_kinematics_quick.json
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytorch_kinematics as pk
import torch

import jaxplan
from jaxplan import sample_configurations
from jaxplan.benchmarking import time_calls, timing_summary
from jaxplan.results import run_metadata, write_json_atomic

DEFAULT_BATCHES = (1, 4, 16, 64, 256, 1024, 4096, 16384, 65536)
QUICK_BATCHES = (1, 16, 256)
FRAME = "hand_palm_link"
GOAL_BATCH = 4096
GOAL_VS_MUJOCO = 10.0
GOAL_VS_PK = 5.0
BASE_XY = (-2.0, 2.0)
TORSO_RATIO = 0.5  # torso_lift_joint = 0.5 * arm_lift_joint (pk ignores <mimic>)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=None)
    parser.add_argument("--repeats", type=int, default=50, help="most timed calls per cell")
    parser.add_argument("--budget", type=float, default=2.0, help="seconds of repeats per cell")
    parser.add_argument("--mj-max-configs", type=int, default=4096, help="MuJoCo loop subset")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="tiny run: few batches, repeats")
    args = parser.parse_args()
    if args.quick:
        args.batch_sizes = args.batch_sizes or list(QUICK_BATCHES)
        args.repeats, args.budget = 3, 0.2
    args.batch_sizes = args.batch_sizes or list(DEFAULT_BATCHES)
    if args.out is None:
        name = "bench_kinematics_quick.json" if args.quick else "bench_kinematics.json"
        args.out = Path("results") / name
    return args


# --- JAX ------------------------------------------------------------------------------------


@jax.jit
def jax_fk_and_jacobian(robot: jaxplan.Robot, q: jax.Array):
    """FK of every body plus the hand_palm_link Jacobian, one jitted call."""
    return jaxplan.forward_kinematics(robot, q), jaxplan.frame_jacobian(robot, q, FRAME)


def jax_callables(robot: jaxplan.Robot, q: np.ndarray) -> dict[str, Callable[[], object]]:
    q_dev = jax.device_put(jnp.asarray(q, dtype=jnp.float32))
    return {
        "fk": lambda: jax.block_until_ready(jaxplan.forward_kinematics(robot, q_dev)),
        "fk_jac": lambda: jax.block_until_ready(jax_fk_and_jacobian(robot, q_dev)),
    }


# --- MuJoCo ---------------------------------------------------------------------------------


class MujocoLoop:
    """A Python loop over ``mj_kinematics`` (and ``mj_comPos`` + ``mj_jacBody``) on one MjData."""

    def __init__(self, scene: jaxplan.Scene, joint_values: np.ndarray):
        self.model = scene.model
        self.data = mujoco.MjData(scene.model)
        self.data.qpos[:] = scene.qpos_start
        self.adr = scene.robot.qpos_addresses(scene.model)
        self.values = np.ascontiguousarray(joint_values, dtype=np.float64)
        self.body = scene.model.body(FRAME).id
        self.jacp = np.zeros((3, scene.model.nv))
        self.jacr = np.zeros((3, scene.model.nv))

    def fk(self) -> None:
        model, data, adr = self.model, self.data, self.adr
        for values in self.values:
            data.qpos[adr] = values
            mujoco.mj_kinematics(model, data)

    def fk_jac(self) -> None:
        model, data, adr, body = self.model, self.data, self.adr, self.body
        jacp, jacr = self.jacp, self.jacr
        for values in self.values:
            data.qpos[adr] = values
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            mujoco.mj_jacBody(model, data, jacp, jacr, body)


def mujoco_callables(loop: MujocoLoop) -> dict[str, Callable[[], object]]:
    return {"fk": loop.fk, "fk_jac": loop.fk_jac}


# --- pytorch-kinematics ---------------------------------------------------------------------


def build_pk_chains() -> tuple[pk.Chain, pk.SerialChain]:
    data = Path(jaxplan.hsr_urdf()).read_bytes()
    return pk.build_chain_from_urdf(data), pk.build_serial_chain_from_urdf(data, FRAME)


def pk_full_joint_vector(robot: jaxplan.Robot, chain: pk.Chain, q: np.ndarray) -> torch.Tensor:
    """``q`` mapped to the full chain's joints: torso coupled by hand, aux joints at default."""
    columns = dict(zip(robot.planning_joint_names, q.T, strict=True))
    for name, value in zip(robot.aux_joint_names, np.asarray(robot.aux_default), strict=True):
        columns[name] = np.full(len(q), value, dtype=np.float32)
    columns["torso_lift_joint"] = TORSO_RATIO * columns["arm_lift_joint"]
    th = np.stack([columns[n] for n in chain.get_joint_parameter_names()], axis=-1)
    return torch.as_tensor(th, dtype=torch.float32)


def pk_callables(
    chain: pk.Chain, serial: pk.SerialChain, th_full: torch.Tensor, th_arm: torch.Tensor
) -> dict[str, Callable[[], object]]:
    def fk():
        with torch.no_grad():
            return chain.forward_kinematics(th_full)

    def fk_jac():
        with torch.no_grad():
            return chain.forward_kinematics(th_full), serial.jacobian(th_arm)

    return {"fk": fk, "fk_jac": fk_jac}


# --- agreement ------------------------------------------------------------------------------


def agreement(scene, chain, serial, q: np.ndarray, joint_values: np.ndarray) -> dict:
    """Largest hand_palm_link position / Jacobian differences to JAX on a few configurations."""
    robot = scene.robot
    (pos, _), jac = jax_fk_and_jacobian(robot, jnp.asarray(q))
    pos = np.asarray(pos)[:, robot.body_names.index(FRAME)]
    jac = np.asarray(jac)
    loop = MujocoLoop(scene, joint_values)
    mj_pos, mj_jac = [], []
    dof = [scene.model.jnt_dofadr[scene.model.joint(n).id] for n in robot.planning_joint_names]
    for values in loop.values:
        loop.data.qpos[loop.adr] = values
        mujoco.mj_kinematics(loop.model, loop.data)
        mujoco.mj_comPos(loop.model, loop.data)
        mujoco.mj_jacBody(loop.model, loop.data, loop.jacp, loop.jacr, loop.body)
        mj_pos.append(loop.data.xpos[loop.body].copy())
        mj_jac.append(np.concatenate([loop.jacp, loop.jacr])[:, dof])
    with torch.no_grad():
        th = pk_full_joint_vector(robot, chain, q)
        pk_pos = chain.forward_kinematics(th)[FRAME].get_matrix()[:, :3, 3].numpy()
        pk_jac = serial.jacobian(torch.as_tensor(q)).numpy()
    # MuJoCo's Jacobian is per dof; the torso coupling does not reach hand_palm_link.
    return {
        "configs": len(q),
        "max_pos_diff_mujoco_m": float(np.abs(pos - np.array(mj_pos)).max()),
        "max_pos_diff_pk_m": float(np.abs(pos - pk_pos).max()),
        "max_jac_diff_mujoco": float(np.abs(jac - np.array(mj_jac)).max()),
        "max_jac_diff_pk": float(np.abs(jac - pk_jac).max()),
    }


# --- driver ---------------------------------------------------------------------------------


def bench_batch(scene, chain, serial, q: np.ndarray, values: np.ndarray, args) -> list[dict]:
    """Every (method, operation) cell for one batch of configurations."""
    batch = len(q)
    subset = min(batch, args.mj_max_configs)
    methods = {
        "jax": (jax_callables(scene.robot, q), batch),
        "mujoco_loop": (mujoco_callables(MujocoLoop(scene, values[:subset])), subset),
        "pytorch_kinematics": (
            pk_callables(
                chain, serial, pk_full_joint_vector(scene.robot, chain, q), torch.as_tensor(q)
            ),
            batch,
        ),
    }
    rows = []
    for method, (callables, timed) in methods.items():
        for op, fn in callables.items():
            times = time_calls(fn, args.repeats, args.budget)
            rows.append({"method": method, "op": op, **timing_summary(times, batch, timed)})
    return rows


def goal_ratios(rows: list[dict]) -> dict | None:
    """JAX FK speed-up per configuration over the MuJoCo loop and pk at batch 4,096."""
    cell = {(r["method"], r["op"]): r for r in rows if r["batch"] == GOAL_BATCH}
    if not cell:
        return None
    goals = {}
    for op in ("fk", "fk_jac"):
        jax_us = cell["jax", op]["us_per_config"]
        for method, target, key in (
            ("mujoco_loop", GOAL_VS_MUJOCO, "vs_mujoco_loop"),
            ("pytorch_kinematics", GOAL_VS_PK, "vs_pytorch_kinematics"),
        ):
            ratio = cell[method, op]["us_per_config"] / jax_us
            entry = {"speedup": ratio}
            if op == "fk":  # the goals are on FK; FK + Jacobian is informational
                entry.update(target=target, passed=bool(ratio >= target))
            goals[f"{op}_{key}"] = entry
    return {"batch": GOAL_BATCH, **goals}


def print_table(rows: list[dict]) -> None:
    header = f"{'method':<19}{'op':<7}{'batch':>7}{'reps':>5}{'median s':>11}{'p95 s':>11}"
    print(header + f"{'cfg/s':>12}{'us/cfg':>10}")
    for r in sorted(rows, key=lambda r: (r["op"], r["batch"], r["method"])):
        mark = "*" if r["extrapolated"] else " "
        print(
            f"{r['method']:<19}{r['op']:<7}{r['batch']:>7}{r['repeats']:>5}"
            f"{r['median_s']:>11.3e}{r['p95_s']:>11.3e}{r['configs_per_s']:>12.4g}"
            f"{r['us_per_config']:>9.3f}{mark}"
        )
    if any(r["extrapolated"] for r in rows):
        print("* timed on a subset of the configurations, extrapolated per configuration")


def print_goals(goals: dict | None) -> None:
    if goals is None:
        print(f"goals: batch {GOAL_BATCH} not run")
        return
    for key, entry in goals.items():
        if isinstance(entry, dict) and "target" in entry:
            verdict = "PASS" if entry["passed"] else "FAIL"
            print(f"goal {key}: {entry['speedup']:.1f}x (target {entry['target']:g}x) {verdict}")
        elif isinstance(entry, dict):
            print(f"info {key}: {entry['speedup']:.1f}x")


def settings(args, scene) -> dict:
    return {
        "batch_sizes": args.batch_sizes,
        "max_repeats": args.repeats,
        "min_repeats": 3,
        "budget_s_per_cell": args.budget,
        "mujoco_max_timed_configs": args.mj_max_configs,
        "seed": args.seed,
        "dtype": {"jax": "float32", "pytorch_kinematics": "float32", "mujoco": "float64"},
        "jax_x64": bool(jax.config.jax_enable_x64),
        "torch_version": torch.__version__,
        "torch_num_threads": torch.get_num_threads(),
        "pytorch_kinematics_version": getattr(pk, "__version__", "unknown"),
        "frame": FRAME,
        "robot_bodies_jax": len(scene.robot.body_names),
        "model_bodies_mujoco": int(scene.model.nbody),
    }


NOTES = [
    "Times are seconds per call for the whole batch, warm (one untimed warm-up call per cell).",
    "jax fk: jaxplan.forward_kinematics of every robot body; fk_jac: one jitted call doing "
    "forward_kinematics plus frame_jacobian(hand_palm_link); block_until_ready on results.",
    "mujoco_loop: per configuration data.qpos[adr] = joint values, mj_kinematics (fk_jac adds "
    "mj_comPos and mj_jacBody); joint values precomputed with jaxplan.joint_values outside the "
    "timed region; results stay in MjData (not copied out); mj_kinematics covers the whole "
    "scene model (robot and scene bodies).",
    "mujoco_loop cells with extrapolated=true were timed on the first timed_configs "
    "configurations and scaled by batch / timed_configs.",
    "pytorch_kinematics: chain.forward_kinematics of all URDF links under torch.no_grad, "
    "torso_lift_joint = 0.5 * arm_lift_joint and aux joints at jaxplan's defaults set by hand "
    "(pk ignores <mimic>); fk_jac adds SerialChain(hand_palm_link).jacobian; "
    "torch threads at default.",
    "Goals (issue): at batch 4096 JAX FK >= 10x faster per configuration than the MuJoCo loop "
    "and >= 5x faster than pytorch-kinematics.",
]


def main() -> None:
    args = parse_args()
    wall_start = time.perf_counter()
    scene = jaxplan.default_scene()
    chain, serial = build_pk_chains()
    q_all = sample_configurations(
        scene.robot, max(args.batch_sizes), args.seed, BASE_XY, BASE_XY
    ).astype(np.float32)
    values_all = np.asarray(jaxplan.joint_values(scene.robot, q_all), dtype=np.float64)
    check = agreement(scene, chain, serial, q_all[:64], values_all[:64])

    rows = []
    for batch in args.batch_sizes:
        batch_rows = bench_batch(scene, chain, serial, q_all[:batch], values_all[:batch], args)
        rows.extend(batch_rows)
        elapsed = time.perf_counter() - wall_start
        print(f"batch {batch} done ({elapsed:.0f} s)", flush=True)

    goals = goal_ratios(rows)
    wall = time.perf_counter() - wall_start
    payload = {
        "meta": run_metadata(),
        "settings": settings(args, scene),
        "notes": NOTES,
        "agreement": check,
        "results": rows,
        "goals": goals,
        "wall_time_s": wall,
    }
    path = write_json_atomic(args.out, payload)
    print_table(rows)
    print_goals(goals)
    print(f"agreement vs jax (hand_palm_link, {check['configs']} configs): {check}")
    print(f"wall time {wall:.1f} s; wrote {path}")


if __name__ == "__main__":
    main()
