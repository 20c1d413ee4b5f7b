"""Generate the robot's URDF from the parameters.

The committed file ``urdf/robotnik.urdf`` (shipped inside the package as
``robotnik_pin/urdf/robotnik.urdf``) is the output of this module on the default parameters;
a test fails when the two drift apart. Regenerate with::

    robotnik-pin urdf                        # rewrites the shipped URDF
    robotnik-pin urdf -p my.toml -o my.urdf

Tree (nine links, eight revolute joints about y): ``base_link`` (chassis, bar 1) →
``rocker_<c>`` (bars 2–5, joint at the pivot C) → ``wheel_<c>`` (bars 6–9, joint at the axle B),
for the corners ``c`` = rr, fr, rl, fl. Wheels use ``revolute`` joints with very wide limits, not
``continuous``, so that Pinocchio keeps one angle per wheel (nq = 1) and the wheel angle comes out
unwrapped.

Visual and collision shapes (they carry no kinematics: no joint, frame or inertial depends on them):

- ``base_link``: the body box, centred on the CM; and one **pivot bracket** per corner, a cylinder
  along y through the pivot C, from the body's side face out to the rocker arm, so that the pivot
  is visibly carried by the chassis; where C lies beyond the edge of the side face, a **lug plate**
  on the face reaches out to it.
- ``rocker_<c>``: the **arm**, a box whose long axis runs from C to B (length BC), and two bosses
  (cylinders along y) at C and at B that round its ends; plus, visual only, the **axle stub** at B
  from the arm to the tyre. The arm lies in a plane parallel to the wheel plane, *outboard* of the
  tyre (:func:`arm_offset`): the body's side face lies at ``chassis.width/2`` = 0.19 m, inside the
  tyre's inner face at ``track/2 - wheel.width/2`` = 0.185 m for the shipped parameters, so there is
  no room for an arm between the tyre and the body. The kinematics only asks that the joints turn
  about y, so the lateral position of the arm is free.
- ``wheel_<c>``: the tyre cylinder (its first collision element is the tyre, whose radius the loader
  checks) and, visual only, a lighter rim cylinder and a spoke bar on the outer face that make the
  wheel's rotation visible.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

from robotnik_pin.robot.geometry import corners
from robotnik_pin.robot.parameters import RobotParameters

__all__ = [
    "ARM_CLEARANCE",
    "ARM_SECTION",
    "URDF_FILE",
    "WHEEL_ANGLE_LIMIT",
    "arm_offset",
    "build_urdf",
    "shipped_urdf_path",
]

URDF_FILE = "robotnik.urdf"
WHEEL_ANGLE_LIMIT = 1.0e6  # rad: "very wide" revolute limits of the wheel joints

#: (thickness along y, height) of the rocker arm's visual/collision box (m).
ARM_SECTION = (0.03, 0.04)
ARM_CLEARANCE = 0.012  # m, lateral gap between the tyre's outer face and the arm
BRACKET_RADIUS = 0.016  # m, pivot bracket (a shaft through C, on the chassis)
AXLE_RADIUS = 0.018  # m, axle stub at B
LUG_HALF_HEIGHT = 0.02  # m, half the height of the lug plate that joins a pivot to the body
LUG_THICKNESS = 0.01  # m, lug plate thickness (along y, against the body's side face)
#: Section of the rocker used for its inertia only (m): kept as it was, so that no inertial moves.
_ROCKER_INERTIA_SECTION = (0.04, 0.03)

_COLORS = {
    "chassis": "0.85 0.33 0.10 1",  # orange body
    "rocker": "0.72 0.74 0.78 1",  # light steel grey: the arms stand out against tyres and ground
    "bracket": "0.30 0.30 0.33 1",  # dark grey pivot brackets and axle stubs
    "wheel": "0.08 0.08 0.08 1",  # black tyre
    "rim": "0.50 0.52 0.55 1",  # light rim and spoke, to see the wheel turn
}


def _f(x: float) -> str:
    s = f"{x:.12g}"
    return "0" if s == "-0" else s


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(link: ET.Element, mass: float, xyz: tuple[float, float, float],
              diag: tuple[float, float, float]) -> None:
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_vec(*xyz), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=_f(mass))
    ET.SubElement(inertial, "inertia", ixx=_f(diag[0]), ixy="0", ixz="0", iyy=_f(diag[1]),
                  iyz="0", izz=_f(diag[2]))


def _shape(link: ET.Element, tag: str, xyz: tuple[float, float, float],
           rpy: tuple[float, float, float], geometry: tuple[str, dict[str, str]],
           material: str | None) -> None:
    elem = ET.SubElement(link, tag)
    ET.SubElement(elem, "origin", xyz=_vec(*xyz), rpy=_vec(*rpy))
    geom = ET.SubElement(elem, "geometry")
    ET.SubElement(geom, geometry[0], geometry[1])
    if material is not None:
        ET.SubElement(elem, "material", name=material)


def _box_inertia(m: float, lx: float, ly: float, lz: float) -> tuple[float, float, float]:
    return (m * (ly**2 + lz**2) / 12, m * (lx**2 + lz**2) / 12, m * (lx**2 + ly**2) / 12)


def arm_offset(p: RobotParameters) -> float:
    """Lateral offset of the rocker arm's mid-plane from its wheel plane, outward (m).

    The arm's inner face clears the tyre's outer face by :data:`ARM_CLEARANCE`: the offset is
    ``wheel.width/2 + ARM_CLEARANCE + ARM_SECTION[0]/2``. On corner ``c`` the arm's mid-plane is at
    ``y = c.side * (track/2 + arm_offset(p))`` in the chassis frame.
    """
    return p.wheel_width / 2 + ARM_CLEARANCE + ARM_SECTION[0] / 2


def _cylinder_y(length: float, radius: float) -> tuple[str, dict[str, str]]:
    return ("cylinder", {"radius": _f(radius), "length": _f(length)})


def build_urdf(p: RobotParameters) -> str:
    """Return the URDF text of the robot described by ``p``.

    Args:
        p: Robot parameters.

    Returns:
        The URDF document, deterministic for given parameters (the committed file is compared to it).
    """
    robot = ET.Element("robot", name="robotnik")
    robot.append(ET.Comment(
        " Generated by robotnik_pin.robot.urdf_build from robotnik_pin/data/robotnik.toml: do not edit. "
    ))
    for name, rgba in _COLORS.items():
        mat = ET.SubElement(robot, "material", name=name)
        ET.SubElement(mat, "color", rgba=rgba)

    # Bar 1: chassis. Link frame at the CM (significant point 1).
    base = ET.SubElement(robot, "link", name="base_link")
    dims = (p.chassis_length, p.chassis_width, p.chassis_height)
    _inertial(base, p.chassis_mass, (0, 0, 0), _box_inertia(p.chassis_mass, *dims))
    box = ("box", {"size": _vec(*dims)})
    _shape(base, "visual", (0, 0, 0), (0, 0, 0), box, "chassis")
    _shape(base, "collision", (0, 0, 0), (0, 0, 0), box, None)

    bc = p.rocker_length
    offset = arm_offset(p)
    thick, high = ARM_SECTION
    y_axis = (math.pi / 2, 0.0, 0.0)  # RotX(π/2): a URDF cylinder's axis (z) onto y
    for c in corners(p):
        # Pivot bracket on the chassis: a shaft through C along y, from the body's side face
        # (|y| = width/2) to the arm's mid-plane; skipped when the arm lies inside the body's side.
        y_body, y_arm = p.chassis_width / 2, p.half_track + offset
        if y_arm <= y_body:
            continue
        cx, cz = float(c.pivot[0]), float(c.pivot[2])
        bracket = _cylinder_y(y_arm - y_body, BRACKET_RADIUS)
        _shape(base, "visual", (cx, c.side * (y_body + y_arm) / 2, cz), y_axis, bracket, "bracket")
        _shape(base, "collision", (cx, c.side * (y_body + y_arm) / 2, cz), y_axis, bracket, None)
        # When C lies beyond the edge of the body's side face (the front pivots of the shipped
        # robot are 6 mm ahead of the body), a lug plate on that face reaches out to it.
        e = LUG_HALF_HEIGHT
        px = min(max(cx, -p.chassis_length / 2 + e), p.chassis_length / 2 - e)
        pz = min(max(cz, -p.chassis_height / 2 + e), p.chassis_height / 2 - e)
        reach = math.hypot(cx - px, cz - pz)
        if reach > 0.0:
            lug = ("box", {"size": _vec(reach + 2 * e, LUG_THICKNESS, 2 * e)})
            xyz = ((cx + px) / 2, c.side * (y_body + LUG_THICKNESS / 2), (cz + pz) / 2)
            rpy = (0.0, math.atan2(-(cz - pz), cx - px), 0.0)
            _shape(base, "visual", xyz, rpy, lug, "bracket")
            _shape(base, "collision", xyz, rpy, lug, None)

    for c in corners(p):
        # Rocker: frame at the pivot C, x axis from B to C. The arm runs from C (x = 0) to
        # B (x = -BC), in the plane y = side·arm_offset of this frame, outboard of the tyre.
        rocker = ET.SubElement(robot, "link", name=c.rocker_link)
        _inertial(rocker, p.rocker_mass, (-bc / 2, 0, 0),
                  _box_inertia(p.rocker_mass, bc, *_ROCKER_INERTIA_SECTION))
        y = c.side * offset
        arm = ("box", {"size": _vec(bc, thick, high)})
        boss = _cylinder_y(thick, high / 2)
        _shape(rocker, "visual", (-bc / 2, y, 0), (0, 0, 0), arm, "rocker")
        _shape(rocker, "visual", (0, y, 0), y_axis, boss, "rocker")
        _shape(rocker, "visual", (-bc, y, 0), y_axis, boss, "rocker")
        stub_inner = p.wheel_width / 2  # the tyre's outer face, from the wheel plane
        stub = _cylinder_y(offset - stub_inner, AXLE_RADIUS)
        _shape(rocker, "visual", (-bc, c.side * (offset + stub_inner) / 2, 0), y_axis, stub,
               "bracket")
        _shape(rocker, "collision", (-bc / 2, y, 0), (0, 0, 0), arm, None)
        joint = ET.SubElement(robot, "joint", name=c.rocker_joint, type="revolute")
        ET.SubElement(joint, "parent", link="base_link")
        ET.SubElement(joint, "child", link=c.rocker_link)
        ET.SubElement(joint, "origin", xyz=_vec(*c.pivot), rpy=_vec(0, -p.rocker_rest_angle, 0))
        ET.SubElement(joint, "axis", xyz="0 1 0")
        ET.SubElement(joint, "limit", lower=_f(-p.rocker_angle_limit),
                      upper=_f(p.rocker_angle_limit), effort="200", velocity="10")
        ET.SubElement(joint, "dynamics", damping=_f(p.rocker_damping), friction="0")

        # Wheel: frame at the axle B (wheel CM), parallel to the chassis at rest.
        wheel = ET.SubElement(robot, "link", name=c.wheel_link)
        r, w, m = p.wheel_radius, p.wheel_width, p.wheel_mass
        _inertial(wheel, m, (0, 0, 0), ((3 * r**2 + w**2) * m / 12, m * r**2 / 2,
                                        (3 * r**2 + w**2) * m / 12))
        cyl = ("cylinder", {"radius": _f(r), "length": _f(w)})
        _shape(wheel, "visual", (0, 0, 0), (math.pi / 2, 0, 0), cyl, "wheel")
        _shape(wheel, "collision", (0, 0, 0), (math.pi / 2, 0, 0), cyl, None)
        rim = _cylinder_y(w + 0.004, 0.55 * r)  # shows through both faces of the tyre
        _shape(wheel, "visual", (0, 0, 0), y_axis, rim, "rim")
        spoke = ("box", {"size": _vec(1.6 * r, 0.004, 0.2 * r)})  # on the outer face
        _shape(wheel, "visual", (0, c.side * (w / 2 + 0.002), 0), (0, 0, 0), spoke, "rim")
        joint = ET.SubElement(robot, "joint", name=c.wheel_joint, type="revolute")
        ET.SubElement(joint, "parent", link=c.rocker_link)
        ET.SubElement(joint, "child", link=c.wheel_link)
        ET.SubElement(joint, "origin", xyz=_vec(-bc, 0, 0), rpy=_vec(0, p.rocker_rest_angle, 0))
        ET.SubElement(joint, "axis", xyz="0 1 0")
        ET.SubElement(joint, "limit", lower=_f(-WHEEL_ANGLE_LIMIT), upper=_f(WHEEL_ANGLE_LIMIT),
                      effort=_f(p.motor_torque_limit), velocity="100")

    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def shipped_urdf_path() -> Path:
    """Path of the URDF shipped inside the installed package (via importlib.resources)."""
    return Path(str(resources.files("robotnik_pin").joinpath("urdf", URDF_FILE)))
