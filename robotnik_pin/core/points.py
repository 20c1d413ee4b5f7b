"""The paper's table: 17 significant points × (x, y, z, φ, θ, ψ), with first and second derivatives.

Points (DESIGN §1): 1 chassis CM; 2–5 rocker CMs; 6–9 wheel centres (axles B, the wheels' CMs);
10–13 the contact points A, H, J, N on the tyres of wheels 6–9 (orientation of their wheel);
14–17 the matching points on the ground (orientation: the ground's, zero angles).

Positions and their derivatives are exact: Pinocchio frame velocities and classical accelerations
(``LOCAL_WORLD_ALIGNED``) for points 1–9, and the time derivatives of the geometric contact point
(:meth:`Terrain.contact_point_rates`) for 10–17. Angles are Z-Y-X for points 1–5 and 14–17, Z-X-Y
(yaw, spin θ, camber ψ) for 6–13; see :mod:`robotnik_pin.util.rotations`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robotnik_pin.core.kinematics import Kinematics
from robotnik_pin.exceptions import InputError
from robotnik_pin.robot.model import POINT_ANGLE_SEQUENCE, RobotModel
from robotnik_pin.terrain.planes import Terrain
from robotnik_pin.util.rotations import AngleUnwrapper, angle_rates, angles_from_matrix, cross, unwrap_angles

__all__ = [
    "COORDINATES",
    "NUM_FRAMES",
    "NUM_POINTS",
    "SLIP_COLUMNS",
    "PointKinematics",
    "contact_point_kinematics",
    "empty_point_kinematics",
    "fill_point_kinematics",
    "fill_point_kinematics_from_jacobians",
    "point_frames",
    "point_kinematics",
    "point_placements",
    "points_from_frames",
    "points_table",
    "rocker_point_kinematics",
    "significant_points",
    "wheel_slip",
]

NUM_POINTS = 17
#: Points 1–9 are model frames (chassis, rocker CMs, wheel centres); 10–17 are computed.
NUM_FRAMES = 9
COORDINATES = ("x", "y", "z", "phi", "theta", "psi")
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_SEQUENCE_POINTS = {seq: [i for i, s in enumerate(POINT_ANGLE_SEQUENCE) if s == seq]
                    for seq in ("zyx", "zxy")}
# The same points as a slice where they are contiguous (a view instead of a gathered copy).
_SEQUENCE_INDEX: dict[str, list[int] | slice] = {
    seq: (slice(idx[0], idx[-1] + 1) if idx == list(range(idx[0], idx[-1] + 1)) else idx)
    for seq, idx in _SEQUENCE_POINTS.items()}


@dataclass
class PointKinematics:
    """Raw kinematics of the 17 points at one or many configurations (leading axes ...).

    Attributes:
        position: (..., 17, 3) m.
        rotation: (..., 17, 3, 3).
        velocity: (..., 17, 3) m/s.
        omega: (..., 17, 3) world angular velocity, rad/s.
        acceleration: (..., 17, 3) m/s².
        alpha: (..., 17, 3) world angular acceleration, rad/s².
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    acceleration: np.ndarray
    alpha: np.ndarray


def point_kinematics(robot: RobotModel, terrain: Terrain, q: np.ndarray, v: np.ndarray,
                     a: np.ndarray) -> PointKinematics:
    """Kinematics of the 17 points at (q, v, a). Overwrites ``robot.data``."""
    pk = empty_point_kinematics(())
    fill_point_kinematics(robot, terrain, q, v, a, pk, ())
    return pk


def empty_point_kinematics(shape: tuple[int, ...]) -> PointKinematics:
    """Zero-filled :class:`PointKinematics` with leading axes ``shape`` (a buffer to fill)."""
    vec = (*shape, NUM_POINTS, 3)
    return PointKinematics(np.zeros(vec), np.zeros((*shape, NUM_POINTS, 3, 3)), np.zeros(vec),
                           np.zeros(vec), np.zeros(vec), np.zeros(vec))


