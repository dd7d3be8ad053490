"""Target directions from keypoints and the angle between directions: the inputs of every
term of the objective (:mod:`kinepose_torch.ik.objective`).

Only directions are compared, so limb lengths and the overall scale of the keypoints do not
matter. Angles are ``atan2(|a x b|, a . b)`` (finite gradients at aligned vectors).
Confidence weights: a loss vector's weight is the product of its two keypoints' weights; a
NaN keypoint has weight 0.
"""

from __future__ import annotations

import torch

from ...core.rotations import angle_between
from ..fast_eval import keypoint_directions_nograd, numba_applies

__all__ = ["link_vectors", "vector_weights", "direction_loss", "keypoint_directions",
           "motion_scale"]


def link_vectors(points: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
    """Vectors ``points[b] - points[a]`` for index pairs.

    Args:
        points: ``(..., N, 3)``.
        pairs: ``(L, 2)`` long, rows ``(a, b)``.
    Returns:
        ``(..., L, 3)`` (not normalised).
    """
    return points.index_select(-2, pairs[:, 1]) - points.index_select(-2, pairs[:, 0])


def vector_weights(confidence: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
    """Weights ``(..., L)`` of loss vectors from keypoint confidences ``(..., K)``."""
    return confidence.index_select(-1, pairs[:, 0]) * confidence.index_select(-1, pairs[:, 1])


def direction_loss(pred: torch.Tensor, target: torch.Tensor,
                   weights: torch.Tensor | None = None, squared: bool = False) -> torch.Tensor:
    """Mean angle between predicted and target vectors (Eq. 6 / Eq. 7), radians.

    Args:
        pred: ``(..., L, 3)`` chain vectors (any length).
        target: ``(..., L, 3)`` keypoint vectors (any length).
        weights: optional ``(..., L)`` non-negative weights; the mean is weighted.
        squared: mean of squared angles instead (a smooth variant for least squares).
    Returns:
        ``(...)`` per-frame loss.
    """
    ang = angle_between(pred, target)
    if squared:
        ang = ang * ang
    if weights is None:
        return ang.mean(-1)
    w = weights.to(ang)
    return (w * ang).sum(-1) / w.sum(-1).clamp_min(torch.finfo(ang.dtype).eps)


def keypoint_directions(keypoints: torch.Tensor, local_keypoints: torch.Tensor,
                        global_keypoints: torch.Tensor, confidence: torch.Tensor | None = None
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Unit target directions and weights of the loss vectors from keypoints.

    Args:
        keypoints: ``(..., K, 3)`` (any scale; NaN = missing).
        local_keypoints: ``(L, 2)`` keypoint index pairs of the local vectors.
        global_keypoints: ``(A, 2)`` keypoint index pairs of the global vectors.
        confidence: optional ``(..., K)`` weights in [0, 1] (NaN counts as 0).
    Returns:
        ``target_local (..., L, 3)`` and ``target_global (..., A, 3)`` (unit; 0 where a
        vector is missing or of zero length), their weights ``(..., L)`` and ``(..., A)``
        (0 there). Without autograd on CPU (numba installed) computed by the kernel of
        :mod:`.fast_eval` (the same values).
    """
    if keypoints.is_floating_point() and numba_applies(keypoints, local_keypoints, confidence) \
            and not bool(torch.isinf(keypoints).any()):  # infinities: torch's own overflow
        return keypoint_directions_nograd(keypoints, local_keypoints, global_keypoints,
                                          confidence)
    valid = torch.isfinite(keypoints).all(-1)
    conf = valid.to(keypoints.dtype) if confidence is None else (
        torch.nan_to_num(confidence.to(keypoints.dtype), nan=0.0).clamp_min(0) * valid)
    kp = torch.nan_to_num(keypoints, nan=0.0)

    def unit(v: torch.Tensor) -> torch.Tensor:
        n = v.norm(dim=-1, keepdim=True)
        return torch.where(n > 0, v / n.clamp_min(torch.finfo(v.dtype).tiny), torch.zeros_like(v))

    tl, tg = unit(link_vectors(kp, local_keypoints)), unit(link_vectors(kp, global_keypoints))
    wl = vector_weights(conf, local_keypoints) * (tl.abs().sum(-1) > 0)
    wg = vector_weights(conf, global_keypoints) * (tg.abs().sum(-1) > 0)
    return tl, tg, wl, wg


def motion_scale(directions: torch.Tensor, floor: float = 2e-3) -> torch.Tensor:
    """Typical per-frame angular speed of target link directions, radians/frame.

    ``temporal_weight`` is divided by this, so that one lambda serves slow and fast clips
    and any frame rate: the temporal term is then measured in units of "frames of typical
    motion". Median over frames of the mean over links, floored at ``floor``.

    Args:
        directions: ``(..., T, L, 3)`` target link vectors.
    Returns:
        ``(...)`` scale (radians per frame).
    """
    if directions.shape[-3] < 2:
        return directions.new_full(directions.shape[:-3], floor)
    step = angle_between(directions[..., 1:, :, :], directions[..., :-1, :, :])
    step = torch.nan_to_num(step, nan=0.0).mean(-1)
    return step.median(dim=-1).values.clamp_min(floor)
