"""KinePoseStream carries what the keypoints leave open: a straight arm's twist (held and
turning) at lag 0, the basin of a limb that bends out of a straight phase, and the noise
level that sets lambda (float64, 30-frame clips)."""

from __future__ import annotations

import math

import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.noise import keypoint_noise
from kinepose_torch.eval.synthetic_keypoints import keypoints_from_fk
from kinepose_torch.ik.options import StreamOptions
from kinepose_torch.keypoints.formats import load_keypoint_format

FRAMES = 30


@pytest.fixture(scope="module")
def sk():
    return kp.load_skeleton(dtype=torch.float64)


def _smoothstep(x: torch.Tensor) -> torch.Tensor:
    x = x.clamp(0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def arm_clip(sk, twist_rate_deg: float, straight_first: bool):
    """A pose with bent legs and left arm; the right elbow bent 1.2 rad, then straightened
    over frames 10-14 (or the reverse), the right shoulder's twist (``ShoulderR.y``, the
    axis of the straight arm) turning at ``twist_rate_deg`` per frame. Keypoints (17, 3),
    ground-truth global rotations and the straight-elbow mask ``(T,)``."""
    t = torch.arange(FRAMES, dtype=torch.float64)
    p = sk.rest_params((FRAMES,), torch.float64).clone()
    names = sk.param_names
    p[:, :3] = torch.tensor([0.1, -0.05, 0.4], dtype=torch.float64)
    for name, value in (("KneeR.y", 0.6), ("KneeL.y", 0.4), ("ElbowL.z", -1.0),
                        ("ShoulderL.x", -0.4), ("ShoulderR.x", -0.5), ("ShoulderR.z", 0.2)):
        p[:, names.index(name)] = value
    p[:, names.index("ShoulderR.y")] = -0.9 + math.radians(twist_rate_deg) * t
    ramp = _smoothstep((t - 10) / 4)
    p[:, names.index("ElbowR.z")] = 1.2 * (ramp if straight_first else 1 - ramp)
    out = sk(p)
    pts = keypoints_from_fk(sk, out.global_rotations, out.positions,
                            list(load_keypoint_format("h36m17").keypoints))
    return pts, out.global_rotations, p[:, names.index("ElbowR.z")] == 0


def shoulder_error_deg(sk, result, gt) -> torch.Tensor:
    """``(T,)`` angle between the fitted and true right-shoulder frames, degrees."""
    j = sk.joint_names.index("ShoulderR")
    return torch.rad2deg(mpjas(result.global_rotations, gt, joints=[j], keep_dims=1))


@pytest.mark.parametrize("rate, mean_tol, max_tol", [(0.0, 0.05, 0.05), (1.5, 4.0, 9.0)])
def test_lag0_carries_a_straight_arms_twist(sk, rate, mean_tol, max_tol):
    # measured (float64): a held twist 0.000 deg in the 16 straight frames (1.5 deg mean
    # with the past held and one lambda, the former settings); a twist turning at 1.5
    # deg/frame: 2.6 deg mean, 6.6 max (former: 11.1, 20.1)
    pts, gt, straight = arm_clip(sk, rate, straight_first=False)
    res = kp.KinePoseStream(sk).run(pts)
    e = shoulder_error_deg(sk, res, gt)
    assert int(straight.sum()) == 16
    assert float(e[~straight].max()) < 0.05  # bent: the keypoints give the twist
    assert float(e[straight].mean()) < mean_tol
    assert float(e[straight].max()) < max_tol


def test_lag0_finds_the_twist_when_a_straight_arm_bends(sk):
    # straight at first: the twist is not in the data and the stream keeps its start; once
    # the elbow has bent the polished analytic re-start takes the right basin
    pts, gt, straight = arm_clip(sk, 0.0, straight_first=True)
    res = kp.KinePoseStream(sk).run(pts)
    e = shoulder_error_deg(sk, res, gt)
    # measured: 0.04 deg from frame 13 on (the former settings: 0.78 at frame 13)
    assert float(e[13:].max()) < 0.1
    assert torch.isfinite(res.frame_loss).all()


def test_noise_estimate_sets_lambda(sk):
    pts, _, _ = arm_clip(sk, 0.0, straight_first=False)
    clean = kp.KinePoseStream(sk)
    clean.run(pts)
    noisy = kp.KinePoseStream(sk)
    noisy.run(pts + keypoint_noise(pts, 0.02, "iid", torch.Generator().manual_seed(0)))
    assert float(clean.fit_error) < 1e-4  # rad
    assert float(noisy.fit_error) > 0.05  # 20 mm on a ~1.8 m skeleton
    o = StreamOptions()
    assert float(clean.temporal_weight_now) == pytest.approx(o.clean_temporal_weight, rel=0.05)
    assert float(noisy.temporal_weight_now) > 0.9 * o.temporal_weight
    fixed = kp.KinePoseStream(sk, StreamOptions(noise_level=None))
    fixed.run(pts)
    assert float(fixed.temporal_weight_now) == o.temporal_weight


def test_bad_options():
    with pytest.raises(ValueError, match="extrapolate"):
        StreamOptions(extrapolate=-0.1)
    with pytest.raises(ValueError, match="noise_level"):
        StreamOptions(noise_level=0.0)
    with pytest.raises(ValueError, match="clean_temporal_weight"):
        StreamOptions(clean_temporal_weight=-1.0)
