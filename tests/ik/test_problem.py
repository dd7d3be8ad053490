"""IKProblem construction and the paper's objective on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.ik.objective import KinePoseLoss, frame_losses, problem_loss, temporal_delta
from kinepose_torch.ik.problem import IKProblem, build_problem
from kinepose_torch.ik.result import SolverResult

F64 = torch.float64


@pytest.fixture
def targets(skeleton, h36m_names) -> torch.Tensor:
    return skeleton.target_indices(list(h36m_names))


def temporal_energy(angles, previous=None):
    """Eq. 8 with the root's change as a relative rotation (scipy), the reference."""
    from scipy.spatial.transform import Rotation

    d = temporal_delta(angles, previous)
    root = angles[..., 0, :] if previous is None else torch.cat(
        [previous[..., None, 0, :], angles[..., 0, :]], -2)
    rv = root.detach().cpu().numpy()
    out = torch.zeros(root.shape, dtype=F64)
    for i in range(rv.shape[0]):
        r = Rotation.from_rotvec(rv[i])
        m = len(r)
        if m < 2:
            continue
        steps = [(r[1] * r[0].inv()).as_rotvec()]
        steps += [0.5 * (r[k + 1] * r[k - 1].inv()).as_rotvec() for k in range(1, m - 1)]
        steps += [(r[m - 1] * r[m - 2].inv()).as_rotvec()]
        out[i] = torch.as_tensor(np.array(steps), dtype=F64)
    d = torch.cat([out.to(d)[..., None, :], d[..., 1:, :]], -2)
    return d.norm(dim=-1).sum(-1).mean(-1)


def test_root_change_does_not_wrap(skeleton, targets, make_params, make_keypoints, gen):
    """A pelvis turning through pi: its rotation vector flips sign, the energy does not jump."""
    from kinepose_torch.core.rotations import rotvec_to_rotmat
    from kinepose_torch.ik.objective import root_delta

    x = skeleton.rest_params((1, 5), dtype=F64).clone()
    ang = torch.tensor([3.10, 3.13, -3.13, -3.10, -3.07], dtype=F64)  # about z, wraps at pi
    x[0, :, 2] = ang  # norms <= pi: the rotation vector flips sign at the wrap
    d = root_delta(rotvec_to_rotmat(x[0, :, :3]))
    assert float(d.norm(dim=-1).max()) < 0.05
    kp = make_keypoints(skeleton, x)
    prob = build_problem(skeleton, kp, targets, temporal_weight=1.0)
    e = problem_loss(prob, x) - frame_losses(prob, x).mean(-1)
    assert float(e) < 0.05  # a rotation-vector difference would give ~2 pi / 5 ~ 1.25


def _gt(skeleton, make_params, make_keypoints, gen, b=3, m=4, dtype=F64):
    params = make_params(skeleton, (b, m), gen, dtype=dtype)
    return params, make_keypoints(skeleton, params).to(dtype)


def test_build_problem_shapes(skeleton, targets, make_params, make_keypoints, gen, dtype):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen, dtype=dtype)
    prob = build_problem(skeleton, kp, targets)
    assert isinstance(prob, IKProblem)
    b, m, p = 3, 4, skeleton.num_params
    ll, a = skeleton.local_pairs.shape[0], skeleton.global_pairs.shape[0]
    assert (prob.batch, prob.frames) == (b, m)
    assert prob.target_local.shape == (b, m, ll, 3) and prob.target_global.shape == (b, m, a, 3)
    assert prob.weight_local.shape == (b, m, ll) and prob.weight_global.shape == (b, m, a)
    assert prob.init.shape == (b, m, p) and prob.temporal_weight.shape == (b,)
    for t in (prob.target_local, prob.target_global, prob.weight_local, prob.init,
              prob.temporal_weight, prob.lower, prob.upper):
        assert t.dtype == dtype
    # unit targets, full weights, rest-pose start inside the box
    torch.testing.assert_close(prob.target_local.norm(dim=-1), torch.ones(b, m, ll, dtype=dtype))
    assert bool((prob.weight_local == 1).all() and (prob.weight_global == 1).all())
    torch.testing.assert_close(prob.init, skeleton.rest_params((b, m), dtype=dtype))
    assert prob.previous is None and prob.previous_mask is None


