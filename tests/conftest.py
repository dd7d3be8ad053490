"""Shared fixtures: dtype, device, the kinepose19 skeleton, and H36M keypoints from params."""

from __future__ import annotations

import pytest
import torch

from kinepose_torch.core.skeleton import Skeleton, load_skeleton
from kinepose_torch.keypoints.formats import load_keypoint_format

_DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.fixture(params=[torch.float32, torch.float64], ids=["float32", "float64"])
def dtype(request) -> torch.dtype:
    """Both floating dtypes."""
    return request.param


@pytest.fixture(params=_DEVICES)
def device(request) -> torch.device:
    """CPU, and the current CUDA device when one is available (never a hard-coded index)."""
    return torch.device(request.param)


@pytest.fixture(scope="session")
def skeleton64() -> Skeleton:
    """The paper chain in float64 (shared, do not mutate)."""
    return load_skeleton("kinepose19", dtype=torch.float64)


@pytest.fixture
def skeleton(skeleton64) -> Skeleton:
    """The paper chain (kinepose19), float64 buffers."""
    return skeleton64


@pytest.fixture(scope="session")
def h36m_names() -> tuple[str, ...]:
    """The 17 Human3.6M keypoint names in file order."""
    return load_keypoint_format("h36m17").keypoints


def random_params(skeleton: Skeleton, shape: tuple[int, ...], generator: torch.Generator,
                  dtype: torch.dtype = torch.float64, margin: float = 0.0) -> torch.Tensor:
    """Uniform parameters inside the ROM box (root: rotation vector of norm < 2).

    Args:
        shape: batch shape; returns ``shape + (P,)``.
        margin: fraction of each ROM range kept free at both ends.
    """
    u = torch.rand(shape + (skeleton.num_params,), generator=generator, dtype=torch.float64)
    lo = skeleton.lower.to(torch.float64)
    hi = skeleton.upper.to(torch.float64)
    root = ~torch.isfinite(lo)
    lo = torch.where(root, torch.full_like(lo, -1.1), lo)
    hi = torch.where(root, torch.full_like(hi, 1.1), hi)
    u = margin + (1 - 2 * margin) * u
    return (lo + (hi - lo) * u).to(dtype)


def h36m_keypoints(skeleton: Skeleton, params: torch.Tensor, names: tuple[str, ...],
                   scale: float = 1.0) -> torch.Tensor:
    """H36M-17 keypoints ``(..., 17, 3)`` at the chain's joint positions for ``params (..., P)``.

    Keypoints without a chain joint (Nose) are put midway between Neck and Head.
    """
    pos = skeleton(params).positions
    by_kp = {kp: skeleton.index(j) for j, kp in skeleton.config.targets.items()}
    cols = []
    for n in names:
        if n in by_kp:
            cols.append(pos[..., by_kp[n], :])
        else:
            cols.append(0.5 * (pos[..., skeleton.index("Neck"), :]
                               + pos[..., skeleton.index("Head"), :]))
    return torch.stack(cols, dim=-2) * scale


@pytest.fixture
def make_keypoints(h36m_names):
    """``make_keypoints(skeleton, params, scale=1.0) -> (..., 17, 3)`` H36M keypoints."""

    def _make(skeleton: Skeleton, params: torch.Tensor, scale: float = 1.0) -> torch.Tensor:
        return h36m_keypoints(skeleton, params, h36m_names, scale)

    return _make


@pytest.fixture
def make_params():
    """``make_params(skeleton, shape, generator, dtype=float64, margin=0.0) -> (*shape, P)``."""
    return random_params


@pytest.fixture
def gen() -> torch.Generator:
    """A seeded CPU generator."""
    return torch.Generator().manual_seed(0)


def without_setup_kernels(patch) -> None:
    """Make the analytic-init, frame and input kernels (not the fused LM's) report
    unavailable, as without numba (``patch``: a pytest ``MonkeyPatch`` or its ``context()``;
    undone with it)."""
    from kinepose_torch.kernels import support

    patch.setattr(support, "_OFF", support._OFF | {"setup"})
