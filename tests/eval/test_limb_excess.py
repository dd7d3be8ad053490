"""Bent-limb excess over a reference fit (kinepose_torch.eval.limb_excess)."""

from __future__ import annotations

import math

import pytest
import torch

from kinepose_torch.eval.limb_excess import (
    LIMBS,
    bent_limb_excess,
    limb_bend,
    limb_joints,
    limb_link_error,
)
from kinepose_torch.keypoints.formats import CANONICAL_NAMES

F64 = torch.float64


def _keypoints(sk, pos):
    tg = sk.target_indices(list(CANONICAL_NAMES))
    kp = torch.full(pos.shape[:-2] + (17, 3), float("nan"), dtype=pos.dtype)
    for j, k in enumerate(tg.tolist()):
        if k >= 0:
            kp[..., k, :] = pos[..., j, :]
    return kp, tg


def test_bend_and_link_error(skeleton64):
    sk = skeleton64
    p = sk.rest_params((2,), dtype=F64).clone()
    p[1, sk.param_names.index("ElbowL.z")] = -math.pi / 2  # frame 1: left elbow at 90 deg
    pos = sk(p).positions
    kp, tg = _keypoints(sk, pos)
    bend = torch.rad2deg(limb_bend(kp, sk, tg))
    arm = list(LIMBS).index("arm L")
    assert float(bend[0, arm]) == pytest.approx(0.0, abs=1e-6)
    assert float(bend[1, arm]) == pytest.approx(90.0, abs=1e-6)
    err = limb_link_error(pos, kp, sk, tg)
    assert err.shape == (2, len(LIMBS), 2) and float(err.abs().max()) < 1e-6
    ex = bent_limb_excess(sk(p.flip(0)).positions, pos, kp, sk, tg)  # frames swapped
    assert ex.bent[:, arm].tolist() == [False, True]
    assert float(ex.excess[1, arm]) == pytest.approx(math.pi / 2, abs=1e-6)
    assert ex.violations()[:, arm].tolist() == [False, True]
    assert ex.worst_deg() == pytest.approx(90.0, abs=1e-4)


def test_bad_inputs(skeleton64):
    with pytest.raises(ValueError, match="no joints"):
        limb_joints(skeleton64, {"tail": ("Pelvis", "Tail", "TailTip")})
    pos = torch.zeros(3, skeleton64.num_joints, 3, dtype=F64)
    with pytest.raises(ValueError, match="reference"):
        bent_limb_excess(pos, pos[:2], torch.zeros(3, 17, 3), skeleton64,
                         skeleton64.target_indices(list(CANONICAL_NAMES)))
