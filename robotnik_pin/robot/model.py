"""The robot in Pinocchio: model loading, joint indices and the frames of the significant points.

:func:`load_robot` builds a :class:`RobotModel` from the shipped URDF (found with
``importlib.resources``) or from a user's file, with a free-flyer root: nq = 15, nv = 14.
Significant points 1–9 (the bars' centres of mass) are Pinocchio frames named ``point_01`` …
``point_09``; points 10–17 (contact points on the tyres and on the ground) move on the wheels and are
computed by :mod:`robotnik_pin.contact`.

:func:`load_robot_wrapper` returns the same model, with its collision and visual geometry, as a
``pinocchio.RobotWrapper``: what ``example_robot_data.load(name)`` returns for its robots.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from robotnik_pin.exceptions import URDFError
from robotnik_pin.robot.geometry import Corner, corners
from robotnik_pin.robot.parameters import RobotParameters, default_parameters
from robotnik_pin.robot.urdf_build import shipped_urdf_path

__all__ = [
    "RobotModel",
    "load_robot",
    "load_robot_wrapper",
    "point_frame_name",
    "robot_from_parameters",
]

#: Angle sequence of each significant point's (φ, θ, ψ) in the table; see :mod:`rotations`.
POINT_ANGLE_SEQUENCE = tuple("zyx" if i <= 5 or i >= 14 else "zxy" for i in range(1, 18))


def point_frame_name(i: int) -> str:
    """Name of the Pinocchio frame of significant point ``i`` (1..9)."""
    return f"point_{i:02d}"


@dataclass(frozen=True)
class CornerIndices:
    """Indices of one corner (rocker + wheel) in the Pinocchio model.

    Attributes:
        corner: Geometry and numbering of the corner.
        rocker_q: Index of the rocker joint angle in q.
        rocker_v: Index of the rocker joint rate in v.
        wheel_q: Index of the wheel joint angle in q.
        wheel_v: Index of the wheel joint rate in v.
        wheel_frame: Frame id of the wheel centre B (point 6..9).
        rocker_frame: Frame id of the rocker CM (point 2..5).
    """

    corner: Corner
    rocker_q: int
    rocker_v: int
    wheel_q: int
    wheel_v: int
    wheel_frame: int
    rocker_frame: int


@dataclass
class RobotModel:
    """Pinocchio model of the robot with the paper's numbering attached.

    Attributes:
        model: ``pin.Model`` with a free-flyer root (nq = 15, nv = 14).
        data: A ``pin.Data`` for it (reused by the solvers; not thread-safe).
        params: The robot parameters the model was built from.
        urdf_path: The URDF file loaded.
        corners: Per-corner indices, in the paper's order of wheels 6, 7, 8, 9.
        chassis_frame: Frame id of point 1 (chassis CM, frame of ``base_link``).
        point_frames: Frame ids of points 1..9, index 0 ↔ point 1.
    """

    model: pin.Model
    data: pin.Data
    params: RobotParameters
    urdf_path: Path
    corners: tuple[CornerIndices, ...]
    chassis_frame: int
    point_frames: tuple[int, ...]
    visual_model: pin.GeometryModel | None = field(default=None, repr=False)
    collision_model: pin.GeometryModel | None = field(default=None, repr=False)

    @property
    def nq(self) -> int:
        """Configuration size (15)."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Tangent-space size (14)."""
        return self.model.nv

    @property
    def wheel_radius(self) -> float:
        """Tyre radius R (m)."""
        return self.params.wheel_radius

    @property
    def track(self) -> float:
        """Track a (m)."""
        return self.params.track

    def corner(self, wheel: int) -> CornerIndices:
        """Indices of the corner whose wheel has paper number ``wheel`` (6..9)."""
        for c in self.corners:
            if c.corner.wheel == wheel:
                return c
        raise KeyError(wheel)

    def rest_configuration(self, ground_height: float = 0.0) -> np.ndarray:
        """Rest pose on flat ground at ``ground_height``: chassis level, all joints at zero."""
        q = pin.neutral(self.model)
        q[2] = ground_height + self.params.cm_height
        return q

    def rocker_length(self, c: CornerIndices) -> float:
        """Distance B–C of a corner, read from the model's joint placements (m)."""
        jid = self.model.frames[c.wheel_frame].parentJoint
        return float(np.linalg.norm(self.model.jointPlacements[jid].translation))

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position limits of q (free-flyer entries are ±inf)."""
        return self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy()


def _check_urdf_matches(root: ET.Element, path: Path, p: RobotParameters) -> None:
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    expected_links = ["base_link"]
    for c in corners(p):
        expected_links += [c.rocker_link, c.wheel_link]
    missing = [n for n in expected_links if n not in links]
    if missing:
        raise URDFError(f"missing links {missing}; expected {expected_links}", path=path)
    if len(links) != 9:
        raise URDFError(f"expected nine links, found {len(links)}: {sorted(map(str, links))}",
                       path=path)
    for c in corners(p):
        for jname in (c.rocker_joint, c.wheel_joint):
            j = joints.get(jname)
            if j is None:
                raise URDFError(f"missing joint '{jname}'", path=path)
            if j.get("type") != "revolute":
                raise URDFError(
                    f"joint '{jname}' must be 'revolute' (wide limits for wheels, not "
                    f"'continuous'), found '{j.get('type')}'", path=path)
            axis = j.find("axis")
            xyz = [float(x) for x in axis.get("xyz", "").split()] if axis is not None else []
            if len(xyz) != 3 or not np.allclose(xyz, [0, 1, 0]):
                raise URDFError(f"joint '{jname}' must turn about y (axis 0 1 0), found {xyz}",
                                path=path)
        cyl = links[c.wheel_link].find("collision/geometry/cylinder")
        if cyl is None or not math.isclose(float(cyl.get("radius", "nan")), p.wheel_radius,
                                           rel_tol=1e-9):
            raise URDFError(
                f"link '{c.wheel_link}': collision cylinder radius must equal the parameter "
                f"wheel.radius = {p.wheel_radius} m", path=path)


def load_robot(
    urdf: str | Path | None = None,
    params: RobotParameters | None = None,
    *,
    with_geometry: bool = False,
    package_dirs: Sequence[str | Path] | None = None,
) -> RobotModel:
    """Load the robot in Pinocchio with a free-flyer root.

    Args:
        urdf: URDF file; ``None`` loads the one shipped with the package.
        params: Robot parameters matching the URDF; ``None`` uses the shipped defaults.
        with_geometry: Also load the visual and collision geometry models (for viewers).
        package_dirs: Folders in which ``package://`` mesh paths of the URDF are looked up;
            ``None`` uses the URDF's folder and its parent. (The shipped URDF has primitives
            only: boxes and cylinders, no meshes.)

    Raises:
        URDFError: the file is missing, malformed, or does not describe this robot.
    """
    p = params if params is not None else default_parameters()
    path = Path(urdf) if urdf is not None else shipped_urdf_path()
    try:
        text = path.read_text()
    except OSError as exc:
        raise URDFError(f"cannot read URDF ({exc.strerror})", path=path) from exc
    dirs = ([str(d) for d in package_dirs] if package_dirs is not None
            else [str(path.resolve().parent), str(path.resolve().parent.parent)])
    return _build(text, path, p, with_geometry, dirs)


def load_robot_wrapper(
    urdf: str | Path | None = None,
    params: RobotParameters | None = None,
    *,
    package_dirs: Sequence[str | Path] | None = None,
) -> pin.RobotWrapper:
    """The robot as a ``pinocchio.RobotWrapper``, the way ``example_robot_data.load(name)`` gives one.

    The wrapper holds the model of :func:`load_robot` (free-flyer root, nq = 15, nv = 14, with
    the frames ``point_01`` … ``point_09`` of the significant points) and its collision and
    visual geometry models, built from the same URDF; ``wrapper.q0`` is the rest configuration
    on flat ground at z = 0 (:meth:`RobotModel.rest_configuration`), as example-robot-data sets
    ``q0`` to a robot's reference posture. Use it as any example-robot-data robot::

        robot = robotnik_pin.load_robot_wrapper()
        robot.framesForwardKinematics(robot.q0)
        robot.data.oMf[robot.model.getFrameId("wheel_fl")]
        viz = pinocchio.visualize.MeshcatVisualizer(robot.model, robot.collision_model,
                                                    robot.visual_model)

    Args:
        urdf: URDF file; ``None`` loads the one shipped with the package.
        params: Robot parameters matching the URDF; ``None`` uses the shipped defaults.
        package_dirs: Folders for ``package://`` mesh paths (see :func:`load_robot`).

    Raises:
        URDFError: the file is missing, malformed, or does not describe this robot.
    """
    robot = load_robot(urdf, params, with_geometry=True, package_dirs=package_dirs)
    wrapper = pin.RobotWrapper(robot.model, robot.collision_model, robot.visual_model)
    wrapper.q0 = robot.rest_configuration()
    return wrapper


def robot_from_parameters(params: RobotParameters, *, with_geometry: bool = False) -> RobotModel:
    """Build the robot for a parameter set, generating its URDF in memory (nothing written)."""
    from robotnik_pin.robot.urdf_build import build_urdf

    return _build(build_urdf(params), Path("<generated from parameters>"), params, with_geometry,
                  None)


def _build(text: str, path: Path, p: RobotParameters, with_geometry: bool,
           package_dirs: list[str] | None) -> RobotModel:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise URDFError(f"malformed XML: {exc}", path=path) from exc
    _check_urdf_matches(root, path, p)
    try:
        model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    except (ValueError, RuntimeError) as exc:
        raise URDFError(f"Pinocchio cannot build the model: {exc}", path=path) from exc

    point_frames = [0] * 9
    point_frames[0] = model.getFrameId("base_link")
    indices = []
    for c in corners(p):
        rj = model.getJointId(c.rocker_joint)
        wj = model.getJointId(c.wheel_joint)
        bc = float(np.linalg.norm(model.jointPlacements[wj].translation))
        rocker_cm = model.addFrame(pin.Frame(
            point_frame_name(c.rocker), rj, model.getFrameId(c.rocker_link),
            pin.SE3(np.eye(3), np.array([-bc / 2, 0.0, 0.0])), pin.FrameType.OP_FRAME))
        wheel_b = model.addFrame(pin.Frame(
            point_frame_name(c.wheel), wj, model.getFrameId(c.wheel_link),
            pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        point_frames[c.rocker - 1] = rocker_cm
        point_frames[c.wheel - 1] = wheel_b
        indices.append(CornerIndices(
            corner=c, rocker_q=model.joints[rj].idx_q, rocker_v=model.joints[rj].idx_v,
            wheel_q=model.joints[wj].idx_q, wheel_v=model.joints[wj].idx_v,
            wheel_frame=wheel_b, rocker_frame=rocker_cm))
    chassis = model.addFrame(pin.Frame(point_frame_name(1), model.getJointId("root_joint"),
                                       model.getFrameId("base_link"), pin.SE3.Identity(),
                                       pin.FrameType.OP_FRAME))
    point_frames[0] = chassis
    visual = collision = None
    if with_geometry:
        try:
            visual = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL,
                                                 package_dirs=package_dirs)
            collision = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.COLLISION,
                                                    package_dirs=package_dirs)
        except (ValueError, RuntimeError, OSError) as exc:
            raise URDFError(f"Pinocchio cannot build the geometry: {exc}", path=path) from exc
    return RobotModel(model=model, data=model.createData(), params=p, urdf_path=path,
                      corners=tuple(indices), chassis_frame=chassis,
                      point_frames=tuple(point_frames), visual_model=visual,
                      collision_model=collision)
