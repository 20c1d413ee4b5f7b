"""Meshcat visualization: a live viewer and standalone, offline HTML animations.

This module is an optional extra (``pip install robotnik_pin[viz]``); the core package never
imports it, and importing it without meshcat raises an :class:`ImportError` that says so.

Two faces:

- **Live viewer** — :class:`Viewer` loads the URDF's visual geometry (primitive boxes and
  cylinders with their material colours) into ``pinocchio.visualize.MeshcatVisualizer``, which
  talks to a meshcat server; :meth:`Viewer.play` streams a trajectory in real time and
  :meth:`Viewer.set_animation` stores it in the server as a meshcat animation, so a browser
  opened later plays it too. :func:`start_viewer` and :func:`view_trajectory` wrap this for the
  CLI (``robotnik-pin view CASE``).
- **Standalone HTML** — :func:`export_html` writes one self-contained file: meshcat's JavaScript
  bundle (from the installed meshcat package) and the scene, as msgpack-encoded meshcat commands,
  inlined. It opens offline from disk, fetches nothing and needs no meshcat server.
  :func:`animation_html` returns the same page as a string (e.g. for a notebook iframe, see
  :func:`iframe_html`) and :func:`scene_commands` the commands themselves.

Frames and conventions. Meshcat's world is the robot's world (x forward, y left, z up); body
placements come from Pinocchio forward kinematics of ``trajectory.q`` followed by
``pin.updateGeometryPlacements`` on the visual model. URDF cylinders have their axis along their
local z, three.js cylinders along y: each cylinder carries the fixed rotation RotX(+π/2) (three.js
y ↦ URDF z) as its object matrix, the rotation Pinocchio's ``MeshcatVisualizer`` applies too.
In the standalone page each body (link) is one animated node ``<root>/bodies/<link>``, placed at
its joint's world placement, and its shapes are its children ``<root>/bodies/<link>/<geometry
name>`` at their fixed placements in it: nine animation clips, whatever the number of shapes. For
a live viewer whose robot Pinocchio's ``MeshcatVisualizer`` loaded, the animation drives that
visualizer's own nodes, ``<root>/visuals/<geometry name>``, one clip per shape.
"""

from __future__ import annotations

import base64
import html
import importlib.resources
import json
import math
import warnings
import webbrowser
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin

try:
    with warnings.catch_warnings():  # meshcat 0.3 imports pyzmq's deprecated zmq.eventloop
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.geometry as mg
        import umsgpack
        from meshcat.animation import Animation, AnimationClip, AnimationTrack
        from meshcat.commands import SetAnimation, SetObject, SetProperty, SetTransform
        from meshcat.path import Path as MeshcatPath
except ImportError as exc:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError(
        "robotnik_pin.views.viz needs the optional meshcat viewer, which is not installed "
        f"({exc}). Install it with: pip install 'robotnik_pin[viz]'"
    ) from exc

from robotnik_pin.core.trajectory import Trajectory
from robotnik_pin.exceptions import InputError
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.io import atomic_write_text
from robotnik_pin.util.validation import REAL_TYPES, check_number

__all__ = [
    "DEFAULT_ROOT",
    "CameraView",
    "Viewer",
    "animation_html",
    "camera_view",
    "export_html",
    "iframe_html",
    "keyframe_indices",
    "meshcat_bundle",
    "robot_sphere",
    "scene_commands",
    "start_viewer",
    "view_trajectory",
]

#: Root node of the robot in the meshcat scene tree.
DEFAULT_ROOT = "robotnik"

#: Object matrix of a URDF cylinder in three.js: RotX(+π/2) maps the three.js axis (y) to z.
CYLINDER_TO_THREEJS = np.array([[1.0, 0.0, 0.0, 0.0],
                                [0.0, 0.0, -1.0, 0.0],
                                [0.0, 1.0, 0.0, 0.0],
                                [0.0, 0.0, 0.0, 1.0]])

CONTACT_POINTS = (10, 11, 12, 13)  #: tyre contact points A, H, J, N (wheels 6, 7, 8, 9)
GROUND_POINTS = (14, 15, 16, 17)  #: the matching points on the ground
CONTACT_RADIUS = 0.03  # m, radius of the spheres drawn at the contact points
GROUND_OFFSET = 0.002  # m, ground surface drawn this much below the true ground (no z-fighting)
TRACK_OFFSET = 0.003  # m, tyre tracks drawn this much above the true ground
GROUND_MARGIN = 1.5  # m, ground drawn beyond the region the robot covers
GRID_HALF_SIZE = 10.0  # m, half the side of the grid drawn on level ground
TERRAIN_STEP = 0.02  # m, the finest sampling of a terrain's surface in the drawing
TERRAIN_SAMPLES = 121  # at most this many samples along each side of a drawn terrain
GRID_CELL = 0.5  # m
MAX_LINE_POINTS = 5000  # vertices per path line at most

COLOR_GROUND = 0x5E6458
COLOR_GRID = 0x8C9286
COLOR_ROD1_PATH = 0x1E90FF
COLOR_TRACK = 0xF2F2F2
COLOR_CONTACT = 0xE01010

