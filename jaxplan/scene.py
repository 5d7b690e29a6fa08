"""Pick-and-place scenes: an MJCF file that includes the robot, loaded once on the host.

A scene names its pick object and place target in MJCF ``<custom>`` text fields::

    <custom>
      <text name="pick_object" data="juice_box"/>      <!-- a body with a free joint -->
      <text name="place_target" data="place_target"/>  <!-- a site: the object's centre after the place -->
    </custom>

and holds the robot's start configuration as the keyframe ``start`` (``qpos0`` if there is none).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np

from .assets import PLANNING_JOINTS, default_scene_xml
from .collision import Obstacles, RobotSpheres, SphereSet, obstacles_from_model
from .errors import FrameNotFoundError, SceneError
from .kinematics import Robot
from .spheres import body_primitives, fit_spheres

START_KEY = "start"
_OBJECT_SPHERES: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
"""Sphere fits of objects by shape (fitting is deterministic)."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """A loaded scene: the compiled model, the robot in it and its collision spheres, the task's
    names and the start state."""

    path: Path
    """The scene's MJCF file."""
    model: mujoco.MjModel
    """The compiled model (robot, furniture, objects)."""
    robot: Robot
    """Kinematics of the robot, auxiliary joints at their start values."""
    spheres: RobotSpheres
    """The robot's collision spheres (``models/hsr/spheres.json``)."""
    pick_object: str
    """Name of the body to pick (it has a free joint)."""
    place_target: str
    """Name of the site where the pick object's centre should end up."""
    qpos_start: np.ndarray
    """Full ``qpos`` of the start state (robot and objects), shape (nq,)."""

    @property
    def q_start(self) -> np.ndarray:
        """Start configuration of the planning joints, shape (8,)."""
        adr = [
            self.model.jnt_qposadr[self.model.joint(n).id] for n in self.robot.planning_joint_names
        ]
        return self.qpos_start[adr].copy()

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of a body in the start state."""
        data = self.start_data()
        body = _lookup(self.model, mujoco.mjtObj.mjOBJ_BODY, "body", name)
        return data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy()

    def site_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of a site in the start state."""
        data = self.start_data()
        site = _lookup(self.model, mujoco.mjtObj.mjOBJ_SITE, "site", name)
        return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()

    def start_data(self) -> mujoco.MjData:
        """A fresh ``MjData`` at the start state, ``mj_forward`` applied."""
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.qpos_start
        if self.model.nkey and _has_key(self.model, START_KEY):
            key = self.model.key(START_KEY)
            data.ctrl[:] = key.ctrl
        mujoco.mj_forward(self.model, data)
        return data

    def obstacles(self) -> Obstacles:
        """Every collidable geom that is not part of the robot (furniture, objects, floor) at the
        start state, in the planner's obstacle pytree."""
        return obstacles_from_model(
            self.model, self.start_data(), exclude_bodies=self.robot.body_names
        )

    def object_spheres(self, name: str, max_protrusion: float = 0.02) -> SphereSet:
        """Spheres covering a body's collision geoms, in the body frame (for carrying it)."""
        body = _lookup(self.model, mujoco.mjtObj.mjOBJ_BODY, "body", name)
        prims = body_primitives(self.model, body)
        if not prims:
            raise SceneError(f"body {name!r} has no collision geometry")
        key = (
            float(max_protrusion),
            tuple(
                np.concatenate([p.half, [p.radius], p.pos, p.rot.ravel()]).tobytes() for p in prims
            ),
        )
        if key not in _OBJECT_SPHERES:  # fitting takes ~0.5 s; the same shape gives the same fit
            fit = fit_spheres(
                prims, max_protrusion=max_protrusion, sample_spacing=0.005, grid_spacing=0.005
            )
            _OBJECT_SPHERES[key] = (fit.centers, fit.radii)
        centers, radii = _OBJECT_SPHERES[key]
        return SphereSet(center=jnp.asarray(centers), radius=jnp.asarray(radii))

    def object_names(self) -> tuple[str, ...]:
        """Bodies that carry a free joint (the movable objects)."""
        names = []
        for j in range(self.model.njnt):
            if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                names.append(self.model.body(self.model.jnt_bodyid[j]).name)
        return tuple(names)


def _has_key(model: mujoco.MjModel, name: str) -> bool:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, name) >= 0


def _names(model: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) or f"<unnamed {i}>" for i in range(count)]


def _lookup(model: mujoco.MjModel, obj: mujoco.mjtObj, kind: str, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        count = {mujoco.mjtObj.mjOBJ_BODY: model.nbody, mujoco.mjtObj.mjOBJ_SITE: model.nsite}[obj]
        raise FrameNotFoundError(kind, name, _names(model, obj, count))
    return i


def _custom_text(model: mujoco.MjModel, name: str) -> str | None:
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, name)
    if i < 0:
        return None
    adr, size = model.text_adr[i], model.text_size[i]
    return bytes(model.text_data[adr : adr + size - 1]).decode()


def load_scene(
    path: str | Path | None = None,
    *,
    pick_object: str | None = None,
    place_target: str | None = None,
) -> Scene:
    """Load a scene file (default: the built-in one). ``pick_object`` / ``place_target`` override
    the names the file gives in ``<custom>``."""
    path = Path(default_scene_xml() if path is None else path)
    if not path.is_file():
        raise SceneError(f"scene file {str(path)!r} does not exist")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:  # MuJoCo's compiler errors
        raise SceneError(f"scene file {str(path)!r} could not be loaded: {err}") from err

    joints = _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt)
    missing = [n for n in PLANNING_JOINTS if n not in joints]
    if missing:
        raise SceneError(
            f"scene {str(path)!r} has no robot: joints {', '.join(missing)} are missing"
        )

    pick_object = pick_object or _custom_text(model, "pick_object")
    place_target = place_target or _custom_text(model, "place_target")
    if pick_object is None or place_target is None:
        raise SceneError(
            f"scene {str(path)!r} must name its pick object and place target: add "
            '<custom><text name="pick_object" data="BODY"/><text name="place_target" data="SITE"/>'
            "</custom> or pass pick_object= and place_target="
        )
    body = _lookup(model, mujoco.mjtObj.mjOBJ_BODY, "pick object body", pick_object)
    _lookup(model, mujoco.mjtObj.mjOBJ_SITE, "place target site", place_target)
    if not any(
        model.jnt_bodyid[j] == body and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
        for j in range(model.njnt)
    ):
        raise SceneError(f"pick object {pick_object!r} has no free joint, so it cannot be picked")

    qpos_start = np.array(model.key(START_KEY).qpos if _has_key(model, START_KEY) else model.qpos0)
    robot = robot_from_model(model, qpos_start)
    return Scene(
        path=path.resolve(),
        model=model,
        robot=robot,
        spheres=RobotSpheres.from_file(robot),
        pick_object=pick_object,
        place_target=place_target,
        qpos_start=qpos_start,
    )


def robot_from_model(model: mujoco.MjModel, qpos: np.ndarray) -> Robot:
    """The planning robot of a model (the robot alone or a scene that includes it): the
    subtree of the body that carries the first planning joint, its other joints at ``qpos``."""
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, PLANNING_JOINTS[0])
    if base < 0:
        raise FrameNotFoundError(
            "planning joint", PLANNING_JOINTS[0], [model.joint(j).name for j in range(model.njnt)]
        )
    root = model.body(model.jnt_bodyid[base]).name
    return Robot.from_model(model, root_body=root, qpos=qpos)


def default_scene() -> Scene:
    """The built-in scene of the paper: HSR, a table with groceries, a shelf."""
    return load_scene()
