"""Adaptive temporal weights (kinepose_torch.ik.temporal_weights) and their use by the LM."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.fitter import REFERENCE_SPEED
from kinepose_torch.ik.initialization import analytic_init
from kinepose_torch.ik.objective import motion_scale
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.lm import solve_lm
from kinepose_torch.ik.temporal_weights import (
    angle_variance,
    crossing_vectors,
    direction_noise,
    lag_motion_scale,
    local_motion,
    moved_vectors,
    temporal_angle_weights,
)

F64 = torch.float64


@pytest.fixture(scope="module")
def sk():
    return load_skeleton("kinepose19", dtype=F64)


@pytest.fixture(scope="module")
def clip(sk):
    """Two 30-frame protocol sequences (speed b: one bent, one extended & bent)."""
    data = paper_sequences(sk, torch.Generator().manual_seed(0))
    return data.subset([data.indices("b", "bent")[0], data.indices("b", "extended")[0]])


def _dirs(sk, kp):
    tg = sk.target_indices(["Hip", "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle",
                            "Spine", "Thorax", "Nose", "Head", "LShoulder", "LElbow",
                            "LWrist", "RShoulder", "RElbow", "RWrist"])
    p = build_problem(sk, kp, tg)
    return (torch.cat([p.target_local, p.target_global], 2),
            torch.cat([p.weight_local, p.weight_global], 2), p, tg)


def _unit(v):
    return v / v.norm(dim=-1, keepdim=True)


def test_direction_noise_recovers_a_known_sigma():
    g = torch.Generator().manual_seed(0)
    t = torch.linspace(0, 1, 400, dtype=F64)
    base = torch.stack([torch.cos(t), torch.sin(t), torch.zeros_like(t)], -1)  # slow arc
    base = base[None, :, None].expand(8, -1, 2, -1)
    # tangent noise of 0.03 rad per component (z, and the in-plane normal)
    e1 = torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    e2 = torch.stack([-torch.sin(t), torch.cos(t), torch.zeros_like(t)], -1)[None, :, None]
    n = 0.03 * torch.randn(8, 400, 2, 2, generator=g, dtype=F64)
    u = _unit(base + n[..., :1] * e1 + n[..., 1:] * e2)
    sig = direction_noise(u)
    assert sig.shape == (8, 2)
    assert torch.allclose(sig, torch.full_like(sig, 0.03), rtol=0.12)
    # missing frames are skipped, not counted as noise
    w = torch.ones(8, 400, 2, dtype=F64)
    w[:, 100:110] = 0
    u2 = u.clone()
    u2[:, 100:110] = 0
    assert torch.allclose(direction_noise(u2, w), sig, rtol=0.05)


def test_motion_scale_not_inflated_by_noise(sk, clip):
    u0, w0, p0, _ = _dirs(sk, clip.keypoints)
    noisy = clip.keypoints + 0.01 * torch.randn(clip.keypoints.shape,
                                                generator=torch.Generator().manual_seed(1),
                                                dtype=F64)
    u1, w1, p1, _ = _dirs(sk, noisy)
    s0 = lag_motion_scale(u0, direction_noise(u0, w0), w0)
    s1 = lag_motion_scale(u1, direction_noise(u1, w1), w1)
    old0, old1 = motion_scale(p0.target_local), motion_scale(p1.target_local)
    assert torch.allclose(s0, old0, rtol=0.25)  # clean: about the paper-scaled value
    assert bool((old1 > 5 * old0).all())  # the old scale: inflated ~10x by 10 mm noise
    assert bool((s1 < 3.5 * s0).all())  # this one: much less


def test_crossing_vectors_kinepose19(sk):
    pairs = torch.cat([sk.local_pairs, sk.global_pairs])
    cross = crossing_vectors(sk, pairs)
    names = sk.joint_names
    vec = [(names[a], names[b]) for a, b in pairs.tolist()]

    def crossed_by(v):
        return {names[j] for j in cross[:, vec.index(v)].nonzero()[:, 0].tolist()}

    assert crossed_by(("KneeR", "AnkleR")) == {"KneeR"}
    assert crossed_by(("HipR", "KneeR")) == {"HipR"}
    assert crossed_by(("Pelvis", "HipR")) == {"Pelvis"}
    assert crossed_by(("Pelvis", "WristL")) == {"Pelvis", "SpineLow", "SpineUp", "ClavicleL",
                                                "ShoulderL", "ElbowL"}


def test_moved_vectors_kinepose19(sk):
    pairs = torch.cat([sk.local_pairs, sk.global_pairs])
    moved = moved_vectors(sk, pairs)
    names = sk.joint_names
    vec = [(names[a], names[b]) for a, b in pairs.tolist()]

    def turned_by(v):
        return {names[j] for j in moved[:, vec.index(v)].nonzero()[:, 0].tolist()}

    # the forearm hangs below the shoulder: the shoulder's twist turns it (not "crossing")
    assert turned_by(("ElbowL", "WristL")) == {"Pelvis", "SpineLow", "SpineUp", "ClavicleL",
                                               "ShoulderL", "ElbowL"}
    assert turned_by(("KneeR", "AnkleR")) == {"Pelvis", "HipR", "KneeR"}
    assert turned_by(("Pelvis", "HipR")) == {"Pelvis"}
    assert bool((moved | crossing_vectors(sk, pairs) == moved).all())  # crossing => moved


def test_local_motion_zero_in_noise_large_in_a_swing():
    """White direction noise alone is (almost) never local motion; a fast turn of one
    vector is, for the joints that turn it (upper median over their vectors)."""
    g = torch.Generator().manual_seed(0)
    b, m, v = 4, 60, 3
    u = _unit(torch.tensor([1.0, 0.0, 0.0], dtype=F64) + 0.03 * torch.randn(b, m, v, 3,
                                                                           generator=g,
                                                                           dtype=F64))
    noise = direction_noise(u)
    ok = torch.ones(b, m, v, dtype=torch.bool)
    moved = torch.tensor([[True, False, False], [True, True, False]])  # joint 1: 2 vectors
    q = local_motion(u, noise, ok, moved, 9.0)
    assert q.shape == (b, m - 1, 2) and float((q > 0).to(F64).mean()) < 0.01
    ang = torch.zeros(m, dtype=F64)
    ang[30:36] = torch.linspace(0.0, 3.0, 6, dtype=F64)  # 0.6 rad/frame
    ang[36:] = 3.0
    fast = u.clone()
    fast[:, :, 1] = torch.stack([torch.cos(ang), torch.sin(ang), torch.zeros_like(ang)], -1)
    q = local_motion(fast, direction_noise(fast), ok, moved, 9.0)
    assert float(q[:, 31:34, 1].min()) > 0.1  # (0.6 rad/frame)^2 ~ 0.36, beyond the noise
    assert float(q[:, 31:34, 0].max()) == 0.0  # joint 0 does not turn vector 1
    assert float(q[:, 5:25].max()) == 0.0


def _init(sk, prob):
    b, m = prob.init.shape[:2]
    fp = prob.as_frames()
    return analytic_init(sk, fp.target_local, fp.weight_local, fp.target_global,
                         fp.weight_global).reshape(b, m, -1)


def test_angle_variance_large_where_unobservable(sk, clip):
    """Straight elbows hide the upper arm's twist; a missing keypoint hides its joint."""
    kp = clip.keypoints[1:2].clone()  # extended & bent: frames 0-2 straight, 3-11 bent
    kp[0, 20, 12] = float("nan")  # left elbow keypoint lost in frame 20 (bent)
    _, _, prob, _ = _dirs(sk, kp)
    x = clip.gt_params[1:2]
    var = angle_variance(prob, x, torch.full((1, 19), 0.01, dtype=F64))
    assert var.shape == (1, 30, 3 * sk.num_joints) and bool((var >= 0).all())
    for joint in ("ShoulderL", "HipR"):  # straight in frames 0-2, 12-17, 27-29
        i = 3 * sk.index(joint)
        tot = var[0, :, i:i + 3].sum(-1)
        straight, bent = tot[[0, 1, 2, 12, 15, 17, 27, 29]], tot[[3, 6, 11, 18, 22, 26]]
        assert float(straight.min()) > 20 * float(bent.max()), joint
    el = 3 * sk.index("ElbowL") + 2
    assert float(var[0, 20, el]) > 100 * float(var[0, 19, el])  # gap
    assert float(var[0, 6, 3 * sk.index("AnkleL")]) == 0.0  # not a DOF


