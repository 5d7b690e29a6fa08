"""Simulated execution: every candidate pick-and-place run in MuJoCo, with a verdict.

``simulate(scene, executions, backend="c" | "mjx" | "warp")`` runs a batch of timed executions
(``jaxplan.execution.build_executions``) from the scene's start state and judges each one.

**Control.** The position actuators of the 8 planning joints are stiff position servos tracking the
100 Hz reference, as the HSR's joint trajectory controller with an effort feed-forward: at tick k
the target is ``q_ref + lead * qd_ref + tau_ff / kp`` with ``lead = (kv + damping) / kp`` per
actuator (the velocity feed-forward that cancels the actuator's own damping and the joint's) and
``tau_ff`` the inverse dynamics of the reference motion (inertia and Coriolis of the links, whose
weight the model's ``gravcomp`` carries, and the held object's weight and inertia from the closing
tick on: ``Simulator.feedforward``), interpolated linearly between ticks at the physics rate (the
servo's interpolation of the streamed setpoints). The gripper command is held between ticks; the
head holds its start command.

**Gripper rule.** The gripper closes (``jaxplan.execution.GRIPPER_CLOSED``, squeezing with the
actuator's force limit) from the tick at which the planned palm passes the grasp pose, and opens at
the tick the robot arrives at the place (see ``jaxplan.execution``). The object is held by contact
and friction only. The closed-loop "close when the palm is within tolerance" of the paper is
checked instead of watched: the simulated palm must be within ``Tolerances.palm_position`` and
``palm_rotation`` of the grasp pose at the closing tick. Both backends apply the same rule.

**Verdict.** What makes an execution fail is what would fail on the robot, not a servo's lag: a
candidate is executable when, from the start until the place is complete, no disallowed contact
occurs, the palm is at the grasp pose when the gripper closes (``palm_position``,
``palm_rotation``), the object stays upright while carried (``carry_tilt_deg``), and at the end
of the horizon the object is at rest within ``place_position`` of the place target and upright
(``tilt_deg``: not dropped, not pushed), and no other object moved by more than
``displacement`` or tipped. The joints' tracking error is measured and reported, not judged. Intended contacts: the hand (the
``wrist_roll_link`` subtree: wrist, palm, fingers, pads) with the pick object at any time; the pick
object with its support until the reference reaches the waypoint after the pick, and with the place
support from the waypoint before the place on. Every other contact of a robot geom (scene,
self-collision, the object with the arm) or of the pick object is disallowed. Contacts are checked
at every control tick (100 Hz), in both backends.

**Backends.** ``c``: MuJoCo's multi-threaded ``mujoco.rollout`` on a copy of the scene model with
six contact sensors added (they count the contacts of each class at every step; the dynamics are
identical), candidates in groups that fit ``memory_mb``. ``mjx``: the whole execution jitted, a
``lax.scan`` over ticks vmapped over candidates. To keep MJX's dense constraint solver small its
physics model keeps only the contacts that carry the task (hand with object, object with the two
supports, the other objects with the table: 44 contact slots instead of 1,574); every other contact
is disallowed, so it is detected, not simulated: MJX's collision detection on the full model at each
tick (the detector groups all pairs under one condim, which MJX compiles once per geom-type pair).
If a disallowed contact happens the two backends may diverge after it, but both reject the
candidate. ``warp``: MuJoCo Warp (``jaxplan.rollout_warp``, the optional ``warp`` extra), a
world per candidate on a CUDA GPU (or Warp's CPU device), the C backend's model and contact
sensors, every contact simulated, float32. All use the model's own solver (Newton) and
integrator.

**Physics.** The object is held by friction alone, so ``models/hsr/hsr.xml`` uses elliptic
friction cones with ``impratio`` 10 (with pyramidal cones the juice box crept about 1 cm down
through a 23 N grip during a carry) and stiff finger couplings (``solref`` 0.005: the soft
default let the pads yield sideways by 5 mm).

**Cost** (2-core development CPU, one full two-step pick-and-place, 8,200 physics steps): C
0.3 s; MJX about 60-80 s to compile and 25-40 s to run (float64). See
``scripts/bench_rollout.py`` for throughput.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import io
import os
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from .choices import BACKENDS
from .config import CLOSE_TIME_S, GRASP_SPEED
from .contacts import ContactRules, support_below
from .errors import ConfigurationError, SceneError, choose
from .execution import Execution, build_executions
from .kinematics import frame_pose, joint_values, quat_to_mat
from .scene import Scene
from .task import resolve_task
from .timing import PALM_FRAME

CATEGORIES = ("robot", "object-scene", "object-pick-support", "object-place-support")
"""Classes of disallowed contacts: any robot contact other than hand with object; the pick object
with anything but the hand and its two supports; with its pick support after the lift; with the
place support before the final approach."""
_NONE = len(CATEGORIES)
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """What "executable" allows (host-side numbers)."""

    palm_position: float = 0.005
    """Palm distance from the grasp pose when the gripper closes [m]."""
    palm_rotation: float = 0.05
    """Palm rotation from the grasp pose when the gripper closes [rad]."""
    place_position: float = 0.02
    """Distance of the object's centre from the place target at the end [m]."""
    tilt_deg: float = 10.0
    """Largest tilt of the object's vertical axis at the end [deg]."""
    carry_tilt_deg: float = 15.0
    """Largest tilt of the object's vertical axis from the closing of the gripper to the end
    (while it is carried) [deg]: the problem's ``tilt_limit_deg``."""
    rest_speed: float = 0.01
    """Largest linear speed of the object at the end (at rest) [m/s]."""
    rest_angular_speed: float = 0.1
    """Largest angular speed of the object at the end [rad/s]."""
    displacement: float = 0.01
    """Largest displacement of any other object [m] (its tilt must stay below ``tilt_deg``)."""


