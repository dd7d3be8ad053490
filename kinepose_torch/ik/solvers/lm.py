"""Batched, bound-projected Gauss-Newton / Levenberg-Marquardt IK (the fast solver).

Least-squares counterpart of the paper's objective (Eq. 6-10). Per frame and loss vector
``v`` (local group, Eq. 6, and global group, Eq. 7, each normalised by its own weight sum):

    r_v = sqrt(w_v / (M_f * sum_group w)) * (u_v - t_v),   u_v = d_v / |d_v|

with ``d_v`` the chain vector, ``t_v`` the unit target; ``|u - t|^2 = 2 - 2 cos(angle)`` is
the chordal counterpart of the angle, ``M_f`` the number of frames of the problem (the mean
over frames of Eq. 10). Temporal residuals (Eq. 8, forward differences so that the normal
equations are block-tridiagonal), on the per-joint angles of
:meth:`~kinepose_torch.core.skeleton.Skeleton.params_to_angles`:

    r_m = sqrt(lambda / M') * (angles[m+1] - angles[m]),   m = 0 .. M-2

for the Euler angles, and ``sqrt(lambda / M') * log(L_{m+1} L_m^T)`` for the root (its
relative rotation, :func:`root_steps`: no jump where a rotation vector wraps at pi),
plus ``sqrt(lambda / M') * (angles[0] - angles(previous))`` where a previous frame is given
(patch stitching); ``M'`` is the number of differences. The cost is the sum of squares.

Each iteration: analytic geometric Jacobian from one FK pass (no autograd), normal equations
``J^T J`` (``(N, P, P)`` per frame, block-tridiagonal over frames when temporal), damped by
``mu * (diag(J^T J) + floor)``, solved in one batch (:mod:`.blocktri`), projected onto the ROM
box with an active set, and accepted or rejected per problem. The root is updated on the
manifold (``G_root <- exp([delta]_x) G_root``, delta in the global frame) and written back as a
rotation vector of norm <= pi.

The FK / Jacobian pieces (:class:`LMLayout`, :func:`lm_state`) live in :mod:`.lm_jacobian`
and are re-exported here.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import torch

from ...core.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from ...core.skeleton import clamp_box
from ..options import LMOptions
from ..problem import IKProblem, problem_loss, rom_excess
from ..result import SolverResult, StopReason
from ..threads import torch_threads
from .blocktri import blocktri_solve
from .lm_fused import fused_supported, solve_lm_fused
from .lm_jacobian import FrameEvaluation, LMLayout, evaluate_frames, lm_state
from .lm_temporal import robust_floor, root_steps, temporal_huber_weights, temporal_terms

__all__ = ["solve_lm", "LMLayout", "LMSetup", "LMState", "FrameEvaluation", "evaluate_frames",
           "lm_state", "LMOptions", "root_steps"]


@dataclass
class LMState:
    """The current iterate of the working problems and its normal equations.

    ``nb`` problems of ``mp`` frames (:class:`LMSetup`); increment coordinates as in
    :class:`~.lm_jacobian.FrameEvaluation`.

    Attributes:
        params: ``(nb * mp, P)`` parameters.
        root_rotation: ``(nb * mp, 3, 3)`` the root's local rotation.
        cost: ``(nb,)`` least-squares cost per problem (frame and temporal parts).
        gradient: ``(nb, mp, P)`` ``J^T r``.
        hessian_diag: ``(nb, mp, P, P)`` diagonal blocks of ``J^T J``.
        hessian_upper: ``(nb, mp - 1, P, P)`` its upper off-diagonal blocks (frame ``m`` to
            ``m + 1``; empty when the frames are independent).
        frames: the per-frame evaluation it came from (None after :meth:`select` /
            :meth:`merge`).
    """

    params: torch.Tensor
    root_rotation: torch.Tensor
    cost: torch.Tensor
    gradient: torch.Tensor
    hessian_diag: torch.Tensor
    hessian_upper: torch.Tensor
    frames: FrameEvaluation | None = None

    def select(self, keep: torch.Tensor, frames_per_problem: int) -> LMState:
        """The state of problems ``keep`` (``(k,)`` long)."""
        f = _frame_index(keep, frames_per_problem)
        return LMState(params=self.params.index_select(0, f),
                       root_rotation=self.root_rotation.index_select(0, f),
                       cost=self.cost.index_select(0, keep),
                       gradient=self.gradient.index_select(0, keep),
                       hessian_diag=self.hessian_diag.index_select(0, keep),
                       hessian_upper=self.hessian_upper.index_select(0, keep))

    def merge(self, new: LMState, accept: torch.Tensor, frames_per_problem: int) -> LMState:
        """``new`` where ``accept (nb,)``, this state elsewhere."""
        if bool(accept.all()):
            return dataclasses.replace(new, frames=None)
        per_frame = accept.repeat_interleave(frames_per_problem)

        def pick(a: torch.Tensor, b: torch.Tensor, sel: torch.Tensor) -> torch.Tensor:
            return torch.where(sel.reshape((-1,) + (1,) * (a.dim() - 1)), a, b)

        return LMState(params=pick(new.params, self.params, per_frame),
                       root_rotation=pick(new.root_rotation, self.root_rotation, per_frame),
                       cost=pick(new.cost, self.cost, accept),
                       gradient=pick(new.gradient, self.gradient, accept),
                       hessian_diag=pick(new.hessian_diag, self.hessian_diag, accept),
                       hessian_upper=pick(new.hessian_upper, self.hessian_upper, accept))


def _frame_index(keep: torch.Tensor, frames_per_problem: int) -> torch.Tensor:
    """Rows ``(k * mp,)`` of the frames of problems ``keep``."""
    mp = frames_per_problem
    return (keep[:, None] * mp + torch.arange(mp, device=keep.device)).reshape(-1)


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


class LMSetup:
    """Per-problem constants of an LM run: targets, residual and temporal weights (see
    :func:`solve_lm`). ``num_problems`` independent problems of ``frames_per_problem``
    frames each (1 when the frames are independent).

    Attributes:
        problem, layout: The problem and its :class:`LMLayout`.
        temporal: whether the frames are coupled (a temporal weight and > 1 frame or a
            previous frame).
        lower, upper: ``(P,)`` the ROM box.
        num_problems, frames_per_problem: ``nb``, ``mp``.
        targets: ``(nb * mp, V, 3)`` unit target directions (local, then global vectors).
        residual_weights: ``(nb * mp, V)`` ``sqrt(w / (M_f * sum_group w))`` (times the
            robust weights in the robust rounds).
        previous_angles: ``(nb, 3J)`` angles of the frame before the patch, or None.
        step_coef, stitch_coef: ``(nb,)`` ``lambda / M'`` of the steps and of the stitch
            (0 where a problem has no previous frame); None unless temporal.
        step_weights: ``(nb, mp - 1, 3J)`` per-angle weights of the steps (robust rounds,
            adaptive temporal weights), or None; ``stitch_weights`` ``(nb, 3J)`` the
            stitch's; ``step_weights_prior`` the problem's own ``temporal_weights``.
        num_residuals: frame residuals per problem.

    Args:
        problem: The problem.
        layout: Its :class:`LMLayout` (default :meth:`LMLayout.of`).
    """

    #: Attributes whose first dim is the problem (``nb``); :meth:`select` indexes them.
    _PER_PROBLEM = ("previous_angles", "step_coef", "stitch_coef", "step_weights",
                    "stitch_weights", "step_weights_prior")

    def __init__(self, problem: IKProblem, layout: LMLayout | None = None):
        problem.check_init()
        x0 = problem.init
        b, m, p_n = x0.shape
        self.problem = problem
        self.layout = layout or LMLayout.of(problem)
        lam = problem.temporal_weight.to(x0).reshape(-1).expand(b)
        has_prev = problem.previous is not None and (
            problem.previous_mask is None or bool(problem.previous_mask.any()))
        self.temporal = temporal = bool((lam > 0).any()) and (m > 1 or has_prev)
        self.lower, self.upper = problem.lower, problem.upper
        self.num_problems, self.frames_per_problem = (b, m) if temporal else (b * m, 1)
        mp = self.frames_per_problem
        tl = torch.cat([problem.target_local, problem.target_global], 2).to(x0)
        w = torch.nan_to_num(torch.cat([problem.weight_local, problem.weight_global], 2).to(x0),
                             nan=0.0).clamp_min(0)
        loc = self.layout.is_local
        sums = torch.stack([(w * loc).sum(-1), (w * ~loc).sum(-1)], -1)
        sums = sums.index_select(-1, (~loc).long())
        sw = torch.where(sums > 0, w / (mp * sums).clamp_min(torch.finfo(x0.dtype).tiny),
                         0).sqrt()
        self.targets = torch.nan_to_num(tl, nan=0.0).reshape(b * m, -1, 3)
        self.residual_weights = sw.reshape(b * m, -1)
        self.previous_angles: torch.Tensor | None = None
        self.step_coef: torch.Tensor | None = None
        self.stitch_coef: torch.Tensor | None = None
        self.step_weights: torch.Tensor | None = None
        self.stitch_weights: torch.Tensor | None = None
        self.step_weights_prior: torch.Tensor | None = None
        if temporal and problem.temporal_weights is not None:
            tw0 = problem.temporal_weights.to(x0)
            j_n = problem.skeleton.num_joints
            if tw0.dim() != 3 or tuple(tw0.shape[:2]) != (b, m - 1) or \
                    tw0.shape[2] not in (j_n, 3 * j_n):
                raise ValueError(f"problem.temporal_weights: expected shape "
                                 f"{(b, m - 1, j_n)} or {(b, m - 1, 3 * j_n)}, got "
                                 f"{tuple(tw0.shape)}")
            self.step_weights = self.step_weights_prior = (
                tw0 if tw0.shape[2] == 3 * j_n else tw0.repeat_interleave(3, -1))
        if temporal:
            pmask = torch.zeros(b, dtype=torch.bool, device=x0.device)
            if problem.previous is not None and has_prev:
                pmask = (torch.ones_like(pmask) if problem.previous_mask is None
                         else problem.previous_mask.to(x0.device).bool())
                sk = problem.skeleton
                self.previous_angles = sk.params_to_angles(problem.previous.to(x0)).reshape(b, -1)
            self.step_coef = lam / ((m - 1) + pmask.to(x0)).clamp_min(1)
            self.stitch_coef = self.step_coef * pmask
        self.num_residuals = 3 * self.targets.shape[1] * mp

    def select(self, keep: torch.Tensor) -> LMSetup:
        """The same setup restricted to problems ``keep`` (``(k,)`` long)."""
        new = copy.copy(self)
        f = _frame_index(keep, self.frames_per_problem)
        new.targets = self.targets.index_select(0, f)
        new.residual_weights = self.residual_weights.index_select(0, f)
        new.num_problems = len(keep)
        for name in self._PER_PROBLEM:
            value = getattr(self, name)
            if value is not None:
                setattr(new, name, value.index_select(0, keep))
        return new

    def evaluate(self, x: torch.Tensor) -> LMState:
        """The :class:`LMState` (cost and block-tridiagonal normal equations) at
        ``x (nb * mp, P)``."""
        frames = evaluate_frames(self.problem, self.layout, x, self.targets,
                                 self.residual_weights, self.temporal)
        nb, mp, p_n = self.num_problems, self.frames_per_problem, x.shape[-1]
        state = LMState(params=x, root_rotation=frames.root_rotation,
                        cost=frames.cost.reshape(nb, mp).sum(-1),
                        gradient=frames.jtr.reshape(nb, mp, p_n),
                        hessian_diag=frames.jtj.reshape(nb, mp, p_n, p_n),
                        hessian_upper=x.new_zeros(nb, 0, p_n, p_n), frames=frames)
        if self.problem.soft_rom > 0:  # residuals sqrt(c) * excess, c = soft_rom / M
            c = self.problem.soft_rom / mp
            ex = rom_excess(x, self.problem.skeleton).reshape(nb, mp, p_n)
            state.cost = state.cost + c * (ex * ex).sum((-1, -2))
            state.gradient = state.gradient + c * ex
            state.hessian_diag = state.hessian_diag + torch.diag_embed(c * (ex != 0).to(x))
        if self.temporal and self.step_coef is not None and self.stitch_coef is not None:
            ct, gt, dt, ut = temporal_terms(self.layout, frames, nb, mp, self.step_coef,
                                       self.stitch_coef, self.previous_angles,
                                       self.step_weights, self.stitch_weights,
                                       relative=self.problem.root_temporal == "relative")
            state.cost, state.gradient = state.cost + ct, state.gradient + gt
            state.hessian_diag, state.hessian_upper = state.hessian_diag + dt, ut
        return state


def solve_lm(problem: IKProblem, options: LMOptions | None = None, **kwargs) -> SolverResult:
    """Batched projected Levenberg-Marquardt on the least-squares counterpart of the paper's loss.

    See the module docstring for the residuals. Problems with ``temporal_weight == 0`` and no
    previous frame are split into independent frames (each its own damping and stopping
    test); otherwise each problem's ``M`` frames are solved jointly with block cyclic
    reduction. Converged problems stop changing while the others continue (and are dropped
    from the batch once they are at most half of it, so stragglers iterate cheaply). After
    the least-squares solve, ``options.robust`` iteratively-reweighted rounds turn the chordal
    data term into the paper's sum of angles (see :class:`~kinepose_torch.ik.options.LMOptions`).

    Args:
        problem: ``B`` problems of ``M`` frames (:class:`~kinepose_torch.ik.problem.IKProblem`).
        options: :class:`~kinepose_torch.ik.options.LMOptions` (default: its defaults).
        **kwargs: Fields of :class:`~kinepose_torch.ik.options.LMOptions` overriding
            ``options`` (e.g. ``solve_lm(problem, robust=0, max_iter=50)``); and
            ``warm_chain=T`` (fused backend, frame problems): frame ``t`` of each run of
            ``T`` consecutive problems starts from frame ``t - 1``'s answer (paper 1b).
            ``backend`` (``"auto"``: the fused numba kernels of :mod:`.lm_fused` for CPU
            problems when numba is installed and no cost history is tracked, else this torch
            implementation, the reference).
    Returns:
        :class:`~kinepose_torch.ik.result.SolverResult`: ``params (B, M, P)`` inside the ROM
        box (root rotation vectors of norm <= pi), ``loss`` = :func:`problem_loss` (the
        paper's objective), ``iterations (B,)`` summed over the rounds, ``converged (B,)`` and
        ``stop_code (B,)`` of the last round (for split problems: the most iterations of any
        frame, whether all frames converged, the worst stop reason), and with
        ``track_cost_history`` the least-squares cost ``(B, L)`` at the start and after each
        iteration of every round (rounds concatenated; each round reweights the cost),
        held at its last value once a problem has stopped.
    Raises:
        ValueError: unknown option (listing the valid ones) or invalid value.
    """
    warm_chain = int(kwargs.pop("warm_chain", 0))
    opt = LMOptions.from_kwargs(options, where="solve_lm", **kwargs)
    if opt.backend == "fused" or (opt.backend == "auto" and fused_supported(problem)
                                  and not opt.track_cost_history):
        return solve_lm_fused(problem, opt, warm_chain=warm_chain)
    if warm_chain:
        raise ValueError("solve_lm: warm_chain needs the fused backend (numba, CPU)")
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