Camera = Literal["overview", "follow"]


# --------------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------------


def meshcat_bundle() -> str:
    """The installed meshcat package's JavaScript viewer bundle (``viewer/dist/main.min.js``)."""
    js = importlib.resources.files(meshcat) / "viewer" / "dist" / "main.min.js"
    return js.read_text(encoding="utf-8")


def _color_int(rgba: Sequence[float]) -> int:
    """Material colour as the 0xRRGGBB integer three.js uses (same rounding as Pinocchio)."""
    r, g, b = (min(max(float(c), 0.0), 1.0) for c in rgba[:3])
    return int(r * 255) * 65536 + int(g * 255) * 256 + int(b * 255)


def _path(*entries: str) -> MeshcatPath:
    parts: list[str] = []
    for e in entries:
        parts += [p for p in e.split("/") if p]
    return MeshcatPath(tuple(parts))


def _node_name(root: str, geom_name: str) -> str:
    return f"{root}/visuals/{geom_name}"


def _visual_model(robot: RobotModel) -> pin.GeometryModel:
    """The robot's visual geometry; built from its URDF when it was loaded without geometry."""
    if robot.visual_model is not None:
        return robot.visual_model
    text = Path(robot.urdf_path).read_text()
    return pin.buildGeomFromUrdfString(robot.model, text, pin.GeometryType.VISUAL)


def _configurations(trajectory_or_q: Trajectory | np.ndarray, nq: int) -> np.ndarray:
    q = trajectory_or_q.q if isinstance(trajectory_or_q, Trajectory) else trajectory_or_q
    q = np.asarray(q, dtype=float)
    if isinstance(trajectory_or_q, Trajectory) and q.ndim == 2 and q.shape[1] > nq:
        q = q[:, :nq]  # a springs run: the configuration, then the force unknowns
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != nq or q.shape[0] < 1:
        raise InputError(f"expected configurations of shape (N, {nq}), got {q.shape}",
                         name="q")
    if not np.all(np.isfinite(q)):
        raise InputError("configurations must be finite", name="q")
    return q


def _check_trajectory(robot: RobotModel, trajectory: Trajectory) -> None:
    if not isinstance(trajectory, Trajectory):
        raise InputError(f"expected a Trajectory, got {type(trajectory).__name__}",
                         name="trajectory")
    _configurations(trajectory, robot.nq)
    n = trajectory.t.shape[0]
    if trajectory.q.shape[0] != n or trajectory.table.shape[:3] != (n, 3, 17):
        raise InputError("t, q and table must have the same number of samples",
                         name="trajectory")


def keyframe_indices(t: np.ndarray, fps: float, max_frames: int) -> np.ndarray:
    """Indices of the samples kept as animation keyframes.

    The keyframes are the samples nearest to an even grid of at most ``fps`` frames per second
    and at most ``max_frames`` frames in all, always including the first and the last sample.

    Args:
        t: (N,) increasing sample times (s).
        fps: Keyframes per second of trajectory time (> 0).
        max_frames: Upper bound on the number of keyframes (≥ 2).

    Raises:
        InputError: ``fps`` or ``max_frames`` out of range.
    """
    check_number(fps, lambda m: InputError(m, name="fps"), positive=True)
    if not isinstance(max_frames, int) or max_frames < 2:
        raise InputError(f"must be an integer ≥ 2, got {max_frames!r}", name="max_frames")
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    if n == 1:
        return np.zeros(1, dtype=int)
    duration = float(t[-1] - t[0])
    frames = int(min(max_frames, math.floor(duration * fps + 1e-9) + 1, n))
    targets = np.linspace(t[0], t[-1], max(frames, 2))
    j = np.clip(np.searchsorted(t, targets), 1, n - 1)
    nearer_left = (targets - t[j - 1]) <= (t[j] - targets)
    idx = np.where(nearer_left, j - 1, j)
    idx[0], idx[-1] = 0, n - 1
    return np.unique(idx)


def _placements(robot: RobotModel, visual: pin.GeometryModel, q: np.ndarray) -> np.ndarray:
    """(N, G, 4, 4) world placements of the G visual geometries along the configurations q."""
    model = robot.model
    data = model.createData()
    gdata = pin.GeometryData(visual)
    out = np.empty((q.shape[0], visual.ngeoms, 4, 4))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        pin.updateGeometryPlacements(model, data, visual, gdata)
        for g in range(visual.ngeoms):
            out[k, g] = gdata.oMg[g].homogeneous
    return out


def _bodies(robot: RobotModel, visual: pin.GeometryModel) -> dict[int, str]:
    """``{joint id: link name}`` of the bodies that carry visual shapes, in the model's order."""
    out: dict[int, str] = {}
    for geom in visual.geometryObjects:
        out.setdefault(int(geom.parentJoint), robot.model.frames[geom.parentFrame].name)
    return dict(sorted(out.items()))


