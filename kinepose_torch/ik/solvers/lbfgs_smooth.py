"""The smooth least-squares counterpart of the paper's objective, and a Gauss-Newton
block preconditioner for :mod:`~kinepose_torch.ik.solvers.lbfgs`.

Smooth objective (the least-squares cost of :mod:`~kinepose_torch.ik.solvers.lm`, without
its robust rounds): the sum of squares of

* frame residuals, per frame and loss vector ``v`` of a group (local, Eq. 6; global, Eq. 7):
  ``sqrt(w_v / (M * sum_group w)) * (u_v - t_v)`` with ``u_v`` the unit chain vector and
  ``t_v`` the unit target; ``|u - t|**2 = 2 - 2 cos(angle)`` (chordal: smooth where the
  angle is 0, where the paper's sum of angles has a kink);
* temporal residuals ``sqrt(lambda / M') * d`` with ``d`` the ``M'`` frame-to-frame steps of
  the per-joint angles of Eq. 8 (forward differences, stitched to a previous frame where
  given; the root's step its relative rotation ``log(R[m+1] R[m]^T)``; scaled by the square
  root of ``temporal_weights``): squared norms instead of the norms. Forward, not central,
  differences: a central difference does not see a frame-to-frame zig-zag, and a limb's
  twist, which no loss vector sees, would be free to zig-zag;
* the soft-ROM excess ``sqrt(soft_rom / M) * excess`` where ``soft_rom > 0``.

Preconditioner: the Gauss-Newton matrix ``2 J^T J`` of these residuals in the solver's
unconstrained variables, block-diagonal per frame (``(k, M, P, P)``: every block the exact
Gauss-Newton block of that frame, temporal residuals included), damped and Cholesky-factored.
``J`` comes from forward-mode AD (:func:`torch.func.jvp`): a tangent ``e_p`` on every third
frame at once gives the columns of all frames of that colour, since a residual depends on
frames within one step of its centre frame only; ``3 P`` forward passes in all.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch.func import jvp

from ...core.rotations import rotmat_to_rotvec, rotvec_to_rotmat, safe_norm
from ..losses import link_vectors
from ..problem import IKProblem, rom_excess

__all__ = ["smooth_residuals", "smooth_loss", "BlockPreconditioner"]

Residuals = tuple[torch.Tensor, torch.Tensor | None, int]


def _group(pos: torch.Tensor, pairs: torch.Tensor, target: torch.Tensor, weight: torch.Tensor,
           frames: int) -> torch.Tensor:
    """Frame residuals ``(B, M, V * 3)`` of one group of loss vectors."""
    vec = link_vectors(pos, pairs)
    unit = vec / safe_norm(vec, keepdim=True).clamp_min(torch.finfo(vec.dtype).tiny)
    w = weight.to(vec)
    scale = (w / (frames * w.sum(-1, keepdim=True)).clamp_min(torch.finfo(vec.dtype).eps))
    return (scale.sqrt()[..., None] * (unit - target.to(vec))).flatten(-2)


def _steps(problem: IKProblem, params: torch.Tensor, previous: torch.Tensor | None
           ) -> torch.Tensor:
    """Forward steps ``(B, M - 1, J, 3)`` (``(B, M, J, 3)`` after a ``previous`` frame)."""
    sk = problem.skeleton
    angles = sk.params_to_angles(params)
    if previous is not None:
        angles = torch.cat([sk.params_to_angles(previous)[:, None], angles], 1)
    d = angles[:, 1:] - angles[:, :-1]
    if sk.joint_types[0] == "root" and problem.root_temporal == "relative":
        rot = rotvec_to_rotmat(angles[:, :, 0])
        d = torch.cat([rotmat_to_rotvec(rot[:, 1:] @ rot[:, :-1].mT)[:, :, None], d[:, :, 1:]],
                      2)
    tw = problem.temporal_weights
    if tw is not None and params.shape[1] > 1:
        tw = tw.to(params)
        tw = tw.reshape(tw.shape[:2] + (-1, 3)) if tw.shape[-1] == 3 * sk.num_joints else \
            tw[..., None].expand(tw.shape + (3,))
        if previous is not None:
            tw = torch.cat([torch.ones_like(tw[:, :1]), tw], 1)
        d = d * tw.sqrt()
    return d


def smooth_residuals(problem: IKProblem, params: torch.Tensor) -> Residuals:
    """Residuals of the smooth objective at ``params (B, M, P)``.

    Returns:
        ``frame (B, M, R)`` (residual block ``m`` depends on frame ``m`` only), ``temporal
        (B, M', 3 J)`` or None where no problem has a temporal term, and ``offset``: temporal
        block ``i`` (step ``i``) depends on frames ``i + offset`` and ``i + offset + 1`` only
        (``-1`` with a previous frame, else 0).
    """
    m = params.shape[1]
    pos = problem.skeleton(params).positions
    parts = [_group(pos, problem.local_pairs, problem.target_local, problem.weight_local, m)]
    if problem.global_pairs.shape[0]:
        parts.append(_group(pos, problem.global_pairs, problem.target_global,
                            problem.weight_global, m))
    if problem.soft_rom > 0:
        parts.append((problem.soft_rom / m) ** 0.5 * rom_excess(params, problem.skeleton))
    frame = torch.cat(parts, -1)
    lam = problem.temporal_weight.to(params)
    if (m < 2 and problem.previous is None) or not bool((lam > 0).any()):
        return frame, None, 0
    d = _steps(problem, params, None)  # (B, M - 1, J, 3)
    count = torch.full_like(lam, float(m - 1))
    offset = 0
    if problem.previous is not None:
        stitched = _steps(problem, params, problem.previous.to(params))
        mask = problem.previous_mask if problem.previous_mask is not None else torch.ones(
            params.shape[0], dtype=torch.bool, device=params.device)
        d = torch.cat([torch.zeros_like(d[:, :1]), d], 1)  # the layout of ``stitched``
        d = torch.where(mask[:, None, None, None], stitched, d)
        count = count + mask.to(lam)
        offset = -1
    temporal = ((lam / count.clamp_min(1.0)).sqrt()[:, None, None, None] * d).flatten(-2)
    return frame, temporal, offset


def smooth_loss(problem: IKProblem, params: torch.Tensor) -> torch.Tensor:
    """The smooth objective ``(B,)``: the sum of squares of :func:`smooth_residuals`."""
    frame, temporal, _ = smooth_residuals(problem, params)
    out = frame.pow(2).sum((-1, -2))
    return out if temporal is None else out + temporal.pow(2).sum((-1, -2))


class BlockPreconditioner:
    """Per-frame blocks of a damped Gauss-Newton matrix, ``H0 = blockdiag(G_m)^-1``.

    Args:
        residuals: ``u (k, M * P) -> (frame, temporal, offset)`` as :func:`smooth_residuals`
            (in the unconstrained variables of the solver).
        u: ``(k, M * P)`` the point.
        frames, params: ``M`` and ``P``.
        damping: Added to every block: ``damping * mean(diag) + tiny`` per problem (> 0).
    """

    def __init__(self, residuals: Callable[[torch.Tensor], Residuals], u: torch.Tensor,
                 frames: int, params: int, damping: float = 1e-4):
        k = u.shape[0]
        self.shape = (k, frames, params)
        _, temporal, offset = residuals(u)

        def tensors(x: torch.Tensor) -> tuple[torch.Tensor, ...]:
            f, t, _ = residuals(x)
            return (f,) if t is None else (f, t)

        blocks = u.new_zeros(k, frames, params, params)
        frame_ix = torch.arange(frames, device=u.device)
        for c in range(min(3, frames)):
            colour = frame_ix % 3 == c
            cols_f, cols_t = [], []
            for p in range(params):
                v = u.new_zeros(k, frames, params)
                v[:, colour, p] = 1.0
                cols = jvp(tensors, (u,), (v.reshape(k, -1),))[1]
                cols_f.append(cols[0])
                if temporal is not None:
                    cols_t.append(cols[1])
            jac = torch.stack(cols_f, -1)[:, colour]  # (k, Mc, R, P)
            blocks[:, colour] += jac.mT @ jac
            if cols_t:
                jac = torch.stack(cols_t, -1)  # (k, M', Rt, P)
                centre = torch.arange(jac.shape[1], device=u.device) + offset
                step = (c - centre) % 3
                owner = centre + torch.where(step == 2, -1, step)  # the colour-c frame
                ok = (owner >= 0) & (owner < frames)
                blocks.index_add_(1, owner[ok], (jac.mT @ jac)[:, ok])
        blocks = 2.0 * torch.nan_to_num(blocks, nan=0.0, posinf=0.0, neginf=0.0)
        diag = blocks.diagonal(dim1=-2, dim2=-1)
        mean = diag.mean((-1, -2)).clamp_min(torch.finfo(u.dtype).tiny)
        eye = torch.eye(params, dtype=u.dtype, device=u.device)
        shift = damping * mean + torch.finfo(u.dtype).eps
        blocks = blocks + shift[:, None, None, None] * eye
        chol, info = torch.linalg.cholesky_ex(blocks)
        bad = info != 0  # not positive definite at this precision: a scaled identity there
        fallback = (diag.mean(-1) + shift[:, None]).clamp_min(torch.finfo(u.dtype).tiny)
        self.chol = torch.where(bad[..., None, None], fallback.sqrt()[..., None, None] * eye,
                                chol)

    def apply(self, q: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """``H0 q`` for the rows ``index`` (``(k', M * P)``)."""
        _, m, p = self.shape
        out = torch.cholesky_solve(q.reshape(-1, m, p, 1), self.chol[index])
        return out.reshape(q.shape)

    def dense(self, index: torch.Tensor) -> torch.Tensor:
        """``H0`` as a dense ``(k', n, n)`` matrix (block-diagonal; for small ``n``)."""
        _, m, p = self.shape
        inv = torch.cholesky_inverse(self.chol[index])  # (k', M, P, P)
        out = inv.new_zeros(inv.shape[0], m * p, m * p)
        for f in range(m):
            out[:, f * p:(f + 1) * p, f * p:(f + 1) * p] = inv[:, f]
        return out
