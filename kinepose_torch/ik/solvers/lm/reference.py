"""The torch LM solver, the reference implementation (CPU and CUDA; the fused numba kernels of
:mod:`.fused` are tested equal to it): the batched loop, its step (manifold update of the
root, projected update of the rest) and the IRLS rounds. See
:mod:`kinepose_torch.ik.solvers.lm` for the objective."""

from __future__ import annotations

import torch

from ....core.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from ....core.skeleton import clamp_box
from ...objective import problem_loss
from ...options import LMOptions
from ...problem import IKProblem
from ...result import SolverResult, StopReason
from ...threads import torch_threads
from ..blocktri import blocktri_solve
from .jacobian import LMLayout, evaluate_frames
from .setup import LMSetup, LMState
from .temporal import robust_floor, root_steps

__all__ = ["solve_lm_torch"]


def solve_lm_torch(problem: IKProblem, opt: LMOptions) -> SolverResult:
    """:func:`~kinepose_torch.ik.solvers.lm.solve_lm` by torch (checked options; any
    device; with ``track_cost_history``)."""
    max_iter = opt.max_iter
    with torch_threads(opt.num_threads), torch.no_grad():
        setup = LMSetup(problem)
        x, iters, code, hist = _iterate(setup, max_iter, opt)
        history = [hist]
        base = setup.residual_weights
        eps = robust_floor(problem, opt.robust_eps, base)
        # IRLS rounds: chord^2 / chord -> the paper's L1 angles
        for _ in range(opt.robust if max_iter > 0 else 0):
            frames = evaluate_frames(problem, setup.layout, x, setup.targets, base, False)
            chord = torch.where(base > 0, frames.residuals.norm(dim=-1)
                                / base.clamp_min(1e-30), 0.0)
            setup.residual_weights = base * torch.maximum(chord, eps).rsqrt()
            if setup.temporal and opt.huber:
                setup.step_weights, setup.stitch_weights = temporal_huber_weights(setup, x,
                                                                             opt.huber)
                if setup.step_weights_prior is not None:
                    setup.step_weights = setup.step_weights * setup.step_weights_prior
            cap = min(opt.robust_iter or max_iter, max_iter)
            x, more, code, hist = _iterate(setup, cap, opt, x0=x)
            iters = iters + more
            history.append(hist)
    b, m, p_n = problem.init.shape
    params = x.reshape(b, m, p_n)
    cost_history = torch.cat(history, -1) if opt.track_cost_history else None
    if not setup.temporal:
        iters = iters.reshape(b, m).amax(-1)
        code = code.reshape(b, m).amax(-1)
        if cost_history is not None:
            cost_history = cost_history.reshape(b, m, -1).sum(1)
    return SolverResult(params=params, loss=problem_loss(problem, params), iterations=iters,
                        converged=code == int(StopReason.CONVERGED), stop_code=code,
                        cost_history=cost_history)


def _retract(layout: LMLayout, state: LMState, step: torch.Tensor, lower: torch.Tensor,
             upper: torch.Tensor) -> torch.Tensor:
    """Apply a step ``(N, P)``: manifold update of the root, projected update of the rest."""
    x = state.params
    delta = rotvec_to_rotmat(step[:, :3])
    if not layout.root_identity:
        delta = layout.root_rest.mT @ delta @ layout.root_rest
    root = rotmat_to_rotvec(delta @ state.root_rotation)
    rest = clamp_box(x[:, 3:] + step[:, 3:], lower[3:], upper[3:])
    return torch.cat([root, rest], -1)


def temporal_huber_weights(setup: LMSetup, x: torch.Tensor, huber: float):
    """Huber weights ``(B, M-1, 3J)`` (and ``(B, 3J)`` for the stitch) of the temporal
    differences: 1 for per-joint changes up to ``huber`` times the problem's median change,
    ``threshold / |change|`` above (jumps, e.g. a knee straightening, cost linearly)."""
    sk = setup.problem.skeleton
    b, m = setup.num_problems, setup.frames_per_problem
    a = sk.params_to_angles(x).reshape(b, m, -1, 3)
    nrm = (a[:, 1:] - a[:, :-1]).norm(dim=-1)  # (B, M-1, J)
    prev = setup.previous_angles
    n0 = None if prev is None else (a[:, 0] - prev.reshape(b, -1, 3)).norm(dim=-1)
    if setup.problem.root_temporal == "relative":
        lp = None if prev is None else rotvec_to_rotmat(prev[:, :3])
        phi, phi0 = root_steps(rotvec_to_rotmat(a[..., 0, :]), lp)
        nrm[..., 0] = phi.norm(dim=-1)  # the root: angle of the relative rotation
        if n0 is not None and phi0 is not None:
            n0[..., 0] = phi0.norm(dim=-1)
    pool = n0 if m == 1 and n0 is not None else nrm.reshape(b, -1)  # one-frame patch: stitch
    moving = torch.where(pool > 1e-9, pool, torch.nan)
    med = (torch.nan_to_num(moving.nanmedian(dim=-1).values, nan=1.0) if moving.shape[-1]
           else moving.new_ones(b))  # 1 if nothing moves
    thr = (huber * med).clamp_min(1e-6)[:, None, None]
    tw = (thr / nrm.clamp_min(1e-12)).clamp(max=1.0).repeat_interleave(3, -1)
    twp = None
    if n0 is not None:
        twp = (thr[:, 0] / n0.clamp_min(1e-12)).clamp(max=1.0).repeat_interleave(3, -1)
    return tw, twp


