"""Differentiable forward kinematics of a MuJoCo robot subtree, in JAX.

The ``Robot`` pytree is built once on the host from a compiled ``mujoco.MjModel``; it reproduces
``mujoco.mj_kinematics`` for the bodies and sites of the robot (body offsets, several joints per
body, joint anchors and reference positions), with the joint equalities of the model (HSR: the
torso follows ``0.5 * arm_lift``, the finger pads follow ``hand_motor_joint``) applied as
couplings. Every function takes ``q``, the planning joints in ``robot.planning_joint_names``
order, with any leading batch shape, and works under ``jit``, ``vmap`` and ``grad``.

Joints of the robot that are neither planning joints nor coupled to one (HSR: the gripper's
``hand_motor_joint`` and the head's pan and tilt) are "auxiliary": they take ``robot.aux_default``
unless an ``aux`` vector in ``robot.aux_joint_names`` order is given.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jaxtyping import Array, Float

from ._pytree import static_field as _static
from .assets import PLANNING_JOINTS, planner_limits
from .errors import ConfigurationError, FrameNotFoundError

_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Robot:
    """Kinematic tree of a robot, its joint couplings and limits. Build it with ``Robot.from_model``."""

    body_names: tuple[str, ...] = _static()
    """Robot bodies in tree order (a parent comes before its children); index 0 is the root."""
    body_parent: tuple[int, ...] = _static()
    """Index of each body's parent in ``body_names``; -1 for the root (its parent is the world)."""
    body_joints: tuple[tuple[int, ...], ...] = _static()
    """Indices (into ``joint_names``) of the joints of each body, in MuJoCo's order."""
    joint_names: tuple[str, ...] = _static()
    """Every joint of the robot, in model order."""
    joint_type: tuple[int, ...] = _static()
    """``mujoco.mjtJoint`` of each joint (slide or hinge)."""
    joint_driver: tuple[int, ...] = _static()
    """Index into ``concat(q, aux)`` of the value that drives each joint."""
    planning_joint_names: tuple[str, ...] = _static()
    """Names of the entries of ``q``."""
    aux_joint_names: tuple[str, ...] = _static()
    """Names of the entries of ``aux`` (independent joints that the planner does not move)."""
    site_names: tuple[str, ...] = _static()
    """Sites attached to robot bodies."""
    site_body: tuple[int, ...] = _static()
    """Index into ``body_names`` of each site's body."""

    # The model's geometry is static data (nested tuples of floats): FK is traced with these
    # numbers as constants, so multiplications by the many exact zeros and ones of a kinematic
    # tree fold away at trace time. A different robot is a different compiled function anyway.
    body_pos: tuple[tuple[float, ...], ...] = _static()
    """Offset of each body in its parent's frame, (B, 3) [m]."""
    body_rot: tuple[tuple[float, ...], ...] = _static()
    """Rotation of each body in its parent's frame, (B, 9) row-major."""
    joint_axis: tuple[tuple[float, ...], ...] = _static()
    """Unit joint axis in the body frame, (J, 3)."""
    joint_anchor: tuple[tuple[float, ...], ...] = _static()
    """Joint anchor (MuJoCo ``jnt_pos``) in the body frame, (J, 3) [m]."""
    joint_ref: tuple[float, ...] = _static()
    """Joint reference value (MuJoCo ``qpos0``), (J,) [m or rad]."""
    coupling_coef: tuple[tuple[float, ...], ...] = _static()
    """(J, 5): value = out_ref + sum_k coef[k] * (driver - in_ref)^k; identity if independent."""
    coupling_out_ref: tuple[float, ...] = _static()
    """Reference of the driven joint in its coupling, (J,) [m or rad]."""
    coupling_in_ref: tuple[float, ...] = _static()
    """Reference of the driving joint in its coupling, (J,) [m or rad]."""
    site_pos: Float[Array, "S 3"]
    """Site offset in its body's frame [m]."""
    site_rot: Float[Array, "S 3 3"]
    """Site rotation in its body's frame."""
    q_lower: Float[Array, " N"]
    """Lower limit of each planning joint; -inf where unlimited [m or rad]."""
    q_upper: Float[Array, " N"]
    """Upper limit of each planning joint; +inf where unlimited [m or rad]."""
    velocity_limit: Float[Array, " N"]
    """Planner velocity limit of each planning joint [m/s or rad/s]."""
    acceleration_limit: Float[Array, " N"]
    """Planner acceleration limit of each planning joint [m/s^2 or rad/s^2]."""
    aux_default: Float[Array, " A"]
    """Value of each auxiliary joint when no ``aux`` is given [m or rad]."""

    @property
    def num_q(self) -> int:
        """Number of planning joints (8 for the HSR)."""
        return len(self.planning_joint_names)

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        root_body: str = "base_link",
        planning_joints: Sequence[str] = PLANNING_JOINTS,
        qpos: np.ndarray | None = None,
        limits: dict[str, dict[str, float]] | None = None,
    ) -> Robot:
        """Extract the subtree rooted at ``root_body`` of a compiled model.

        Args:
            model: a compiled MuJoCo model (the robot alone or a scene that includes it).
            root_body: the robot's root body; its parent must be the world.
            planning_joints: names of the joints that make up ``q``, in order.
            qpos: a full ``qpos`` of the model whose auxiliary-joint values become
                ``aux_default`` (default: the model's ``qpos0``, e.g. pass a keyframe's qpos).
            limits: planner velocity/acceleration limits per planning joint (default:
                ``models/hsr/limits.json``).

        The collision spheres are a separate pytree (``collision.RobotSpheres.from_file``).
        """
        body_names_all = [model.body(i).name for i in range(model.nbody)]
        if root_body not in body_names_all:
            raise FrameNotFoundError("body", root_body, body_names_all[1:])
        root = body_names_all.index(root_body)
        if model.body_parentid[root] != 0:
            raise ConfigurationError(f"robot root body {root_body!r} must be a child of the world")

        bodies = [
            b
            for b in range(model.nbody)
            if b == root or (b > root and _is_descendant(model, b, root))
        ]
        local = {b: i for i, b in enumerate(bodies)}
        joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] in local]
        joint_local = {j: i for i, j in enumerate(joints)}
        joint_names = tuple(model.joint(j).name for j in joints)
        for j in joints:
            if model.jnt_type[j] not in (_SLIDE, _HINGE):
                raise ConfigurationError(
                    f"joint {model.joint(j).name!r} of the robot is neither slide nor hinge"
                )
        for name in planning_joints:
            if name not in joint_names:
                raise FrameNotFoundError("planning joint", name, joint_names)

        # Couplings from joint equalities: joint1 = f(joint2).
        coupled: dict[int, tuple[int, np.ndarray]] = {}
        for e in range(model.neq):
            if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or model.eq_obj2id[e] < 0:
                continue
            j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            if j1 in joint_local and j2 in joint_local:
                coupled[joint_local[j1]] = (joint_local[j2], np.array(model.eq_data[e, :5]))
        independent = [i for i in range(len(joints)) if i not in coupled]
        aux_names = tuple(
            joint_names[i] for i in independent if joint_names[i] not in planning_joints
        )
        driver_names = tuple(planning_joints) + aux_names

        qpos0 = np.array(model.qpos0)
        ref = np.array([qpos0[model.jnt_qposadr[j]] for j in joints])
        coef = np.zeros((len(joints), 5))
        out_ref = np.zeros(len(joints))
        in_ref = np.zeros(len(joints))
        driver = []
        for i in range(len(joints)):
            if i in coupled:
                src, poly = coupled[i]
                if src in coupled:
                    raise ConfigurationError(
                        f"joint {joint_names[i]!r} is coupled to {joint_names[src]!r}, "
                        "which is itself coupled; chains of couplings are not supported"
                    )
                coef[i], out_ref[i], in_ref[i] = poly, ref[i], ref[src]
                driver.append(driver_names.index(joint_names[src]))
            else:
                coef[i, 1] = 1.0
                driver.append(driver_names.index(joint_names[i]))

        source = qpos0 if qpos is None else np.asarray(qpos, dtype=np.float64)
        if source.shape != (model.nq,):
            raise ConfigurationError(f"qpos must have shape ({model.nq},); got {source.shape}")
        aux_values = {
            name: float(source[model.jnt_qposadr[joints[joint_names.index(name)]]])
            for name in aux_names
        }

        limits = planner_limits() if limits is None else limits
        q_lower, q_upper = [], []
        for name in planning_joints:
            j = joints[joint_names.index(name)]
            limited = bool(model.jnt_limited[j])
            q_lower.append(model.jnt_range[j, 0] if limited else -np.inf)
            q_upper.append(model.jnt_range[j, 1] if limited else np.inf)

        sites = [s for s in range(model.nsite) if model.site_bodyid[s] in local]
        body_rot = np.stack([quat_to_mat(model.body_quat[b]) for b in bodies])
        site_rot = (
            np.stack([quat_to_mat(model.site_quat[s]) for s in sites])
            if sites
            else np.zeros((0, 3, 3))
        )
        f = jnp.asarray
        return cls(
            body_names=tuple(body_names_all[b] for b in bodies),
            body_parent=tuple(
                -1 if b == root else local[int(model.body_parentid[b])] for b in bodies
            ),
            body_joints=tuple(
                tuple(joint_local[j] for j in joints if model.jnt_bodyid[j] == b) for b in bodies
            ),
            joint_names=joint_names,
            joint_type=tuple(int(model.jnt_type[j]) for j in joints),
            joint_driver=tuple(driver),
            planning_joint_names=tuple(planning_joints),
            aux_joint_names=aux_names,
            site_names=tuple(model.site(s).name for s in sites),
            site_body=tuple(local[int(model.site_bodyid[s])] for s in sites),
            body_pos=_frozen(model.body_pos[bodies]),
            body_rot=_frozen(body_rot.reshape(-1, 9)),
            joint_axis=_frozen(model.jnt_axis[joints]),
            joint_anchor=_frozen(model.jnt_pos[joints]),
            joint_ref=_frozen(ref),
            coupling_coef=_frozen(coef),
            coupling_out_ref=_frozen(out_ref),
            coupling_in_ref=_frozen(in_ref),
            site_pos=f(np.array(model.site_pos[sites]).reshape(-1, 3)),
            site_rot=f(site_rot),
            q_lower=f(_inward_float32(np.array(q_lower), up=True)),
            q_upper=f(_inward_float32(np.array(q_upper), up=False)),
            velocity_limit=f(np.array([limits[n]["velocity"] for n in planning_joints])),
            acceleration_limit=f(np.array([limits[n]["acceleration"] for n in planning_joints])),
            aux_default=f(np.array([aux_values[n] for n in aux_names])),
        )

    def frame_names(self) -> tuple[str, ...]:
        """Every name that ``frame_pose`` accepts: bodies, then sites."""
        return self.body_names + self.site_names

    def qpos_addresses(self, model: mujoco.MjModel) -> np.ndarray:
        """``qpos`` address in ``model`` of each of ``joint_names`` (for comparing with MuJoCo)."""
        return np.array([model.jnt_qposadr[model.joint(name).id] for name in self.joint_names])