def test_build_problem_init_clamped_and_lambda(skeleton, targets, make_params, make_keypoints,
                                               gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen)
    init = params + 5.0
    prob = build_problem(skeleton, kp, targets, init=init, temporal_weight=torch.tensor(
        [0.1, 0.2, 0.3], dtype=F64))
    torch.testing.assert_close(prob.init, skeleton.clamp_params(init))
    assert prob.temporal_weight.tolist() == pytest.approx([0.1, 0.2, 0.3])
    assert build_problem(skeleton, kp, targets, temporal_weight=0.5).temporal_weight.tolist() \
        == [0.5, 0.5, 0.5]


def test_problem_loss_zero_at_gt(skeleton, targets, make_params, make_keypoints, gen, dtype):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen, m=1, dtype=dtype)
    prob = build_problem(skeleton, kp, targets)
    loss = problem_loss(prob, params)
    assert loss.shape == (3,)
    assert loss.abs().max().item() < (1e-3 if dtype == torch.float32 else 1e-7)
    # and positive elsewhere
    assert bool((problem_loss(prob, prob.init) > 1e-2).all())
    # frame_losses agrees with the KinePoseLoss module on raw keypoints
    p2 = make_params(skeleton, (3, 1), gen, dtype=dtype)
    mod = KinePoseLoss(skeleton.local_pairs, skeleton.global_pairs, targets)
    tol = dict(atol=1e-5, rtol=1e-5) if dtype == torch.float32 else {}
    torch.testing.assert_close(frame_losses(prob, p2), mod(skeleton(p2).positions, kp), **tol)


def test_problem_loss_scale_free(skeleton, targets, make_params, make_keypoints, gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen, m=2)
    p2 = make_params(skeleton, (3, 2), gen)
    a = problem_loss(build_problem(skeleton, kp, targets), p2)
    b = problem_loss(build_problem(skeleton, kp * 1000.0 + 3.0, targets), p2)
    torch.testing.assert_close(a, b)


def test_temporal_weight_adds_energy(skeleton, targets, make_params, make_keypoints, gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen)
    lam = torch.tensor([0.0, 0.5, 2.0], dtype=F64)
    prob0 = build_problem(skeleton, kp, targets)
    prob = build_problem(skeleton, kp, targets, temporal_weight=lam)
    x = make_params(skeleton, (3, 4), gen)
    frame = frame_losses(prob0, x).mean(-1)
    energy = temporal_energy(skeleton.params_to_angles(x))
    torch.testing.assert_close(problem_loss(prob0, x), frame)
    torch.testing.assert_close(problem_loss(prob, x), frame + lam * energy)
    assert bool((energy > 0).all())
    # at GT the frame term vanishes and only the energy remains
    torch.testing.assert_close(problem_loss(prob, params), lam * temporal_energy(
        skeleton.params_to_angles(params)), atol=1e-7, rtol=0)


def test_previous_stitching(skeleton, targets, make_params, make_keypoints, gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen)
    prev = make_params(skeleton, (3,), gen)
    mask = torch.tensor([True, False, True])
    prob = build_problem(skeleton, kp, targets, temporal_weight=1.0, previous=prev,
                         previous_mask=mask)
    x = make_params(skeleton, (3, 4), gen)
    ang = skeleton.params_to_angles(x)
    frame = frame_losses(prob, x).mean(-1)
    stitched = temporal_energy(ang, skeleton.params_to_angles(prev))
    plain = temporal_energy(ang)
    want = frame + torch.where(mask, stitched, plain)
    torch.testing.assert_close(problem_loss(prob, x), want)
    assert not torch.allclose(stitched, plain)
    # without a mask every problem is stitched
    prob_all = build_problem(skeleton, kp, targets, temporal_weight=1.0, previous=prev)
    torch.testing.assert_close(problem_loss(prob_all, x), frame + stitched)
    # M = 1 with a previous frame: the energy is the change from it
    one = build_problem(skeleton, kp[:, :1], targets, temporal_weight=1.0, previous=prev)
    e1 = temporal_energy(ang[:, :1], skeleton.params_to_angles(prev))
    from scipy.spatial.transform import Rotation

    diff = ang[:, 0] - skeleton.params_to_angles(prev)
    diff[:, 0] = torch.tensor((Rotation.from_rotvec(x[:, 0, :3].numpy()) * Rotation.from_rotvec(
        prev[:, :3].numpy()).inv()).as_rotvec(), dtype=F64)
    d = diff.norm(dim=-1).sum(-1)
    torch.testing.assert_close(e1, d)
    torch.testing.assert_close(problem_loss(one, x[:, :1]), frame_losses(one, x[:, :1])[:, 0] + d)


