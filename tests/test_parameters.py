"""Parameter file loading and validation."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from robotnik_pin.exceptions import ParameterError
from robotnik_pin.robot.parameters import (
    default_parameters,
    load_parameters,
    parameter_choices,
    parameter_ranges,
)


def _toml(tmp_path, text):
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


def _default_text():
    d = default_parameters().to_dict()
    return "\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {v!r}" for k, v in vals.items())
                     for sec, vals in d.items())


def test_defaults_are_summit_sized():
    p = default_parameters()
    assert p.wheel_radius == pytest.approx(0.11)
    assert p.track == pytest.approx(0.47)
    assert p.wheelbase == pytest.approx(0.46)
    assert p.chassis_mass == pytest.approx(25.0)
    assert p.wheel_mass == pytest.approx(6.5)


def test_round_trip(tmp_path):
    assert load_parameters(_toml(tmp_path, _default_text())) == default_parameters()


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ("radius = 0.11", "", "wheel.radius", "missing"),
        ("radius = 0.11", "radius = -0.11", "wheel.radius", "-0.11 is outside the range [0.02, 1] m"),
        ("radius = 0.11", "radius = 0.0", "wheel.radius", "0 is outside the range [0.02, 1] m"),
        ("radius = 0.11", "radius = 1e-300", "wheel.radius", "1e-300 is outside the range"),
        ("radius = 0.11", "radius = nan", "wheel.radius", "finite"),
        ("radius = 0.11", "radius = inf", "wheel.radius", "finite"),
        ("radius = 0.11", 'radius = "0.11"', "wheel.radius", "number"),
        ("radius = 0.11", "radius = true", "wheel.radius", "number"),
        ("mass = 25.0", "mass = -25.0", "chassis.mass", "outside the range [0.01, 10000] kg"),
        ("mass = 25.0", "mass = 1e300", "chassis.mass", "1e+300 is outside the range"),
        ("width = 0.36", "width = 3.8e299", "chassis.width", "outside the range [0.01, 10] m"),
        ("response_time = 0.25", "response_time = 1e-300", "driving.response_time",
         "outside the range [0.001, 10] s"),
        ("response_time = 0.25", "response_time = 1e-110", "driving.response_time",
         "outside the range [0.001, 10] s"),
        ("roll_gain = 0.03", "roll_gain = 1e200", "driving.roll_gain", "outside the range"),
        ("radius = 0.11", "radius = 0.11\nradiuss = 1.0", "wheel.radiuss", "unknown"),
        ("rest_angle = 0.45", "rest_angle = 2.0", "rocker.rest_angle", "(0, 1.5708) rad"),
        ("rest_angle = 0.45", "rest_angle = 0.0", "rocker.rest_angle", "(0, 1.5708) rad"),
    ],
)
def test_bad_values_name_the_key(tmp_path, old, new, key, words):
    text = _default_text().replace(old, new, 1)
    assert text != _default_text()
    with pytest.raises(ParameterError) as err:
        load_parameters(_toml(tmp_path, text))
    assert err.value.key == key
    assert key in str(err.value) and words in str(err.value)
    assert "robot.toml" in str(err.value)


def test_unknown_section(tmp_path):
    with pytest.raises(ParameterError, match="unknown section") as err:
        load_parameters(_toml(tmp_path, _default_text() + "\n[engine]\npower = 1.0\n"))
    assert err.value.key == "engine"


def test_malformed_toml(tmp_path):
    with pytest.raises(ParameterError, match="malformed TOML"):
        load_parameters(_toml(tmp_path, "[wheel\nradius = 0.1"))


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_parameters(tmp_path / "nope.toml")


def test_overrides():
    p = default_parameters().with_overrides({"wheel": {"radius": 0.12}})
    assert p.wheel_radius == 0.12 and p.track == default_parameters().track
    with pytest.raises(ParameterError) as err:
        default_parameters().with_overrides({"wheel": {"radius": math.nan}})
    assert err.value.key == "wheel.radius"


# --------------------------------------------------------------------------------------------------
# Ranges: the ones documented in the shipped TOML, next to each value, are the ones enforced.
# --------------------------------------------------------------------------------------------------

_SHIPPED = Path(__file__).resolve().parents[1] / "robotnik_pin" / "data" / "robotnik.toml"
_BOUND = {"pi/2": math.pi / 2, "pi": math.pi}


def _documented(pattern: str):
    """``{"section.key": match}`` of the shipped TOML's lines that match ``pattern``."""
    out, section = {}, None
    for line in _SHIPPED.read_text().splitlines():
        head = re.match(r"\[(\w+)\]", line)
        if head:
            section = head.group(1)
            continue
        m = re.match(pattern, line)
        if m:
            out[f"{section}.{m.group(1)}"] = m
    return out


