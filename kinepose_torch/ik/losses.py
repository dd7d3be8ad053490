"""The KinePose losses (paper Eq. 6-10) as pure functions, and :class:`KinePoseLoss`.

Only directions are compared, so limb lengths and the overall scale of the keypoints do not
matter. Angles are ``atan2(|a x b|, a . b)`` (finite gradients at aligned vectors).
Confidence weights: a loss vector's weight is the product of its two keypoints' weights; a
NaN keypoint has weight 0.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from ..core.rotations import angle_between, safe_norm
from .fast_eval import keypoint_directions_nograd, numba_applies

if TYPE_CHECKING:
    from ..keypoints.formats import KeypointFormat

__all__ = [
    "link_vectors",
    "vector_weights",
    "direction_loss",
    "temporal_delta",
    "temporal_energy",
    "temporal_loss",
    "motion_scale",
    "KinePoseLoss",
    "keypoint_directions",
    "link_direction_loss",
]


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


class KinePoseLoss(nn.Module):
    """``L_frame`` (Eq. 9) between a chain's joint positions and keypoints, as a module.

    Usable as a differentiable training loss (gradients flow to both the chain's positions
    or parameters and the keypoints).

    Args:
        local_pairs: ``(L, 2)`` joint index pairs of the local vectors.
        global_pairs: ``(A, 2)`` joint index pairs of the global vectors.
        targets: ``(J,)`` keypoint index of each joint (``-1``: none).
        squared: use squared angles.
    """

    local_pairs: torch.Tensor
    global_pairs: torch.Tensor
    local_kp: torch.Tensor
    global_kp: torch.Tensor

    def __init__(self, local_pairs: torch.Tensor, global_pairs: torch.Tensor,
                 targets: torch.Tensor, squared: bool = False):
        super().__init__()
        self.register_buffer("local_pairs", local_pairs.long())
        self.register_buffer("global_pairs", global_pairs.long())
        self.register_buffer("local_kp", targets.long()[local_pairs.long()])
        self.register_buffer("global_kp", targets.long()[global_pairs.long()])
        if (self.local_kp < 0).any() or (self.global_kp < 0).any():
            raise ValueError("targets: every loss-vector joint needs a keypoint")
        self.squared = squared
        pairs = torch.cat([self.local_pairs, self.global_pairs])
        kps = torch.cat([self.local_kp, self.global_kp])
        self._need = (int(pairs.max()) + 1 if pairs.numel() else 0,
                      int(kps.max()) + 1 if kps.numel() else 0)  # J, K the indices need
        # set by from_skeleton when keypoints need converting to the canonical layout
        self.keypoint_format: KeypointFormat | None = None
        self.layout: tuple[str, ...] = ()  # canonical layout of a converted format

    @classmethod
    def from_skeleton(cls, skeleton, keypoint_format=None, squared: bool = False
                      ) -> KinePoseLoss:
        """The loss of a skeleton's loss vectors against keypoints of a format.

        Args:
            skeleton: :class:`~kinepose_torch.core.skeleton.Skeleton`.
            keypoint_format: Layout of the keypoints the loss is called with (name or
                :class:`~kinepose_torch.keypoints.formats.KeypointFormat`; default the
                skeleton's own, ``"h36m17"`` for kinepose19). A format that lacks the
                skeleton's target names is mapped onto the canonical H36M-17 layout inside
                :meth:`forward` (differentiably).
            squared: squared angles.
        Raises:
            ValueError: the format cannot supply a keypoint the loss vectors need.
        """
        from ..keypoints.formats import as_format, canonical_names_for, missing_for

        fmt = as_format(keypoint_format or skeleton.config.keypoint_format or "h36m17")
        names = list(fmt.keypoints)
        convert = not set(skeleton.config.targets.values()) <= set(names)
        layout = canonical_names_for(skeleton)
        if convert:
            missing_for(skeleton, fmt)  # raises, naming what the format lacks
            names = list(layout)
        loss = cls(skeleton.local_pairs, skeleton.global_pairs,
                   skeleton.target_indices(names), squared=squared)
        loss.keypoint_format = fmt if convert else None
        loss.layout = layout
        return loss

    def _check_shapes(self, positions: torch.Tensor, keypoints: torch.Tensor,
                      confidence: torch.Tensor | None) -> None:
        """``ValueError`` when ``J`` / ``K`` are too small for the loss vectors' indices."""
        need_j, need_k = self._need
        if positions.dim() < 2 or positions.shape[-1] != 3 or positions.shape[-2] < need_j:
            raise ValueError(f"positions: expected shape (..., J, 3) with J >= {need_j}, got "
                             f"{tuple(positions.shape)}")
        if keypoints.dim() < 2 or keypoints.shape[-1] != 3 or keypoints.shape[-2] < need_k:
            raise ValueError(f"keypoints: expected shape (..., K, 3) with K >= {need_k} (the "
                             f"targets index keypoint {need_k - 1}), got "
                             f"{tuple(keypoints.shape)}")
        if confidence is not None and tuple(confidence.shape) != tuple(keypoints.shape[:-1]):
            raise ValueError(f"confidence: expected shape {tuple(keypoints.shape[:-1])}, got "
                             f"{tuple(confidence.shape)}")

    def target_vectors(self, keypoints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Local ``(..., L, 3)`` and global ``(..., A, 3)`` keypoint vectors."""
        return link_vectors(keypoints, self.local_kp), link_vectors(keypoints, self.global_kp)

    def forward(self, positions: torch.Tensor, keypoints: torch.Tensor,
                confidence: torch.Tensor | None = None) -> torch.Tensor:
        """Per-frame ``L_frame``.

        Args:
            positions: ``(..., J, 3)`` chain joint positions.
            keypoints: ``(..., K, 3)`` keypoints (any scale; NaN = missing).
            confidence: optional ``(..., K)`` weights in [0, 1].
        Returns:
            ``(...)`` loss, radians.
        """
        if self.keypoint_format is not None:
            from ..keypoints.formats import canonical_confidence, to_canonical

            keypoints = to_canonical(keypoints, self.keypoint_format, self.layout)
            if confidence is not None:
                confidence = canonical_confidence(confidence, self.keypoint_format,
                                                  self.layout)
        self._check_shapes(positions, keypoints, confidence)
        kp = keypoints.to(positions.dtype)
        tl, tg, wl, wg = keypoint_directions(kp, self.local_kp, self.global_kp, confidence)
        return link_direction_loss(positions, self.local_pairs, self.global_pairs, tl, tg, wl,
                                   wg, self.squared)
