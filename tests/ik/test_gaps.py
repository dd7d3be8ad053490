"""Gaps: NaN keypoints and whole NaN frames bridged, the observed mask, confidence columns."""

from __future__ import annotations

import math

import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.gaps import fill_gaps, observed_joints, observed_params
from kinepose_torch.ik.options import FitOptions
from kinepose_torch.ik.problem import build_problem

F64 = torch.float64


@pytest.fixture(scope="module")
def clip():
    sk = kp.load_skeleton(dtype=F64)
    ds = paper_sequences(sk, seed=1, frames=20)
    i = ds.indices("b", "bent")[0]
    return sk, ds.keypoints[i], ds.gt_global_rotations[i]


def _deg(res, gt, sk, frames):
    return math.degrees(float(mpjas(res.global_rotations[frames], gt[frames], skeleton=sk)))


@pytest.mark.parametrize("mode", ["sequence", "frame"])
def test_whole_nan_frames_single_runs_and_ends_are_bridged(clip, mode):
    sk, pts, gt = clip
    x = pts.clone()
    gaps = [0, 1, 7, 11, 12, 13, 19]  # the start, a single frame, a run of 3, the end
    x[gaps] = float("nan")
    res = kp.KinePose(sk).fit(x, mode=mode)
    assert bool(torch.isfinite(res.params).all())
    assert res.observed.shape == (20, sk.num_joints) and res.observed.dtype == torch.bool
    assert not bool(res.observed[gaps].any()) and bool(res.observed[[2, 5, 10, 15]].all())
    seen = [t for t in range(20) if t not in gaps]
    assert _deg(res, gt, sk, seen) < 1.0  # observed frames: as without gaps
    # bridged frames: interpolated between their neighbours (slow speed-b motion)
    assert _deg(res, gt, sk, gaps) < 4.0


def test_missing_keypoint_marks_its_joints_unobserved(clip):
    sk, pts, gt = clip
    x = pts.clone()
    x[5:9, 16] = float("nan")  # RWrist lost for 4 frames
    res = kp.KinePose(sk).fit(x)
    el = sk.index("ElbowR")
    assert not bool(res.observed[5:9, el].any()) and bool(res.observed[:5, el].all())
    assert bool(res.observed[5:9, sk.index("KneeL")].all())  # the rest is seen
    assert _deg(res, gt, sk, list(range(20))) < 2.0


def test_fill_gaps_interpolates_euler_and_root_along_the_geodesic(clip):
    sk, _, _ = clip
    p = sk.rest_params((1, 5), dtype=F64).clone()
    e = sk.param_names.index("ElbowR.z")
    p[0, :, e] = torch.tensor([0.2, 9.0, 9.0, 9.0, 1.0], dtype=F64)
    p[0, :, 2] = torch.tensor([3.0, 0.0, 0.0, 0.0, -3.0], dtype=F64)  # about z across pi
    obs = torch.ones(1, 5, sk.num_params, dtype=torch.bool)
    obs[0, 1:4] = False
    out = fill_gaps(sk, p, obs)
    torch.testing.assert_close(out[0, :, e], torch.tensor([0.2, 0.4, 0.6, 0.8, 1.0],
                                                          dtype=F64))
    # root: 3.0 -> -3.0 about z is a 0.28 rad turn through pi, not 6 rad back through 0
    ang = torch.atan2(torch.sin(out[0, :, 2]), torch.cos(out[0, :, 2]))
    want = torch.tensor([3.0, 3.0 + 0.0708, 3.0 + 0.1416, 3.0 + 0.2124, 3.0 + 0.2832],
                        dtype=F64)
    torch.testing.assert_close(torch.remainder(ang, 2 * math.pi),
                               torch.remainder(want, 2 * math.pi), atol=2e-4, rtol=0)


def test_observed_joints_from_weights(clip):
    sk, pts, _ = clip
    tg = sk.target_indices(["Hip", "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle",
                            "Spine", "Thorax", "Nose", "Head", "LShoulder", "LElbow",
                            "LWrist", "RShoulder", "RElbow", "RWrist"])
    x = pts[None, :3].clone()
    x[0, 1, 3] = float("nan")  # RAnkle
    obs = observed_joints(build_problem(sk, x, tg))
    assert not bool(obs[0, 1, sk.index("KneeR")]) and not bool(obs[0, 1, sk.index("AnkleR")])
    assert bool(obs[0, 1, sk.index("HipR")]) and bool(obs[0, 0].all())
    op = observed_params(sk, obs)
    assert op.shape == (1, 3, sk.num_params)
    assert not bool(op[0, 1, sk.param_names.index("KneeR.y")])


def test_confidence_as_4th_column_and_min_confidence(clip):
    sk, pts, gt = clip
    conf = torch.ones(20, 17, dtype=F64)
    conf[4:7, 13] = 0.05  # LWrist: barely detected
    x4 = torch.cat([pts, conf[..., None]], -1)
    model = kp.KinePose(sk)
    a = model.fit(x4, options=FitOptions(min_confidence=0.1))
    assert not bool(a.observed[4:7, sk.index("ElbowL")].any())
    b = model.fit(pts, confidence=conf, options=FitOptions(min_confidence=0.1))
    torch.testing.assert_close(a.params, b.params)
    with pytest.raises(ValueError, match="given twice"):
        model.fit(x4, confidence=conf)
    with pytest.raises(ValueError, match=r"\(\.\.\., T, K, 3\)"):
        model.fit(torch.zeros(5, 17, 5, dtype=F64))
