"""The fast-motion generator (kinepose_torch.eval.fast_motion) and the sequence fit on it."""

from __future__ import annotations

import math

import pytest
import torch

from kinepose_torch import KinePose, load_skeleton
from kinepose_torch.core.rotations import angle_between
from kinepose_torch.eval.fast_motion import fast_motion_clips, forearm_steps

F64 = torch.float64


@pytest.fixture(scope="module")
def sk():
    return load_skeleton("kinepose19", dtype=F64)


@pytest.fixture(scope="module")
def clips(sk):
    return fast_motion_clips(sk, torch.Generator().manual_seed(0), clips=2)


def test_stance_then_fast_swing_of_bent_elbows_inside_the_roms(sk, clips):
    s, t = clips.phase.shape
    assert clips.keypoints.shape == (s, t, 17, 3) and clips.gt_params.shape == (s, t, 28)
    assert clips.forearm_step.shape == (s, t - 1)
    assert bool((clips.gt_params[..., 3:] >= sk.lower[3:]).all())
    assert bool((clips.gt_params[..., 3:] <= sk.upper[3:]).all())
    peak = torch.rad2deg(clips.forearm_step.amax(-1))
    assert bool(((peak > 35) & (peak < 45)).all()), peak  # ~40 deg/frame
    stance = clips.phase[:, 1:] == 0
    assert float(torch.rad2deg(clips.forearm_step[stance]).max()) < 1.0  # still
    swing = clips.phase == 1
    for side in "LR":
        bend = torch.rad2deg(clips.gt_params[..., sk.param_names.index(f"Elbow{side}.z")].abs())
        assert float(bend[swing].min()) >= 29.0 and float(bend[swing].max()) <= 81.0
    assert torch.allclose(forearm_steps(sk, clips.gt_positions), clips.forearm_step)


def test_seeded_by_the_callers_generator(sk, clips):
    again = fast_motion_clips(sk, torch.Generator().manual_seed(0), clips=2)
    other = fast_motion_clips(sk, torch.Generator().manual_seed(1), clips=2)
    assert torch.equal(again.keypoints, clips.keypoints)
    assert not torch.equal(other.gt_params, clips.gt_params)


def test_bad_arguments(sk):
    g = torch.Generator().manual_seed(0)
    with pytest.raises(ValueError, match="clips"):
        fast_motion_clips(sk, g, clips=0)
    with pytest.raises(ValueError, match="step_deg"):
        fast_motion_clips(sk, g, step_deg=0.0)


def test_sequence_fit_follows_the_swing_under_noise():
    """Regression (issue 11): with 10 mm noise the default sequence fit left a forearm
    26 deg off in the swing's fastest frame (one clip-wide motion scale; frame fit: 5.8 deg);
    with the local motion scale 6.0 deg."""
    sk = load_skeleton("kinepose19", dtype=F64)
    c = fast_motion_clips(sk, torch.Generator().manual_seed(0), clips=1, noise_std=0.01)
    model = KinePose(load_skeleton("kinepose19", dtype=torch.float32))
    swing = c.phase[0] == 1

    def worst(res):
        pos = res.positions.to(F64)[0]
        out = []
        for side in "LR":
            e, w = sk.index(f"Elbow{side}"), sk.index(f"Wrist{side}")
            g = c.gt_positions[0]
            out.append(angle_between(pos[:, w] - pos[:, e], g[:, w] - g[:, e])[swing])
        return math.degrees(float(torch.stack(out).max()))

    kp = c.keypoints.to(torch.float32)
    frame, seq = worst(model.fit(kp, mode="frame")), worst(model.fit(kp))
    assert seq < max(1.5 * frame, 12.0), (seq, frame)
