"""Outlier keypoints: single detections that leave their own trajectory.

A lifter now and then puts one keypoint far off for a frame or two (a wrist 50 m away, a knee
swapped with the other for one frame). The fit compares link directions, so such a keypoint
turns its links and the joints that own them; treated as missing instead, the temporal term
bridges it as any gap (:mod:`kinepose_torch.ik.gaps`).

:func:`detect_outliers` flags, per frame and keypoint:

* **trajectory** — a Hampel filter on each coordinate: the keypoint lies more than
  ``threshold`` robust scales from the median of its own trajectory in a window of
  ``2 * window + 1`` frames; the scale is ``1.4826 * MAD`` of the window (so fast motion,
  whose window spreads wide, is not flagged) plus a floor of ``floor`` times the subject's
  size (the median distance of the keypoints from their per-frame median): with the
  defaults a keypoint must leave its trajectory by more than ~0.6 m at an adult's size, more
  than a limb moves when it straightens from one frame to the next (the paper protocol's
  extended phases);
* **bone length** — with ``pairs``: a link whose length leaves the median of its window by
  more than ``bone_change`` of that median and more than ``threshold`` robust scales (the
  window's MAD, at least the whole clip's: a link keeps its length); the end of the link
  that is further from its own trajectory is flagged.

A window needs at least ``min_frames`` finite samples to judge; missing (NaN) keypoints are
never flagged. Everything is batched over leading dims and keypoints (no loop over frames).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["OutlierOptions", "detect_outliers", "DEFAULT_OUTLIER_THRESHOLD"]

_MAD_TO_STD = 1.4826
DEFAULT_OUTLIER_THRESHOLD = 8.0
"""Robust scales (MAD-based standard deviations) beyond which a keypoint is an outlier."""


@dataclass(frozen=True)
class OutlierOptions:
    """Settings of :func:`detect_outliers`. With the defaults no keypoint is flagged in the
    shared real clips (VideoPose3D 900 frames, CMU 01_01, the 169 Bandai clips) nor in the
    noise-free paper protocol; a wrist or knee 0.7 m off for one frame is.

    Attributes:
        threshold: Robust scales beyond the local median (> 0).
        window: Half-width of the window in frames (>= 1).
        floor: Floor of the scale, as a fraction of the subject's size (>= 0).
        bone_change: Relative length change of a link that counts as sudden (> 0).
        min_frames: Finite samples a window needs (>= 3).
    """

    threshold: float = DEFAULT_OUTLIER_THRESHOLD
    window: int = 4
    floor: float = 0.3
    bone_change: float = 0.2
    min_frames: int = 5

    def __post_init__(self) -> None:
        checks = (("threshold", self.threshold > 0), ("window", self.window >= 1),
                  ("floor", self.floor >= 0), ("bone_change", self.bone_change > 0),
                  ("min_frames", self.min_frames >= 3))
        for name, ok in checks:
            if not ok:
                raise ValueError(f"OutlierOptions.{name}: out of range, got "
                                 f"{getattr(self, name)!r}")


def _windows(x: torch.Tensor, w: int) -> torch.Tensor:
    """``(B, T, ...)`` -> ``(B, T, ..., 2w+1)``: each frame's window, NaN past the ends."""
    pad = torch.full((x.shape[0], w) + tuple(x.shape[2:]), float("nan"), dtype=x.dtype,
                     device=x.device)
    return torch.cat([pad, x, pad], 1).unfold(1, 2 * w + 1, 1)


def _hampel(x: torch.Tensor, w: int, min_frames: int) -> tuple[torch.Tensor, torch.Tensor,
                                                                 torch.Tensor]:
    """Local median, robust scale and the count of finite samples of each frame's window."""
    win = _windows(x, w)
    med = win.nanmedian(-1).values
    mad = (win - med[..., None]).abs().nanmedian(-1).values
    count = torch.isfinite(win).sum(-1)
    return med, _MAD_TO_STD * mad, count >= min_frames


def detect_outliers(points: torch.Tensor, pairs: torch.Tensor | None = None,
                    options: OutlierOptions | None = None) -> torch.Tensor:
    """Keypoints that leave a robust local fit of their own trajectory.

    Args:
        points: ``(..., T, K, 3)`` keypoints, any units (NaN = missing).
        pairs: optional ``(L, 2)`` keypoint indices of links for the bone-length test.
        options: :class:`OutlierOptions` (default: its defaults).
    Returns:
        ``(..., T, K)`` bool, True where a keypoint is an outlier (never where it is NaN).
    Raises:
        ValueError: ``points`` is not ``(..., T, K, 3)``.
    """
    opts = options or OutlierOptions()
    if points.dim() < 3 or points.shape[-1] != 3:
        raise ValueError(f"points: expected shape (..., T, K, 3), got {tuple(points.shape)}")
    lead = tuple(points.shape[:-3])
    x = points.detach().to(torch.float64).reshape((-1,) + tuple(points.shape[-3:]))
    finite = torch.isfinite(x).all(-1)  # (B, T, K)
    x = torch.where(finite[..., None], x, torch.full_like(x, float("nan")))
    centre = x.nanmedian(dim=-2, keepdim=True).values
    spread = torch.linalg.vector_norm(x - centre, dim=-1)  # (B, T, K)
    size = spread.flatten(1).nanmedian(-1).values.nan_to_num(nan=0.0)  # (B,)
    floor = (opts.floor * size)[:, None, None, None]
    med, scale, enough = _hampel(x, opts.window, opts.min_frames)
    z = ((x - med).abs() / (scale + floor).clamp_min(1e-300)).amax(-1)  # (B, T, K)
    z = torch.where(enough.all(-1) & finite, z, torch.zeros_like(z))
    out = z > opts.threshold
    if pairs is not None and pairs.numel():
        pairs = pairs.to(x.device)
        length = torch.linalg.vector_norm(x[..., pairs[:, 1], :] - x[..., pairs[:, 0], :],
                                          dim=-1)  # (B, T, L)
        lmed, lscale, lok = _hampel(length, opts.window, opts.min_frames)
        jump = (length - lmed).abs()  # scale: the window's, at least the whole clip's
        lscale = torch.maximum(lscale, _MAD_TO_STD * jump.nanmedian(dim=1, keepdim=True).values)
        sudden = lok & (jump > opts.bone_change * lmed) & (jump > opts.threshold * lscale)
        za, zb = z[..., pairs[:, 0]], z[..., pairs[:, 1]]
        blame = torch.where(za >= zb, pairs[:, 0], pairs[:, 1]).expand_as(sudden)
        flat = torch.zeros(out.shape, dtype=torch.long, device=out.device)
        flat.scatter_add_(-1, blame, sudden.to(torch.long))
        out = out | ((flat > 0) & finite)
    return out.reshape(lead + tuple(out.shape[-2:]))
