"""The fused numba LM (``backend="numba"``) against the torch reference (``backend="torch"``):
same schedule, float64, to ~1e-10 (frame mode, temporal, stitching, robust rounds, general
Euler orders, rotated rest frames, shared DOF groups, missing keypoints)."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.core.config import parse_skeleton_config
from kinepose_torch.core.skeleton import Skeleton
from kinepose_torch.ik.options import FitOptions, LMOptions
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.blocktri import blocktri_solve
from kinepose_torch.ik.solvers.lm import lm_backend, solve_lm
from kinepose_torch.kernels import numba_available
from kinepose_torch.keypoints.formats import load_keypoint_format

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")
F64 = torch.float64


@pytest.fixture(scope="module")
def sk64() -> Skeleton:
    return load_skeleton("kinepose19", dtype=F64)


def _bent(sk, shape, gen):
    lo = torch.where(torch.isfinite(sk.lower), sk.lower, torch.full_like(sk.lower, -1.0))
    hi = torch.where(torch.isfinite(sk.upper), sk.upper, torch.full_like(sk.upper, 1.0))
    u = torch.rand(shape + (sk.num_params,), generator=gen, dtype=F64)
    return lo + (hi - lo) * (0.2 + 0.6 * u)


def _problem(sk, gt, init, lam=0.0, nan=(), noise=0.0, gen=None, **kw):
    targets = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
    pos = sk(gt).positions
    kp = torch.full(gt.shape[:2] + (17, 3), float("nan"), dtype=gt.dtype)
    kp[:, :, targets[targets >= 0]] = pos[:, :, targets >= 0]
    if noise:
        kp = kp + noise * torch.randn(kp.shape, generator=gen, dtype=kp.dtype)
    for b, t, k in nan:
        kp[b, t, k] = float("nan")
    return build_problem(sk, kp, targets, init=init, temporal_weight=lam, **kw)


def _same(problem, **opts):
    """Both root temporal terms (relative rotations, the default; rotation-vector
    differences): fused == torch. Returns the default's pair."""
    out = None
    for root in ("vector", "relative"):
        problem = dataclasses.replace(problem, root_temporal=root)
        ref = solve_lm(problem, backend="torch", **opts)
        fus = solve_lm(problem, backend="numba", **opts)
        torch.testing.assert_close(fus.params, ref.params, rtol=0, atol=1e-9)
        torch.testing.assert_close(fus.loss, ref.loss, rtol=0, atol=1e-10)
        out = (ref, fus)
    assert out is not None
    return out


def test_frame_mode_matches_reference(sk64):
    gen = torch.Generator().manual_seed(0)
    gt = _bent(sk64, (6, 1), gen)
    init = gt + 0.3 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    problem = _problem(sk64, gt, init, noise=0.01, gen=gen, nan=[(1, 0, 13), (2, 0, 3)])
    _same(problem)  # the default schedule: least squares + 3 robust rounds
    _same(problem, robust=0, max_iter=7)


@pytest.mark.slow
def test_temporal_and_stitched_match_reference(sk64):
    gen = torch.Generator().manual_seed(1)
    gt = _bent(sk64, (3, 1), gen) + 0.05 * torch.arange(6, dtype=F64)[None, :, None]
    gt = sk64.clamp_params(gt)
    init = gt + 0.2 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    prev = init[:, 0] + 0.05
    problem = _problem(sk64, gt, init, lam=torch.tensor([0.3, 0.05, 1.0], dtype=F64),
                       noise=0.01, gen=gen, nan=[(0, 2, 16)], previous=prev,
                       previous_mask=torch.tensor([True, False, True]))
    ref, fus = _same(problem)
    assert torch.equal(ref.iterations, fus.iterations)
    assert torch.equal(ref.converged, fus.converged)
    _same(problem, huber=0.0, robust_iter=None, max_iter=12)
    problem = dataclasses.replace(  # per step and joint, per vector
        problem, temporal_weights=0.5 + torch.rand(3, 5, sk64.num_joints, generator=gen,
                                                   dtype=F64),
        robust_eps=0.02 * torch.rand(3, 19, generator=gen, dtype=F64))
    _same(problem)
    _same(problem, huber=0.0)
    one = _problem(sk64, gt[:, :1], init[:, :1], lam=0.5, previous=prev)  # stitch only
    _same(one)


