"""The clip start with the twist of straight limbs carried (kinepose_torch.ik.sequence_init)."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from kinepose_torch import KinePose
from kinepose_torch.eval.holdout_motion import holdout_clips
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.ik.initialization import HINGE_SIN_BENT, analytic_init, hinge_links
from kinepose_torch.ik.objective import motion_scale, problem_loss
from kinepose_torch.ik.options import FitOptions, LMOptions
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.sequence_init import carried_bend_targets, sequence_init
from kinepose_torch.ik.solvers.lm import solve_lm
from kinepose_torch.keypoints.formats import load_keypoint_format


@pytest.fixture(scope="module")
def stuck(skeleton64):
    """A 20-frame hold-out clip (seed 1, clip 25 of 40) whose plain start is in a wrong
    twist branch: the sequence LM from it ends ~21 deg from the truth."""
    c = holdout_clips(skeleton64, 40, 20, torch.Generator().manual_seed(1))
    kp = c.keypoints[25:26]
    t = skeleton64.target_indices(list(load_keypoint_format("h36m17").keypoints))
    p = build_problem(skeleton64, kp, t)
    lam = 0.5 * (math.pi / 200) / motion_scale(p.target_local)
    return dataclasses.replace(p, temporal_weight=lam), c.global_rotations[25:26], kp


def _error_deg(sk, params, truth):
    return float(torch.rad2deg(mpjas(sk(params).global_rotations, truth, skeleton=sk)))


def _starts(sk, p):
    args = (p.target_local, p.weight_local, p.target_global, p.weight_global)
    return analytic_init(sk, *args), sequence_init(sk, *args)


def test_stuck_clip_starts_in_the_right_branch(skeleton64, stuck):
    p, truth, _ = stuck
    plain, carried = _starts(skeleton64, p)
    out = [solve_lm(dataclasses.replace(p, init=s), LMOptions()).params for s in (plain, carried)]
    e_plain, e_carried = (_error_deg(skeleton64, x, truth) for x in out)
    l_plain, l_carried = (float(problem_loss(p, x)) for x in out)
    assert e_plain > 10.0 and l_plain > 2 * l_carried  # a local minimum of the same objective
    assert e_carried < 2.0


def test_default_fit_of_the_stuck_clip(skeleton64, stuck):
    _, truth, kp = stuck
    res = KinePose(skeleton64).fit(kp, options=FitOptions())
    assert _error_deg(skeleton64, res.params, truth) < 2.0
    assert not bool(res.local_minimum.any())


def test_carried_targets(skeleton64, stuck):
    sk, (p, _, _) = skeleton64, stuck
    plain = analytic_init(sk, p.target_local, p.weight_local, p.target_global, p.weight_global)
    got = carried_bend_targets(sk, plain, p.target_local, p.weight_local)
    assert got.shape == p.target_local.shape and torch.isfinite(got).all()
    changed = (got - p.target_local).norm(dim=-1) > 1e-12  # (1, T, L)
    lowers = [lower for _, _, lower in hinge_links(sk)]
    assert not bool(changed[..., [i for i in range(got.shape[-2]) if i not in lowers]].any())
    assert bool(changed.any())
    for _, upper, lower in hinge_links(sk):
        u = p.target_local[..., upper, :]
        s = torch.linalg.cross(u, p.target_local[..., lower, :]).norm(dim=-1)
        c = changed[..., lower]
        assert not bool(c[s >= HINGE_SIN_BENT].any())  # clearly bent frames kept
        new = got[..., lower, :][c]
        torch.testing.assert_close(new.norm(dim=-1), torch.ones(len(new), dtype=new.dtype))
        # the replaced lower link is bent by asin(HINGE_SIN_BENT) from the upper one
        torch.testing.assert_close(torch.linalg.cross(u[c], new).norm(dim=-1),
                                   torch.full((len(new),), HINGE_SIN_BENT, dtype=new.dtype))


def test_one_frame_missing_links_and_batch(skeleton64, stuck):
    sk, (p, _, _) = skeleton64, stuck
    args = (p.target_local, p.weight_local, p.target_global, p.weight_global)
    one = [a[:, :1] for a in args]
    torch.testing.assert_close(sequence_init(sk, *one), analytic_init(sk, *one))
    w = p.weight_local.clone()
    w[..., :] = 0.0  # nothing seen: nothing to carry
    assert carried_bend_targets(sk, analytic_init(sk, p.target_local, w, *args[2:]),
                                p.target_local, w) is p.target_local
    two = [torch.cat([a, a]) for a in args]  # per clip independent
    torch.testing.assert_close(sequence_init(sk, *two)[1:], sequence_init(sk, *args))
