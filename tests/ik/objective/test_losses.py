"""The KinePose losses (Eq. 6-10): values by hand, gradients, NaN/confidence, scale."""

from __future__ import annotations

import math

import pytest
import torch

from kinepose_torch.core.rotations import rotvec_to_rotmat
from kinepose_torch.ik.objective import (
    KinePoseLoss,
    direction_loss,
    link_vectors,
    motion_scale,
    temporal_delta,
    temporal_energy,
    temporal_loss,
    vector_weights,
)

F64 = torch.float64


@pytest.fixture
def loss_fn(skeleton, h36m_names) -> KinePoseLoss:
    targets = skeleton.target_indices(list(h36m_names))
    return KinePoseLoss(skeleton.local_pairs, skeleton.global_pairs, targets)


def _finite_grads(*grads) -> bool:
    return all(g is not None and bool(torch.isfinite(g).all()) for g in grads)


# --------------------------------------------------------------------------- direction loss
def test_link_vectors_and_weights():
    pts = torch.tensor([[0.0, 0, 0], [1, 0, 0], [1, 2, 0]], dtype=F64)
    pairs = torch.tensor([[0, 1], [1, 2], [0, 2]])
    torch.testing.assert_close(link_vectors(pts, pairs),
                               torch.tensor([[1.0, 0, 0], [0, 2, 0], [1, 2, 0]], dtype=F64))
    conf = torch.tensor([0.5, 1.0, 0.2], dtype=F64)
    torch.testing.assert_close(vector_weights(conf, pairs),
                               torch.tensor([0.5, 0.2, 0.1], dtype=F64))


def test_direction_loss_values():
    pred = torch.tensor([[1.0, 0, 0], [0, 1, 0], [0, 0, 3]], dtype=F64)
    target = torch.tensor([[2.0, 0, 0], [1, 0, 0], [0, 0, -1]], dtype=F64)
    ang = torch.tensor([0.0, math.pi / 2, math.pi], dtype=F64)
    assert direction_loss(pred, target).item() == pytest.approx(ang.mean().item())
    assert direction_loss(pred, target, squared=True).item() == pytest.approx(
        (ang**2).mean().item())
    w = torch.tensor([1.0, 3.0, 0.0], dtype=F64)
    assert direction_loss(pred, target, w).item() == pytest.approx(3 * math.pi / 2 / 4)
    # all weights zero: 0, not NaN
    assert direction_loss(pred, target, torch.zeros(3, dtype=F64)).item() == 0.0
    # batched
    assert direction_loss(pred.expand(2, 5, 3, 3), target).shape == (2, 5)


def test_direction_loss_zero_at_aligned_with_finite_grad(dtype):
    g = torch.Generator().manual_seed(0)
    target = torch.randn(4, 13, 3, generator=g, dtype=dtype)
    pred = (target * 2.5).requires_grad_(True)
    loss = direction_loss(pred, target).sum()
    assert loss.item() == pytest.approx(0.0, abs=1e-3 if dtype == torch.float32 else 1e-7)
    (gp,) = torch.autograd.grad(loss, pred)
    assert _finite_grads(gp)
    # exactly representable aligned vectors: loss exactly 0, gradient exactly 0 (no NaN)
    e = torch.eye(3, dtype=dtype)
    pe = (2 * e).requires_grad_(True)
    le = direction_loss(pe, e, squared=True)
    (ge,) = torch.autograd.grad(le, pe)
    assert le.item() == 0.0 and _finite_grads(ge)