def test_angle_variance_cholesky_equals_general_solve(sk, clip, monkeypatch):
    """The diagonal of the inverse from the Cholesky factor is the general solve's (the
    fallback where the factorisation fails)."""
    kp = clip.keypoints[1:2].clone()
    kp[0, 20, 12] = float("nan")
    _, _, prob, _ = _dirs(sk, kp)
    x, noise = clip.gt_params[1:2], torch.full((1, 19), 0.01, dtype=F64)
    fast = angle_variance(prob, x, noise)
    real = torch.linalg.cholesky_ex

    def failing(a, **kw):
        chol, info = real(a, **kw)
        return chol, torch.ones_like(info)

    monkeypatch.setattr(torch.linalg, "cholesky_ex", failing)
    torch.testing.assert_close(fast, angle_variance(prob, x, noise), rtol=1e-9, atol=1e-12)


def test_weights_strong_where_missing_weak_at_jumps(sk, clip):
    kp = clip.keypoints[1:2].clone()  # extended & bent: knees straighten within a frame
    kp[0, 14:16, 5] = float("nan")  # left knee keypoint lost for frames 14, 15
    _, _, prob, _ = _dirs(sk, kp)
    tw, s, noise = temporal_angle_weights(prob, _init(sk, prob), kappa=1.0, cap=100.0)
    assert tw.shape == (1, 29, 3 * sk.num_joints) and s.shape == (1,)
    assert noise.shape == (1, 19)
    assert bool(torch.isfinite(tw).all()) and bool((tw >= 0).all())
    knee_l, knee_r = 3 * sk.index("KneeL") + 1, 3 * sk.index("KneeR") + 1
    assert float(tw[0, 14, knee_l]) > 10 * float(tw[0, 5, knee_l])  # the gap: strong
    for t in (2, 11, 17, 26):  # the prescribed jumps of the right knee: weak
        assert float(tw[0, t, knee_r]) < 0.5
    assert float(tw[0, 6, knee_r]) >= 1.0