def _frozen(values: np.ndarray):
    """Nested tuples of Python floats (hashable static data); |x| < 1e-14 snaps to 0."""
    values = np.where(np.abs(values) < 1e-14, 0.0, np.asarray(values, dtype=np.float64))
    if values.ndim == 1:
        return tuple(float(x) for x in values)
    return tuple(_frozen(row) for row in values)


def sample_configurations(
    robot: Robot,
    shape: int | tuple[int, ...],
    seed: int | np.random.Generator = 0,
    base_x: tuple[float, float] = (-3.0, 3.0),
    base_y: tuple[float, float] = (-3.0, 3.0),
    base_yaw: tuple[float, float] = (-np.pi, np.pi),
) -> np.ndarray:
    """Random configurations (host-side), shape (*shape, N): every limited joint uniform in its
    limits, the unlimited base x, y and yaw uniform in the given ranges."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    lower = np.array(robot.q_lower, dtype=np.float64)
    upper = np.array(robot.q_upper, dtype=np.float64)
    for k, (lo, hi) in enumerate((base_x, base_y, base_yaw)):
        if not np.isfinite(lower[k]):
            lower[k], upper[k] = lo, hi
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    return rng.uniform(lower, upper, size=(*shape, robot.num_q))


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return False


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion, normalised first."""
    quat = np.asarray(quat, dtype=np.float64)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat))
    return mat.reshape(3, 3)


