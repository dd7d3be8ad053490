"""Batched projected Levenberg-Marquardt (kinepose_torch.ik.solvers.lm)."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.core.config import parse_skeleton_config
from kinepose_torch.core.rotations import geodesic_angle
from kinepose_torch.core.skeleton import Skeleton
from kinepose_torch.ik.objective import problem_loss
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.blocktri import blocktri_to_dense
from kinepose_torch.ik.solvers.lm import LMSetup, solve_lm
from kinepose_torch.keypoints.formats import load_keypoint_format

F64 = torch.float64


@pytest.fixture(scope="module")
def sk64() -> Skeleton:
    return load_skeleton("kinepose19", dtype=F64)


def _bent(sk, shape, gen, dtype=F64):
    """Random in-ROM params away from the bounds (bent knees and elbows)."""
    lo, hi = sk.lower.to(dtype), sk.upper.to(dtype)
    lo = torch.where(torch.isfinite(lo), lo, torch.full_like(lo, -1.0))
    hi = torch.where(torch.isfinite(hi), hi, torch.full_like(hi, 1.0))
    u = torch.rand(shape + (sk.num_params,), generator=gen, dtype=dtype)
    return lo + (hi - lo) * (0.2 + 0.6 * u)


def _problem(sk, gt, init, lam=0.0, nan_keypoints=(), **kw):
    targets = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
    pos = sk(gt).positions
    kp = torch.full(gt.shape[:2] + (17, 3), float("nan"), dtype=gt.dtype)
    has = targets >= 0
    kp[:, :, targets[has]] = pos[:, :, has]
    for k in nan_keypoints:
        kp[:, :, k] = float("nan")
    return build_problem(sk, kp, targets, init=init, temporal_weight=lam, **kw)


def _orient_err(sk, a, b):
    idx = sk.reoriented_joints
    return geodesic_angle(sk(a).global_rotations[..., idx, :, :],
                          sk(b).global_rotations[..., idx, :, :])


def _skew(z):
    o = torch.zeros_like(z[..., 0])
    return torch.stack([o, -z[..., 2], z[..., 1], z[..., 2], o, -z[..., 0],
                        -z[..., 1], z[..., 0], o], -1).reshape(z.shape + (3,))


def _residuals(problem, setup, x0, z):
    """Frame and temporal residuals at increments ``z (N, P)`` around ``x0 (N, P)``: root
    ``G <- exp([z]) G`` (global frame), Euler params additive."""
    sk = problem.skeleton
    l0 = sk.rest_local_rotations[0]
    rest = torch.cat([x0[:, :3], x0[:, 3:] + z[:, 3:]], -1)
    local = sk.params_to_local_rotations(rest)
    root = l0.T @ torch.linalg.matrix_exp(_skew(z[:, :3])) @ l0 @ local[:, 0]
    local = torch.cat([root[:, None], local[:, 1:]], 1)
    pos = sk.forward_kinematics(local)[1]
    pairs = setup.layout.pairs
    d = pos[:, pairs[:, 1]] - pos[:, pairs[:, 0]]
    u = d / d.norm(dim=-1, keepdim=True)
    res = [(setup.residual_weights[..., None] * (u - setup.targets)).reshape(-1)]
    if setup.temporal:
        import roma

        b, m = problem.init.shape[:2]
        ang = sk.params_to_angles(rest).reshape(b, m, -1)
        rr = root.reshape(b, m, 3, 3)  # root: the relative rotation log(L_{t+1} L_t^T)
        step = torch.cat([roma.rotmat_to_rotvec(rr[:, 1:] @ rr[:, :-1].mT),
                          ang[:, 1:, 3:] - ang[:, :-1, 3:]], -1)
        res.append((setup.step_coef.sqrt()[:, None, None] * step).reshape(-1))
        if setup.previous_angles is not None:
            lp = roma.rotvec_to_rotmat(setup.previous_angles[:, :3])
            first = torch.cat([roma.rotmat_to_rotvec(rr[:, 0] @ lp.mT),
                               ang[:, 0, 3:] - setup.previous_angles[:, 3:]], -1)
            res.append((setup.stitch_coef.sqrt()[:, None] * first).reshape(-1))
    return torch.cat(res)


def test_frame_jacobian_matches_autograd(sk64):
    gen = torch.Generator().manual_seed(0)
    gt = _bent(sk64, (3, 1), gen)
    x0 = gt + 0.2 * torch.randn(gt.shape, generator=gen, dtype=F64)
    problem = _problem(sk64, gt, x0)
    setup = LMSetup(problem)
    x0 = problem.init.reshape(3, -1)
    st = setup.evaluate(x0)
    z0 = torch.zeros_like(x0)
    jac = torch.autograd.functional.jacobian(lambda z: _residuals(problem, setup, x0, z), z0,
                                             vectorize=True)
    jac = jac.reshape(3, -1, 3, sk64.num_params)
    for i in range(3):
        torch.testing.assert_close(st.frames.jacobian_t[i].T, jac[i, :, i], rtol=1e-9, atol=1e-10)
    r = _residuals(problem, setup, x0, z0).reshape(3, -1)
    torch.testing.assert_close(st.frames.residuals.reshape(3, -1), r)
    torch.testing.assert_close(st.cost, (r * r).sum(-1))


def test_temporal_normal_equations_match_autograd(sk64):
    gen = torch.Generator().manual_seed(1)
    b, m, p = 2, 3, sk64.num_params
    gt = _bent(sk64, (b, m), gen)
    x0 = gt + 0.1 * torch.randn(gt.shape, generator=gen, dtype=F64)
    problem = _problem(sk64, gt, x0, lam=0.7, previous=_bent(sk64, (b,), gen),
                       previous_mask=torch.tensor([True, False]))
    setup = LMSetup(problem)
    assert setup.temporal
    x0 = problem.init.reshape(b * m, p)
    st = setup.evaluate(x0)
    z0 = torch.zeros_like(x0)
    r = _residuals(problem, setup, x0, z0)
    jac = torch.autograd.functional.jacobian(lambda z: _residuals(problem, setup, x0, z), z0,
                                             vectorize=True)
    jac = jac.reshape(r.shape[0], b, m * p)
    dense = blocktri_to_dense(st.hessian_diag, st.hessian_upper)
    for i in range(b):  # rows of other problems are zero in problem i's columns
        torch.testing.assert_close(dense[i], jac[:, i].T @ jac[:, i], rtol=1e-9, atol=1e-10)
        torch.testing.assert_close(st.gradient[i].reshape(-1), jac[:, i].T @ r, rtol=1e-9,
                                   atol=1e-10)
    torch.testing.assert_close(st.cost.sum(), (r * r).sum())


@pytest.mark.parametrize("dtype", [torch.float32, F64], ids=["float32", "float64"])
def test_frame_mode_recovers_ground_truth(dtype):
    sk = load_skeleton("kinepose19", dtype=dtype)
    gen = torch.Generator().manual_seed(3)
    gt = _bent(sk, (24, 1), gen, dtype)
    init = gt + 0.3 * (2 * torch.rand(gt.shape, generator=gen, dtype=dtype) - 1)
    problem = _problem(sk, gt, init)
    out = solve_lm(problem, robust=0, max_iter=50, tol=1e-10)
    assert out.params.dtype == dtype and out.params.shape == gt.shape
    err = _orient_err(sk, out.params, gt).mean((-1, -2))
    # direction-only IK is non-convex: from 0.3 rad a few % of poses settle in another
    # minimum (typically with the +-0.05 rad spine on a bound); the rest recover GT exactly
    assert err.median() < 1e-4
    assert (err < 1e-3).float().mean() >= 0.85
    assert out.converged.float().mean() >= 0.9
    assert (out.loss <= problem_loss(problem, problem.init)).all()
    assert ((out.params >= sk.lower) & (out.params <= sk.upper)).all()
    assert (out.params[..., :3].norm(dim=-1) <= math.pi + 1e-5).all()


def test_temporal_mode_recovers_ground_truth(sk64):
    gen = torch.Generator().manual_seed(4)
    a, c = _bent(sk64, (2, 1), gen), _bent(sk64, (2, 1), gen)
    t = torch.linspace(0, 1, 12, dtype=F64)[None, :, None]
    gt = a + 0.2 * (c - a) * t  # slow smooth motion
    init = gt + 0.2 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    problem = _problem(sk64, gt, init, lam=1e-4)
    out = solve_lm(problem, robust=0, max_iter=50, tol=1e-10)
    err = _orient_err(sk64, out.params, gt)
    assert err.median() < 1e-4
    assert err.mean() < 5e-3
    assert out.converged.all()
    assert (out.iterations > 0).all()


def test_bounds_respected_with_straight_limbs(sk64):
    gen = torch.Generator().manual_seed(5)
    gt = _bent(sk64, (8, 1), gen)
    straight = [i for i, n in enumerate(sk64.param_names)
                if n.split(".")[0] in ("KneeR", "KneeL", "ElbowL", "ElbowR")]
    gt[..., straight] = 0.0  # on the ROM bound
    init = gt + 0.3 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    problem = _problem(sk64, gt, init)
    out = solve_lm(problem, robust=0)
    assert ((out.params >= sk64.lower) & (out.params <= sk64.upper)).all()
    assert out.loss.median() < 1e-3
    assert (out.loss <= problem_loss(problem, problem.init) + 1e-12).all()


def test_small_chain_from_dict():
    cfg = parse_skeleton_config({
        "name": "arm3", "units": "m",
        "joints": [
            {"name": "base", "parent": None, "position": [0, 0, 0], "type": "root"},
            {"name": "elbow", "parent": "base", "position": [0, 0, 1],
             "rom": {"x": [-2.0, 2.0], "y": [-1.0, 1.0]}},
            {"name": "tip", "parent": "elbow", "position": [0, 0, 2], "type": "fixed"},
        ],
        "targets": {"base": "base", "elbow": "elbow", "tip": "tip"},
        "loss_vectors": {"local": [["base", "elbow"], ["elbow", "tip"]], "global": []},
    })
    sk = Skeleton(cfg, dtype=F64)
    gen = torch.Generator().manual_seed(6)
    gt = torch.cat([0.5 * torch.randn(5, 1, 3, generator=gen, dtype=F64),
                    torch.rand(5, 1, 2, generator=gen, dtype=F64) - 0.5], -1)
    kp = sk(gt).positions
    init = gt + 0.2 * torch.randn(gt.shape, generator=gen, dtype=F64)
    problem = build_problem(sk, kp, torch.arange(3), init=init)
    out = solve_lm(problem, robust=0)
    assert out.loss.max() < 1e-6
    pos = sk(out.params).positions
    d_out, d_gt = pos[..., 2, :] - pos[..., 1, :], kp[..., 2, :] - kp[..., 1, :]
    torch.testing.assert_close(d_out, d_gt, atol=1e-5, rtol=0)


def test_nan_keypoints_have_no_effect(sk64):
    gen = torch.Generator().manual_seed(7)
    gt = _bent(sk64, (4, 3), gen)
    init = gt + 0.2 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    for lam in (0.0, 0.3):
        problem = _problem(sk64, gt, init, lam=lam, nan_keypoints=(13, 16))  # both wrists
        assert (problem.weight_local == 0).any()
        out = solve_lm(problem, robust=0, max_iter=20)
        assert torch.isfinite(out.params).all() and torch.isfinite(out.loss).all()
        assert (out.loss < problem_loss(problem, problem.init)).all()


def test_converged_problems_stay_put_and_options(sk64):
    gen = torch.Generator().manual_seed(8)
    gt = _bent(sk64, (3, 1), gen)
    init = gt.clone()
    init[1:] += 0.2
    problem = _problem(sk64, gt, init)
    out = solve_lm(problem, robust=0)
    assert out.iterations[0] == 0 and out.converged[0]
    torch.testing.assert_close(out.params[0], gt[0], rtol=0, atol=0)
    assert (out.iterations[1:] > 0).all()
    zero = solve_lm(problem, robust=0, max_iter=0)
    torch.testing.assert_close(zero.params, problem.init)
    assert not zero.converged.any()
    with pytest.raises(ValueError, match="unknown option"):
        solve_lm(problem, dampnig=1.0)
    with pytest.raises(ValueError, match="max_iter"):
        solve_lm(problem, robust=0, max_iter=-1)
    rotated = torch.cat([torch.full((3, 1, 3), 2.0, dtype=F64), init[..., 3:]], -1)
    pr2 = _problem(sk64, gt, rotated)  # root rotvec of norm 3.46 > pi: output canonical
    out2 = solve_lm(pr2, max_iter=3, robust=0)
    assert (out2.params[..., :3].norm(dim=-1) <= math.pi + 1e-9).all()
    # the canonical vector is the same rotation: the reported loss is that of the output
    torch.testing.assert_close(out2.loss, problem_loss(pr2, out2.params), rtol=1e-9, atol=0)
    assert (out2.loss < problem_loss(pr2, pr2.init)).all()


def test_robust_rounds_recover_gt_and_respect_caps(sk64):
    """The default IRLS rounds (L1 data term, Huber temporal) keep exact fits exact."""
    gen = torch.Generator().manual_seed(3)
    gt = _bent(sk64, (12, 1), gen)
    init = gt + 0.3 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    problem = _problem(sk64, gt, init)
    plain, robust = solve_lm(problem, robust=0), solve_lm(problem)
    e_plain = _orient_err(sk64, plain.params, gt).mean((-1, -2))
    e_robust = _orient_err(sk64, robust.params, gt).mean((-1, -2))
    assert e_robust.median() < 1e-4 and e_robust.median() <= e_plain.median() + 1e-6
    assert ((robust.params >= sk64.lower) & (robust.params <= sk64.upper)).all()
    assert (robust.iterations >= plain.iterations).all()
    zero = solve_lm(problem, max_iter=0)  # no rounds either
    torch.testing.assert_close(zero.params, problem.init)
    assert (zero.iterations == 0).all()



@pytest.mark.parametrize(("frames", "patch"), [(6, 5), (11, 5), (4, 1), (1, 5)])
def test_one_frame_patches_have_huber_weights(sk64, frames, patch):
    """Regression: a last patch of one frame (T mod M == 1, M == 1) crashed the robust
    rounds with ``IndexError: median()`` on the empty in-patch differences."""
    from kinepose_torch import KinePose
    from kinepose_torch.eval.synthetic import paper_sequences
    from kinepose_torch.ik.options import FitOptions

    ds = paper_sequences(sk64, seed=1, frames=11)
    i = ds.indices(kind="bent")[0]
    res = KinePose(sk64).fit(ds.keypoints[i, :frames],
                             options=FitOptions(mode="patch", patch_size=patch))
    assert res.params.shape == (frames, sk64.num_params) and torch.isfinite(res.params).all()
    gt = ds.gt_global_rotations[i, :frames][..., sk64.reoriented_joints, :, :]
    err = geodesic_angle(res.global_rotations[..., sk64.reoriented_joints, :, :], gt)
    assert err.mean() < 0.02


def test_layout_built_once_per_skeleton_device_dtype(sk64):
    """The Jacobian structure is a per-skeleton constant: cached, not rebuilt per solve."""
    from kinepose_torch.ik.solvers.lm import LMLayout

    gen = torch.Generator().manual_seed(7)
    gt = _bent(sk64, (2, 1), gen)
    problem = _problem(sk64, gt, gt)
    lay = LMLayout.of(problem)
    assert LMLayout.of(problem) is lay and LMSetup(problem).layout is lay
    p32 = dataclasses.replace(problem, init=problem.init.float())
    assert LMLayout.of(p32) is not lay and LMLayout.of(p32).angle_select.dtype == torch.float32
    assert LMLayout.of(p32) is LMLayout.of(p32)


def _row1(v: torch.Tensor) -> torch.Tensor:
    """True in row 1 of a batch-first tensor (broadcastable to ``v``)."""
    return (torch.arange(v.shape[0]) == 1).reshape((-1,) + (1,) * (v.dim() - 1))


@pytest.mark.parametrize(("backend", "threads"), [("auto", 1), ("auto", 2), ("torch", 2)])
def test_problems_are_independent(sk64, backend, threads):
    """A problem's LM result does not depend on its batch-mates beyond float64 rounding:
    each problem has its own damping and stopping test (the fused kernels loop over
    problems), and Gauss-Newton converges quadratically on an exact fit, so a converged
    solve agrees to 1e-12 (measured 0 to 1e-15) with a different batch, a batch-mate with
    missing keypoints included, at 1 and 2 threads."""
    from kinepose_torch.ik.threads import torch_threads

    gen = torch.Generator().manual_seed(11)
    gt = _bent(sk64, (4, 1), gen)
    init = gt + 0.15 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    problem = _problem(sk64, gt, init)
    other = gt.clone()
    other[1] = _bent(sk64, (1,), gen)  # a batch-mate with other data, wrists missing
    mates = _problem(sk64, other, init, nan_keypoints=(13, 16))
    mates = dataclasses.replace(mates, **{
        k: torch.where(_row1(v), v, getattr(problem, k)) for k, v in vars(mates).items()
        if torch.is_tensor(v) and v.shape[:1] == (4,) and k != "init"})
    keep = torch.tensor([0, 2, 3])
    with torch_threads(threads):
        out = solve_lm(mates, backend=backend)
        ref = solve_lm(problem.select(keep), backend=backend)
    assert bool(out.converged[keep].all()) and bool(ref.converged.all())
    assert float(geodesic_angle(sk64(ref.params).global_rotations,
                                sk64(gt[keep]).global_rotations).max()) < 1e-9
    torch.testing.assert_close(out.params[keep], ref.params, atol=1e-12, rtol=0)