@dataclasses.dataclass(frozen=True)
class Summary:
    """What a backend measured, per candidate (numpy arrays, leading axis B)."""

    backend: str
    tracking_error: np.ndarray
    """(B, 8) largest |q - q_ref| of each planning joint up to the end tick [m or rad]."""
    q_close: np.ndarray
    """(B, 8) simulated planning joints at the closing tick."""
    object_qpos: np.ndarray
    """(B, 7) the pick object's free joint (position, quaternion wxyz) at the end."""
    object_qvel: np.ndarray
    """(B, 6) its velocity (linear world, angular local) at the end."""
    others_qpos: np.ndarray
    """(B, K, 7) the other free objects at the end."""
    first_contact_tick: np.ndarray
    """(B, 4) first tick with a disallowed contact of each of ``CATEGORIES``; -1 if none."""
    contact_geoms: np.ndarray
    """(B, 4, 2) geom ids of the deepest such contact at that tick; -1 if none."""
    carry_up_z: np.ndarray
    """(B,) smallest vertical component of the object's start-vertical axis from the closing
    tick to the end tick (1: upright throughout)."""
    finite: np.ndarray
    """(B,) whether the simulation stayed finite."""
    wall_time_s: float
    """Wall-clock time of the rollout (compilation included for MJX's first call)."""
    steps: int
    """Physics steps simulated in all (candidates x steps per candidate)."""


@dataclasses.dataclass(frozen=True)
class Verdict:
    """One candidate's simulated execution, judged."""

    executable: bool
    reasons: tuple[str, ...]
    """Why it is not executable (empty if it is)."""
    execution_time_s: float
    """Time at which the place is complete: object released, robot done [s]."""
    tracking_error: float
    """Largest planning-joint tracking error [m or rad]."""
    palm_error_at_close: tuple[float, float]
    """Palm position [m] and rotation [rad] error from the grasp pose when the gripper closed."""
    place_error: float
    """Distance of the object's final centre from the place target [m]."""
    tilt_deg: float
    """Tilt of the object's vertical axis at the end [deg]."""
    carry_tilt_deg: float
    """Largest tilt of the object's vertical axis while it was carried [deg]."""
    object_speed: float
    """Linear speed of the object at the end [m/s]."""
    disallowed_contacts: tuple[str, ...]
    """First disallowed contact of each class: 'class: geom / geom at t s'."""
    displaced_objects: tuple[str, ...]
    """Other objects that moved or tipped: 'name: d m, tilt deg'."""
    final_object_pos: tuple[float, float, float]
    """The object's final centre [m]."""


# --------------------------------------------------------------------------- the scene


def _subtree_bodies(model: mujoco.MjModel, root: int) -> set[int]:
    out = {root}
    for b in range(root + 1, model.nbody):
        if model.body_parentid[b] in out:
            out.add(b)
    return out


def _free_adr(model: mujoco.MjModel, body: int) -> tuple[int, int]:
    j = model.body_jntadr[body]
    return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])


def _hand_root(model: mujoco.MjModel, hand_links: tuple[str, ...]) -> str:
    """The hand link whose subtree holds exactly the hand links (and bodies without geoms):
    the rollout's contact sensors watch that subtree."""
    hand = {model.body(n).id for n in hand_links}
    for root in hand_links:
        subtree = _subtree_bodies(model, model.body(root).id)
        with_geoms = {b for b in subtree if model.body_geomnum[b] > 0}
        if hand <= subtree and with_geoms <= hand:
            return root
    raise SceneError(
        f"the hand links {list(hand_links)} are not one subtree of the robot (the contact "
        "sensors of the simulation watch one subtree)"
    )


