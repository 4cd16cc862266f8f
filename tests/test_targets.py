"""Targets: shipped files load, are simple and not centrally symmetric; bad files fail clearly."""

import json

import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.moments import polygon_moments
from momentvs.sim import available_targets, load_target, segmentation_range
from momentvs.sim.targets import Target


def test_at_least_three_shipped_targets():
    names = available_targets()
    assert "pin" in names and len(names) >= 3


@pytest.mark.parametrize("name", ["pin", "bracket", "arrow"])
def test_shipped_target_is_valid_and_not_centrally_symmetric(name):
    t = load_target(name)
    assert isinstance(t, Target) and t.name == name
    m = polygon_moments(t.outline, order=3, check=True)
    # centroid at the origin (re-centred on load)
    assert abs(float(m.xg)) < 1e-12 and abs(float(m.yg)) < 1e-12
    # normalized third-order moments clearly non-zero: Liu's features do not vanish
    a = float(m.m00)
    s = float(m.mu[2, 0] + m.mu[0, 2]) / a
    skew = np.array([m.mu[3, 0], m.mu[2, 1], m.mu[1, 2], m.mu[0, 3]]) / (a * s**1.5)
    assert np.abs(skew).max() > 0.1
    # the target's colour is segmented, the plate's is not
    lo, hi = np.array(t.seg_lower), np.array(t.seg_upper)
    assert np.all((lo <= t.colour) & (t.colour <= hi))
    assert not np.all((lo <= t.plate_colour) & (t.plate_colour <= hi))


def test_pin_size_within_spec():
    t = load_target("pin")
    assert 0.060 <= t.size <= 0.100


def test_segmentation_range_midpoint():
    lo, hi = segmentation_range((200, 30, 30), (230, 230, 230))
    assert hi[1] == 130 and hi[2] == 130  # midpoint in the discriminating channels
    assert lo[0] == 140 and hi[0] == 255  # band around the colour elsewhere


def _write(tmp_path, data, name="t.json"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


GOOD = {
    "format": "momentvs-target/1",
    "name": "tri",
    "outline_mm": [[0, 0], [40, 0], [0, 30]],
    "colour": [200, 30, 30],
    "plate": {"size_mm": [200, 200], "colour": [235, 235, 235]},
}


def test_user_file_loads(tmp_path):
    t = load_target(_write(tmp_path, GOOD))
    assert t.name == "tri" and t.outline.shape == (3, 2)
    assert np.isclose(float(polygon_moments(t.outline, order=1).m00), 0.04 * 0.03 / 2)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"outline_mm": [[0, 0], [10, 10], [10, 0], [0, 10]]}, "simple"),
        ({"outline_mm": [[0, 0], [1, 1]]}, "at least 3"),
        ({"colour": [300, 0, 0]}, "0..255"),
        ({"colour": "red"}, "three numbers"),
        ({"plate": {"size_mm": [10, 10], "colour": [235, 235, 235]}}, "inside the plate"),
        ({"plate": {"colour": [235, 235, 235]}}, "outline_mm or size_mm"),
        ({"format": "other/2"}, "unknown format"),
        ({"segmentation": {"lower": [0, 0, 0], "upper": [255, 255, 255]}}, "plate colour"),
    ],
)
def test_bad_files(tmp_path, change, message):
    with pytest.raises(InputError, match=message):
        load_target(_write(tmp_path, {**GOOD, **change}))


def test_missing_key_invalid_json_missing_file(tmp_path):
    data = dict(GOOD)
    del data["colour"]
    with pytest.raises(InputError, match="missing key 'colour'"):
        load_target(_write(tmp_path, data))
    with pytest.raises(InputError, match="not valid JSON"):
        load_target(_write(tmp_path, "{not json"))
    with pytest.raises(InputError, match="not found"):
        load_target(tmp_path / "nope.json")
    with pytest.raises(InputError, match="unknown target"):
        load_target("no-such-target")
