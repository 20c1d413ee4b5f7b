"""The generated URDF: committed copy, structure, and Pinocchio against yourdfpy."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from robotnik_pin.exceptions import URDFError
from robotnik_pin.model import load_robot
from robotnik_pin.parameters import default_parameters
from robotnik_pin.urdf_build import WHEEL_ANGLE_LIMIT, build_urdf, shipped_urdf_path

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