def test_nan_keypoints(skeleton, targets, make_params, make_keypoints, gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen)
    kp = kp.clone()
    kp[0, 1, 13] = float("nan")  # LWrist missing in one frame
    kp[1, 2] = float("nan")  # a whole frame missing
    conf = torch.ones(3, 4, 17, dtype=F64)
    conf[2, 0, 3] = 0.0  # RAnkle zero confidence
    prob = build_problem(skeleton, kp, targets, confidence=conf, temporal_weight=0.3)
    for t in (prob.target_local, prob.target_global, prob.weight_local, prob.weight_global):
        assert bool(torch.isfinite(t).all())
    wl, wg = prob.weight_local, prob.weight_global
    assert wl[1, 2].sum() == 0 and wg[1, 2].sum() == 0
    lwrist = skeleton.index("WristL")
    lp = skeleton.local_pairs
    assert bool((wl[0, 1][(lp == lwrist).any(-1)] == 0).all())
    assert wl[0, 1].sum() == lp.shape[0] - 1
    assert wl[2, 0].sum() == lp.shape[0] - 1  # KneeR->AnkleR dropped
    assert wl[0, 0].sum() == lp.shape[0]
    # still zero at GT, finite everywhere with finite gradients
    assert problem_loss(build_problem(skeleton, kp, targets), params).abs().max() < 1e-7
    x = make_params(skeleton, (3, 4), gen).requires_grad_(True)
    loss = problem_loss(prob, x)
    (g,) = torch.autograd.grad(loss.sum(), x)
    assert bool(torch.isfinite(loss).all() and torch.isfinite(g).all())


def test_coincident_keypoints_get_zero_weight(skeleton, targets, make_params, make_keypoints,
                                               gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen, m=1)
    kp = kp.clone()
    kp[0, 0, 2] = kp[0, 0, 1]  # RKnee on RHip: no direction
    prob = build_problem(skeleton, kp, targets)
    i = [tuple(r) for r in skeleton.local_pairs.tolist()].index(
        (skeleton.index("HipR"), skeleton.index("KneeR")))
    assert prob.weight_local[0, 0, i] == 0 and prob.target_local[0, 0, i].abs().sum() == 0
    assert torch.isfinite(problem_loss(prob, params)).all()


def test_build_problem_bad_shapes(skeleton, targets, make_params, make_keypoints, gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen)
    with pytest.raises(ValueError, match="keypoints"):
        build_problem(skeleton, kp[0], targets)
    with pytest.raises(ValueError, match="keypoints"):
        build_problem(skeleton, kp[..., :2], targets)
    with pytest.raises(ValueError, match="targets"):
        build_problem(skeleton, kp, targets[:-1])
    with pytest.raises(ValueError, match="targets"):
        build_problem(skeleton, kp[:, :, :10], targets)
    bad = targets.clone()
    bad[skeleton.index("ElbowL")] = -1
    with pytest.raises(ValueError, match="targets"):
        build_problem(skeleton, kp, bad)
    with pytest.raises(ValueError, match="confidence"):
        build_problem(skeleton, kp, targets, confidence=torch.ones(3, 4, 16))
    with pytest.raises(ValueError, match="init"):
        build_problem(skeleton, kp, targets, init=params[:, 0])
    with pytest.raises(ValueError, match="previous"):
        build_problem(skeleton, kp, targets, previous=params[:2, 0])
    with pytest.raises(ValueError, match="temporal_weight"):
        build_problem(skeleton, kp, targets, temporal_weight=torch.ones(2))