def fill_point_kinematics(robot: RobotModel, terrain: Terrain, q: np.ndarray, v: np.ndarray,
                          a: np.ndarray, out: PointKinematics, index: int | tuple[()], *,
                          contacts: bool = True) -> None:
    """Write the kinematics of the 17 points at (q, v, a) into ``out[index]``, in place.

    Every entry of ``out[index]`` is overwritten, so a buffer can be reused from one configuration
    (or one chunk of a trajectory) to the next. Overwrites ``robot.data``.

    Args:
        robot: The robot.
        terrain: The ground (contact points 10–17).
        q: Configuration (15,).
        v: Velocity (14,).
        a: Acceleration (14,).
        out: Buffer whose arrays have leading axes that ``index`` selects, e.g. (chunk, 17, 3).
        index: Row of the buffer (``()`` for a buffer of one configuration).
        contacts: Also points 10–17; ``False`` writes points 1–9 only, for
            :func:`contact_point_kinematics` to complete many rows at once.
    """
    m, d = robot.model, robot.data
    pin.forwardKinematics(m, d, q, v, a)
    pin.updateFramePlacements(m, d)
    pos, rot = out.position[index], out.rotation[index]
    vel, omg = out.velocity[index], out.omega[index]
    acc, alp = out.acceleration[index], out.alpha[index]
    for i, fid in enumerate(robot.point_frames):
        M = d.oMf[fid]
        pos[i] = M.translation
        rot[i] = M.rotation
        fv = pin.getFrameVelocity(m, d, fid, _LWA)
        fa = pin.getFrameClassicalAcceleration(m, d, fid, _LWA)
        vel[i], omg[i] = fv.linear, fv.angular
        acc[i], alp[i] = fa.linear, fa.angular
    if contacts:
        contact_point_kinematics(robot, terrain, out, index)