def _bottom(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> np.ndarray:
    """The point 1 mm below the lowest point of a body's box geoms, under its origin."""
    low = np.inf
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == body:
            rot = data.geom_xmat[g].reshape(3, 3)
            low = min(low, data.geom_xpos[g][2] - float(np.abs(rot[2]) @ model.geom_size[g]))
    return np.array([*data.xpos[body][:2], low - 1e-3])


def _copy_parameters(src: mujoco.MjModel, dst: mujoco.MjModel) -> None:
    """Copy every array and option of ``src`` into ``dst`` whose shape matches (everything but
    the sensors that ``dst`` has in addition), so that a model recompiled from the scene file
    carries the scene model's (possibly edited) numbers."""
    for name in dir(src):
        if name.startswith("_") or name.startswith("sensor_") or name.startswith("name"):
            continue
        value = getattr(src, name, None)
        if isinstance(value, np.ndarray):
            target = getattr(dst, name)
            if target.shape == value.shape:
                target[...] = value
    for group in ("opt", "stat"):
        src_group, dst_group = getattr(src, group), getattr(dst, group)
        for name in dir(src_group):
            if name.startswith("_"):
                continue
            value = getattr(src_group, name)
            if isinstance(value, np.ndarray):
                getattr(dst_group, name)[...] = value
            elif isinstance(value, int | float):
                with contextlib.suppress(AttributeError, TypeError):
                    setattr(dst_group, name, value)


class Simulator:
    """A scene resolved for simulation once (ids, contact classes, the backends' models)."""

    def __init__(self, scene: Scene, contacts: ContactRules | None = None):
        model = scene.model
        self.scene = scene
        self.model = model
        robot = scene.robot
        self.contacts = resolve_task(scene).contacts if contacts is None else contacts
        self.root = model.body(robot.body_names[0]).id
        self.robot_bodies = _subtree_bodies(model, self.root)
        self.hand_root = _hand_root(model, self.contacts.hand_links)
        self.hand_bodies = _subtree_bodies(model, model.body(self.hand_root).id)
        self.obj = model.body(scene.pick_object).id
        self.obj_qadr, self.obj_vadr = _free_adr(model, self.obj)
        self.others = [n for n in scene.object_names() if n != scene.pick_object]
        self.others_qadr = [_free_adr(model, model.body(n).id)[0] for n in self.others]
        self.q_adr = np.array(
            [model.jnt_qposadr[model.joint(n).id] for n in robot.planning_joint_names]
        )
        data = scene.start_data()
        self.start_data = data
        self.obj_start = data.qpos[self.obj_qadr : self.obj_qadr + 7].copy()
        self.others_start = np.array([data.qpos[a : a + 7] for a in self.others_qadr]).reshape(
            -1, 7
        )
        self.place_target = data.site_xpos[model.site(scene.place_target).id].copy()
        self.up_local = quat_to_mat(self.obj_start[3:]).T @ np.array([0.0, 0.0, 1.0])

        self.pick_support = model.geom(self.contacts.pick_support).id
        self.place_support = model.geom(self.contacts.place_support).id

        # actuators: the 8 planning joints (tracked), the gripper, the rest held
        act_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
        self.act_q = np.array(
            [act_joint[model.joint(n).id] for n in robot.planning_joint_names], dtype=int
        )
        self.act_gripper = act_joint[model.joint("hand_motor_joint").id]
        dof = model.jnt_dofadr[model.actuator_trnid[self.act_q, 0]]
        kp = model.actuator_gainprm[self.act_q, 0]
        self.kp = kp
        self.lead = (-model.actuator_biasprm[self.act_q, 2] + model.dof_damping[dof]) / kp
        self.q_dofadr = np.asarray(dof)
        self.robot_qadr = robot.qpos_addresses(model)
        self.robot_dofadr = np.array(
            [model.jnt_dofadr[model.joint(n).id] for n in robot.joint_names]
        )
        self.ctrl_start = data.ctrl.copy()
        self.interpolated = np.zeros(model.nu, dtype=bool)
        self.interpolated[self.act_q] = True

        # contact classes of every geom pair (the MJX detector's table, the C replay's rule)
        g_body = model.geom_bodyid
        is_robot = np.isin(g_body, list(self.robot_bodies))
        is_hand = np.isin(g_body, list(self.hand_bodies))
        is_obj = g_body == self.obj
        table = np.full((model.ngeom, model.ngeom), _NONE, dtype=np.int32)
        for a in range(model.ngeom):
            for b in range(model.ngeom):
                if (is_hand[a] and is_obj[b]) or (is_hand[b] and is_obj[a]):
                    continue
                if is_robot[a] or is_robot[b]:
                    table[a, b] = 0
                elif is_obj[a] or is_obj[b]:
                    other = b if is_obj[a] else a
                    table[a, b] = (
                        2 if other == self.pick_support else 3 if other == self.place_support else 1
                    )
        self.category = table
        self._model_c = None
        self._mjx = None

    def substeps_for(self, rate: float) -> int:
        sub = 1.0 / (rate * self.model.opt.timestep)
        if abs(sub - round(sub)) > 1e-6 or round(sub) < 1:
            raise ConfigurationError(
                f"the control period 1/{rate:g} s must be a whole number of physics steps "
                f"({self.model.opt.timestep:g} s)"
            )
        return round(sub)

    # ----------------------------------------------------------------------- controls

    def tick_controls(self, ex: Execution) -> np.ndarray:
        """(B, N, nu) actuator commands at the ticks: each tracked joint's target is its
        reference plus the velocity feed-forward (``lead * qd_ref``) plus the torque
        feed-forward of the reference motion over the servo's stiffness
        (``feedforward / kp``), as a position servo with an effort feed-forward does."""
        ctrl = np.broadcast_to(self.ctrl_start, (*ex.gripper.shape, self.model.nu)).copy()
        ctrl[..., self.act_q] = (
            np.asarray(ex.q_ref)
            + self.lead * np.asarray(ex.qd_ref)
            + self.feedforward(ex) / self.kp
        )
        ctrl[..., self.act_gripper] = np.asarray(ex.gripper)
        return ctrl

    def feedforward(self, ex: Execution) -> np.ndarray:
        """(B, N, 8) torques [N m or N] that the reference motion needs at the planning joints:
        inverse dynamics (``mj_inverse``) of the robot at the reference positions, velocities
        and accelerations, the held object's mass on the palm from the closing tick on (the
        links' own weight is compensated by the model's ``gravcomp``, the object's is not: the
        feed-forward carries it, as a controller that knows its payload does)."""
        q = np.asarray(ex.q_ref, dtype=float)
        qd = np.asarray(ex.qd_ref, dtype=float)
        qdd = np.gradient(qd, 1.0 / ex.rate, axis=1) if q.shape[1] > 1 else np.zeros_like(qd)
        robot = self.scene.robot
        zero = np.asarray(joint_values(robot, jnp.zeros(robot.num_q)))
        pos = np.asarray(joint_values(robot, jnp.asarray(q)))
        vel = np.asarray(joint_values(robot, jnp.asarray(qd))) - zero  # the couplings are linear
        acc = np.asarray(joint_values(robot, jnp.asarray(qdd))) - zero
        out = np.zeros_like(q)
        free = self._inverse_model()
        for b in range(q.shape[0]):
            close = int(np.asarray(ex.close_tick)[b])
            loaded = self._payload_model(
                np.asarray(ex.palm_pick_pos)[b], np.asarray(ex.palm_pick_rot)[b]
            )
            for model, ticks in ((free, range(0, min(close, q.shape[1]))),
                                 (loaded, range(max(close, 0), q.shape[1]))):  # fmt: skip
                data = mujoco.MjData(model)
                data.qpos[:] = self.start_data.qpos
                for k in ticks:
                    data.qpos[self.robot_qadr] = pos[b, k]
                    data.qvel[:] = 0.0
                    data.qvel[self.robot_dofadr] = vel[b, k]
                    data.qacc[:] = 0.0
                    data.qacc[self.robot_dofadr] = acc[b, k]
                    mujoco.mj_inverse(model, data)
                    out[b, k] = data.qfrc_inverse[self.q_dofadr]
        return out

    def _inverse_model(self) -> mujoco.MjModel:
        """The scene model for the inverse dynamics of the reference: contacts off (the
        reference motion's own forces, not those of a hand inside the object it closes on)."""
        model = copy.deepcopy(self.model)
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        return model

    def _payload_model(self, palm_pos: np.ndarray, palm_rot: np.ndarray) -> mujoco.MjModel:
        """``_inverse_model`` with the pick object's mass added to the palm (the object held as
        at the grasp pose ``palm_pos``, ``palm_rot``), the palm's gravity compensation kept to
        its own weight."""
        model = self._inverse_model()
        palm, obj = self.model.body("hand_palm_link").id, self.obj
        m_palm, m_obj = float(model.body_mass[palm]), float(model.body_mass[obj])
        obj_pos = self.start_data.xipos[obj]
        com_obj = palm_rot.T @ (obj_pos - palm_pos)  # the object's centre of mass, palm frame
        com = (m_palm * model.body_ipos[palm] + m_obj * com_obj) / (m_palm + m_obj)
        model.body_ipos[palm] = com
        model.body_mass[palm] = m_palm + m_obj
        model.body_gravcomp[palm] = float(model.body_gravcomp[palm]) * m_palm / (m_palm + m_obj)
        return model

    def step_controls(self, tick_ctrl: np.ndarray, sub: int) -> np.ndarray:
        """(B, N * sub, nu) commands at the physics steps: tracked joints interpolated between
        ticks, the others held."""
        nxt = np.concatenate([tick_ctrl[:, 1:], tick_ctrl[:, -1:]], axis=1)
        frac = (np.arange(sub) / sub)[None, None, :, None]
        interp = tick_ctrl[:, :, None] + frac * (nxt - tick_ctrl)[:, :, None]
        held = np.broadcast_to(tick_ctrl[:, :, None], interp.shape)
        out = np.where(self.interpolated, interp, held)
        return out.reshape(tick_ctrl.shape[0], -1, self.model.nu)

    # ----------------------------------------------------------------------- C backend

    @property
    def model_c(self) -> mujoco.MjModel:
        """The scene model with six contact sensors (found counts) appended."""
        if self._model_c is None:
            self._model_c = self._build_sensor_model()
        return self._model_c

    def _build_sensor_model(self) -> mujoco.MjModel:
        model = self.model
        spec = mujoco.MjSpec.from_file(str(self.scene.path))
        root = model.body(self.root).name
        hand = self.hand_root
        obj = model.body(self.obj).name
        ps, pl = model.geom(self.pick_support).name, model.geom(self.place_support).name
        xbody, body, geom = (
            mujoco.mjtObj.mjOBJ_XBODY,
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_GEOM,
        )
        none = mujoco.mjtObj.mjOBJ_UNKNOWN
        for objtype, objname, reftype, refname in (
            (xbody, root, none, ""),  # every robot contact
            (xbody, hand, body, obj),  # hand with object
            (body, obj, none, ""),  # every object contact
            (body, obj, xbody, root),  # object with the robot
            (body, obj, geom, ps),  # object with its pick support
            (body, obj, geom, pl),  # object with the place support
        ):
            s = spec.add_sensor()
            s.type = mujoco.mjtSensor.mjSENS_CONTACT
            s.objtype, s.objname = objtype, objname
            if reftype != none:
                s.reftype, s.refname = reftype, refname
            s.intprm[:3] = [1, 0, 1]  # data: found; reduce: none; num 1
        compiled = spec.compile()
        for n in ("nq", "nv", "nu", "ngeom", "nbody", "neq"):
            if getattr(compiled, n) != getattr(model, n):
                raise SceneError(
                    f"the scene file {self.scene.path} no longer compiles to the scene's model "
                    f"({n}: {getattr(compiled, n)} vs {getattr(model, n)})"
                )
        if compiled.nsensordata != model.nsensordata + 6:
            raise SceneError("could not add the contact sensors to the scene model")
        _copy_parameters(model, compiled)
        self.sensor_offset = model.nsensordata
        return compiled

    def _c_categories(self, sensors: np.ndarray, t: np.ndarray, ex: Execution) -> np.ndarray:
        """(G, N, 4) disallowed-contact flags from the six counts at each tick."""
        s = sensors[..., self.sensor_offset : self.sensor_offset + 6]
        robot = s[..., 0] - s[..., 1] > 0.5
        scene = s[..., 2] - s[..., 3] - s[..., 4] - s[..., 5] > 0.5
        pick = (s[..., 4] > 0.5) & (t[None] > np.asarray(ex.pick_support_until)[:, None])
        place = (s[..., 5] > 0.5) & (t[None] < np.asarray(ex.place_support_from)[:, None])
        return np.stack([robot, scene, pick, place], axis=-1)

    def start_state(self) -> np.ndarray:
        """The scene's start as a full physics state of ``model_c`` (``mj_getState``), the
        rollouts' initial state; its positions at ``qpos_offset``."""
        state = np.empty(mujoco.mj_stateSize(self.model_c, _FULL))
        mujoco.mj_getState(self.model_c, self.start_data, state, _FULL)
        return state

    @property
    def qpos_offset(self) -> int:
        """Where a full physics state holds its positions (after the time)."""
        return mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME)

    def deepest_contacts(self, data: mujoco.MjData, state: np.ndarray) -> np.ndarray:
        """(4, 2) geom pair of the deepest contact of each class in a state."""
        model = self.model_c
        mujoco.mj_setState(model, data, state, _FULL)
        mujoco.mj_forward(model, data)
        out = np.full((len(CATEGORIES), 2), -1, dtype=np.int64)
        depth = np.full(len(CATEGORIES), np.inf)
        for c in data.contact[: data.ncon]:
            cat = self.category[c.geom1, c.geom2]
            if cat < _NONE and c.dist < depth[cat]:
                depth[cat] = c.dist
                out[cat] = (c.geom1, c.geom2)
        return out

    def rollout_c(
        self, ex: Execution, nthread: int | None = None, memory_mb: float = 256
    ) -> Summary:
        from mujoco import rollout as mj_rollout

        model = self.model_c
        sub = self.substeps_for(ex.rate)
        num_ticks = ex.num_ticks
        nstep = num_ticks * sub
        state0 = self.start_state()
        nstate = state0.size
        qpos_off = self.qpos_offset
        nthread = (os.cpu_count() or 1) if nthread is None else nthread
        per_candidate = nstep * (nstate + model.nsensordata + model.nu) * 8
        group = int(max(1, min(ex.num_candidates, memory_mb * 2**20 // per_candidate)))
        tick_ctrl = self.tick_controls(ex)
        t = np.arange(num_ticks) / ex.rate
        ntot = ex.num_candidates
        out = {
            "tracking_error": np.zeros((ntot, 8)),
            "q_close": np.zeros((ntot, 8)),
            "object_qpos": np.zeros((ntot, 7)),
            "object_qvel": np.zeros((ntot, 6)),
            "others_qpos": np.zeros((ntot, len(self.others), 7)),
            "carry_up_z": np.ones(ntot),
            "first_contact_tick": np.full((ntot, len(CATEGORIES)), -1, dtype=np.int64),
            "contact_geoms": np.full((ntot, len(CATEGORIES), 2), -1, dtype=np.int64),
            "finite": np.zeros(ntot, dtype=bool),
        }
        datas = [mujoco.MjData(model) for _ in range(max(1, nthread))]
        start = time.perf_counter()
        with mj_rollout.Rollout(nthread=nthread) as runner:
            for lo in range(0, ntot, group):
                idx = np.arange(lo, min(ntot, lo + group))
                g = len(idx)
                ctrl = np.ascontiguousarray(self.step_controls(tick_ctrl[idx], sub))
                state = np.empty((g, nstep, nstate))
                sensors = np.empty((g, nstep, model.nsensordata))
                runner.rollout(
                    model,
                    datas,
                    np.repeat(state0[None], g, axis=0),
                    ctrl,
                    initial_warmstart=np.zeros((g, model.nv)),
                    state=state,
                    sensordata=sensors,
                )
                self._summarise_c(
                    ex[idx], idx, state, sensors, state0, qpos_off, sub, t, out, datas[0]
                )
                del state, sensors, ctrl
        wall = time.perf_counter() - start
        return Summary(backend="c", wall_time_s=wall, steps=ntot * nstep, **out)

    def _summarise_c(self, ex, idx, state, sensors, state0, qpos_off, sub, t, out, data) -> None:
        nq = self.model.nq
        # state at tick k (time k / rate): the start, then the state after step k * sub - 1
        at_ticks = np.concatenate(
            [np.broadcast_to(state0, (len(idx), 1, state0.size)), state[:, sub - 1 :: sub]], axis=1
        )
        qpos = at_ticks[..., qpos_off : qpos_off + nq]
        q = qpos[:, :-1][..., self.q_adr]  # ticks 0..N-1
        k = np.arange(q.shape[1])
        err = np.abs(q - np.asarray(ex.q_ref))
        err = np.where((k[None] <= np.asarray(ex.end_tick)[:, None])[..., None], err, 0.0)
        out["tracking_error"][idx] = err.max(axis=1)
        close = np.clip(np.asarray(ex.close_tick), 0, q.shape[1] - 1)
        out["q_close"][idx] = q[np.arange(len(idx)), close]
        final = state[:, -1]
        fq = final[:, qpos_off : qpos_off + nq]
        fv = final[:, qpos_off + nq : qpos_off + nq + self.model.nv]
        out["object_qpos"][idx] = fq[:, self.obj_qadr : self.obj_qadr + 7]
        out["object_qvel"][idx] = fv[:, self.obj_vadr : self.obj_vadr + 6]
        for i, a in enumerate(self.others_qadr):
            out["others_qpos"][idx, i] = fq[:, a : a + 7]
        out["finite"][idx] = np.all(np.isfinite(state[:, :, qpos_off:]), axis=(1, 2))
        quats = qpos[:, :-1, self.obj_qadr + 3 : self.obj_qadr + 7]
        up_z = _up_z(quats, self.up_local)
        carried = (k[None] >= np.asarray(ex.close_tick)[:, None]) & (
            k[None] <= np.asarray(ex.end_tick)[:, None]
        )
        out["carry_up_z"][idx] = np.min(np.where(carried, up_z, 1.0), axis=1)
        # contacts at the ticks: the sensors of step k * sub are those of the state at k / rate
        flags = self._c_categories(sensors[:, ::sub], t, ex)
        flags &= (k[None] <= np.asarray(ex.end_tick)[:, None])[..., None] | (
            np.arange(len(CATEGORIES)) < 2
        )
        any_flag = flags.any(axis=1)
        first = np.where(any_flag, flags.argmax(axis=1), -1)
        out["first_contact_tick"][idx] = first
        for row, i in enumerate(idx):
            for tick in sorted({int(x) for x in first[row] if x >= 0}):
                pairs = self.deepest_contacts(data, at_ticks[row, tick])
                for c in range(len(CATEGORIES)):
                    if first[row, c] == tick:
                        out["contact_geoms"][i, c] = pairs[c]

    # ----------------------------------------------------------------------- MJX backend

    def _mjx_models(self):
        if self._mjx is None:
            with contextlib.redirect_stdout(io.StringIO()):
                from mujoco import mjx
            physics = copy.deepcopy(self.model)
            contype = np.zeros(self.model.ngeom, dtype=np.int32)
            conaffinity = np.zeros(self.model.ngeom, dtype=np.int32)
            g_body = self.model.geom_bodyid
            others = {self.model.body(n).id for n in self.others}
            collidable = (self.model.geom_contype != 0) | (self.model.geom_conaffinity != 0)
            for g in range(self.model.ngeom):
                if not collidable[g]:
                    continue
                if g_body[g] in self.hand_bodies:
                    contype[g] = 1
                elif g_body[g] == self.obj:
                    contype[g], conaffinity[g] = 2, 1
                elif g_body[g] in others:
                    contype[g] = 4
            conaffinity[self.pick_support] |= 2 | 4
            conaffinity[self.place_support] |= 2
            obstacles = self.scene.obstacles()
            for n in self.others:  # whatever the other objects stand on
                b = self.model.body(n).id
                below = support_below(obstacles, _bottom(self.model, self.start_data, b), n)
                conaffinity[self.model.geom(below).id] |= 4
            physics.geom_contype[:] = contype
            physics.geom_conaffinity[:] = conaffinity
            # the detector only measures distances: one condim, so that MJX compiles each pair of
            # geom types once (it groups collision functions by condim)
            detector = copy.deepcopy(self.model)
            detector.geom_condim[:] = 3
            self._mjx = (
                mjx,
                mjx.put_model(physics, impl="jax"),
                mjx.put_model(detector, impl="jax"),
            )
        return self._mjx

    def rollout_mjx(self, ex: Execution) -> Summary:
        mjx, m_phys, m_det = self._mjx_models()
        sub = self.substeps_for(ex.rate)
        d0 = self.start_data
        dtype = jnp.zeros(()).dtype
        init = mjx.make_data(m_phys, impl="jax").replace(
            qpos=jnp.asarray(d0.qpos, dtype),
            qvel=jnp.asarray(d0.qvel, dtype),
            ctrl=jnp.asarray(d0.ctrl, dtype),
        )
        det = mjx.make_data(m_det, impl="jax")
        consts = _MjxConstants(
            q_adr=jnp.asarray(self.q_adr),
            obj_qadr=self.obj_qadr,
            obj_vadr=self.obj_vadr,
            others_qadr=tuple(self.others_qadr),
            category=jnp.asarray(self.category),
            interpolated=jnp.asarray(self.interpolated),
            up_local=jnp.asarray(self.up_local),
            substeps=sub,
        )
        tick_ctrl = jnp.asarray(self.tick_controls(ex), dtype)
        inputs = (
            tick_ctrl,
            jnp.asarray(ex.q_ref, dtype),
            jnp.asarray(ex.close_tick, jnp.int32),
            jnp.asarray(ex.end_tick, jnp.int32),
            jnp.asarray(ex.pick_support_until, dtype),
            jnp.asarray(ex.place_support_from, dtype),
        )
        start = time.perf_counter()
        result = _mjx_batch(m_phys, m_det, init, det, consts, jnp.asarray(ex.rate, dtype), *inputs)
        result = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(result))
        wall = time.perf_counter() - start
        return Summary(
            backend="mjx",
            wall_time_s=wall,
            steps=ex.num_candidates * ex.num_ticks * sub,
            **result,
        )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _MjxConstants:
    q_adr: jax.Array
    category: jax.Array
    interpolated: jax.Array
    up_local: jax.Array
    obj_qadr: int = dataclasses.field(metadata={"static": True})
    obj_vadr: int = dataclasses.field(metadata={"static": True})
    others_qadr: tuple[int, ...] = dataclasses.field(metadata={"static": True})
    substeps: int = dataclasses.field(metadata={"static": True})


def _mjx_one(m_phys, m_det, init, det, c: _MjxConstants, rate, tick_ctrl, q_ref, close_tick,
             end_tick, pick_until, place_from):  # fmt: skip
    """One candidate's execution in MJX (a scan over ticks)."""
    from mujoco import mjx

    num_ticks = tick_ctrl.shape[0]
    next_ctrl = jnp.concatenate([tick_ctrl[1:], tick_ctrl[-1:]])
    ncat = len(CATEGORIES)

    def tick(carry, xs):
        d, track, q_close, first, pairs, up_min = carry
        k, ctrl, ctrl_next, ref = xs
        t = k / rate
        # contacts and tracking at the start of the tick (time k / rate)
        dd = mjx.collision(m_det, mjx.kinematics(m_det, det.replace(qpos=d.qpos)))
        contact = dd._impl.contact
        geom = contact.geom
        cat = c.category[geom[:, 0], geom[:, 1]]
        hit = contact.dist < 0
        flags = []
        for i in range(ncat):
            flags.append(hit & (cat == i))
        flags = jnp.stack(flags)  # (4, ncon)
        window = jnp.array([True, True, t > pick_until, t < place_from])
        active = (k <= end_tick) | (jnp.arange(ncat) < 2)
        flagged = jnp.any(flags, axis=1) & window & active
        deepest = jnp.argmin(jnp.where(flags, contact.dist[None], jnp.inf), axis=1)
        new = flagged & (first < 0)
        first = jnp.where(new, k.astype(first.dtype), first)
        pairs = jnp.where(new[:, None], geom[deepest].astype(pairs.dtype), pairs)
        q = d.qpos[c.q_adr]
        err = jnp.where(k <= end_tick, jnp.abs(q - ref), 0.0)
        track = jnp.maximum(track, err)
        q_close = jnp.where(k == close_tick, q, q_close)
        up_z = _up_z(d.qpos[c.obj_qadr + 3 : c.obj_qadr + 7], c.up_local, jnp)
        up_min = jnp.where((k >= close_tick) & (k <= end_tick), jnp.minimum(up_min, up_z), up_min)

        def substep(state):
            j, d = state
            frac = j / c.substeps
            u = jnp.where(c.interpolated, ctrl + frac * (ctrl_next - ctrl), ctrl)
            return j + 1, mjx.step(m_phys, d.replace(ctrl=u))

        # a while loop, not fori_loop: XLA unrolls the short fixed loop (2x the compile time)
        _, d = jax.lax.while_loop(lambda s: s[0] < c.substeps, substep, (jnp.int32(0), d))
        return (d, track, q_close, first, pairs, up_min), None

    dtype = init.qpos.dtype
    carry = (
        init,
        jnp.zeros(c.q_adr.shape, dtype),
        jnp.zeros(c.q_adr.shape, dtype),
        jnp.full((ncat,), -1, jnp.int32),
        jnp.full((ncat, 2), -1, jnp.int32),
        jnp.ones((), dtype),
    )
    ks = jnp.arange(num_ticks)
    (d, track, q_close, first, pairs, up_min), _ = jax.lax.scan(
        tick, carry, (ks, tick_ctrl, next_ctrl, q_ref)
    )
    others = [d.qpos[a : a + 7] for a in c.others_qadr]
    return {
        "tracking_error": track,
        "q_close": q_close,
        "object_qpos": d.qpos[c.obj_qadr : c.obj_qadr + 7],
        "object_qvel": d.qvel[c.obj_vadr : c.obj_vadr + 6],
        "others_qpos": jnp.stack(others) if others else jnp.zeros((0, 7), dtype),
        "carry_up_z": up_min,
        "first_contact_tick": first,
        "contact_geoms": pairs,
        "finite": jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)),
    }


