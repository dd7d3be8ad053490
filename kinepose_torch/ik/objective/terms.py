"""The paper's objective (Eq. 6-10), term by term, in torch: the reference definition.

Terms (``docs/design.md`` maps each to its least-squares form, LM residual, kernel and test):

* frame, ``L_frame`` (Eq. 9): :func:`link_direction_loss` — the confidence-weighted mean angle
  over the local loss vectors (Eq. 6) plus that over the global ones (Eq. 7);
  :func:`frame_losses` on an :class:`~kinepose_torch.ik.problem.IKProblem`.
* temporal, ``E_dTheta`` (Eq. 8): :func:`temporal_delta` / :func:`temporal_energy` — central
  differences of the per-joint angles, the root's as a relative rotation (:func:`root_delta`),
  scaled per step and joint by ``temporal_weights``; :func:`temporal_term` on a problem,
  weighted by lambda (:func:`temporal_loss`, Eq. 10).
* soft ROM: :func:`soft_rom_penalty` — ``soft_rom * mean_m sum_p excess^2`` with
  :func:`rom_excess` the distance past the ROM (0 = hard walls).

:func:`problem_loss` is their sum, the paper objective per problem. Without autograd on CPU
(numba installed) the frame and temporal terms run the kernels of :mod:`..fast_eval`, tested
equal to these (tests/ik/objective/test_objective_parity.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from ...core.rotations import rotmat_to_rotvec, rotvec_to_rotmat, safe_norm
from ...core.skeleton import Skeleton
from ..fast_eval import (
    fast_eval_applies,
    forward_nograd,
    frame_losses_nograd,
    positions_nograd,
    temporal_energy_nograd,
)
from .directions import direction_loss, link_vectors

if TYPE_CHECKING:
    from ..problem import IKProblem

__all__ = ["link_direction_loss", "temporal_delta", "temporal_energy", "temporal_loss",
           "root_delta", "rom_excess", "soft_rom_penalty", "frame_losses", "temporal_term",
           "problem_loss"]


def link_direction_loss(positions: torch.Tensor, local_pairs: torch.Tensor,
                        global_pairs: torch.Tensor, target_local: torch.Tensor,
                        target_global: torch.Tensor, weight_local: torch.Tensor,
                        weight_global: torch.Tensor, squared: bool = False) -> torch.Tensor:
    """``L_frame`` (Eq. 9) ``(...)`` of chain positions ``(..., J, 3)`` against the target
    directions of :func:`keypoint_directions`; radians (squared with ``squared``)."""
    out = direction_loss(link_vectors(positions, local_pairs), target_local, weight_local,
                         squared)
    if global_pairs.shape[0]:
        out = out + direction_loss(link_vectors(positions, global_pairs), target_global,
                                   weight_global, squared)
    return out


def temporal_delta(angles: torch.Tensor, previous: torch.Tensor | None = None,
                   time_dim: int = -3) -> torch.Tensor:
    """Per-frame joint-angle change of Eq. 8 over a patch of frames.

    Forward difference at the first frame, central ``(x[m+1] - x[m-1]) / 2`` inside,
    backward at the last. With ``previous`` (the last frame of the previous patch, Fig. 5) it
    is prepended as a fixed frame, which stitches the patch to its predecessor.

    Args:
        angles: ``(..., M, J, 3)`` per-joint angles (or ``(..., M, P)`` with ``time_dim=-2``).
        previous: optional frame before the patch, ``angles`` without the time dim.
        time_dim: the (negative) frame dimension.
    Returns:
        Differences with ``M`` frames (``M + 1`` with ``previous``).
    """
    if previous is not None:
        angles = torch.cat([previous.unsqueeze(time_dim).to(angles), angles], dim=time_dim)
    if angles.shape[time_dim] < 2:
        return torch.zeros_like(angles)
    x = angles.movedim(time_dim, 0)
    first = x[1:2] - x[0:1]
    last = x[-1:] - x[-2:-1]
    mid = (x[2:] - x[:-2]) * 0.5
    return torch.cat([first, mid, last], dim=0).movedim(0, time_dim)


def temporal_energy(angles: torch.Tensor, previous: torch.Tensor | None = None) -> torch.Tensor:
    """``E_dTheta`` of Eq. 8: mean over frames of the summed per-joint change norms.

    Args:
        angles: ``(..., M, J, 3)`` per-joint angles, radians.
        previous: optional ``(..., J, 3)`` last frame of the previous patch.
    Returns:
        ``(...)`` energy (radians).
    """
    d = temporal_delta(angles, previous)
    return safe_norm(d).sum(-1).mean(-1)


def temporal_loss(frame_losses: torch.Tensor, energy: torch.Tensor, weight: float) -> torch.Tensor:
    """``L_temporal`` of Eq. 10: ``mean_m L_frame,m + weight * E_dTheta``.

    Args:
        frame_losses: ``(..., M)`` per-frame ``L_frame``.
        energy: ``(...)`` from :func:`temporal_energy`.
        weight: lambda (already scaled, see :func:`motion_scale`).
    """
    return frame_losses.mean(-1) + weight * energy


def frame_losses(problem: IKProblem, params: torch.Tensor, squared: bool = False,
                 positions: torch.Tensor | None = None) -> torch.Tensor:
    """``L_frame`` (Eq. 9) per frame, ``(B, M)``, for parameters ``(B, M, P)``.

    ``positions`` ``(B, M, J, 3)``: the FK of ``params`` when the caller already has it.
    Without autograd on CPU (and numba installed) both run the kernels of
    :mod:`.fast_eval` (the same values).
    """
    sk = problem.skeleton
    if fast_eval_applies(sk, params, positions, problem.target_local, problem.target_global,
                         problem.weight_local, problem.weight_global):
        pos: torch.Tensor | np.ndarray
        if positions is not None:
            pos = positions
        elif params.shape[:-1] == problem.target_local.shape[:-2]:
            pos = positions_nograd(sk, params)  # float64 (N, J, 3), no tensor round trip
        else:  # broadcasting leading dims: as a tensor
            pos = forward_nograd(sk, params).positions
        return frame_losses_nograd(pos, problem.local_pairs, problem.global_pairs,
                                   problem.target_local, problem.target_global,
                                   problem.weight_local, problem.weight_global, squared)
    pos = sk(params).positions if positions is None else positions
    return link_direction_loss(pos, problem.local_pairs, problem.global_pairs,
                               problem.target_local, problem.target_global, problem.weight_local,
                               problem.weight_global, squared)


def soft_rom_penalty(problem: IKProblem, params: torch.Tensor) -> torch.Tensor:
    """The soft-ROM term per problem, ``(B,)``: ``soft_rom * mean_m sum_p excess^2`` (0 with
    hard walls, ``problem.soft_rom == 0``)."""
    if problem.soft_rom <= 0:
        return params.new_zeros(params.shape[0])
    return problem.soft_rom * rom_excess(params, problem.skeleton).pow(2).sum(-1).mean(-1)


def temporal_term(problem: IKProblem, params: torch.Tensor) -> torch.Tensor:
    """The temporal term per problem, ``(B,)``: ``lambda * E_dTheta`` (Eq. 8, 10) with
    ``lambda = problem.temporal_weight`` (motion-scaled), stitched to ``problem.previous``
    where given (``previous_mask``), weighted by ``problem.temporal_weights``."""
    lam = problem.temporal_weight.to(params)
    if not bool((lam > 0).any()):
        return params.new_zeros(params.shape[0])
    sk = problem.skeleton
    if fast_eval_applies(sk, params, problem.previous, problem.temporal_weights):
        relative = sk.joint_types[0] == "root" and problem.root_temporal == "relative"
        return lam * temporal_energy_nograd(sk, params, problem.previous,
                                            problem.previous_mask,
                                            problem.temporal_weights, relative)
    energy = _paper_energy(problem, params, None)
    if problem.previous is not None:
        stitched = _paper_energy(problem, params, problem.previous.to(params))
        mask = problem.previous_mask if problem.previous_mask is not None else torch.ones(
            params.shape[0], dtype=torch.bool, device=params.device)
        energy = torch.where(mask, stitched, energy)
    return lam * energy


def problem_loss(problem: IKProblem, params: torch.Tensor, squared: bool = False,
                 frame_loss: torch.Tensor | None = None) -> torch.Tensor:
    """The paper's objective per problem, ``(B,)``.

    ``L_frame`` for ``M = 1`` without a previous frame (Eq. 9), else ``L_temporal`` (Eq. 10):
    mean over frames of ``L_frame`` plus ``temporal_weight * E_dTheta`` (Eq. 8, per-joint
    angle changes, stitched to ``previous`` where given); plus :func:`soft_rom_penalty`.

    Args:
        problem: The problems.
        params: ``(B, M, P)``.
        squared: squared angles in the frame term (a smooth variant).
        frame_loss: ``(B, M)`` :func:`frame_losses` of ``params`` when already computed.
    """
    fl = (frame_losses(problem, params, squared) if frame_loss is None else frame_loss).mean(-1)
    if problem.soft_rom > 0:
        fl = fl + soft_rom_penalty(problem, params)
    if not bool((problem.temporal_weight > 0).any()):
        return fl
    return fl + temporal_term(problem, params)


def _paper_energy(problem: IKProblem, params: torch.Tensor, previous: torch.Tensor | None
            ) -> torch.Tensor:
    """``E_dTheta`` (Eq. 8) per problem, ``(B,)``: the root's change is its relative rotation
    (:func:`root_delta`), each step's changes weighted by ``problem.temporal_weights``."""
    sk = problem.skeleton
    angles = sk.params_to_angles(params)
    prev = None if previous is None else sk.params_to_angles(previous)
    d = temporal_delta(angles, prev)  # (B, M(+1), J, 3)
    if sk.joint_types[0] == "root" and problem.root_temporal == "relative":
        rot = rotvec_to_rotmat(angles[..., 0, :])
        if prev is not None:
            rot = torch.cat([rotvec_to_rotmat(prev[..., 0, :])[:, None], rot], 1)
        d = torch.cat([root_delta(rot)[..., None, :], d[..., 1:, :]], -2)
    tw = problem.temporal_weights
    if tw is not None and params.shape[1] > 1:
        tw = tw.to(params)
        tw = tw.reshape(tw.shape[:2] + (-1, 3)) if tw.shape[-1] == 3 * sk.num_joints else \
            tw[..., None].expand(tw.shape + (3,))
        w = torch.cat([tw[:, :1], 0.5 * (tw[:, 1:] + tw[:, :-1]), tw[:, -1:]], 1)  # per frame
        if prev is not None:
            w = torch.cat([torch.ones_like(w[:, :1]), w], 1)
        d = d * w.sqrt()
    return safe_norm(d).sum(-1).mean(-1)


