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

from .assets import PLANNING_JOINTS, planner_limits
from .errors import ConfigurationError, FrameNotFoundError

_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)


def _static(**kwargs):
    return dataclasses.field(metadata={"static": True}, **kwargs)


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

    body_pos: Float[Array, "B 3"]
    """Offset of each body in its parent's frame [m]."""
    body_rot: Float[Array, "B 3 3"]
    """Rotation of each body in its parent's frame."""
    joint_axis: Float[Array, "J 3"]
    """Unit joint axis in the body frame."""
    joint_anchor: Float[Array, "J 3"]
    """Joint anchor (MuJoCo ``jnt_pos``) in the body frame [m]."""
    joint_ref: Float[Array, " J"]
    """Joint reference value (MuJoCo ``qpos0``) [m or rad]."""
    coupling_coef: Float[Array, "J 5"]
    """value = out_ref + sum_k coef[k] * (driver - in_ref)^k; identity for independent joints."""
    coupling_out_ref: Float[Array, " J"]
    """Reference of the driven joint in its coupling [m or rad]."""
    coupling_in_ref: Float[Array, " J"]
    """Reference of the driving joint in its coupling [m or rad]."""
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
        body_rot = np.stack([_quat_to_mat(model.body_quat[b]) for b in bodies])
        site_rot = (
            np.stack([_quat_to_mat(model.site_quat[s]) for s in sites])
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
            body_pos=f(np.array(model.body_pos[bodies])),
            body_rot=f(body_rot),
            joint_axis=f(np.array(model.jnt_axis[joints])),
            joint_anchor=f(np.array(model.jnt_pos[joints])),
            joint_ref=f(ref),
            coupling_coef=f(coef),
            coupling_out_ref=f(out_ref),
            coupling_in_ref=f(in_ref),
            site_pos=f(np.array(model.site_pos[sites]).reshape(-1, 3)),
            site_rot=f(site_rot),
            q_lower=f(np.array(q_lower)),
            q_upper=f(np.array(q_upper)),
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


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return False


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return mat.reshape(3, 3)


def _axis_angle_to_mat(axis: Array, angle: Array) -> Array:
    """Rodrigues' formula for a unit axis."""
    x, y, z = axis
    zero = jnp.zeros_like(x)
    skew = jnp.array([[zero, -z, y], [z, zero, -x], [-y, x, zero]])
    return jnp.eye(3) + jnp.sin(angle) * skew + (1.0 - jnp.cos(angle)) * (skew @ skew)


def _check_q(robot: Robot, q: Array, name: str = "q") -> None:
    if q.ndim == 0 or q.shape[-1] != robot.num_q:
        raise ConfigurationError(
            f"{name} must have {robot.num_q} entries in its last axis "
            f"({', '.join(robot.planning_joint_names)}); got shape {tuple(q.shape)}"
        )


def _batched(fn):
    """Lift ``fn(robot, q, aux, *rest)`` written for one configuration to any leading batch shape."""

    @functools.wraps(fn)
    def wrapper(robot: Robot, q, aux=None, *rest):
        q = jnp.asarray(q)
        _check_q(robot, q)
        batch = q.shape[:-1]
        if aux is None:
            aux = robot.aux_default
        aux = jnp.asarray(aux, dtype=q.dtype if jnp.issubdtype(q.dtype, jnp.floating) else None)
        if aux.shape[-1:] != (len(robot.aux_joint_names),):
            raise ConfigurationError(
                f"aux must have {len(robot.aux_joint_names)} entries in its last axis "
                f"({', '.join(robot.aux_joint_names)}); got shape {tuple(aux.shape)}"
            )
        aux = jnp.broadcast_to(aux, (*batch, aux.shape[-1]))
        flat = jax.vmap(lambda qi, ai: fn(robot, qi, ai, *rest))(
            q.reshape(-1, robot.num_q), aux.reshape(-1, aux.shape[-1])
        )
        return jax.tree_util.tree_map(lambda x: x.reshape(*batch, *x.shape[1:]), flat)

    return wrapper


def _joint_values(robot: Robot, q: Array, aux: Array) -> Array:
    """Value of every robot joint (``joint_names`` order) for one ``q`` and ``aux``."""
    drivers = jnp.concatenate([q, aux.astype(q.dtype)])[jnp.array(robot.joint_driver, dtype=int)]
    x = drivers - robot.coupling_in_ref
    powers = jnp.stack([jnp.ones_like(x), x, x**2, x**3, x**4], axis=-1)
    return robot.coupling_out_ref + jnp.sum(robot.coupling_coef * powers, axis=-1)


def _fk_one(robot: Robot, q: Array, aux: Array) -> tuple[Array, Array]:
    values = _joint_values(robot, q, aux)
    positions, rotations = [], []
    for b, parent in enumerate(robot.body_parent):
        if parent < 0:
            pos, rot = robot.body_pos[b], robot.body_rot[b]
        else:
            pos = positions[parent] + rotations[parent] @ robot.body_pos[b]
            rot = rotations[parent] @ robot.body_rot[b]
        for j in robot.body_joints[b]:
            delta = values[j] - robot.joint_ref[j]
            if robot.joint_type[j] == _SLIDE:
                pos = pos + (rot @ robot.joint_axis[j]) * delta
            else:  # hinge about the anchor, as mj_kinematics does
                anchor = pos + rot @ robot.joint_anchor[j]
                rot = rot @ _axis_angle_to_mat(robot.joint_axis[j], delta)
                pos = anchor - rot @ robot.joint_anchor[j]
        positions.append(pos)
        rotations.append(rot)
    return jnp.stack(positions), jnp.stack(rotations)


@jax.jit
@_batched
def forward_kinematics(
    robot: Robot, q: Float[Array, "*batch N"], aux: Float[Array, "*batch A"] | None = None
) -> tuple[Float[Array, "*batch B 3"], Float[Array, "*batch B 3 3"]]:
    """World position and rotation matrix of every body in ``robot.body_names``."""
    return _fk_one(robot, q, aux)


@jax.jit
@_batched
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


def _frame_one(robot: Robot, q: Array, aux: Array, name: str) -> tuple[Array, Array]:
    kind, i = frame_index(robot, name)
    pos, rot = _fk_one(robot, q, aux)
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
    return _batched(_frame_one)(robot, q, aux, name)


def _vee_skew(m: Array) -> Array:
    return 0.5 * jnp.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def _jacobian_one(robot: Robot, q: Array, aux: Array, name: str) -> Array:
    def pose(qq):
        return _frame_one(robot, qq, aux, name)

    (_, rot), (dpos, drot) = pose(q), jax.jacfwd(pose)(q)
    # angular velocity: omega^ = dR/dq_k R^T
    angular = jax.vmap(lambda d: _vee_skew(d @ rot.T), in_axes=2, out_axes=1)(drot)
    return jnp.concatenate([dpos, angular], axis=0)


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
    return _batched(_jacobian_one)(robot, q, aux, name)