def mat_to_quat(rot: np.ndarray) -> np.ndarray:
    """The unit (w, x, y, z) quaternion of a rotation matrix (3, 3) (MuJoCo's
    ``mju_mat2Quat``): the inverse of ``quat_to_mat``."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rot, dtype=np.float64).reshape(9))
    return quat


def yaw_quat(yaw: float) -> np.ndarray:
    """The (w, x, y, z) quaternion of a rotation by ``yaw`` about the z axis [rad]."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _check_q(robot: Robot, q: Array, name: str = "q") -> None:
    if q.ndim == 0 or q.shape[-1] != robot.num_q:
        raise ConfigurationError(
            f"{name} must have {robot.num_q} entries in its last axis "
            f"({', '.join(robot.planning_joint_names)}); got shape {tuple(q.shape)}"
        )


def _broadcast_aux(robot: Robot, q: Array, aux) -> Array:
    """``aux`` (default ``robot.aux_default``) checked and broadcast to q's batch shape."""
    if aux is None:
        aux = robot.aux_default
    aux = jnp.asarray(aux, dtype=q.dtype if jnp.issubdtype(q.dtype, jnp.floating) else None)
    if aux.shape[-1:] != (len(robot.aux_joint_names),):
        raise ConfigurationError(
            f"aux must have {len(robot.aux_joint_names)} entries in its last axis "
            f"({', '.join(robot.aux_joint_names)}); got shape {tuple(aux.shape)}"
        )
    return jnp.broadcast_to(aux, (*q.shape[:-1], aux.shape[-1]))