def test_solver_output_dataclass():
    out = SolverResult(params=torch.zeros(2, 1, 28), loss=torch.zeros(2),
                       iterations=torch.zeros(2, dtype=torch.long),
                       converged=torch.ones(2, dtype=torch.bool))
    assert out.params.shape == (2, 1, 28) and bool(out.converged.all())


def test_select_window_as_frames(skeleton, targets, make_params, make_keypoints, gen):
    params, kp = _gt(skeleton, make_params, make_keypoints, gen, b=3, m=4)
    conf = torch.rand(3, 4, 17, generator=gen, dtype=F64)
    prev = params[:, 0] + 0.01
    prob = build_problem(skeleton, kp, targets, confidence=conf, init=params,
                         temporal_weight=torch.tensor([0.1, 0.2, 0.3], dtype=F64),
                         previous=prev, previous_mask=torch.tensor([True, False, True]))
    idx = torch.tensor([2, 0])
    sub = prob.select(idx)
    assert prob.select(torch.arange(3)) is prob
    for name in ("target_local", "weight_global", "init", "temporal_weight", "previous",
                 "previous_mask"):
        torch.testing.assert_close(getattr(sub, name), getattr(prob, name)[idx])
    torch.testing.assert_close(problem_loss(sub, params[idx]), problem_loss(prob, params)[idx])
    # a window of frames: per-frame fields sliced; 'previous' only where the window starts at 0
    win = prob.window(1, 3)
    assert win.frames == 2 and win.previous is None and win.previous_mask is None
    torch.testing.assert_close(win.target_global, prob.target_global[:, 1:3])
    torch.testing.assert_close(win.temporal_weight, prob.temporal_weight)
    assert prob.window(0, 2).previous is prob.previous
    # identical build from the keypoints of those frames
    direct = build_problem(skeleton, kp[:, 1:3], targets, confidence=conf[:, 1:3])
    torch.testing.assert_close(win.target_local, direct.target_local)
    torch.testing.assert_close(win.weight_local, direct.weight_local)
    with pytest.raises(ValueError, match="window"):
        prob.window(2, 2)
    # frames as independent problems: L_frame per frame unchanged, no temporal term
    frames = prob.as_frames()
    assert (frames.batch, frames.frames) == (12, 1) and frames.previous is None
    assert bool((frames.temporal_weight == 0).all())
    torch.testing.assert_close(problem_loss(frames, params.reshape(12, 1, -1)),
                               frame_losses(prob, params).reshape(12))


def test_kinepose_loss_equals_frame_losses(skeleton, targets, make_params, make_keypoints, gen):
    """The training loss and the fitter's L_frame are one computation."""
    params, kp = _gt(skeleton, make_params, make_keypoints, gen)
    kp = kp + 0.02 * torch.randn(kp.shape, generator=gen, dtype=F64)
    kp[0, 1, 5] = float("nan")
    conf = torch.rand(3, 4, 17, generator=gen, dtype=F64)
    x = make_params(skeleton, (3, 4), gen)
    loss_fn = KinePoseLoss(skeleton.local_pairs, skeleton.global_pairs, targets)
    prob = build_problem(skeleton, kp, targets, confidence=conf)
    torch.testing.assert_close(loss_fn(skeleton(x).positions, kp, conf), frame_losses(prob, x))


@pytest.mark.parametrize("method", ["lm", "lbfgs", "slsqp"])
def test_every_solver_checks_init_the_same_way(skeleton, targets, make_params, make_keypoints,
                                               gen, method):
    """One entry check (IKProblem.check_init) for every solver: integer init or a wrong
    parameter count is a ValueError naming problem.init, before any work."""
    import dataclasses

    from kinepose_torch.ik.solvers import get_solver

    _, kp = _gt(skeleton, make_params, make_keypoints, gen)
    problem = build_problem(skeleton, kp, targets)
    solve = get_solver(method)
    for bad in (problem.init.long(), problem.init[..., :-1]):
        with pytest.raises(ValueError, match=r"problem\.init: expected a float \(B, M, "):
            solve(dataclasses.replace(problem, init=bad))
