"""Grasp poses (``jaxplan.grasps``) against MuJoCo.

The oracle is a small MuJoCo model: copies of the HSR hand's collision geoms (taken from the
compiled robot model, placed relative to ``hand_palm_link``) on a mocap body, the object's box on a
free body and the scene's table top. The fingers are put where MuJoCo's own physics takes them
with the gripper commanded open. At every grasp's pick pose ``mj_geomDistance`` must show the open
hand clear of the object and the table; with the pads moved in to the object's width both must
touch it, and the contacts MuJoCo generates when they squeeze must span at least half a pad face.
"""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.spatial import ConvexHull, QhullError

import jaxplan
from jaxplan import grasps

GROCERIES = ("juice_box", "cracker_box", "soup_can", "mustard_bottle")
SHAPES = {"plate": (0.01, 0.04, 0.05), "tray": (0.04, 0.04, 0.02)}
"""Boxes standing on the table where the juice box stands: a thin plate (a side grasp along its
thin axis covers half a pad, a top grasp across that axis all of it) and a low tray (no side grasp
keeps the hand off the table; a top grasp goes deeper so that the pad tips stay above it). The
tray is 4 cm tall: at 3 cm even the top grasp would take the planner's finger spheres, which
reach 8 mm past the pads, within the clearance of the table, and no grasp is offered."""
OBJECTS = GROCERIES + tuple(SHAPES)
YAWS = (0.0, 0.6, np.pi / 2, 2.5)
"""Turns of each object about the vertical from its pose in the scene [rad]."""
NO_GRASP = {("cracker_box", 0.0)}
"""Cases without a grasp: the cracker box's wide face towards the robot is too wide for the open
hand, its narrow faces look sideways, and it is too tall for a top grasp to reach its centre."""
CASES = [(name, yaw) for name in OBJECTS for yaw in YAWS if (name, yaw) not in NO_GRASP]
PADS = ("hand_l_pad", "hand_r_pad")
TOL = 1e-4
"""Distance tolerance [m]: the simulated open fingers stop 0.01 mm short of the coupling's value."""
TOUCH = 1e-3
"""Closed pads touch the object: |distance| below this [m]."""
GAP = 1e-5
"""Closed pads stop this short of the object's faces [m]: at exact touch MuJoCo's distance of two
coplanar box faces is degenerate (it returned 8 mm with coincident witness points)."""
SQUEEZE = 5e-4
"""How far each pad is pressed into the object for MuJoCo's contact patch [m]."""
MIN_PATCH = 8e-4
"""Each pad's contact patch on the object [m^2]: at least half the HSR pad's 40 x 40 mm face."""


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def hsr() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(jaxplan.hsr_xml()))


@pytest.fixture(scope="module")
def hand_parts(hsr) -> list[dict]:
    """The hand's collision geoms (the ``wrist_roll_link`` subtree) in the palm frame, fingers at
    zero slide, each with its finger's slide joint and axis (palm frame) if it has one."""
    data = mujoco.MjData(hsr)
    mujoco.mj_kinematics(hsr, data)
    palm, root = hsr.body("hand_palm_link").id, hsr.body("wrist_roll_link").id
    rot, pos = data.xmat[palm].reshape(3, 3), data.xpos[palm]
    parts = []
    for g in range(hsr.ngeom):
        b = chain = int(hsr.geom_bodyid[g])
        while chain not in (0, root):
            chain = int(hsr.body_parentid[chain])
        if chain != root:
            continue
        joints = range(hsr.body_jntadr[b], hsr.body_jntadr[b] + hsr.body_jntnum[b])
        slides = [j for j in joints if hsr.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE]
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, (rot.T @ data.geom_xmat[g].reshape(3, 3)).ravel())
        parts.append(
            {
                "name": hsr.geom(g).name,
                "type": mujoco.mjtGeom(hsr.geom_type[g]),
                "size": hsr.geom_size[g].copy(),
                "pos": rot.T @ (data.geom_xpos[g] - pos),
                "quat": quat,
                "joint": hsr.joint(slides[0]).name if slides else None,
                "axis": rot.T @ data.xaxis[slides[0]] if slides else None,
            }
        )
    names = {p["name"] for p in parts}
    assert {"wrist_roll", "palm", "hand_l_finger", "hand_r_finger", *PADS} <= names
    return parts


