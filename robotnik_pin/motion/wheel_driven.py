"""The wheel-driven mode: the paper's direct problem, with the rear wheels' angles as the input.

The wheels give θ6(t), θ8(t) (:class:`~robotnik_pin.motion.modes.WheelInputs`); nothing of the
chassis pose is prescribed from a path. The mode declares (:class:`~robotnik_pin.motion.modes.ChassisPlan`):

- x₁, y₁ and the yaw φ₁ come from the velocity-level rolling rows (docs/wheel-driven.md,
  "Rolling rows"), integrated on the manifold by the solver loop;
- z₁, θ₁ and ψ₁ are the flat-ground closure of the paper's modes, as in
  :class:`~robotnik_pin.motion.modes.PathMotion`, with the accelerations taken from the wheels:

      v = R·(θ̇6 + θ̇8)/2,   φ̇_w = R·(θ̇6 − θ̇8)/a,   a_lat = v·φ̇_w,   a_lon = v̇,
      θ₁* = −K_pitch·(a_lon)_f,   ψ₁* = K_bal·(a_lat)_f,   z₁* = z_g + h·cos θ₁*·cos ψ₁*,

  with the lag filter ( )_f of :func:`~robotnik_pin.motion.modes.lag_response_grid` (kernel width
  τ = ``driving.response_time``; before t0 the history is the values at t0 held).

The angles are each wheel's rotation relative to the chassis (``reference="chassis"``, an encoder's
reading, the default) or, as in the paper's cases, the wheel's Z-X-Y spin angle θ_w relative to the
ground (``reference="ground"``, the paper's DOF). The rolling rows use the ground spin rates θ̇_w of
the solved state in both cases; the closure uses the rates of the given angles.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotnik_pin.exceptions import InputError, ModeError
from robotnik_pin.motion.modes import (
    PATH_PLAN,
    SPRING_PLAN,
    SUSPENSIONS,
    ChassisPlan,
    DrivingMode,
    MotionGrid,
    MotionSample,
    WheelInputs,
    lag_response_grid,
)
from robotnik_pin.motion.slip import KnotIntegral, SlipMap
from robotnik_pin.robot.parameters import RobotParameters
from robotnik_pin.terrain.planes import FlatTerrain, Terrain
from robotnik_pin.util.validation import REAL_TYPES, check_number

__all__ = ["WHEEL_DRIVEN_MODE", "WHEEL_PLAN", "WHEEL_PLAN_GROUND", "WheelDrivenMotion",
           "plan_for_mode"]

#: The mode code of the wheel-driven mode on flat horizontal ground (surface a; trajectory "w":
#: from the wheels).
WHEEL_DRIVEN_MODE = "a.w"
#: What the wheel-driven mode prescribes: z, θ, ψ of the chassis; x, y, φ from rolling; the
#: drivers are the encoder angles (relative to the chassis).
WHEEL_PLAN = ChassisPlan(prescribed=("z", "theta", "psi"), planar="rolling", drivers="encoder")
#: The wheel-driven mode on the springs (any terrain): nothing prescribed; x, y, φ from the rear
#: tyres rolling on the surface, z, θ, ψ from the equilibrium; encoder drivers.
WHEEL_SPRING_PLAN = ChassisPlan(prescribed=(), planar="rolling", drivers="encoder",
                                suspension="springs")
#: The same with ground-referenced driver angles (the paper's θ_w, Z-X-Y).
WHEEL_PLAN_GROUND = ChassisPlan(prescribed=("z", "theta", "psi"), planar="rolling",
                                drivers="ground")


def _start_error(i: int) -> Callable[[str], InputError]:
    return lambda message: InputError(message, name=f"start[{i}]")


#: Times per call of the lag quadrature (memory: ~τ/Δt·8 nodes per time).
_RESPONSE_BLOCK = 128
#: The largest knot step (s) of the ``power`` map's yaw quadrature.
_YAW_STEP = 0.05


class WheelDrivenMotion:
    """Driving from the rear wheels' angles on flat horizontal ground (module docstring).

    Args:
        params: Robot parameters (R, a, h, K_bal, K_pitch, τ).
        inputs: The rear wheels' angles θ6(t), θ8(t) (rad) and their derivatives.
        terrain: The ground (default flat horizontal ground at z = 0).
        start: Initial pose (x, y, φ) of the ground point P under the CM and of the chassis
            yaw (m, m, rad); P = p₁ − h·R₁·e_z, as the path point G of the path-driven modes.
        t0: Start time (s); default the inputs' ``t_start`` if they have one, else 0.
        reference: ``"chassis"`` (encoder angles) or ``"ground"`` (the paper's θ_w).
        suspension: ``"paper"`` (flat horizontal ground; z, θ, ψ from the gain closure) or
            ``"springs"`` (any terrain; encoder angles; the rear tyres roll on the surface,
            docs/suspension.md); default the paper's on flat horizontal ground, else the springs.

    Raises:
        InputError: bad start pose, time or reference; ModeError: the paper's closure off flat
            horizontal ground, or the springs with ground-referenced angles.
    """

    mode = WHEEL_DRIVEN_MODE

    def __init__(self, params: RobotParameters, inputs: WheelInputs,
                 terrain: Terrain | None = None, *, start: Sequence[float] = (0.0, 0.0, 0.0),
                 t0: float | None = None, reference: str = "chassis",
                 suspension: str | None = None) -> None:
        self.params = params
        self.inputs = inputs
        ground = terrain if terrain is not None else FlatTerrain()
        flat = isinstance(ground, FlatTerrain)
        closure = suspension if suspension is not None else ("paper" if flat else "springs")
        if closure not in SUSPENSIONS:
            raise ModeError(f"suspension must be one of {', '.join(SUSPENSIONS)}, got "
                            f"{closure!r}", mode=WHEEL_DRIVEN_MODE)
        if closure == "paper" and not flat:
            raise ModeError("the paper's closure is for flat horizontal ground; the wheel-driven "
                            "mode rides on the springs on this terrain", mode=WHEEL_DRIVEN_MODE)
        self.terrain: Terrain = ground
        self.suspension = closure
        self._zg = ground.ground_height if isinstance(ground, FlatTerrain) else 0.0
        if reference not in ("chassis", "ground"):
            raise InputError(f"must be 'chassis' (encoder angles) or 'ground' (the paper's "
                             f"θ_w), got {reference!r}", name="reference")
        #: The slip map of the rolling rows (docs/slip.md).
        self.slip = SlipMap.from_parameters(params)
        if self.slip.model != "ideal" and not flat:
            raise ModeError(f"the slip model {self.slip.model!r} is built for flat ground (on "
                            "terrain the tyres roll ideally on the surface)",
                            mode=WHEEL_DRIVEN_MODE)
        if closure == "springs" and reference != "chassis":
            raise ModeError("the springs closure of the wheel-driven mode reads encoder angles "
                            "(reference = 'chassis')", mode=WHEEL_DRIVEN_MODE)
        self.reference = reference
        self.plan = WHEEL_SPRING_PLAN if closure == "springs" else self.plan_for(reference)
        start = tuple(start)
        if len(start) != 3:
            raise InputError(f"must be (x, y, yaw), got {start!r}", name="start")
        self.start = np.array([check_number(v, _start_error(i), types=REAL_TYPES)
                               for i, v in enumerate(start)])
        if t0 is None:
            t0 = float(getattr(inputs, "t_start", 0.0))
        self.t0 = check_number(t0, lambda m: InputError(m, name="t0"), types=REAL_TYPES)
        d0 = np.asarray(inputs.derivatives(self.t0), dtype=float)
        if not np.all(np.isfinite(d0[:3])):
            raise InputError(f"wheel inputs are not finite at t = {self.t0:.6g} s: {d0[0]}",
                             name="theta6/theta8")
        self._tau = float(params.response_time)
        bps = np.sort(np.asarray(inputs.breakpoints(), dtype=float).reshape(-1))
        self._breaks = bps[bps > self.t0]
        self._history = self._accelerations(d0[None, None])[0, 0]
        kR, kL = self.slip.speed_coefficients
        self._s_offset = kR * d0[0, 0] + kL * d0[0, 1]
        self._dtheta0 = float(d0[0, 0] - d0[0, 1])  # the heading of the felt accelerations
        #: The power map's yaw ∫φ̇ dt (its χ(Δω(t)) makes the angle an integral).
        self._power_yaw = (KnotIntegral(self._yaw_rate, self.t0,
                                        float(getattr(inputs, "t_end", math.inf)),
                                        inputs.breakpoints(), _YAW_STEP)
                           if self.slip.model == "power" else None)
        # Under a slip map the free front wheels of a rear drive roll at their own ground speed
        # (docs/slip.md, "Drive configurations").
        if params.drive_configuration == "rear" and self.slip.model != "ideal":
            self.plan = dataclasses.replace(
                self.plan, free_front=(float(d0[0, 0]), float(d0[0, 1]), float(self.start[2])))

    @staticmethod
    def plan_for(reference: str) -> ChassisPlan:
        """The plan of the mode with encoder (``"chassis"``) or ground-referenced angles."""
        return WHEEL_PLAN if reference == "chassis" else WHEEL_PLAN_GROUND

    def _accelerations(self, D: np.ndarray) -> np.ndarray:
        """(a_lat, a_lon) of P in its heading's frame from derivatives D (..., 5, 2) (m/s²):
        with the slip map's body velocity (v_x, v_y = −x_ICR φ̇, φ̇), a_lon = v̇_x − φ̇ v_y and
        a_lat = v̇_y + φ̇ v_x (ideal rolling: v̇ and v·φ̇); then the yaw rate φ̇ (rad/s), which
        the springs closure's friction law reads filtered."""
        vx, vxd, yaw, yawd, _ = self.slip.body_rates(D)
        x = self.slip.x_icr
        return np.stack([yaw * vx - x * yawd, vxd + x * yaw * yaw, yaw], axis=-1)

    def response(self, times: np.ndarray) -> np.ndarray:
        """Filtered (a_lat, a_lon, φ̇) and their first two time derivatives, (n, 3, 3)."""
        def accelerations(u: np.ndarray) -> np.ndarray:
            D = np.asarray(self.inputs.derivatives_at(u.reshape(-1)), dtype=float)
            return self._accelerations(D.reshape(*u.shape, 5, 2))

        times = np.asarray(times, dtype=float).reshape(-1)
        # In blocks of _RESPONSE_BLOCK times: a wheel log's knots split every window into
        # ~τ/Δt pieces of 8 nodes, and the nodes' derivatives of a whole chunk would take
        # hundreds of MB.
        return np.concatenate([
            lag_response_grid(times[i:i + _RESPONSE_BLOCK], self.t0, self._tau, self._breaks,
                              self._history, accelerations)
            for i in range(0, times.size, _RESPONSE_BLOCK)]) if times.size else np.zeros((0, 3, 3))

    def sample_grid(self, times: np.ndarray) -> MotionGrid:
        """The closure at many times (n rows; x, y and φ are NaN: the solver integrates them).

        Raises:
            InputError: a time before t0, a non-finite time or input (the inputs' own errors,
                e.g. a time outside a wheel log, pass through).
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        if not np.all(np.isfinite(times)):
            bad = times[~np.isfinite(times)][0]
            raise InputError(f"must be finite, got {bad}", name="t")
        if times.size and times.min() < self.t0 - 1e-9 * max(1.0, abs(self.t0)):
            raise InputError(f"{times.min():.9g} s is before the start of the motion, "
                             f"t0 = {self.t0:.9g} s", name="t")
        p = self.params
        h = p.cm_height
        n = times.size
        D = np.asarray(self.inputs.derivatives_at(times), dtype=float).reshape(n, 5, 2)
        bad = ~np.all(np.isfinite(D[:, :3]), axis=(1, 2))
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(f"wheel inputs are not finite at t = {times[k]:.6g} s: {D[k, 0]}",
                             name="theta6/theta8")
        kR, kL = self.slip.speed_coefficients
        sd = kR * D[:, :, 0] + kL * D[:, :, 1]  # the distance of P's forward motion
        sd[:, 0] -= self._s_offset
        _, _, yaw_rate, yaw_acc, _ = self.slip.body_rates(D)
        speed = sd[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            curvature = np.where(np.abs(speed) > 1e-12, yaw_rate / speed, 0.0)
        f = self.response(times)
        kb, kp = p.roll_gain, p.pitch_gain
        nan = np.full(n, np.nan)
        th, thd, thdd = -kp * f[:, 0, 1], -kp * f[:, 1, 1], -kp * f[:, 2, 1]
        ps, psd, psdd = kb * f[:, 0, 0], kb * f[:, 1, 0], kb * f[:, 2, 0]
        # z* = z_g + h·cos θ·cos ψ, and its first two time derivatives.
        ct, st = np.cos(th), np.sin(th)
        cp, sp = np.cos(ps), np.sin(ps)
        z = self._zg + h * ct * cp
        zd = -h * (st * cp * thd + ct * sp * psd)
        zdd = -h * (ct * cp * (thd * thd + psd * psd) - 2.0 * st * sp * thd * psd
                    + st * cp * thdd + ct * sp * psdd)
        return MotionGrid(
            t=times, mode=np.full(n, WHEEL_DRIVEN_MODE, dtype=object),
            section=np.zeros(n, dtype=int), s_derivs=sd, curvature=curvature,
            wheel_angles=D[:, 0], wheel_rates=D[:, 1], wheel_accelerations=D[:, 2],
            position=np.stack([nan, nan, z], axis=1), velocity=np.stack([nan, nan, zd], axis=1),
            acceleration=np.stack([nan, nan, zdd], axis=1),
            euler=np.stack([nan, th, ps], axis=1), euler_rate=np.stack([nan, thd, psd], axis=1),
            euler_acceleration=np.stack([nan, thdd, psdd], axis=1),
            felt_acceleration=f[:, :, :2].copy(),
            heading=np.stack([self._heading(D[:, 0, 0] - D[:, 0, 1], times), yaw_rate,
                              yaw_acc], axis=1),
            felt_yaw_rate=f[:, :, 2].copy())

    def _heading(self, dtheta: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The map's yaw φ_w(t) = φ₀ + ∫ φ̇ dt: k_Y·(Δθ − Δθ₀) with a constant k_Y (ideal, icr);
        for the ``power`` model, whose χ(Δω(t)) makes the angle an integral, by Gauss–Legendre
        quadrature on knots (:class:`~robotnik_pin.motion.slip.KnotIntegral`)."""
        if self._power_yaw is not None:
            return self.start[2] + self._power_yaw(times)
        k = float(self.slip.yaw_coefficient(0.0)[0])
        return self.start[2] + k * (dtheta - self._dtheta0)

    def _yaw_rate(self, t: np.ndarray) -> np.ndarray:
        """The map's φ̇ at the times t (any shape)."""
        D = np.asarray(self.inputs.derivatives_at(t.reshape(-1)), dtype=float)
        return self.slip.body_velocity(D[:, 1, 0], D[:, 1, 1])[2].reshape(t.shape)

    def sample(self, t: float) -> MotionSample:
        """The closure at one time (see :meth:`sample_grid`)."""
        if not math.isfinite(t):
            raise InputError(f"must be finite, got {t}", name="t")
        return self.sample_grid(np.array([float(t)])).row(0)



def plan_for_mode(code: str, suspension: str | None = None) -> ChassisPlan:
    """The rows' plan of a mode code: a paper code (path-driven: :data:`PATH_PLAN` with the
    paper's closure, :data:`SPRING_PLAN` with the springs) or :data:`WHEEL_DRIVEN_MODE` (``a.w``,
    encoder drivers, the paper's closure).

    Args:
        code: The mode code.
        suspension: ``"paper"`` or ``"springs"``; default the paper's closure on surface a (and
            for ``a.w``), the springs on b, c and d.

    Raises:
        ModeError: unknown or unimplemented code, or the paper's closure off surface a.
    """
    if suspension is not None and suspension not in SUSPENSIONS:
        raise ModeError(f"suspension must be one of {', '.join(SUSPENSIONS)}, got "
                        f"{suspension!r}")
    if str(code).strip() == WHEEL_DRIVEN_MODE:
        return WHEEL_SPRING_PLAN if suspension == "springs" else WHEEL_PLAN
    mode = DrivingMode.parse(code)
    if not mode.implemented:
        raise ModeError(f"surface '{mode.surface}' is not implemented", mode=mode.code)
    closure = suspension if suspension is not None else (
        "paper" if mode.surface == "a" else "springs")
    if closure == "paper" and mode.surface != "a":
        raise ModeError(f"the paper's closure is for flat ground (surface a); surface "
                        f"'{mode.surface}' rides on the springs", mode=mode.code)
    return PATH_PLAN if closure == "paper" else SPRING_PLAN


def log_motion(params: RobotParameters, path: str | Path, terrain: Terrain | None = None, *,
               start: Sequence[float] | None = None, reference: str = "chassis",
               suspension: str | None = None) -> tuple[WheelDrivenMotion, Any]:
    """The wheel-driven motion of a drive input file: a wheel log (the rear wheels' angles or
    rates) or an odometry log (the drive configuration's rates, the truth optional).

    The start is ``start``, else an odometry log's first true pose: the CM's, so that under the
    paper's closure P = p₁ − h·R₁e_z is placed under it at the start's roll and pitch; else
    (0, 0, 0).

    Returns:
        The motion, and the :class:`~robotnik_pin.motion.calibration.DriveLog` of an odometry
        log (None for a wheel log).

    Raises:
        WheelInputError: a bad log (the file, the column and the line); InputError, ModeError:
        from :class:`WheelDrivenMotion`.
    """
    from robotnik_pin.motion.calibration import is_odometry_log, load_drive_log
    from robotnik_pin.motion.wheel_inputs import load_wheel_log
    from robotnik_pin.util.rotations import matrix_from_angles

    log = None
    inputs: WheelInputs
    truth = None
    if is_odometry_log(path):
        log = load_drive_log(path, params.drive_configuration)
        inputs, truth = log.inputs, log.truth
    else:
        inputs = load_wheel_log(path)
    s0 = (tuple(start) if start is not None else
          (float(truth[0, 0]), float(truth[0, 1]), float(truth[0, 2])) if truth is not None
          else (0.0, 0.0, 0.0))
    motion = WheelDrivenMotion(params, inputs, terrain, start=s0, reference=reference,
                               suspension=suspension)
    if truth is not None and start is None and motion.suspension == "paper":
        first = motion.sample(motion.t0)
        c = matrix_from_angles(np.array([s0[2], first.euler[1], first.euler[2]]), "zyx")[:, 2]
        h = params.cm_height
        motion = WheelDrivenMotion(params, inputs, terrain, reference=reference,
                                   start=(s0[0] - h * c[0], s0[1] - h * c[1], s0[2]),
                                   suspension=suspension)
    return motion, log
