"""Parameter file loading and validation."""

from __future__ import annotations

import math

import pytest

from robotnik_pin.exceptions import ParameterError
from robotnik_pin.parameters import default_parameters, load_parameters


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
        ("radius = 0.11", "radius = -0.11", "wheel.radius", "positive"),
        ("radius = 0.11", "radius = 0.0", "wheel.radius", "positive"),
        ("radius = 0.11", "radius = nan", "wheel.radius", "finite"),
        ("radius = 0.11", "radius = inf", "wheel.radius", "finite"),
        ("radius = 0.11", 'radius = "0.11"', "wheel.radius", "number"),
        ("radius = 0.11", "radius = true", "wheel.radius", "number"),
        ("mass = 25.0", "mass = -25.0", "chassis.mass", "positive"),
        ("radius = 0.11", "radius = 0.11\nradiuss = 1.0", "wheel.radiuss", "unknown"),
        ("rest_angle = 0.45", "rest_angle = 2.0", "rocker.rest_angle", "pi/2"),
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