def test_gradcheck_direction_loss():
    g = torch.Generator().manual_seed(1)
    pred = torch.randn(3, 5, 3, generator=g, dtype=F64, requires_grad=True)
    target = torch.randn(3, 5, 3, generator=g, dtype=F64, requires_grad=True)
    w = torch.rand(3, 5, generator=g, dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(direction_loss, (pred, target, w))
    assert torch.autograd.gradcheck(lambda a, b: direction_loss(a, b, squared=True),
                                    (pred, target))


# --------------------------------------------------------------------------- Eq. 8
def test_temporal_delta_by_hand():
    x = torch.tensor([0.0, 1.0, 3.0, 6.0], dtype=F64).reshape(4, 1, 1).expand(4, 1, 3)
    d = temporal_delta(x)
    # forward at m=1, central (x[m+1]-x[m-1])/2 inside, backward at m=M
    want = torch.tensor([1.0, 1.5, 2.5, 3.0], dtype=F64)
    torch.testing.assert_close(d[:, 0, 0], want)
    assert d.shape == x.shape
    # previous frame prepended as fixed frame: M + 1 differences
    prev = torch.full((1, 3), -2.0, dtype=F64)
    dp = temporal_delta(x, prev)
    torch.testing.assert_close(dp[:, 0, 0], torch.tensor([2.0, 1.5, 1.5, 2.5, 3.0], dtype=F64))
    # fewer than 2 frames: no change
    assert temporal_delta(x[:1]).abs().sum() == 0
    # params layout (..., M, P) with time_dim=-2
    p = torch.tensor([[0.0, 0.0], [2.0, 4.0], [4.0, 4.0]], dtype=F64)
    torch.testing.assert_close(temporal_delta(p, time_dim=-2),
                               torch.tensor([[2.0, 4.0], [2.0, 2.0], [2.0, 0.0]], dtype=F64))


def test_temporal_energy_by_hand():
    # one joint moving along x by 0, 3, 4 (with a y component on the last step)
    x = torch.tensor([[0.0, 0, 0], [3, 0, 0], [3, 4, 0]], dtype=F64)[:, None, :]  # (M=3, J=1, 3)
    # deltas: [3,0,0], ([3,4,0]-[0,0,0])/2 = [1.5,2,0], [0,4,0]  -> norms 3, 2.5, 4
    assert temporal_energy(x).item() == pytest.approx((3 + 2.5 + 4) / 3)
    # two joints: per-frame sum over joints, mean over frames
    two = torch.cat([x, 2 * x], dim=1)
    assert temporal_energy(two).item() == pytest.approx(3 * (3 + 2.5 + 4) / 3)
    # batched and stitched
    prev = torch.tensor([[0.0, 0, -1]], dtype=F64)
    # frames prev,x0,x1,x2 -> [0,0,1], [3,0,1]/2, [3,4,0]/2, [0,4,0]
    want = (1 + math.sqrt(10) / 2 + 2.5 + 4) / 4
    assert temporal_energy(x, prev).item() == pytest.approx(want)
    xb = x.expand(2, 5, 3, 1, 3)
    assert temporal_energy(xb).shape == (2, 5)
    assert temporal_energy(xb, prev.expand(2, 5, 1, 3)).shape == (2, 5)


def test_temporal_energy_still_frames_finite_grad():
    x = torch.zeros(4, 19, 3, dtype=F64, requires_grad=True)
    e = temporal_energy(x)
    (g,) = torch.autograd.grad(e, x)
    assert e.item() == 0.0 and _finite_grads(g)


def test_gradcheck_temporal_energy():
    g = torch.Generator().manual_seed(2)
    x = torch.randn(2, 4, 3, 3, generator=g, dtype=F64, requires_grad=True)
    prev = torch.randn(2, 3, 3, generator=g, dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(temporal_energy, (x,))
    assert torch.autograd.gradcheck(temporal_energy, (x, prev))


def test_temporal_loss():
    fl = torch.tensor([[1.0, 2.0, 3.0]], dtype=F64)
    e = torch.tensor([0.5], dtype=F64)
    assert temporal_loss(fl, e, 0.4).item() == pytest.approx(2.0 + 0.2)
    assert temporal_loss(fl, e, 0.0).item() == pytest.approx(2.0)


# --------------------------------------------------------------------------- motion scale
def test_motion_scale():
    t = torch.arange(10, dtype=F64)
    speed = 0.01
    # two links rotating in the xy plane at `speed` rad/frame
    v1 = torch.stack([torch.cos(speed * t), torch.sin(speed * t), torch.zeros_like(t)], -1)
    v2 = torch.stack([torch.zeros_like(t), torch.cos(speed * t), torch.sin(speed * t)], -1) * 3
    d = torch.stack([v1, v2], dim=-2)  # (T, L, 3)
    assert motion_scale(d).item() == pytest.approx(speed, rel=1e-6)
    # scale-free
    assert motion_scale(d * 1000).item() == pytest.approx(speed, rel=1e-6)
    # still clip or a single frame: the floor
    still = d[:1].expand(10, 2, 3)
    assert motion_scale(still).item() == pytest.approx(2e-3)
    assert motion_scale(d[:1], floor=0.1).item() == pytest.approx(0.1)
    # batch dims and NaN frames
    batched = torch.stack([d, 2 * d], dim=0)
    assert motion_scale(batched).shape == (2,)
    dn = d.clone()
    dn[3, 0] = float("nan")
    assert torch.isfinite(motion_scale(dn))


# --------------------------------------------------------------------------- KinePoseLoss
def test_kinepose_loss_zero_at_gt(loss_fn, skeleton, make_params, make_keypoints, gen, dtype):
    params = make_params(skeleton, (6,), gen)
    kp = make_keypoints(skeleton, params).to(dtype)
    pos = skeleton(params).positions.to(dtype)
    out = loss_fn(pos, kp)
    assert out.shape == (6,) and out.dtype == dtype
    assert out.abs().max().item() < (1e-3 if dtype == torch.float32 else 1e-7)
    # a different pose gives a clearly positive loss
    other = skeleton(make_params(skeleton, (6,), gen)).positions.to(dtype)
    assert bool((loss_fn(other, kp) > 1e-2).all())


def test_kinepose_loss_scale_invariance(loss_fn, skeleton, make_params, make_keypoints, gen):
    p_gt = make_params(skeleton, (4,), gen)
    kp = make_keypoints(skeleton, p_gt)
    pos = skeleton(make_params(skeleton, (4,), gen)).positions
    ref = loss_fn(pos, kp)
    torch.testing.assert_close(loss_fn(pos, kp * 1000.0), ref)  # e.g. mm instead of m
    torch.testing.assert_close(loss_fn(pos, kp.float() * 1000.0).float(), ref.float())
    torch.testing.assert_close(loss_fn(pos * 3.0, kp + 5.0), ref)  # translation, chain scale


def test_gradcheck_kinepose_loss(loss_fn, skeleton, make_params, make_keypoints, gen):
    p = make_params(skeleton, (2,), gen, margin=0.05)
    pos = skeleton(p).positions.detach().requires_grad_(True)
    kp = (make_keypoints(skeleton, make_params(skeleton, (2,), gen))
          .detach().requires_grad_(True))
    conf = torch.rand(2, 17, generator=gen, dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(loss_fn, (pos, kp))
    assert torch.autograd.gradcheck(loss_fn, (pos, kp, conf), fast_mode=True)


def test_kinepose_loss_confidence(loss_fn, skeleton, make_params, make_keypoints, gen):
    p_gt = make_params(skeleton, (), gen)
    kp = make_keypoints(skeleton, p_gt)
    pos = skeleton(make_params(skeleton, (), gen)).positions
    ones = torch.ones(17, dtype=F64)
    torch.testing.assert_close(loss_fn(pos, kp, ones), loss_fn(pos, kp))
    torch.testing.assert_close(loss_fn(pos, kp, 0.3 * ones), loss_fn(pos, kp))
    # negative confidence counts as 0 (as in build_problem), never as a negative weight
    neg = ones.clone()
    neg[12] = -1.0
    zero = ones.clone()
    zero[12] = 0.0
    torch.testing.assert_close(loss_fn(pos, kp, neg), loss_fn(pos, kp, zero))
    # zero confidence on a keypoint == that keypoint missing (NaN)
    c = ones.clone()
    c[12] = 0.0  # LElbow
    kp_nan = kp.clone()
    kp_nan[12] = float("nan")
    torch.testing.assert_close(loss_fn(pos, kp, c), loss_fn(pos, kp_nan))
    # and differs from full confidence
    assert not torch.allclose(loss_fn(pos, kp, c), loss_fn(pos, kp))
    # the two LElbow local vectors and the elbow global vector drop out: check by hand
    lp, gp = loss_fn.local_kp, loss_fn.global_kp
    keep_l = ~(lp == 12).any(-1)
    keep_g = ~(gp == 12).any(-1)
    sl = link_vectors(pos, loss_fn.local_pairs)[keep_l]
    tl = link_vectors(kp, lp)[keep_l]
    sg = link_vectors(pos, loss_fn.global_pairs)[keep_g]
    tg = link_vectors(kp, gp)[keep_g]
    want = direction_loss(sl, tl) + direction_loss(sg, tg)
    torch.testing.assert_close(loss_fn(pos, kp, c), want)


def test_kinepose_loss_nan_keypoints(loss_fn, skeleton, make_params, make_keypoints, gen):
    p = make_params(skeleton, (3,), gen)
    kp = make_keypoints(skeleton, make_params(skeleton, (3,), gen))
    kp[0, 12] = float("nan")  # one keypoint missing
    kp[1, :, :] = float("nan")  # whole frame missing
    kp[2, 0, 1] = float("nan")  # one coordinate of the root missing
    kp.requires_grad_(True)
    pos = skeleton(p).positions.detach().requires_grad_(True)
    conf = torch.ones(3, 17, dtype=F64)
    conf[2, 5] = float("nan")  # NaN confidence counts as 0
    for c in (None, conf):
        out = loss_fn(pos, kp, c)
        assert bool(torch.isfinite(out).all())
        assert out[1].item() == 0.0  # nothing to compare
        gpos, gkp = torch.autograd.grad(out.sum(), (pos, kp))
        assert _finite_grads(gpos, gkp)
        assert gkp[1].abs().sum() == 0 and gkp[0, 12].abs().sum() == 0


def test_kinepose_loss_grad_at_identity_and_rom_bounds(loss_fn, skeleton, make_params,
                                                        make_keypoints, gen):
    """Finite gradients w.r.t. params at the rest pose (identity rotations) and at ROM bounds."""
    kp = make_keypoints(skeleton, make_params(skeleton, (), gen))
    lo = skeleton.lower.nan_to_num(posinf=0.0, neginf=0.0)  # root (unbounded) at 0
    up = skeleton.upper.nan_to_num(posinf=0.0, neginf=0.0)
    for start in (skeleton.rest_params(), lo, up):
        p = start.clone().requires_grad_(True)
        out = skeleton(p)
        loss = loss_fn(out.positions, kp)
        (g,) = torch.autograd.grad(loss, p)
        assert _finite_grads(g) and g.abs().sum() > 0
    # identity local rotations themselves
    r = rotvec_to_rotmat(torch.zeros(skeleton.num_joints, 3, dtype=F64)).requires_grad_(True)
    _, pos = skeleton.forward_kinematics(r)
    (g,) = torch.autograd.grad(loss_fn(pos, kp), r)
    assert _finite_grads(g)
    # clamped parameters at the bounds (a projected solver's view)
    p = (up + 0.1).requires_grad_(True)
    loss = loss_fn(skeleton(skeleton.clamp_params(p)).positions, kp)
    (g,) = torch.autograd.grad(loss, p)
    assert _finite_grads(g)


def test_kinepose_loss_at_gt_aligned_grad_finite(loss_fn, skeleton, make_params, make_keypoints,
                                                 gen):
    p = make_params(skeleton, (2,), gen).requires_grad_(True)
    kp = make_keypoints(skeleton, p.detach()).requires_grad_(True)
    loss = loss_fn(skeleton(p).positions, kp).sum()
    assert loss.item() < 1e-7
    assert _finite_grads(*torch.autograd.grad(loss, (p, kp)))


def test_kinepose_loss_squared_and_no_global(skeleton, h36m_names, make_params, make_keypoints,
                                             gen):
    t = skeleton.target_indices(list(h36m_names))
    kp = make_keypoints(skeleton, make_params(skeleton, (), gen))
    pos = skeleton(make_params(skeleton, (), gen)).positions
    local_only = KinePoseLoss(skeleton.local_pairs, torch.zeros(0, 2, dtype=torch.long), t)
    want = direction_loss(link_vectors(pos, skeleton.local_pairs),
                          link_vectors(kp, t[skeleton.local_pairs]))
    torch.testing.assert_close(local_only(pos, kp), want)
    sq = KinePoseLoss(skeleton.local_pairs, skeleton.global_pairs, t, squared=True)
    assert sq(pos, kp).item() > 0


def test_kinepose_loss_missing_target_raises(skeleton):
    t = torch.full((skeleton.num_joints,), -1, dtype=torch.long)
    with pytest.raises(ValueError, match="targets"):
        KinePoseLoss(skeleton.local_pairs, skeleton.global_pairs, t)


def test_kinepose_loss_module_moves(loss_fn):
    m = loss_fn.to(torch.float32)
    assert m.local_kp.dtype == torch.long
    assert "local_kp" in m.state_dict()


# --------------------------------------------------------------------------- torch.func / compile
def test_losses_vmap_match_batched_call(loss_fn, skeleton, make_params, make_keypoints, gen):
    """``torch.func.vmap`` of the losses (and of their gradient) equals the batched call."""
    params = make_params(skeleton, (6,), gen)
    kp = make_keypoints(skeleton, make_params(skeleton, (6,), gen))
    pos = skeleton(params).positions
    torch.testing.assert_close(torch.func.vmap(loss_fn)(pos, kp), loss_fn(pos, kp), rtol=0,
                               atol=1e-14)
    pred, target = link_vectors(pos, skeleton.local_pairs), link_vectors(kp, loss_fn.local_kp)
    torch.testing.assert_close(torch.func.vmap(direction_loss)(pred, target),
                               direction_loss(pred, target), rtol=0, atol=1e-14)
    angles = skeleton.params_to_angles(params).reshape(2, 3, -1, 3)
    torch.testing.assert_close(torch.func.vmap(temporal_energy)(angles), temporal_energy(angles),
                               rtol=0, atol=1e-14)

    def frame_loss(p, k):
        return loss_fn(skeleton(p).positions, k)

    grad = torch.func.vmap(torch.func.grad(frame_loss))(params, kp)
    p = params.clone().requires_grad_(True)
    frame_loss(p, kp).sum().backward()
    torch.testing.assert_close(grad, p.grad, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_losses_torch_compile_match_eager(loss_fn, skeleton, make_params, make_keypoints, gen):
    """``torch.compile`` (aot_eager) of the frame loss and the temporal energy: same values
    and gradients as eager."""
    torch.compiler.reset()
    params = make_params(skeleton, (2, 4), gen).requires_grad_(True)
    kp = make_keypoints(skeleton, make_params(skeleton, (2, 4), gen))

    def total(p, k):
        return loss_fn(skeleton(p).positions, k).sum() + temporal_energy(
            skeleton.params_to_angles(p)).sum()

    ref = total(params, kp)
    (g_ref,) = torch.autograd.grad(ref, params)
    got = torch.compile(total, backend="aot_eager")(params, kp)
    torch.testing.assert_close(got, ref, rtol=0, atol=1e-13)
    (g,) = torch.autograd.grad(got, params)
    torch.testing.assert_close(g, g_ref, rtol=0, atol=1e-12)


def test_kinepose_loss_wrong_k_or_j_is_a_clear_error():
    """Regression: wrong K/J ended in ``INDICES element is out of DATA bounds``."""
    import kinepose_torch as kp_
    from kinepose_torch.keypoints.formats import load_keypoint_format

    sk = kp_.load_skeleton(dtype=torch.float64)
    names = list(load_keypoint_format("h36m17").keypoints)
    loss = kp_.KinePoseLoss(sk.local_pairs, sk.global_pairs, sk.target_indices(names))
    pos = sk(sk.rest_params((2,), dtype=torch.float64)).positions
    kpt = torch.randn(2, 17, 3, dtype=torch.float64)
    assert loss(pos, kpt).shape == (2,)
    with pytest.raises(ValueError, match="keypoints: expected shape"):
        loss(pos, kpt[:, :12])
    with pytest.raises(ValueError, match="positions: expected shape"):
        loss(pos[:, :10], kpt)
    with pytest.raises(ValueError, match="confidence"):
        loss(pos, kpt, torch.ones(2, 16))
