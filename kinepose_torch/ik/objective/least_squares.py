"""The least-squares counterpart of the paper's objective: the reference definition of what
the LM solver, the smooth first phase of L-BFGS and the differentiable layer minimise.

Sum of squares of

* frame residuals, per frame and loss vector ``v`` of a group (local, Eq. 6; global, Eq. 7):
  ``sqrt(w_v / (M * sum_group w)) * (u_v - t_v)`` with ``u_v`` the unit chain vector and
  ``t_v`` the unit target (:func:`frame_residuals`, weights :func:`residual_weights`);
  ``|u - t|**2 = 2 - 2 cos(angle)`` (chordal: smooth where the angle is 0, where the paper's
  sum of angles has a kink);
* temporal residuals ``sqrt(lambda / M') * d`` with ``d`` the ``M'`` frame-to-frame steps of
  the per-joint angles of Eq. 8 (:func:`temporal_steps`: forward differences, stitched to a
  previous frame where given; the root's step its relative rotation ``log(R[m+1] R[m]^T)``
  or, ``root_temporal="vector"``, the rotation-vector difference; scaled by the square root
  of ``temporal_weights``; coefficient :func:`step_coefficient`): squared norms instead of
  the norms. Forward, not central, differences: a central difference does not see a
  frame-to-frame zig-zag, and a limb's twist, which no loss vector sees, would be free to
  zig-zag;
* the soft-ROM excess ``sqrt(soft_rom / M) * excess`` where ``soft_rom > 0``
  (:func:`soft_rom_coefficient`).

The LM's analytic residuals and Jacobians, its numba kernels and the layer's
:class:`~kinepose_torch.ik.implicit.SmoothObjective` are tested equal to
:func:`least_squares_cost` term by term (tests/ik/objective/test_objective_parity.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from ...core.rotations import rotmat_to_rotvec, rotvec_to_rotmat, safe_norm
from .directions import link_vectors
from .terms import rom_excess

if TYPE_CHECKING:
    from ..problem import IKProblem

__all__ = ["Residuals", "residual_weights", "step_coefficient", "soft_rom_coefficient",
           "frame_residuals", "temporal_steps", "least_squares_residuals",
           "least_squares_cost"]

Residuals = tuple[torch.Tensor, torch.Tensor | None, int]


def residual_weights(weight: torch.Tensor, frames: int) -> torch.Tensor:
    """``sqrt(w_v / (M sum_group w))`` ``(..., V)`` of one group's vector weights
    ``(..., V)`` over ``M = frames`` frames (0 where the group has no weight)."""
    scale = weight / (frames * weight.sum(-1, keepdim=True)).clamp_min(
        torch.finfo(weight.dtype).eps)
    return scale.sqrt()


def step_coefficient(temporal_weight: torch.Tensor, steps: torch.Tensor | float
                     ) -> torch.Tensor:
    """``lambda / M'`` ``(B,)``: the squared scale of each temporal residual, ``M'`` the steps
    per problem (``M - 1``, plus one with a previous frame; at least 1)."""
    count = torch.as_tensor(steps, dtype=temporal_weight.dtype, device=temporal_weight.device)
    return temporal_weight / count.clamp_min(1.0)


def soft_rom_coefficient(soft_rom: float, frames: int) -> float:
    """``soft_rom / M``: the squared scale of each soft-ROM residual."""
    return soft_rom / frames


def frame_residuals(pos: torch.Tensor, pairs: torch.Tensor, target: torch.Tensor,
                    weight: torch.Tensor, frames: int) -> torch.Tensor:
    """Frame residuals ``(B, M, V * 3)`` of one group of loss vectors (local or global):
    ``sqrt(w_v / (M sum_group w)) (u_v - t_v)`` (:func:`residual_weights`), positions
    ``(B, M, J, 3)``, pairs ``(V, 2)``, unit targets ``(B, M, V, 3)``, weights ``(B, M, V)``."""
    vec = link_vectors(pos, pairs)
    unit = vec / safe_norm(vec, keepdim=True).clamp_min(torch.finfo(vec.dtype).tiny)
    return (residual_weights(weight.to(vec), frames)[..., None] * (unit - target.to(vec))
            ).flatten(-2)


def temporal_steps(problem: IKProblem, params: torch.Tensor, previous: torch.Tensor | None
           ) -> torch.Tensor:
    """Forward steps of the per-joint angles ``(B, M - 1, J, 3)`` (``(B, M, J, 3)`` after a
    ``previous`` frame ``(B, P)``): ``angles[m+1] - angles[m]``, the root's
    ``log(R[m+1] R[m]^T)`` with ``root_temporal == "relative"``, scaled by the square root of
    ``temporal_weights``."""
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


def least_squares_residuals(problem: IKProblem, params: torch.Tensor) -> Residuals:
    """Residuals of the smooth objective at ``params (B, M, P)``.

    Returns:
        ``frame (B, M, R)`` (residual block ``m`` depends on frame ``m`` only), ``temporal
        (B, M', 3 J)`` or None where no problem has a temporal term, and ``offset``: temporal
        block ``i`` (step ``i``) depends on frames ``i + offset`` and ``i + offset + 1`` only
        (``-1`` with a previous frame, else 0).
    """
    m = params.shape[1]
    pos = problem.skeleton(params).positions
    parts = [frame_residuals(pos, problem.local_pairs, problem.target_local,
                             problem.weight_local, m)]
    if problem.global_pairs.shape[0]:
        parts.append(frame_residuals(pos, problem.global_pairs, problem.target_global,
                            problem.weight_global, m))
    if problem.soft_rom > 0:
        parts.append(soft_rom_coefficient(problem.soft_rom, m) ** 0.5
                     * rom_excess(params, problem.skeleton))
    frame = torch.cat(parts, -1)
    lam = problem.temporal_weight.to(params)
    if (m < 2 and problem.previous is None) or not bool((lam > 0).any()):
        return frame, None, 0
    d = temporal_steps(problem, params, None)  # (B, M - 1, J, 3)
    count = torch.full_like(lam, float(m - 1))
    offset = 0
    if problem.previous is not None:
        stitched = temporal_steps(problem, params, problem.previous.to(params))
        mask = problem.previous_mask if problem.previous_mask is not None else torch.ones(
            params.shape[0], dtype=torch.bool, device=params.device)
        d = torch.cat([torch.zeros_like(d[:, :1]), d], 1)  # the layout of ``stitched``
        d = torch.where(mask[:, None, None, None], stitched, d)
        count = count + mask.to(lam)
        offset = -1
    temporal = (step_coefficient(lam, count).sqrt()[:, None, None, None] * d).flatten(-2)
    return frame, temporal, offset


def least_squares_cost(problem: IKProblem, params: torch.Tensor) -> torch.Tensor:
    """The smooth objective ``(B,)``: the sum of squares of :func:`least_squares_residuals`."""
    frame, temporal, _ = least_squares_residuals(problem, params)
    out = frame.pow(2).sum((-1, -2))
    return out if temporal is None else out + temporal.pow(2).sum((-1, -2))
