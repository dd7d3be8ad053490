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


def arm_clip(sk, twist_rate_deg: float, straight_first: bool, twist0: float = -0.9):
    """A pose with bent legs and left arm; the right elbow bent 1.2 rad, then straightened
    over frames 10-14 (or the reverse), the right shoulder's twist (``ShoulderR.y``, the
    axis of the straight arm) from ``twist0`` (rad) turning at ``twist_rate_deg`` per frame.
    Keypoints (17, 3),
    ground-truth global rotations and the straight-elbow mask ``(T,)``."""
    t = torch.arange(FRAMES, dtype=torch.float64)
    p = sk.rest_params((FRAMES,), torch.float64).clone()
    names = sk.param_names
    p[:, :3] = torch.tensor([0.1, -0.05, 0.4], dtype=torch.float64)
    for name, value in (("KneeR.y", 0.6), ("KneeL.y", 0.4), ("ElbowL.z", -1.0),
                        ("ShoulderL.x", -0.4), ("ShoulderR.x", -0.5), ("ShoulderR.z", 0.2)):
        p[:, names.index(name)] = value
    p[:, names.index("ShoulderR.y")] = twist0 + math.radians(twist_rate_deg) * t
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


@pytest.mark.parametrize("twist0, restarted", [(-0.9, False), (-1.8, True)])
def test_lag0_finds_the_twist_when_a_straight_arm_bends(sk, twist0, restarted, monkeypatch):
    # straight at first: the twist is not in the data and the stream keeps its start (53 or
    # 103 deg off here); once the elbow bends, the window solve finds the right basin
    # itself (53 deg) or the polished analytic re-start takes it (103 deg)
    import kinepose_torch.ik.stream as stream_module

    shapes = []
    solve = stream_module.solve_lm

    def spy(problem, options):
        shapes.append(tuple(problem.init.shape))
        return solve(problem, options)

    monkeypatch.setattr(stream_module, "solve_lm", spy)
    pts, gt, straight = arm_clip(sk, 0.0, straight_first=True, twist0=twist0)
    res = kp.KinePoseStream(sk).run(pts)
    e = shoulder_error_deg(sk, res, gt)
    assert float(e[:10].min()) > 45.0
    # measured: 0.04 deg from frame 13 on (the former settings: 0.78 at frame 13); after a
    # re-start 0.000 from frame 11 on
    assert float(e[11 if restarted else 13:].max()) < (0.01 if restarted else 0.1)
    polished = [s for s in shapes if s[1] == 2]  # the two starts of the newest frame
    assert len(polished) == (1 if restarted else 0)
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


def test_batch_mates_do_not_change_a_stream(sk):
    # a clean stream (its straight arm bending: a polished re-start) beside a noisy one
    # (lambda near temporal_weight, no polish): each as if alone
    clean, _, _ = arm_clip(sk, 0.0, straight_first=True, twist0=-1.8)
    noisy = clean + keypoint_noise(clean, 0.02, "iid", torch.Generator().manual_seed(1))
    both = kp.KinePoseStream(sk).run(torch.stack([clean, noisy]))
    for b, pts in enumerate((clean, noisy)):
        one = kp.KinePoseStream(sk).run(pts)
        torch.testing.assert_close(both.params[b], one.params, rtol=0, atol=1e-7)
        assert int(both.iterations[b]) == int(one.iterations)
