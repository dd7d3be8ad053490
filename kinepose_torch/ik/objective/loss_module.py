"""``L_frame`` (Eq. 9) as an ``nn.Module`` between a chain's joint positions and keypoints:
a differentiable training loss (gradients flow to both the chain's positions or parameters
and the keypoints). The term itself is :func:`~.terms.link_direction_loss`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from .directions import keypoint_directions, link_vectors
from .terms import link_direction_loss

if TYPE_CHECKING:
    from ...keypoints.formats import KeypointFormat

__all__ = ["KinePoseLoss"]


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
        from ...keypoints.formats import as_format, canonical_names_for, missing_for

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
            from ...keypoints.formats import canonical_confidence, to_canonical

            keypoints = to_canonical(keypoints, self.keypoint_format, self.layout)
            if confidence is not None:
                confidence = canonical_confidence(confidence, self.keypoint_format,
                                                  self.layout)
        self._check_shapes(positions, keypoints, confidence)
        kp = keypoints.to(positions.dtype)
        tl, tg, wl, wg = keypoint_directions(kp, self.local_kp, self.global_kp, confidence)
        return link_direction_loss(positions, self.local_pairs, self.global_pairs, tl, tg, wl,
                                   wg, self.squared)
