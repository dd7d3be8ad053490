"""KinePose.fit: shapes, modes, methods, validation, recovery of GT, ROM bounds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.options import FitOptions
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, load_keypoint_format, to_canonical

MODES = [("frame", {}), ("frame", {"warm_start": True}), ("patch", {"patch_size": 3}),
         ("sequence", {})]


@pytest.fixture(scope="module")
def data():
    sk = kp.load_skeleton(dtype=torch.float64)
    return sk, paper_sequences(sk, seed=3, frames=12)


def test_shapes_single_and_batch(data):
    sk, ds = data
    model = kp.KinePose(sk)
    res = model.fit(ds.keypoints[0, :5])
    T, J, P = 5, sk.num_joints, sk.num_params
    assert res.params.shape == (T, P) and res.angles.shape == (T, J, 3)
    assert res.global_rotations.shape == (T, J, 3, 3) == res.local_rotations.shape
    assert res.positions.shape == (T, J, 3) and res.frame_loss.shape == (T,)
    assert res.loss.shape == () and res.converged.dtype == torch.bool
    res = model.fit(ds.keypoints[:2, :4], mode="frame")
    assert res.params.shape == (2, 4, P) and res.iterations.shape == (2,)
    assert res.fps > 0 and res.time_s > 0


@pytest.mark.parametrize(("mode", "kw"), MODES)
def test_modes_recover_bent_motion_within_rom(data, mode, kw):
    sk, ds = data
    idx = ds.indices(kind="bent")[:3]
    res = kp.KinePose(sk).fit(ds.keypoints[idx], options=FitOptions(mode=mode, **kw),
                              method="lm")
    err = float(mpjas(res.global_rotations, ds.gt_global_rotations[idx], skeleton=sk))
    assert err < 0.03, (mode, kw, err)
    assert torch.all(res.params >= sk.lower - 1e-9) and torch.all(res.params <= sk.upper + 1e-9)


def test_frame_mode_bent_is_nearly_exact(data):
    sk, ds = data
    idx = ds.indices(kind="bent")
    res = kp.KinePose(sk).fit(ds.keypoints[idx], mode="frame", method="lm")
    assert float(mpjas(res.global_rotations, ds.gt_global_rotations[idx], skeleton=sk)) < 0.005
    assert float(res.frame_loss.median()) < 1e-6  # exact fits; rare frames in a local min


def test_dtype_follows_input(data):
    sk, ds = data
    model = kp.KinePose(sk)
    res = model.fit(ds.keypoints[0, :3].float(), mode="frame")
    assert res.params.dtype == torch.float32 and res.global_rotations.dtype == torch.float32
    assert sk.lower.dtype == torch.float64  # the model's skeleton is untouched
    res64 = model.fit(ds.keypoints[0, :3].numpy(), mode="frame")  # numpy in, model dtype out
    assert res64.params.dtype == torch.float64
    torch.testing.assert_close(res.global_rotations.double(), res64.global_rotations,
                               rtol=0, atol=1e-4)


def test_scale_free_and_other_formats(data):
    sk, ds = data
    model = kp.KinePose(sk)
    a = model.fit(ds.keypoints[0, :4], mode="frame")
    b = model.fit(ds.keypoints[0, :4] * 1000.0 + 3.0, mode="frame")
    torch.testing.assert_close(a.global_rotations, b.global_rotations, atol=1e-6, rtol=0)
    # the same points as COCO-17 (face points = the nose; mid-hip / mid-shoulder derived)
    coco = load_keypoint_format("coco17")
    h36m = {"nose": "Nose", "left_eye": "Nose", "right_eye": "Nose", "left_ear": "Nose",
            "right_ear": "Nose"}
    for side, s in (("left", "L"), ("right", "R")):
        for part in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
            h36m[f"{side}_{part}"] = s + part.capitalize()
    pts = ds.keypoints[0, :4]
    pts_coco = torch.stack([pts[..., CANONICAL_NAMES.index(h36m[n]), :] for n in coco.keypoints],
                           -2)
    c = model.fit(pts_coco, keypoint_format="coco17", mode="frame")
    torch.testing.assert_close(c.params, model.fit(to_canonical(pts_coco, coco), mode="frame")
                               .params, rtol=0, atol=0)
    # the limbs' keypoints are the same, so the knees bend as in the H36M fit
    knees = [sk.param_names.index(n) for n in ("KneeR.y", "KneeL.y")]
    torch.testing.assert_close(c.params[:, knees], a.params[:, knees], rtol=0, atol=1e-6)


def test_confidence_and_missing_keypoints(data):
    sk, ds = data
    pts = ds.keypoints[0, :4].clone()
    pts[1, CANONICAL_NAMES.index("LWrist")] = float("nan")
    conf = torch.ones(4, 17, dtype=torch.float64)
    conf[2, CANONICAL_NAMES.index("RWrist")] = 0.0
    model = kp.KinePose(sk)
    res = model.fit(pts, mode="frame", confidence=conf)
    clean = model.fit(ds.keypoints[0, :4], mode="frame")
    # frame mode: the frames without a missing keypoint are untouched
    torch.testing.assert_close(res.params[[0, 3]], clean.params[[0, 3]], rtol=0, atol=0)
    assert float(res.frame_loss[[0, 3]].max()) < 1e-9
    # confidence 0 is the same as a missing (NaN) keypoint
    nan = pts.clone()
    nan[2, CANONICAL_NAMES.index("RWrist")] = float("nan")
    torch.testing.assert_close(model.fit(nan, mode="frame").params, res.params, rtol=0, atol=0)


@pytest.mark.parametrize(("points", "match"), [
    (np.zeros((5, 17)), "shape"),
    (np.zeros((0, 17, 3)), "empty"),
    (np.full((3, 17, 3), np.nan), "no finite"),
    (np.random.default_rng(0).normal(size=(3, 12, 3)), "keypoints per frame"),
    ("not an array", "tensor or array"),
])
def test_bad_points_raise(data, points, match):
    sk, _ = data
    with pytest.raises(ValueError, match=match):
        kp.KinePose(sk).fit(points)


@pytest.mark.parametrize(("kw", "match"), [
    ({"mode": "frames"}, "mode"), ({"method": "adam"}, "method"), ({"init": "zero"}, "init"),
    ({"temporal_weight": -1.0}, "temporal_weight"), ({"mode": "patch", "patch_size": 0},
                                                     "patch_size"),
    ({"confidence": np.ones((2, 17))}, "confidence"),
])
def test_bad_options_raise(data, kw, match):
    sk, ds = data
    fit_kw = {k: v for k, v in kw.items() if k in ("mode", "method", "confidence")}
    opts = {k: v for k, v in kw.items() if k not in fit_kw}
    with pytest.raises(ValueError, match=match):
        kp.KinePose(sk).fit(ds.keypoints[0, :3], options=FitOptions(**opts) if opts else None,
                            **fit_kw)


def test_only_a_sequence_without_any_finite_keypoint_raises(data):
    sk, ds = data
    pts = ds.keypoints[:2, :4].clone()
    pts[0, 2] = float("nan")  # one empty frame: bridged (tests/ik/test_gaps.py)
    kp.KinePose(sk).fit(pts)
    pts[1] = float("nan")
    with pytest.raises(ValueError, match="sequence 1 has no finite keypoint"):
        kp.KinePose(sk).fit(pts)


def test_rest_init_and_previous(data):
    sk, ds = data
    model = kp.KinePose(sk)
    pts, gt = ds.keypoints[0, :3], ds.gt_global_rotations[0, :3]
    for init in ("rest", "previous"):  # a bent clip: both starts reach the ground truth
        res = model.fit(pts, options=FitOptions(mode="frame", init=init))
        assert float(mpjas(res.global_rotations, gt, skeleton=sk)) < 1e-6, init
    previous = model.fit(pts, options=FitOptions(mode="frame", init="previous"))
    warm = model.fit(pts, options=FitOptions(mode="frame", warm_start=True))
    torch.testing.assert_close(previous.params, warm.params, rtol=0, atol=0)


@pytest.mark.slow
def test_constrained_root_chain(data):
    """A chain whose first joint is a bounded Euler joint: analytic init projects into its
    ROM, lbfgs fits it, lm refuses with a clear message."""
    from kinepose_torch.core.config import load_skeleton_config

    sk, ds = data
    cfg = load_skeleton_config("kinepose19").to_dict()
    cfg["joints"][0].update(type="euler", rom={"x": [-3.1, 3.1], "y": [-1.5, 1.5],
                                               "z": [-3.1, 3.1]})
    euler_root = kp.Skeleton(kp.core.parse_skeleton_config(cfg), dtype=torch.float64)
    model = kp.KinePose(euler_root)
    with pytest.raises(ValueError, match="type 'root'"):
        model.fit(ds.keypoints[0, :2], mode="frame")
    res = model.fit(ds.keypoints[0, :2], mode="frame",
                    solver_options=kp.LBFGSOptions(max_iter=30))
    assert torch.isfinite(res.params).all()
    assert torch.all(res.params >= euler_root.lower - 1e-9)
    assert torch.all(res.params <= euler_root.upper + 1e-9)
