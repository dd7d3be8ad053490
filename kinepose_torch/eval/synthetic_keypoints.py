"""Keypoints of a synthetic ground-truth motion (used by :mod:`.synthetic`).

:func:`keypoints_from_fk` places each keypoint at the FK position of the joint that targets
it; ``"Nose"``, which has no chain joint, is a point rigidly carried by the head segment (the
Neck joint's frame), at rest halfway from Neck to Head and 0.9 head-segment lengths forward.
:func:`realistic_keypoints` adds the optional realism of :func:`.synthetic.generate_sequences`:
per-frame limb-length jitter (directions kept), a global scale and Gaussian noise, all drawn
from the caller's ``torch.Generator``. Shapes ``(..., J, 3)`` in, ``(..., K, 3)`` out, in the
skeleton's frame and units.
"""

from __future__ import annotations

from typing import Any

import torch

from ..core.skeleton import Skeleton

__all__ = ["keypoints_from_fk", "realistic_keypoints"]

_NOSE_UP = 0.5  # the Nose at rest: this fraction of the way from Neck to Head,
_NOSE_FORWARD = 0.9  # and this many head-segment lengths forward


def keypoints_from_fk(skeleton: Skeleton, global_rotations: torch.Tensor,
                      positions: torch.Tensor, keypoint_names: tuple[str, ...] | list[str]
                      ) -> torch.Tensor:
    """Keypoints ``(..., K, 3)`` from FK output: each joint's position at its target keypoint.

    ``"Nose"`` (no chain joint) is carried by the Neck frame (see module doc). Other names
    without a joint are NaN.

    Args:
        skeleton: The chain.
        global_rotations: ``(..., J, 3, 3)``.
        positions: ``(..., J, 3)``.
        keypoint_names: ``K`` names.
    """
    by_kp = {kp: skeleton.index(j) for j, kp in skeleton.config.targets.items()}
    nan = torch.full_like(positions[..., 0, :], float("nan"))
    cols = []
    for name in keypoint_names:
        if name in by_kp:
            cols.append(positions[..., by_kp[name], :])
        elif name == "Nose" and {"Neck", "Head"} <= set(skeleton.joint_names):
            cols.append(_nose(skeleton, global_rotations, positions))
        else:
            cols.append(nan)
    return torch.stack(cols, dim=-2)


def _nose(skeleton: Skeleton, g: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    n, h = skeleton.index("Neck"), skeleton.index("Head")
    rest_p = skeleton.rest_positions.to(p)
    seg = rest_p[h] - rest_p[n]
    fwd = torch.tensor([1.0, 0.0, 0.0], dtype=p.dtype, device=p.device)
    offset_rest = _NOSE_UP * seg + _NOSE_FORWARD * seg.norm() * fwd  # global rest coordinates
    carry = g[..., n, :, :] @ skeleton.rest_rotations.to(p)[n].transpose(-1, -2)
    return p[..., n, :] + (carry @ offset_rest[:, None])[..., 0]


def realistic_keypoints(sk: Skeleton, g_rot: torch.Tensor, pos: torch.Tensor,
                        names: tuple[str, ...], g: torch.Generator, noise_std: float,
                        limb_jitter: float, scale: float | tuple[float, float]
                        ) -> torch.Tensor:
    """FK keypoints with optional limb-length jitter, global scale and noise.

    Args:
        sk: The chain.
        g_rot: ``(S, T, J, 3, 3)`` global joint rotations.
        pos: ``(S, T, J, 3)`` joint positions (skeleton units).
        names: Keypoint names of the output format.
        g: Generator of every random draw (its device is the output's).
        noise_std: Gaussian noise, in skeleton units before scaling (0: none).
        limb_jitter: Relative per-frame limb-length jitter (0: none).
        scale: A global factor, or ``(lo, hi)`` for one uniform factor per sequence.
    Returns:
        ``(S, T, K, 3)`` float64 keypoints.
    """
    kp = keypoints_from_fk(sk, g_rot, pos, names)
    kw: dict[str, Any] = dict(generator=g, dtype=torch.float64, device=g.device)
    if limb_jitter > 0:
        eps = 1.0 + limb_jitter * torch.randn(pos.shape[:-1], **kw)  # (S, T, J)
        new = [pos[..., 0, :]]
        for j in range(1, sk.num_joints):  # parents precede children
            p = sk.parents[j]
            new.append(new[p] + eps[..., j, None] * (pos[..., j, :] - pos[..., p, :]))
        jittered = torch.stack(new, -2)
        kp_j = keypoints_from_fk(sk, g_rot, jittered, names)
        if "Nose" in names and "Neck" in sk.joint_names:  # carried by the jittered neck
            k, n = names.index("Nose"), sk.index("Neck")
            e = 1.0 + limb_jitter * torch.randn(pos.shape[:-2], **kw)
            kp_j[..., k, :] = jittered[..., n, :] + e[..., None] * (kp[..., k, :] -
                                                                    pos[..., n, :])
        kp = kp_j
    if isinstance(scale, tuple):
        lo, hi = scale
        s = lo + (hi - lo) * torch.rand(kp.shape[0], **kw)
        kp = kp * s[:, None, None, None]
    elif scale != 1.0:
        kp = kp * scale
    if noise_std > 0:
        sig = noise_std * (s[:, None, None, None] if isinstance(scale, tuple) else scale)
        kp = kp + sig * torch.randn(kp.shape, **kw)
    return kp