def batched(fn, native: bool = False):
    """Lift ``fn(robot, q, aux, *rest)`` written for one configuration to any leading batch shape
    (``native``: ``fn`` already broadcasts over a leading batch axis, so no vmap is needed)."""

    @functools.wraps(fn)
    def wrapper(robot: Robot, q, aux=None, *rest):
        q = jnp.asarray(q)
        _check_q(robot, q)
        batch = q.shape[:-1]
        aux = _broadcast_aux(robot, q, aux)

        def one(qi, ai):
            return fn(robot, qi, ai, *rest)

        lifted = one if native else jax.vmap(one)
        flat = lifted(q.reshape(-1, robot.num_q), aux.reshape(-1, aux.shape[-1]))
        return jax.tree_util.tree_map(lambda x: x.reshape(*batch, *x.shape[1:]), flat)

    return wrapper


def _inward_float32(limits: np.ndarray, up: bool) -> np.ndarray:
    """Joint limits rounded to float32 toward the inside of the range (``up`` for lower
    limits): a float32 configuration clipped to them stays inside the model's float64 range
    (rounded to nearest, 3.67 becomes 3.6700000763, 7.6e-8 rad outside it)."""
    rounded = limits.astype(np.float32)
    outside = rounded < limits if up else rounded > limits
    toward = np.float32(np.inf if up else -np.inf)
    return np.where(outside, np.nextafter(rounded, toward), rounded).astype(np.float64)


