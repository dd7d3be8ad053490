"""The LM's temporal pieces: root steps as relative rotations, the forward-difference
temporal residuals' cost/gradient/normal-equation blocks, and the per-vector robust floors
of the IRLS rounds (see :mod:`kinepose_torch.ik.solvers.lm` for the objective)."""

from __future__ import annotations

import torch

from ....core.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from ...problem import IKProblem
from .jacobian import FrameEvaluation, LMLayout, root_jinv

__all__ = ["root_steps", "temporal_terms", "robust_floor"]


def root_steps(root: torch.Tensor, previous: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Frame-to-frame changes of the root as relative rotations, never rotation-vector
    differences (which jump by ~2 pi where a rotation vector wraps).

    Args:
        root: ``(B, M, 3, 3)`` local root rotations ``L_t``.
        previous: optional ``(B, 3, 3)`` the root of the frame before the patch.
    Returns:
        ``(B, M-1, 3)`` ``log(L_{t+1} L_t^T)`` and ``(B, 3)`` ``log(L_0 L_prev^T)`` (or None);
        their norms are the angles of ``L_t^T L_{t+1}``.
    """
    steps = rotmat_to_rotvec(root[:, 1:] @ root[:, :-1].mT)
    first = None if previous is None else rotmat_to_rotvec(root[:, 0] @ previous.mT)
    return steps, first


def temporal_terms(layout: LMLayout, frames: FrameEvaluation, b: int, m: int,
              step_coef: torch.Tensor, stitch_coef: torch.Tensor,
              previous_angles: torch.Tensor | None, step_weights: torch.Tensor | None = None,
              stitch_weights: torch.Tensor | None = None, relative: bool = True):
    """Temporal cost ``(B,)``, gradient ``(B, M, P)``, diagonal ``(B, M, P, P)`` and upper
    ``(B, M-1, P, P)`` contributions of the forward-difference residuals.

    Euler angles: ``angles[t+1] - angles[t]``. Root (``relative``): the relative rotation
    ``log(L_{t+1} L_t^T)`` (:func:`root_steps`), whose Jacobians by the global-frame
    increments of frames ``t+1`` and ``t`` are ``Jl^-1(phi) R^T`` and ``-Jl^-1(phi)^T R^T``
    (``Jl`` the left Jacobian of SO(3), ``R`` the root's rest rotation); else the
    rotation-vector difference (``problem.root_temporal == "vector"``).
    ``step_coef``/``stitch_coef`` ``(B,)``: squared residual scales ``lambda / M'`` of the
    steps and of the stitch to ``previous_angles (B, 3J)``; ``step_weights (B, M-1, 3J)`` /
    ``stitch_weights (B, 3J)``: optional per-angle weights multiplying them (robust
    reweighting, adaptive temporal weights).
    """
    if frames.angles is None or frames.root_angle_jacobian is None:
        raise ValueError("frames: evaluated without temporal=True (no angles)")
    a = frames.angles.reshape(b, m, -1)
    n_a = a.shape[-1]
    prev = previous_angles
    rt = layout.root_rest.mT
    if relative:
        lp = None if prev is None else rotvec_to_rotmat(prev[:, :3])
        phi, phi0 = root_steps(frames.root_rotation.reshape(b, m, 3, 3), lp)
        jl = root_jinv(phi)
        jb, ja = jl @ rt, -(jl.mT @ rt)  # by frame t+1, by frame t
        j0 = None if phi0 is None else root_jinv(phi0) @ rt
    else:
        jr = frames.root_angle_jacobian.reshape(b, m, 3, 3)
        phi = a[:, 1:, :3] - a[:, :-1, :3]
        jb, ja = jr[:, 1:], -jr[:, :-1]
        phi0 = None if prev is None else a[:, 0, :3] - prev[:, :3]
        j0 = jr[:, 0]
    e = torch.cat([phi, a[:, 1:, 3:] - a[:, :-1, 3:]], -1)
    c2w = (step_coef[:, None, None].expand(b, m - 1, n_a) if step_weights is None
           else step_coef[:, None, None] * step_weights)
    cost = (c2w * e * e).sum((-1, -2))
    z = a.new_zeros(b, 1, n_a)
    cnt = a.new_zeros(b, m, n_a)
    cnt[:, 1:] += c2w
    cnt[:, :-1] += c2w
    c2pw = None
    if prev is not None and phi0 is not None:
        e0 = torch.cat([phi0, a[:, 0, 3:] - prev[:, 3:]], -1)[:, None]
        c2pw = (stitch_coef[:, None] * (1.0 if stitch_weights is None else stitch_weights)
                ).expand(b, n_a)
        cost = cost + (c2pw * e0[:, 0] * e0[:, 0]).sum(-1)
        cnt[:, 0] += c2pw
        before = torch.cat([c2pw[:, None] * e0, c2w * e], 1)
    else:
        before = torch.cat([z, c2w * e], 1)
    ga = before - torch.cat([c2w * e, z], 1)
    sel = layout.angle_select
    g = ga @ sel  # Euler rows (the root rows of angle_select are zero)
    diag = torch.diag_embed(cnt @ sel)
    upper = -torch.diag_embed(c2w @ sel)
    w = c2w[..., :3]
    we = (w * phi)[..., None]
    g[:, :-1, :3] += (ja.mT @ we)[..., 0]
    g[:, 1:, :3] += (jb.mT @ we)[..., 0]
    diag[:, :-1, :3, :3] += ja.mT @ (w[..., None] * ja)
    diag[:, 1:, :3, :3] += jb.mT @ (w[..., None] * jb)
    upper[..., :3, :3] += ja.mT @ (w[..., None] * jb)
    if phi0 is not None and c2pw is not None and j0 is not None:
        w0 = c2pw[:, :3]
        g[:, 0, :3] += (j0.mT @ (w0 * phi0)[..., None])[..., 0]
        diag[:, 0, :3, :3] += j0.mT @ (w0[..., None] * j0)
    return cost, g, diag, upper


def robust_floor(problem: IKProblem, eps: float, base: torch.Tensor) -> torch.Tensor:
    """Chord floor of the robust rounds, ``(N, V)`` or a scalar tensor: ``eps``, raised per
    vector to ``problem.robust_eps (B, V)`` where given."""
    if problem.robust_eps is None:
        return base.new_tensor(eps)
    b, m = problem.init.shape[:2]
    per = problem.robust_eps.to(base)
    if tuple(per.shape) != (b, base.shape[-1]):
        raise ValueError(f"problem.robust_eps: expected shape {(b, base.shape[-1])}, got "
                         f"{tuple(per.shape)}")
    return per.clamp_min(eps)[:, None].expand(b, m, -1).reshape(base.shape)
