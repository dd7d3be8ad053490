"""Hold-out motion generator (kinepose_torch.eval.holdout_motion)."""

import math

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.eval.holdout_motion import BEND_RANGE, holdout_clips
from kinepose_torch.eval.synthetic import hinge_params


def test_clips_in_rom_with_straight_and_bent_phases():
    sk = load_skeleton("kinepose19", dtype=torch.float64)
    d = holdout_clips(sk, 3, 80, torch.Generator().manual_seed(1))
    assert d.params.shape == (3, 80, sk.num_params) and d.keypoints.shape == (3, 80, 17, 3)
    assert len(d) == 3 and bool(torch.isfinite(d.keypoints).all())
    fin = torch.isfinite(sk.lower)
    assert bool((d.params[..., fin] >= sk.lower[fin] - 1e-12).all())
    assert bool((d.params[..., fin] <= sk.upper[fin] + 1e-12).all())
    hinge = d.params[..., hinge_params(sk)].abs()
    assert bool((hinge[d.straight] == 0).all())
    assert bool(d.straight.any()) and bool((~d.straight).any())
    assert float(hinge.max()) <= BEND_RANGE[1] + math.radians(10) + 1e-9
    again = holdout_clips(sk, 3, 80, torch.Generator().manual_seed(1))
    assert torch.equal(again.params, d.params)
    with pytest.raises(ValueError, match="frames"):
        holdout_clips(sk, 1, 1, torch.Generator())