def _joint_value_list(robot: Robot, q: Array, aux: Array) -> list[Array]:
    """Value of every robot joint (``joint_names`` order) as a list of arrays of the batch shape,
    for ``q`` (..., N) and ``aux`` (..., A)."""
    drivers = [q[..., k] for k in range(q.shape[-1])] + [
        aux[..., k].astype(q.dtype) for k in range(aux.shape[-1])
    ]
    values = []
    for j, src in enumerate(robot.joint_driver):
        x = _add(drivers[src], -robot.coupling_in_ref[j])
        value, power = _add(robot.coupling_out_ref[j], robot.coupling_coef[j][0]), 1.0
        for coef in robot.coupling_coef[j][1:]:
            power = _mul(power, x)
            value = _add(value, _mul(coef, power))
        values.append(value)
    return values


def _joint_values(robot: Robot, q: Array, aux: Array) -> Array:
    """Value of every robot joint (``joint_names`` order), shape (..., J)."""
    values = _joint_value_list(robot, q, aux)
    return jnp.stack([jnp.broadcast_to(v, q.shape[:-1]).astype(q.dtype) for v in values], axis=-1)


# FK is traced on scalars: a rotation is three columns of three entries, each entry either a
# Python float (a constant of the model) or an array of the batch shape. Products with constant
# 0 and +-1 vanish at trace time, and every remaining operation is elementwise over the batch, so
# XLA fuses the tree into a few loops (batched 3x3 matmuls neither fold nor fuse).
def _mul(a, b):
    if isinstance(a, float):
        if a == 0.0:
            return 0.0
        if a == 1.0:
            return b
        if a == -1.0:
            return -b
    if isinstance(b, float) and not isinstance(a, float):
        return _mul(b, a)
    return a * b


def _add(a, b):
    if isinstance(a, float) and a == 0.0:
        return b
    if isinstance(b, float) and b == 0.0:
        return a
    return a + b


def _dot(row, v):
    return _add(_add(_mul(row[0], v[0]), _mul(row[1], v[1])), _mul(row[2], v[2]))


def _rotate(cols, v) -> list:
    """R @ v for R given by its columns."""
    return [_dot([cols[0][i], cols[1][i], cols[2][i]], v) for i in range(3)]


def _compose(cols, other_cols) -> list:
    """Columns of R @ M."""
    return [_rotate(cols, column) for column in other_cols]


def _constant_columns(row_major: tuple[float, ...]) -> list:
    return [[row_major[3 * r + c] for r in range(3)] for c in range(3)]


def _hinge_columns(axis: tuple[float, ...], cos, sin) -> list:
    """Columns of Rot(axis, angle) by Rodrigues' formula, folding the axis' zero entries."""
    x, y, z = axis
    one_minus_cos = 1.0 - cos
    rows = [
        [_add(cos, _mul(x * x, one_minus_cos)), _add(_mul(x * y, one_minus_cos), _mul(-z, sin)),
         _add(_mul(x * z, one_minus_cos), _mul(y, sin))],
        [_add(_mul(x * y, one_minus_cos), _mul(z, sin)), _add(cos, _mul(y * y, one_minus_cos)),
         _add(_mul(y * z, one_minus_cos), _mul(-x, sin))],
        [_add(_mul(x * z, one_minus_cos), _mul(-y, sin)), _add(_mul(y * z, one_minus_cos), _mul(x, sin)),
         _add(cos, _mul(z * z, one_minus_cos))],
    ]  # fmt: skip
    return [[rows[r][c] for r in range(3)] for c in range(3)]


def _turn(cols, axis: tuple[float, ...], cos, sin) -> list:
    """Columns of R @ Rot(axis, angle). An axis along +-e_a touches two columns only."""
    for a in range(3):
        if axis[a] in (1.0, -1.0) and all(axis[k] == 0.0 for k in range(3) if k != a):
            s = sin if axis[a] > 0 else -sin
            u, v = (a + 1) % 3, (a + 2) % 3
            out = list(cols)
            out[u] = [_add(_mul(cos, cols[u][i]), _mul(s, cols[v][i])) for i in range(3)]
            out[v] = [_add(_mul(cos, cols[v][i]), -_mul(s, cols[u][i])) for i in range(3)]
            return out
    return _compose(cols, _hinge_columns(axis, cos, sin))