def _joint_placements(robot: RobotModel, joints: list[int], q: np.ndarray) -> np.ndarray:
    """(N, J, 4, 4) world placements of the given joints along the configurations q."""
    model = robot.model
    data = model.createData()
    out = np.empty((q.shape[0], len(joints), 4, 4))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        for j, jid in enumerate(joints):
            out[k, j] = data.oMi[jid].homogeneous
    return out


def _quaternions_xyzw(R: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) — three.js order — of (N, 3, 3) rotations."""
    quats = np.array([pin.Quaternion(Rk).coeffs() for Rk in R])
    # Keep the sign continuous along the track (q and −q are the same rotation).
    for k in range(1, quats.shape[0]):
        if quats[k] @ quats[k - 1] < 0.0:
            quats[k] = -quats[k]
    return quats


# --------------------------------------------------------------------------------------------------
# Scene objects
# --------------------------------------------------------------------------------------------------


def _set_object(obj: mg.Object, path: MeshcatPath, matrix: np.ndarray | None = None
                ) -> dict[str, Any]:
    """Lowered ``set_object`` command; ``matrix`` (4×4) becomes the object's own matrix.

    three.js reads object matrices column-major, hence ``flatten(order="F")``.
    """
    cmd = SetObject(obj, path=path).lower()
    m = np.eye(4) if matrix is None else np.asarray(matrix, dtype=float)
    cmd["object"]["object"]["matrix"] = m.flatten(order="F").tolist()
    return cmd


def _geometry_object(geom: pin.GeometryObject) -> tuple[mg.Object, np.ndarray]:
    """Meshcat object of a primitive URDF visual and its fixed object matrix."""
    shape = geom.geometry
    kind = type(shape).__name__
    material = mg.MeshPhongMaterial(color=_color_int(geom.meshColor))
    alpha = float(geom.meshColor[3])
    if alpha < 1.0:
        material.transparent = True
        material.opacity = alpha
    scale = np.diag([*np.asarray(geom.meshScale, dtype=float), 1.0])
    if kind == "Box":
        return mg.Mesh(mg.Box((2.0 * np.asarray(shape.halfSide)).tolist()), material), scale
    if kind == "Cylinder":
        cyl = mg.Cylinder(2.0 * float(shape.halfLength), float(shape.radius))
        return mg.Mesh(cyl, material), scale @ CYLINDER_TO_THREEJS
    if kind == "Sphere":
        return mg.Mesh(mg.Sphere(float(shape.radius)), material), scale
    raise InputError(f"visual geometry '{geom.name}' is a {kind}; only the URDF primitives "
                     "box, cylinder and sphere are supported by the exporter", name="urdf")


def _ground_surface(trajectory: Trajectory, terrain: Terrain | None
                    ) -> tuple[np.ndarray, np.ndarray, bool, float, np.ndarray]:
    """Vertices (V, 3), faces (F, 3), level flag, mean height and grid centre (2,) of the ground.

    With a terrain its height is sampled on a grid; without one, a plane is fitted by least
    squares through the ground points 14–17 along the trajectory.
    """
    pos = trajectory.table[:, 0, :, :3]
    ground = pos[:, [i - 1 for i in GROUND_POINTS]].reshape(-1, 3)
    xy = pos[..., :2].reshape(-1, 2)
    lo = xy.min(axis=0) - GROUND_MARGIN
    hi = xy.max(axis=0) + GROUND_MARGIN
    centre = np.round((lo + hi) / 2 / GRID_CELL) * GRID_CELL  # the grid's centre
    if terrain is None:
        lo = np.minimum(lo, centre - GRID_HALF_SIZE)  # the ground carries the whole grid
        hi = np.maximum(hi, centre + GRID_HALF_SIZE)
        A = np.column_stack([ground[:, 0], ground[:, 1], np.ones(len(ground))])
        coef, _, rank, _ = np.linalg.lstsq(A, ground[:, 2], rcond=None)
        if rank < 3:
            coef = np.array([0.0, 0.0, float(np.median(ground[:, 2]))])

        def height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return coef[0] * x + coef[1] * y + coef[2]

        nx = ny = 2
    else:
        # The contacts' own surface, sampled over the region the robot covers (within the
        # terrain's bounds) every TERRAIN_STEP or finer, at most TERRAIN_SAMPLES a side.
        height = terrain.height
        if terrain.bounds is not None:
            x0, x1, y0, y1 = terrain.bounds
            lo = np.maximum(lo, (x0, y0))
            hi = np.minimum(hi, (x1, y1))
        step = max(TERRAIN_STEP, float(np.max(hi - lo)) / (TERRAIN_SAMPLES - 1))
        nx = int(min(TERRAIN_SAMPLES, math.ceil((hi[0] - lo[0]) / step) + 1))
        ny = int(min(TERRAIN_SAMPLES, math.ceil((hi[1] - lo[1]) / step) + 1))
    X, Y = np.meshgrid(np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny),
                       indexing="ij")
    Z = np.asarray(height(X, Y), dtype=float) * np.ones_like(X)
    if not np.all(np.isfinite(Z)):
        raise InputError("terrain height is not finite over the drawn region", name="terrain")
    vertices = np.column_stack([X.ravel(), Y.ravel(), Z.ravel() - GROUND_OFFSET])
    ij = np.arange(nx * ny).reshape(nx, ny)
    a, b = ij[:-1, :-1].ravel(), ij[1:, :-1].ravel()
    c, d = ij[1:, 1:].ravel(), ij[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    level = bool(np.ptp(Z) < 1e-3)
    return vertices, faces, level, float(Z.mean()), centre


def _grid(centre: np.ndarray, z: float) -> mg.LineSegments:
    """A square grid of :data:`GRID_CELL` cells on level ground, cut into one-cell segments.

    Meshcat's own grid (``/Grid``, hidden here) is made of 20 m lines; a software rasterizer
    (SwiftShader, as in headless browsers) drops the near part of such long lines when the camera
    is low over them. One-cell segments render everywhere.
    """
    n = round(2 * GRID_HALF_SIZE / GRID_CELL)
    ticks = np.linspace(-GRID_HALF_SIZE, GRID_HALF_SIZE, n + 1)
    a_grid, b_grid = np.meshgrid(ticks, ticks[:-1], indexing="ij")  # line coord., segment start
    a, b = a_grid.ravel(), b_grid.ravel()
    segs = np.concatenate([
        np.stack([np.column_stack([b, a]), np.column_stack([b + GRID_CELL, a])], axis=1),
        np.stack([np.column_stack([a, b]), np.column_stack([a, b + GRID_CELL])], axis=1),
    ]).reshape(-1, 2) + centre
    pts = np.column_stack([segs, np.full(len(segs), z)])
    return mg.LineSegments(mg.PointsGeometry(pts.T.astype(np.float32)),
                           mg.LineBasicMaterial(color=COLOR_GRID))


def _line(points: np.ndarray, color: int) -> mg.Line:
    pts = np.asarray(points, dtype=float)
    if pts.shape[0] > MAX_LINE_POINTS:
        pts = pts[np.unique(np.linspace(0, pts.shape[0] - 1, MAX_LINE_POINTS).astype(int))]
    return mg.Line(mg.PointsGeometry(pts.T.astype(np.float32)),
                   mg.LineBasicMaterial(color=color))


def _clip(times: list[float], position: np.ndarray, quaternion: np.ndarray | None,
          name: str) -> AnimationClip:
    tracks = {"position": AnimationTrack("position", "vector3", list(times),
                                         position.tolist())}
    if quaternion is not None:
        tracks["quaternion"] = AnimationTrack("quaternion", "quaternion", list(times),
                                              quaternion.tolist())
    # Key times are in seconds: fps = 1 makes three.js use them unscaled.
    return AnimationClip(tracks=tracks, fps=1, name=name)


@dataclass(frozen=True)
class CameraView:
    """Where the camera of a standalone page starts, in the world frame (x fwd, y left, z up).

    Attributes:
        target: (3,) point the camera looks at and orbits around (m).
        position: (3,) camera position (m).
        follow: Meshcat path of the node the camera follows, or ``None`` for a fixed view.
    """

    target: np.ndarray
    position: np.ndarray
    follow: str | None = None


CAMERA_FOV = 75.0  # degrees, vertical field of view of meshcat's default camera
CAMERA_DIRECTION = np.array([-0.55, -0.75, 0.55])  # from the target: behind, right, above
ROBOT_MARGIN = 0.15  # m, added to the significant points' extent to cover body, tyres and arms
ROBOT_FILL = 0.8  # share of the vertical field of view the robot's bounding sphere spans


def robot_sphere(trajectory: Trajectory, k: int = 0) -> tuple[np.ndarray, float]:
    """A sphere around the robot at sample ``k``, in the world frame.

    Its centre is the middle of the bounding box of the 17 significant points (the CMs, the
    axles, and the contact points on the tyres and on the ground); its radius is the box's
    half-diagonal plus :data:`ROBOT_MARGIN`, which covers the body's ends, the tyres' tops and
    the rocker arms outboard of the tyres.

    Returns:
        (centre (3,) in m, radius in m).
    """
    pts = trajectory.table[k, 0, :, :3]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, 0.5 * float(np.linalg.norm(hi - lo)) + ROBOT_MARGIN


def _framing_distance(radius: float) -> float:
    """Camera distance at which a sphere of ``radius`` spans :data:`ROBOT_FILL` of the view (m)."""
    return radius / math.sin(ROBOT_FILL * math.radians(CAMERA_FOV / 2))


def camera_view(trajectory: Trajectory, camera: Camera = "follow",
                root: str = DEFAULT_ROOT, chassis_node: str = "bodies/base_link") -> CameraView:
    """The starting view of :func:`animation_html`.

    ``"follow"`` (the default) frames the robot at the first sample: it looks at the centre of
    :func:`robot_sphere` from the distance at which that sphere spans :data:`ROBOT_FILL` of the
    vertical field of view (about 1.4 m for the shipped robot), and moves with the chassis (the
    page moves the camera and its orbit target by the chassis' displacement every frame, so
    orbiting still works). ``"overview"`` looks at the middle of the path of rod 1 from far
    enough to see all of it. Both look along :data:`CAMERA_DIRECTION` (from behind, right and
    above).
    """
    if camera not in ("overview", "follow"):
        raise InputError(f"must be 'overview' or 'follow', got {camera!r}", name="camera")
    chassis = trajectory.table[:, 0, 0, :3]
    ground_z = float(np.median(trajectory.table[:, 0, [i - 1 for i in GROUND_POINTS], 2]))
    direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
    if camera == "overview":
        lo, hi = chassis.min(axis=0), chassis.max(axis=0)
        target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, ground_z])
        radius = 0.5 * float(np.linalg.norm(hi[:2] - lo[:2])) + 1.0
        distance = 0.8 * radius / math.sin(math.radians(CAMERA_FOV / 2))
        return CameraView(target, target + distance * direction)
    target, radius = robot_sphere(trajectory)
    return CameraView(target, target + _framing_distance(radius) * direction,
                      f"/{root}/{chassis_node}")


def _live_camera_commands(trajectory: Trajectory) -> list[dict[str, Any]]:
    """Camera position for a meshcat server's viewer, whose camera always looks at the origin.

    Meshcat 0.3 has no command to move the orbit target, so the camera is only placed along
    :data:`CAMERA_DIRECTION`, far enough to frame the robot at the first sample: at the
    distance of :func:`camera_view`'s ``"follow"`` view when the robot starts at the origin (all
    of the paper's cases do), farther by the start's horizontal distance from the origin
    otherwise. Its parent frame is three.js' y-up world: (x, y, z) ↦ (x, z, −y).
    """
    centre, radius = robot_sphere(trajectory)
    distance = _framing_distance(radius + float(np.linalg.norm(centre[:2])))
    p = distance * CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
    return [SetProperty("position", [float(p[0]), float(p[2]), float(-p[1])],
                        _path("Cameras/default/rotated/<object>")).lower()]


def scene_commands(
    robot: RobotModel,
    trajectory: Trajectory,
    *,
    fps: float = 25.0,
    max_frames: int = 2000,
    terrain: Terrain | None = None,
    loop: bool = True,
    root: str = DEFAULT_ROOT,
    include_robot: bool = True,
    markers: Sequence[int] = CONTACT_POINTS,
) -> list[dict[str, Any]]:
    """The meshcat commands (lowered, ready for msgpack) that draw and animate a trajectory.

    The scene: the ground (a plane fitted through the ground points 14–17, or ``terrain``
    sampled on a grid), the nine bars with their URDF shapes and colours, small spheres at the
    tyre contact points 10–13, the path of rod 1 (the chassis CM, point 1, at its height) and the
    four tyre tracks on the ground (points 14–17), and one meshcat animation with keyframes of
    every body's placement (position + quaternion) and every contact point's position.

    Args:
        robot: The robot (its visual geometry is built from the URDF if it was not loaded).
        trajectory: The solved trajectory.
        fps: Keyframes per second of trajectory time; three.js interpolates in between.
        max_frames: Upper bound on the number of keyframes (bounds the size of the scene).
        terrain: The ground to draw; ``None`` fits a plane through the ground points.
        loop: Repeat the animation forever (else play once).
        root: Meshcat node under which the robot is drawn.
        include_robot: Draw the nine bars as nodes ``<root>/bodies/<link>`` (animated) holding
            their shapes; ``False`` (for a live viewer whose robot Pinocchio's
            ``MeshcatVisualizer`` loaded) animates that visualizer's nodes
            ``<root>/visuals/<geometry name>`` instead.
        markers: Significant points (1–17) drawn as small spheres; default the contact points
            10–13.

    Raises:
        InputError: bad trajectory, options, or a visual that is not a URDF primitive.
    """
    _check_trajectory(robot, trajectory)
    visual = _visual_model(robot)
    idx = keyframe_indices(trajectory.t, fps, max_frames)
    times = (trajectory.t[idx] - trajectory.t[0]).tolist()
    pos = trajectory.table[:, 0, :, :3]
    cmds: list[dict[str, Any]] = []

    # Ground, grid, paths.
    vertices, faces, level, ground_z, centre = _ground_surface(trajectory, terrain)
    cmds.append(_set_object(
        mg.Mesh(mg.TriangularMeshGeometry(vertices, faces),
                mg.MeshLambertMaterial(color=COLOR_GROUND)), _path("ground")))
    cmds.append(SetProperty("visible", False, _path("Grid")).lower())
    if level:
        cmds.append(_set_object(_grid(centre, ground_z + TRACK_OFFSET / 2), _path("grid")))
    cmds.append(_set_object(_line(pos[:, 0], COLOR_ROD1_PATH), _path("paths/rod_1")))
    for i in GROUND_POINTS:
        track = pos[:, i - 1].copy()
        track[:, 2] += TRACK_OFFSET
        cmds.append(_set_object(_line(track, COLOR_TRACK), _path(f"paths/track_{i}")))

    # Bodies and contact points, placed at the first keyframe.
    clips: dict[MeshcatPath, AnimationClip] = {}
    if include_robot:
        # One animated node per body; its shapes are children at their fixed placements in it.
        bodies = _bodies(robot, visual)
        body_poses = _joint_placements(robot, list(bodies), _configurations(trajectory, robot.nq)[idx])
        for k, link in enumerate(bodies.values()):
            node = _path(f"{root}/bodies/{link}")
            cmds.append(SetTransform(body_poses[0, k], node).lower())
            clips[node] = _clip(times, body_poses[:, k, :3, 3],
                                _quaternions_xyzw(body_poses[:, k, :3, :3]), link)
        for geom in visual.geometryObjects:
            node = _path(f"{root}/bodies/{bodies[geom.parentJoint]}/{geom.name}")
            obj, matrix = _geometry_object(geom)
            cmds.append(_set_object(obj, node, matrix))
            cmds.append(SetTransform(geom.placement.homogeneous, node).lower())
    else:
        # The nodes Pinocchio's MeshcatVisualizer loaded: one per shape.
        placements = _placements(robot, visual, _configurations(trajectory, robot.nq)[idx])
        for g, geom in enumerate(visual.geometryObjects):
            node = _path(_node_name(root, geom.name))
            cmds.append(SetTransform(placements[0, g], node).lower())
            clips[node] = _clip(times, placements[:, g, :3, 3],
                                _quaternions_xyzw(placements[:, g, :3, :3]), geom.name)
    if any(not 1 <= int(i) <= 17 for i in markers):
        raise InputError(f"marker points must be in 1..17, got {list(markers)}", name="markers")
    sphere = mg.Sphere(CONTACT_RADIUS)
    for i in markers:
        node = _path(f"{root}/contacts/point_{i}")
        # Drawn last and through the tyre and the ground, which would otherwise hide them.
        marker = _set_object(mg.Mesh(sphere, mg.MeshPhongMaterial(color=COLOR_CONTACT,
                                                                  depthTest=False)), node)
        marker["object"]["object"]["renderOrder"] = 10
        cmds.append(marker)
        start = np.eye(4)
        start[:3, 3] = pos[idx[0], i - 1]
        cmds.append(SetTransform(start, node).lower())
        clips[node] = _clip(times, pos[idx, i - 1], None, f"point_{i}")

    animation = Animation(clips=clips)
    cmds.append(SetAnimation(animation, play=True,
                             repetitions=math.inf if loop else 1).lower())
    return cmds


# --------------------------------------------------------------------------------------------------
# Standalone HTML
# --------------------------------------------------------------------------------------------------

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="generator" content="robotnik_pin.views.viz">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#robotnik-caption {{ position: absolute; left: 8px; bottom: 8px; padding: 4px 8px;
  font: 13px sans-serif; color: #fff; background: rgba(0, 0, 0, 0.45); border-radius: 4px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="robotnik-caption">{caption}</div>
<script type="application/json" id="robotnik-scene">{scene}</script>
<script type="application/json" id="robotnik-view">{view}</script>
<script>
{bundle}
</script>
<script>
(function () {{
  var THREE = MeshCat.THREE;
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  var scene = JSON.parse(document.getElementById("robotnik-scene").textContent);
  scene.forEach(function (b64) {{
    var raw = atob(b64);
    var bytes = new Uint8Array(raw.length);
    for (var i = 0; i < raw.length; i++) {{ bytes[i] = raw.charCodeAt(i); }}
    viewer.handle_command_bytearray(bytes);
  }});
  // The camera's frame is three.js' y-up world: world (x, y, z) -> (x, z, -y).
  var view = JSON.parse(document.getElementById("robotnik-view").textContent);
  function yUp(p) {{ return new THREE.Vector3(p[0], p[2], -p[1]); }}
  viewer.camera.position.copy(yUp(view.position));
  viewer.controls.target.copy(yUp(view.target));
  viewer.controls.update();
  if (view.follow) {{
    var node = viewer.scene_tree.find(view.follow.split("/").filter(Boolean)).object;
    var last = null;
    var now = new THREE.Vector3();
    (function follow() {{
      node.getWorldPosition(now);
      if (last !== null) {{
        var step = now.clone().sub(last);
        viewer.camera.position.add(step);
        viewer.controls.target.add(step);
      }}
      last = now.clone();
      requestAnimationFrame(follow);
    }})();
  }}
  viewer.set_dirty();
  window.robotnikViewer = viewer;
  document.body.setAttribute("data-robotnik-commands", String(scene.length));
}})();
</script>
</body>
</html>
"""


