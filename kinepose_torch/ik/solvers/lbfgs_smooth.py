"""A Gauss-Newton block preconditioner for :mod:`~kinepose_torch.ik.solvers.lbfgs`, and the
smooth first phase's objective (:func:`~kinepose_torch.ik.objective.least_squares_cost`, the
least-squares counterpart of the paper's objective, defined in
:mod:`kinepose_torch.ik.objective.least_squares`).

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
from torch.func import jvp, vmap

from ..objective.least_squares import Residuals

__all__ = ["BlockPreconditioner"]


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
        def columns(v: torch.Tensor) -> tuple[torch.Tensor, ...]:
            return jvp(tensors, (u,), (v,))[1]

        for c in range(min(3, frames)):
            colour = frame_ix % 3 == c
            tangents = u.new_zeros(params, k, frames, params)
            tangents[torch.arange(params), :, colour.nonzero()[:, None], torch.arange(params)] = 1.0
            # the P tangents of this colour in one vectorised forward pass (vmap of jvp)
            cols = vmap(columns)(tangents.reshape(params, k, -1))
            jac = cols[0].movedim(0, -1)[:, colour]  # (k, Mc, R, P)
            blocks[:, colour] += jac.mT @ jac
            if temporal is not None:
                jac = cols[1].movedim(0, -1)  # (k, M', Rt, P)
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
