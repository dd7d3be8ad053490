"""Batched (L-)BFGS solver on sigmoid ROM boxes (kinepose_torch.ik.solvers.lbfgs)."""

import dataclasses

import pytest
import torch

from kinepose_torch import Skeleton, load_skeleton
from kinepose_torch.core.config import parse_skeleton_config
from kinepose_torch.ik.objective import (
    frame_losses,
    least_squares_cost,
    least_squares_residuals,
    problem_loss,
)
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.lbfgs import _Objective, solve_lbfgs
from kinepose_torch.ik.solvers.lbfgs_smooth import BlockPreconditioner
from kinepose_torch.ik.solvers.slsqp import solve_slsqp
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
    out = solve_lbfgs(pr, smooth=True, smooth_iter=0, precondition="none")
    # measured: 1e-3 .. 4e-3 rad (still creeping at 200 iterations)
    assert float(mpjas(sk, out.params, gt).mean()) < 5e-3
    assert float(out.loss.max()) < 1e-4
    assert in_box(sk, out.params)
    assert torch.allclose(out.loss, problem_loss(pr, out.params))
    assert out.iterations.shape == (3,) and out.converged.dtype == torch.bool


@pytest.mark.slow
def test_default_improves_and_stays_in_box(sk, frames):
    pr, gt = frames
    out = solve_lbfgs(pr)
    start = problem_loss(pr, pr.init)
    assert bool((out.loss < 0.05 * start).all())
    assert float(mpjas(sk, out.params, gt).mean()) < 0.03  # measured 0.020
    assert in_box(sk, out.params)


def test_straight_limbs_reach_the_bound(sk):
    pr, gt = make_problem(sk, b=2, seed=3, straight=True)
    out = solve_lbfgs(pr, smooth=True)
    assert in_box(sk, out.params)
    knees = [sk.param_names.index(n) for n in ("KneeR.y", "KneeL.y")]
    assert float(out.params[..., knees].abs().max()) < 0.02
    assert float(out.loss.max()) < 1e-3


@pytest.mark.slow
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
    for kw in ({"history": 10}, {"optimizer": "torch.optim"}):
        st = {}
        out = solve_lbfgs(pr, max_iter=60, stats=st, **kw)
        assert in_box(sk, out.params) and st["evaluations"] > 0
        assert bool((out.loss < 0.5 * start).all())
    with pytest.raises(ValueError, match="optimizer"):
        solve_lbfgs(pr, optimizer="scipy")


@pytest.mark.parametrize("threads", [1, 2])
def test_problems_are_independent(sk, threads):
    """What the batched L-BFGS promises about batch-mates.

    Every problem has its own history, line search and stopping test, and a failing
    problem fails alone. The one coupling left is floating-point rounding: torch's CPU
    kernels run a vectorised loop and a scalar remainder, which round transcendental
    functions (the sigmoid of the box map) differently, so a problem's objective and
    gradient can move by an ulp when its place in the batch changes. A solve that has not
    converged can amplify that along its path (measured: 2.5e-5 after 40 iterations on an
    AMD EPYC CPU), so results are compared where the solve converged to the exact fit.
    """
    from kinepose_torch.ik.threads import torch_threads

    pr, gt = make_problem(sk, b=3, noise=0.02, seed=2)
    bad = pr.target_local.clone()
    bad[1] = float("nan")
    mates = dataclasses.replace(pr, target_local=bad)
    keep = torch.tensor([0, 2])
    alone = pr.select(keep)
    with torch_threads(threads):
        # evaluations: equal to float64 rounding whatever the batch
        obj_all, obj_sub = _Objective(mates, 1.0, False, 1.0), _Objective(alone, 1.0, False, 1.0)
        u = obj_all.to_u(sk.clamp_params(pr.init))
        f_all, g_all = obj_all(u)
        f_sub, g_sub = obj_sub(u[keep])
        torch.testing.assert_close(f_all[keep], f_sub, rtol=1e-13, atol=1e-15)
        torch.testing.assert_close(g_all[keep], g_sub, rtol=1e-12, atol=1e-14)
        out = solve_lbfgs(mates)
        ref = solve_lbfgs(alone)
    assert out.stop_reason[1] == "failed" and bool(torch.isfinite(out.params).all())
    assert out.stop_reason[0] == "converged" and ref.stop_reason == ["converged"] * 2
    assert bool(out.converged[keep].all())
    # converged to the exact fit in both batches (measured: 1e-8 rad from the truth, and
    # 0 to 1e-15 apart): agreement to the solver's tolerance
    assert float(mpjas(sk, ref.params, gt[keep]).max()) < 1e-6
    assert torch.allclose(out.params[keep], ref.params, atol=1e-7, rtol=0)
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


