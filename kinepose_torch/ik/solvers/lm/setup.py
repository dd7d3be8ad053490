"""The set-up of an LM run, shared by both backends: per-problem constants
(:class:`LMSetup`: targets, residual and temporal weights) and the iterate with its normal
equations (:class:`LMState`). See :mod:`kinepose_torch.ik.solvers.lm` for the objective."""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import torch

from ...objective import rom_excess
from ...problem import IKProblem
from .jacobian import FrameEvaluation, LMLayout, evaluate_frames
from .temporal import temporal_terms

__all__ = ["LMSetup", "LMState", "frame_index"]


@dataclass
class LMState:
    """The current iterate of the working problems and its normal equations.

    ``nb`` problems of ``mp`` frames (:class:`LMSetup`); increment coordinates as in
    :class:`~.jacobian.FrameEvaluation`.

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
        f = frame_index(keep, frames_per_problem)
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


def frame_index(keep: torch.Tensor, frames_per_problem: int) -> torch.Tensor:
    """Rows ``(k * mp,)`` of the frames of problems ``keep``."""
    mp = frames_per_problem
    return (keep[:, None] * mp + torch.arange(mp, device=keep.device)).reshape(-1)


class LMSetup:
    """Per-problem constants of an LM run: targets, residual and temporal weights (see
    :func:`~kinepose_torch.ik.solvers.lm.solve_lm`). ``num_problems`` independent problems of
    ``frames_per_problem`` frames each (1 when the frames are independent).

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
        f = frame_index(keep, self.frames_per_problem)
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
