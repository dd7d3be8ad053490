"""A temporal fit does not hold a bent limb back (kinepose_torch.ik.bent_limbs)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from kinepose_torch import KinePose, load_skeleton
from kinepose_torch.eval.fast_motion import fast_motion_clips
from kinepose_torch.eval.limb_excess import bent_limb_excess, limb_link_error
from kinepose_torch.ik.bent_limbs import held_limbs, limb_vectors, release, release_bent_limbs
from kinepose_torch.ik.options import FitOptions, LMOptions
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers import get_solver
from kinepose_torch.keypoints.formats import CANONICAL_NAMES

F64 = torch.float64


def test_limbs_are_the_vectors_meeting_at_a_hinge(skeleton64):
    names = [(skeleton64.joint_names[a], skeleton64.joint_names[j])
             for _, _, a, j in limb_vectors(skeleton64, skeleton64.local_pairs)]
    assert sorted(names) == sorted([("HipR", "KneeR"), ("HipL", "KneeL"),
                                    ("ShoulderL", "ElbowL"), ("ShoulderR", "ElbowR")])


def _problem(sk, params):
    pos = sk(params).positions  # (B, M, J, 3) joint positions as keypoints, one per joint
    kp = torch.full(pos.shape[:2] + (17, 3), float("nan"), dtype=pos.dtype)
    tg = sk.target_indices(list(CANONICAL_NAMES))
    for j, k in enumerate(tg.tolist()):
        if k >= 0:
            kp[..., k, :] = pos[..., j, :]
    return build_problem(sk, kp, tg)


def test_held_limbs_and_release(skeleton64):
    sk = skeleton64
    p = sk.rest_params((1, 5), dtype=F64).clone()
    elbow = sk.param_names.index("ElbowL.z")
    p[..., elbow] = -1.2  # the left elbow bent ~69 deg in every frame
    prob = _problem(sk, p)
    limbs = limb_vectors(sk, prob.local_pairs)
    arm = [n for n, (_, _, a, _) in enumerate(limbs) if sk.joint_names[a] == "ShoulderL"][0]
    assert not bool(held_limbs(prob, p).any())  # the fit is exact
    off = p.clone()
    off[:, 1:4, sk.param_names.index("ShoulderL.y")] += 0.8  # frames 1-3: twisted 46 deg
    held = held_limbs(prob, off)
    assert held[0, :, arm].tolist() == [False, True, True, True, False]
    assert int(held.sum()) == 3
    single = p.clone()
    single[:, 2, sk.param_names.index("ShoulderL.y")] += 0.3  # one frame, 17 deg: no lag
    assert not bool(held_limbs(prob, single).any())
    held = held & torch.tensor([False, False, True, False, False])[None, :, None]
    w = torch.full((1, 4, 3 * sk.num_joints), 50.0, dtype=F64)
    out = release(w, held, limbs, window=1, value=0.02)
    lowered = (out < 50).nonzero().tolist()
    cols = {c // 3 for _, _, c in lowered}
    assert cols == {sk.index("ShoulderL"), sk.index("ElbowL")}
    assert {s for _, s, _ in lowered} == {1, 2}  # the steps into and out of frame 2
    assert float(out.min()) == pytest.approx(0.02)


def test_release_without_held_limbs_changes_nothing(skeleton64):
    sk = skeleton64
    p = sk.rest_params((1, 3), dtype=F64)
    prob = _problem(sk, p)
    with pytest.raises(ValueError, match="temporal_weights"):
        release_bent_limbs(prob, p, lambda q: q.init)
    tw = torch.ones(1, 2, 3 * sk.num_joints, dtype=F64)
    prob = dataclasses.replace(prob, temporal_weights=tw)
    calls = []
    out_prob, out_p = release_bent_limbs(prob, p, lambda q: calls.append(q) or q.init)
    assert out_p is p and out_prob is prob and not calls


def test_a_fast_bent_swing_held_by_the_temporal_term_is_released(skeleton64):
    """A fast swing of bent arms (40 deg/frame, clean keypoints) solved with the temporal
    multipliers at their cap: 30 bent limb-frames end more than 10 deg beyond the exact
    (frame) fit, worst 29 deg; after the release none (worst 8.5 deg)."""
    sk = skeleton64
    c = fast_motion_clips(sk, torch.Generator().manual_seed(0), clips=1)
    tg = sk.target_indices(list(CANONICAL_NAMES))
    m = c.keypoints.shape[1]
    prob = build_problem(sk, c.keypoints, tg, init=c.gt_params[:, :1].expand(-1, m, -1),
                         temporal_weight=1.0)
    prob = dataclasses.replace(prob, temporal_weights=torch.full(
        (1, m - 1, 3 * sk.num_joints), 100.0, dtype=F64))
    lm = get_solver("lm")

    def solve(p):
        return lm(p, LMOptions()).params

    held = solve(prob)
    before = bent_limb_excess(sk(held).positions, c.gt_positions, c.keypoints, sk, tg)
    assert int(before.violations().sum()) >= 20 and before.worst_deg() > 20
    out_prob, out = release_bent_limbs(prob, held, solve)
    after = bent_limb_excess(sk(out).positions, c.gt_positions, c.keypoints, sk, tg)
    assert int(after.violations().sum()) == 0, after.worst_deg()
    assert not bool(held_limbs(out_prob, out).any())
    assert float(out_prob.temporal_weights.min()) < 1.0  # released somewhere


def test_default_fit_on_a_noisy_fast_swing_stays_closer_to_the_truth(skeleton64):
    """The release does not trade the smoothing away: on the fast swing with 20 mm of
    keypoint noise the default stays closer to the true limbs than the frame fit."""
    sk = skeleton64
    c = fast_motion_clips(sk, torch.Generator().manual_seed(0), clips=2, noise_std=0.02)
    model = KinePose(load_skeleton("kinepose19", dtype=torch.float32))
    x = c.keypoints.to(torch.float32)
    frame = model.fit(x, options=FitOptions(mode="frame")).positions.to(F64)
    seq = model.fit(x, options=FitOptions()).positions.to(F64)
    tg = sk.target_indices(list(CANONICAL_NAMES))
    truth = [float(limb_link_error(p, c.gt_positions, sk, tg).mean()) for p in (seq, frame)]
    assert truth[0] < truth[1], truth