def simulated_slides(hsr, limit: int) -> dict[str, float]:
    """Finger slides after MuJoCo's physics drives the gripper to a joint limit (0 lower, 1 upper):
    the pads follow through the model's own couplings."""
    data = mujoco.MjData(hsr)
    motor = hsr.joint("hand_motor_joint")
    data.qpos[motor.qposadr] = motor.range[limit]
    data.ctrl[hsr.actuator("hand_motor_joint").id] = motor.range[limit]
    for _ in range(500):
        mujoco.mj_step(hsr, data)
    return {
        hsr.joint(j).name: float(data.qpos[hsr.jnt_qposadr[j]])
        for j in range(hsr.njnt)
        if hsr.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and "finger" in hsr.joint(j).name
    }


@pytest.fixture(scope="module")
def open_slides(hsr) -> dict[str, float]:
    slides = simulated_slides(hsr, 1)
    assert len(slides) == 2
    return slides


def inner_face(part: dict) -> float:
    """Distance of a pad's face towards the other pad from the palm's y = 0 plane at zero slide."""
    return abs(part["pos"][1]) - part["size"][1]


def pad_separation(hand_parts, slides) -> float:
    pads = [p for p in hand_parts if p["name"] in PADS]
    return sum(inner_face(p) + slides[p["joint"]] for p in pads)


@pytest.fixture(scope="module")
def scene():
    model = mujoco.MjModel.from_xml_path(str(jaxplan.default_scene_xml()))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("start").id)
    mujoco.mj_forward(model, data)
    site = model.site("place_target").id
    table = model.geom("table_top").id
    return {
        "model": model,
        "data": data,
        "robot_xy": data.qpos[:2].copy(),
        "place": (data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()),
        "table": (
            data.geom_xpos[table].copy(),
            data.geom_xmat[table].reshape(3, 3).copy(),
            model.geom_size[table].copy(),
        ),
    }


def object_pose(scene, name: str, yaw: float):
    """Centre, orientation and half extents of an object, turned by ``yaw`` about the vertical."""
    model, data = scene["model"], scene["data"]
    if name in SHAPES:
        half = np.array(SHAPES[name])
        table_pos, _, table_half = scene["table"]
        juice = data.geom_xpos[model.geom("juice_box").id]
        pos = np.array([juice[0], juice[1], table_pos[2] + table_half[2] + half[2]])
        return pos, rot_z(yaw), half
    g = model.geom(name).id
    return (
        data.geom_xpos[g].copy(),
        rot_z(yaw) @ data.geom_xmat[g].reshape(3, 3),
        model.geom_size[g],
    )


def candidates(scene, name: str, yaw: float) -> list:
    pos, rot, half = object_pose(scene, name, yaw)
    return grasps.grasp_candidates(pos, rot, half, scene["robot_xy"], *scene["place"])