def _encode(cmd: dict[str, Any]) -> str:
    """msgpack (single-precision floats, as three.js uses) → base64 text."""
    return base64.b64encode(umsgpack.packb(cmd, force_float_precision="single")).decode("ascii")


def animation_html(
    robot: RobotModel,
    trajectory: Trajectory,
    *,
    fps: float = 25.0,
    max_frames: int = 2000,
    terrain: Terrain | None = None,
    camera: Camera = "follow",
    loop: bool = True,
    title: str | None = None,
    markers: Sequence[int] = CONTACT_POINTS,
) -> str:
    """The standalone HTML animation of a trajectory, as text (see :func:`export_html`)."""
    cmds = scene_commands(robot, trajectory, fps=fps, max_frames=max_frames, terrain=terrain,
                          loop=loop, markers=markers)
    bodies = _bodies(robot, _visual_model(robot))
    view = camera_view(trajectory, camera, DEFAULT_ROOT,
                       f"bodies/{bodies.get(1, next(iter(bodies.values())))}")  # 1: free flyer
    bundle = meshcat_bundle()
    if "</script" in bundle.lower():  # would end the inline <script> element early
        raise RuntimeError("meshcat's bundle contains '</script' and cannot be inlined")
    name = title if title is not None else trajectory.name
    frames = int(keyframe_indices(trajectory.t, fps, max_frames).size)
    duration = float(trajectory.t[-1] - trajectory.t[0])
    caption = (f"{name} — {duration:g} s, {frames} keyframes. Drag to orbit, scroll to zoom; "
               "Open Controls → Animations to pause or scrub.")
    # base64 text never contains '<', so the JSON cannot break out of its <script>.
    scene = json.dumps([_encode(c) for c in cmds], separators=(",", ":"))
    view_json = json.dumps({"target": view.target.tolist(), "position": view.position.tolist(),
                            "follow": view.follow}).replace("<", "\\u003c")
    return _PAGE.format(title=html.escape(f"robotnik_pin — {name}"),
                        caption=html.escape(caption), scene=scene, view=view_json,
                        bundle=bundle)