def _documented_ranges():
    """``{"wheel.radius": (low, high, open_low, open_high)}`` from the comments of the TOML."""
    out = {}
    for key, m in _documented(r"(\w+) = [^#]+#.*range ([\[(])([^,]+), ([^\])]+)([\])])").items():
        low, high = (_BOUND.get(x.strip(), None) or float(x) for x in (m.group(3), m.group(4)))
        out[key] = (low, high, m.group(2) == "(", m.group(5) == ")")
    return out


def _documented_choices():
    """``{"slip.model": ("ideal", "icr", "power")}`` from the comments of the TOML."""
    return {key: tuple(w.strip() for w in m.group(2).split("|"))
            for key, m in _documented(r'(\w+) = "\w+" +#.*one of ([\w |]+)').items()}


def test_every_value_of_the_toml_documents_its_range():
    documented = _documented_ranges()
    words = _documented_choices()
    assert set(documented) | set(words) == {
        f"{s}.{k}" for s, t in default_parameters().to_dict().items() for k in t}
    assert len(documented) == 28 and len(words) == 3
    assert words == parameter_choices()


def test_the_drive_and_slip_sections_may_be_left_out(tmp_path):
    """Files written before the drive, slip, friction and motor sections stay valid, with rear
    drive, ideal rolling, μ = 0.8 and 60 N·m motors; a word outside its choices and a slip value
    outside its range name the key."""
    d = default_parameters().to_dict()
    for sec in ("drive", "slip", "friction", "motor"):
        del d[sec]
    text = "\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {v!r}" for k, v in t.items())
                     for sec, t in d.items())
    p = load_parameters(_toml(tmp_path, text))
    assert p == default_parameters()
    assert (p.drive_configuration, p.slip_model, p.slip_chi) == ("rear", "ideal", 1.0)
    assert (p.friction_coefficient, p.friction_slip_velocity, p.motor_torque_limit) == (
        0.8, 0.02, 60.0)
    awd = default_parameters().with_overrides({"drive": {"configuration": "awd"},
                                               "slip": {"model": "icr", "chi": 3.1}})
    assert (awd.drive_configuration, awd.slip_model, awd.slip_chi) == ("awd", "icr", 3.1)
    for table, key, words in (({"drive": {"configuration": "front"}}, "drive.configuration",
                               "must be one of rear, awd, got 'front'"),
                              ({"slip": {"model": 3}}, "slip.model", "must be one of ideal"),
                              ({"slip": {"chi": 0.5}}, "slip.chi", "outside the range"),
                              ({"slip": {"tread": 1.0}}, "slip.tread", "unknown key")):
        with pytest.raises(ParameterError, match=words) as err:
            default_parameters().with_overrides(table)
        assert err.value.key == key


@pytest.mark.parametrize("key", sorted(_documented_ranges()))
def test_values_outside_the_documented_range_are_refused(key, tmp_path):
    low, high, open_low, open_high = _documented_ranges()[key]
    sec, name = key.split(".")
    below = low if open_low else (low - 1e-9 * max(1.0, abs(low)))
    above = high if open_high else high * (1 + 1e-9)
    # a tiny value just past a bound at zero (ranges that span zero contain ±1e-300)
    tiny = (1e-300,) if low > 0 else (-1e-300,) if low == 0 else ()
    for bad in (below, above, -1e300, 1e300, *tiny):
        with pytest.raises(ParameterError) as err:
            default_parameters().with_overrides({sec: {name: bad}})
        assert err.value.key == key
        assert "outside the range" in str(err.value) and key in str(err.value)


