"""Simulated depth sensing: the HSR head camera's depth image with a structured-light noise model,
turned into a world-frame point cloud through the robot's kinematics.

The simulator side casts one ray per pixel with ``mujoco.mj_multiRay`` (no OpenGL, so it runs on
headless CI machines) from the head camera of a copy of the scene in which the robot's own geoms
are moved to a geom group the rays skip. Depth is the z-depth along the optical axis, as a
structured-light sensor (the HSR's Xtion) reports it, NaN where there is no return.

The noise model (``NoiseModel``) follows Nguyen, Izadi and Lovell, "Modeling Kinect sensor noise
for improved 3D reconstruction and tracking" (3DIMPVT 2012): axial noise
``sigma_z = 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2 + 0.1 mm m^0.5 / sqrt(z) * theta^2 / (pi/2 - theta)^2``
(growing with the square of the distance, and near grazing incidence ``theta``) and lateral noise
of 0.8 pixel of the 640 x 480 sensor. Pixels get no return beyond a grazing incidence of
80 deg, in the occlusion shadow behind a depth discontinuity (the far side of an edge), outside
the sensor's 0.35-4 m range and, at random, with a probability of 1 %. Every draw comes from one
seed, so a frame is reproducible.

The perception side (``depth_to_points``) knows only the depth image, the camera's intrinsics and
the robot's joint values: the camera pose comes from ``jaxplan.kinematics`` (forward kinematics of
the head), not from the simulator.

Frames: MuJoCo camera convention (the camera looks along its -z, +y up, +x right); world frame
of the scene. Units: metres, radians.
"""

from __future__ import annotations

import copy
import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np

from .errors import ConfigurationError, FrameNotFoundError, SceneError
from .kinematics import Robot, forward_kinematics, joint_values
from .scene import Scene

ROBOT_GEOM_GROUP = 5
"""Geom group the robot's geoms are moved to in the sensing model, so that rays skip them."""
_RAY_GROUPS = np.array([1, 1, 1, 1, 1, 0], dtype=np.uint8)
"""Geom groups the rays see (every group but ``ROBOT_GEOM_GROUP``)."""
NATIVE_FOCAL_PX = 525.0
"""Focal length of the real 640 x 480 structured-light sensor [px] (lateral noise is quoted in its
pixels)."""


@dataclasses.dataclass(frozen=True)
class NoiseModel:
    """Depth noise and dropouts of a structured-light sensor (Nguyen et al. 2012 for Kinect v1)."""

    axial_base: float = 0.0012
    """Constant part of the axial (depth) standard deviation [m]."""
    axial_quadratic: float = 0.0019
    """Coefficient of ``(z - axial_offset)^2`` in the axial standard deviation [1/m]."""
    axial_offset: float = 0.4
    """Distance at which the quadratic term vanishes [m]."""
    axial_angle: float = 0.0001
    """Coefficient of ``theta^2 / (pi/2 - theta)^2 / sqrt(z)`` in the axial deviation [m^1.5]."""
    lateral_px: float = 0.8
    """Lateral standard deviation in pixels of the native sensor (``NATIVE_FOCAL_PX``)."""
    max_incidence_deg: float = 80.0
    """No return where the angle between the ray and the surface normal exceeds this [deg]."""
    edge_jump: float = 0.02
    """A pixel with a neighbour nearer by more than this is in an occlusion shadow: no return [m]."""
    random_dropout: float = 0.01
    """Probability that any other pixel has no return."""
    min_range: float = 0.35
    """Nearest measurable depth [m]."""
    max_range: float = 4.0
    """Farthest measurable depth [m]."""

    def axial_sigma(self, z: np.ndarray, incidence: np.ndarray) -> np.ndarray:
        """Axial standard deviation [m] at z-depth ``z`` [m] and incidence angle [rad]."""
        angle = np.minimum(incidence, np.deg2rad(89.0))
        return (
            self.axial_base
            + self.axial_quadratic * (z - self.axial_offset) ** 2
            + self.axial_angle / np.sqrt(z) * angle**2 / (np.pi / 2 - angle) ** 2
        )


NOISELESS = NoiseModel(
    axial_base=0.0,
    axial_quadratic=0.0,
    axial_angle=0.0,
    lateral_px=0.0,
    max_incidence_deg=90.0,
    edge_jump=np.inf,
    random_dropout=0.0,
    min_range=0.0,
    max_range=np.inf,
)
"""The exact depth of every ray that hits something (for tests and ground truth)."""