def _fk_lists(robot: Robot, q: Array, aux: Array):
    """Positions (3 entries per body) and rotations (3 columns of 3) for any batch shape."""
    values = _joint_value_list(robot, q, aux)
    deltas = [_add(v, -robot.joint_ref[j]) for j, v in enumerate(values)]
    hinges = [j for j, kind in enumerate(robot.joint_type) if kind == _HINGE]
    # One cos and one sin per hinge, behind a barrier: XLA would otherwise recompute them in
    # every fusion that consumes them.
    trig = {}
    if hinges:
        angles = jnp.stack([jnp.broadcast_to(deltas[j], q.shape[:-1]) for j in hinges])
        cos_all, sin_all = jax.lax.optimization_barrier((jnp.cos(angles), jnp.sin(angles)))
        trig = {j: (cos_all[i], sin_all[i]) for i, j in enumerate(hinges)}
    positions: list[list] = []
    rotations: list[list] = []
    identity = _constant_columns((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
    for b, parent in enumerate(robot.body_parent):
        local = _constant_columns(robot.body_rot[b])
        if parent < 0:
            pos, rot = list(robot.body_pos[b]), local
        else:
            pos, rot = positions[parent], rotations[parent]
            pos = [_add(p, d) for p, d in zip(pos, _rotate(rot, robot.body_pos[b]), strict=True)]
            if local != identity:
                rot = _compose(rot, local)
        for j in robot.body_joints[b]:
            axis, anchor = robot.joint_axis[j], robot.joint_anchor[j]
            if robot.joint_type[j] == _SLIDE:
                step = _rotate(rot, axis)
                pos = [_add(p, _mul(d, deltas[j])) for p, d in zip(pos, step, strict=True)]
                continue
            # hinge about its anchor, as mj_kinematics does
            world_anchor = [_add(p, d) for p, d in zip(pos, _rotate(rot, anchor), strict=True)]
            rot = _turn(rot, axis, *trig[j])
            pos = [_add(a, -1.0 * d) if isinstance(d, float) else _add(a, -d)
                   for a, d in zip(world_anchor, _rotate(rot, anchor), strict=True)]  # fmt: skip
        positions.append(pos)
        rotations.append(rot)
    return positions, rotations


def _stack_poses(positions, rotations, batch_shape) -> tuple[Array, Array]:
    """(…, B, 3) positions and (…, B, 3, 3) rotations from ``_fk_lists``' output. The pieces are
    stacked batch-last (contiguous copies), then the batch axes moved to the front once."""

    def full(x):
        return jnp.broadcast_to(x, batch_shape)

    pos = jnp.stack([jnp.stack([full(x) for x in p]) for p in positions])  # (B, 3, ...)
    rot = jnp.stack(
        [jnp.stack([jnp.stack([full(x) for x in col]) for col in r], axis=1) for r in rotations]
    )
    batch = len(batch_shape)
    pos = jnp.moveaxis(pos, tuple(range(2, 2 + batch)), tuple(range(batch)))
    rot = jnp.moveaxis(rot, tuple(range(3, 3 + batch)), tuple(range(batch)))
    return pos, rot


def fk_one(robot: Robot, q: Array, aux: Array) -> tuple[Array, Array]:
    """World positions (B, 3) and rotations (B, 3, 3) of every body; any batch shape of q, with
    ``aux`` given (no checks, stacked in one step: for use inside a caller's traced code;
    ``forward_kinematics`` is the checked, compiled form). A jitted function, so that a program
    calling it in many places traces the tree once and lowers each of its vmapped or
    differentiated forms once."""
    return _fk_stacked(robot, q, aux)


@jax.jit
def _fk_stacked(robot: Robot, q: Array, aux: Array) -> tuple[Array, Array]:
    return _stack_poses(*_fk_lists(robot, q, aux), q.shape[:-1])


def _fk_entries(robot: Robot, q: Array, aux: Array) -> list:
    """The 12 B pose entries of every body: positions (3 per body), then rotations (9 per body,
    row-major); each a Python float (a constant of the model) or an array of the batch shape,
    the same array wherever a body repeats its parent's entry."""
    positions, rotations = _fk_lists(robot, q, aux)
    return [x for p in positions for x in p] + [
        r[c][i] for r in rotations for i in range(3) for c in range(3)
    ]


def _distinct(entries: list) -> tuple[list, tuple[tuple[bool, float | int], ...]]:
    """The distinct arrays among ``entries`` (first appearance first) and where each entry comes
    from: ``(True, k)``, the k-th distinct array, or ``(False, value)``, a constant."""
    index: dict[int, int] = {}
    arrays, layout = [], []
    for x in entries:
        if isinstance(x, float):
            layout.append((False, x))
            continue
        if id(x) not in index:
            index[id(x)] = len(arrays)
            arrays.append(x)
        layout.append((True, index[id(x)]))
    return arrays, tuple(layout)


_LAYOUTS: dict = {}


def _fk_layout(robot: Robot) -> tuple[tuple[bool, float | int], ...]:
    """``_distinct``'s layout of ``_fk_entries``: which of ``_fk_pieces``' arrays or which
    constant each entry is. Traced once per robot structure."""
    key = jax.tree_util.tree_structure(robot)
    if key not in _LAYOUTS:
        found = []

        def probe(q, aux):
            found.append(_distinct(_fk_entries(robot, q, aux))[1])
            return q

        q = jax.ShapeDtypeStruct((1, robot.num_q), jnp.float32)
        aux = jax.ShapeDtypeStruct((1, len(robot.aux_joint_names)), jnp.float32)
        jax.eval_shape(probe, q, aux)
        _LAYOUTS[key] = found[0]
    return _LAYOUTS[key]


@jax.jit
def _fk_pieces(robot: Robot, q: Array, aux: Array) -> tuple[Array, ...]:
    """The distinct arrays of ``_fk_entries`` (a repeated entry would be returned, i.e. copied
    and allocated, once per appearance)."""
    arrays, _ = _distinct(_fk_entries(robot, q, aux))
    return tuple(jnp.broadcast_to(x, q.shape[:-1]) for x in arrays)


@functools.partial(jax.jit, static_argnames=("layout", "num_bodies"))
def _assemble_poses(
    pieces: tuple[Array, ...], q: Array, layout, num_bodies: int
) -> tuple[Array, Array]:
    n, dtype = q.shape[0], jnp.result_type(q, 1.0)  # an integer q gives floating poses
    flat = jnp.stack(
        [pieces[k] if is_piece else jnp.full((n,), k, dtype) for is_piece, k in layout],
        axis=-1,
    )  # (n, 12 B): body entries row-major, so the reshapes below are free
    return (
        flat[:, : 3 * num_bodies].reshape(n, num_bodies, 3),
        flat[:, 3 * num_bodies :].reshape(n, num_bodies, 3, 3),
    )


def forward_kinematics(
    robot: Robot, q: Float[Array, "*batch N"], aux: Float[Array, "*batch A"] | None = None
) -> tuple[Float[Array, "*batch B 3"], Float[Array, "*batch B 3 3"]]:
    """World position and rotation matrix of every body in ``robot.body_names``.

    Two compiled steps: the tree (one program with one output per distinct entry: a fixed
    child repeats entries of its parent's pose, and products with the model's zeros and ones
    leave constants), then one copy into the stacked arrays. Fused into one program, XLA:CPU
    builds the stacked output several times slower than it computes the tree. Inside a caller's
    jit both steps inline into the caller's program (jaxplan's own jitted code calls
    ``fk_one``, which stacks in one step).
    """
    q = jnp.asarray(q)
    _check_q(robot, q)
    batch = q.shape[:-1]
    aux = _broadcast_aux(robot, q, aux)
    flat_q, flat_aux = q.reshape(-1, robot.num_q), aux.reshape(-1, aux.shape[-1])
    nb = len(robot.body_names)
    pieces = _fk_pieces(robot, flat_q, flat_aux)
    pos, rot = _assemble_poses(pieces, flat_q, _fk_layout(robot), nb)
    return pos.reshape(*batch, nb, 3), rot.reshape(*batch, nb, 3, 3)


@jax.jit
@functools.partial(batched, native=True)
def joint_values(
    robot: Robot, q: Float[Array, "*batch N"], aux: Float[Array, "*batch A"] | None = None
) -> Float[Array, "*batch J"]:
    """Value of every robot joint (``robot.joint_names`` order), couplings applied."""
    return _joint_values(robot, q, aux)


def frame_index(robot: Robot, name: str) -> tuple[str, int]:
    """Resolve a body or site name to ``("body", i)`` or ``("site", i)``; raise a clear error if unknown."""
    if name in robot.body_names:
        return "body", robot.body_names.index(name)
    if name in robot.site_names:
        return "site", robot.site_names.index(name)
    raise FrameNotFoundError("frame", name, robot.frame_names())


def frame_one(robot: Robot, q: Array, aux: Array, name: str) -> tuple[Array, Array]:
    """World position (3,) and rotation (3, 3) of one body or site at one configuration ``q``
    with ``aux`` given (no checks, no jit: for use inside a caller's traced code; ``frame_pose``
    is the checked, batched, compiled form)."""
    kind, i = frame_index(robot, name)
    pos, rot = fk_one(robot, q, aux)
    if kind == "body":
        return pos[i], rot[i]
    b = robot.site_body[i]
    return pos[b] + rot[b] @ robot.site_pos[i], rot[b] @ robot.site_rot[i]


@functools.partial(jax.jit, static_argnames="name")
def frame_pose(
    robot: Robot,
    q: Float[Array, "*batch N"],
    name: str,
    aux: Float[Array, "*batch A"] | None = None,
) -> tuple[Float[Array, "*batch 3"], Float[Array, "*batch 3 3"]]:
    """World position and rotation matrix of one body or site (e.g. ``"hand_palm_link"``)."""
    frame_index(robot, name)  # fail before tracing the batch
    return batched(frame_one)(robot, q, aux, name)


def angular_jacobian(rot: Float[Array, "*b 3 3"], drot: Float[Array, "*b 3 3 N"]) -> Array:
    """(..., 3, N) angular velocity per unit of each q_n of rotations ``rot`` whose Jacobian
    is ``drot``: the vector of the skew matrix ``dR/dq_n R^T``, written out entry by entry (no
    batched 3x3 products)."""

    def entry(i, j):  # (dR/dq_n R^T)[i, j], (..., N)
        return sum(drot[..., i, k, :] * rot[..., j, k, None] for k in range(3))

    return 0.5 * jnp.stack(
        [entry(2, 1) - entry(1, 2), entry(0, 2) - entry(2, 0), entry(1, 0) - entry(0, 1)],
        axis=-2,
    )


def _jacobian_one(robot: Robot, q: Array, aux: Array, name: str) -> Array:
    def pose(qq):
        return frame_one(robot, qq, aux, name)

    (_, rot), (dpos, drot) = pose(q), jax.jacfwd(pose)(q)
    return jnp.concatenate([dpos, angular_jacobian(rot, drot)], axis=0)


@functools.partial(jax.jit, static_argnames="name")
def frame_jacobian(
    robot: Robot,
    q: Float[Array, "*batch N"],
    name: str,
    aux: Float[Array, "*batch A"] | None = None,
) -> Float[Array, "*batch 6 N"]:
    """Geometric Jacobian of a frame w.r.t. ``q``: rows 0-2 linear velocity, 3-5 angular velocity,
    both in the world frame (MuJoCo's ``mj_jacSite`` convention), couplings included."""
    frame_index(robot, name)
    return batched(_jacobian_one)(robot, q, aux, name)