class Oracle:
    """The hand's geoms on a mocap body, the object's box on a free body, the table top."""

    def __init__(self, hand_parts, half, table):
        spec = mujoco.MjSpec()
        hand = spec.worldbody.add_body(name="hand", mocap=True)
        for p in hand_parts:
            hand.add_geom(
                name=p["name"], type=p["type"], size=p["size"], pos=p["pos"], quat=p["quat"]
            )
        body = spec.worldbody.add_body(name="object")
        body.add_freejoint()
        body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_BOX, size=half)
        table_quat = np.empty(4)
        mujoco.mju_mat2Quat(table_quat, table[1].ravel())
        spec.worldbody.add_geom(
            name="table",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=table[2],
            pos=table[0],
            quat=table_quat,
        )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.parts = hand_parts
        self.ids = {p["name"]: self.model.geom(p["name"]).id for p in hand_parts}

    def pose(self, palm_pos, palm_rot, slides, object_pos, object_rot) -> None:
        for p in self.parts:
            travel = slides[p["joint"]] * p["axis"] if p["joint"] else 0.0
            self.model.geom_pos[self.ids[p["name"]]] = p["pos"] + travel
        self.data.mocap_pos[0] = palm_pos
        mujoco.mju_mat2Quat(self.data.mocap_quat[0], np.asarray(palm_rot, float).ravel())
        self.data.qpos[:3] = object_pos
        mujoco.mju_mat2Quat(self.data.qpos[3:7], np.asarray(object_rot, float).ravel())
        mujoco.mj_forward(self.model, self.data)

    def distance(self, part: str, other: str = "object") -> float:
        other_id = self.model.geom(other).id
        return mujoco.mj_geomDistance(self.model, self.data, self.ids[part], other_id, 1.0, None)

    def distances(self, other: str = "object") -> dict[str, float]:
        return {name: self.distance(name, other) for name in self.ids}

    def patch_area(self, part: str, palm_rot) -> float:
        """Area of the convex hull of MuJoCo's contacts between a geom and the object, in the plane
        of the palm's x and z axes (the pad faces)."""
        g, obj = self.ids[part], self.model.geom("object").id
        points = [
            c.pos @ np.asarray(palm_rot)[:, [0, 2]]
            for c in self.data.contact[: self.data.ncon]
            if {int(c.geom1), int(c.geom2)} == {g, obj}
        ]
        if len(points) < 3:
            return 0.0
        try:
            return float(ConvexHull(np.array(points)).volume)
        except QhullError:  # collinear
            return 0.0


@pytest.fixture(scope="module")
def oracles(hand_parts, scene):
    return {
        name: Oracle(hand_parts, object_pose(scene, name, 0.0)[2], scene["table"])
        for name in OBJECTS
    }


@pytest.mark.parametrize(("name", "yaw"), CASES)
def test_open_hand_clears_the_object_and_the_table(name, yaw, scene, oracles, open_slides):
    """(a) At each pick pose, the open hand is at least the clearance from the object and the
    table (``MIN_CLEARANCE`` only where the object's centre sits at the deepest place inside
    the pads), and the palm's distance to the object is the grasp's standoff."""
    oracle, (pos, rot, _) = oracles[name], object_pose(scene, name, yaw)
    found = candidates(scene, name, yaw)
    deepest = grasps.default_hand().pad_depth[1] - grasps.PAD_TIP_MARGIN
    for g in found:
        assert g.depth <= deepest + TOL, g.label
        near = grasps.MIN_CLEARANCE if g.depth > deepest - TOL else grasps.CLEARANCE
        oracle.pose(g.pick_pos, g.pick_rot, open_slides, pos, rot)
        to_object, to_table = oracle.distances(), oracle.distances("table")
        assert min(to_object.values()) >= near - TOL, (g.label, to_object)
        assert min(to_table.values()) >= near - TOL, (g.label, to_table)
        palm = min(to_object["palm"], to_object["wrist_roll"])
        assert palm == pytest.approx(g.standoff, abs=TOL), g.label
    assert len({g.label for g in found}) == len(found)


@pytest.mark.parametrize(("name", "yaw"), CASES)
def test_closed_pads_touch_both_sides(name, yaw, scene, oracles, hand_parts, open_slides):
    """(b) The object is centred between the open pads; closed to its width (as measured by
    MuJoCo, plus ``GAP``) both pads touch it and nothing else does; squeezed, each pad's contact patch is at
    least ``MIN_PATCH`` and matches the grasp's coverage."""
    oracle, (pos, rot, _) = oracles[name], object_pose(scene, name, yaw)
    pads = {p["name"]: p for p in hand_parts if p["name"] in PADS}
    pad_area = min(4 * p["size"][0] * p["size"][2] for p in pads.values())
    opened = pad_separation(hand_parts, open_slides)

    def closed_to(separation: float) -> dict[str, float]:
        return {pads[pad]["joint"]: separation / 2 - inner_face(pads[pad]) for pad in PADS}

    found = candidates(scene, name, yaw)
    for g in found:
        oracle.pose(g.pick_pos, g.pick_rot, open_slides, pos, rot)
        gaps = [oracle.distance(pad) for pad in PADS]
        assert gaps[0] == pytest.approx(gaps[1], abs=TOL), g.label
        width = opened - sum(gaps)

        oracle.pose(g.pick_pos, g.pick_rot, closed_to(width + 2 * GAP), pos, rot)
        touching = oracle.distances()
        for pad in PADS:
            assert abs(touching[pad]) <= TOUCH, (g.label, pad, touching[pad])
            assert touching[pad] == pytest.approx(GAP, abs=TOL), (g.label, pad)
        assert min(d for part, d in touching.items() if part not in PADS) > TOUCH, g.label
        oracle.pose(g.pick_pos, g.pick_rot, closed_to(width - 2 * SQUEEZE), pos, rot)
        patches = [oracle.patch_area(pad, g.pick_rot) for pad in PADS]
        assert min(patches) >= MIN_PATCH - 1e-9, (g.label, patches)
        assert g.finger_width == pytest.approx(width, abs=TOL)
        for patch in patches:
            assert patch / pad_area == pytest.approx(g.coverage, abs=0.02), g.label
    assert np.all(np.diff([g.coverage for g in found]) <= 1e-9)  # best covered first


