"""Jitter of a motion: second differences over time, with and without ground truth.

* :func:`mean_jitter`: the mean magnitude of the second difference ``|x[t+1] - 2 x[t] +
  x[t-1]|`` per frame squared (positions: the norm of the 3-vector; angles: per angle), the
  figure a fit reports when no ground truth exists. Multiply by ``fps**2`` for units per s².
* :func:`accel_error`: SmoothNet's *Accel* error (Zeng et al., ECCV 2022), the mean norm of
  the difference between predicted and ground-truth accelerations, per frame squared.

Both ignore frames where any of the three samples is missing (NaN).
"""

from __future__ import annotations

import torch

__all__ = ["second_difference", "mean_jitter", "accel_error"]


def second_difference(x: torch.Tensor, time_dim: int = -3) -> torch.Tensor:
    """``x[t+1] - 2 x[t] + x[t-1]`` along ``time_dim`` (``T - 2`` entries; NaN stays NaN).

    Args:
        x: ``(..., T, ...)`` samples.
        time_dim: The time axis (default ``-3``: positions ``(..., T, J, 3)``).
    Returns:
        ``(..., T - 2, ...)``.
    Raises:
        ValueError: fewer than 3 frames.
    """
    n = x.shape[time_dim]
    if n < 3:
        raise ValueError(f"x: need at least 3 frames along dim {time_dim}, got {n}")
    a, b, c = (x.narrow(time_dim, s, n - 2) for s in (0, 1, 2))
    return c - 2 * b + a


def mean_jitter(x: torch.Tensor, vector: bool = True) -> float:
    """Mean magnitude of the second difference of a sequence, per frame squared.

    Args:
        x: ``(..., T, N, 3)`` positions (``vector=True``: the norm of each 3-vector's second
            difference) or ``(..., T, N)`` angles (``vector=False``: absolute values).
    Returns:
        The mean over frames, points and leading dims (finite entries only); NaN when there
        are fewer than 3 frames or no finite entry.
    """
    time_dim = -3 if vector else -2
    if x.dim() < -time_dim or x.shape[time_dim] < 3:
        return float("nan")
    d = second_difference(x.detach().to(torch.float64), time_dim)
    mag = torch.linalg.vector_norm(d, dim=-1) if vector else d.abs()
    mag = mag[torch.isfinite(mag)]
    return float(mag.mean()) if mag.numel() else float("nan")


def accel_error(pred: torch.Tensor, gt: torch.Tensor) -> float:
    """SmoothNet's acceleration error: ``mean |Δ²pred - Δ²gt|`` over frames and joints.

    Args:
        pred: ``(..., T, J, 3)`` predicted joint positions.
        gt: ``(..., T, J, 3)`` ground truth, same shape and units.
    Returns:
        Units of the inputs per frame squared (multiply by ``fps**2`` for per s²).
    Raises:
        ValueError: shapes differ or fewer than 3 frames.
    """
    if tuple(pred.shape) != tuple(gt.shape) or pred.dim() < 3 or pred.shape[-1] != 3:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)}: expected equal "
                         "shapes (..., T, J, 3)")
    p = second_difference(pred.detach().to(torch.float64))
    g = second_difference(gt.detach().to(device=pred.device, dtype=torch.float64))
    err = torch.linalg.vector_norm(p - g, dim=-1)
    err = err[torch.isfinite(err)]
    return float(err.mean()) if err.numel() else float("nan")
