"""Outlier keypoints: detected from their own trajectory, bridged, reported; clean data kept."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from kinepose_torch import KinePose
from kinepose_torch.eval.synthetic import generate_sequences, paper_sequences
from kinepose_torch.ik.options import FitOptions
from kinepose_torch.keypoints.formats import CANONICAL_NAMES
from kinepose_torch.keypoints.outliers import OutlierOptions, detect_outliers

DATA = Path(os.environ.get("KINEPOSE_SHARED_DATA") or
            Path(__file__).resolve().parents[3] / "shared" / "data")
VP3D = DATA / "videopose3d_h36m17.npy"
LWRIST = CANONICAL_NAMES.index("LWrist")


@pytest.fixture(scope="module")
def sk(skeleton64):
    return skeleton64  # the shared float64 paper chain of tests/conftest.py


@pytest.fixture(scope="module")
def clip(sk):
    data = generate_sequences(sk, ("c",), 1, 40, False, seed=5, noise_std=0.004)
    return data.keypoints[0]


def _pairs(sk):
    return sk.target_indices(list(CANONICAL_NAMES))[sk.local_pairs]


def test_clean_clip_has_no_outlier_and_an_unchanged_fit(sk, clip):
    assert not bool(detect_outliers(clip, _pairs(sk)).any())
    protocol = paper_sequences(sk, frames=30)  # limbs straighten from one frame to the next
    assert not bool(detect_outliers(protocol.keypoints, _pairs(sk)).any())
    model = KinePose(sk)
    on = model.fit(clip, mode="frame")
    off = model.fit(clip, options=FitOptions(mode="frame", outlier_threshold=0))
    assert torch.equal(on.params, off.params)
    assert off.outliers is None and int(on.outliers.sum()) == 0


def test_single_far_keypoint_and_bone_jump_are_flagged(sk, clip):
    x = clip.clone()
    x[20, LWRIST] += torch.tensor([50.0, 0, 0], dtype=x.dtype)
    x[30, 5] += torch.tensor([0.6, 0.36, 0], dtype=x.dtype)  # LKnee, 0.7 m for one frame
    x[5, 2] = float("nan")
    m = detect_outliers(x, _pairs(sk))
    assert m.shape == (40, 17)
    assert sorted(map(tuple, m.nonzero().tolist())) == [(20, LWRIST), (30, 5)]
    assert not bool(m[5, 2])  # missing is not an outlier
    batch = detect_outliers(torch.stack([x, clip]))
    assert batch.shape == (2, 40, 17) and not bool(batch[1].any()) and bool(batch[0, 20, LWRIST])
    with pytest.raises(ValueError, match="threshold"):
        OutlierOptions(threshold=0)
    with pytest.raises(ValueError, match="points"):
        detect_outliers(x[..., :2])


def _elbow(sk, res, frames):
    p = [i for i, n in enumerate(sk.param_names) if n.startswith("ElbowL")]
    return torch.rad2deg(res.params[frames][:, p]).reshape(-1)


def test_50m_wrist_keeps_the_elbow(sk, clip):
    """Before: the elbow followed the outlier; now it stays within 5 deg of the clean fit."""
    model = KinePose(sk)
    ref = model.fit(clip)
    bad = clip.clone()
    upper = bad[20, LWRIST - 1] - bad[20, LWRIST - 2]  # LShoulder -> LElbow
    bad[20, LWRIST] = bad[20, LWRIST - 1] + 50.0 * upper / upper.norm()  # straight arm, 50 m
    kept = model.fit(bad, options=FitOptions(outlier_threshold=0))
    fixed = model.fit(bad)
    frames = slice(18, 23)
    assert float((_elbow(sk, kept, frames) - _elbow(sk, ref, frames)).abs().max()) > 5
    assert float((_elbow(sk, fixed, frames) - _elbow(sk, ref, frames)).abs().max()) < 5
    assert fixed.quality.outliers == 1


@pytest.mark.skipif(not VP3D.is_file(), reason="needs ../shared/data")
def test_real_clip_50m_wrist(sk):
    x = np.load(VP3D)[300:420].copy()
    assert not bool(detect_outliers(torch.as_tensor(x), _pairs(sk)).any())
    model = KinePose(sk)
    ref = model.fit(x)
    x[60, LWRIST] += [50000.0, 0, 0]
    fixed = model.fit(x)
    assert float((_elbow(sk, fixed, slice(None)) - _elbow(sk, ref, slice(None))).abs().max()) < 5
