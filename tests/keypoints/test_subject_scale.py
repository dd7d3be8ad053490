"""Metres per data unit: stated units, a format's documented scale, a known subject height."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.keypoints.anatomy import estimate_body_size
from kinepose_torch.keypoints.formats import as_format, parse_keypoint_format
from kinepose_torch.keypoints.subject_scale import (
    ANKLE_HEIGHT_FRACTION,
    DEFAULT_SUBJECT_HEIGHT_M,
    input_scale,
)


@pytest.fixture(scope="module")
def pts():
    sk = load_skeleton("kinepose19", dtype=torch.float64)
    return generate_sequences(sk, ("a",), 1, 20, False, seed=1).keypoints[0].numpy()  # metres


def _standing(points, mpu):
    return estimate_body_size(points * mpu, "h36m17", "m").height / (1 - ANKLE_HEIGHT_FRACTION)


def test_units_formats_and_subject_height(pts):
    assert input_scale(pts * 1000, "h36m17", "mm").metres_per_unit == 0.001
    fmt = as_format("cmu_bvh")
    assert fmt.metres_per_unit == pytest.approx(0.0254 / 0.45, rel=1e-4)
    s = input_scale(pts / 0.05644, "h36m17", "normalized")  # no documented scale: assumed
    assert s.source == "assumed" and "assumed 1.70 m" in s.description
    assert _standing(pts / 0.05644, s.metres_per_unit) == pytest.approx(DEFAULT_SUBJECT_HEIGHT_M)
    t = input_scale(pts * 37.0, "h36m17", "mm", subject_height=1.85)
    assert t.source == "subject_height"
    assert _standing(pts * 37.0, t.metres_per_unit) == pytest.approx(1.85)
    with pytest.raises(ValueError, match="subject_height"):
        input_scale(pts, "h36m17", "m", subject_height=17.0)


def test_format_scale_key_is_validated():
    base = {"keypoints": ["a", "b"], "default_units": "normalized"}
    assert parse_keypoint_format({**base, "metres_per_unit": 0.5}).metres_per_unit == 0.5
    with pytest.raises(ValueError, match="metres_per_unit"):
        parse_keypoint_format({**base, "metres_per_unit": -1})


def test_format_scale_applies_to_normalized(pts):
    fmt = parse_keypoint_format({"name": "mine", "keypoints": list(as_format("h36m17").keypoints),
                                 "default_units": "normalized", "metres_per_unit": 0.01})
    s = input_scale(np.asarray(pts) * 100, fmt, "normalized")
    assert s.metres_per_unit == 0.01 and s.source == "format" and "mine" in s.description