@jax.jit
def _mjx_batch(m_phys, m_det, init, det, consts, rate, *inputs):
    return jax.vmap(functools.partial(_mjx_one, m_phys, m_det, init, det, consts, rate))(*inputs)


# --------------------------------------------------------------------------- verdicts


def _up_z(quat, up_local, xp=np):
    """Vertical component of ``R(quat) @ up_local`` for (..., 4) quaternions (w, x, y, z), not
    normalised (MuJoCo keeps free-joint quaternions unit)."""
    w, x, y, z = (quat[..., i] for i in range(4))
    row = xp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return row @ up_local


def _tilt_deg(quat: np.ndarray, quat_start: np.ndarray) -> float:
    """Angle between the object's start-vertical axis and the vertical, at ``quat``."""
    up_local = quat_to_mat(quat_start).T @ np.array([0.0, 0.0, 1.0])
    up = quat_to_mat(quat) @ up_local
    return float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))


def _rotation_angle(r: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def judge(
    sim: Simulator, ex: Execution, summary: Summary, tolerances: Tolerances | None = None
) -> list[Verdict]:
    """Turn a backend's measurements into one verdict per candidate."""
    tol = tolerances or Tolerances()
    model = sim.model
    robot = sim.scene.robot
    pos, rot = frame_pose(robot, jnp.asarray(summary.q_close), PALM_FRAME)
    pos, rot = np.asarray(pos), np.asarray(rot)
    verdicts = []
    for i in range(ex.num_candidates):
        reasons = []
        if not bool(np.asarray(ex.ok)[i]):
            reasons.append("the timing failed (non-finite duration)")
        if not summary.finite[i]:
            reasons.append("the simulation diverged")
        track = float(summary.tracking_error[i].max())  # reported; the outcomes are judged
        palm_p = float(np.linalg.norm(pos[i] - np.asarray(ex.palm_pick_pos)[i]))
        palm_r = _rotation_angle(np.asarray(ex.palm_pick_rot)[i].T @ rot[i])
        if palm_p > tol.palm_position or palm_r > tol.palm_rotation:
            reasons.append(
                f"palm {palm_p * 1e3:.1f} mm, {palm_r:.3f} rad from the grasp pose when the "
                "gripper closed"
            )
        contacts = []
        for c, name in enumerate(CATEGORIES):
            k = int(summary.first_contact_tick[i, c])
            if k < 0:
                continue
            g1, g2 = (int(x) for x in summary.contact_geoms[i, c])
            pair = f"{model.geom(g1).name or g1} / {model.geom(g2).name or g2}" if g1 >= 0 else "?"
            contacts.append(f"{name}: {pair} at {k / ex.rate:.2f} s")
        if contacts:
            reasons.append("disallowed contact " + "; ".join(contacts))
        obj = summary.object_qpos[i]
        place_err = float(np.linalg.norm(obj[:3] - sim.place_target))
        tilt = _tilt_deg(obj[3:], sim.obj_start[3:])
        speed = float(np.linalg.norm(summary.object_qvel[i, :3]))
        spin = float(np.linalg.norm(summary.object_qvel[i, 3:]))
        if place_err > tol.place_position:
            reasons.append(f"object {place_err * 100:.1f} cm from the place target")
        if tilt > tol.tilt_deg:
            reasons.append(f"object tilted {tilt:.1f} deg")
        carry_tilt = float(np.degrees(np.arccos(np.clip(summary.carry_up_z[i], -1.0, 1.0))))
        if carry_tilt > tol.carry_tilt_deg:
            reasons.append(f"object tilted {carry_tilt:.1f} deg while carried")
        if speed > tol.rest_speed or spin > tol.rest_angular_speed:
            reasons.append(f"object not at rest ({speed:.3f} m/s, {spin:.2f} rad/s)")
        displaced = []
        for k, name in enumerate(sim.others):
            q, q0 = summary.others_qpos[i, k], sim.others_start[k]
            moved = float(np.linalg.norm(q[:3] - q0[:3]))
            tipped = _tilt_deg(q[3:], q0[3:])
            if moved > tol.displacement or tipped > tol.tilt_deg:
                displaced.append(f"{name}: {moved:.3f} m, {tipped:.1f} deg")
        if displaced:
            reasons.append("other objects moved: " + "; ".join(displaced))
        verdicts.append(
            Verdict(
                executable=not reasons,
                reasons=tuple(reasons),
                execution_time_s=float(ex.execution_time[i]),
                tracking_error=track,
                palm_error_at_close=(palm_p, palm_r),
                place_error=place_err,
                tilt_deg=tilt,
                carry_tilt_deg=carry_tilt,
                object_speed=speed,
                disallowed_contacts=tuple(contacts),
                displaced_objects=tuple(displaced),
                final_object_pos=tuple(float(x) for x in obj[:3]),
            )
        )
    return verdicts


_SIMULATORS: dict[tuple[int, ContactRules | None], tuple[Scene, Simulator]] = {}


def simulator(scene: Scene, contacts: ContactRules | None = None) -> Simulator:
    """The (cached) ``Simulator`` of a scene under a contact rule (default: the scene's own)."""
    key = (id(scene), contacts)
    entry = _SIMULATORS.get(key)
    if entry is None or entry[0] is not scene:
        entry = (scene, Simulator(scene, contacts))
        _SIMULATORS[key] = entry
    return entry[1]


DEFAULT_BACKEND = "c"
"""The rollout backend ``plan()`` uses unless told otherwise, on every device: the fastest
measured at the candidate counts it simulates (at most ``ExecutionConfig.candidates`` plus one).
On an H100 machine (``scripts/bench_rollout.py --device gpu --backends c mjx --sizes 8 64``,
``results/bench_rollout_gpu_small.json``) the C backend on its 16 cores ran 53k physics steps/s
at 8 candidates and 86k at 64, MJX on the GPU 2.5k and 13k; MJX reaches 91k-181k only at
1,024-8,192 candidates (``results/bench_rollout_gpu_h200.log``)."""


def default_backend() -> str:
    """The backend of a call that names none (``DEFAULT_BACKEND``)."""
    return DEFAULT_BACKEND


def parallel_width(backend: str | None = None, nthread: int | None = None) -> int | None:
    """How many candidates a backend simulates side by side: the C backend one per thread
    (``nthread``, default every CPU, as ``run``), MJX and Warp a whole batch in one call (None)."""
    backend = default_backend() if backend is None else choose("backend", backend, BACKENDS)
    if backend == "c":
        return max(1, (os.cpu_count() or 1) if nthread is None else nthread)
    return None


def run(
    scene: Scene | Simulator,
    executions: Execution,
    backend: str | None = None,
    *,
    nthread: int | None = None,
    memory_mb: float = 256,
) -> Summary:
    """Simulate a batch of executions and return what was measured (see ``Summary``)."""
    sim = scene if isinstance(scene, Simulator) else simulator(scene)
    backend = default_backend() if backend is None else choose("backend", backend, BACKENDS)
    if backend == "c":
        return sim.rollout_c(executions, nthread=nthread, memory_mb=memory_mb)
    if backend == "warp":
        from .rollout_warp import rollout_warp

        return Summary(**rollout_warp(sim, executions))
    return sim.rollout_mjx(executions)


def simulate(
    scene: Scene | Simulator,
    executions: Execution,
    backend: str | None = None,
    *,
    tolerances: Tolerances | None = None,
    nthread: int | None = None,
    memory_mb: float = 256,
) -> list[Verdict]:
    """Simulate a batch of executions and judge each (one ``Verdict`` per candidate).

    Args:
        scene: the scene (or its ``Simulator``, to reuse the resolved models).
        executions: timed executions (``jaxplan.execution.build_executions``).
        backend: ``c`` (``mujoco.rollout``, the default: ``DEFAULT_BACKEND``), ``mjx`` or
            ``warp`` (MuJoCo Warp).
        tolerances: what executable allows (default ``Tolerances()``).
        nthread: C backend threads (default: every CPU).
        memory_mb: C backend: candidates are simulated in groups whose recorded states fit this.
    """
    sim = scene if isinstance(scene, Simulator) else simulator(scene)
    summary = run(sim, executions, backend, nthread=nthread, memory_mb=memory_mb)
    return judge(sim, executions, summary, tolerances)


def fastest_executable(verdicts: list[Verdict]) -> int | None:
    """Index of the executable candidate that completes soonest, or None."""
    times = [v.execution_time_s if v.executable else np.inf for v in verdicts]
    best = int(np.argmin(times)) if times else None
    return best if best is not None and np.isfinite(times[best]) else None


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Planned candidates, timed, simulated and judged."""

    executions: Execution
    verdicts: list[Verdict]
    summary: Summary
    best: int | None
    """The fastest executable candidate (index into the batch), or None."""


def evaluate(
    scene: Scene | Simulator,
    waypoints: np.ndarray,
    *,
    mode: str,
    pick_waypoint: int,
    place_waypoint: int | None = None,
    grasp_speed: float | np.ndarray = GRASP_SPEED,
    dwell_s: float = CLOSE_TIME_S,
    limits=None,
    palm_pick_pose: tuple[np.ndarray, np.ndarray] | None = None,
    backend: str | None = None,
    tolerances: Tolerances | None = None,
    nthread: int | None = None,
    contacts: ContactRules | None = None,
    monotone: bool = False,
) -> Evaluation:
    """Time-parameterise planned waypoints (B, K + 1, 8), simulate every candidate and pick the
    fastest executable one (what ``plan()`` needs; see ``build_executions`` for the arguments,
    ``monotone`` among them; ``contacts``: the task's contact rule, default the scene's own)."""
    sim = scene if isinstance(scene, Simulator) else simulator(scene, contacts)
    ex = build_executions(
        sim.scene.robot,
        waypoints,
        mode=mode,
        pick_waypoint=pick_waypoint,
        place_waypoint=place_waypoint,
        limits=limits,
        grasp_speed=grasp_speed,
        dwell_s=dwell_s,
        palm_pick_pose=palm_pick_pose,
        monotone=monotone,
    )
    summary = run(sim, ex, backend, nthread=nthread)
    verdicts = judge(sim, ex, summary, tolerances)
    return Evaluation(ex, verdicts, summary, fastest_executable(verdicts))
