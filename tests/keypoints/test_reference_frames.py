"""Frames of reference: axis conventions, units, proper rotations, up-axis / handedness checks."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.keypoints.formats import CANONICAL_NAMES
from kinepose_torch.keypoints.reference_frames import (
    axis_vector,
    check_handedness,
    check_up_axis,
    default_forward,
    estimate_up_axis,
    frame_defaults,
    frame_rotation,
    to_skeleton_frame,
)

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
AXES = ["x", "y", "z", "-x", "-y", "-z"]
_MAP = {"Hip": "Pelvis", "RHip": "HipR", "RKnee": "KneeR", "RAnkle": "AnkleR", "LHip": "HipL",
        "LKnee": "KneeL", "LAnkle": "AnkleL", "Spine": "SpineUp", "Thorax": "Neck",
        "Head": "Head", "LShoulder": "ShoulderL", "LElbow": "ElbowL", "LWrist": "WristL",
        "RShoulder": "ShoulderR", "RElbow": "ElbowR", "RWrist": "WristR"}


def body(frames: int = 3) -> np.ndarray:
    """H36M-17 points of the rest chain in the skeleton frame (Z up, X forward), metres."""
    skel = load_skeleton("kinepose19", dtype=torch.float64)
    rest = skel.rest_positions.numpy()
    p = np.zeros((17, 3))
    for i, n in enumerate(CANONICAL_NAMES):
        if n == "Nose":
            p[i] = 0.5 * (rest[skel.index("Neck")] + rest[skel.index("Head")]) + [0.1, 0, 0]
        else:
            p[i] = rest[skel.index(_MAP[n])]
    p[[2, 5]] += [0.05, 0, 0]  # knees slightly forward
    noise = np.random.default_rng(0).normal(scale=0.005, size=(frames, 17, 3))
    return p + noise


@pytest.mark.parametrize("up, fwd", [(u, f) for u, f in itertools.product(AXES, AXES)
                                     if u[-1] != f[-1]])
def test_frame_rotation_is_proper_and_maps_axes(up, fwd):
    m = frame_rotation(up, fwd)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(m) == pytest.approx(1.0)
    np.testing.assert_allclose(m @ axis_vector(up), [0, 0, 1])
    np.testing.assert_allclose(m @ axis_vector(fwd), [1, 0, 0])


@pytest.mark.parametrize("up", AXES)
def test_default_forward_and_left_handed_reflection(up):
    m = frame_rotation(up)
    np.testing.assert_allclose(m @ axis_vector(default_forward(up)), [1, 0, 0])
    assert np.linalg.det(frame_rotation(up, handedness="left")) == pytest.approx(-1.0)


def test_camera_frame_y_down_facing_camera_by_hand():
    p = body()
    cam = np.stack([p[..., 1], -p[..., 2], -p[..., 0]], -1)  # x right, y down, z away
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = to_skeleton_frame(cam * 1000, "-y", "-z", units="mm", fmt="h36m17")
    np.testing.assert_allclose(got, p, atol=1e-12)
    got = to_skeleton_frame(cam, fmt="motionbert17")  # its defaults: -y, -z, normalized
    np.testing.assert_allclose(got, p, atol=1e-12)


@pytest.mark.parametrize("units, scale", [("m", 1.0), ("cm", 100.0), ("mm", 1000.0),
                                          ("normalized", 1.0)])
def test_y_up_world_units(units, scale):
    p = body()
    yup = np.stack([p[..., 1], p[..., 2], p[..., 0]], -1) * scale  # Y up, facing +Z (BVH-like)
    got = to_skeleton_frame(yup, "y", units=units)
    np.testing.assert_allclose(got, p, atol=1e-9)


def test_round_trip_every_convention_and_torch():
    p = body()
    for up, fwd in itertools.product(AXES, AXES):
        if up[-1] == fwd[-1]:
            continue
        src = p @ frame_rotation(up, fwd)  # inverse of p_skel = M p_in
        np.testing.assert_allclose(to_skeleton_frame(src, up, fwd), p, atol=1e-12)
    t = torch.tensor(p, dtype=torch.float32)
    out = to_skeleton_frame(t, "z", units="mm")
    assert torch.is_tensor(out) and out.dtype == torch.float32
    torch.testing.assert_close(out, t / 1000)


def test_left_handed_input_is_mirrored_back():
    p = body()
    lh = p * [1, -1, 1]  # left-handed Z-up: Y points right
    np.testing.assert_allclose(to_skeleton_frame(lh, "z", "x", handedness="left"), p)


def test_bad_options_raise():
    p = body()
    with pytest.raises(ValueError, match="perpendicular"):
        to_skeleton_frame(p, "z", "-z")
    with pytest.raises(ValueError, match="up_axis"):
        to_skeleton_frame(p, "up")
    with pytest.raises(ValueError, match="units"):
        to_skeleton_frame(p, "z", units="inch")
    with pytest.raises(ValueError, match="handedness"):
        to_skeleton_frame(p, "z", handedness="both")
    with pytest.raises(ValueError, match="up_axis: required"):
        to_skeleton_frame(p)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        to_skeleton_frame(p[..., :2], "z")


def test_check_up_axis_warns_on_disagreement():
    p = body()
    assert estimate_up_axis(p, "h36m17")[0] == "z"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_up_axis(p, "z", "h36m17") == "z"
    with pytest.warns(UserWarning, match=r"up_axis='y' disagrees.*closest to 'z'"):
        check_up_axis(p, "y", "h36m17")
    cam = np.stack([p[..., 1], -p[..., 2], -p[..., 0]], -1)
    with pytest.warns(UserWarning, match="closest to '-y'"):
        to_skeleton_frame(cam, "y", fmt="h36m17")


def test_check_handedness_warns_on_mirrored_data():
    p = body()
    assert check_handedness(p, "h36m17") > 0.5
    mirrored = p * [1, -1, 1]
    with pytest.warns(UserWarning, match="mirrored"):
        assert check_handedness(mirrored, "h36m17") < -0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # explicit handedness='left' skips the check
        to_skeleton_frame(mirrored, "z", "x", handedness="left", fmt="h36m17")


def test_frame_defaults_per_format():
    assert frame_defaults("h36m17") == {"up_axis": "z", "forward_axis": None, "units": "mm"}
    assert frame_defaults("motionbert17") == {"up_axis": "-y", "forward_axis": "-z",
                                              "units": "normalized"}
    assert frame_defaults("mediapipe33")["up_axis"] == "-y"
    assert frame_defaults("mediapipe33")["units"] == "m"


def test_real_videopose3d_is_z_up_without_warning():
    path = DATA / "videopose3d_h36m17.npy"
    if not path.is_file():
        pytest.skip(f"{path} absent")
    pts = np.load(path, allow_pickle=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_up_axis(pts, "z", "h36m17") == "z"
        out = to_skeleton_frame(pts, fmt="h36m17")
    assert out.shape == pts.shape and 1.0 < np.ptp(out[..., 2]) < 2.0  # a body in metres
    with pytest.warns(UserWarning):
        check_up_axis(pts, "-y", "h36m17")
