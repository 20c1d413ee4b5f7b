"""The generated URDF: committed copy, structure, and Pinocchio against yourdfpy."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from robotnik_pin.exceptions import URDFError
from robotnik_pin.robot.model import load_robot
from robotnik_pin.robot.parameters import default_parameters
from robotnik_pin.robot.urdf_build import WHEEL_ANGLE_LIMIT, build_urdf, shipped_urdf_path

REPO_URDF = Path(__file__).resolve().parents[1] / "urdf" / "robotnik.urdf"


def test_committed_urdf_matches_generator():
    generated = build_urdf(default_parameters())
    assert REPO_URDF.read_text() == generated, (
        "urdf/robotnik.urdf is stale: run `robotnik-pin urdf`")


def test_shipped_urdf_is_found_through_the_package():
    path = shipped_urdf_path()
    assert path.is_file()
    assert path.read_text() == REPO_URDF.read_text()


def test_structure():
    root = ET.fromstring(REPO_URDF.read_text())
    links = root.findall("link")
    joints = root.findall("joint")
    assert len(links) == 9 and len(joints) == 8
    for link in links:
        assert link.find("inertial/mass") is not None
        assert float(link.find("inertial/mass").get("value")) > 0
        assert link.find("visual/geometry") is not None
        assert link.find("collision/geometry") is not None
    for j in joints:
        assert j.get("type") == "revolute"
        assert j.find("axis").get("xyz") == "0 1 0"
        lim = j.find("limit")
        if j.get("name").startswith("wheel"):
            assert float(lim.get("upper")) == WHEEL_ANGLE_LIMIT
            assert float(lim.get("lower")) == -WHEEL_ANGLE_LIMIT
    # Each wheel's inertial sits at its joint (the axle B, wheel CM); rocker CMs at mid-rocker.
    for link in links:
        xyz = np.array(link.find("inertial/origin").get("xyz").split(), float)
        if link.get("name").startswith("wheel") or link.get("name") == "base_link":
            np.testing.assert_allclose(xyz, 0.0)
        else:
            np.testing.assert_allclose(xyz, [-default_parameters().rocker_length / 2, 0, 0])


def test_loads_in_pinocchio_with_free_flyer(robot):
    assert (robot.nq, robot.nv) == (15, 14)
    assert robot.model.njoints == 10  # universe + free-flyer + 8 revolute
    for c in robot.corners:
        for name in (c.corner.rocker_joint, c.corner.wheel_joint):
            j = robot.model.joints[robot.model.getJointId(name)]
            assert j.nq == 1 and j.nv == 1  # revolute, not continuous (nq = 2)


def _random_q(robot, rng):
    q = pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq))
    q[:3] = rng.uniform(-3, 3, 3)
    for c in robot.corners:
        q[c.rocker_q] = rng.uniform(-0.9, 0.9)
        q[c.wheel_q] = rng.uniform(-100, 100)
    return q


def test_pinocchio_link_poses_match_yourdfpy(robot, rng):
    """≥ 100 seeded random configurations, every link, to 1e-12."""
    urdf = yourdfpy.URDF.load(str(REPO_URDF), build_scene_graph=True, load_meshes=False)
    m, d = robot.model, robot.data
    names = [j for j in urdf.actuated_joint_names]
    worst = 0.0
    for _ in range(120):
        q = _random_q(robot, rng)
        cfg = {}
        for jn in names:
            cfg[jn] = q[m.joints[m.getJointId(jn)].idx_q]
        urdf.update_cfg(cfg)
        pin.framesForwardKinematics(m, d, q)
        base = d.oMf[m.getFrameId("base_link")].homogeneous
        for link in urdf.link_map:
            T_y = base @ urdf.get_transform(link, "base_link")
            T_p = d.oMf[m.getFrameId(link)].homogeneous
            worst = max(worst, float(np.max(np.abs(T_y - T_p))))
    assert worst <= 1e-12, worst


@pytest.mark.parametrize(
    ("mutate", "words"),
    [
        (lambda t: t.replace("<robot", "<robot><<", 1), "malformed XML"),
        (lambda t: t.replace('name="wheel_fl_joint" type="revolute"',
                             'name="wheel_fl_joint" type="continuous"'), "continuous"),
        (lambda t: t.replace('link name="rocker_fl"', 'link name="rocker_xx"'), "missing links"),
        (lambda t: t.replace('<axis xyz="0 1 0" />', '<axis xyz="1 0 0" />', 1), "turn about y"),
        (lambda t: t.replace('radius="0.11"', 'radius="0.2"'), "wheel.radius"),
    ],
)
def test_bad_urdf_gives_urdf_error(tmp_path, mutate, words):
    text = REPO_URDF.read_text()
    bad = mutate(text)
    assert bad != text
    path = tmp_path / "bad.urdf"
    path.write_text(bad)
    with pytest.raises(URDFError, match=words) as err:
        load_robot(path)
    assert "bad.urdf" in str(err.value)


def test_missing_urdf(tmp_path):
    with pytest.raises(URDFError, match="cannot read"):
        load_robot(tmp_path / "none.urdf")


# --------------------------------------------------------------------------------------------------
# What the robot looks like: rocker arms from C to B, outside the tyres, pivots carried by the body
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def robot_geom():
    return load_robot(with_geometry=True)


def _placed(robot_geom, q):
    """Joint placements (pin.Data) and visual placements (pin.GeometryData) at configuration q."""
    model, visual = robot_geom.model, robot_geom.visual_model
    data, vdata = model.createData(), pin.GeometryData(visual)
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, visual, vdata)
    return data, vdata


def _on_joint(visual, jid, kind):
    return [g for g, geom in enumerate(visual.geometryObjects)
            if geom.parentJoint == jid and type(geom.geometry).__name__ == kind]


def _box_corners(half, M):
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return M.translation + (signs * half) @ M.rotation.T


def _configurations(robot, rng, n=6):
    qs = [robot.rest_configuration()]
    qs += [_random_q(robot, rng) for _ in range(n - 1)]
    return qs


def test_each_rocker_arm_spans_from_its_pivot_to_its_axle(robot_geom, rng):
    """The arm box: length |CB|, long axis along C−B, mid-point over the mid-point of C and B.

    C and B are the world positions of the rocker and wheel joints (Pinocchio forward
    kinematics), at rest and at five random configurations; tolerance 1e-12 m.
    """
    m, visual = robot_geom.model, robot_geom.visual_model
    for q in _configurations(robot_geom, rng):
        data, vdata = _placed(robot_geom, q)
        for c in robot_geom.corners:
            rj = m.getJointId(c.corner.rocker_joint)
            wj = m.getJointId(c.corner.wheel_joint)
            C, B = data.oMi[rj].translation, data.oMi[wj].translation
            axis = data.oMi[rj].rotation[:, 1]
            (g,) = _on_joint(visual, rj, "Box")
            half = np.asarray(visual.geometryObjects[g].geometry.halfSide)
            M = vdata.oMg[g]
            long = int(np.argmax(half))
            cb = C - B
            length = float(np.linalg.norm(cb))
            assert length == pytest.approx(robot_geom.params.rocker_length, abs=1e-12)
            assert 2 * half[long] == pytest.approx(length, abs=1e-12)
            assert np.linalg.norm(np.cross(M.rotation[:, long], cb / length)) <= 1e-12
            d = M.translation - (B + C) / 2
            lateral = float(d @ axis)
            np.testing.assert_allclose(d - lateral * axis, 0.0, atol=1e-12)
            assert lateral * c.corner.side > 0.05  # in a plane outboard of the wheel's


def test_rocker_arms_lie_outside_their_tyres(robot_geom, rng):
    """No overlap of an arm with its tyre, by a separating plane and by coal (hpp-fcl)'s distance.

    The tyre is the cylinder |s| ≤ w/2 along the axle through B; every corner of the arm box is
    beyond its outer face (s·side > w/2), and coal (hpp-fcl)'s GJK distance between the two shapes equals
    that lateral gap (the arm's end overlaps the tyre's disc seen along the axle) to 1e-6 m.
    """
    import coal

    m, visual = robot_geom.model, robot_geom.visual_model
    w = robot_geom.params.wheel_width
    for q in _configurations(robot_geom, rng):
        data, vdata = _placed(robot_geom, q)
        for c in robot_geom.corners:
            rj = m.getJointId(c.corner.rocker_joint)
            wj = m.getJointId(c.corner.wheel_joint)
            B, axle = data.oMi[wj].translation, data.oMi[wj].rotation[:, 1]
            (tyre,) = [g for g in _on_joint(visual, wj, "Cylinder")
                       if visual.geometryObjects[g].geometry.radius
                       == pytest.approx(robot_geom.wheel_radius)]
            tyre_geom = visual.geometryObjects[tyre].geometry
            assert float(tyre_geom.halfLength) == pytest.approx(w / 2, abs=1e-12)
            tyre_axis = vdata.oMg[tyre].rotation[:, 2]
            assert np.linalg.norm(np.cross(tyre_axis, axle)) <= 1e-10  # rpy written to 12 digits
            (arm,) = _on_joint(visual, rj, "Box")
            half = np.asarray(visual.geometryObjects[arm].geometry.halfSide)
            s = (_box_corners(half, vdata.oMg[arm]) - B) @ axle * c.corner.side
            gap = float(s.min() - w / 2)
            assert gap > 0.005
            result = coal.DistanceResult()
            coal.distance(visual.geometryObjects[arm].geometry,
                            coal.Transform3s(vdata.oMg[arm].rotation, vdata.oMg[arm].translation),
                            tyre_geom,
                            coal.Transform3s(vdata.oMg[tyre].rotation,
                                               vdata.oMg[tyre].translation),
                            coal.DistanceRequest(), result)
            assert result.min_distance == pytest.approx(gap, abs=1e-6)


def test_each_pivot_is_carried_by_a_bracket_on_the_body(robot_geom):
    """A cylinder on the chassis runs through each pivot C along the rocker's axis.

    It starts on the plane of the body box's side face and reaches the arm's mid-plane. C lies
    within that face seen from the side, or a plate on the chassis lying against the face covers
    C and overlaps the face. The shaft clears the tyre, which turns about C at distance |CB|.
    Chassis frame, at rest; tolerance 1e-12 m (1e-10 for directions: rpy has 12 digits).
    """
    m, visual = robot_geom.model, robot_geom.visual_model
    data, vdata = _placed(robot_geom, pin.neutral(m))  # chassis frame = world
    boxes = _on_joint(visual, 1, "Box")
    body = max(boxes, key=lambda g: float(np.prod(visual.geometryObjects[g].geometry.halfSide)))
    np.testing.assert_allclose(vdata.oMg[body].translation, 0.0, atol=1e-12)
    bx, by, bz = np.asarray(visual.geometryObjects[body].geometry.halfSide)
    brackets = _on_joint(visual, 1, "Cylinder")
    assert len(brackets) == 4
    outside = 0
    for c in robot_geom.corners:
        rj = m.getJointId(c.corner.rocker_joint)
        C, axis = data.oMi[rj].translation, data.oMi[rj].rotation[:, 1]
        through_c = []
        for g in brackets:
            M = vdata.oMg[g]
            u = M.rotation[:, 2]
            off = M.translation - C
            if np.linalg.norm(off - (off @ u) * u) <= 1e-10 and off[1] * c.corner.side > 0:
                through_c.append((g, M, u))
        assert len(through_c) == 1, c.corner.name
        g, M, u = through_c[0]
        geom = visual.geometryObjects[g].geometry
        assert np.linalg.norm(np.cross(u, axis)) <= 1e-10
        ends = sorted(abs(M.translation[1] + k * float(geom.halfLength)) for k in (-1, 1))
        assert ends[0] == pytest.approx(by, abs=1e-12)
        (arm,) = _on_joint(visual, rj, "Box")
        assert ends[1] == pytest.approx(abs(vdata.oMg[arm].translation[1]), abs=1e-12)
        B = data.oMi[m.getJointId(c.corner.wheel_joint)].translation
        assert np.linalg.norm(C - B) > robot_geom.wheel_radius + float(geom.radius)
        if abs(C[0]) < bx and abs(C[2]) < bz:
            continue
        outside += 1
        plates = []
        for b in boxes:
            if b == body:
                continue
            half = np.asarray(visual.geometryObjects[b].geometry.halfSide)
            Mb = vdata.oMg[b]
            corners8 = _box_corners(half, Mb)
            inner_y = float(np.min(np.abs(corners8[:, 1])))
            local = Mb.rotation.T @ (np.array([C[0], Mb.translation[1], C[2]]) - Mb.translation)
            covers_c = bool(np.all(np.abs(local) <= half + 1e-12))
            on_face = np.any((np.abs(corners8[:, 0]) < bx) & (np.abs(corners8[:, 2]) < bz))
            if covers_c and on_face and inner_y == pytest.approx(by, abs=1e-12) \
                    and np.sign(Mb.translation[1]) == c.corner.side:
                plates.append(b)
        assert len(plates) == 1, c.corner.name
    assert outside == 2  # the shipped front pivots are 6 mm ahead of the body's front face


def test_visual_changes_move_no_joint_frame_or_inertia():
    """Joints and inertials of the URDF as the paper's geometry gives them (closed forms here).

    Rocker joint at C = B + BC (cos α, 0, sin α), rpy (0, −α, 0); wheel joint at (−BC, 0, 0), rpy
    (0, α, 0); rocker inertia of a BC × 0.04 × 0.03 m bar of mass m_r; wheel inertia of a solid
    cylinder. Every value to 1e-9.
    """
    p = default_parameters()
    root = ET.fromstring(REPO_URDF.read_text())
    a, bc = p.rocker_rest_angle, p.rocker_length
    for j in root.findall("joint"):
        xyz = np.array(j.find("origin").get("xyz").split(), float)
        rpy = np.array(j.find("origin").get("rpy").split(), float)
        name = j.get("name")
        side = -1 if name.split("_")[1][1] == "r" else 1
        front = 1 if name.split("_")[1][0] == "f" else -1
        if name.startswith("rocker"):
            B = np.array([front * p.wheelbase / 2, side * p.track / 2, p.wheel_radius - p.cm_height])
            np.testing.assert_allclose(xyz, B + bc * np.array([np.cos(a), 0, np.sin(a)]), atol=1e-9)
            np.testing.assert_allclose(rpy, [0, -a, 0], atol=1e-9)
        else:
            np.testing.assert_allclose(xyz, [-bc, 0, 0], atol=1e-9)
            np.testing.assert_allclose(rpy, [0, a, 0], atol=1e-9)
    for link in root.findall("link"):
        inertia = link.find("inertial/inertia")
        diag = np.array([float(inertia.get(k)) for k in ("ixx", "iyy", "izz")])
        name = link.get("name")
        if name.startswith("rocker"):
            mr, ly, lz = p.rocker_mass, 0.04, 0.03
            expected = mr / 12 * np.array([ly**2 + lz**2, bc**2 + lz**2, bc**2 + ly**2])
        elif name.startswith("wheel"):
            r, w, mw = p.wheel_radius, p.wheel_width, p.wheel_mass
            expected = np.array([(3 * r**2 + w**2) * mw / 12, mw * r**2 / 2,
                                 (3 * r**2 + w**2) * mw / 12])
        else:
            L, W, H, mc = p.chassis_length, p.chassis_width, p.chassis_height, p.chassis_mass
            expected = mc / 12 * np.array([W**2 + H**2, L**2 + H**2, L**2 + W**2])
        np.testing.assert_allclose(diag, expected, rtol=1e-9)


# --------------------------------------------------------------------------------------------------
# example-robot-data conventions: load_robot_wrapper()
# --------------------------------------------------------------------------------------------------


def test_wrapper_sizes_match_the_urdf_xml():
    """nq, nv and the geometry counts, from the URDF's XML parsed here.

    Free-flyer root: nq = 7 + number of 1-dof joints, nv = 6 + that number. One geometry object
    per <visual> (<collision>) element, attached to the frame of its link.
    """
    import robotnik_pin

    wrapper = robotnik_pin.load_robot_wrapper()
    assert isinstance(wrapper, pin.RobotWrapper)
    root = ET.fromstring(shipped_urdf_path().read_text())
    dof = sum(j.get("type") in ("revolute", "prismatic") for j in root.findall("joint"))
    assert (wrapper.nq, wrapper.nv) == (7 + dof, 6 + dof) == (15, 14)
    assert wrapper.model.joints[1].shortname() == "JointModelFreeFlyer"
    for geometry_model, tag in ((wrapper.visual_model, "visual"),
                                (wrapper.collision_model, "collision")):
        per_link = {link.get("name"): len(link.findall(tag)) for link in root.findall("link")}
        assert geometry_model.ngeoms == sum(per_link.values())
        counted = {name: 0 for name in per_link}
        for geom in geometry_model.geometryObjects:
            counted[wrapper.model.frames[geom.parentFrame].name] += 1
        assert counted == per_link, tag
    # q0: the rest configuration, chassis CM at its height, every axle B at R above z = 0.
    p = default_parameters()
    wrapper.framesForwardKinematics(wrapper.q0)
    assert wrapper.q0[2] == pytest.approx(p.cm_height)
    for link in ("wheel_rr", "wheel_fr", "wheel_rl", "wheel_fl"):
        z = wrapper.data.oMf[wrapper.model.getFrameId(link)].translation[2]
        assert z == pytest.approx(p.wheel_radius, abs=1e-12)


def test_wrapper_frames_and_geometry_match_yourdfpy(rng):
    """At 20 random configurations, every link frame and every visual/collision placement of
    the wrapper equals yourdfpy's (link pose × element origin), the free-flyer's pose written
    here from q with scipy; tolerance 1e-12.
    """
    from scipy.spatial.transform import Rotation

    import robotnik_pin

    wrapper = robotnik_pin.load_robot_wrapper()
    m = wrapper.model
    urdf = yourdfpy.URDF.load(str(shipped_urdf_path()), build_scene_graph=True,
                              load_meshes=False)
    worst = 0.0
    for _ in range(20):
        q = pin.randomConfiguration(m, -np.ones(m.nq), np.ones(m.nq))
        q[:3] = rng.uniform(-3, 3, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        for jn in urdf.actuated_joint_names:
            q[m.joints[m.getJointId(jn)].idx_q] = rng.uniform(-0.9, 0.9)
        urdf.update_cfg({jn: q[m.joints[m.getJointId(jn)].idx_q]
                         for jn in urdf.actuated_joint_names})
        base = np.eye(4)
        base[:3, :3] = Rotation.from_quat(q[3:7]).as_matrix()  # (x, y, z, w), as Pinocchio
        base[:3, 3] = q[:3]
        wrapper.framesForwardKinematics(q)
        wrapper.updateGeometryPlacements(q)  # collision model
        wrapper.updateGeometryPlacements(q, visual=True)
        for name, link in urdf.link_map.items():
            T_link = base @ urdf.get_transform(name, "base_link")
            T_pin = wrapper.data.oMf[m.getFrameId(name)].homogeneous
            worst = max(worst, float(np.max(np.abs(T_link - T_pin))))
            for elements, gmodel, gdata in ((link.visuals, wrapper.visual_model,
                                             wrapper.visual_data),
                                            (link.collisions, wrapper.collision_model,
                                             wrapper.collision_data)):
                for k, element in enumerate(elements):
                    g = gmodel.getGeometryId(f"{name}_{k}")
                    origin = element.origin if element.origin is not None else np.eye(4)
                    T_geom = gdata.oMg[g].homogeneous
                    worst = max(worst, float(np.max(np.abs(T_link @ origin - T_geom))))
    assert worst <= 1e-12, worst


def test_wrapper_resolves_package_mesh_paths(tmp_path):
    """A ``package://`` mesh is found next to the URDF by default, or through package_dirs."""
    import robotnik_pin

    mesh = tmp_path / "pkg" / "meshes" / "arm.stl"
    mesh.parent.mkdir(parents=True)
    tri = [((0, 0, 0), (0.05, 0, 0), (0, 0.05, 0)), ((0, 0, 0), (0, 0, 0.05), (0.05, 0, 0)),
           ((0, 0, 0), (0, 0.05, 0), (0, 0, 0.05)), ((0.05, 0, 0), (0, 0, 0.05), (0, 0.05, 0))]
    mesh.write_text("solid arm\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in t)
        + "endloop\nendfacet\n" for t in tri) + "endsolid arm\n")
    text = shipped_urdf_path().read_text()
    arm = ET.fromstring(text).find("link[@name='rocker_fl']/visual/geometry/box")
    old = f'<box size="{arm.get("size")}" />'
    assert old in text
    urdf = tmp_path / "pkg" / "robot.urdf"
    urdf.write_text(text.replace(old, '<mesh filename="package://pkg/meshes/arm.stl" />', 1))
    wrapper = robotnik_pin.load_robot_wrapper(urdf)
    meshes = [g for g in wrapper.visual_model.geometryObjects if g.meshPath.endswith(".stl")]
    assert len(meshes) == 1 and Path(meshes[0].meshPath).resolve() == mesh.resolve()
    moved = tmp_path / "a" / "b" / "robot.urdf"  # neither a/b nor a holds pkg/
    moved.parent.mkdir(parents=True)
    moved.write_text(urdf.read_text())
    with pytest.raises(URDFError, match="could not be found"):
        robotnik_pin.load_robot_wrapper(moved)
    found = robotnik_pin.load_robot_wrapper(moved, package_dirs=[tmp_path])
    assert any(g.meshPath.endswith("arm.stl") for g in found.visual_model.geometryObjects)
