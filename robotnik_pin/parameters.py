"""Robot parameters: one TOML file, loaded into a validated, frozen dataclass.

The defaults ship with the package (``robotnik_pin/data/robotnik.toml``). Every number carries a unit,
documented in that file and in :class:`RobotParameters`. A missing key, an unknown key, a wrong type, a
non-finite value or a non-positive length or mass is rejected with :class:`ParameterError` naming the key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from .exceptions import ParameterError
from .io import parse_toml, read_toml

__all__ = ["DEFAULT_PARAMETERS_FILE", "RobotParameters", "default_parameters", "load_parameters"]

DEFAULT_PARAMETERS_FILE = "robotnik.toml"

# (section, key) -> (attribute, kind) ; kind: "positive", "nonnegative", "angle"
_SCHEMA: dict[str, dict[str, tuple[str, str]]] = {
    "wheel": {
        "radius": ("wheel_radius", "positive"),
        "width": ("wheel_width", "positive"),
        "mass": ("wheel_mass", "positive"),
    },
    "chassis": {
        "track": ("track", "positive"),
        "wheelbase": ("wheelbase", "positive"),
        "cm_height": ("cm_height", "positive"),
        "mass": ("chassis_mass", "positive"),
        "length": ("chassis_length", "positive"),
        "width": ("chassis_width", "positive"),
        "height": ("chassis_height", "positive"),
    },
    "rocker": {
        "length": ("rocker_length", "positive"),
        "rest_angle": ("rocker_rest_angle", "angle"),
        "mass": ("rocker_mass", "positive"),
        "angle_limit": ("rocker_angle_limit", "positive"),
        "spring_stiffness": ("rocker_spring_stiffness", "nonnegative"),
        "damping": ("rocker_damping", "nonnegative"),
    },
    "driving": {
        "roll_gain": ("roll_gain", "nonnegative"),
        "pitch_gain": ("pitch_gain", "nonnegative"),
        "response_time": ("response_time", "positive"),
    },
}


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

    def __post_init__(self) -> None:
        """Validate every value (finite, sign) and the geometry as a whole."""
        kinds = {attr: (f"{sec}.{key}", kind) for sec, keys in _SCHEMA.items()
                 for key, (attr, kind) in keys.items()}
        for f in fields(self):
            dotted, kind = kinds[f.name]
            _check_value(getattr(self, f.name), dotted, kind, None)
        if not 0.0 < self.rocker_rest_angle < math.pi / 2:
            raise ParameterError(
                f"must lie in (0, pi/2) rad, got {self.rocker_rest_angle}", key="rocker.rest_angle"
            )
        pivot_height = self.wheel_radius + self.rocker_length * math.sin(self.rocker_rest_angle)
        if pivot_height >= self.cm_height + self.chassis_height / 2:
            raise ParameterError(
                f"rocker pivot at {pivot_height:.4g} m lies above the chassis top "
                f"({self.cm_height + self.chassis_height / 2:.4g} m)",
                key="chassis.cm_height",
            )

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
        return replace(self, **changes)

    def to_dict(self) -> dict[str, dict[str, float]]:
        """Nested dictionary in the layout of the TOML file."""
        return {sec: {key: getattr(self, attr) for key, (attr, _) in keys.items()}
                for sec, keys in _SCHEMA.items()}


def _check_value(value: Any, dotted: str, kind: str, source: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(
            f"expected a number, got {type(value).__name__} {value!r}", key=dotted, source=source
        )
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"must be finite, got {value}", key=dotted, source=source)
    if kind == "positive" and value <= 0.0:
        raise ParameterError(f"must be positive, got {value}", key=dotted, source=source)
    if kind == "nonnegative" and value < 0.0:
        raise ParameterError(f"must be non-negative, got {value}", key=dotted, source=source)
    return value


def _flatten(data: Mapping[str, Any], source: Any, *, partial: bool) -> dict[str, float]:
    if not isinstance(data, Mapping):
        raise ParameterError("expected a table of sections", source=source)
    out: dict[str, float] = {}
    for sec in data:
        if sec not in _SCHEMA:
            raise ParameterError(
                f"unknown section (known: {', '.join(_SCHEMA)})", key=str(sec), source=source
            )
        if not isinstance(data[sec], Mapping):
            raise ParameterError("expected a table", key=str(sec), source=source)
        for key in data[sec]:
            if key not in _SCHEMA[sec]:
                raise ParameterError(
                    f"unknown key (known: {', '.join(_SCHEMA[sec])})", key=f"{sec}.{key}",
                    source=source,
                )
    for sec, keys in _SCHEMA.items():
        for key, (attr, kind) in keys.items():
            table = data.get(sec, {})
            if key not in table:
                if partial:
                    continue
                raise ParameterError("missing", key=f"{sec}.{key}", source=source)
            out[attr] = _check_value(table[key], f"{sec}.{key}", kind, source)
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
