"""Tests of robotnik_pin.views.viz: optional import, the scene it builds, the standalone HTML export
(checked statically and in a real headless Chromium with the network shut) and the live viewer.
"""

from __future__ import annotations

import base64
import fcntl
import html.parser
import importlib.util
import io
import ipaddress
import json
import os
import pkgutil
import re
import select
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

import robotnik_pin
from robotnik_pin.core.trajectory import simulate, time_grid
from robotnik_pin.exceptions import InputError
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.robot.model import load_robot

HAS_MESHCAT = importlib.util.find_spec("meshcat") is not None
needs_meshcat = pytest.mark.skipif(not HAS_MESHCAT, reason="meshcat not installed "
                                   "(pip install 'robotnik_pin[viz]')")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

CHASSIS_RGBA = (0.85, 0.33, 0.10, 1.0)  # urdf/robotnik.urdf, material "chassis"
MAX_HTML_BYTES = 5_000_000


def _run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)


# --------------------------------------------------------------------------------------------------
# The viewer is optional
# --------------------------------------------------------------------------------------------------


def test_core_imports_without_meshcat():
    """Every module but viz imports with meshcat blocked, and none of them loads meshcat."""
    modules = sorted(m.name for m in pkgutil.walk_packages(robotnik_pin.__path__, "robotnik_pin.")
                     if m.name != "robotnik_pin.views.viz")
    assert {"robotnik_pin.core.trajectory", "robotnik_pin.paper.cases",
            "robotnik_pin.robot.model"} <= set(modules)
    code = (
        "import importlib, sys\n"
        "sys.modules['meshcat'] = None  # any `import meshcat` now raises ImportError\n"
        "import robotnik_pin\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "loaded = [m for m in sys.modules if m == 'meshcat' or m.startswith('meshcat.')]\n"
        "assert loaded == ['meshcat'], loaded  # only our blocking stub\n"
        "print('ok')\n"
    )
    out = _run_python(code)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_core_does_not_import_meshcat_even_when_installed():
    out = _run_python("import sys, robotnik_pin, robotnik_pin.core.trajectory, robotnik_pin.paper.cases\n"
                      "print(sorted(m for m in sys.modules if m.startswith('meshcat')))")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_viz_without_meshcat_says_how_to_install():
    out = _run_python("import sys\nsys.modules['meshcat'] = None\n"
                      "try:\n    import robotnik_pin.views.viz\n"
                      "except ImportError as e:\n    print('ImportError:', e)\n")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ImportError:")
    assert "pip install 'robotnik_pin[viz]'" in out.stdout


# --------------------------------------------------------------------------------------------------
# Fixtures: case C, exported once
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def viz():
    if not HAS_MESHCAT:
        pytest.skip("meshcat not installed (pip install 'robotnik_pin[viz]')")
    import robotnik_pin.views.viz as module

    return module


@pytest.fixture(scope="module")
def robot_geom():
    return load_robot(with_geometry=True)


@pytest.fixture(scope="module")
def case_c(robot_geom):
    """The paper's case C (circle R_c = 2 m), 10 s at dt = 0.01 s."""
    spec = case_motion("C", robot_geom.params)
    return simulate(robot_geom, spec.motion, time_grid(10.0, 0.01), name="case_C")


@pytest.fixture(scope="module")
def exported(viz, robot_geom, case_c, tmp_path_factory):
    path = tmp_path_factory.mktemp("viz") / "case_C.html"
    out = viz.export_html(robot_geom, case_c, path)
    assert out == path
    return path


def _decode_scene(page: str) -> list[dict[str, Any]]:
    import umsgpack

    m = re.search(r'<script type="application/json" id="robotnik-scene">(.*?)</script>', page,
                  re.S)
    assert m, "scene block not found"
    return [umsgpack.unpackb(base64.b64decode(s)) for s in json.loads(m.group(1))]


def _by_type(cmds: list[dict[str, Any]], kind: str) -> dict[str, dict[str, Any]]:
    return {c["path"]: c for c in cmds if c["type"] == kind}


# --------------------------------------------------------------------------------------------------
# The scene
# --------------------------------------------------------------------------------------------------


@needs_meshcat
def test_keyframe_indices(viz):
    t = time_grid(10.0, 0.01)
    idx = viz.keyframe_indices(t, 25.0, 2000)
    assert idx[0] == 0 and idx[-1] == t.size - 1 and idx.size == 251
    np.testing.assert_allclose(np.diff(t[idx]), 0.04, atol=1e-9)
    capped = viz.keyframe_indices(t, 25.0, 50)
    assert capped.size == 50 and capped[-1] == t.size - 1
    assert viz.keyframe_indices(t[:1], 25.0, 10).tolist() == [0]
    assert viz.keyframe_indices(t, 1000.0, 5000).size == t.size  # never more than the samples
    with pytest.raises(InputError, match="fps"):
        viz.keyframe_indices(t, 0.0, 10)
    with pytest.raises(InputError, match="max_frames"):
        viz.keyframe_indices(t, 25.0, 1)