@pytest.mark.parametrize(("name", "yaw"), CASES)
def test_pre_grasp_is_clearer_than_the_pick(name, yaw, scene, oracles, open_slides):
    """(c) The pre-grasp pose, backed off along the approach, is farther from the object."""
    oracle, (pos, rot, _) = oracles[name], object_pose(scene, name, yaw)
    for g in candidates(scene, name, yaw):
        oracle.pose(g.pick_pos, g.pick_rot, open_slides, pos, rot)
        at_pick = min(oracle.distances().values())
        oracle.pose(g.pre_pick_pos, g.pick_rot, open_slides, pos, rot)
        at_pre = min(oracle.distances().values())
        assert at_pre > at_pick + 0.01, (g.label, at_pick, at_pre)
        assert min(oracle.distances("table").values()) >= grasps.CLEARANCE - TOL
        back = g.pick_pos - g.pre_pick_pos
        assert back == pytest.approx(grasps.PRE_PICK_DISTANCE * g.pick_rot[:, 2])


def test_default_juice_box_grasp_holds_its_centre_between_the_pads(scene, hand_parts):
    """(d) The scene's default pick: the best grasp puts the juice box's centre at the middle of
    the pads' span along the approach, with the palm off its near face (the old rule, palm 3 cm
    from the centre, put the centre 20 mm short of the pads and the palm 5 mm from the box)."""
    pos, rot, half = object_pose(scene, "juice_box", 0.0)
    best = candidates(scene, "juice_box", 0.0)[0]
    centre = best.pick_rot.T @ (pos - best.pick_pos)
    spans = [
        (p["pos"][2] - p["size"][2], p["pos"][2] + p["size"][2])
        for p in hand_parts
        if p["name"] in PADS
    ]
    near, far = max(s[0] for s in spans), min(s[1] for s in spans)
    assert near <= centre[2] <= far
    assert centre[2] == pytest.approx((near + far) / 2, abs=1e-6)
    assert centre[:2] == pytest.approx([0.0, 0.0], abs=1e-9)
    depth = (np.abs(best.pick_rot.T @ rot) @ half)[2]
    assert centre[2] - depth >= grasps.CLEARANCE
    assert best.kind == "side" and best.label.startswith("side grasp from -x of the object")