def test_soft_rom_and_root_near_pi_match_reference(sk64):
    """Soft ROMs (frame and temporal) and a root whose rotation vector crosses pi (the
    relative root term's reason to be): fused == torch."""
    gen = torch.Generator().manual_seed(7)
    gt = _bent(sk64, (2, 1), gen) + 0.05 * torch.arange(6, dtype=F64)[None, :, None]
    gt = sk64.clamp_params(gt)
    axis = torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    gt[..., :3] = axis * (math.pi - 0.15 + 0.06 * torch.arange(6, dtype=F64))[None, :, None]
    gt[..., :3] = torch.where(gt[..., :3].norm(dim=-1, keepdim=True) > math.pi,
                              gt[..., :3] - 2 * math.pi * axis, gt[..., :3])  # wrapped
    wide = gt.clone()
    wide[..., 3:] = wide[..., 3:] * 1.6  # some DOFs past their ROM: the soft term is active
    init = gt + 0.1 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    problem = _problem(sk64, wide, init, lam=0.4, noise=0.005, gen=gen)
    problem = dataclasses.replace(problem, soft_rom=0.2)
    _same(problem)
    frames = _problem(sk64, wide, init)
    frames = dataclasses.replace(frames, soft_rom=0.5)
    _same(frames)
    _same(frames, robust=0)


def _odd_chain() -> Skeleton:
    """Rotated rest frames, intrinsic and non-xyz orders, a shared DOF group."""
    c, s = math.cos(0.4), math.sin(0.4)
    cfg = parse_skeleton_config({
        "name": "odd", "units": "m",
        "joints": [
            {"name": "base", "parent": None, "position": [0, 0, 0], "type": "root",
             "axes": [[c, s, 0], [-s, c, 0], [0, 0, 1]]},
            {"name": "a", "parent": "base", "position": [0.1, 0, 1], "euler": "ZYX",
             "rom": {"x": [-1.0, 1.0], "y": [-0.5, 1.2], "z": [-2.0, 2.0]}},
            {"name": "b", "parent": "a", "position": [0.1, 0.2, 2], "euler": "yzx",
             "dof_group": "g", "rom": {"x": [-1.0, 1.0], "z": [0.0, 2.0]},
             "axes": [[1, 0, 0], [0, 0, -1], [0, 1, 0]]},
            {"name": "c", "parent": "b", "position": [0.0, 0.5, 2.8], "dof_group": "g",
             "euler": "yzx", "rom": {"x": [-1.0, 1.0], "z": [0.0, 2.0]}},
            {"name": "tip", "parent": "c", "position": [0.3, 0.5, 3.5], "type": "fixed"},
            {"name": "side", "parent": "base", "position": [0.8, 0, 0.2], "euler": "XZY",
             "rom": {"y": [-1.0, 1.0], "z": [-0.3, 0.3]}},
            {"name": "sidetip", "parent": "side", "position": [1.5, 0.3, 0.2], "type": "fixed"},
        ],
        "targets": {n: n for n in ("base", "a", "b", "c", "tip", "side", "sidetip")},
        "loss_vectors": {"local": [["base", "a"], ["a", "b"], ["b", "c"], ["c", "tip"],
                                   ["base", "side"], ["side", "sidetip"]],
                         "global": [["base", "tip"], ["a", "c"]]},
    })
    return Skeleton(cfg, dtype=F64)


def test_general_chain_matches_reference():
    sk = _odd_chain()
    gen = torch.Generator().manual_seed(2)
    lo = torch.where(torch.isfinite(sk.lower), sk.lower, torch.full_like(sk.lower, -1.0))
    hi = torch.where(torch.isfinite(sk.upper), sk.upper, torch.full_like(sk.upper, 1.0))
    gt = lo + (hi - lo) * torch.rand(2, 5, sk.num_params, generator=gen, dtype=F64)
    kp = sk(gt).positions + 0.02 * torch.randn(2, 5, sk.num_joints, 3, generator=gen,
                                               dtype=F64)
    init = sk.clamp_params(gt + 0.3 * torch.randn(gt.shape, generator=gen, dtype=F64))
    for lam in (0.0, 0.2):
        problem = build_problem(sk, kp, torch.arange(sk.num_joints), init=init,
                                temporal_weight=lam)
        _same(problem)