@dataclasses.dataclass(frozen=True)
class DepthCamera:
    """A pinhole depth camera of the robot: which MuJoCo camera and at what resolution."""

    name: str = "head_rgbd"
    """MuJoCo camera (fixed to a robot body)."""
    width: int = 320
    """Image width [px]."""
    height: int = 240
    """Image height [px]."""

    def intrinsics(self, model: mujoco.MjModel) -> Intrinsics:
        """Focal length and principal point at this resolution, from the camera's vertical
        field of view in the model."""
        cam = _camera_id(model, self.name)
        if self.width < 2 or self.height < 2:
            raise ConfigurationError(
                f"depth image must be at least 2 x 2 pixels; got {self.width} x {self.height}"
            )
        fovy = np.deg2rad(float(model.cam_fovy[cam]))
        focal = 0.5 * self.height / np.tan(0.5 * fovy)
        return Intrinsics(
            width=self.width, height=self.height, focal=focal, cx=self.width / 2, cy=self.height / 2
        )


@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (square pixels, no distortion)."""

    width: int
    height: int
    focal: float
    """Focal length [px]."""
    cx: float
    """Principal point, column [px]."""
    cy: float
    """Principal point, row [px]."""

    def ray_directions(self) -> np.ndarray:
        """(H, W, 3) direction of each pixel's centre in the camera frame, scaled to z = -1, so
        that the point at z-depth d is ``d * direction``."""
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        return np.stack(
            [(u - self.cx) / self.focal, -(v - self.cy) / self.focal, -np.ones_like(u)], axis=-1
        )


@dataclasses.dataclass(frozen=True)
class View:
    """Where the robot looks from for one frame: head pan and tilt, and the torso lift."""

    name: str
    """What the view is of (for reports)."""
    head_pan: float
    """``head_pan_joint`` [rad] (positive: to the robot's left)."""
    head_tilt: float
    """``head_tilt_joint`` [rad] (negative: down)."""
    arm_lift: float = 0.0
    """``arm_lift_joint`` [m]; the torso (and the head on it) rises by half of it."""


TABLE_VIEWS = (
    View("table_right", head_pan=-0.35, head_tilt=-0.85, arm_lift=0.69),
    View("table_left", head_pan=0.35, head_tilt=-0.85, arm_lift=0.69),
)
"""Two frames that together see the whole table in front of the robot, torso raised so that the
objects are seen steeply from above (fewer occlusions, top faces seen less obliquely)."""
SHELF_VIEW = View("shelf", head_pan=1.3, head_tilt=-0.3, arm_lift=0.69)
"""A frame of the shelf at the robot's left, torso raised so that the top rack is seen from above."""
DEFAULT_VIEWS = (*TABLE_VIEWS, SHELF_VIEW)


@dataclasses.dataclass(frozen=True)
class CameraMount:
    """Where a camera sits on the robot: its body and fixed offset (robot knowledge, from the
    robot's model)."""

    body: str
    """Robot body the camera is fixed to."""
    pos: np.ndarray
    """(3,) camera position in the body frame [m]."""
    rot: np.ndarray
    """(3, 3) camera orientation in the body frame (MuJoCo camera axes as columns)."""

    @classmethod
    def from_model(cls, model: mujoco.MjModel, camera: str) -> CameraMount:
        cam = _camera_id(model, camera)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.cam_quat[cam])
        body = model.body(int(model.cam_bodyid[cam])).name
        return cls(body=body, pos=np.array(model.cam_pos[cam]), rot=rot.reshape(3, 3))


@dataclasses.dataclass(frozen=True)
class DepthFrame:
    """One depth image and the robot state it was taken in: all that perception may use."""

    view: View
    depth: np.ndarray
    """(H, W) z-depth along the optical axis [m]; NaN where there is no return."""
    intrinsics: Intrinsics
    mount: CameraMount
    q: np.ndarray
    """(8,) planning joints of the robot while the frame was taken."""
    aux: np.ndarray
    """Auxiliary joints (``robot.aux_joint_names``) while the frame was taken."""


@dataclasses.dataclass(frozen=True)
class RayHits:
    """Ground truth of one frame from the simulator (for noise, tests and evaluation)."""

    depth: np.ndarray
    """(H, W) exact z-depth [m]; NaN where the ray hits nothing."""
    normal: np.ndarray
    """(H, W, 3) unit surface normal at the hit, world frame."""
    geom: np.ndarray
    """(H, W) id of the geom hit, -1 for none."""
    incidence: np.ndarray
    """(H, W) angle between the ray and the surface normal [rad] (NaN for no hit)."""
    camera_pos: np.ndarray
    """(3,) camera position in the world, from the simulator [m]."""
    camera_rot: np.ndarray
    """(3, 3) camera orientation in the world, from the simulator (columns: camera axes)."""


# --------------------------------------------------------------------------- simulator side


