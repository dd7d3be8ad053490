"""Keypoint noise models for robustness benchmarks: i.i.d. and lifter-like correlated noise.

A 3D pose lifter's error is not white. Per keypoint it has a **bias** that persists over the
clip (a systematic bone-length / joint-placement error), a slow **drift** (errors correlated
over tens of frames) and frame-to-frame **jitter**. :func:`keypoint_noise` draws either

* ``"iid"``: ``N(0, std^2)`` per coordinate, frame and keypoint; or
* ``"lifter"``: the sum of the three parts, each with variance ``std^2 / 3`` per coordinate
  (so the total RMS per coordinate is ``std`` as for ``"iid"``): bias constant over time,
  drift = white noise smoothed by a Gaussian of ``drift_frames`` standard deviation along
  time (renormalised to its variance), jitter i.i.d.

All draws come from the caller's ``torch.Generator``; shapes ``(..., T, K, 3)``; units those of
the keypoints (``std`` in the same units).
"""

from __future__ import annotations

import math

import torch

__all__ = ["NOISE_KINDS", "keypoint_noise", "smooth_noise"]

NOISE_KINDS = ("iid", "lifter")


def smooth_noise(shape: tuple[int, ...], frames_dim: int, sigma_frames: float,
                 generator: torch.Generator, dtype: torch.dtype = torch.float64,
                 device: torch.device | str | None = None) -> torch.Tensor:
    """Unit-variance Gaussian noise correlated along one dimension.

    White noise convolved with a Gaussian kernel of ``sigma_frames`` standard deviation
    (truncated at 3 sigma, 'valid' over a padded draw so the ends are as random as the
    middle), divided by the kernel's L2 norm so every sample has variance 1.

    Args:
        shape: Output shape.
        frames_dim: The (correlated) time dimension of ``shape``.
        sigma_frames: Correlation length, frames (> 0).
        generator: Source of randomness.
        dtype, device: Of the result (the draw uses ``generator.device``).
    Returns:
        Tensor of ``shape``.
    """
    if not sigma_frames > 0:
        raise ValueError(f"sigma_frames: must be > 0, got {sigma_frames!r}")
    half = max(1, int(math.ceil(3 * sigma_frames)))
    k = torch.arange(-half, half + 1, dtype=torch.float64)
    kern = torch.exp(-0.5 * (k / sigma_frames) ** 2)
    kern = kern / kern.norm()
    dim = frames_dim % len(shape)
    t_n = shape[dim]
    big = list(shape)
    big[dim] = t_n + 2 * half
    white = torch.randn(big, generator=generator, dtype=torch.float64, device=generator.device)
    x = white.movedim(dim, -1)
    lead = x.shape[:-1]
    out = torch.nn.functional.conv1d(x.reshape(-1, 1, x.shape[-1]),
                                     kern.to(x.device).reshape(1, 1, -1))
    out = out.reshape(lead + (t_n,)).movedim(-1, dim)
    return out.to(dtype=dtype, device=device)


def keypoint_noise(keypoints: torch.Tensor, std: float, kind: str = "iid",
                   generator: torch.Generator | None = None, drift_frames: float = 10.0
                   ) -> torch.Tensor:
    """Noise to add to keypoints ``(..., T, K, 3)`` (see module doc).

    Args:
        keypoints: ``(..., T, K, 3)`` (only the shape, dtype and device are used).
        std: RMS per coordinate, keypoint units (>= 0).
        kind: ``"iid"`` or ``"lifter"``.
        generator: Source of randomness (default: a CPU generator seeded with 0).
        drift_frames: Correlation length of the lifter drift, frames.
    Returns:
        Noise of ``keypoints``' shape, dtype and device.
    Raises:
        ValueError: unknown ``kind``, negative ``std``, or a shape without ``(T, K, 3)``.
    """
    if kind not in NOISE_KINDS:
        raise ValueError(f"kind: one of {NOISE_KINDS}, got {kind!r}")
    if not (isinstance(std, (int, float)) and std >= 0):
        raise ValueError(f"std: a number >= 0, got {std!r}")
    if keypoints.dim() < 3 or keypoints.shape[-1] != 3:
        raise ValueError(f"keypoints: expected shape (..., T, K, 3), got "
                         f"{tuple(keypoints.shape)}")
    g = generator if generator is not None else torch.Generator().manual_seed(0)
    shape = tuple(keypoints.shape)
    f64, dev = torch.float64, g.device
    if kind == "iid":
        out = std * torch.randn(shape, generator=g, dtype=f64, device=dev)
    else:
        part = std / math.sqrt(3.0)
        bias_shape = shape[:-3] + (1,) + shape[-2:]
        bias = torch.randn(bias_shape, generator=g, dtype=f64, device=dev)
        drift = smooth_noise(shape, -3, drift_frames, g)
        jitter = torch.randn(shape, generator=g, dtype=f64, device=dev)
        out = part * (bias + drift + jitter)
    return out.to(dtype=keypoints.dtype, device=keypoints.device)