@needs_meshcat
def test_scene_objects_follow_the_urdf(viz, exported, robot_geom):
    cmds = _decode_scene(exported.read_text())
    objects = _by_type(cmds, "set_object")
    robot_nodes = {p: c for p, c in objects.items() if p.startswith("/robotnik/bodies/")}
    visual = robot_geom.visual_model
    links = ET.parse(robot_geom.urdf_path).getroot().findall("link")
    expected = {f"/robotnik/bodies/{link.get('name')}/{link.get('name')}_{k}": v
                for link in links for k, v in enumerate(link.findall("visual"))}
    assert set(robot_nodes) == set(expected) and visual.ngeoms == len(expected) > 9
    # Each shape sits in its body's node at the URDF element's origin (rpy: fixed axes x-y-z).
    transforms = _by_type(cmds, "set_transform")
    for path, element in expected.items():
        origin = element.find("origin")
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in origin.get("rpy").split()]
                                        ).as_matrix()
        T[:3, 3] = [float(v) for v in origin.get("xyz").split()]
        got = np.array(transforms[path]["matrix"]).reshape(4, 4, order="F")
        np.testing.assert_allclose(got, T, atol=1e-6)  # float32
    for geom in visual.geometryObjects:
        link = robot_geom.model.frames[geom.parentFrame].name
        obj = robot_nodes[f"/robotnik/bodies/{link}/{geom.name}"]["object"]
        (g,) = obj["geometries"]
        (mat,) = obj["materials"]
        rgb = [int(c * 255) for c in geom.meshColor[:3]]
        assert mat["color"] == rgb[0] * 65536 + rgb[1] * 256 + rgb[2]
        matrix = np.array(obj["object"]["matrix"]).reshape(4, 4, order="F")
        if type(geom.geometry).__name__ == "Cylinder":
            assert g["type"] == "CylinderGeometry"
            assert g["radiusTop"] == pytest.approx(float(geom.geometry.radius), rel=1e-6)
            assert g["height"] == pytest.approx(2 * float(geom.geometry.halfLength), rel=1e-6)
            # three.js cylinders run along their y axis; the object matrix turns y onto URDF z.
            np.testing.assert_allclose(matrix[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-7)
        else:
            assert g["type"] == "BoxGeometry"
            np.testing.assert_allclose([g["width"], g["height"], g["depth"]],
                                       2 * geom.geometry.halfSide, rtol=1e-6)
            np.testing.assert_allclose(matrix, np.eye(4))
    chassis = robot_nodes["/robotnik/bodies/base_link/base_link_0"]["object"]["materials"][0][
        "color"]
    assert chassis == 0xD85419  # rgba 0.85 0.33 0.10
    contacts = [p for p in objects if p.startswith("/robotnik/contacts/")]
    assert sorted(contacts) == [f"/robotnik/contacts/point_{i}" for i in (10, 11, 12, 13)]
    lines = [p for p, c in objects.items() if c["object"]["object"]["type"] == "Line"]
    assert sorted(lines) == ["/paths/rod_1", *(f"/paths/track_{i}" for i in (14, 15, 16, 17))]
    # Flat ground at z = 0, drawn just below it, with a grid on it.
    assert objects["/grid"]["object"]["object"]["type"] == "LineSegments"
    ground = objects["/ground"]["object"]["geometries"][0]["data"]["attributes"]["position"]
    z = np.frombuffer(ground["array"].data, dtype=np.float32).reshape(-1, 3)[:, 2]
    np.testing.assert_allclose(z, -viz.GROUND_OFFSET, atol=1e-6)


@needs_meshcat
def test_animation_keyframes_are_the_kinematics(exported, robot_geom, case_c):
    """Keyframes reproduce the points' table, and the wheel cylinders lie along the axles."""
    cmds = _decode_scene(exported.read_text())
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert anim["options"]["play"] and anim["options"]["repetitions"] == float("inf")
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    assert len(clips) == 13  # nine bodies (each holding its shapes) and four contact points

    def track(path: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        (tr,) = [t for t in clips[path]["tracks"] if t["name"] == "." + name]
        return (np.array([k["time"] for k in tr["keys"]]),
                np.array([k["value"] for k in tr["keys"]]))

    times, chassis = track("/robotnik/bodies/base_link", "position")
    assert clips["/robotnik/bodies/base_link"]["fps"] == 1  # key times in seconds
    assert times.size == 251 and times[0] == 0 and times[-1] == pytest.approx(10.0)
    idx = np.rint(times / case_c.dt).astype(int)
    np.testing.assert_allclose(chassis, case_c.table[idx, 0, 0, :3], atol=1e-5)  # float32
    for i in (10, 11, 12, 13):
        _, p = track(f"/robotnik/contacts/point_{i}", "position")
        np.testing.assert_allclose(p, case_c.table[idx, 0, i - 1, :3], atol=1e-5)
    objects = _by_type(cmds, "set_object")
    transforms = _by_type(cmds, "set_transform")
    data = robot_geom.model.createData()
    for c in robot_geom.corners:
        path = f"/robotnik/bodies/{c.corner.wheel_link}"
        tyre = f"{path}/{c.corner.wheel_link}_0"
        _, pos = track(path, "position")
        _, quat = track(path, "quaternion")
        np.testing.assert_allclose(pos, case_c.table[idx, 0, c.corner.wheel - 1, :3], atol=1e-5)
        matrix = np.array(objects[tyre]["object"]["object"]["matrix"]).reshape(4, 4, order="F")
        fixed = np.array(transforms[tyre]["matrix"]).reshape(4, 4, order="F")  # in the body
        jid = robot_geom.model.getJointId(c.corner.wheel_joint)
        for k in (0, 100, 250):
            pin.forwardKinematics(robot_geom.model, data, case_c.q[idx[k]])
            axle = data.oMi[jid].rotation[:, 1]  # the wheel turns about its joint's y
            x, y, z, w = quat[k]
            R = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
            cylinder_axis = R @ fixed[:3, :3] @ matrix[:3, :3] @ [0.0, 1.0, 0.0]  # world
            assert abs(cylinder_axis @ axle) == pytest.approx(1.0, abs=1e-5)


@needs_meshcat
def test_terrain_is_drawn_where_it_is(viz, robot_geom, case_c):
    from robotnik_pin.terrain.planes import PlaneTerrain

    slope = PlaneTerrain(normal=(-0.1, 0.0, 1.0))
    cmds = viz.scene_commands(robot_geom, case_c, terrain=slope, fps=5, loop=False)
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert anim["options"]["repetitions"] == 1 and len(anim["animations"]) == 13
    grid = [c for c in cmds if c["path"].lower() == "/grid"]  # no grid on a slope
    assert len(grid) == 1 and grid[0]["type"] == "set_property" and grid[0]["value"] is False
    attrs = _by_type(cmds, "set_object")["/ground"]["object"]["geometries"][0]["data"]
    xyz = np.frombuffer(attrs["attributes"]["position"]["array"].data, np.float32).reshape(-1, 3)
    assert xyz.shape[0] > 4
    np.testing.assert_allclose(xyz[:, 2] + viz.GROUND_OFFSET, slope.height(xyz[:, 0], xyz[:, 1]),
                               atol=1e-5)


@needs_meshcat
def test_a_curved_terrain_is_the_contacts_surface(viz, robot_geom):
    """Case E's bump (a springs run, q with its force unknowns): the drawn ground is the
    contacts' own surface, sampled every 2 cm or finer over the robot's region, and the robot's
    configurations are the first 15 entries of the run's q."""
    from robotnik_pin.core.trajectory import simulate, time_grid
    from robotnik_pin.motion.paths import Line
    from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment, drive
    from robotnik_pin.terrain.contact import SurfaceTerrain
    from robotnik_pin.terrain.surfaces import CosineBump

    bump = SurfaceTerrain(CosineBump(0.05, 0.6, 0.3, y_min=0.0, edge=0.1))
    motion = drive(robot_geom.params, Line(length=1.2), SpeedProfile([SpeedSegment(1.2)], 0.6),
                   terrain=bump)
    traj = simulate(robot_geom, motion, time_grid(2.0, 0.05))
    assert traj.q.shape[1] == robot_geom.nq + 7
    cmds = viz.scene_commands(robot_geom, traj, terrain=bump, fps=5, loop=False)
    attrs = _by_type(cmds, "set_object")["/ground"]["object"]["geometries"][0]["data"]
    xyz = np.frombuffer(attrs["attributes"]["position"]["array"].data, np.float32).reshape(-1, 3)
    np.testing.assert_allclose(xyz[:, 2] + viz.GROUND_OFFSET, bump.height(xyz[:, 0], xyz[:, 1]),
                               atol=1e-6)
    assert xyz[:, 2].max() == pytest.approx(0.05 - viz.GROUND_OFFSET, abs=2e-3)
    steps = np.diff(np.unique(np.round(xyz[:, 0], 6)))
    assert steps.max() <= 0.05


@needs_meshcat
def test_camera_views(viz, robot_geom, case_c):
    chassis = case_c.table[:, 0, 0, :3]
    overview = viz.camera_view(case_c, "overview")
    np.testing.assert_allclose(overview.target[:2], (chassis.min(0) + chassis.max(0))[:2] / 2)
    assert overview.target[2] == pytest.approx(0.0, abs=1e-9) and overview.follow is None
    assert overview.position[2] > 2.0  # above, looking down on the path
    follow = viz.camera_view(case_c, "follow")
    assert follow.follow == "/robotnik/bodies/base_link"
    default = viz.camera_view(case_c)
    assert default.follow == follow.follow
    np.testing.assert_array_equal(default.position, follow.position)
    page = viz.animation_html(robot_geom, case_c, camera="follow", fps=2)
    m = re.search(r'<script type="application/json" id="robotnik-view">(.*?)</script>', page)
    assert json.loads(m.group(1))["follow"] == "/robotnik/bodies/base_link"
    with pytest.raises(InputError, match="camera"):
        viz.animation_html(robot_geom, case_c, camera="sideways")


def _robot_surface_points(robot, q: np.ndarray) -> np.ndarray:
    """World points on every visual shape of the robot at q: box corners, cylinder rims."""
    visual = robot.visual_model
    data, gdata = robot.model.createData(), pin.GeometryData(visual)
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, visual, gdata)
    pts = []
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    ring = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    for g, geom in enumerate(visual.geometryObjects):
        M, shape = gdata.oMg[g], geom.geometry
        if type(shape).__name__ == "Box":
            local = signs * np.asarray(shape.halfSide)
        else:  # cylinder about its local z
            r, h = float(shape.radius), float(shape.halfLength)
            local = np.array([[r * np.cos(a), r * np.sin(a), z] for a in ring for z in (-h, h)])
        pts.append(M.translation + local @ M.rotation.T)
    return np.concatenate(pts)


def _screen(points: np.ndarray, eye: np.ndarray, target: np.ndarray, fov_deg: float,
            aspect: float) -> np.ndarray:
    """Normalized screen coordinates (−1..1 inside the view) of a pinhole camera, z up."""
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = points - eye
    depth = d @ f
    assert np.all(depth > 0.0), "part of the robot is behind the camera"
    t = np.tan(np.radians(fov_deg) / 2)
    return np.column_stack([(d @ r) / depth / (t * aspect), (d @ u) / depth / t])


@needs_meshcat
@pytest.mark.parametrize("name", ["A", "B", "C", "D"])
def test_default_cameras_frame_the_robot_at_the_start(viz, robot_geom, name):
    """The page's default view and the live viewer's camera see the whole robot, and large.

    Every corner of every visual shape at the first sample projects inside a 1280 × 800 view
    with meshcat's 75° vertical field of view (pinhole model written here), and the robot
    spans at least 40 % of the view's height; the orbit target is within 0.2 m of the chassis
    CM. The live viewer looks at the world origin (meshcat cannot move its target), where each
    paper case starts.
    """
    spec = case_motion(name, robot_geom.params)
    traj = simulate(robot_geom, spec.motion, time_grid(1.0, 0.05), name=f"case_{name}")
    pts = _robot_surface_points(robot_geom, traj.q[0])
    view = viz.camera_view(traj)
    assert np.linalg.norm(view.target - traj.table[0, 0, 0, :3]) <= 0.2
    live = viz._live_camera_commands(traj)
    (cmd,) = live
    assert cmd["path"] == "/Cameras/default/rotated/<object>" and cmd["property"] == "position"
    x, y_up, minus_y = cmd["value"]  # three.js' y-up world
    live_eye = np.array([x, -minus_y, y_up])
    for eye, target in ((view.position, view.target), (live_eye, np.zeros(3))):
        s = _screen(pts, eye, target, viz.CAMERA_FOV, 1280 / 800)
        assert np.all(np.abs(s) <= 0.95), np.abs(s).max(axis=0)
        assert np.ptp(s[:, 1]) / 2 >= 0.4 and np.ptp(s[:, 0]) / 2 >= 0.3, np.ptp(s, axis=0) / 2


@needs_meshcat
def test_robot_loaded_without_geometry_works(viz, case_c):
    bare = load_robot()
    assert bare.visual_model is None
    cmds = viz.scene_commands(bare, case_c, fps=2)
    n_visuals = len(ET.parse(bare.urdf_path).getroot().findall("link/visual"))
    assert sum(p.startswith("/robotnik/bodies/") for p in _by_type(cmds, "set_object")) == n_visuals


# --------------------------------------------------------------------------------------------------
# The standalone file, read as text
# --------------------------------------------------------------------------------------------------


class _Fetchables(html.parser.HTMLParser):
    """Collects what an HTML parser sees as a fetchable reference, outside script text."""

    URL_ATTRS: ClassVar[set[str]] = {"src", "href", "srcset", "poster", "data", "action",
                                     "formaction", "background", "xlink:href", "manifest",
                                     "ping", "cite", "longdesc"}
    FETCHING_TAGS: ClassVar[set[str]] = {"link", "img", "iframe", "frame", "object", "embed",
                                         "video", "audio", "source", "track", "image", "base",
                                         "input"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.refs: list[tuple[str, str, str]] = []
        self.tags: list[str] = []
        self.scripts: list[dict[str, str | None]] = []
        self.css: list[str] = []
        self._in_style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        for name, value in attrs:
            if name in self.URL_ATTRS:
                self.refs.append((tag, name, value or ""))
            if name == "style" and value:
                self.css.append(value)
            if name == "http-equiv" and (value or "").lower() == "refresh":
                self.refs.append((tag, name, value or ""))
        if tag == "script":
            self.scripts.append(dict(attrs))
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self.css.append(data)


@needs_meshcat
def test_export_is_standalone_and_small(viz, exported):
    """The file inlines meshcat's bundle and references nothing a browser would fetch.

    What a browser fetches from a page: URLs in fetching attributes (src, href, srcset, …) of
    the markup, CSS ``url(…)`` and ``@import``, a meta refresh, and URLs the scripts request at
    run time. The first three are parsed here; for the scripts, our own code and scene data must
    hold no URL at all, and the bundle must be meshcat's, byte for byte, whose only URL strings
    are XML namespace names (never fetched). The browser test below checks what is really
    fetched.
    """
    page = exported.read_text()
    size = exported.stat().st_size
    assert size < MAX_HTML_BYTES, f"{size} bytes"
    bundle = viz.meshcat_bundle()
    assert len(bundle) > 500_000 and bundle in page  # inlined, unmodified

    parser = _Fetchables()
    parser.feed(page)
    assert parser.refs == [], parser.refs
    assert not set(parser.tags) & _Fetchables.FETCHING_TAGS, parser.tags
    assert all("src" not in s for s in parser.scripts), parser.scripts
    for css in parser.css:
        assert "@import" not in css
        assert all(u.strip("'\" ").startswith("data:")
                   for u in re.findall(r"url\(([^)]*)\)", css)), css

    outside = page.replace(bundle, "")
    assert not re.search(r"https?:|wss?:|//[a-z0-9.-]+\.[a-z]{2,}/", outside, re.I)
    assert set(re.findall(r"https?://[^\s\"'`)\\]+", bundle)) <= {"http://www.w3.org/1999/xhtml"}

    def strings(x: Any):
        if isinstance(x, str):
            yield x
        elif isinstance(x, dict):
            for k, v in x.items():
                yield from strings(k)
                yield from strings(v)
        elif isinstance(x, list):
            for v in x:
                yield from strings(v)

    for cmd in _decode_scene(page):
        for s in strings(cmd):
            assert not re.match(r"\s*(https?:|wss?:|//|ftp:|file:)", s, re.I), s


@needs_meshcat
def test_export_writes_atomically(viz, robot_geom, case_c, exported, tmp_path):
    target = tmp_path / "deep" / "dir" / "anim.html"
    viz.export_html(robot_geom, case_c, target, fps=2, title="tiny <case>")
    first = target.read_text()
    assert "<title>robotnik_pin — tiny &lt;case&gt;</title>" in first
    with pytest.raises(InputError, match="fps"):
        viz.export_html(robot_geom, case_c, target, fps=-1.0)
    assert target.read_text() == first  # a failed export leaves the old file
    assert [p.name for p in target.parent.iterdir()] == ["anim.html"]  # no temporary left
    # max_frames bounds the size: 251 → 10 keyframes saves about 1 kB per keyframe.
    small = viz.export_html(robot_geom, case_c, tmp_path / "small.html", max_frames=10)
    assert small.stat().st_size < exported.stat().st_size - 200_000


@needs_meshcat
def test_bad_inputs(viz, robot_geom, case_c):
    with pytest.raises(InputError, match="Trajectory"):
        viz.scene_commands(robot_geom, case_c.q)
    frame = viz.iframe_html('<p title="x">a & b</p>', height=300)
    assert frame.startswith('<iframe srcdoc="&lt;p title=&quot;x&quot;&gt;a &amp; b')
    assert "height: 300px" in frame


# --------------------------------------------------------------------------------------------------
# The standalone file in a real browser, offline
# --------------------------------------------------------------------------------------------------


class DevTools:
    """A minimal Chrome DevTools Protocol client over ``--remote-debugging-pipe``.

    Chromium reads NUL-terminated JSON commands on fd 3 and writes replies and events on fd 4;
    no port is opened and no extra package is needed.
    """

    def __init__(self, argv: list[str], log: Path) -> None:
        to_child_r, self._w = os.pipe()
        self._r, from_child_w = os.pipe()

        def wire_fds() -> None:  # in the child, before exec: pipes onto fds 3 and 4
            a = fcntl.fcntl(to_child_r, fcntl.F_DUPFD, 100)
            b = fcntl.fcntl(from_child_w, fcntl.F_DUPFD, 100)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self._log_path = log
        self._log = log.open("wb")
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, close_fds=False,
                                     preexec_fn=wire_fds)
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []

    def _read(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("no message from Chromium")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                self._log.flush()
                tail = self._log_path.read_text(errors="replace")[-2000:]
                raise EOFError(f"Chromium closed the DevTools pipe; its log ends:\n{tail}")
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 20.0) -> dict[str, Any]:
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str, timeout: float = 20.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        seen = len(self.events)
        while True:
            for ev in self.events[seen:]:
                if ev.get("method") == method:
                    return ev
            seen = len(self.events)
            self.events.append(self._read(deadline))

    def evaluate(self, session: str, expression: str, timeout: float = 20.0) -> Any:
        res = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                             "awaitPromise": True}, session, timeout)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=10)
        except (RuntimeError, TimeoutError, EOFError, OSError):
            pass
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._w)
        os.close(self._r)
        self._log.close()


