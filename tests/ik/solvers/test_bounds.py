"""Sigmoid ROM reparameterisation (kinepose_torch.ik.solvers.bounds)."""

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.ik.objective import problem_loss
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.bounds import box_penalty, box_to_sigmoid, sigmoid_to_box, widen_box

LO = torch.tensor([-float("inf"), -2.0, 0.0, -0.05])
HI = torch.tensor([float("inf"), 1.0, 2.4, 0.05])


def test_round_trip_and_box():
    x = torch.tensor([[3.0, -1.5, 0.7, 0.01], [-7.0, 0.9, 2.3, -0.04]], dtype=torch.float64)
    u = box_to_sigmoid(x, LO, HI)
    assert torch.allclose(sigmoid_to_box(u, LO, HI), x, atol=1e-12)
    big = sigmoid_to_box(torch.full((4,), 1e4, dtype=torch.float64), LO, HI)
    assert bool((big[1:] <= HI[1:]).all()) and big[0] == 1e4  # root: identity


def test_unit_slope_at_centre():
    u = torch.zeros(4, dtype=torch.float64, requires_grad=True)
    (g,) = torch.autograd.grad(sigmoid_to_box(u, LO, HI).sum(), u)
    assert torch.allclose(g, torch.ones(4, dtype=torch.float64))


def test_widen_box_and_penalty():
    lo, hi = widen_box(LO, HI, 0.5)
    assert torch.allclose(lo[1:], torch.tensor([-3.5, -1.2, -0.1]))
    assert torch.allclose(hi[1:], torch.tensor([2.5, 3.6, 0.1]))
    assert torch.isinf(lo[0]) and torch.isinf(hi[0])
    with pytest.raises(ValueError, match="margin"):
        widen_box(LO, HI, -0.1)
    c, e = box_penalty(torch.tensor([5.0, 2.0, -1.0, 0.0]), LO, HI)
    assert torch.allclose(c, torch.tensor([5.0, 1.0, 0.0, 0.0]))
    assert torch.isclose(e, torch.tensor(2.0))


def test_gradients_finite_at_bounds_and_identity():
    sk = load_skeleton("kinepose19", dtype=torch.float64)
    lo, hi = widen_box(sk.lower, sk.upper, 1.0)
    for params in (sk.rest_params((1, 1)),  # identity rotations, straight knees = a bound
                   sk.clamp_params(torch.full((1, 1, sk.num_params), 9.0, dtype=torch.float64)),
                   sk.clamp_params(torch.full((1, 1, sk.num_params), -9.0, dtype=torch.float64))):
        kp = torch.randn(1, 1, 17, 3, generator=torch.Generator().manual_seed(0),
                         dtype=torch.float64)
        from kinepose_torch.keypoints.formats import load_keypoint_format
        t = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
        pr = build_problem(sk, kp, t, init=params)
        u = box_to_sigmoid(params, lo, hi).requires_grad_(True)
        x, excess = box_penalty(sigmoid_to_box(u, lo, hi), sk.lower, sk.upper)
        (g,) = torch.autograd.grad(problem_loss(pr, x).sum() + excess.sum(), u)
        assert bool(torch.isfinite(g).all())
        # with the margin the straight-knee bound keeps a usable gradient factor
        dxdu = torch.autograd.functional.jacobian(
            lambda v: sigmoid_to_box(v, lo, hi), u.detach()[0, 0]).diagonal()
        knee = sk.param_names.index("KneeR.y")
        if params[0, 0, knee] == 0:
            assert dxdu[knee] > 0.5
