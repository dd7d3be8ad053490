"""A start for a whole clip: the analytic init with the bend plane of straight limbs carried.

:func:`~kinepose_torch.ik.initialization.analytic_init` fixes the twist of a bent limb (hip,
shoulder) from the plane of its two links, and fades that out as the limb straightens:
there the twist is not seen by any keypoint and the start takes the minimal swing, which
can be anywhere up to 180 deg from the twist of the bent frames around it. A sequence
solve started there has to turn the twist of a whole straight phase back through a range
where the data term of the neighbouring, slightly bent frames pushes against it, and often
stops in the wrong branch (a local minimum; ``experiments/robust_decompose.py`` measures it:
the same objective solved from the ground truth ends lower and closer).

This module gives the start of a clip the twist its neighbours imply instead:

* per limb and frame, the unit normal of the two target links' plane, in the frame of the
  limb's parent joint (from a first analytic init), where the limb is clearly bent
  (``sin(bend) >= HINGE_SIN_BENT``);
* for the other frames, that normal interpolated in time between the nearest clearly bent
  frames before and after (the nearest one at the ends of the clip), blended with the
  frame's own normal by its bend ramp and made perpendicular to the upper link;
* the init run again with the lower link's target of those frames replaced by a direction
  bent by ``asin(HINGE_SIN_BENT)`` (~8.6 deg) in that plane, which gives the hinge plane its
  full weight. The hinge angle of those frames then starts <= 8.6 deg from its value, which
  the data determine; the solver corrects it.

Frames with a missing link, and limbs never clearly bent in a clip, keep the plain init.
"""

from __future__ import annotations

import math

import torch

from ..core.skeleton import Skeleton
from .fast_eval import forward_nograd
from .gaps import nearest_frames
from .initialization import HINGE_SIN_BENT, HINGE_SIN_STRAIGHT, analytic_init, hinge_links

__all__ = ["sequence_init", "carried_bend_targets"]

_MIN_BLEND = 0.1  # |interpolated normal| below this (opposite neighbours): take the nearer


def _unit(x: torch.Tensor) -> torch.Tensor:
    return x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)


@torch.no_grad()
def carried_bend_targets(skeleton: Skeleton, params: torch.Tensor, target_local: torch.Tensor,
                         weight_local: torch.Tensor) -> torch.Tensor:
    """Local targets ``(B, T, L, 3)`` whose nearly straight limbs are bent in the carried plane.

    Args:
        skeleton: The chain.
        params: ``(B, T, P)`` a first start (:func:`analytic_init`): it gives the frames of
            the limbs' parents.
        target_local: ``(B, T, L, 3)`` unit target directions of the local loss vectors.
        weight_local: ``(B, T, L)`` their weights (0 = missing).
    Returns:
        ``target_local`` with the lower link of some limbs' frames replaced (a copy where
        anything changes).
    """
    links = hinge_links(skeleton)
    if not links or target_local.shape[-3] < 2:
        return target_local
    glob = forward_nograd(skeleton, params).global_rotations  # (B, T, J, 3, 3)
    out: torch.Tensor | None = None  # a copy once anything changes
    sin_b, cos_b = HINGE_SIN_BENT, math.sqrt(1.0 - HINGE_SIN_BENT ** 2)
    t_n = target_local.shape[-3]
    for parent, upper, lower in links:
        u, f = target_local[..., upper, :], target_local[..., lower, :]
        seen = (weight_local[..., upper] > 0) & (weight_local[..., lower] > 0)
        n = torch.linalg.cross(u, f)
        s = n.norm(dim=-1)
        ok = seen & (s >= HINGE_SIN_BENT)
        todo = seen & ~ok
        if not bool(todo.any()) or not bool(ok.any()):
            continue
        frame = glob[..., parent, :, :]  # (B, T, 3, 3)
        n_par = (frame.transpose(-1, -2) @ _unit(n)[..., None])[..., 0]  # in the parent frame
        before, after = nearest_frames(ok)
        has_b, has_a = before >= 0, after < t_n
        nb = n_par.gather(-2, before.clamp_min(0)[..., None].expand(n_par.shape))
        na = n_par.gather(-2, after.clamp_max(t_n - 1)[..., None].expand(n_par.shape))
        idx = torch.arange(t_n, device=u.device).to(u.dtype)
        span = (after - before).clamp_min(1).to(u.dtype)
        a = ((idx - before.to(u.dtype)) / span).clamp(0, 1)
        a = torch.where(has_b & has_a, a, torch.where(has_a, 1.0, 0.0).to(u.dtype))
        blend = (1 - a)[..., None] * nb + a[..., None] * na
        near = torch.where((a < 0.5)[..., None], nb, na)
        blend = torch.where((blend.norm(dim=-1) < _MIN_BLEND)[..., None], near, blend)
        carried = (frame @ _unit(blend)[..., None])[..., 0]  # back to the world frame
        ramp = ((s - HINGE_SIN_STRAIGHT) / (HINGE_SIN_BENT - HINGE_SIN_STRAIGHT)).clamp(0, 1)
        m = ramp[..., None] * _unit(n) + (1 - ramp)[..., None] * carried
        m = m - (m * u).sum(-1, keepdim=True) * u  # perpendicular to the upper link
        good = todo & (m.norm(dim=-1) > _MIN_BLEND)
        bent = cos_b * u + sin_b * torch.linalg.cross(_unit(m), u)
        if out is None:
            out = target_local.clone()
        out[..., lower, :] = torch.where(good[..., None], bent, f)
    return target_local if out is None else out


@torch.no_grad()
def sequence_init(skeleton: Skeleton, target_local: torch.Tensor, weight_local: torch.Tensor,
                  target_global: torch.Tensor, weight_global: torch.Tensor) -> torch.Tensor:
    """Start ``(B, T, P)`` of clips ``(B, T, ...)`` (the targets of
    :func:`~kinepose_torch.ik.initialization.analytic_init`): the analytic init, with the
    twist of nearly straight limbs carried from the clearly bent frames around them
    (:func:`carried_bend_targets`). One frame (``T = 1``): the plain analytic init."""
    first = analytic_init(skeleton, target_local, weight_local, target_global, weight_global)
    bent = carried_bend_targets(skeleton, first, target_local, weight_local)
    if bent is target_local:
        return first
    return analytic_init(skeleton, bent, weight_local, target_global, weight_global)