def test_hand_geometry_is_read_from_the_model(hsr, hand_parts, open_slides, scene):
    """``HandGeometry`` against the simulated hand and Toyota's published numbers
    (``hsrb_description``: pads 0.137 m apart fully open, fingertips about 0.09 m beyond the palm)."""
    hand = grasps.default_hand()
    opened = pad_separation(hand_parts, open_slides)
    assert hand.open_separation == pytest.approx(opened, abs=TOL)
    assert hand.open_separation == pytest.approx(0.137, abs=5e-4)
    assert pad_separation(hand_parts, simulated_slides(hsr, 0)) < 0  # closing, the pads meet
    assert hand.closed_separation == 0.0
    pads = [p for p in hand_parts if p["name"] in PADS]
    assert hand.pad_depth == pytest.approx(
        (pads[0]["pos"][2] - pads[0]["size"][2], pads[0]["pos"][2] + pads[0]["size"][2])
    )
    assert hand.pad_across == pytest.approx((-pads[0]["size"][0], pads[0]["size"][0]))
    body = [p for p in hand_parts if p["joint"] is None]
    palm_face = max(p["pos"][2] + p["size"][2] for p in body)  # boxes aligned with the palm
    assert hand.body_hi[2] == pytest.approx(palm_face, abs=1e-12)
    assert hand.pad_depth[1] - palm_face == pytest.approx(0.09, abs=0.005)
    site = mujoco.MjData(hsr)
    mujoco.mj_kinematics(hsr, site)
    palm = hsr.body("hand_palm_link").id
    expected = site.xmat[palm].reshape(3, 3).T @ (
        site.site_xpos[hsr.site("grasp_center").id] - site.xpos[palm]
    )
    assert hand.grasp_center == pytest.approx(expected)
    in_scene = grasps.HandGeometry.from_model(scene["model"])  # the robot inside the scene
    for field in ("pad_depth", "pad_across", "open_separation", "body_lo", "body_hi", "open_hi"):
        assert np.allclose(getattr(in_scene, field), getattr(hand, field))


def test_grasps_follow_an_edited_hand(scene):
    """Pads moved 2 cm deeper and a coupling that opens them to 0.103 m: the juice box no longer
    fits sideways (0.08 m wide), its top grasps across its 0.05 m axis sit at the new pads' centre."""
    spec = mujoco.MjSpec.from_file(str(jaxplan.hsr_xml()))
    for pad in PADS:
        spec.geom(pad).pos[2] += 0.02
    for eq in spec.equalities:
        if eq.name in ("hand_l_coupling", "hand_r_coupling"):
            eq.data[1] = 0.04
    hand = grasps.HandGeometry.from_model(spec.compile())
    assert hand.pad_depth == pytest.approx((0.07, 0.11))
    assert hand.open_separation == pytest.approx(2 * (0.002 + 0.04 * 1.24))
    pos, rot, half = object_pose(scene, "juice_box", 0.0)
    found = grasps.grasp_candidates(pos, rot, half, scene["robot_xy"], *scene["place"], hand=hand)
    assert {g.kind for g in found} == {"top"} and len(found) == 2
    for g in found:
        assert g.finger_width == pytest.approx(0.05)
        assert g.palm_T_object[0] == pytest.approx([0.0, 0.0, 0.09])
    default = grasps.grasp_candidates(pos, rot, half, scene["robot_xy"], *scene["place"], top=False)
    assert default and {g.kind for g in default} == {"side"}
    with pytest.raises(jaxplan.SceneError, match="exceeds"):
        grasps.grasp_candidates(
            pos, rot, half, scene["robot_xy"], *scene["place"], hand=hand, top=False
        )


def test_place_pose_stands_the_object_upright_at_the_target(scene):
    """The same palm-to-object transform at the pick and the place; at the place the object is
    upright with its centre on the target; the pre-place pose is out of the rack and higher."""
    place_pos, place_rot = scene["place"]
    into = place_rot[:, 0] / np.linalg.norm(place_rot[:2, 0])
    kinds = set()
    for name, yaw in CASES:
        pos, rot, _ = object_pose(scene, name, yaw)
        for g in candidates(scene, name, yaw):
            kinds.add(g.kind)
            p, r = g.palm_T_object
            assert g.pick_rot @ p + g.pick_pos == pytest.approx(pos)
            assert g.pick_rot @ r == pytest.approx(rot)
            assert g.place_rot @ p + g.place_pos == pytest.approx(place_pos)
            placed = g.place_rot @ r
            assert np.max(np.abs(placed[2])) == pytest.approx(1.0)  # one object axis vertical
            assert placed[2] @ rot[2] > 0.999 * np.linalg.norm(rot[2])  # the same one, same way up
            assert g.place_rot.T @ g.place_rot == pytest.approx(np.eye(3))
            approach = g.place_rot[:, 2]
            assert approach == pytest.approx(into if g.kind == "side" else [0.0, 0.0, -1.0])
            pre = g.place_pos - grasps.PRE_PLACE_DISTANCE * into + [0.0, 0.0, grasps.PRE_PLACE_LIFT]
            assert g.pre_place_pos == pytest.approx(pre)
    assert kinds == {"side", "top"}


