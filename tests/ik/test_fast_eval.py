"""The numba FK and L_frame kernels (ik/fast_eval.py) against the torch implementation."""

from __future__ import annotations

import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.ik.fast_eval import (
    fast_eval_applies,
    forward_nograd,
    frame_losses_nograd,
)
from kinepose_torch.ik.objective import frame_losses, link_direction_loss, problem_loss
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.kernels import numba_available
from tests.conftest import random_params, without_setup_kernels

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba not installed")


def _chain(orders: dict[str, str], dtype: torch.dtype):
    from kinepose_torch.core.config import load_skeleton_config, parse_skeleton_config
    from kinepose_torch.core.skeleton import Skeleton

    d = load_skeleton_config("kinepose19").to_dict()
    for j in d["joints"]:
        j["euler"] = orders.get(j["name"], j["euler"])
    return Skeleton(parse_skeleton_config(d), dtype=dtype)


@needs_numba
@pytest.mark.parametrize("orders", [{}, {"SpineLow": "ZXY", "SpineUp": "ZXY", "HipR": "yzx"}],
                         ids=["kinepose19", "other_orders"])
def test_fk_and_losses_equal_torch(orders, dtype, make_keypoints, gen):
    sk = _chain(orders, dtype)
    x = random_params(sk, (3, 40), gen, dtype=dtype)
    x[0, 0, :3] = 1e-8  # the root's first-order branch
    ref, got = sk(x), forward_nograd(sk, x)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    for name in ("local_rotations", "global_rotations", "positions"):
        a, b = getattr(ref, name), getattr(got, name)
        assert b.dtype == dtype and b.shape == a.shape
        torch.testing.assert_close(b, a, rtol=0, atol=tol)
    kpts = make_keypoints(sk, random_params(sk, (3, 40), gen).to(torch.float64)).to(dtype)
    kpts[0, ::5, 13] = float("nan")
    kpts[1, 3] = float("nan")
    conf = torch.rand(kpts.shape[:-1], generator=gen, dtype=torch.float64).to(dtype)
    t = sk.target_indices(list(kp.load_keypoint_format("h36m17").keypoints))
    prob = build_problem(sk, kpts, t, conf)
    for squared in (False, True):
        want = link_direction_loss(ref.positions, prob.local_pairs, prob.global_pairs,
                                   prob.target_local, prob.target_global, prob.weight_local,
                                   prob.weight_global, squared)
        have = frame_losses_nograd(ref.positions, prob.local_pairs, prob.global_pairs,
                                   prob.target_local, prob.target_global, prob.weight_local,
                                   prob.weight_global, squared)
        torch.testing.assert_close(have, want, rtol=0, atol=tol)
        with torch.no_grad():  # frame_losses takes the kernels here
            torch.testing.assert_close(frame_losses(prob, x, squared), want, rtol=0,
                                       atol=10 * tol)


@needs_numba
def test_autograd_keeps_torch(skeleton, gen):
    """Where a gradient is wanted the torch path runs (and gives it)."""
    x = random_params(skeleton, (2, 1), gen).requires_grad_()
    assert not fast_eval_applies(skeleton, x)
    out = forward_nograd(skeleton, x)
    out.positions.sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    with torch.no_grad():
        assert fast_eval_applies(skeleton, x)
    assert fast_eval_applies(skeleton, x.detach())


def test_fallback_without_numba(skeleton, gen, monkeypatch):
    """Without numba the torch implementation runs, with the same values."""
    import kinepose_torch.ik.initialization as ini

    x = random_params(skeleton, (4,), gen)
    ref = skeleton(x)
    without_setup_kernels(monkeypatch)
    assert not fast_eval_applies(skeleton, x)
    got = forward_nograd(skeleton, x)
    torch.testing.assert_close(got.positions, ref.positions, rtol=0, atol=0)
    init_args = (torch.zeros(1, 13, 3, dtype=torch.float64), torch.zeros(1, 13,
                 dtype=torch.float64), torch.zeros(1, 6, 3, dtype=torch.float64),
                 torch.zeros(1, 6, dtype=torch.float64))
    torch.testing.assert_close(ini.analytic_init(skeleton, *init_args),
                               skeleton.rest_params((1,)))
    with pytest.raises(ValueError, match="numba"):
        ini.analytic_init(skeleton, *init_args, backend="numba")


