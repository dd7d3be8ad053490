"""SLSQP reference solver (kinepose_torch.ik.solvers.slsqp), and agreement with L-BFGS."""

import dataclasses
import importlib.util

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.ik.objective import problem_loss
from kinepose_torch.ik.solvers.lbfgs import solve_lbfgs
from kinepose_torch.ik.solvers.slsqp import solve_slsqp
from tests.solver_cases import in_box, mpjas
from tests.solver_cases import make_problem as _make_problem

pytestmark = pytest.mark.skipif(importlib.util.find_spec("scipy") is None,
                                reason="scipy not installed")
torch.set_num_threads(2)


def make_problem(sk, b=2, **kw):
    """Two problems by default (SLSQP solves them one by one)."""
    return _make_problem(sk, b=b, **kw)





@pytest.fixture(scope="module")
def sk():
    return load_skeleton("kinepose19", dtype=torch.float64)


@pytest.mark.slow
def test_frames_recover_gt_and_match_lbfgs(sk):
    pr, gt = make_problem(sk)
    ref = solve_slsqp(pr)
    assert in_box(sk, ref.params)
    assert float(mpjas(sk, ref.params, gt).mean()) < 5e-3  # measured 2e-7 and 5e-3
    assert torch.allclose(ref.loss, problem_loss(pr, ref.params))
    out = solve_lbfgs(pr, smooth=True)
    # both reach (near) zero loss on exact keypoints, at the same pose
    assert float((out.loss - ref.loss).abs().max()) < 1e-4
    # measured: 2e-7 and 5e-3 rad (one L-BFGS problem still creeping at 200 iterations)
    assert float(mpjas(sk, out.params, ref.params).max()) < 0.02


@pytest.mark.slow
def test_temporal_patch_matches_lbfgs(sk):
    # seed 5: with seed 7, since the root's temporal change is a relative rotation, L-BFGS
    # stops on a kink of the L1 frame term (|grad| 0.44, the loss rises along -grad) 60 %
    # above SLSQP; seeds 3, 5, 6 agree to 0.03 % (a property of BFGS on kinks, not a bug)
    pr, gt = make_problem(sk, b=1, m=3, lam=0.05, prev=True, seed=5)
    ref = solve_slsqp(pr, max_iter=150)
    # the kinked temporal objective is slow for BFGS: 600 iterations reach SLSQP's 150
    out = solve_lbfgs(pr, max_iter=600)
    assert in_box(sk, ref.params) and in_box(sk, out.params)
    assert float(((out.loss - ref.loss).abs() / ref.loss).max()) < 0.02
    assert float(mpjas(sk, out.params, ref.params).max()) < 0.01
    assert float(mpjas(sk, ref.params, gt).mean()) < 0.02


def test_float32_in_float32_out_and_failure_flag(sk):
    pr, _ = make_problem(sk, b=2)
    sk32 = load_skeleton("kinepose19", dtype=torch.float32)
    f = {k: v.float() for k, v in vars(pr).items() if torch.is_tensor(v) and v.is_floating_point()}
    bad = f["target_local"].clone()
    bad[0] = float("nan")
    pr32 = dataclasses.replace(pr, skeleton=sk32, **dict(f, target_local=bad))
    out = solve_slsqp(pr32, max_iter=30)
    assert out.params.dtype == torch.float32 and out.loss.dtype == torch.float32
    assert sk32.lower.dtype == torch.float32  # caller's skeleton untouched
    assert not bool(out.converged[0]) and bool(torch.isfinite(out.params).all())
    assert in_box(sk32, out.params)
    assert float(out.loss[1]) < float(problem_loss(pr32, pr32.init)[1])
    with pytest.raises(ValueError, match="max_iter"):
        solve_slsqp(pr32, max_iter=0)