def test_ranking_and_labels_of_a_thin_plate(scene):
    """The plate (0.02 x 0.08 x 0.10 m, thin axis towards the robot): a top grasp across its thin
    axis covers the pads fully and comes first; the side grasp along the thin axis (palm x up: x
    down would put the wrist into the table) and the top grasp across its width cover half."""
    found = candidates(scene, "plate", 0.0)
    assert [(g.label, g.coverage) for g in found] == [
        (
            "top grasp from +z of the object, fingers across its x axis, palm x to the robot's left",
            pytest.approx(1.0),
        ),
        (
            "top grasp from +z of the object, fingers across its x axis, palm x to the robot's right",
            pytest.approx(1.0),
        ),
        (
            "side grasp from -x of the object, fingers across its y axis, palm x up",
            pytest.approx(0.5),
        ),
        (
            "top grasp from +z of the object, fingers across its y axis, palm x towards the robot",
            pytest.approx(0.5),
        ),
        (
            "top grasp from +z of the object, fingers across its y axis, palm x away from the robot",
            pytest.approx(0.5),
        ),
    ]
    tray = candidates(scene, "tray", 0.0)
    assert {g.kind for g in tray} == {"top"}
    for g in tray:  # pushed deeper than the pads' centre so the open pad tips clear the table
        assert g.depth > grasps.default_hand().pad_center + 0.01


def test_no_grasp_names_the_reasons(scene):
    with pytest.raises(jaxplan.SceneError) as caught:
        candidates(scene, "cracker_box", 0.0)
    message = str(caught.value)
    assert "exceeds" in message and "inside the pad tips" in message
    assert "not away from the robot" in message
    with pytest.raises(jaxplan.FrameNotFoundError, match="hand_l_pad"):
        grasps.HandGeometry.from_model(scene["model"], pads=("left_pad", "hand_r_pad"))


def test_the_planners_hand_spheres_stay_clear_of_the_support(scene):
    """The hand's spheres in the palm frame (``HandGeometry.with_envelope``) are spheres.json's
    hand spheres placed by MuJoCo's kinematics (fingers as the planner holds them: the robot's
    auxiliary joints at their defaults), and at every grasp's pick pose each of them stays
    ``CLEARANCE`` (``MIN_CLEARANCE`` at the deepest grasps) above the object's bottom: the planner's margin to the table holds at the
    pick (and to the rack board at the place, the same pose of the hand to the object)."""
    hand = grasps.default_hand()
    model = mujoco.MjModel.from_xml_path(str(jaxplan.hsr_xml()))
    data = mujoco.MjData(model)
    robot = jaxplan.default_scene().robot
    for name, value in zip(robot.aux_joint_names, np.asarray(robot.aux_default), strict=True):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_kinematics(model, data)
    palm = model.body("hand_palm_link").id
    spec = json.loads((Path(jaxplan.hsr_xml()).parent / "spheres.json").read_text())
    expected = [
        data.xmat[palm].reshape(3, 3).T
        @ (data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.array(s["center"]) - data.xpos[palm])
        for s in spec["spheres"]
        if s["link"] in spec["hand_links"]
        for b in [model.body(s["link"]).id]
    ]
    np.testing.assert_allclose(hand.envelope_center, np.array(expected), atol=1e-6)
    deepest = hand.pad_depth[1] - grasps.PAD_TIP_MARGIN
    for name, yaw in CASES:
        pos, rot, half = object_pose(scene, name, yaw)
        bottom = pos[2] - (np.abs(rot) @ half)[2]
        for g in candidates(scene, name, yaw):
            near = grasps.MIN_CLEARANCE if g.depth > deepest - TOL else grasps.CLEARANCE
            lowest = g.pick_pos[2] + g.pick_rot[2] @ hand.envelope_center.T - hand.envelope_radius
            assert lowest.min() >= bottom + near - TOL, (name, yaw, g.label)