def sensing_model(scene: Scene) -> mujoco.MjModel:
    """A copy of the scene's model in which the robot's geoms are in ``ROBOT_GEOM_GROUP``, which
    the depth rays skip (the robot does not see itself)."""
    model = copy.deepcopy(scene.model)
    robot_bodies = {model.body(b).id for b in scene.robot.body_names}
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) in robot_bodies:
            model.geom_group[g] = ROBOT_GEOM_GROUP
    return model


def view_joints(scene: Scene, view: View, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planning joints ``q`` (8,) and auxiliary joints of the robot in ``qpos`` with the view's
    head and torso settings applied."""
    robot, model = scene.robot, scene.model
    for name, value in (("head_pan_joint", view.head_pan), ("head_tilt_joint", view.head_tilt)):
        if name not in robot.aux_joint_names:
            raise SceneError(f"the robot has no {name}; auxiliary joints: {robot.aux_joint_names}")
        lo, hi = model.jnt_range[model.joint(name).id]
        if not lo <= value <= hi:
            raise ConfigurationError(f"view {view.name!r}: {name} {value} outside [{lo}, {hi}]")
    q = np.array([qpos[model.jnt_qposadr[model.joint(n).id]] for n in robot.planning_joint_names])
    aux = np.array([qpos[model.jnt_qposadr[model.joint(n).id]] for n in robot.aux_joint_names])
    lift = robot.planning_joint_names.index("arm_lift_joint")
    lo, hi = model.jnt_range[model.joint("arm_lift_joint").id]
    if not lo <= view.arm_lift <= hi:
        raise ConfigurationError(
            f"view {view.name!r}: arm_lift {view.arm_lift} outside [{lo}, {hi}]"
        )
    q[lift] = view.arm_lift
    aux[robot.aux_joint_names.index("head_pan_joint")] = view.head_pan
    aux[robot.aux_joint_names.index("head_tilt_joint")] = view.head_tilt
    return q, aux


def cast_rays(
    sensing: mujoco.MjModel,
    scene: Scene,
    camera: DepthCamera,
    q: np.ndarray,
    aux: np.ndarray,
    qpos: np.ndarray,
    jitter: np.ndarray | None = None,
) -> RayHits:
    """Exact ray hits of every pixel with the robot at ``(q, aux)`` and the rest of the scene as
    in ``qpos`` (the simulator's ground truth). ``sensing`` comes from ``sensing_model``.
    ``jitter`` (H, W, 2) moves each pixel's ray sideways (x/z, y/z in the camera frame): the
    sensor's lateral noise, a depth reported at a pixel that belongs to a nearby ray."""
    intr = camera.intrinsics(sensing)
    data = mujoco.MjData(sensing)
    data.qpos[:] = qpos
    data.qpos[scene.robot.qpos_addresses(sensing)] = np.asarray(
        joint_values(scene.robot, jnp.asarray(q), jnp.asarray(aux))
    )
    mujoco.mj_forward(sensing, data)
    cam = _camera_id(sensing, camera.name)
    origin = data.cam_xpos[cam].copy()
    rot = data.cam_xmat[cam].reshape(3, 3).copy()
    directions = intr.ray_directions()
    if jitter is not None:
        directions = directions.copy()
        directions[..., :2] += jitter
    directions = directions.reshape(-1, 3) @ rot.T
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    count = len(unit)
    geom = np.zeros(count, dtype=np.int32)
    dist = np.zeros(count)
    normal = np.zeros(3 * count)
    mujoco.mj_multiRay(
        sensing, data, origin, unit.reshape(-1), _RAY_GROUPS, 1, -1, geom, dist, normal, count, 1e3
    )
    hit = geom >= 0
    normal = normal.reshape(count, 3)
    # z-depth: distance along the ray times the cosine to the optical axis (-z of the camera)
    depth = np.where(hit, dist * (unit @ -rot[:, 2]), np.nan)
    cos_incidence = np.abs(np.sum(normal * unit, axis=1))
    incidence = np.where(hit, np.arccos(np.clip(cos_incidence, 0.0, 1.0)), np.nan)
    shape = (intr.height, intr.width)
    return RayHits(
        depth=depth.reshape(shape),
        normal=normal.reshape(*shape, 3),
        geom=geom.reshape(shape),
        incidence=incidence.reshape(shape),
        camera_pos=origin,
        camera_rot=rot,
    )


def add_noise(hits: RayHits, noise: NoiseModel, rng: np.random.Generator) -> np.ndarray:
    """The depth image a sensor would return for these exact hits: noisy z-depth [m] with NaN
    at dropouts (grazing, occlusion shadows, out of range, random); see ``NoiseModel``."""
    z = hits.depth
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z) & (z >= noise.min_range) & (z <= noise.max_range)
        valid &= hits.incidence <= np.deg2rad(noise.max_incidence_deg)
    valid &= ~occlusion_shadow(z, noise.edge_jump)
    valid &= rng.random(z.shape) >= noise.random_dropout
    sigma = noise.axial_sigma(np.where(valid, z, 1.0), np.where(valid, hits.incidence, 0.0))
    noisy = z + sigma * rng.standard_normal(z.shape)
    return np.where(valid & (noisy > 0), noisy, np.nan)


def lateral_jitter(
    shape: tuple[int, int], noise: NoiseModel, rng: np.random.Generator
) -> np.ndarray:
    """(H, W, 2) lateral displacement of each pixel's ray, in units of z-depth (x/z, y/z)."""
    return noise.lateral_px / NATIVE_FOCAL_PX * rng.standard_normal((*shape, 2))


def occlusion_shadow(z: np.ndarray, jump: float) -> np.ndarray:
    """Pixels with a 4-neighbour nearer by more than ``jump`` (the far side of a depth edge);
    pixels next to a ray that hits nothing count as edges too."""
    if not np.isfinite(jump):
        return np.zeros(z.shape, dtype=bool)
    far = np.where(np.isfinite(z), z, np.inf)
    padded = np.pad(far, 1, mode="edge")
    shadow = np.zeros(z.shape, dtype=bool)
    h, w = z.shape
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        neighbour = padded[dy : dy + h, dx : dx + w]
        shadow |= neighbour < far - jump
    return shadow & np.isfinite(z)


def sense(
    scene: Scene,
    seed: int = 0,
    *,
    views: tuple[View, ...] = DEFAULT_VIEWS,
    noise: NoiseModel | None = None,
    camera: DepthCamera | None = None,
    qpos: np.ndarray | None = None,
    sensing: mujoco.MjModel | None = None,
) -> tuple[DepthFrame, ...]:
    """Depth frames of the scene from ``views`` (the robot turns its head and raises its torso in
    a copy of the state; the scene is not changed). ``qpos`` is the state sensed (default: the
    scene's start state); ``noise`` defaults to ``NoiseModel()`` (pass ``NOISELESS`` for exact
    depth); every frame is reproducible from ``seed``."""
    noise = NoiseModel() if noise is None else noise
    camera = DepthCamera() if camera is None else camera
    qpos = scene.qpos_start if qpos is None else np.asarray(qpos, dtype=np.float64)
    if not views:
        raise ConfigurationError("at least one view is needed")
    sensing = sensing_model(scene) if sensing is None else sensing
    rng = np.random.default_rng(seed)
    mount = CameraMount.from_model(sensing, camera.name)
    frames = []
    for view in views:
        q, aux = view_joints(scene, view, qpos)
        intr = camera.intrinsics(sensing)
        jitter = lateral_jitter((intr.height, intr.width), noise, rng)
        hits = cast_rays(sensing, scene, camera, q, aux, qpos, jitter)
        depth = add_noise(hits, noise, rng)
        frames.append(
            DepthFrame(view=view, depth=depth, intrinsics=intr, mount=mount, q=q, aux=aux)
        )
    return tuple(frames)


# --------------------------------------------------------------------------- perception side


def camera_pose(
    robot: Robot, mount: CameraMount, q: np.ndarray, aux: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) and rotation (3, 3) of a robot-mounted camera, from the robot's forward
    kinematics at ``(q, aux)`` and the camera's fixed offset on its body."""
    if mount.body not in robot.body_names:
        raise SceneError(f"camera body {mount.body!r} is not part of the robot")
    pos, rot = forward_kinematics(robot, jnp.asarray(q), jnp.asarray(aux))
    i = robot.body_names.index(mount.body)
    body_pos, body_rot = np.asarray(pos[i]), np.asarray(rot[i])
    return body_pos + body_rot @ mount.pos, body_rot @ mount.rot


def depth_to_points(
    depth: np.ndarray, intrinsics: Intrinsics, camera_pos: np.ndarray, camera_rot: np.ndarray
) -> np.ndarray:
    """World points (N, 3) [m] of the valid (finite, positive) pixels of a z-depth image taken by
    a camera at ``camera_pos`` (3,) with orientation ``camera_rot`` (3, 3), row-major order."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ConfigurationError(
            f"depth image has shape {depth.shape}; the camera gives "
            f"({intrinsics.height}, {intrinsics.width})"
        )
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth > 0)
    local = depth[valid][:, None] * intrinsics.ray_directions()[valid]
    return camera_pos + local @ camera_rot.T


def _camera_id(model: mujoco.MjModel, name: str) -> int:
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if cam < 0:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        raise FrameNotFoundError("camera", name, [n or "<unnamed>" for n in names])
    return cam
