"""Training losses for pose networks that use the KinePose chain (and its differentiable layer).

* :func:`plausibility_loss` — how far keypoints are from a pose the chain can reach within its
  ROMs: the angle between the keypoints' link directions and those of the constrained fit
  re-posed by FK, ``FK(layer(points))``; differentiable through the layer.
* :func:`rom_violation_loss` — for networks that predict joint angles directly: how far they
  lie outside the ROM box.
* :func:`bone_length_loss` — relative variance of each bone's length over a clip (a lifter's
  bones should not stretch).

All are ``>= 0``, zero exactly when the property holds, and have finite gradients at aligned
vectors, zero-length links, the identity and the ROM bounds
(tests/ik/objective/test_training_losses.py).
"""

from __future__ import annotations

import torch

from ...core.rotations import safe_norm
from ...core.skeleton import Skeleton
from .directions import link_vectors, vector_weights

__all__ = ["plausibility_loss", "rom_violation_loss", "bone_length_loss", "joint_bounds"]


def plausibility_loss(points: torch.Tensor, layer, confidence: torch.Tensor | None = None
                      ) -> torch.Tensor:
    """Angle between keypoint link directions and those of the constrained fit, per frame.

    ``L_frame`` (paper Eq. 9: the confidence-weighted mean angle over the local loss vectors
    plus that over the global ones, ``atan2(|a x b|, a . b)``) between the keypoints and
    ``FK(layer(points))``, the chain re-posed by the fit. Zero when the keypoints' directions
    are reachable within the ROMs (the fit is then exact), growing with how far outside they
    are. The gradient flows both into the keypoints' own link directions and, through the
    layer's backward (``implicit``, ``unroll``; none with ``"none"``), into the fit.

    Args:
        points: ``(T, K, 3)`` or ``(B, T, K, 3)`` keypoints in the layer's format.
        layer: a :class:`~kinepose_torch.ik.layer.KinePoseLayer`.
        confidence: optional ``(T, K)`` / ``(B, T, K)`` weights.
    Returns:
        ``(T,)`` / ``(B, T)`` radians.
    """
    return layer(points, confidence).frame_loss


def joint_bounds(skeleton: Skeleton) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-joint angle bounds ``lo, hi`` of shape ``(J, 3)``: a DOF's ROM, a fixed axis's
    value (``lo == hi``), ``-inf / inf`` for the root's rotation vector."""
    lo = torch.cat([skeleton.lower, skeleton.lower.new_zeros(1)])[skeleton.param_index]
    hi = torch.cat([skeleton.upper, skeleton.upper.new_zeros(1)])[skeleton.param_index]
    fixed = skeleton.fixed_values
    lo = torch.where(skeleton.dof_mask, lo, fixed)
    hi = torch.where(skeleton.dof_mask, hi, fixed)
    return lo, hi


def rom_violation_loss(angles: torch.Tensor, skeleton: Skeleton, squared: bool = True
                       ) -> torch.Tensor:
    """How far predicted joint angles lie outside the skeleton's ROMs, per pose.

    ``sum over joints and axes of max(lo - a, 0) + max(a - hi, 0)`` (squared by default), with
    fixed axes held to their value and the root unbounded. Zero inside the box; the gradient
    at a bound is 0 (one-sided), finite everywhere.

    Args:
        angles: ``(..., J, 3)`` per-joint angles (root rotation vector, then Cardan angles
            about local x, y, z; radians), or flat parameters ``(..., P)``.
        skeleton: The chain.
        squared: squared distances (smooth at the bound) instead of distances.
    Returns:
        ``(...)`` radians^2 (or radians).
    Raises:
        ValueError: ``angles`` is neither ``(..., J, 3)`` nor ``(..., P)``.
    """
    if not torch.is_tensor(angles):
        raise ValueError(f"angles: expected a tensor, got {type(angles).__name__}")
    j_n, p_n = skeleton.num_joints, skeleton.num_params
    if angles.dim() >= 2 and tuple(angles.shape[-2:]) == (j_n, 3):
        lo, hi = joint_bounds(skeleton)
        dims: tuple[int, ...] = (-2, -1)
    elif angles.dim() >= 1 and angles.shape[-1] == p_n:
        lo, hi, dims = skeleton.lower, skeleton.upper, (-1,)
    else:
        raise ValueError(f"angles: expected (..., {j_n}, 3) angles or (..., {p_n}) params, got "
                         f"{tuple(angles.shape)}")
    lo, hi = lo.to(angles), hi.to(angles)
    # finite stand-ins for the root's infinite bounds (no inf - inf, no inf * 0 in backward)
    big = torch.finfo(angles.dtype).max
    lo, hi = lo.clamp_min(-big), hi.clamp_max(big)
    v = torch.relu(lo - angles) + torch.relu(angles - hi)
    return (v * v if squared else v).sum(dims)


def bone_length_loss(points: torch.Tensor, pairs: torch.Tensor,
                     confidence: torch.Tensor | None = None) -> torch.Tensor:
    """Relative variance of bone lengths over a clip, mean over bones.

    ``mean_l [ var_t |p_b - p_a| / (mean_t |p_b - p_a|)^2 ]`` (confidence-weighted over
    frames; NaN keypoints have weight 0): scale-free, 0 when every bone keeps its length.

    Args:
        points: ``(..., T, K, 3)`` keypoints.
        pairs: ``(L, 2)`` keypoint index pairs of the bones, e.g.
            ``KinePoseLoss.from_skeleton(skeleton, fmt).local_kp`` (the chain's links).
        confidence: optional ``(..., T, K)`` weights.
    Returns:
        ``(...)`` dimensionless.
    Raises:
        ValueError: bad shapes.
    """
    if not torch.is_tensor(points) or points.dim() < 3 or points.shape[-1] != 3:
        raise ValueError(f"points: expected (..., T, K, 3), got "
                         f"{tuple(getattr(points, 'shape', ()))}")
    pairs = torch.as_tensor(pairs, device=points.device).long()
    if pairs.dim() != 2 or pairs.shape[-1] != 2 or int(pairs.max()) >= points.shape[-2]:
        raise ValueError(f"pairs: expected (L, 2) indices < K={points.shape[-2]}, got "
                         f"{tuple(pairs.shape)}")
    valid = torch.isfinite(points).all(-1)
    conf = valid.to(points.dtype) if confidence is None else (
        torch.nan_to_num(confidence.to(points.dtype), nan=0.0).clamp_min(0) * valid)
    if confidence is not None and conf.shape != points.shape[:-1]:
        raise ValueError(f"confidence: expected {tuple(points.shape[:-1])}, got "
                         f"{tuple(confidence.shape)}")
    length = safe_norm(link_vectors(torch.nan_to_num(points, nan=0.0), pairs))  # (..., T, L)
    w = vector_weights(conf, pairs)
    tiny = torch.finfo(points.dtype).tiny
    wsum = w.sum(-2).clamp_min(tiny)
    mean = (w * length).sum(-2) / wsum
    var = (w * (length - mean[..., None, :]) ** 2).sum(-2) / wsum
    return (var / (mean * mean).clamp_min(tiny ** 0.5)).mean(-1)