def _iterate(setup: LMSetup, max_iter: int, opt: LMOptions, x0: torch.Tensor | None = None):
    """The LM loop from ``x0`` (default the problem's init); returns ``x (nb * mp, P)``,
    iterations ``(nb,)``, :class:`StopReason` codes ``(nb,)`` and the cost history
    ``(nb, L)`` (``(nb, 0)`` unless ``opt.track_cost_history``)."""
    tol, damping = opt.tol, opt.damping
    x0 = setup.problem.init if x0 is None else x0.reshape(setup.problem.init.shape)
    nb, mp, p_n = setup.num_problems, setup.frames_per_problem, x0.shape[-1]
    dev, dt = x0.device, x0.dtype
    eps, tiny = torch.finfo(dt).eps, torch.finfo(dt).tiny
    atol = opt.atol if opt.atol is not None else 3 * setup.num_residuals * eps * eps
    lower, upper = setup.lower, setup.upper
    x_out = clamp_box(x0.reshape(-1, p_n), lower, upper).reshape(nb, mp, p_n)
    iters = torch.zeros(nb, dtype=torch.long, device=dev)
    stop = torch.full((nb,), int(StopReason.MAX_ITER), dtype=torch.long, device=dev)
    ids = torch.arange(nb, device=dev)  # working problems -> original index
    state = setup.evaluate(x_out.reshape(-1, p_n))
    mu = torch.full((nb,), damping, dtype=dt, device=dev)
    nu = torch.full_like(mu, 2.0)
    active = torch.ones(nb, dtype=torch.bool, device=dev)
    conv = torch.zeros_like(active)
    damped = torch.zeros_like(active)  # stopped: damping above opt.max_damping
    it = torch.zeros_like(iters)
    track = opt.track_cost_history
    cost = state.cost.clone()  # per original problem (for the history)
    history = [cost.clone()] if track else []

    def flush(sel: torch.Tensor) -> None:  # write working problems `sel` to the outputs
        x_out[ids[sel]] = state.params.reshape(-1, mp, p_n)[sel]
        iters[ids[sel]] = it[sel]
        stop[ids[sel]] = torch.where(conv[sel], int(StopReason.CONVERGED), torch.where(
            damped[sel], int(StopReason.MAX_DAMPING), int(StopReason.MAX_ITER)))

    for _ in range(max_iter):
        xb, g, dmat = state.params.reshape(-1, mp, p_n), state.gradient, state.hessian_diag
        free = (~(((xb <= lower) & (g > 0)) | ((xb >= upper) & (g < 0)))).to(dt)  # active set
        dg = dmat.diagonal(dim1=-2, dim2=-1)
        scale = dg + opt.diag_floor * dg.mean((-1, -2), keepdim=True).clamp_min(eps)
        if bool(free.all()):  # no variable on a bound: skip the masking
            a_mat, u_mat, rhs = dmat.clone(), state.hessian_upper, g
        else:
            a_mat = dmat * (free[..., :, None] * free[..., None, :])
            u_mat = state.hessian_upper * (free[:, :-1, :, None] * free[:, 1:, None, :])
            rhs = g * free
        a_mat.diagonal(dim1=-2, dim2=-1).add_(mu[:, None, None] * scale * free + (1 - free))
        step = -blocktri_solve(a_mat, u_mat, rhs)
        pred = (-(g * step) + mu[:, None, None] * scale * step * step).sum((-1, -2))
        done = active & (pred <= tol * state.cost + atol)
        conv |= done
        active &= ~done
        n_act = int(active.sum())
        if n_act == 0:
            break
        if opt.compact and n_act <= active.shape[0] // 2:
            flush(~active)
            keep = active.nonzero()[:, 0]
            state = state.select(keep, mp)
            step = step.index_select(0, keep)
            pred, mu, nu, it, conv, damped, ids = (t.index_select(0, keep) for t in
                                                   (pred, mu, nu, it, conv, damped, ids))
            setup = setup.select(keep)
            active = torch.ones(n_act, dtype=torch.bool, device=dev)
        step = torch.where(active[:, None, None], step, torch.zeros_like(step))
        new = setup.evaluate(_retract(setup.layout, state, step.reshape(-1, p_n), lower, upper))
        gain = state.cost - new.cost
        accept = active & (gain > opt.min_accept * pred) & (gain > 0)
        rho = gain / pred.clamp_min(tiny)
        mu = torch.where(accept, mu * torch.clamp(1 - (2 * rho - 1) ** 3, min=1 / 3),
                         torch.where(active, mu * nu, mu)).clamp_min(1e-15)
        nu = torch.where(accept, torch.full_like(nu, 2.0), torch.where(active, nu * 2, nu))
        it += active.long()
        state = state.merge(new, accept, mp)
        if track:
            cost[ids] = state.cost
            history.append(cost.clone())
        damped |= active & (mu > opt.max_damping)
        active &= ~damped
    flush(torch.ones_like(active))
    hist = torch.stack(history, -1) if track else x_out.new_zeros(nb, 0)
    return x_out.reshape(-1, p_n), iters, stop, hist