def test_new_options_are_validated(frames):
    pr, _ = frames
    for bad in ({"precondition": "gn"}, {"precondition": True}, {"dense_max": -1},
                {"smooth_iter": -1}, {"smooth_iter": 1.5}, {"precondition_damping": 0.0},
                {"atol": -1e-3}):
        with pytest.raises(ValueError, match="LBFGSOptions." + next(iter(bad))):
            solve_lbfgs(pr, **bad)


def test_smooth_residuals_are_the_least_squares_cost(sk):
    pr, gt = make_problem(sk, b=2, m=4, lam=0.3, prev=True, seed=11)
    frame, temporal, offset = least_squares_residuals(pr, pr.init)
    assert frame.shape[:2] == (2, 4) and temporal.shape[:2] == (2, 4) and offset == -1
    total = frame.pow(2).sum((1, 2)) + temporal.pow(2).sum((1, 2))
    assert torch.allclose(least_squares_cost(pr, pr.init), total)
    # chordal frame term: 2 - 2 cos(angle) of the paper's angles, at any point
    ang = frame_losses(pr, pr.init, squared=True).mean(-1)
    assert torch.allclose(frame.pow(2).sum((1, 2)), ang, rtol=0.05)
    # exact keypoints: no frame residual at the ground truth
    assert float(least_squares_residuals(pr, gt)[0].abs().max()) < 1e-10
    # forward differences see a frame-to-frame zig-zag (a central difference would not)
    still = pr.init[:, :1].expand(2, 4, -1).clone()
    zig = still.clone()
    zig[:, 1::2, 6] += 0.2  # KneeR.y
    t0, t1 = least_squares_residuals(pr, still)[1], least_squares_residuals(pr, zig)[1]
    assert float(t1[:, 1:].abs().sum()) > 0.1 + float(t0[:, 1:].abs().sum())


@pytest.mark.slow
def test_preconditioner_blocks_are_gauss_newton_blocks(sk):
    # temporal, stitched to a previous frame for one problem only: the colouring must
    # attribute every residual to the right frame
    pr, _ = make_problem(sk, b=2, m=5, lam=0.5, prev=True, seed=2)
    pr = dataclasses.replace(pr, previous_mask=torch.tensor([True, False]))
    obj = _Objective(pr, 1.0, False, 1.0, least_squares=True)
    u = obj.to_u(pr.init)
    pre = BlockPreconditioner(obj.residuals, u, 5, sk.num_params, damping=1e-8)
    p = sk.num_params
    for b in range(2):
        one = _Objective(pr.select(torch.tensor([b])), 1.0, False, 1.0, least_squares=True)

        def flat(x, one=one):
            f, t, _ = one.residuals(x[None])
            return torch.cat([f.flatten(), t.flatten()])

        jac = torch.autograd.functional.jacobian(flat, u[b], strategy="forward-mode",
                                                 vectorize=True)  # (R, n): n JVPs, R > n
        gn = 2 * jac.T @ jac
        blocks = pre.chol[b] @ pre.chol[b].mT
        for f in range(5):
            ref = gn[f * p:(f + 1) * p, f * p:(f + 1) * p]
            assert torch.allclose(blocks[f], ref, atol=1e-6 * float(ref.abs().max()) + 1e-12)


@pytest.mark.slow
def test_dense_and_limited_memory_paths(sk):
    pr, gt = make_problem(sk, b=2, m=3, lam=0.05, prev=True, seed=7)
    start = problem_loss(pr, pr.init)
    for kw in ({"dense_max": 10}, {"smooth_iter": 20}):
        out = solve_lbfgs(pr, max_iter=150, **kw)
        assert in_box(sk, out.params), kw
        assert bool((out.loss < 0.2 * start).all()), kw
        assert float(mpjas(sk, out.params, gt).mean()) < 0.03, kw
    out = solve_lbfgs(pr, max_iter=20, dense_max=10, precondition="all")  # H0 in L-BFGS
    assert in_box(sk, out.params) and bool((out.loss < 0.5 * start).all())


@pytest.mark.slow
def test_frames_close_to_slsqp(sk):
    """The default (smooth phase, preconditioned dense BFGS) against the SciPy reference on
    the same one-frame problems: the paper's objective within 10 % (plus 1e-6 rad)."""
    pr, gt = make_problem(sk, b=2, seed=4)
    out = solve_lbfgs(pr)
    ref = solve_slsqp(pr)
    assert bool((out.loss <= 1.1 * ref.loss + 1e-6).all())
    assert float(mpjas(sk, out.params, gt).mean()) <= 1.1 * float(
        mpjas(sk, ref.params, gt).mean()) + 1e-4