def test_float32_input_and_backend_option(sk64):
    gen = torch.Generator().manual_seed(3)
    gt = _bent(sk64, (2, 4), gen)
    init = gt + 0.2 * (2 * torch.rand(gt.shape, generator=gen, dtype=F64) - 1)
    sk32 = load_skeleton("kinepose19", dtype=torch.float32)
    problem = _problem(sk32, gt.float(), init.float(), lam=0.2)
    assert lm_backend(problem) == "numba"
    out = solve_lm(problem)
    assert out.params.dtype == torch.float32 and out.params.shape == (2, 4, sk64.num_params)
    ref = solve_lm(problem, backend="torch")
    assert float((out.params - ref.params).abs().max()) < 1e-3
    with pytest.raises(ValueError, match="backend"):
        solve_lm(problem, backend="cuda")
    with pytest.raises(ValueError, match="unknown option"):
        solve_lm(problem, backend="numba", dampnig=1.0)


def test_thomas_solve_matches_cyclic_reduction():
    from kinepose_torch.kernels.lm_loop import blocktri_thomas

    gen = torch.Generator().manual_seed(4)
    m, p = 9, 7
    g = torch.randn(m, p, p, generator=gen, dtype=F64)
    d = g @ g.mT + 3 * p * torch.eye(p, dtype=F64)
    ud = torch.zeros(m - 1, p, dtype=F64)
    ud[:, 3:] = -torch.rand(m - 1, p - 3, generator=gen, dtype=F64)
    ur = -0.5 * torch.rand(m - 1, 3, 3, generator=gen, dtype=F64)
    upper = torch.diag_embed(ud)
    upper[:, :3, :3] = ur
    rhs = torch.randn(m, p, generator=gen, dtype=F64)
    ref = blocktri_solve(d, upper, rhs)
    a, b = d.numpy().copy(), rhs.numpy().copy()
    ws = [torch.zeros(p, dtype=F64).numpy() for _ in range(2)]
    assert blocktri_thomas(a, ud.numpy(), ur.numpy(), b, ws[0], ws[1])
    torch.testing.assert_close(torch.from_numpy(b), ref, rtol=0, atol=1e-12)
    bad = d.numpy().copy()
    bad[4] = -bad[4]
    assert not blocktri_thomas(bad, ud.numpy(), ur.numpy(), rhs.numpy().copy(), ws[0],
                               ws[1])
    nan = d.numpy().copy()
    nan[0, 1, 1] = float("nan")
    assert not blocktri_thomas(nan, ud.numpy(), ur.numpy(), rhs.numpy().copy(), ws[0], ws[1])


def test_one_block_is_a_cholesky_solve():
    """One block (a one-frame problem) is solved without its inverse, to the same answer."""
    from kinepose_torch.kernels.lm_loop import blocktri_thomas, spd_solve

    gen = torch.Generator().manual_seed(6)
    p = 28
    g = torch.randn(p, p, generator=gen, dtype=F64)
    d = (g @ g.mT + p * torch.eye(p, dtype=F64))[None]
    rhs = torch.randn(1, p, generator=gen, dtype=F64)
    want = torch.linalg.solve(d[0], rhs[0])
    a, b = d.numpy().copy(), rhs.numpy().copy()
    ws = [torch.zeros(p, dtype=F64).numpy() for _ in range(2)]
    empty_u, empty_r = torch.zeros(0, p, dtype=F64).numpy(), torch.zeros(0, 3, 3).double().numpy()
    assert blocktri_thomas(a, empty_u, empty_r, b, ws[0], ws[1])
    torch.testing.assert_close(torch.from_numpy(b[0]), want, rtol=0, atol=1e-12)
    bad = -d[0].numpy().copy()
    assert not spd_solve(bad, rhs[0].numpy().copy(), p)
    nan = d[0].numpy().copy()
    nan[3, 3] = float("nan")
    assert not spd_solve(nan, rhs[0].numpy().copy(), p)


def test_warm_chain_is_the_1b_loop(sk64):
    import kinepose_torch as kp

    gen = torch.Generator().manual_seed(5)
    gt = sk64.clamp_params(_bent(sk64, (2, 1), gen) + 0.03 * torch.arange(
        5, dtype=F64)[None, :, None])
    targets = sk64.target_indices(list(load_keypoint_format("h36m17").keypoints))
    kpts = torch.full(gt.shape[:2] + (17, 3), float("nan"), dtype=F64)
    kpts[:, :, targets[targets >= 0]] = sk64(gt).positions[:, :, targets >= 0]
    model = kp.KinePose(sk64)
    warm = FitOptions(mode="frame", warm_start=True)
    loop = model.fit(kpts, options=warm, solver_options=LMOptions(backend="torch"))
    chain = model.fit(kpts, options=warm)
    torch.testing.assert_close(chain.params, loop.params, rtol=0, atol=1e-8)
