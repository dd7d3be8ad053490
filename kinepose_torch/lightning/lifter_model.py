"""``TemporalLifter``: a VideoPose3D-style temporal convolution lifting 2D keypoints to 3D.

The network of Pavllo et al. (CVPR 2019, "3D human pose estimation in video with temporal
convolutions and semi-supervised training"), small: an expanding 1-D convolution over the 2D
keypoints of ``filter_widths[0]`` frames, then residual blocks whose dilated convolution has
dilation ``prod(filter_widths[:i])`` followed by a 1x1 convolution (batch norm, ReLU,
dropout after each), and a 1x1 convolution to the 3D keypoints. With ``filter_widths=(3, 3,
3)`` the receptive field is 27 frames. The convolutions are unpadded: ``T + R - 1`` input
frames give ``T`` output frames (each output frame sees the ``R`` input frames centred on
it), so a window of output frames is one forward pass and a whole clip is one forward pass
over its edge-padded 2D sequence (:meth:`TemporalLifter.lift_clip`).
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["TemporalLifter"]


class TemporalLifter(nn.Module):
    """2D keypoint sequences in, root-relative 3D keypoints out.

    Args:
        num_keypoints: ``K`` (17: the canonical H36M-17 layout).
        in_features: Features per input keypoint: 2 (``u, v``) or 3 (``u, v`` and a
            visibility flag; a dropped detection is ``(0, 0, 0)``).
        channels: Width of every hidden layer.
        filter_widths: Temporal kernel of each layer (odd); the receptive field is their
            product.
        dropout: Dropout after each hidden layer.
        root: Index of the root keypoint, whose output is held at the origin (``None``: not
            held).
    Raises:
        ValueError: an even or non-positive filter width, or a non-positive size.
    """

    def __init__(self, num_keypoints: int = 17, in_features: int = 3, channels: int = 128,
                 filter_widths: tuple[int, ...] | list[int] = (3, 3, 3), dropout: float = 0.1,
                 root: int | None = 0):
        super().__init__()
        widths = tuple(int(w) for w in filter_widths)
        if not widths or any(w < 1 or w % 2 == 0 for w in widths):
            raise ValueError(f"filter_widths: odd positive kernels, got {list(filter_widths)}")
        if num_keypoints < 1 or channels < 1 or in_features not in (2, 3):
            raise ValueError(f"num_keypoints / channels must be >= 1 and in_features 2 or 3, "
                             f"got {num_keypoints} / {channels} / {in_features}")
        if not 0 <= dropout < 1:
            raise ValueError(f"dropout: must be in [0, 1), got {dropout}")
        self.num_keypoints, self.in_features, self.root = num_keypoints, in_features, root
        self.filter_widths = widths
        self.receptive_field = math.prod(widths)
        self.expand = nn.Sequential(
            nn.Conv1d(num_keypoints * in_features, channels, widths[0], bias=False),
            nn.BatchNorm1d(channels), nn.ReLU(), nn.Dropout(dropout))
        self.blocks = nn.ModuleList()
        self.pads: list[int] = []
        dilation = widths[0]
        for w in widths[1:]:
            self.pads.append((w - 1) * dilation // 2)
            self.blocks.append(nn.Sequential(
                nn.Conv1d(channels, channels, w, dilation=dilation, bias=False),
                nn.BatchNorm1d(channels), nn.ReLU(), nn.Dropout(dropout),
                nn.Conv1d(channels, channels, 1, bias=False),
                nn.BatchNorm1d(channels), nn.ReLU(), nn.Dropout(dropout)))
            dilation *= w
        self.shrink = nn.Conv1d(channels, num_keypoints * 3, 1)

    def forward(self, keypoints_2d: torch.Tensor) -> torch.Tensor:
        """Lift a batch of 2D sequences.

        Args:
            keypoints_2d: ``(B, T + R - 1, K, F)`` normalised image coordinates (and
                visibility), ``R`` the receptive field.
        Returns:
            ``(B, T, K, 3)`` root-relative 3D keypoints in the camera frame (metres).
        Raises:
            ValueError: wrong shape or fewer than ``R`` frames.
        """
        x = keypoints_2d
        if x.dim() != 4 or tuple(x.shape[-2:]) != (self.num_keypoints, self.in_features):
            raise ValueError(f"keypoints_2d: expected (B, T, {self.num_keypoints}, "
                             f"{self.in_features}), got {tuple(x.shape)}")
        if x.shape[1] < self.receptive_field:
            raise ValueError(f"keypoints_2d: at least {self.receptive_field} frames (the "
                             f"receptive field), got {x.shape[1]}")
        B, T_in = x.shape[:2]
        h = self.expand(x.reshape(B, T_in, -1).transpose(1, 2))
        for pad, block in zip(self.pads, self.blocks, strict=True):
            h = h[:, :, pad:h.shape[2] - pad] + block(h)
        out = self.shrink(h).transpose(1, 2).reshape(B, -1, self.num_keypoints, 3)
        if self.root is not None:
            out = out - out[:, :, self.root:self.root + 1]
        return out

    def lift_clip(self, keypoints_2d: torch.Tensor) -> torch.Tensor:
        """Lift whole clips: edge-pad ``R // 2`` frames on each side, one forward pass.

        Args:
            keypoints_2d: ``(T, K, F)`` or ``(B, T, K, F)``.
        Returns:
            ``(T, K, 3)`` or ``(B, T, K, 3)``: one 3D pose per input frame.
        """
        single = keypoints_2d.dim() == 3
        x = keypoints_2d[None] if single else keypoints_2d
        half = self.receptive_field // 2
        if x.dim() != 4 or x.shape[1] < 1:
            raise ValueError(f"keypoints_2d: expected (T, K, F) or (B, T, K, F), got "
                             f"{tuple(keypoints_2d.shape)}")
        idx = torch.arange(-half, x.shape[1] + half, device=x.device).clamp(0, x.shape[1] - 1)
        out = self(x[:, idx])
        return out[0] if single else out
