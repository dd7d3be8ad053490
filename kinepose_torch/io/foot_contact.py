"""Feet on the ground for root-relative motion: stance from foot speed, the stance foot held
still in the world, the pelvis path derived from it, heights >= 0.

A root-relative lifter (VideoPose3D, MotionBERT, MediaPipe world landmarks) gives the body
about a fixed pelvis: exported as it is, the pelvis stays at one spot and the feet slide
under it at walking speed. :func:`ground_root_path` gives the root a path instead:

1. **Foot points**: per side, the chain's foot joints (heel, toes, ankle) in the pelvis frame
   of the fit (positions relative to the root).
2. **Stance from foot speed**: a foot's contact point is its lowest point in each frame (the
   heel at heel strike, the toes at push-off); it is in stance where its speed *in the
   world*, with the root moving at the current estimate of its velocity, is below
   ``speed_threshold`` and it
   is within ``height_tolerance`` of the lowest foot point of the frame; the first estimate
   takes the lower foot as the stance foot (the root at rest). Three rounds.
3. **Root velocity**: minus the horizontal velocity (relative to the root) of the contact
   point of the stance foot that moves least in the world (in double support the one more
   firmly planted), so that foot does not move over the ground; frames with no foot in
   stance (flight) keep the velocity of the nearest stance frames (linear interpolation).
4. **Height**: the root at the height that puts the lowest stance foot point on the floor,
   interpolated through flight, and raised where any joint would go below the floor
   (heights >= 0).

:func:`foot_sliding` is the figure of merit: mean horizontal travel, per stance frame, of the
stance foot points (mm when the skeleton is in metres), with the root fixed (before) and on
the derived path (after).

Frames: our Z-up skeleton frame (``up_axis`` 2), skeleton units, positions ``(T, J, 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..core.skeleton import Skeleton

__all__ = ["FootContact", "foot_groups", "ground_root_path", "foot_sliding"]

_FOOT_PARTS = ("Heel", "BigToe", "SmallToe", "Ankle")


@dataclass(frozen=True)
class FootContact:
    """What :func:`ground_root_path` found.

    Attributes:
        root: ``(T, 3)`` root translation, skeleton units, our frame.
        stance: ``(T, S)`` bool, per foot (side) in the order of ``sides``.
        sides: Foot names (``"R"``, ``"L"``).
        sliding_before: Mean horizontal travel of stance foot points per stance frame with
            the root fixed, skeleton units (metres for the built-in chains).
        sliding_after: The same on the derived path.
        stance_fraction: Fraction of frames with at least one foot in stance.
    """

    root: torch.Tensor
    stance: torch.Tensor
    sides: tuple[str, ...]
    sliding_before: float
    sliding_after: float
    stance_fraction: float


def foot_groups(skeleton: Skeleton) -> dict[str, list[int]]:
    """Side -> joint indices of its foot points (``HeelR``, ``BigToeR``, ``SmallToeR``; the
    ankle where the chain has none of them). Empty when the chain has no ankles."""
    names = skeleton.joint_names
    out: dict[str, list[int]] = {}
    for side in ("R", "L"):
        pts = [names.index(f"{p}{side}") for p in _FOOT_PARTS[:3] if f"{p}{side}" in names]
        if not pts and f"Ankle{side}" in names:
            pts = [names.index(f"Ankle{side}")]
        if pts:
            out[side] = pts
    return out


def _interp_rows(x: torch.Tensor, ok: torch.Tensor) -> torch.Tensor:
    """Rows of ``x (T, D)`` where ``ok`` is False, linearly interpolated from the others
    (held constant beyond the ends); all zeros when no row is ok."""
    if bool(ok.all()):
        return x
    if not bool(ok.any()):
        return torch.zeros_like(x)
    t = torch.arange(x.shape[0], dtype=x.dtype, device=x.device)
    good = torch.nonzero(ok).flatten()
    tg = t[good]
    right = torch.searchsorted(tg, t).clamp(1, max(good.numel() - 1, 1))
    left = right - 1
    if good.numel() == 1:
        return x[good].expand_as(x).clone()
    w = ((t - tg[left]) / (tg[right] - tg[left])).clamp(0, 1)[:, None]
    out = x[good[left]] * (1 - w) + x[good[right]] * w
    return torch.where(ok[:, None], x, out)


def _contact_velocity(points: torch.Tensor, up_axis: int) -> torch.Tensor:
    """``(T, 3)`` velocity per frame (units per frame) of a foot's contact point: at each
    frame the lowest of its points ``(T, P, 3)``, differenced (central, one-sided at the
    ends) with that same point, so the heel-to-toe roll does not read as sliding."""
    t_len = points.shape[0]
    k = points[..., up_axis].argmin(1)  # (T,)
    if t_len < 2:
        return points.new_zeros(t_len, 3)
    t = torch.arange(t_len)
    nxt, prv = (t + 1).clamp(max=t_len - 1), (t - 1).clamp(min=0)
    span = (nxt - prv).to(points.dtype)[:, None]
    return (points[nxt, k] - points[prv, k]) / span


def _planted_velocity(vel: torch.Tensor, stance: torch.Tensor, speed: torch.Tensor
                      ) -> torch.Tensor:
    """``(T, 3)`` root velocity: minus the velocity of the slowest stance foot per frame,
    interpolated through frames without one."""
    masked = torch.where(stance, speed, torch.full_like(speed, float("inf")))
    k = masked.argmin(1)
    v = -vel[torch.arange(vel.shape[0]), k]
    return _interp_rows(v, stance.any(1))


def foot_sliding(world: torch.Tensor, groups: dict[str, list[int]], stance: torch.Tensor,
                 up_axis: int = 2) -> float:
    """Mean horizontal travel per stance frame of the stance feet's points, skeleton units.

    Args:
        world: ``(T, J, 3)`` joint positions in the world.
        groups: From :func:`foot_groups`.
        stance: ``(T, S)`` bool (frame t counts when the foot is in stance at t and t-1).
    """
    horiz = [a for a in range(3) if a != up_axis]
    steps = []
    for s, joints in enumerate(groups.values()):
        p = world[:, joints][..., horiz]
        d = (p[1:] - p[:-1]).norm(dim=-1).mean(-1)  # (T-1,)
        both = stance[1:, s] & stance[:-1, s]
        steps.append(d[both])
    d = torch.cat(steps) if steps else world.new_zeros(0)
    return float(d.mean()) if d.numel() else float("nan")


def ground_root_path(positions: torch.Tensor, skeleton: Skeleton, fps: float, *,
                     speed_threshold: float = 0.5, height_tolerance: float = 0.05,
                     rounds: int = 3, up_axis: int = 2) -> FootContact:
    """A root path that keeps the stance foot still (see the module doc).

    Args:
        positions: ``(T, J, 3)`` fitted joint positions (any root placement: only positions
            relative to the root are used), skeleton units.
        skeleton: The chain (its foot joints, :func:`foot_groups`).
        fps: Frame rate.
        speed_threshold: World speed below which a foot may be in stance, skeleton units per
            second (0.5 m/s: a walking swing foot moves at 2-4 m/s).
        height_tolerance: A stance foot is within this height of the frame's lowest foot
            point (skeleton units).
        rounds: Stance / velocity refinements.
        up_axis: Vertical axis.
    Returns:
        :class:`FootContact`.
    Raises:
        ValueError: bad shapes, a chain without ankles or feet, ``fps`` not positive.
    """
    if positions.dim() != 3 or positions.shape[-1] != 3:
        raise ValueError(f"positions: expected (T, J, 3), got {tuple(positions.shape)}")
    if not fps > 0:
        raise ValueError(f"fps: must be > 0, got {fps!r}")
    groups = foot_groups(skeleton)
    if not groups:
        raise ValueError(f"skeleton {skeleton.config.name!r}: no ankle or foot joints to put "
                         "on the ground")
    pos = positions.detach().to(torch.float64)
    rel = pos - pos[:, :1]
    t_len = rel.shape[0]
    horiz = [a for a in range(3) if a != up_axis]
    low = torch.stack([rel[:, j, up_axis].amin(1) for j in groups.values()], 1)  # (T, S)
    vel = torch.stack([_contact_velocity(rel[:, j], up_axis) for j in groups.values()], 1) * fps
    floor = low.amin(1, keepdim=True)
    stance = low <= floor + 1e-9  # the lower foot first
    root_v = torch.zeros(t_len, 3, dtype=pos.dtype)
    speed = torch.where(stance, 0.0, 1.0).to(pos.dtype)  # first round: the lower foot
    for _ in range(max(1, rounds) + 1):
        root_v = _planted_velocity(vel, stance, speed)
        speed = (vel[..., horiz] + root_v[:, None, horiz]).norm(dim=-1)  # world speed
        stance = (speed < speed_threshold) & (low <= floor + height_tolerance)
    root = torch.zeros(t_len, 3, dtype=pos.dtype)
    if t_len > 1:
        step = 0.5 * (root_v[1:] + root_v[:-1]) / fps  # trapezoid: velocity at both ends
        root[1:, horiz] = torch.cumsum(step[:, horiz], 0)
    # height: the lowest stance foot point on the floor, then nothing below it
    contact = torch.where(stance, low, torch.full_like(low, float("inf"))).amin(1)
    height = _interp_rows((-contact)[:, None], torch.isfinite(contact))[:, 0]
    if not bool(torch.isfinite(contact).any()):
        height = -rel[..., up_axis].amin() * torch.ones(t_len, dtype=pos.dtype)
    height = torch.maximum(height, -rel[..., up_axis].amin(1))
    root[:, up_axis] = height
    fixed = rel.clone()
    fixed[..., up_axis] += height[:, None]
    before = foot_sliding(fixed, groups, stance, up_axis)
    after = foot_sliding(rel + root[:, None], groups, stance, up_axis)
    return FootContact(root.to(positions.dtype), stance, tuple(groups), before, after,
                       float(stance.any(1).to(torch.float64).mean()))