def export_html(
    robot: RobotModel,
    trajectory: Trajectory,
    path: str | Path,
    *,
    fps: float = 25.0,
    max_frames: int = 2000,
    terrain: Terrain | None = None,
    camera: Camera = "follow",
    loop: bool = True,
    title: str | None = None,
    markers: Sequence[int] = CONTACT_POINTS,
) -> Path:
    """Write a standalone HTML animation of ``trajectory`` that opens offline from disk.

    The file inlines meshcat's JavaScript bundle (from the installed meshcat package) and the
    scene of :func:`scene_commands` as base64 msgpack meshcat commands, replayed by the page into
    ``MeshCat.Viewer.handle_command_bytearray``. Nothing is fetched from the network and no
    meshcat server is started. A 10 s case at the default 25 keyframes/s is about 1.3 MB.

    Args:
        robot: The robot.
        trajectory: The solved trajectory.
        path: Output file (written atomically; parent directories are created).
        fps: Keyframes per second of trajectory time.
        max_frames: Upper bound on the number of keyframes (bounds the file size: about
            1 kB per keyframe, over a fixed ~1.07 MB of viewer, robot, ground and paths).
        terrain: The ground to draw; ``None`` fits a plane through the ground points.
        camera: ``"follow"`` (frames the robot and moves with it) or ``"overview"`` (the
            whole path); see :func:`camera_view`.
        loop: Repeat the animation forever.
        title: Page title; default the trajectory's name.
        markers: Significant points drawn as spheres (default the contact points 10–13).

    Returns:
        The path written.

    Raises:
        InputError: bad trajectory or options.
    """
    text = animation_html(robot, trajectory, fps=fps, max_frames=max_frames, terrain=terrain,
                          camera=camera, loop=loop, title=title, markers=markers)
    return atomic_write_text(path, text)


