"""Robot parameters: one TOML file, loaded into a validated, frozen dataclass.

The defaults ship with the package (``robotnik_pin/data/robotnik.toml``). Every number carries a unit
and a physically meaningful range (:func:`parameter_ranges`), documented in that file and in
:class:`RobotParameters`. A missing key, an unknown key, a wrong type, a non-finite value or a value
outside its range is rejected with :class:`ParameterError` naming the key, the value and the range; so
is a geometry that cannot be built (a tyre in the chassis body or in the other tyre of its side, a
pivot below the axle or above the body, a body in the ground; see ``_check_geometry``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from robotnik_pin.exceptions import ParameterError
from robotnik_pin.util.io import parse_toml, read_toml
from robotnik_pin.util.validation import check_number

__all__ = [
    "DEFAULT_PARAMETERS_FILE",
    "MIN_CLEARANCE",
    "Range",
    "RobotParameters",
    "default_parameters",
    "load_parameters",
    "parameter_choices",
    "parameter_ranges",
]

DEFAULT_PARAMETERS_FILE = "robotnik.toml"

#: Smallest gap (m) between a tyre and the chassis body, and between the two tyres of a side.
MIN_CLEARANCE = 0.002


@dataclass(frozen=True)
class Range:
    """The physically meaningful range of one parameter: ``low ≤ value ≤ high``.

    Attributes:
        low, high: The bounds (in the parameter's unit).
        unit: The unit, for messages.
        open_low, open_high: The bound itself is excluded.
    """

    low: float
    high: float
    unit: str
    open_low: bool = False
    open_high: bool = False

    def __contains__(self, value: float) -> bool:
        above = value > self.low if self.open_low else value >= self.low
        below = value < self.high if self.open_high else value <= self.high
        return above and below

    def __str__(self) -> str:
        text = (f"{'(' if self.open_low else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.open_high else ']'}")
        return f"{text} {self.unit}" if self.unit else text


_LENGTH_BODY = Range(0.01, 10.0, "m")
_MASS = Range(0.01, 1.0e4, "kg")
_GAIN = Range(0.0, 10.0, "rad/(m/s^2)")

# section -> key -> (attribute, range). The ranges are those of a real robot of this family, from a
# toy with 2 cm wheels to a 1 m wheel (documented next to each value in data/robotnik.toml).
_SCHEMA: dict[str, dict[str, tuple[str, Range]]] = {
    "wheel": {
        "radius": ("wheel_radius", Range(0.02, 1.0, "m")),
        "width": ("wheel_width", Range(0.005, 1.0, "m")),
        "mass": ("wheel_mass", _MASS),
    },
    "chassis": {
        "track": ("track", Range(0.05, 5.0, "m")),
        "wheelbase": ("wheelbase", Range(0.05, 5.0, "m")),
        "cm_height": ("cm_height", Range(0.02, 5.0, "m")),
        "mass": ("chassis_mass", _MASS),
        "length": ("chassis_length", _LENGTH_BODY),
        "width": ("chassis_width", _LENGTH_BODY),
        "height": ("chassis_height", _LENGTH_BODY),
    },
    "rocker": {
        "length": ("rocker_length", Range(0.01, 2.0, "m")),
        "rest_angle": ("rocker_rest_angle", Range(0.0, math.pi / 2, "rad", True, True)),
        "mass": ("rocker_mass", _MASS),
        "angle_limit": ("rocker_angle_limit", Range(0.01, math.pi, "rad")),
        "spring_stiffness": ("rocker_spring_stiffness", Range(0.0, 1.0e6, "N*m/rad")),
        "damping": ("rocker_damping", Range(0.0, 1.0e5, "N*m*s/rad")),
    },
    "driving": {
        "roll_gain": ("roll_gain", _GAIN),
        "pitch_gain": ("pitch_gain", _GAIN),
        "response_time": ("response_time", Range(1.0e-3, 10.0, "s")),
    },
    "slip": {
        "chi": ("slip_chi", Range(1.0, 20.0, "")),
        "chi_asymmetry": ("slip_chi_asymmetry", Range(-1.0, 1.0, "", True, True)),
        "x_icr": ("slip_x_icr", Range(-2.0, 2.0, "m")),
        "efficiency": ("slip_efficiency", Range(0.0, 1.0, "", True, False)),
        "power_gain": ("slip_power_gain", Range(0.0, 100.0, "")),
        "power_exponent": ("slip_power_exponent", Range(0.0, 1.0, "", True, False)),
    },
    "friction": {
        "coefficient": ("friction_coefficient", Range(0.0, 5.0, "", True, False)),
        "slip_velocity": ("friction_slip_velocity", Range(1.0e-6, 1.0, "m/s")),
    },
    "motor": {
        "torque_limit": ("motor_torque_limit", Range(0.0, 1.0e5, "N*m", True, False)),
    },
}

#: The keys whose value is one of a few words: section -> key -> (attribute, the words).
_CHOICES: dict[str, dict[str, tuple[str, tuple[str, ...]]]] = {
    "drive": {"configuration": ("drive_configuration", ("rear", "awd"))},
    "slip": {"model": ("slip_model", ("ideal", "icr", "power"))},
    "friction": {"tangential": ("friction_tangential", ("auto", "law", "distribution"))},
}
#: Sections a file may leave out, key by key (their defaults: rear drive, ideal rolling), so that
#: parameter files written before them stay valid.
_OPTIONAL_SECTIONS = frozenset({"drive", "slip", "friction", "motor"})
#: Every section, in the file's order.
_SECTIONS = ("wheel", "chassis", "rocker", "driving", "drive", "slip", "friction", "motor")


def parameter_choices() -> dict[str, tuple[str, ...]]:
    """The allowed words of every word-valued parameter, by dotted key
    (``"slip.model"`` → ``("ideal", "icr", "power")``)."""
    return {f"{sec}.{key}": words for sec, keys in _CHOICES.items()
            for key, (_, words) in keys.items()}


def parameter_ranges() -> dict[str, Range]:
    """The range of every parameter, by dotted key (``"wheel.radius"`` → ``[0.02, 1] m``)."""
    return {f"{sec}.{key}": rng for sec, keys in _SCHEMA.items()
            for key, (_, rng) in keys.items()}


@dataclass(frozen=True)
class RobotParameters:
    """Geometry, inertia and driving-mode gains of the robot. SI units, radians.

    Attributes:
        wheel_radius: Tyre radius R (m).
        wheel_width: Tyre width (m), for visual and collision geometry.
        wheel_mass: Mass of each wheel (kg).
        track: Lateral distance a between the left and right wheel planes (m).
        wheelbase: Distance between front and rear axles at rest (m).
        cm_height: Height h of the chassis CM above flat ground at rest (m).
        chassis_mass: Chassis mass (kg).
        chassis_length: Chassis body box length (m).
        chassis_width: Chassis body box width (m).
        chassis_height: Chassis body box height (m).
        rocker_length: Rocker length BC, from the axle B to the pivot C (m).
        rocker_rest_angle: Elevation of C above B seen from the side, at rest (rad), in (0, pi/2).
        rocker_mass: Mass of each rocker (kg).
        rocker_angle_limit: Allowed |rocker joint angle| away from rest (rad).
        rocker_spring_stiffness: Torsion spring stiffness at C (N m/rad); dynamics only.
        rocker_damping: Damping at C (N m s/rad); dynamics only.
        roll_gain: K_bal, chassis roll per unit lateral acceleration (rad per m/s^2).
        pitch_gain: K_pitch, chassis pitch per unit longitudinal acceleration (rad per m/s^2).
        response_time: τ, duration of the load-transfer response (s): roll and pitch follow the
            lateral and longitudinal accelerations through a smooth kernel over the last τ seconds
            (docs/kinematics.md). Defaults to 0.25 s when the dataclass is built directly.
        drive_configuration: ``"rear"`` (wheels 6 and 8 driven, the paper's) or ``"awd"`` (all
            four, each side's pair at one rate) (docs/slip.md).
        slip_model: The wheel-driven mode's slip model: ``"ideal"`` rolling, ``"icr"`` or
            ``"power"`` (docs/slip.md).
        slip_chi: χ ≥ 1, the expansion of the treads' instantaneous centres of rotation.
        slip_chi_asymmetry: ε, its left/right asymmetry.
        slip_x_icr: x_ICR (m), the chassis ICR's longitudinal offset, ahead of P.
        slip_efficiency: η, the treads' longitudinal efficiency.
        slip_power_gain, slip_power_exponent: c and p of the ``power`` expansion
            χ = 1 + c·[(Δω² + δ²)^(p/2) − δ^p].
        friction_coefficient: μ, the tyres' Coulomb friction on the ground (docs/dynamics.md).
        friction_tangential: The springs closure's tangential forces: ``"law"`` (the friction
            law: a skid turn's lateral drag, the driven wheels' push and brake), ``"distribution"``
            (the terrain issue's rule) or ``"auto"`` (the law for ``awd`` with ``icr``).
        friction_slip_velocity: v_ε (m/s), the regularisation of the friction law
            f = −μλ·s/√(|s|² + v_ε²) at small slip velocities s.
        motor_torque_limit: The largest torque a wheel's motor gives about its axle (N·m); the
            URDF's wheel joints' ``effort``.
    """

    wheel_radius: float
    wheel_width: float
    wheel_mass: float
    track: float
    wheelbase: float
    cm_height: float
    chassis_mass: float
    chassis_length: float
    chassis_width: float
    chassis_height: float
    rocker_length: float
    rocker_rest_angle: float
    rocker_mass: float
    rocker_angle_limit: float
    rocker_spring_stiffness: float
    rocker_damping: float
    roll_gain: float
    pitch_gain: float
    response_time: float = 0.25
    drive_configuration: str = "rear"
    slip_model: str = "ideal"
    slip_chi: float = 1.0
    slip_chi_asymmetry: float = 0.0
    slip_x_icr: float = 0.0
    slip_efficiency: float = 1.0
    slip_power_gain: float = 0.0
    slip_power_exponent: float = 0.5
    friction_coefficient: float = 0.8
    friction_tangential: str = "auto"
    friction_slip_velocity: float = 0.02
    motor_torque_limit: float = 60.0

    def __post_init__(self) -> None:
        """Validate every value (a number in its range, or one of its words) and the geometry
        as a whole."""
        kinds = {attr: (f"{sec}.{key}", rng) for sec, keys in _SCHEMA.items()
                 for key, (attr, rng) in keys.items()}
        words = {attr: (f"{sec}.{key}", options) for sec, keys in _CHOICES.items()
                 for key, (attr, options) in keys.items()}
        for f in fields(self):
            if f.name in words:
                dotted, options = words[f.name]
                _check_word(getattr(self, f.name), dotted, options, None)
            else:
                dotted, rng = kinds[f.name]
                _check_value(getattr(self, f.name), dotted, rng, None)
        _check_geometry(self)

    @property
    def half_track(self) -> float:
        """Half the track, a/2 (m)."""
        return 0.5 * self.track

    def with_overrides(self, overrides: Mapping[str, Any], source: Any = None) -> RobotParameters:
        """Return a copy with values overridden from a nested mapping like the TOML file's.

        Args:
            overrides: e.g. ``{"wheel": {"radius": 0.12}}``.
            source: Where the overrides came from, for error messages.
        """
        changes = _flatten(overrides, source, partial=True)
        try:
            return replace(self, **changes)
        except ParameterError as exc:
            raise ParameterError(exc.detail, key=exc.key, source=source) from None

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested dictionary in the layout of the TOML file (numbers and words)."""
        return {sec: {**{key: getattr(self, attr)
                         for key, (attr, _) in _CHOICES.get(sec, {}).items()},
                      **{key: getattr(self, attr)
                         for key, (attr, _) in _SCHEMA.get(sec, {}).items()}}
                for sec in _SECTIONS}


def _check_value(value: Any, dotted: str, rng: Range, source: Any) -> float:
    """``value`` as a float inside ``rng`` (:func:`~robotnik_pin.util.validation.check_number`), or a
    ParameterError naming the dotted key and the file."""
    return check_number(value, lambda m: ParameterError(m, key=dotted, source=source), within=rng)


def _check_word(value: Any, dotted: str, options: tuple[str, ...], source: Any) -> str:
    """``value`` if it is one of ``options``, or a ParameterError naming the dotted key."""
    if not isinstance(value, str) or value not in options:
        raise ParameterError(f"must be one of {', '.join(options)}, got {value!r}", key=dotted,
                             source=source)
    return value


def _check_geometry(p: RobotParameters) -> None:
    """Refuse a robot that cannot be built: bodies that overlap at rest, a pivot out of place.

    Bodies at rest, in the chassis frame (origin at the CM, x forward, y left, z up;
    :mod:`robotnik_pin.robot.geometry`, :mod:`robotnik_pin.robot.urdf_build`): the body box
    ``|x| ≤ L/2, |y| ≤ W/2, |z| ≤ H/2``; the tyre of each wheel, a cylinder of radius R and width w
    about the y axis, centred on the axle ``B = (±b/2, ±a/2, R − h)`` (b the wheelbase, a the
    track, h the CM height); the pivot ``C = B + BC·(cos α, 0, sin α)``.

    1. **Pivot above the axle**: z_C − z_B = BC·sin α > 0 ⇔ α ∈ (0, π/2) with BC > 0 (the range
       of ``rocker.rest_angle``; for α ≥ π/2 the arm would no longer trail, for α ≤ 0 the pivot
       would lie at or below the axle). The pivot must also lie below the chassis top:
       R + BC·sin α < h + H/2.
    2. **Body above the ground**: the bottom of the box, h − H/2 above the ground, must be > 0.
    3. **Tyre clear of the body**: the cylinder and the box are both products of a y interval and
       an x–z shape (a disc, a rectangle), so they intersect iff both factors do. The y intervals
       ``[a/2 − w/2, a/2 + w/2]`` and ``[−W/2, W/2]`` overlap iff a/2 − w/2 < W/2 (by symmetry
       the left wheels suffice); the disc of radius R about (b/2, R − h) meets the rectangle iff
       the distance d from its centre to the rectangle — with dx = max(b/2 − L/2, 0),
       dz = max(|R − h| − H/2, 0), d = √(dx² + dz²) — is below R. The tyre is clear when
       a/2 − w/2 ≥ W/2 + c or d ≥ R + c (c = :data:`MIN_CLEARANCE`).
    4. **Tyres of a side clear of each other**: the front and rear tyres of a side are coaxial
       discs of radius R at rest, b apart: they are clear iff b ≥ 2R + c.

    Raises:
        ParameterError: naming the key to change, the values and the reason.
    """
    c = MIN_CLEARANCE
    pivot_height = p.wheel_radius + p.rocker_length * math.sin(p.rocker_rest_angle)
    top = p.cm_height + p.chassis_height / 2
    if pivot_height >= top:
        raise ParameterError(
            f"rocker pivot at {pivot_height:.4g} m lies above the chassis top ({top:.4g} m)",
            key="chassis.cm_height")
    bottom = p.cm_height - p.chassis_height / 2
    if bottom <= 0.0:
        raise ParameterError(
            f"the chassis body (height {p.chassis_height:.4g} m about the CM at "
            f"{p.cm_height:.4g} m) reaches {bottom:.4g} m, into the ground",
            key="chassis.height")
    lateral_gap = p.half_track - p.wheel_width / 2 - p.chassis_width / 2
    dx = max(p.wheelbase / 2 - p.chassis_length / 2, 0.0)
    dz = max(abs(p.wheel_radius - p.cm_height) - p.chassis_height / 2, 0.0)
    if lateral_gap < c and math.hypot(dx, dz) < p.wheel_radius + c:
        raise ParameterError(
            f"the tyres hit the chassis body: a tyre's inner face lies at "
            f"{p.half_track - p.wheel_width / 2:.4g} m from the centre plane, the body's side at "
            f"{p.chassis_width / 2:.4g} m (need {c:g} m of clearance), and the tyre is not below "
            "or beside the body either; narrow the body, narrow the tyres or widen the track",
            key="chassis.width")
    if p.wheelbase < 2 * p.wheel_radius + c:
        raise ParameterError(
            f"the front and rear tyres of a side overlap: wheelbase {p.wheelbase:.4g} m < "
            f"2R + {c:g} m = {2 * p.wheel_radius + c:.4g} m", key="chassis.wheelbase")


def _flatten(data: Mapping[str, Any], source: Any, *, partial: bool) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ParameterError("expected a table of sections", source=source)
    out: dict[str, Any] = {}
    for sec in data:
        if sec not in _SECTIONS:
            raise ParameterError(
                f"unknown section (known: {', '.join(_SECTIONS)})", key=str(sec), source=source
            )
        if not isinstance(data[sec], Mapping):
            raise ParameterError("expected a table", key=str(sec), source=source)
        known = (*_CHOICES.get(sec, {}), *_SCHEMA.get(sec, {}))
        for key in data[sec]:
            if key not in known:
                raise ParameterError(
                    f"unknown key (known: {', '.join(known)})", key=f"{sec}.{key}",
                    source=source,
                )
    for sec in _SECTIONS:
        table = data.get(sec, {})
        for key, (attr, options) in _CHOICES.get(sec, {}).items():
            if key in table:
                out[attr] = _check_word(table[key], f"{sec}.{key}", options, source)
        for key, (attr, rng) in _SCHEMA.get(sec, {}).items():
            if key not in table:
                if partial or sec in _OPTIONAL_SECTIONS:
                    continue
                raise ParameterError("missing", key=f"{sec}.{key}", source=source)
            out[attr] = _check_value(table[key], f"{sec}.{key}", rng, source)
    return out


def load_parameters(path: str | Path | None = None) -> RobotParameters:
    """Load and validate a robot parameter file.

    Args:
        path: TOML file; ``None`` loads the defaults shipped with the package.

    Raises:
        ParameterError: unreadable or malformed file, missing/unknown key, wrong type, bad value.
    """
    if path is None:
        text = resources.files("robotnik_pin").joinpath("data", DEFAULT_PARAMETERS_FILE).read_text()
        source: Any = "robotnik_pin/data/" + DEFAULT_PARAMETERS_FILE
        data = parse_toml(text, lambda msg: ParameterError(msg, source=source))
    else:
        source = Path(path)
        data = read_toml(source, lambda msg: ParameterError(msg, source=source))
    values = _flatten(data, source, partial=False)
    try:
        return RobotParameters(**values)
    except ParameterError as exc:
        raise ParameterError(exc.detail, key=exc.key, source=source) from exc


_DEFAULT: RobotParameters | None = None


def default_parameters() -> RobotParameters:
    """The shipped default parameters (cached)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_parameters()
    return _DEFAULT
