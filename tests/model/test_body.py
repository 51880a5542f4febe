import json

import numpy as np
import pytest

import armpose_gpu as ap


def test_defaults_are_adult_sizes():
    b = ap.BodyModel()
    assert 0.3 < b.shoulder_width < 0.5
    assert b.shoulder_position("left")[0] > 0 > b.shoulder_position("right")[0]


def test_keyword_only():
    with pytest.raises(TypeError):
        ap.BodyModel(0.38)  # noqa


def test_json_round_trip(tmp_path):
    b = ap.BodyModel(upper_arm_length=0.31, sleeve_length=0.12, name="subject 7")
    b.save(tmp_path / "body.json")
    assert ap.BodyModel.load(tmp_path / "body.json") == b
    assert json.loads((tmp_path / "body.json").read_text())["upper_arm_length"] == 0.31


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(forearm_length=-0.2), "forearm_length must be > 0"),
        (dict(hand_length=float("nan")), "hand_length must be finite"),
        (dict(upper_arm_length="long"), "upper_arm_length must be a number"),
        (dict(sleeve_length=0.5), "sleeve_length"),
        (dict(torso_width=0.5), "torso_width"),
    ],
)
def test_bad_values_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ap.BodyModel(**kwargs)


def test_bad_files(tmp_path):
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(ValueError, match="not valid JSON"):
        ap.BodyModel.load(tmp_path / "bad.json")
    (tmp_path / "unknown.json").write_text('{"arm_span": 1.7}')
    with pytest.raises(ValueError, match="unknown body model field"):
        ap.BodyModel.load(tmp_path / "unknown.json")
    with pytest.raises(ValueError, match="does not exist"):
        ap.BodyModel.load(tmp_path / "missing.json")


def test_scaled_radii():
    b = ap.BodyModel().scaled_radii(1.25)
    assert b.forearm_radius == pytest.approx(ap.BodyModel().forearm_radius * 1.25)
    assert b.forearm_length == ap.BodyModel().forearm_length
    assert np.isfinite(b.head_width)