def root_delta(rotations: torch.Tensor) -> torch.Tensor:
    """Per-frame change of a rotation sequence as in :func:`~.losses.temporal_delta`, on
    SO(3): ``log(R[m+1] R[m]^T)`` at the first frame, ``log(R[m+1] R[m-1]^T) / 2`` inside,
    ``log(R[m] R[m-1]^T)`` at the last (never a rotation-vector difference, which jumps by
    about 2 pi where the vector wraps).

    Args:
        rotations: ``(..., M, 3, 3)``.
    Returns:
        ``(..., M, 3)`` radians (zeros for ``M < 2``).
    """
    m = rotations.shape[-3]
    if m < 2:
        return rotations.new_zeros(rotations.shape[:-1])
    # one batched log over the M relative rotations (frame m+1 vs m-1, clipped at the ends)
    dev = rotations.device
    hi = torch.arange(1, m + 1, device=dev).clamp_max(m - 1)
    lo = torch.arange(-1, m - 1, device=dev).clamp_min(0)
    rel = rotations.index_select(-3, hi) @ rotations.index_select(-3, lo).mT
    half = torch.full((m, 1), 0.5, dtype=rotations.dtype, device=dev)
    half[0], half[-1] = 1.0, 1.0
    return rotmat_to_rotvec(rel) * half


def rom_excess(params: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Signed distance of each parameter past its ROM, ``(..., P)`` radians: positive above
    the upper bound, negative below the lower, 0 inside (and for the unbounded root)."""
    lo, hi = skeleton.lower.to(params), skeleton.upper.to(params)
    return (params - hi).clamp_min(0) - (lo - params).clamp_min(0)