@needs_numba
@pytest.mark.parametrize("mode", ["frame", "sequence"])
def test_fit_same_with_and_without_kernels(mode, skeleton, make_keypoints, gen, monkeypatch):
    """A fit through the kernels (init, FK, L_frame) equals the torch path's."""

    x = random_params(skeleton, (12,), gen, margin=0.1)
    pts = make_keypoints(skeleton, x)
    pts[4, 3] = float("nan")
    model = kp.KinePose(skeleton)
    fast = model.fit(pts, mode=mode)
    without_setup_kernels(monkeypatch)
    ref = model.fit(pts, mode=mode)
    for name in ("params", "positions", "global_rotations", "frame_loss", "loss"):
        torch.testing.assert_close(getattr(fast, name), getattr(ref, name), rtol=0, atol=1e-7)


@needs_numba
@pytest.mark.parametrize("m", [1, 2, 5])
@pytest.mark.parametrize("root_temporal", ["relative", "vector"])
def test_problem_loss_temporal_equals_torch(m, root_temporal, skeleton, make_keypoints, gen):
    """problem_loss with the temporal term (stitching, masks, per-joint and per-angle step
    multipliers, both root terms): the kernel's value is torch's."""
    import dataclasses

    b = 4
    x = random_params(skeleton, (b, m), gen)
    x[..., :3] = x[..., :3] * 2.5  # roots near the wrap at pi
    kpts = make_keypoints(skeleton, random_params(skeleton, (b, m), gen))
    t = skeleton.target_indices(list(kp.load_keypoint_format("h36m17").keypoints))
    base = build_problem(skeleton, kpts, t, temporal_weight=torch.tensor([0.3, 0.0, 1.0, 2.0],
                                                                         dtype=torch.float64))
    base = dataclasses.replace(base, root_temporal=root_temporal)
    prev = random_params(skeleton, (b,), gen)
    j_n = skeleton.num_joints
    cases = [base, dataclasses.replace(base, previous=prev),
             dataclasses.replace(base, previous=prev,
                                 previous_mask=torch.tensor([True, False, True, False]))]
    if m > 1:
        tw = torch.rand(b, m - 1, j_n, generator=gen, dtype=torch.float64) * 3
        tw3 = torch.rand(b, m - 1, 3 * j_n, generator=gen, dtype=torch.float64) * 3
        cases += [dataclasses.replace(base, temporal_weights=tw),
                  dataclasses.replace(base, previous=prev, temporal_weights=tw3)]
    for prob in cases:
        xg = x.clone().requires_grad_()
        ref = problem_loss(prob, xg)  # autograd wanted: the torch path
        with torch.no_grad():
            got = problem_loss(prob, x)
        torch.testing.assert_close(got, ref.detach(), rtol=0, atol=1e-12)


@needs_numba
def test_torch_func_transforms_keep_torch(skeleton, gen):
    """Under vmap (tensors without numpy storage) the torch path runs."""
    x = random_params(skeleton, (3, 2), gen)
    with torch.no_grad():
        got = torch.func.vmap(lambda p: forward_nograd(skeleton, p).positions)(x)
    torch.testing.assert_close(got, skeleton(x).positions, rtol=0, atol=1e-12)


@needs_numba
def test_keypoint_directions_equal_torch(dtype, make_keypoints, skeleton, gen):
    """Targets and weights from the kernel equal torch's: NaN and coincident keypoints,
    confidences with NaN and negatives, any leading dims; infinite keypoints keep torch."""
    from kinepose_torch.ik.objective import keypoint_directions

    kpts = make_keypoints(skeleton, random_params(skeleton, (2, 5), gen)).to(dtype)
    kpts[0, 1, 3] = float("nan")
    kpts[0, 3, 5] = kpts[0, 3, 4]  # a zero-length vector
    conf = torch.rand(kpts.shape[:-1], generator=gen, dtype=torch.float64).to(dtype)
    conf[0, 0, 2], conf[1, 1, 6] = float("nan"), -0.5
    t = skeleton.target_indices(list(kp.load_keypoint_format("h36m17").keypoints))
    lk, gk = t[skeleton.local_pairs], t[skeleton.global_pairs]
    tol = 1e-12 if dtype == torch.float64 else 1e-6
    for c in (None, conf):
        ref = keypoint_directions(kpts.clone().requires_grad_(), lk, gk,
                                  None if c is None else c)
        with torch.no_grad():
            got = keypoint_directions(kpts, lk, gk, c)
        for a, b in zip(got, ref, strict=True):
            assert a.dtype == dtype and a.shape == b.shape
            torch.testing.assert_close(a, b.detach(), rtol=0, atol=tol)
    bad = kpts.clone()
    bad[1, 2, 4, 0] = float("inf")  # an infinite coordinate: the torch path, as with grad
    with torch.no_grad():
        got = keypoint_directions(bad, lk, gk, conf)
    ref = keypoint_directions(bad.requires_grad_(), lk, gk, conf)
    for a, b in zip(got, ref, strict=True):
        torch.testing.assert_close(a, b.detach(), rtol=0, atol=0, equal_nan=True)
