"""Units and axes checked against anatomy (kinepose_torch.keypoints.anatomy)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.keypoints.anatomy import (
    PLAUSIBLE_HEIGHT_M,
    check_frame,
    estimate_body_size,
    suggest_units,
)

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


@pytest.fixture(scope="module")
def metres():
    """A kinepose19 subject (1.58 m ankle to head) in metres, Z up."""
    sk = kp.load_skeleton(dtype=torch.float64)
    return paper_sequences(sk, seed=4, frames=8).keypoints[0].numpy()


def test_height_of_the_template_subject_in_every_unit(metres):
    for units, scale in (("m", 1.0), ("cm", 100.0), ("mm", 1000.0)):
        size = estimate_body_size(metres * scale, "h36m17", units)
        assert size.height == pytest.approx(1.582, abs=0.02)
        assert size.segments["HipR->KneeR"] == pytest.approx(0.432, abs=0.01)
    tall = estimate_body_size(metres * 1.2, "h36m17", "m")
    assert tall.height == pytest.approx(1.2 * 1.582, abs=0.03) and tall.factor == pytest.approx(
        1.2, abs=0.02)


def test_suggest_units():
    assert suggest_units(0.0017, "mm") == "m"  # a metres file read as mm
    assert suggest_units(1700.0, "m") == "mm"
    assert suggest_units(170.0, "m") == "cm"
    assert suggest_units(1.7e6, "m") is None  # nothing makes it a person
    assert suggest_units(math.nan, "m") is None and suggest_units(1.0, "normalized") is None


def test_check_frame_units_and_up_axis(metres):
    ok = check_frame(metres * 1000.0, "h36m17", "z", "mm")
    assert ok.ok and ok.units_plausible and ok.up_plausible and ok.data_up_axis == "z"
    lo, hi = PLAUSIBLE_HEIGHT_M
    assert lo <= ok.height <= hi
    wrong = check_frame(metres, "h36m17", "z", "mm")
    assert wrong.units_plausible is False and wrong.suggested_units == "m" and not wrong.ok
    y_down = metres[..., [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
    side = check_frame(y_down, "h36m17", "z", "m")
    assert side.up_plausible is False and side.data_up_axis == "-y"
    assert side.up_angle_deg == pytest.approx(90.0, abs=15.0)
    assert check_frame(y_down, "h36m17", "-y", "m").ok
    norm = check_frame(metres, "h36m17", "z", "normalized")
    assert norm.units_plausible is None and norm.ok  # no absolute size to check


def test_degenerate_data_are_not_checked():
    zeros = np.zeros((3, 17, 3))
    c = check_frame(zeros, "h36m17", "z", "m")
    assert c.units_plausible is None and c.up_plausible is None and math.isnan(c.height)
    nan = np.full((3, 17, 3), np.nan)
    assert check_frame(nan, "h36m17", "z", "m").ok


def test_real_videopose3d_is_plausible_as_mm_only():
    path = DATA / "videopose3d_h36m17.npy"
    if not path.exists():
        pytest.skip("shared data not available")
    pts = np.load(path, allow_pickle=False)
    assert check_frame(pts, "h36m17", "z", "mm").ok
    assert check_frame(pts, "h36m17", "z", "m").suggested_units == "mm"