@pytest.mark.parametrize("key", sorted(_documented_ranges()))
def test_the_bounds_themselves_follow_the_documented_brackets(key):
    low, high, open_low, open_high = _documented_ranges()[key]
    rng = parameter_ranges()[key]
    assert (low in rng, high in rng) == (not open_low, not open_high)
    assert rng.low == pytest.approx(low, rel=1e-15) and rng.high == pytest.approx(high, rel=1e-15)


def test_huge_integer_is_a_parameter_error():
    with pytest.raises(ParameterError, match="digits is outside the range") as err:
        default_parameters().with_overrides({"chassis": {"track": 2**1100}})
    assert err.value.key == "chassis.track"


# --------------------------------------------------------------------------------------------------
# Geometry that cannot be built. Shipped: R = 0.11, w = 0.10, a = 0.47, b = 0.46, h = 0.24,
# body 0.70 × 0.36 × 0.18: the tyre's inner face at a/2 − w/2 = 0.185 m, the body's side at 0.18 m.
# --------------------------------------------------------------------------------------------------


def _geometry(**chassis):
    return default_parameters().with_overrides({"chassis": chassis})


def test_shipped_tyres_clear_the_body_by_5_mm():
    p = default_parameters()
    assert p.half_track - p.wheel_width / 2 - p.chassis_width / 2 == pytest.approx(0.005, abs=1e-12)


@pytest.mark.parametrize(("width", "ok"), [(0.364, True), (0.368, False), (0.38, False)])
def test_tyre_beside_the_body(width, ok):
    """Beside the body the tyre is clear iff a/2 − w/2 − W/2 ≥ 2 mm: W ≤ 0.366 m."""
    if ok:
        assert _geometry(width=width).chassis_width == width
    else:
        with pytest.raises(ParameterError, match="tyres hit the chassis body") as err:
            _geometry(width=width)
        assert err.value.key == "chassis.width"


@pytest.mark.parametrize(("cm_height", "ok"), [(0.313, True), (0.311, False)])
def test_tyre_below_a_wide_body(cm_height, ok):
    """A 1 m wide body over the wheels: clear iff its bottom h − H/2 is ≥ 2R + 2 mm = 0.222 m."""
    if ok:
        assert _geometry(width=1.0, cm_height=cm_height).chassis_width == 1.0
    else:
        with pytest.raises(ParameterError, match="tyres hit the chassis body"):
            _geometry(width=1.0, cm_height=cm_height)


@pytest.mark.parametrize(("length", "ok"), [(0.2, True), (0.3, False)])
def test_tyre_ahead_of_a_short_wide_body(length, ok):
    """Body 1 m wide, L long: the disc centre (0.23, −0.13) is d = √((0.23 − L/2)² + 0.04²) from
    the body's x–z rectangle; L = 0.2 gives d = 0.136 ≥ 0.112, L = 0.3 gives d = 0.089 < 0.112."""
    assert math.hypot(0.23 - 0.1, 0.04) > 0.112 > math.hypot(0.23 - 0.15, 0.04)
    if ok:
        assert _geometry(width=1.0, length=length).chassis_length == length
    else:
        with pytest.raises(ParameterError, match="tyres hit the chassis body"):
            _geometry(width=1.0, length=length)


@pytest.mark.parametrize(("wheelbase", "ok"), [(0.223, True), (0.221, False)])
def test_tyres_of_a_side_overlap(wheelbase, ok):
    """Front and rear tyres are clear iff b ≥ 2R + 2 mm = 0.222 m."""
    if ok:
        assert _geometry(wheelbase=wheelbase).wheelbase == wheelbase
    else:
        with pytest.raises(ParameterError, match="front and rear tyres") as err:
            _geometry(wheelbase=wheelbase)
        assert err.value.key == "chassis.wheelbase"


def test_pivot_below_the_axle_and_body_in_the_ground():
    with pytest.raises(ParameterError, match=r"\(0, 1.5708\) rad") as err:
        default_parameters().with_overrides({"rocker": {"rest_angle": -0.2}})
    assert err.value.key == "rocker.rest_angle"
    with pytest.raises(ParameterError, match="into the ground") as err:
        _geometry(height=0.5)  # bottom at 0.24 − 0.25 < 0
    assert err.value.key == "chassis.height"


def test_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + _default_text().encode())
    assert load_parameters(path) == default_parameters()