def iframe_html(page: str, *, height: int = 480) -> str:
    """An ``<iframe srcdoc=…>`` embedding a page of :func:`animation_html` (e.g. in Jupyter).

    Use as ``IPython.display.HTML(iframe_html(animation_html(robot, trajectory)))``.
    """
    return (f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width: 100%; '
            f'height: {int(height)}px; border: none"></iframe>')


# --------------------------------------------------------------------------------------------------
# Live viewer
# --------------------------------------------------------------------------------------------------


class _Lowered:
    """A lowered command dict wearing the ``.lower()`` that ``meshcat.ViewerWindow.send`` wants."""

    __slots__ = ("data",)

    def __init__(self, data: dict[str, Any]) -> None:
        self.data = data

    def lower(self) -> dict[str, Any]:
        return self.data


@dataclass
class Viewer:
    """The robot in a live meshcat viewer, through Pinocchio's ``MeshcatVisualizer``.

    Attributes:
        robot: The robot shown.
        visualizer: The ``pinocchio.visualize.MeshcatVisualizer``.
        root: Meshcat node of the robot.
    """

    robot: RobotModel
    visualizer: Any
    root: str = DEFAULT_ROOT

    @classmethod
    def start(
        cls,
        robot: RobotModel,
        *,
        zmq_url: str | None = None,
        open_browser: bool = False,
        root: str = DEFAULT_ROOT,
    ) -> Viewer:
        """Connect to (or, with ``zmq_url=None``, start) a meshcat server and load the robot.

        Args:
            robot: The robot; its URDF visuals are loaded (built if it was loaded without).
            zmq_url: A running server's ZMQ address (``meshcat-server`` prints it), or ``None``
                to start a server in a subprocess (it lives until this Python process exits
                or :meth:`close`).
            open_browser: Open the viewer's URL in the default web browser.
            root: Meshcat node of the robot.
        """
        from pinocchio.visualize import MeshcatVisualizer

        visual = _visual_model(robot)
        viz = MeshcatVisualizer(robot.model, robot.collision_model, visual)
        viz.initViewer(viewer=meshcat.Visualizer(zmq_url=zmq_url), open=open_browser)
        viz.loadViewerModel(rootNodeName=root)
        viewer = cls(robot=robot, visualizer=viz, root=root)
        viewer.display(robot.rest_configuration())
        return viewer

    @property
    def url(self) -> str:
        """The viewer's web address."""
        return str(self.visualizer.viewer.url())

    def display(self, q: np.ndarray) -> None:
        """Place the robot at configuration ``q`` (15,)."""
        self.visualizer.display(_configurations(q, self.robot.nq)[0])

    def play(self, trajectory_or_q: Trajectory | np.ndarray, dt: float | None = None, *,
             max_fps: float = 30.0) -> None:
        """Stream configurations to the viewer in real time (blocks for the duration).

        Args:
            trajectory_or_q: A :class:`Trajectory` or an (N, 15) array of configurations.
            dt: Time between configurations (s); default the trajectory's step (required
                for an array).
            max_fps: Frames sent per second at most; denser samples are skipped.

        Raises:
            InputError: bad configurations, ``dt`` or ``max_fps``.
        """
        q = _configurations(trajectory_or_q, self.robot.nq)
        if dt is None:
            if not isinstance(trajectory_or_q, Trajectory):
                raise InputError("dt is required for an array of configurations", name="dt")
            dt = trajectory_or_q.dt
        dt = check_number(dt, lambda m: InputError(m, name="dt"), types=REAL_TYPES,
                          nonnegative=True)
        max_fps = check_number(max_fps, lambda m: InputError(m, name="max_fps"), types=REAL_TYPES,
                               positive=True)
        step = max(1, math.ceil(1.0 / (dt * max_fps))) if dt > 0 else 1
        keep = np.arange(0, q.shape[0], step)
        if keep[-1] != q.shape[0] - 1:
            keep = np.append(keep, q.shape[0] - 1)
        self.visualizer.play(q[keep], dt * step)

    def send(self, commands: Sequence[dict[str, Any]]) -> None:
        """Send lowered meshcat commands (e.g. from :func:`scene_commands`) to the server."""
        window = self.visualizer.viewer.window
        for cmd in commands:
            window.send(_Lowered(cmd))

    def set_animation(self, trajectory: Trajectory, *, fps: float = 25.0,
                      max_frames: int = 2000, terrain: Terrain | None = None,
                      loop: bool = True) -> None:
        """Draw the ground, paths and contact points and store the trajectory's animation.

        The server keeps the scene and the animation: a browser that connects later gets them
        and plays the animation (Open Controls → Animations to pause or scrub).
        """
        # Pinocchio's visualizer puts the robot under the meshcat.Visualizer's own path
        # (``/meshcat``): the animation must target the very same nodes.
        prefix = self.visualizer.viewer.path.lower().strip("/")
        root = f"{prefix}/{self.root}" if prefix else self.root
        self.send(scene_commands(self.robot, trajectory, fps=fps, max_frames=max_frames,
                                 terrain=terrain, loop=loop, root=root, include_robot=False))
        self.send(_live_camera_commands(trajectory))

    def close(self) -> None:
        """Stop the meshcat server if this viewer started it."""
        window = self.visualizer.viewer.window
        proc = getattr(window, "server_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)


def start_viewer(
    robot: RobotModel,
    *,
    zmq_url: str | None = None,
    open_browser: bool = False,
) -> tuple[Viewer, str]:
    """Start (or connect to) a meshcat server, load the robot, return the viewer and its URL."""
    viewer = Viewer.start(robot, zmq_url=zmq_url, open_browser=open_browser)
    return viewer, viewer.url


def view_trajectory(robot: RobotModel, trajectory: Trajectory, open_url: bool = False, *,
                    zmq_url: str | None = None, terrain: Terrain | None = None) -> str:
    """Start a meshcat server, load the robot, play ``trajectory`` and return the viewer's URL.

    The trajectory is stored in the server as a looping meshcat animation (with the ground,
    the paths and the contact points), so the URL can be opened at any time while this Python
    process (which owns the server) runs; every browser that connects plays it.

    Args:
        robot: The robot.
        trajectory: The solved trajectory.
        open_url: Also open the URL in the default web browser.
        zmq_url: Use a running meshcat server instead of starting one.
        terrain: The ground the run drove on (drawn from the contacts' own surface); None fits a
            plane through the ground points.
    """
    viewer, url = start_viewer(robot, zmq_url=zmq_url)
    viewer.set_animation(trajectory, terrain=terrain)
    if open_url:
        webbrowser.open(url, new=2)
    return url
