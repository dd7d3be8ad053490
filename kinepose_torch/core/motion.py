"""Motion quantities from rotation and position sequences: velocities, rotation conversions.

Pure, batched functions (no loop over frames except :func:`unwrap_euler`, which is
sequential by nature and runs over small arrays at export time). Time runs along dim ``-4``
of rotations ``(..., T, J, 3, 3)`` or ``-3`` of sequences ``(..., T, 3, 3)`` as stated per
function. Radians and seconds.
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING

import numpy as np
import torch

from .rotations import euler_twin, rotmat_to_euler, rotmat_to_rotvec

if TYPE_CHECKING:  # annotations only: no import cycle whatever skeleton.py imports
    from .skeleton import Skeleton

__all__ = [
    "check_fps",
    "angular_velocity",
    "linear_velocity",
    "global_to_local_rotations",
    "local_rotations_to_angles",
    "complete_motion",
    "unwrap_euler",
]


def check_fps(fps: float, where: str = "fps") -> float:
    """``fps`` (frames per second) as a float; ``ValueError`` (naming ``where``, e.g. a file's
    key) unless a finite positive real number (not a bool)."""
    try:
        ok = (isinstance(fps, numbers.Real) and not isinstance(fps, (bool, np.bool_))
              and math.isfinite(fps) and fps > 0)
    except OverflowError:  # an int too large for a float
        ok = False
    if not ok:
        raise ValueError(f"{where}: the frame rate must be a positive number, got "
                         f"{str(fps)[:40]!r}")
    return float(fps)


def _dt(fps: float) -> float:
    return 1.0 / check_fps(fps)


def angular_velocity(rotations: torch.Tensor, fps: float, frame: str = "world",
                     time_dim: int = -4) -> torch.Tensor:
    """Angular velocity of rotation sequences, rad/s.

    Central differences on SO(3): ``w_t = log(R_{t+1} R_{t-1}^T) / (2 dt)`` (``frame="world"``,
    the spatial velocity, ``dR/dt = [w]x R``) or ``log(R_{t-1}^T R_{t+1}) / (2 dt)``
    (``frame="body"``, in the rotating frame, ``dR/dt = R [w]x``); one-sided at the two ends.
    Exact for a constant angular velocity while ``|w| * 2 dt < pi``.

    Given global joint rotations, "world" is each joint's angular velocity in the global
    frame. Given local reorientations ``R_j``, it is the velocity of joint j relative to its
    parent, written in j's rest frame.

    Args:
        rotations: ``(..., T, J, 3, 3)`` (default ``time_dim=-4``) or ``(..., T, 3, 3)`` with
            ``time_dim=-3``.
        fps: Frames per second.
        frame: ``"world"`` or ``"body"``.
        time_dim: The time axis, counted from the end (-3 or -4).
    Returns:
        ``rotations.shape[:-2] + (3,)`` rad/s; zeros when ``T == 1``.
    """
    if frame not in ("world", "body"):
        raise ValueError(f"frame must be 'world' or 'body', got {frame!r}")
    if time_dim not in (-3, -4):
        raise ValueError(f"time_dim must be -3 or -4, got {time_dim!r}")
    if rotations.dim() < -time_dim or tuple(rotations.shape[-2:]) != (3, 3):
        want = "(..., T, J, 3, 3)" if time_dim == -4 else "(..., T, 3, 3)"
        raise ValueError(f"rotations: expected {want}, got {tuple(rotations.shape)}")
    dt = _dt(fps)
    tdim = time_dim
    n = rotations.shape[tdim]
    if n < 2:
        return rotations.new_zeros(rotations.shape[:-2] + (3,))
    r = rotations.movedim(tdim, 0)  # (T, ..., 3, 3)
    nxt = torch.cat([r[1:], r[-1:]], dim=0)
    prv = torch.cat([r[:1], r[:-1]], dim=0)
    steps = torch.full((n,), 2.0, dtype=r.dtype, device=r.device)
    steps[0] = steps[-1] = 1.0
    rel = nxt @ prv.transpose(-1, -2) if frame == "world" else prv.transpose(-1, -2) @ nxt
    w = rotmat_to_rotvec(rel) / (steps * dt).reshape((n,) + (1,) * (r.dim() - 2))
    return w.movedim(0, tdim + 1)


def linear_velocity(positions: torch.Tensor, fps: float) -> torch.Tensor:
    """Velocity of points ``(..., T, J, 3)`` (central differences, one-sided at the ends).

    Returns:
        Same shape, in position units per second; zeros when ``T == 1``.
    """
    if positions.dim() < 3 or positions.shape[-1] != 3:
        raise ValueError(f"positions: expected (..., T, J, 3), got {tuple(positions.shape)}")
    dt = _dt(fps)
    if positions.shape[-3] < 2:
        return torch.zeros_like(positions)
    return torch.gradient(positions, spacing=dt, dim=-3, edge_order=1)[0]


def global_to_local_rotations(skeleton: Skeleton, global_rotations: torch.Tensor) -> torch.Tensor:
    """Invert FK for rotations: ``R_j = (G_parent L_j)^T G_j`` (root: ``L_0^T G_0``).

    Args:
        skeleton: A :class:`~kinepose_torch.core.skeleton.Skeleton`.
        global_rotations: ``(..., J, 3, 3)``.
    Returns:
        ``(..., J, 3, 3)`` reorientations in each joint's rest frame.
    """
    skeleton.check_joint_tensor(global_rotations, "global_rotations", (3, 3))
    g = global_rotations
    eye = torch.eye(3, dtype=g.dtype, device=g.device).expand(g.shape[:-3] + (1, 3, 3))
    par = torch.tensor([max(p, 0) for p in skeleton.parents], device=g.device)
    g_par = g.index_select(-3, par)
    g_par = torch.cat([eye, g_par[..., 1:, :, :]], dim=-3)
    base = g_par @ skeleton.rest_local_rotations.to(g)
    return base.transpose(-1, -2) @ g


def local_rotations_to_angles(skeleton: Skeleton, local_rotations: torch.Tensor) -> torch.Tensor:
    """Per-joint angles ``(..., J, 3)`` from reorientations (inverse of
    ``Skeleton.angles_to_local_rotations``): root row = rotation vector (for a ``root``-type
    root), other rows = Cardan
    angles in each joint's Euler order, stored x, y, z. Of the two Euler solutions of each
    rotation, the one that best fits the joint's ROM (and keeps non-DOF axes at their fixed
    value) is returned, so a knee bent past 90 degrees stays a pure flexion.
    """
    skeleton.check_joint_tensor(local_rotations, "local_rotations", (3, 3))
    out = local_rotations.new_zeros(local_rotations.shape[:-2] + (3,))
    first = 1 if skeleton.joint_types[0] == "root" else 0  # else the root is Cardan too
    if first:
        out[..., 0, :] = rotmat_to_rotvec(local_rotations[..., 0, :, :])
    lo, hi = _axis_bounds(skeleton, local_rotations)
    orders = skeleton.euler_orders
    for order in sorted(set(orders[first:])):
        idx = torch.tensor([j for j in range(first, len(orders)) if orders[j] == order],
                           device=local_rotations.device)
        e = rotmat_to_euler(local_rotations.index_select(-3, idx), order)
        cols = torch.tensor([order.lower().index(c) for c in "xyz"], device=e.device)
        a = e.index_select(-1, cols)  # x, y, z storage
        twin = euler_twin(e).index_select(-1, cols)
        lj, hj = lo.index_select(0, idx), hi.index_select(0, idx)

        def cost(x, lj=lj, hj=hj):
            return ((lj - x).clamp(min=0) + (x - hj).clamp(min=0)).sum(-1, keepdim=True)

        out[..., idx, :] = torch.where(cost(twin) < cost(a) - 1e-9, twin, a)
    return out


def _axis_bounds(skeleton: Skeleton, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per joint and axis ``(J, 3)`` bounds: the ROM for DOFs, the fixed value otherwise."""
    pad = like.new_zeros(1)
    lower = torch.cat([skeleton.lower.to(like), pad])[skeleton.param_index.to(like.device)]
    upper = torch.cat([skeleton.upper.to(like), pad])[skeleton.param_index.to(like.device)]
    fixed = skeleton.fixed_values.to(like)
    mask = skeleton.dof_mask.to(like.device)
    return torch.where(mask, lower, fixed), torch.where(mask, upper, fixed)


