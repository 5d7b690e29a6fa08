"""Forward kinematics and Jacobians against independent oracles: MuJoCo's own kinematics,
pytorch-kinematics on the separately written URDF, Toyota's check values, finite differences."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import random_configurations

import jaxplan
from jaxplan.cli import HSR_CHECK_VALUES


def _mujoco_state(scene, q, aux=None):
    """MjData after mj_kinematics at planning configuration q (couplings set as the model's
    equality constraints define them, read directly from the model's eq_data)."""
    model, robot = scene.model, scene.robot
    data = mujoco.MjData(model)
    data.qpos[:] = scene.qpos_start
    for name, value in zip(robot.planning_joint_names, q, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = value
    if aux is not None:
        for name, value in zip(robot.aux_joint_names, aux, strict=True):
            data.qpos[model.joint(name).qposadr[0]] = value
    for e in range(model.neq):
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT:
            j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
            x = data.qpos[model.jnt_qposadr[j2]] - model.qpos0[model.jnt_qposadr[j2]]
            value = model.qpos0[model.jnt_qposadr[j1]] + np.polyval(model.eq_data[e, 4::-1], x)
            data.qpos[model.jnt_qposadr[j1]] = value
    mujoco.mj_kinematics(model, data)
    return data


def test_fk_matches_mj_kinematics_on_1000_configurations(scene, robot):
    qs = random_configurations(robot, 1000, seed=1)
    rng = np.random.default_rng(2)
    aux_lo = np.array([scene.model.joint(n).range[0] for n in robot.aux_joint_names])
    aux_hi = np.array([scene.model.joint(n).range[1] for n in robot.aux_joint_names])
    auxes = rng.uniform(aux_lo, aux_hi, size=(1000, len(aux_lo)))
    positions, rotations = jaxplan.forward_kinematics(robot, qs, auxes)
    assert positions.dtype == jnp.float64
    bodies = [scene.model.body(n).id for n in robot.body_names]
    sites = [scene.model.site(n).id for n in robot.site_names]
    worst_pos = worst_rot = 0.0
    for i in range(0, 1000):
        data = _mujoco_state(scene, qs[i], auxes[i])
        worst_pos = max(worst_pos, np.abs(positions[i] - data.xpos[bodies]).max())
        worst_rot = max(worst_rot, np.abs(rotations[i] - data.xmat[bodies].reshape(-1, 3, 3)).max())
        if i % 100 == 0:  # sites too, on a subset
            for name, site in zip(robot.site_names, sites, strict=True):
                p, r = jaxplan.frame_pose(robot, qs[i], name, auxes[i])
                assert np.abs(p - data.site_xpos[site]).max() < 1e-9
                assert np.abs(r - data.site_xmat[site].reshape(3, 3)).max() < 1e-9
    assert worst_pos < 1e-9, worst_pos
    assert worst_rot < 1e-9, worst_rot


def _pk_chain():
    pk = pytest.importorskip("pytorch_kinematics")
    return pk.build_chain_from_urdf(jaxplan.hsr_urdf().read_bytes())


def test_fk_matches_pytorch_kinematics_on_the_urdf(robot):
    import torch

    chain = _pk_chain()
    names = chain.get_joint_parameter_names()
    qs = random_configurations(robot, 500, seed=3)
    theta = np.zeros((len(qs), len(names)))
    for k, name in enumerate(robot.planning_joint_names):
        theta[:, names.index(name)] = qs[:, k]
    for name, value in zip(robot.aux_joint_names, np.asarray(robot.aux_default), strict=True):
        theta[:, names.index(name)] = value  # gripper and head at the scene's start values
    # pytorch-kinematics ignores <mimic>: the URDF's torso mimic is applied here, by its definition.
    theta[:, names.index("torso_lift_joint")] = 0.5 * theta[:, names.index("arm_lift_joint")]
    with torch.no_grad():
        frames = chain.forward_kinematics(torch.tensor(theta, dtype=torch.float32))
    positions, rotations = jaxplan.forward_kinematics(robot, qs)
    checked = 0
    for b, name in enumerate(robot.body_names):
        if name not in frames:
            continue  # the MJCF's finger pads and the gripper's dummy link have no URDF twin
        matrix = frames[name].get_matrix().numpy().astype(np.float64)
        assert np.abs(matrix[:, :3, 3] - np.asarray(positions[:, b])).max() < 1e-5, name
        assert np.abs(matrix[:, :3, :3] - np.asarray(rotations[:, b])).max() < 1e-5, name
        checked += 1
    assert checked >= 11  # base, arm chain, palm, torso, head, camera


@pytest.mark.parametrize(("label", "values", "want_pos", "want_z"), HSR_CHECK_VALUES)
def test_toyota_check_values(robot, label, values, want_pos, want_z):
    q = np.array([values.get(n, 0.0) for n in robot.planning_joint_names])
    pos, rot = jaxplan.frame_pose(robot, q, "hand_palm_link")
    np.testing.assert_allclose(pos, want_pos, atol=1e-4)
    np.testing.assert_allclose(rot[:, 2], want_z, atol=1e-4)


@pytest.mark.parametrize(("lift", "torso_z"), [(0.0, 0.752), (0.69, 1.097)])
def test_torso_follows_arm_lift(robot, lift, torso_z):
    q = np.zeros(8)
    q[robot.planning_joint_names.index("arm_lift_joint")] = lift
    pos, _ = jaxplan.frame_pose(robot, q, "torso_lift_link")
    assert abs(float(pos[2]) - torso_z) < 1e-4


def test_base_moves_the_palm_in_the_world(robot):
    q = np.zeros(8)
    q[:3] = [1.0, 2.0, np.pi / 2]
    pos, _rot = jaxplan.frame_pose(robot, q, "hand_palm_link")
    np.testing.assert_allclose(pos, [1.0 - 0.078, 2.0 + 0.158, 0.8255], atol=1e-9)


FRAMES = ("hand_palm_link", "hand_palm", "head_rgbd_sensor", "wrist_flex_link")


@pytest.mark.parametrize("frame", FRAMES)
def test_jacobian_against_central_differences(robot, frame):
    qs = random_configurations(robot, 20, seed=4)
    jac = np.asarray(jaxplan.frame_jacobian(robot, qs, frame))
    h = 1e-6
    for i, q in enumerate(qs):
        _pos0, rot0 = (np.asarray(a) for a in jaxplan.frame_pose(robot, q, frame))
        for k in range(robot.num_q):
            step = np.zeros(8)
            step[k] = h
            p_plus, r_plus = (np.asarray(a) for a in jaxplan.frame_pose(robot, q + step, frame))
            p_minus, r_minus = (np.asarray(a) for a in jaxplan.frame_pose(robot, q - step, frame))
            np.testing.assert_allclose(jac[i, :3, k], (p_plus - p_minus) / (2 * h), atol=1e-7)
            omega_hat = (r_plus - r_minus) / (2 * h) @ rot0.T
            omega = [omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0]]
            np.testing.assert_allclose(jac[i, 3:, k], omega, atol=1e-7)


@pytest.mark.parametrize(
    "frame", ["hand_palm", "head_rgbd_sensor", "hand_palm_link", "head_tilt_link"]
)
def test_jacobian_against_mujoco(scene, robot, frame):
    """mj_jacSite / mj_jacBody give the Jacobian over MuJoCo's dofs; the planning Jacobian is that
    times d(qvel)/d(q), i.e. the torso's column folded into arm_lift's with the coupling's 0.5."""
    model = scene.model
    qs = random_configurations(robot, 50, seed=5)
    jac = np.asarray(jaxplan.frame_jacobian(robot, qs, frame))
    is_site = frame in robot.site_names
    dof = {model.joint(n).name: model.joint(n).dofadr[0] for n in robot.joint_names}
    for i, q in enumerate(qs):
        data = _mujoco_state(scene, q)
        mujoco.mj_comPos(model, data)
        jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        if is_site:
            mujoco.mj_jacSite(model, data, jacp, jacr, model.site(frame).id)
        else:
            mujoco.mj_jacBody(model, data, jacp, jacr, model.body(frame).id)
        full = np.vstack([jacp, jacr])
        want = np.stack([full[:, dof[n]] for n in robot.planning_joint_names], axis=1)
        want[:, robot.planning_joint_names.index("arm_lift_joint")] += (
            0.5 * full[:, dof["torso_lift_joint"]]
        )
        np.testing.assert_allclose(jac[i], want, atol=1e-9)


def test_jacfwd_equals_jacrev(robot):
    q = random_configurations(robot, 1, seed=6)[0]

    def palm(qq):
        return jaxplan.frame_pose(robot, qq, "hand_palm_link")[0]

    np.testing.assert_allclose(jax.jacfwd(palm)(q), jax.jacrev(palm)(q), atol=1e-12)


@pytest.mark.parametrize("batch", [(), (5,), (3, 4)])
def test_batch_shapes(robot, batch):
    qs = random_configurations(robot, int(np.prod(batch, dtype=int)), seed=7).reshape(*batch, 8)
    positions, rotations = jaxplan.forward_kinematics(robot, qs)
    nb = len(robot.body_names)
    assert positions.shape == (*batch, nb, 3)
    assert rotations.shape == (*batch, nb, 3, 3)
    pos, rot = jaxplan.frame_pose(robot, qs, "hand_palm")
    assert pos.shape == (*batch, 3) and rot.shape == (*batch, 3, 3)
    assert jaxplan.frame_jacobian(robot, qs, "hand_palm").shape == (*batch, 6, 8)
    flat = qs.reshape(-1, 8)
    for i, q in enumerate(flat):
        p_one, _ = jaxplan.forward_kinematics(robot, q)
        np.testing.assert_allclose(positions.reshape(-1, nb, 3)[i], p_one, atol=1e-12)


def test_works_under_vmap_and_grad(robot):
    qs = jnp.asarray(random_configurations(robot, 4, seed=8))

    def palm_height(q):
        return jaxplan.frame_pose(robot, q, "hand_palm_link")[0][2]

    grads = jax.vmap(jax.grad(palm_height))(qs)
    jac = jaxplan.frame_jacobian(robot, qs, "hand_palm_link")
    np.testing.assert_allclose(grads, jac[:, 2, :], atol=1e-12)


def test_wrong_frame_name_lists_the_valid_ones(robot):
    with pytest.raises(jaxplan.FrameNotFoundError) as info:
        jaxplan.frame_pose(robot, np.zeros(8), "palm")
    message = str(info.value)
    assert "'palm' not found" in message
    assert "hand_palm_link" in message and "head_rgbd_sensor" in message
    with pytest.raises(jaxplan.FrameNotFoundError):
        jaxplan.frame_jacobian(robot, np.zeros(8), "gripper")


@pytest.mark.parametrize("shape", [(7,), (3, 9), ()])
def test_wrong_configuration_length_is_rejected(robot, shape):
    with pytest.raises(jaxplan.ConfigurationError, match="must have 8 entries"):
        jaxplan.forward_kinematics(robot, np.zeros(shape))


def test_wrong_aux_length_is_rejected(robot):
    with pytest.raises(jaxplan.ConfigurationError, match="aux must have 3 entries"):
        jaxplan.forward_kinematics(robot, np.zeros(8), np.zeros(2))


def test_planner_limits_stay_inside_the_models_range_in_float32(scene, robot):
    """A float32 configuration clipped to the planner's limits never leaves MuJoCo's float64
    ``jnt_range`` (rounded to nearest, an upper limit of 3.67 would be 7.6e-8 rad outside)."""
    model = scene.model
    for i, name in enumerate(robot.planning_joint_names):
        j = model.joint(name).id
        if not model.jnt_limited[j]:
            assert np.isinf(robot.q_lower[i]) and np.isinf(robot.q_upper[i])
            continue
        lo, hi = model.jnt_range[j]
        for dtype in (np.float32, np.float64):
            lower, upper = dtype(robot.q_lower[i]), dtype(robot.q_upper[i])
            assert lo <= float(lower) <= lo + 1e-6, name
            assert hi - 1e-6 <= float(upper) <= hi, name
            clipped = np.clip(np.array([lo - 1.0, hi + 1.0], dtype), lower, upper)
            assert lo <= float(clipped[0]) and float(clipped[1]) <= hi, name


def test_rotation_conversions_against_axis_angle():
    """``mat_to_quat`` of Rodrigues' matrix is +-(cos(a/2), sin(a/2) axis) (both are the
    rotation), ``quat_to_mat`` inverts it, and ``yaw_quat`` is the rotation about z."""
    from jaxplan.kinematics import mat_to_quat, quat_to_mat, yaw_quat

    rng = np.random.default_rng(0)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.0, np.pi)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        want = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
        quat = mat_to_quat(rot)
        np.testing.assert_allclose(quat * np.sign(quat @ want), want, atol=1e-12)
        np.testing.assert_allclose(quat_to_mat(mat_to_quat(rot)), rot, atol=1e-12)
        rz = np.array(
            [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
        )
        np.testing.assert_allclose(quat_to_mat(yaw_quat(angle)), rz, atol=1e-12)