def test_lm_temporal_weights_ones_match_none_and_zero_frees_a_joint(sk, clip):
    kp = clip.keypoints[:1, :8]
    _, _, prob, _ = _dirs(sk, kp)
    prob = dataclasses.replace(prob, temporal_weight=torch.tensor([2.0], dtype=F64))
    a = solve_lm(prob, robust=0).params
    prob = dataclasses.replace(prob, temporal_weights=torch.ones(1, 7, sk.num_joints, dtype=F64))
    b = solve_lm(prob, robust=0).params
    assert torch.allclose(a, b, atol=1e-9)
    prob = dataclasses.replace(prob, temporal_weights=torch.ones(1, 6, sk.num_joints, dtype=F64))
    with pytest.raises(ValueError, match="temporal_weights"):
        solve_lm(prob)


def test_lm_robust_eps_per_vector(sk, clip):
    _, _, prob, _ = _dirs(sk, clip.keypoints[:1, :6])
    prob = dataclasses.replace(prob, temporal_weight=torch.tensor([0.5], dtype=F64))
    prob = dataclasses.replace(prob, robust_eps=torch.full((1, 19), 1e-3, dtype=F64))
    a = solve_lm(prob, max_iter=4, robust_iter=2).params
    prob = dataclasses.replace(prob, robust_eps=None)
    b = solve_lm(prob, max_iter=4, robust_iter=2).params
    assert torch.allclose(a, b, atol=1e-9)  # = the scalar default
    prob = dataclasses.replace(prob, robust_eps=torch.full((1, 18), 1e-3, dtype=F64))
    with pytest.raises(ValueError, match="robust_eps"):
        solve_lm(prob)


def test_adaptive_weights_denoise_better_than_uniform(sk, clip):
    """10 mm noise (one extended & bent sequence, 20 frames): with the weights and noise
    floors the fit beats the uniform term."""
    from kinepose_torch.eval.metrics import mpjas

    kp = clip.keypoints[1:, :20]
    noisy = kp + 0.01 * torch.randn(kp.shape, generator=torch.Generator().manual_seed(2),
                                    dtype=F64)
    _, _, prob, _ = _dirs(sk, noisy)
    prob = dataclasses.replace(prob, init=_init(sk, prob))
    prob = dataclasses.replace(
        prob, temporal_weight=0.5 * REFERENCE_SPEED / motion_scale(prob.target_local))
    uniform = solve_lm(prob).params
    tw, s, noise = temporal_angle_weights(prob, prob.init, kappa=1.0, cap=100.0)
    prob = dataclasses.replace(prob, temporal_weight=0.5 * REFERENCE_SPEED / s)
    prob = dataclasses.replace(prob, temporal_weights=tw, robust_eps=4 * noise)
    adaptive = solve_lm(prob).params

    def err(p):
        return math.degrees(float(mpjas(sk(p).global_rotations,
                                        clip.gt_global_rotations[1:, :20], skeleton=sk)))

    assert err(adaptive) < 0.75 * err(uniform)
