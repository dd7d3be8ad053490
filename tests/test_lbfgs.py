"""Batched (L-)BFGS solver on sigmoid ROM boxes (kinepose_torch.ik.solvers.lbfgs)."""

import dataclasses

import pytest
import torch

from kinepose_torch import Skeleton, load_skeleton, parse_skeleton_config
from kinepose_torch.ik.problem import build_problem, problem_loss
from kinepose_torch.ik.solvers.lbfgs import solve_lbfgs, take_problems
from tests.solver_cases import in_box, make_problem, mpjas

torch.set_num_threads(2)





@pytest.fixture(scope="module")
def sk():
    return load_skeleton("kinepose19", dtype=torch.float64)


@pytest.fixture(scope="module")
def frames(sk):
    return make_problem(sk)


def test_smooth_recovers_ground_truth(sk, frames):
    pr, gt = frames
    out = solve_lbfgs(pr, smooth=True)
    # measured: 1e-8 .. 2e-3 rad (one problem still creeping at 200 iterations)
    assert float(mpjas(sk, out.params, gt).mean()) < 5e-3
    assert float(out.loss.max()) < 1e-4
    assert in_box(sk, out.params)
    assert torch.allclose(out.loss, problem_loss(pr, out.params))
    assert out.iterations.shape == (3,) and out.converged.dtype == torch.bool


def test_default_improves_and_stays_in_box(sk, frames):
    pr, gt = frames
    out = solve_lbfgs(pr)
    start = problem_loss(pr, pr.init)
    assert bool((out.loss < 0.05 * start).all())
    assert float(mpjas(sk, out.params, gt).mean()) < 0.03  # measured 0.015
    assert in_box(sk, out.params)


def test_straight_limbs_reach_the_bound(sk):
    pr, gt = make_problem(sk, b=2, seed=3, straight=True)
    out = solve_lbfgs(pr, smooth=True)
    assert in_box(sk, out.params)
    knees = [sk.param_names.index(n) for n in ("KneeR.y", "KneeL.y")]
    assert float(out.params[..., knees].abs().max()) < 0.02
    assert float(out.loss.max()) < 1e-3


def test_temporal_patch(sk):
    pr, gt = make_problem(sk, b=2, m=3, lam=0.05, prev=True, seed=7)
    out = solve_lbfgs(pr, max_iter=150)
    assert out.params.shape == (2, 3, sk.num_params)
    assert in_box(sk, out.params)
    assert bool((out.loss < 0.2 * problem_loss(pr, pr.init)).all())
    assert float(mpjas(sk, out.params, gt).mean()) < 0.02  # measured 0.004


def test_lbfgs_memory_and_torch_backend(sk, frames):
    pr, _ = frames
    start = problem_loss(pr, pr.init)
    for kw in ({"history": 10}, {"backend": "torch"}):
        st = {}
        out = solve_lbfgs(pr, max_iter=60, stats=st, **kw)
        assert in_box(sk, out.params) and st["evaluations"] > 0
        assert bool((out.loss < 0.5 * start).all())
    with pytest.raises(ValueError, match="backend"):
        solve_lbfgs(pr, backend="scipy")


def test_problems_are_independent(sk, frames):
    pr, _ = frames
    bad = pr.target_local.clone()
    bad[1] = float("nan")
    out = solve_lbfgs(dataclasses.replace(pr, target_local=bad), max_iter=40)
    ref = solve_lbfgs(take_problems(pr, torch.tensor([0, 2])), max_iter=40)
    assert not bool(out.converged[1]) and bool(torch.isfinite(out.params).all())
    assert torch.allclose(out.params[[0, 2]], ref.params, atol=1e-10)
    assert in_box(sk, out.params)


def test_float32(frames):
    pr, gt = frames
    sk32 = load_skeleton("kinepose19", dtype=torch.float32)
    f = {k: v.float() for k, v in vars(pr).items() if torch.is_tensor(v) and v.is_floating_point()}
    pr32 = dataclasses.replace(pr, skeleton=sk32, **f)
    out = solve_lbfgs(pr32, smooth=True, max_iter=150)
    assert out.params.dtype == torch.float32 and in_box(sk32, out.params)
    assert float(mpjas(sk32, out.params, gt.float()).mean()) < 0.02


def test_tiny_chain_from_dict():
    cfg = parse_skeleton_config({
        "name": "arm", "joints": [
            {"name": "base", "parent": None, "position": [0, 0, 0], "type": "root"},
            {"name": "elbow", "parent": "base", "position": [0, 0, 1],
             "rom": {"x": [0.0, 2.0], "y": [-0.5, 0.5]}},
            {"name": "tip", "parent": "elbow", "position": [0, 0, 2], "type": "fixed"}],
        "targets": {"base": "a", "elbow": "b", "tip": "c"},
        "loss_vectors": {"local": [["base", "elbow"], ["elbow", "tip"]],
                         "global": [["base", "tip"]]}})
    sk = Skeleton(cfg, dtype=torch.float64)
    gt = torch.tensor([[[0.3, -0.2, 0.1, 0.9, 0.2]]], dtype=torch.float64)
    kp = sk(gt).positions  # keypoints a, b, c = the joints
    pr = build_problem(sk, kp, torch.arange(3), init=sk.rest_params((1, 1)) + 0.3)
    out = solve_lbfgs(pr, smooth=True)
    assert float(out.loss[0]) < 1e-5 and in_box(sk, out.params)
    assert torch.allclose(sk(out.params).positions, kp, atol=1e-3)
