"""Keypoint formats: every built-in YAML, mapping to H36M-17, missing keypoints, user YAML."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.keypoints.formats import (
    CANONICAL_NAMES,
    KeypointFormat,
    canonical_confidence,
    joint_points,
    list_formats,
    load_keypoint_format,
    missing_for,
    named_points,
    to_canonical,
)

BUILT_IN = ["coco17", "h36m17", "halpe26", "mediapipe33", "motionbert17", "openpose25",
            "smpl22", "smpl24"]
SIZES = {"coco17": 17, "h36m17": 17, "halpe26": 26, "mediapipe33": 33, "motionbert17": 17,
         "openpose25": 25, "smpl22": 22, "smpl24": 24}


def test_list_formats_has_all_built_ins():
    assert set(BUILT_IN) <= set(list_formats())


@pytest.mark.parametrize("name", BUILT_IN)
def test_built_in_format_loads_and_covers_kinepose19(name):
    fmt = load_keypoint_format(name)
    assert fmt.name == name and fmt.num_keypoints == SIZES[name]
    assert fmt.description and fmt.source
    assert missing_for("kinepose19", fmt) == []
    pts = np.random.default_rng(0).normal(size=(5, fmt.num_keypoints, 3))
    can = to_canonical(pts, fmt)
    assert can.shape == (5, 17, 3)
    for i, n in enumerate(CANONICAL_NAMES):
        if n in fmt.targets:
            assert np.isfinite(can[:, i]).all(), n
        else:
            assert np.isnan(can[:, i]).all(), n


def test_h36m17_is_identity_and_nose_kept():
    pts = np.random.default_rng(1).normal(size=(3, 17, 3))
    np.testing.assert_array_equal(to_canonical(pts, "h36m17"), pts)
    fmt = load_keypoint_format("h36m17")
    assert fmt.keypoints == CANONICAL_NAMES and fmt.default_up_axis == "z"
    assert fmt.default_units == "mm"


def test_coco17_derived_points():
    fmt = load_keypoint_format("coco17")
    pts = np.random.default_rng(2).normal(size=(4, 17, 3))
    k = {n: pts[:, i] for i, n in enumerate(fmt.keypoints)}
    can = dict(zip(CANONICAL_NAMES, np.moveaxis(to_canonical(pts, fmt), -2, 0), strict=True))
    hip = 0.5 * (k["left_hip"] + k["right_hip"])
    thorax = 0.5 * (k["left_shoulder"] + k["right_shoulder"])
    np.testing.assert_allclose(can["Hip"], hip)
    np.testing.assert_allclose(can["Thorax"], thorax)
    np.testing.assert_allclose(can["Spine"], 0.5 * (hip + thorax))
    face = np.mean([k[n] for n in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")], 0)
    np.testing.assert_allclose(can["Head"], face)
    np.testing.assert_allclose(can["RWrist"], k["right_wrist"])
    np.testing.assert_allclose(can["Nose"], k["nose"])


def test_smpl_has_no_nose_and_maps_spine2():
    fmt = load_keypoint_format("smpl24")
    pts = np.random.default_rng(3).normal(size=(2, 24, 3))
    can = to_canonical(pts, fmt)
    assert np.isnan(can[:, CANONICAL_NAMES.index("Nose")]).all()
    np.testing.assert_array_equal(can[:, CANONICAL_NAMES.index("Spine")],
                                  pts[:, fmt.keypoints.index("spine2")])
    assert load_keypoint_format("smpl22").keypoints == fmt.keypoints[:22]


def test_to_canonical_torch_batch_shapes_and_nan():
    fmt = load_keypoint_format("mediapipe33")
    gen = torch.Generator().manual_seed(0)
    one = torch.randn(33, 3, generator=gen, dtype=torch.float64)
    ref = to_canonical(one.numpy(), fmt)
    for shape in [(), (1,), (4,), (2, 3)]:
        x = one.expand(shape + (33, 3))
        y = to_canonical(x, fmt)
        assert torch.is_tensor(y) and y.shape == shape + (17, 3) and y.dtype == torch.float64
        np.testing.assert_allclose(y.reshape(-1, 17, 3).numpy(),
                                   np.broadcast_to(ref, (y.numel() // 51, 17, 3)), atol=1e-15)
    x = torch.randn(2, 33, 3, generator=gen)
    x[0, fmt.keypoints.index("left_hip")] = float("nan")
    y = to_canonical(x, fmt)
    hip = CANONICAL_NAMES.index("Hip")
    assert torch.isnan(y[0, hip]).all()
    mid = 0.5 * (x[1, fmt.keypoints.index("left_hip")] + x[1, fmt.keypoints.index("right_hip")])
    torch.testing.assert_close(y[1, hip], mid)
    wrist = CANONICAL_NAMES.index("LWrist")
    torch.testing.assert_close(y[:, wrist], x[:, fmt.keypoints.index(fmt.targets["LWrist"])])


def test_canonical_confidence_min_of_parts():
    fmt = load_keypoint_format("coco17")
    conf = np.linspace(0.1, 0.9, 17)[None].repeat(2, 0)
    conf[1, 0] = np.nan
    c = canonical_confidence(conf, fmt)
    assert c.shape == (2, 17)
    li, ri = fmt.keypoints.index("left_hip"), fmt.keypoints.index("right_hip")
    assert c[0, CANONICAL_NAMES.index("Hip")] == pytest.approx(min(conf[0, li], conf[0, ri]))
    assert c[0, CANONICAL_NAMES.index("Nose")] == pytest.approx(conf[0, 0])
    smpl = canonical_confidence(torch.full((3, 24), float("nan")), "smpl24")
    assert smpl[:, CANONICAL_NAMES.index("Nose")].eq(0).all()


def test_missing_for_names_lacking_keypoints():
    fmt = KeypointFormat(name="legs", keypoints=("Hip", "RHip", "RKnee", "RAnkle"))
    with pytest.raises(ValueError, match=r"'legs' lacks .*ShoulderL \(keypoint 'LShoulder'\)"):
        missing_for(load_skeleton("kinepose19"), fmt)
    lack = missing_for("kinepose19", fmt, raise_error=False)
    assert "HipL (keypoint 'LHip')" in lack and not any(s.startswith("HipR ") for s in lack)


def test_joint_points_follow_skeleton_targets():
    skel = load_skeleton("kinepose19")
    pts = np.random.default_rng(4).normal(size=(3, 17, 3))
    jp = joint_points(skel, pts, "h36m17")
    assert jp.shape == (3, skel.num_joints, 3)
    thorax = pts[:, CANONICAL_NAMES.index("Thorax")]
    np.testing.assert_array_equal(jp[:, skel.index("Neck")], thorax)
    assert np.isnan(jp[:, skel.index("SpineLow")]).all()


def test_user_yaml_format(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("keypoints: [a, b, c]\nderived: {ab: [a, b], abc: [ab, c]}\n"
                 "targets: {Hip: abc, RHip: a}\ndefault_up_axis: -y\ndefault_units: cm\n")
    fmt = load_keypoint_format(p)
    assert fmt.name == "mine" and fmt.default_up_axis == "-y"
    pts = np.arange(9.0).reshape(1, 3, 3)
    named = named_points(pts, fmt)
    np.testing.assert_allclose(named["abc"], (0.5 * (pts[:, 0] + pts[:, 1]) + pts[:, 2]) / 2)
    np.testing.assert_allclose(to_canonical(pts, fmt)[0, 0], named["abc"][0])


@pytest.mark.parametrize("text, match", [
    ("keypoints: [a, a]\n", "duplicate"),
    ("keypoints: [a]\nderived: {m: [a, z]}\n", r"derived\.m.*unknown names \['z'\]"),
    ("keypoints: [a]\ntargets: {Pelvis: a}\n", r"targets\.Pelvis.*not an H36M-17 name"),
    ("keypoints: [a]\ntargets: {Hip: q}\n", r"targets\.Hip.*unknown keypoint 'q'"),
    ("keypoints: [a]\ndefault_up_axis: up\n", "default_up_axis"),
    ("keypoints: [a]\ndefault_units: inch\n", "default_units"),
    ("keypoints: [a]\ncolour: red\n", r"unknown key\(s\) \['colour'\]"),
    ("derived: {}\n", "'keypoints'"),
    ("keypoints: [a\n", "not valid YAML"),
])
def test_bad_format_yaml(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_keypoint_format(p)


def test_unknown_format_name_and_bad_points_shape():
    with pytest.raises(ValueError, match="unknown keypoint format 'nope'"):
        load_keypoint_format("nope")
    with pytest.raises(ValueError, match=r"points: expected shape \(\.\.\., 33, 3\)"):
        to_canonical(np.zeros((2, 17, 3)), "mediapipe33")
