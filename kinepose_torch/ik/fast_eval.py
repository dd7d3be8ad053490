"""Forward kinematics and ``L_frame`` without autograd, through numba where it pays.

The fit pipeline evaluates the chain at a solution a few times per call (the solver's loss, the
result's rotations and positions, the stream's basin test). For small batches the torch versions
are dispatch-bound (~80 tensor operations per FK whatever the batch), so on CPU, with numba
installed (the ``fast`` extra) and nothing that needs a gradient, they run the kernels of
:mod:`kinepose_torch.kernels.frames` (float64 inside, the caller's dtype out; tested equal to
torch). Otherwise, and always on CUDA or under autograd, the torch implementation runs.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..core.skeleton import FKOutput, Skeleton
from ..kernels.convert import from_np, to_np64
from ..kernels.support import kernels_enabled
from ..kernels.tables import fk_tables

__all__ = ["fast_eval_applies", "numba_applies", "forward_nograd", "frame_losses_nograd",
           "temporal_energy_nograd", "keypoint_directions_nograd",
           "positions_nograd", "positions_of_array"]


def fast_eval_applies(skeleton: Skeleton, *tensors: torch.Tensor | None) -> bool:
    """Whether the numba kernels may stand in for torch: numba present, CPU tensors, no
    ``torch.func`` transform or compilation, and no gradient wanted (grad mode off, or no
    input nor the skeleton's offsets requiring one)."""
    return numba_applies(skeleton.rest_offsets, *tensors)


def numba_applies(*tensors: torch.Tensor | None) -> bool:
    """:func:`fast_eval_applies` for tensors alone (no skeleton)."""
    if not kernels_enabled("setup") or _traced():
        return False
    need_grad = torch.is_grad_enabled() and any(t is not None and t.requires_grad
                                                for t in tensors)
    return not need_grad and all(t is None or t.device.type == "cpu" for t in tensors)


def _traced() -> bool:
    """Inside ``torch.func`` transforms or ``torch.compile``: tensors without numpy storage."""
    active = getattr(torch._C, "_are_functorch_transforms_active", None)
    compiling = getattr(getattr(torch, "compiler", None), "is_compiling", None)
    return bool((active is not None and active()) or (compiling is not None and compiling()))


def positions_nograd(skeleton: Skeleton, params: torch.Tensor) -> np.ndarray:
    """Joint positions ``(N, J, 3)`` float64 of ``params (..., P)`` (the FK kernel; the
    caller checks :func:`fast_eval_applies`), for :func:`frame_losses_nograd`."""
    return _fk_arrays(skeleton, params)[2]


def positions_of_array(skeleton: Skeleton, params: np.ndarray) -> np.ndarray:
    """:func:`positions_nograd` of float64 parameters ``(N, P)`` already in numpy (the
    fused solver's answer, no tensor round trip): positions ``(N, J, 3)`` float64."""
    from ..kernels.frames import fk_frames

    n, j_n = params.shape[0], skeleton.num_joints
    local, glob = np.empty((n, j_n, 3, 3)), np.empty((n, j_n, 3, 3))
    pos = np.empty((n, j_n, 3))
    fk_frames(np.ascontiguousarray(params, dtype=np.float64), fk_tables(skeleton), local,
              glob, pos)
    return pos


def _cast(x: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """``x.to(dtype)`` where it changes anything (the values the torch path computes with)."""
    return x if x.dtype == dtype else x.to(dtype)


def _fk_arrays(skeleton: Skeleton, params: torch.Tensor
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local and global rotations and positions of ``params (..., P)`` as float64 arrays
    ``(N, J, 3, 3)``, ``(N, J, 3, 3)``, ``(N, J, 3)`` (the numba kernel)."""
    from ..kernels.frames import fk_frames

    n, j_n = math.prod(params.shape[:-1]), skeleton.num_joints
    local, glob = np.empty((n, j_n, 3, 3)), np.empty((n, j_n, 3, 3))
    pos = np.empty((n, j_n, 3))
    fk_frames(to_np64(params, (n, params.shape[-1])), fk_tables(skeleton), local, glob, pos)
    return local, glob, pos


def forward_nograd(skeleton: Skeleton, params: torch.Tensor) -> FKOutput:
    """``skeleton(params)`` (local and global rotations, positions) for ``params (..., P)``,
    by the numba kernel when :func:`fast_eval_applies`, else by torch."""
    if params.shape[-1] != skeleton.num_params or not fast_eval_applies(skeleton, params):
        return skeleton(params)
    lead = params.shape[:-1]
    local, glob, pos = _fk_arrays(skeleton, params)

    def back(a: np.ndarray) -> torch.Tensor:
        return from_np(a, params.dtype, lead + a.shape[1:])

    return FKOutput(local_rotations=back(local), global_rotations=back(glob),
                    positions=back(pos))


def frame_losses_nograd(positions: torch.Tensor | np.ndarray, local_pairs: torch.Tensor,
                        global_pairs: torch.Tensor, target_local: torch.Tensor,
                        target_global: torch.Tensor, weight_local: torch.Tensor,
                        weight_global: torch.Tensor, squared: bool = False) -> torch.Tensor:
    """:func:`~kinepose_torch.ik.objective.link_direction_loss` ``(...)`` of ``positions (...,
    J, 3)`` by the numba kernel (the caller checks :func:`fast_eval_applies`); positions as
    a float64 array ``(N, J, 3)`` (from the FK kernel) take the targets' leading dims and
    dtype."""
    from ..kernels.frames import frame_losses

    if isinstance(positions, np.ndarray):
        lead, dt, pos = target_local.shape[:-2], target_local.dtype, positions
    else:
        lead, dt = positions.shape[:-2], positions.dtype
        pos = to_np64(positions, (math.prod(lead),) + positions.shape[-2:])
    n = math.prod(lead)
    j_n, l_n, a_n = pos.shape[-2], local_pairs.shape[0], global_pairs.shape[0]
    fi = torch.finfo(dt)
    out = np.empty(n)

    def wide(x: torch.Tensor, tail: tuple) -> torch.Tensor:
        return x.expand(lead + tail)

    frame_losses(pos.reshape(n, j_n, 3),
                 np.ascontiguousarray(local_pairs.cpu().numpy()),
                 np.ascontiguousarray(global_pairs.cpu().numpy()).reshape(-1, 2),
                 to_np64(wide(target_local, (l_n, 3)), (n, l_n, 3)),
                 to_np64(wide(target_global, (a_n, 3)), (n, a_n, 3)),
                 to_np64(wide(_cast(weight_local, dt), (l_n,)), (n, l_n)),
                 to_np64(wide(_cast(weight_global, dt), (a_n,)), (n, a_n)), bool(squared),
                 float(fi.eps), float(fi.tiny) ** 0.5, out)
    return from_np(out, dt, lead)


def temporal_energy_nograd(skeleton: Skeleton, params: torch.Tensor,
                           previous: torch.Tensor | None, previous_mask: torch.Tensor | None,
                           temporal_weights: torch.Tensor | None, relative: bool
                           ) -> torch.Tensor:
    """``E_dTheta`` per problem ``(B,)`` as :func:`~kinepose_torch.ik.problem.problem_loss`
    computes it (stitched to ``previous`` where ``previous_mask``, all problems when it is
    None), by the numba kernel (the caller checks :func:`fast_eval_applies`).

    Args:
        skeleton: The chain.
        params: ``(B, M, P)``.
        previous: optional ``(B, P)`` frame before the patch; ``previous_mask`` ``(B,)``.
        temporal_weights: optional ``(B, M-1, J)`` or ``(B, M-1, 3J)`` step multipliers.
        relative: the root's change as its relative rotation (a ``"root"`` joint 0).
    """
    from ..kernels.frames import temporal_energy

    b, m = params.shape[:2]
    j_n = skeleton.num_joints
    angles = to_np64(skeleton.params_to_angles(params), (b, m, j_n, 3))
    if previous is None:
        prev, use = np.zeros((b, j_n, 3)), np.zeros(b, dtype=np.bool_)
    else:
        prev = to_np64(skeleton.params_to_angles(previous.to(params)), (b, j_n, 3))
        use = (np.ones(b, dtype=np.bool_) if previous_mask is None
               else np.ascontiguousarray(previous_mask.cpu().numpy().astype(np.bool_)))
    has_tw = temporal_weights is not None and m > 1
    if has_tw and temporal_weights is not None:
        tw = temporal_weights.to(params)
        tw = tw.reshape(b, m - 1, j_n, 3) if tw.shape[-1] == 3 * j_n else \
            tw[..., None].expand(b, m - 1, j_n, 3)
        tw_np = to_np64(tw, (b, m - 1, j_n, 3))
    else:
        tw_np = np.ones((1, 1, 1, 1))
    out = np.empty(b)
    temporal_energy(angles, prev, use, bool(relative), tw_np, bool(has_tw),
                    float(torch.finfo(params.dtype).tiny) ** 0.5, out)
    return from_np(out, params.dtype, (b,))


def keypoint_directions_nograd(keypoints: torch.Tensor, local_keypoints: torch.Tensor,
                               global_keypoints: torch.Tensor,
                               confidence: torch.Tensor | None = None
                               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`~kinepose_torch.ik.objective.keypoint_directions` by the numba kernel (the caller
    checks :func:`numba_applies`): ``keypoints (..., K, 3)``, ``confidence (..., K)``."""
    from ..kernels.frames import keypoint_directions

    lead, k_n = keypoints.shape[:-2], keypoints.shape[-2]
    n, l_n, a_n = math.prod(lead), local_keypoints.shape[0], global_keypoints.shape[0]
    dt = keypoints.dtype
    fi = torch.finfo(dt)
    tl, tg = np.empty((n, l_n, 3)), np.empty((n, a_n, 3))
    wl, wg = np.empty((n, l_n)), np.empty((n, a_n))
    conf = (np.zeros((1, 1)) if confidence is None
            else to_np64(_cast(confidence, dt).expand(lead + (k_n,)), (n, k_n)))
    keypoint_directions(to_np64(keypoints, (n, k_n, 3)), conf, confidence is not None,
                        np.ascontiguousarray(local_keypoints.cpu().numpy()).reshape(-1, 2),
                        np.ascontiguousarray(global_keypoints.cpu().numpy()).reshape(-1, 2),
                        float(fi.max), float(fi.tiny), tl, tg, wl, wg)

    def back(a: np.ndarray, tail: tuple) -> torch.Tensor:
        return from_np(a, dt, lead + tail)

    return back(tl, (l_n, 3)), back(tg, (a_n, 3)), back(wl, (l_n,)), back(wg, (a_n,))