def chromium_argv(chromium: str, profile: Path, netlog: Path, blackhole_port: int) -> list[str]:
    """The command line: headless, SwiftShader WebGL, and no way off the machine.

    ``--proxy-server`` sends every HTTP(S)/WebSocket request, loopback included
    (``<-loopback>``), to a local port that refuses connections; ``--host-resolver-rules``
    answers every name lookup "not found" without asking a DNS server; QUIC and non-proxied
    WebRTC UDP are off. ``--log-net-log`` records every request and socket the network stack
    sees, for the test to prove none went elsewhere.
    """
    return [
        chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--disable-extensions", "--disable-default-apps",
        "--disable-features=NetworkTimeServiceQuerying,OptimizationHints,MediaRouter",
        f"--user-data-dir={profile}",
        "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        f"--proxy-server=http://127.0.0.1:{blackhole_port}", "--proxy-bypass-list=<-loopback>",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
        "--force-webrtc-ip-handling-policy=disable_non_proxied_udp",
        f"--log-net-log={netlog}", "--net-log-capture-mode=Everything",
        "--remote-debugging-pipe", "--window-size=1024,768", "about:blank",
    ]


def _hsv(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (degrees), saturation, value of an (H, W, 3) uint8 image."""
    x = rgb.astype(float) / 255.0
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    v = x.max(axis=-1)
    c = v - x.min(axis=-1)
    s = np.where(v > 0, c / np.where(v > 0, v, 1), 0.0)
    safe = np.where(c > 0, c, 1.0)
    h = np.select([c == 0, v == r, v == g],
                  [0.0, ((g - b) / safe) % 6.0, (b - r) / safe + 2.0],
                  (r - g) / safe + 4.0) * 60.0
    return h, s, v


def chassis_orange_pixels(png: bytes) -> int:
    """Pixels in a tolerant band around the chassis orange, whatever the lighting.

    The URDF colour rgba (0.85, 0.33, 0.10) has hue 19°, saturation 0.88; Phong shading under
    white lights scales its value and adds some white, so: hue 8–35°, saturation ≥ 0.5,
    value ≥ 0.3 (the red contact spheres, hue ≈ 0°, and everything else in the scene are out).
    """
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    h, s, v = _hsv(rgb)
    return int(np.count_nonzero((h >= 8) & (h <= 35) & (s >= 0.5) & (v >= 0.3)))


def test_chassis_colour_band_contains_the_urdf_colour():
    rgb = np.array([[[int(c * 255) for c in CHASSIS_RGBA[:3]],
                     [min(255, int(c * 255 * 1.25)) for c in CHASSIS_RGBA[:3]],
                     [int(c * 255 * 0.45) for c in CHASSIS_RGBA[:3]]]], dtype=np.uint8)
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    assert chassis_orange_pixels(buf.getvalue()) == 3
    h, _, _ = _hsv(np.array([[[0xE0, 0x10, 0x10], [0x1E, 0x90, 0xFF]]], dtype=np.uint8))
    assert h[0, 0] < 8 and h[0, 1] > 200  # contact red, path blue: outside the band


def _is_loopback(address: str) -> bool:
    host = address.rsplit(":", 1)[0].strip("[]")
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def netlog_traffic(netlog: Path) -> dict[str, list[str]]:
    """What a Chromium net log says went towards the network.

    Returns lists of: ``urls`` requested (any scheme the network stack handles), ``dns``
    transactions (queries sent to a DNS server), ``tcp`` connection attempts (remote
    address: a SYN was sent there) and ``udp`` datagrams sent (remote address). A UDP
    ``connect()`` alone sends nothing (Chromium does one to a public IPv6 address to probe
    IPv6 reachability), so UDP counts only when bytes were sent.
    """
    log = json.loads(netlog.read_text())
    names = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    out: dict[str, list[str]] = {"urls": [], "dns": [], "tcp": [], "udp": []}
    udp_peer: dict[int, str] = {}
    for ev in log["events"]:
        name = names.get(ev["type"], "")
        params = ev.get("params") or {}
        address = params.get("address")
        if name == "URL_REQUEST_START_JOB" and "url" in params:
            out["urls"].append(params["url"])
        elif name.startswith("DNS_TRANSACTION"):
            out["dns"].append(json.dumps(params))
        elif name == "TCP_CONNECT_ATTEMPT" and isinstance(address, str):
            out["tcp"].append(address)
        elif name == "UDP_CONNECT" and isinstance(address, str):
            udp_peer[ev["source"]["id"]] = address
        elif name == "UDP_BYTES_SENT":
            out["udp"].append(address or udp_peer.get(ev["source"]["id"], "unknown"))
    return out


LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:")


@needs_meshcat
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed "
                    "(apt-get install chromium); the browser test needs /usr/bin/chromium")
def test_export_renders_offline_in_chromium(exported, case_c, tmp_path):
    """Open the export from file:// in headless Chromium with the network shut.

    (a) WebGL drew the robot: the screenshot is not blank and shows the chassis orange, which
    disappears when the robot's node is hidden. (b) Nothing was requested: the DevTools Network
    domain sees no request from the page but file:/data: URLs (a control page with a remote
    image proves the detector works), and the net log of the whole browser shows no DNS query
    and no socket to anything but loopback.
    """
    started = time.monotonic()
    control = tmp_path / "control.html"
    control.write_text('<!DOCTYPE html><img src="http://robotnik-pin-control.invalid/x.png">')
    netlog = tmp_path / "netlog.json"
    blackhole = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    blackhole.bind(("127.0.0.1", 0))  # bound, never listening: connections are refused
    argv = chromium_argv(CHROMIUM, tmp_path / "profile", netlog, blackhole.getsockname()[1])
    browser = DevTools(argv, tmp_path / "chromium.log")
    try:
        target = browser.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        sess = browser.call("Target.attachToTarget",
                            {"targetId": target, "flatten": True})["sessionId"]
        for method in ("Network.enable", "Page.enable", "Runtime.enable"):
            browser.call(method, session=sess)
        browser.call("Emulation.setDeviceMetricsOverride", {
            "width": 1024, "height": 768, "deviceScaleFactor": 1, "mobile": False}, sess)
        first_event = len(browser.events)
        browser.call("Page.navigate", {"url": exported.as_uri()}, sess)
        browser.wait_event("Page.loadEventFired", timeout=30)
        assert browser.evaluate(sess, "document.body.getAttribute('data-robotnik-commands')")
        aim = browser.evaluate(sess, """(() => {
            const v = robotnikViewer, p = new MeshCat.THREE.Vector3();
            v.scene_tree.find(['robotnik', 'bodies', 'base_link']).object.getWorldPosition(p);
            return [v.controls.target.toArray(), v.camera.position.toArray(), p.toArray()];
            })()""")
        gl = browser.evaluate(sess, """(() => {
            const gl = document.querySelector('#meshcat-pane canvas').getContext('webgl2');
            const info = gl && gl.getExtension('WEBGL_debug_renderer_info');
            return info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : String(gl); })()""")
        deadline = time.monotonic() + 20
        while browser.evaluate(sess, "robotnikViewer.animator.time") < 1.0:  # it plays
            assert time.monotonic() < deadline, "the animation does not advance"
            time.sleep(0.1)
        shot = base64.b64decode(browser.call("Page.captureScreenshot", {"format": "png"},
                                             sess)["data"])
        browser.evaluate(sess, """new Promise(done => {
            robotnikViewer.scene_tree.find(['robotnik']).object.visible = false;
            robotnikViewer.set_dirty();
            requestAnimationFrame(() => requestAnimationFrame(() => done(true))); })""")
        hidden = base64.b64decode(browser.call("Page.captureScreenshot", {"format": "png"},
                                               sess)["data"])
        page_events = browser.events[first_event:]

        browser.call("Page.navigate", {"url": control.as_uri()}, sess)
        browser.wait_event("Page.loadEventFired", timeout=30)
        control_events = browser.events[first_event + len(page_events):]
    finally:
        browser.close()
        blackhole.close()
    (tmp_path / "screenshot.png").write_bytes(shot)

    # (a) the robot was drawn by WebGL
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(shot)).convert("RGB"))
    assert rgb.shape == (768, 1024, 3)
    assert rgb.std() > 10 and len(np.unique(rgb.reshape(-1, 3), axis=0)) > 200, "blank"
    assert "SwiftShader" in str(gl) or "ANGLE" in str(gl), gl
    view = json.loads(re.search(r'id="robotnik-view">(.*?)</script>',
                                exported.read_text()).group(1))
    # The page aimed the camera, and it follows the chassis: camera − target as exported, and
    # the target keeps its offset from the chassis node (three.js y-up: (x, y, z) ↦ (x, z, −y)).
    def y_up(v):
        return np.array([v[0], v[2], -v[1]])

    target, camera, chassis = (np.array(a) for a in aim)
    offset = np.array(view["position"]) - np.array(view["target"])
    np.testing.assert_allclose(camera - target, y_up(offset), atol=1e-5)
    start_offset = np.array(view["target"]) - case_c.table[0, 0, 0, :3]
    np.testing.assert_allclose(target - chassis, y_up(start_offset), atol=0.05)
    orange = chassis_orange_pixels(shot)
    assert orange >= 300, f"only {orange} chassis-orange pixels"
    assert chassis_orange_pixels(hidden) < 0.05 * orange, "the orange is not the robot's"
    exceptions = [e for e in page_events if e.get("method") == "Runtime.exceptionThrown"]
    assert not exceptions, exceptions

    # (b) no request from the page, and none off the machine
    def requested(events: list[dict[str, Any]]) -> list[str]:
        return [e["params"]["request"]["url"] for e in events
                if e.get("method") == "Network.requestWillBeSent"]

    page_urls = requested(page_events)
    assert exported.as_uri() in page_urls  # the detector sees the page's own load
    assert all(u.startswith(LOCAL_SCHEMES) for u in page_urls), page_urls
    assert not [e for e in page_events if e.get("method") == "Network.webSocketCreated"]
    assert "http://robotnik-pin-control.invalid/x.png" in requested(control_events)

    traffic = netlog_traffic(netlog)
    assert "http://robotnik-pin-control.invalid/x.png" in traffic["urls"]  # the log is read
    assert traffic["tcp"], "no TCP attempt logged: the control request should reach the proxy"
    assert traffic["dns"] == [], traffic["dns"]
    assert all(_is_loopback(a) for a in traffic["tcp"]), traffic["tcp"]
    assert all(_is_loopback(a) for a in traffic["udp"]), traffic["udp"]
    assert time.monotonic() - started < 60


# --------------------------------------------------------------------------------------------------
# The live viewer (a local meshcat server)
# --------------------------------------------------------------------------------------------------


@needs_meshcat
def test_live_viewer(viz, robot_geom, case_c):
    viewer, url = viz.start_viewer(robot_geom)
    try:
        assert re.match(r"http://127\.0\.0\.1:\d+/static/", url)
        with urllib.request.urlopen(url, timeout=10) as resp:  # the server serves the viewer
            assert b"MeshCat" in resp.read()
        start = time.monotonic()
        viewer.play(case_c.q[:31], dt=0.01, max_fps=50.0)  # 0.3 s, every second sample
        assert 0.25 < time.monotonic() - start < 5.0
        with pytest.raises(InputError, match="dt"):
            viewer.play(case_c.q)
        viewer.set_animation(case_c, fps=5)
        page = viewer.visualizer.viewer.static_html()  # the scene the server stored
        assert "MeshCat.Viewer" in page
        import umsgpack

        stored = [umsgpack.unpackb(base64.b64decode(b)) for b in
                  re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page)]
        objects = {c["path"] for c in stored if c["type"] == "set_object"}
        (anim,) = [c for c in stored if c["type"] == "set_animation"]
        targets = {a["path"] for a in anim["animations"]}
        n_shapes = robot_geom.visual_model.ngeoms
        assert len(targets) == n_shapes + 4 and targets <= objects  # what Pinocchio loaded
        assert sum("/visuals/" in t for t in targets) == n_shapes
        zmq_url = viewer.visualizer.viewer.window.zmq_url
        assert viz.view_trajectory(robot_geom, case_c, zmq_url=zmq_url) == url
    finally:
        viewer.close()
    assert viewer.visualizer.viewer.window.server_proc.poll() is not None


@needs_meshcat
def test_view_a_scenario_on_its_terrain(tmp_path, capsys):
    """`robotnik-pin view SCENARIO.toml --no-wait` solves the scenario on its terrain and serves
    it (the ground drawn from the scenario's surface)."""
    from robotnik_pin.cli import main

    (tmp_path / "bump.toml").write_text(
        'name = "bump"\ndt = 0.05\n[terrain]\nkind = "bump"\nheight = 0.03\nlength = 0.5\n'
        'x_start = 0.3\n[[section]]\nkind = "line"\nlength = 0.8\nspeed = 0.5\n')
    assert main(["view", str(tmp_path / "bump.toml"), "--no-wait"]) == 0
    assert re.search(r"meshcat viewer: http://127\.0\.0\.1:\d+/static/", capsys.readouterr().out)
    with pytest.raises(SystemExit) as info:  # neither a case nor a scenario file
        main(["view", "E"])
    assert info.value.code == 2 and "expected A, B, C, D or a scenario file" in (
        capsys.readouterr().err)