def point_frames(kin: Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Placements, Jacobians and drift accelerations of the frames of points 1–9 at (q, v) of ``kin``.

    A :class:`Kinematics` built with ``all_points=True`` holds them already (its :attr:`H`,
    :attr:`J`, :attr:`A0`, no copy); otherwise the four rocker CMs' are read from the same
    ``robot.data`` and stacked with the chassis' and wheels'.

    Args:
        kin: Kinematics after ``update(q)`` then ``update_velocity(v)``, the last calls on
            ``robot.data``.

    Returns:
        (H (9, 4, 4) world placements, J (9, 6, nv) ``LOCAL_WORLD_ALIGNED`` frame Jacobians,
        A0 (9, 6) classical accelerations at zero joint acceleration), index i ↔ point i + 1.
    """
    if len(kin.frames) == NUM_FRAMES:
        return kin.H, kin.J, kin.A0
    robot, m, d = kin.robot, kin.model, kin.data
    H = np.empty((NUM_FRAMES, 4, 4))
    J = np.empty((NUM_FRAMES, 6, robot.nv))
    A0 = np.empty((NUM_FRAMES, 6))
    H[0], J[0], A0[0] = kin.H[0], kin.J[0], kin.A0[0]
    H[5:9], J[5:9], A0[5:9] = kin.H[kin.wheel_rows], kin.J[kin.wheel_rows], kin.A0[kin.wheel_rows]
    for r, c in enumerate(robot.corners, start=1):
        H[r] = d.oMf[c.rocker_frame].homogeneous
        J[r] = pin.getFrameJacobian(m, d, c.rocker_frame, _LWA)
        A0[r] = pin.getFrameClassicalAcceleration(m, d, c.rocker_frame, _LWA).vector
    return H, J, A0


def points_from_frames(H: np.ndarray, J: np.ndarray, A0: np.ndarray, v: np.ndarray,
                       a: np.ndarray, points: slice | list[int] = slice(0, NUM_FRAMES)
                       ) -> PointKinematics:
    """Points of many configurations at once from their frames (:func:`point_frames`).

    The velocity of point i is J_i·v and its classical acceleration J_i·a + A0_i (its classical
    acceleration at a = 0), with J_i its ``LOCAL_WORLD_ALIGNED`` frame Jacobian: no second
    forward-kinematics pass, one batched product for a whole chunk. The other points are zeros,
    left to :func:`rocker_point_kinematics` and :func:`contact_point_kinematics`.

    Args:
        H: (..., F, 4, 4) world placements of the frames.
        J: (..., F, 6, nv) their frame Jacobians.
        A0: (..., F, 6) their drift accelerations.
        v: (..., nv) velocities.
        a: (..., nv) accelerations.
        points: The points' indices (0-based) of the F frames: default points 1–9; e.g.
            ``[0, 5, 6, 7, 8]`` for the chassis and the wheels.

    Returns:
        :class:`PointKinematics` with leading axes (...).
    """
    lead = H.shape[:-3]
    nf = H.shape[-3]
    pk = empty_point_kinematics(lead)
    nv = J.shape[-1]
    flat = J.reshape(*lead, nf * 6, nv)  # one (6F × nv) product per configuration
    V = (flat @ v[..., :, None]).reshape(*lead, nf, 6)
    A = (flat @ a[..., :, None]).reshape(*lead, nf, 6) + A0
    pk.position[..., points, :] = H[..., :3, 3]
    pk.rotation[..., points, :, :] = H[..., :3, :3]
    pk.velocity[..., points, :], pk.omega[..., points, :] = V[..., :3], V[..., 3:]
    pk.acceleration[..., points, :], pk.alpha[..., points, :] = A[..., :3], A[..., 3:]
    return pk


class _RockerGeometry:
    """The constant placements of :func:`rocker_point_kinematics`, from the model, per corner.

    Attributes:
        chassis: (R, t) of point 1's frame in the root (free-flyer) joint.
        corners: Per corner: (point index, q index, v index, R_j, t_j of the rocker joint in the
            root joint, the joint's unit axis u in its own frame, R_c, t_c of the rocker CM frame
            in the rocker joint).
    """

    def __init__(self, robot: RobotModel) -> None:
        m = robot.model
        frame1 = m.frames[robot.chassis_frame]
        root = frame1.parentJoint
        self.chassis = (frame1.placement.rotation.copy(), frame1.placement.translation.copy())
        self.corners = []
        for c in robot.corners:
            fr = m.frames[c.rocker_frame]
            jid = fr.parentJoint
            joint = m.joints[jid]
            if m.parents[jid] != root or joint.idx_q != c.rocker_q:
                raise InputError(f"the rocker CM frame {fr.name!r} must sit on a rocker joint of "
                                 f"the chassis", name="robot")
            kind = joint.shortname()
            if kind in ("JointModelRX", "JointModelRY", "JointModelRZ"):
                u = np.eye(3)["XYZ".index(kind[-1])]
            elif kind == "JointModelRevoluteUnaligned":
                u = np.asarray(joint.axis, dtype=float)
            else:
                raise InputError(f"rocker joint {m.names[jid]!r} is a {kind}, not a revolute "
                                 f"joint", name="robot")
            Mj = m.jointPlacements[jid]
            self.corners.append((robot.point_frames.index(c.rocker_frame), c.rocker_q, c.rocker_v,
                                 Mj.rotation.copy(), Mj.translation.copy(), u,
                                 fr.placement.rotation.copy(), fr.placement.translation.copy()))
        # the same, stacked over the corners (c = 4): indices and (c, 3[, 3]) arrays
        cols = list(zip(*self.corners, strict=True))
        self.index, self.iq, self.iv = (list(x) for x in cols[:3])
        self.Rj, self.tj, self.u, self.Rc, self.tc = (np.array(x) for x in cols[3:])
        K = np.zeros((len(self.corners), 3, 3))
        u0, u1, u2 = self.u[:, 0], self.u[:, 1], self.u[:, 2]
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -u2, u1, -u0
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = u2, -u1, u0
        self.K, self.KK = K, K @ K  # [u]× and [u]×²: Rot(u, q) = I + sin q·K + (1 − cos q)·K²


_ROCKER_GEOMETRY: dict[int, tuple[RobotModel, _RockerGeometry]] = {}


def _rocker_geometry(robot: RobotModel) -> _RockerGeometry:
    hit = _ROCKER_GEOMETRY.get(id(robot))
    if hit is None or hit[0] is not robot:
        hit = _ROCKER_GEOMETRY[id(robot)] = (robot, _RockerGeometry(robot))
    return hit[1]


def rocker_point_kinematics(robot: RobotModel, pk: PointKinematics, q: np.ndarray,
                            v: np.ndarray, a: np.ndarray) -> None:
    """Fill points 2–5 (the rocker CMs) of ``pk`` from its point 1 and the rocker joints' q, v, a.

    Vectorised over the leading axes, with no call to Pinocchio (docs/kinematics.md,
    "Significant points and their derivatives"). Each rocker r turns about its pivot, fixed on
    the chassis: with the chassis frame (R₁, p₁), its root-joint placement (R_0, t_0) = (R₁R_1ᵀ,
    p₁ − R_0 t_1), the rocker joint's placement (R_j, t_j) in the root joint, its axis u and
    angle q_r, and the CM frame's placement (R_c, t_c) in the rocker joint:

    - pivot p_v = p_0 + R_0 t_j, axis e = R_0 R_j u (world), R_r = R_0 R_j Rot(u, q_r),
      p = p_v + R_r t_c, R = R_r R_c;
    - ω_r = ω₁ + q̇_r e, ṗ = ṗ₁ + ω₁ × (p_v − p₁) + ω_r × (p − p_v);
    - α_r = α₁ + q̈_r e + q̇_r ω₁ × e,
      p̈ = p̈₁ + α₁ × d₁ + ω₁ × (ω₁ × d₁) + α_r × d_r + ω_r × (ω_r × d_r),
      d₁ = p_v − p₁, d_r = p − p_v (classical accelerations, as the frames' of points 1 and 6–9).

    Args:
        robot: The robot (its model's placements and the rocker joints' indices).
        pk: Point kinematics with leading axes (...); point 1 (index 0) filled.
        q, v, a: (..., nq), (..., nv), (..., nv) configurations, velocities, accelerations.
    """
    geo = _rocker_geometry(robot)
    lead = pk.position.shape[:-2]
    N = int(np.prod(lead))
    pos, rot = pk.position.reshape(N, NUM_POINTS, 3), pk.rotation.reshape(N, NUM_POINTS, 3, 3)
    vel, omg = pk.velocity.reshape(N, NUM_POINTS, 3), pk.omega.reshape(N, NUM_POINTS, 3)
    acc, alp = pk.acceleration.reshape(N, NUM_POINTS, 3), pk.alpha.reshape(N, NUM_POINTS, 3)
    q, v, a = (np.asarray(x, dtype=float).reshape(N, -1) for x in (q, v, a))
    p1, w1, al1 = pos[:, None, 0], omg[:, None, 0], alp[:, None, 0]  # (N, 1, 3)
    Rc1, tc1 = geo.chassis
    R0 = rot[:, 0] @ Rc1.T
    p0 = pos[:, 0] - R0 @ tc1
    Rb = R0[:, None] @ geo.Rj  # (N, c, 3, 3): the rocker joints' frames at q_r = 0
    e = (Rb @ geo.u[:, :, None])[..., 0]  # the axes, world
    pv = p0[:, None] + (R0[:, None] @ geo.tj[:, :, None])[..., 0]  # the pivots
    ang = q[:, geo.iq]
    s, c = np.sin(ang)[..., None, None], np.cos(ang)[..., None, None]
    Rr = Rb @ (np.eye(3) + s * geo.K + (1.0 - c) * geo.KK)
    p = pv + (Rr @ geo.tc[:, :, None])[..., 0]
    qd, qdd = v[:, geo.iv, None], a[:, geo.iv, None]
    wr = w1 + qd * e
    d1, dr = pv - p1, p - pv
    alr = al1 + qdd * e + qd * cross(w1, e)
    idx = geo.index
    pos[:, idx] = p
    rot[:, idx] = Rr @ geo.Rc
    omg[:, idx] = wr
    alp[:, idx] = alr
    vel[:, idx] = vel[:, None, 0] + cross(w1, d1) + cross(wr, dr)
    acc[:, idx] = (acc[:, None, 0] + cross(al1, d1) + cross(w1, cross(w1, d1))
                   + cross(alr, dr) + cross(wr, cross(wr, dr)))


def fill_point_kinematics_from_jacobians(kin: Kinematics, a: np.ndarray, out: PointKinematics,
                                         index: int | tuple[()]) -> None:
    """Points 1–9 of ``out[index]`` at (q, v, a) from the Jacobians and drift terms of ``kin``.

    :func:`point_frames` then :func:`points_from_frames` for one configuration. Points 10–17 are
    left to :func:`contact_point_kinematics`.

    Args:
        kin: Kinematics after ``update(q)`` then ``update_velocity(v)``, the last calls on
            ``robot.data``.
        a: Acceleration (14,).
        out: Buffer with leading axes that ``index`` selects.
        index: Row of the buffer.
    """
    H, J, A0 = point_frames(kin)
    pk = points_from_frames(H, J, A0, kin.v, np.asarray(a, dtype=float))
    for f in ("position", "rotation", "velocity", "omega", "acceleration", "alpha"):
        getattr(out, f)[index][:NUM_FRAMES] = getattr(pk, f)[:NUM_FRAMES]


def contact_point_kinematics(robot: RobotModel, terrain: Terrain, pk: PointKinematics,
                             index: int | slice | tuple[()] = ()) -> None:
    """Fill points 10–17 of ``pk[index]`` from its points 1 and 6–9, vectorised over the rows.

    Points 10–13 are the tyre contact points A of wheels 6–9 (:meth:`Terrain.disc_contact` of the
    axle points about the chassis y axis a) with the time derivatives of
    :meth:`Terrain.contact_point_rates` (ȧ = ω₁ × a, ä = α₁ × a + ω₁ × (ω₁ × a)), and their
    wheel's orientation; points 14–17 are the same points on the ground, orientation identity.

    Args:
        robot: The robot (tyre radius).
        terrain: The ground.
        pk: Point kinematics whose points 1–9 are filled, leading axes (...).
        index: Rows of ``pk`` to complete (default: all).
    """
    pos, rot = pk.position[index], pk.rotation[index]
    vel, omg = pk.velocity[index], pk.omega[index]
    acc, alp = pk.acceleration[index], pk.alpha[index]
    lead = pos.shape[:-2]
    axis = rot[..., 0, :, 1]
    ad = cross(omg[..., 0, :], axis)
    add = cross(alp[..., 0, :], axis) + cross(omg[..., 0, :], ad)
    wheels = slice(5, 9)

    def per_wheel(x: np.ndarray) -> np.ndarray:  # (..., 3) → (rows·4, 3), one row per tyre
        return np.broadcast_to(x[..., None, :], (*lead, 4, 3)).reshape(-1, 3)

    geo = terrain.disc_contact(pos[..., wheels, :].reshape(-1, 3), per_wheel(axis),
                               robot.wheel_radius)
    Ad, Add = terrain.contact_point_rates(geo, vel[..., wheels, :].reshape(-1, 3),
                                          acc[..., wheels, :].reshape(-1, 3), per_wheel(ad),
                                          per_wheel(add))
    point, Ad, Add = (x.reshape(*lead, 4, 3) for x in (geo.point, Ad, Add))
    for block in (slice(9, 13), slice(13, 17)):
        pos[..., block, :], vel[..., block, :], acc[..., block, :] = point, Ad, Add
    rot[..., 9:13, :, :], omg[..., 9:13, :], alp[..., 9:13, :] = (rot[..., wheels, :, :],
                                                                 omg[..., wheels, :],
                                                                 alp[..., wheels, :])
    rot[..., 13:17, :, :] = np.eye(3)
    omg[..., 13:17, :] = 0.0
    alp[..., 13:17, :] = 0.0


#: With ``contact_orientations``: the points whose angles are computed, per sequence (the
#: chassis and rockers 1–5, the wheels 6–9), and where they are copied (tyre points 10–13).
_BODY_INDEX = {"zyx": slice(0, 5), "zxy": slice(5, 9)}


def points_table(pk: PointKinematics, dt: float | None = None, *,
                 unwrappers: dict[str, AngleUnwrapper] | None = None,
                 contact_orientations: bool = False) -> np.ndarray:
    """The paper's table from point kinematics with a leading time axis.

    Args:
        pk: Point kinematics, arrays of shape (N, 17, ...).
        dt: Sampling step (s) for unwrapping the angles in time; ``None`` leaves them principal.
        unwrappers: For a trajectory computed in chunks: one :class:`AngleUnwrapper` per angle
            sequence (``"zyx"``, ``"zxy"``), created here on the first chunk and carried to the
            next call (``dt`` then unused after the first). The result is the same, bit for bit,
            as one call on the whole trajectory.
        contact_orientations: Points 10–17 have the orientations that
            :func:`contact_point_kinematics` gives them (10–13 their wheel's rotation, ω and α;
            14–17 the identity, at rest): their angles are those of points 6–9 and zeros, copied
            instead of computed again (the same bits).

    Returns:
        (N, 3, 17, 6): [:, 0] positions, [:, 1] velocities, [:, 2] accelerations of
        (x, y, z, φ, θ, ψ) for each point.
    """
    N = pk.position.shape[0]
    out = np.zeros((N, 3, NUM_POINTS, 6))
    out[:, 0, :, :3] = pk.position
    out[:, 1, :, :3] = pk.velocity
    out[:, 2, :, :3] = pk.acceleration
    for seq in ("zyx", "zxy"):
        idx = _BODY_INDEX[seq] if contact_orientations else _SEQUENCE_INDEX[seq]
        e = angles_from_matrix(pk.rotation[:, idx], seq)
        ed, edd = angle_rates(e, pk.omega[:, idx], pk.alpha[:, idx], seq)
        if unwrappers is not None and dt is not None:
            e = unwrappers.setdefault(seq, AngleUnwrapper(dt))(e, ed)
        elif dt is not None:
            e = unwrap_angles(e, ed, dt)
        out[:, 0, idx, 3:] = e
        out[:, 1, idx, 3:] = ed
        out[:, 2, idx, 3:] = edd
    if contact_orientations:  # the tyre points turn with their wheels; the ground points stay 0
        out[:, :, 9:13, 3:] = out[:, :, 5:9, 3:]
    return out


def significant_points(robot: RobotModel, q: np.ndarray, v: np.ndarray | None = None,
                       a: np.ndarray | None = None, terrain: Terrain | None = None) -> np.ndarray:
    """The paper's table at one configuration.

    Args:
        robot: The robot.
        q: Configuration (15,).
        v: Velocity (14,), default zero.
        a: Acceleration (14,), default zero.
        terrain: Ground for the contact points 10–17; default flat at z = 0.

    Returns:
        (3, 17, 6): positions, velocities and accelerations of (x, y, z, φ, θ, ψ) of points 1–17
        (principal angles; a trajectory unwraps them in time).
    """
    from robotnik_pin.terrain.planes import FlatTerrain

    v = np.zeros(robot.nv) if v is None else np.asarray(v, float)
    a = np.zeros(robot.nv) if a is None else np.asarray(a, float)
    pk = point_kinematics(robot, terrain if terrain is not None else FlatTerrain(), q, v, a)
    batch = PointKinematics(*(np.asarray(getattr(pk, f))[None] for f in
                              ("position", "rotation", "velocity", "omega", "acceleration",
                               "alpha")))
    return points_table(batch)[0]


def point_placements(robot: RobotModel, q: np.ndarray, terrain: Terrain | None = None
                     ) -> dict[int, pin.SE3]:
    """World placements of the 17 significant points at ``q``, keyed by the paper's numbers.

    Points 1–9 are the model's frames ``point_01`` … ``point_09``; 10–13 sit at the tyre contact
    points with their wheel's orientation, 14–17 at the same positions with the ground's (identity)
    orientation. The contact points move on the wheels, so they are computed, not model frames.
    """
    from robotnik_pin.terrain.planes import FlatTerrain

    zero = np.zeros(robot.nv)
    pk = point_kinematics(robot, terrain if terrain is not None else FlatTerrain(), q, zero, zero)
    return {i + 1: pin.SE3(pk.rotation[i].copy(), pk.position[i].copy())
            for i in range(NUM_POINTS)}


#: The slip columns of a wheel-driven run (docs/slip.md, "New table columns"): per wheel 6..9 its
#: longitudinal slip ratio, then its lateral slip velocity (m/s).
SLIP_COLUMNS = (*(f"slip_{w}" for w in (6, 7, 8, 9)), *(f"vlat_{w}" for w in (6, 7, 8, 9)))
#: The speed below which the slip ratio's denominator stops shrinking (m/s).
SLIP_SPEED_FLOOR = 1e-3


def wheel_slip(pk: PointKinematics) -> np.ndarray:
    """The :data:`SLIP_COLUMNS` (..., 8) of point kinematics whose points 6–13 are filled.

    At each tyre's contact A (points 10–13) the tyre's material point moves at
    v_mat = v_B + ω_w × (A − B) (B, ω_w of the wheel, points 6–9). With u the wheel's heading,
    the horizontal unit of a × ẑ (a the wheel's axis), and l = ẑ × u to its left: the centre's
    ground speed is v = u·v_B, the tread's circumferential speed R·ω = v − u·v_mat, the slip
    ratio (R·ω − v)/max(|R·ω|, |v|, :data:`SLIP_SPEED_FLOOR`) (0 when rolling, > 0 spinning,
    < 0 skidding) and the lateral slip velocity l·v_mat.
    """
    B, vB = pk.position[..., 5:9, :], pk.velocity[..., 5:9, :]
    w, A = pk.omega[..., 5:9, :], pk.position[..., 9:13, :]
    a = pk.rotation[..., 5:9, :, 1]
    u = np.zeros(a.shape)
    u[..., 0], u[..., 1] = a[..., 1], -a[..., 0]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    left = np.zeros(a.shape)
    left[..., 0], left[..., 1] = -u[..., 1], u[..., 0]
    vmat = vB + cross(w, A - B)
    slide = np.einsum("...i,...i->...", vmat, u)
    v = np.einsum("...i,...i->...", vB, u)
    tread = v - slide
    ratio = -slide / np.maximum(np.maximum(np.abs(tread), np.abs(v)), SLIP_SPEED_FLOOR)
    return np.concatenate([ratio, np.einsum("...i,...i->...", vmat, left)], axis=-1)

