"""Tensor <-> numpy conversions of the kernels' inputs and outputs (no tensor operation is
dispatched: numpy casts and copies)."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["to_np64", "from_np"]

_NP_DTYPES = {torch.float32: np.float32, torch.float64: np.float64}


def to_np64(x: torch.Tensor, shape: tuple) -> np.ndarray:
    """A CPU tensor as a C-contiguous float64 array of ``shape``."""
    a = (x.detach() if x.requires_grad else x).numpy()
    return np.ascontiguousarray(a.reshape(shape), dtype=np.float64)


def from_np(a: np.ndarray, dtype: torch.dtype, shape: tuple) -> torch.Tensor:
    """A float64 array as a tensor of ``dtype`` and ``shape`` (cast by numpy)."""
    a = a.reshape(shape)
    if dtype in _NP_DTYPES:
        return torch.from_numpy(np.ascontiguousarray(a, dtype=_NP_DTYPES[dtype]))
    return torch.from_numpy(np.ascontiguousarray(a)).to(dtype)
