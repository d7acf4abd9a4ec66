"""Intrinsics from rendered ChArUco views with a known camera, and the calibration file."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from formctl.errors import InputError
from formctl.tracking.calibrate import BoardSpec, Collector
from formctl.tracking.camera import CameraPose, read_calibration
from formctl.tracking.render import Optics, SyntheticCamera
from tests.tracking.conftest import camera, scene


def _views(spec: BoardSpec, cal, n: int, rng) -> list[np.ndarray]:
    """The board at 0.5-0.7 m from the camera, tilted up to 35°, over the whole image."""
    w, h = spec.extent
    local = np.array(
        [[-w / 2, h / 2, 0], [w / 2, h / 2, 0], [w / 2, -h / 2, 0], [-w / 2, -h / 2, 0]]
    )
    cam = SyntheticCamera(cal, CameraPose.looking_down((0, 0, 0)), scene(), Optics(0.6, 2, 0.1))
    tex = spec.image(64)
    out = []
    for _ in range(n):
        rot = cv2.Rodrigues(np.radians(rng.uniform(-35, 35, 3)) * [1, 1, 0.3])[0]
        pos = [rng.uniform(-0.12, 0.12), rng.uniform(-0.06, 0.06), -rng.uniform(0.5, 0.7)]
        out.append(cam.render_plane(tex, local @ rot.T + pos))
    return out


def test_calibration_recovers_focal_length_and_distortion(tmp_path, rng):
    cal, _ = camera()
    cal.distortion = np.array([-0.12, 0.03, 0.0, 0.0, 0.0])
    spec = BoardSpec()
    c = Collector(spec)
    for img in _views(spec, cal, 12, rng):
        c.add(img)
    got = c.calibrate()
    assert got.views >= 10
    assert got.rms_px < 0.5
    assert abs(got.camera_matrix[0, 0] / cal.camera_matrix[0, 0] - 1) < 0.01
    assert abs(got.distortion[0] - cal.distortion[0]) < 0.03
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(got.to_json()))
    back = read_calibration(path)
    assert np.array_equal(back.camera_matrix, got.camera_matrix)
    assert back.image_size == (1280, 720)


def test_too_few_views_say_so(rng):
    c = Collector(BoardSpec())
    c.add(np.full((720, 1280), 128, np.uint8))  # no board in view
    with pytest.raises(InputError, match="0 usable board views, need at least 5"):
        c.calibrate()


def test_a_missing_or_malformed_calibration_file_says_what_to_do(tmp_path):
    with pytest.raises(InputError, match="not found: calibrate with `formctl track calibrate"):
        read_calibration(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "formctl-calibration/1", "camera_matrix": [[1, 0], [0, 1]]}')
    with pytest.raises(InputError, match="not a formctl calibration"):
        read_calibration(bad)


_json = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner, max_size=4)
    ),
    max_leaves=20,
)
_fields = st.fixed_dictionaries(
    {},
    optional={
        "format": st.sampled_from(["formctl-calibration/1", "x"]),
        "camera_matrix": _json | st.just([[900, 0, 640], [0, 900, 360], [0, 0, 1]]),
        "distortion": _json | st.just([0.1, 0, 0, 0, 0]),
        "image_size": _json | st.just([1280, 720]),
        "rms_px": _json,
        "views": _json,
    },
)


_GOOD = {
    "format": "formctl-calibration/1",
    "camera_matrix": [[900, 0, 640], [0, 900, 360], [0, 0, 1]],
    "distortion": [0, 0, 0, 0, 0],
    "image_size": [1280, 720],
}


@settings(max_examples=150, deadline=None)
@given(doc=_fields | _json)
@example(doc=_GOOD)
@example(doc={**_GOOD, "views": float("inf")})  # int(inf) overflows
@example(doc={**_GOOD, "camera_matrix": [[float("nan"), 0, 640], [0, 900, 360], [0, 0, 1]]})
def test_any_calibration_file_loads_or_is_refused_in_one_line(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("cal") / "c.json"
    path.write_text(json.dumps(doc))
    try:
        cal = read_calibration(path)
    except InputError as exc:
        assert len(exc.problems) == 1 and str(path) in exc.problems[0]
    else:
        assert cal.camera_matrix.shape == (3, 3) and cal.camera_matrix[0, 0] > 0


def test_the_documented_calibration_fields_are_the_schema_s():
    """docs/how-to/tracking.md's table of the calibration file lists exactly the model's fields, and
    a file `formctl track calibrate` writes validates against it."""
    from pathlib import Path

    from formctl.tracking.camera import CalibrationFile, pinhole

    doc = (Path(__file__).parents[2] / "docs" / "how-to" / "tracking.md").read_text(
        encoding="utf-8"
    )
    table = doc.split("| field | required | meaning |")[1].split("\n\n")[0]
    documented = [row.split("`")[1] for row in table.splitlines()[2:]]
    assert documented == list(CalibrationFile.model_fields)
    schema = CalibrationFile.model_json_schema()
    assert set(schema["required"]) == {"format", "image_size", "camera_matrix", "distortion"}
    CalibrationFile.model_validate(pinhole(1280, 720, 1108.5).to_json())