def complete_motion(skeleton: Skeleton, *, params: torch.Tensor | None = None,
                    angles: torch.Tensor | None = None,
                    local_rotations: torch.Tensor | None = None,
                    global_rotations: torch.Tensor | None = None,
                    root_positions: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """All motion arrays from whichever one is given (first non-None of the four).

    Args:
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton`.
        params: ``(..., T, P)``; angles: ``(..., T, J, 3)``; local_rotations /
            global_rotations: ``(..., T, J, 3, 3)``.
        root_positions: optional ``(..., T, 3)`` root translation, skeleton units.
    Returns:
        dict with ``params`` (..., T, P) (first owner of a shared DOF), ``angles``,
        ``local_rotations``, ``global_rotations``, ``positions`` (..., T, J, 3).
    """
    given = [n for n, v in (("params", params), ("angles", angles),
                            ("local_rotations", local_rotations),
                            ("global_rotations", global_rotations)) if v is not None]
    if not given:
        raise ValueError("give one of params, angles, local_rotations, global_rotations")
    if params is not None:
        angles = skeleton.params_to_angles(params)
    if angles is not None:
        local_rotations = skeleton.angles_to_local_rotations(angles)
    if local_rotations is None and global_rotations is not None:
        local_rotations = global_to_local_rotations(skeleton, global_rotations)
    if local_rotations is None:  # unreachable: one of the four is given (checked above)
        raise ValueError("give one of params, angles, local_rotations, global_rotations")
    if angles is None:
        angles = local_rotations_to_angles(skeleton, local_rotations)
    if params is None:
        params = skeleton.angles_to_params(angles)
    if root_positions is not None and tuple(root_positions.shape) != tuple(
            local_rotations.shape[:-3]) + (3,):
        raise ValueError(f"root_positions: expected {tuple(local_rotations.shape[:-3]) + (3,)}, "
                         f"got {tuple(root_positions.shape)}")
    g, pos = skeleton.forward_kinematics(local_rotations, root_positions)
    if global_rotations is not None and given[0] == "global_rotations":
        g = global_rotations
    return {"params": params, "angles": angles, "local_rotations": local_rotations,
            "global_rotations": g, "positions": pos}


def unwrap_euler(angles: torch.Tensor, order: str) -> torch.Tensor:
    """Make Tait-Bryan angle sequences continuous across frames (no +-pi jumps).

    Each frame keeps the same rotation but picks, of its two Euler solutions ``(a, b, c)`` and
    ``(a + pi, pi - b, c + pi)`` each shifted by multiples of 2 pi, the one nearest the
    previous frame.

    Args:
        angles: ``(T, ..., 3)`` radians in ``order`` (time first).
        order: Tait-Bryan order (three distinct letters, scipy convention).
    Returns:
        ``(T, ..., 3)`` continuous angles for the same rotations.
    """
    if len(set(order.lower())) != 3:
        raise ValueError(f"order must have three distinct axes, got {order!r}")
    if angles.shape[-1] != 3:
        raise ValueError(f"angles: expected (T, ..., 3), got {tuple(angles.shape)}")
    two_pi = 2.0 * math.pi
    alt = euler_twin(angles)
    out = angles.clone()
    for t in range(1, angles.shape[0]):
        prev = out[t - 1]
        a = angles[t] + two_pi * torch.round((prev - angles[t]) / two_pi)
        b = alt[t] + two_pi * torch.round((prev - alt[t]) / two_pi)
        use_b = ((b - prev) ** 2).sum(-1, keepdim=True) < ((a - prev) ** 2).sum(-1, keepdim=True)
        out[t] = torch.where(use_b, b, a)
    return out
