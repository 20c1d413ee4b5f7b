"""Calibration of a slip map from odometry logs (docs/slip.md, "Calibration").

A log holds the side wheel rates (ω_R of wheel 6, ω_L of wheel 8, rad/s relative to the chassis)
and the ground truth pose (x, y, φ) of P at the same times. :func:`calibrate` fits the map's
parameters by least squares on the pose (``scipy.optimize.least_squares``): the odometry of every
log through the map (:func:`~robotnik_pin.motion.slip.odometry`, from the log's first true pose)
against its truth, the yaw weighted by ℓ = a/2. It reports the values with their 1σ
uncertainties (s²(JᵀJ)⁻¹), the residuals per log and, with two logs or more, each log's held-out
error (its final position error, as a percentage of its distance, through a fit on the others).
A parameter that the logs cannot identify (e.g. χ from straight runs only) is a
:class:`CalibrationError` naming it, never a silent fit. :func:`synthetic_log` runs a map forward
with noise, for tests and examples.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from robotnik_pin.exceptions import InputError, WheelInputError
from robotnik_pin.motion.slip import SlipMap, odometry, odometry_of_stages, odometry_stages
from robotnik_pin.motion.wheel_inputs import (  # the wheel log's reader, for the odometry log
    SplineInputs,
    _fast_numbers,
    _numbers,
    _parse,
    _read_lines,
)
from robotnik_pin.robot.parameters import RobotParameters
from robotnik_pin.util.io import atomic_write_text
from robotnik_pin.util.rotations import wrap_to_pi

__all__ = ["FITTED", "ODOMETRY_COLUMNS", "Calibration", "CalibrationError", "DriveLog",
           "OdometryLog", "calibrate", "is_odometry_log", "load_drive_log", "load_odometry_log",
           "synthetic_log", "write_odometry_log", "write_parameters"]

#: The ``[slip]`` keys each model fits, with their bounds and starting values.
FITTED: dict[str, tuple[tuple[str, float, float, float], ...]] = {
    "icr": (("chi", 1.0, 20.0, 1.5), ("chi_asymmetry", -0.95, 0.95, 0.0),
            ("x_icr", -2.0, 2.0, 0.0), ("efficiency", 0.05, 1.0, 0.95)),
    "power": (("power_gain", 0.0, 100.0, 0.5), ("power_exponent", 0.01, 1.0, 0.5),
              ("chi_asymmetry", -0.95, 0.95, 0.0), ("x_icr", -2.0, 2.0, 0.0),
              ("efficiency", 0.05, 1.0, 0.95)),
}
#: A parameter whose scaled Jacobian column falls below this fraction of the largest singular
#: value is not identified by the logs.
IDENTIFIABLE = 1e-6


class CalibrationError(InputError):
    """The logs cannot calibrate the model: a parameter they do not identify, too few samples,
    or a fit that does not converge."""


@dataclass(frozen=True)
class OdometryLog:
    """One log: times t (n,), side rates (n, 2) (ω_R, ω_L, rad/s), true poses (n, 3) of P
    (x, y in m, φ in rad)."""

    t: np.ndarray
    rates: np.ndarray
    truth: np.ndarray
    name: str = "log"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        rates = np.asarray(self.rates, dtype=float)
        truth = np.asarray(self.truth, dtype=float)
        if t.ndim != 1 or t.size < 20:
            raise CalibrationError(f"{self.name}: at least 20 samples are needed, got {t.size}",
                                   name="t")
        if rates.shape != (t.size, 2) or truth.shape != (t.size, 3):
            raise CalibrationError(f"{self.name}: rates must be (n, 2) and truth (n, 3) for n = "
                                   f"{t.size}, got {rates.shape} and {truth.shape}", name="rates")
        for key, x in (("t", t), ("rates", rates), ("truth", truth)):
            if not np.all(np.isfinite(x)):
                raise CalibrationError(f"{self.name}: not finite", name=key)
        if np.any(np.diff(t) <= 0.0):
            raise CalibrationError(f"{self.name}: t is not strictly increasing", name="t")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "rates", rates)
        object.__setattr__(self, "truth", truth)

    def inputs(self) -> SplineInputs:
        """The rates as wheel inputs (cubic splines, integrated from 0)."""
        return SplineInputs.from_rates(self.t, self.rates)

    @property
    def distance(self) -> float:
        """The length of the true path (m)."""
        return float(np.sum(np.linalg.norm(np.diff(self.truth[:, :2], axis=0), axis=1)))


@dataclass(frozen=True)
class Calibration:
    """A fitted slip map.

    Attributes:
        model: ``"icr"`` or ``"power"``.
        names: The fitted ``[slip]`` keys; values, sigma: their values and 1σ uncertainties.
        parameters: The robot's parameters with the fitted ``[slip]`` table.
        rms_position, rms_yaw: Per log, the RMS position (m) and yaw (rad) residuals.
        final_error: Per log, the final position error as a percentage of its distance.
        held_out: Per log, its final position error (%) through a fit on the other logs (empty
            with one log).
        iterations: Function evaluations of the fit.
    """

    model: str
    names: tuple[str, ...]
    values: np.ndarray
    sigma: np.ndarray
    parameters: RobotParameters
    rms_position: np.ndarray
    rms_yaw: np.ndarray
    final_error: np.ndarray
    held_out: np.ndarray
    iterations: int


def _with(params: RobotParameters, model: str, names: Sequence[str],
          values: np.ndarray) -> RobotParameters:
    """The parameters with the model and the fitted ``[slip]`` values (their ranges checked)."""
    return params.with_overrides({"slip": {"model": model,
                                           **{n: float(v) for n, v in zip(names, values,
                                                                          strict=True)}}})


def _residuals(m: SlipMap, logs: Sequence[OdometryLog], stages: Sequence[Any],
               arm: float) -> np.ndarray:
    parts = []
    for log, st in zip(logs, stages, strict=True):
        est = odometry_of_stages(m, st, tuple(log.truth[0]))
        d = log.truth[1:] - est[1:]
        parts += [d[:, 0], d[:, 1], arm * wrap_to_pi(d[:, 2])]
    return np.concatenate(parts)


def _fit(logs: Sequence[OdometryLog], stages: Sequence[Any], params: RobotParameters,
         model: str) -> tuple[np.ndarray, Any]:
    """Least squares of the model's parameters on the logs, from their rates at the odometry's
    stages (:func:`~robotnik_pin.motion.slip.odometry_stages`: each evaluation is the map's
    work only)."""
    spec = FITTED[model]
    names = [s[0] for s in spec]
    arm = 0.5 * params.track

    def cost(x: np.ndarray) -> np.ndarray:
        return _residuals(SlipMap.from_parameters(_with(params, model, names, x)), logs, stages,
                          arm)

    fit = least_squares(cost,
                        np.array([s[3] for s in spec]),
                        bounds=(np.array([s[1] for s in spec]), np.array([s[2] for s in spec])),
                        x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    if fit.status <= 0:
        raise CalibrationError(f"the {model} fit did not converge: {fit.message} (cost "
                               f"{fit.cost:.3g})", name="model")
    return fit.x, fit


def calibrate(logs: Sequence[OdometryLog], params: RobotParameters, model: str = "icr"
              ) -> Calibration:
    """Fit the ``model``'s ``[slip]`` parameters (:data:`FITTED`) to the logs (module docstring).

    Raises:
        CalibrationError: an unknown model, no logs, a parameter the logs do not identify
            (named), a fit that does not converge.
    """
    if model not in FITTED:
        raise CalibrationError(f"must be one of {', '.join(FITTED)}, got {model!r}",
                               name="model")
    if not logs:
        raise CalibrationError("no logs", name="logs")
    names = tuple(s[0] for s in FITTED[model])
    stages = [odometry_stages(log.inputs(), log.t) for log in logs]  # once per log
    x, fit = _fit(logs, stages, params, model)
    J = np.asarray(fit.jac)
    norms = np.linalg.norm(J, axis=0)
    scale = norms.max()
    for name, n in zip(names, norms, strict=True):
        if not n > IDENTIFIABLE * scale:
            raise CalibrationError(f"the logs do not identify {name} (its residual sensitivity "
                                   f"is {n:.3g}, {n / scale:.1e} of the largest): add runs "
                                   "that move it (turns for chi and x_icr, straight runs for "
                                   "efficiency)", name=f"slip.{name}")
    Js = J / norms
    _, sv, vt = np.linalg.svd(Js, full_matrices=False)
    if not sv[-1] > IDENTIFIABLE * sv[0]:
        worst = names[int(np.argmax(np.abs(vt[-1])))]
        raise CalibrationError(f"the logs do not identify {worst} apart from the others "
                               f"(singular values {sv[0]:.3g} … {sv[-1]:.3g})",
                               name=f"slip.{worst}")
    m_res = J.shape[0]
    dof = max(m_res - len(names), 1)
    s2 = 2.0 * float(fit.cost) / dof
    cov = s2 * np.linalg.inv(J.T @ J)
    fitted = _with(params, model, names, x)
    slip = SlipMap.from_parameters(fitted)
    rms_p, rms_y, final = [], [], []
    for log, st in zip(logs, stages, strict=True):
        est = odometry_of_stages(slip, st, tuple(log.truth[0]))
        d = log.truth - est
        rms_p.append(math.sqrt(float(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))))
        rms_y.append(math.sqrt(float(np.mean(wrap_to_pi(d[:, 2]) ** 2))))
        final.append(100.0 * float(np.hypot(*d[-1, :2])) / max(log.distance, 1e-12))
    held = []
    if len(logs) > 1:
        for i, log in enumerate(logs):
            rest = [j for j in range(len(logs)) if j != i]
            xi, _ = _fit([logs[j] for j in rest], [stages[j] for j in rest], params, model)
            held_map = SlipMap.from_parameters(_with(params, model, names, xi))
            est = odometry_of_stages(held_map, stages[i], tuple(log.truth[0]))
            held.append(100.0 * float(np.hypot(*(log.truth[-1, :2] - est[-1, :2])))
                        / max(log.distance, 1e-12))
    return Calibration(model=model, names=names, values=x, sigma=np.sqrt(np.diag(cov)),
                       parameters=fitted, rms_position=np.array(rms_p), rms_yaw=np.array(rms_y),
                       final_error=np.array(final), held_out=np.array(held),
                       iterations=int(fit.nfev))


def synthetic_log(params: RobotParameters, t: np.ndarray, rates: np.ndarray, *,
                  start: tuple[float, float, float] = (0.0, 0.0, 0.0), pose_noise: float = 0.0,
                  yaw_noise: float = 0.0, seed: int = 0, name: str = "synthetic") -> OdometryLog:
    """A log of the parameters' slip map run forward (:func:`odometry` of the rates' splines)
    with Gaussian noise of standard deviations ``pose_noise`` (m) and ``yaw_noise`` (rad) on the
    poses after the first."""
    rates = np.asarray(rates, dtype=float)
    truth = odometry(SlipMap.from_parameters(params), SplineInputs.from_rates(t, rates), t, start)
    rng = np.random.default_rng(seed)
    truth[1:, :2] += rng.normal(0.0, pose_noise, (truth.shape[0] - 1, 2)) if pose_noise else 0.0
    truth[1:, 2] += rng.normal(0.0, yaw_noise, truth.shape[0] - 1) if yaw_noise else 0.0
    return OdometryLog(np.asarray(t, dtype=float), rates, truth, name=name)


#: The columns of an odometry log file (docs/slip.md, "Calibration"): t (s); the wheels' spin
#: rates relative to the chassis (rad/s; omega_7 and omega_9 only in an awd log); the chassis
#: CM's true position (m) and yaw (rad), world frame, x forward, y left.
ODOMETRY_COLUMNS = ("t", "omega_6", "omega_7", "omega_8", "omega_9", "x_1", "y_1", "phi_1")
_REQUIRED = ("t", "omega_6", "omega_8", "x_1", "y_1", "phi_1")
#: Fewest samples of a log.
MIN_LOG_SAMPLES = 20


def load_odometry_log(path: str | Path, configuration: str = "rear") -> OdometryLog:
    """Read an odometry log (:data:`ODOMETRY_COLUMNS`, any order; ``#`` lines and blank lines
    skipped, a UTF-8 BOM accepted) as an :class:`OdometryLog`.

    The side rates are ω_R = ω₆ and ω_L = ω₈ for a ``rear`` log, the means of each side's pair
    for an ``awd`` one. On flat ground the CM's x, y are those of P (the chassis' roll moves
    them by h·sin ψ, under a millimetre at the shipped gains).

    Raises:
        WheelInputError: naming the file, the column and the line: a missing, unknown or duplicate
            column (omega_7 and omega_9 required by awd), an empty, non-numeric or non-finite cell,
            t not strictly increasing, fewer than :data:`MIN_LOG_SAMPLES` samples.
    """
    path = Path(path)
    t, rates, truth = _read_log(path, configuration, truth=True, fewest=MIN_LOG_SAMPLES)
    assert truth is not None
    return OdometryLog(t, rates, truth, name=path.name)


@dataclass(frozen=True)
class DriveLog:
    """A log for ``robotnik-pin drive``: the side rates as wheel inputs and, where the log has
    them, the true poses of the chassis CM.

    Attributes:
        inputs: The side rates ω_R, ω_L as wheel inputs (cubic splines, integrated from 0).
        t: The log's times (s); truth: (n, 3) the CM's true x, y (m) and yaw (rad), or None.
    """

    inputs: SplineInputs
    t: np.ndarray
    truth: np.ndarray | None


#: The columns that make a CSV an odometry log rather than a wheel log of the rear wheels.
_ODOMETRY_ONLY = ("omega_7", "omega_9", "x_1", "y_1", "phi_1")


def is_odometry_log(path: str | Path) -> bool:
    """The file's header names an odometry log's own column (a front wheel's rate or the
    ground truth); False if the file cannot be read (the wheel log's reader then says why)."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for line in fh:
                if line.strip() and not line.lstrip().startswith("#"):
                    names = {n.strip() for n in next(csv.reader([line]))}
                    return bool(names & set(_ODOMETRY_ONLY))
    except (OSError, UnicodeDecodeError, StopIteration):
        return False
    return False


def load_drive_log(path: str | Path, configuration: str = "rear") -> DriveLog:
    """Read an odometry log for ``drive``: as :func:`load_odometry_log`, with the ground truth
    optional (``x_1``, ``y_1`` and ``phi_1`` together, or none of them) and at least 4 samples
    (a spline); the rates checked against :data:`~robotnik_pin.motion.wheel_inputs.MAX_WHEEL_RATE`.

    Raises:
        WheelInputError: as :func:`load_odometry_log`, naming the file, the column and the line;
            a truth column without the others; a rate beyond the limit.
    """
    path = Path(path)
    t, rates, truth = _read_log(path, configuration, truth=None, fewest=4)
    try:
        inputs = SplineInputs.from_rates(t, rates)
    except InputError as exc:
        raise WheelInputError(f"{exc}", path=path) from None
    return DriveLog(inputs, t, truth)


def _read_log(path: Path, configuration: str, *, truth: bool | None, fewest: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """t, the side rates and the truth (``truth``: required, or ``None``: optional) of a log."""
    lines = _read_lines(path)
    header_row = lines[0][0]
    names = [n.strip() for n in next(csv.reader([lines[0][1]]))]
    accepted = f"accepted: {', '.join(ODOMETRY_COLUMNS)}"
    for k, name in enumerate(names):
        if name in names[:k]:
            raise WheelInputError(f"column {name!r} appears twice in the header", path=path,
                                  column=name, row=header_row)
        if name not in ODOMETRY_COLUMNS:
            raise WheelInputError(f"unknown column {name!r}; {accepted}", path=path, column=name,
                                  row=header_row)
    pose = ("x_1", "y_1", "phi_1")
    has_truth = truth is True or any(n in names for n in pose)
    wanted = [*(_REQUIRED if has_truth else ("t", "omega_6", "omega_8")),
              *(("omega_7", "omega_9") if configuration == "awd" else ())]
    missing = [n for n in wanted if n not in names]
    if missing:
        why = (" (an awd log has all four wheels)" if configuration == "awd"
               and set(missing) & {"omega_7", "omega_9"} else
               " (the ground truth is x_1, y_1 and phi_1 together)" if truth is None
               and set(missing) & set(pose) else "")
        raise WheelInputError(f"missing column(s): {', '.join(missing)}{why}; {accepted}",
                              path=path, column=missing[0], row=header_row)
    rows = [row for row, _ in lines[1:]]
    if len(rows) < fewest:
        raise WheelInputError(f"{len(rows)} sample(s): at least {fewest} are needed",
                              path=path, row=rows[-1] if rows else header_row)
    index = [names.index(n) for n in wanted]
    values = _fast_numbers(lines)
    if values is not None and values.shape[1] == len(names):
        values = values[:, index]
    else:
        values = _numbers(path, rows, _parse(path, lines).iloc[1:], wanted, index)
    col = {n: values[:, i] for i, n in enumerate(wanted)}
    t = col["t"]
    bad = np.flatnonzero(~(np.diff(t) > 0.0))
    if bad.size:
        k = int(bad[0]) + 1
        raise WheelInputError(f"t is not strictly increasing: t = {float(t[k])!r} s here, after "
                              f"t = {float(t[k - 1])!r} s on line {rows[k - 1]}", path=path,
                              column="t", row=rows[k])
    if configuration == "awd":
        rates = np.column_stack([(col["omega_6"] + col["omega_7"]) / 2,
                                 (col["omega_8"] + col["omega_9"]) / 2])
    else:
        rates = np.column_stack([col["omega_6"], col["omega_8"]])
    poses = np.column_stack([col[n] for n in pose]) if has_truth else None
    return t, rates, poses


def write_odometry_log(path: str | Path, log: OdometryLog) -> Path:
    """Write a ``rear`` odometry log (t, omega_6, omega_8, x_1, y_1, phi_1) atomically, at full
    precision (``%.17g``: :func:`load_odometry_log` reads back the same floats)."""
    body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in np.column_stack(
        [log.t, log.rates, log.truth]))
    return atomic_write_text(path, "t,omega_6,omega_8,x_1,y_1,phi_1\n" + body + "\n")


def write_parameters(path: str | Path, params: RobotParameters) -> Path:
    """Write a parameter file (every table of the shipped one) that ``--parameters`` accepts,
    atomically."""
    import tomli_w

    return atomic_write_text(path, "# robotnik_pin parameters (robotnik-pin calibrate)\n"
                             + tomli_w.dumps(params.to_dict()))

