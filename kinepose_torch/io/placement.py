"""Where an exported motion stands: world axes of the target tools and the root trajectory.

Our global frame is Z up, X forward (anterior), Y left (see README "Conventions"). Animation
tools (Blender's and MotionBuilder's BVH importers, Maya) and OpenSim are Y up:

* ``"y"`` (BVH default): Y up, Z forward, X left — the frame of the CMU and Mixamo BVH files
  (a character facing +Z);
* ``"opensim"``: Y up, X forward, Z right — OpenSim's ground frame;
* ``"z"``: ours, unchanged.

:func:`world_rotation` gives the proper rotation ``C`` (``v_out = C @ v_ours``) for each.
:func:`root_trajectory` says where the root goes: the input's own pelvis when the input is in
world space, else (a root-relative lifter: the pelvis at one place, usually the origin, in
every frame) the pelvis above the origin at the height that puts the lowest joint of the clip
on the floor.
"""

from __future__ import annotations

import torch

__all__ = ["world_rotation", "root_trajectory", "UP_CHOICES"]

_WORLD = {
    "z": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "y": ((0, 1, 0), (0, 0, 1), (1, 0, 0)),        # out x = our y (left), y = z, z = x
    "opensim": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),  # out x = our x, y = our z, z = -our y
}
UP_CHOICES = ("y", "z")
"""``up`` values of :func:`~kinepose_torch.io.bvh.write_bvh`."""


def world_rotation(up: str, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """The ``(3, 3)`` rotation from our global frame to a tool's (``"y"``, ``"z"``,
    ``"opensim"``; see the module doc)."""
    if up not in _WORLD:
        raise ValueError(f"up: expected one of {sorted(_WORLD)}, got {up!r}")
    return torch.tensor(_WORLD[up], dtype=dtype)


def root_trajectory(positions: torch.Tensor, pelvis: torch.Tensor | None = None, *,
                    up_axis: int = 2, tolerance: float = 1e-3) -> tuple[torch.Tensor, bool]:
    """The root translation to export with a fitted motion.

    Args:
        positions: ``(T, J, 3)`` fitted joint positions (any root placement; only positions
            relative to the root are used), skeleton units, our Z-up frame.
        pelvis: optional ``(T, 3)`` the input keypoints' pelvis in the same frame and units
            (NaN frames allowed).
        up_axis: Index of the vertical axis (2 in our frame).
        tolerance: A pelvis that stays within this distance of its first frame (skeleton
            units; 1 mm for metres) counts as root-relative.
    Returns:
        ``(root (T, 3), world)``: ``world`` True when the pelvis was taken as it is (NaN
        frames filled from the nearest finite frame); else the root at the horizontal origin
        and at the height where the lowest joint over the clip touches the floor
        (``up = 0``).
    Raises:
        ValueError: shapes that do not match.
    """
    if positions.dim() != 3 or positions.shape[-1] != 3:
        raise ValueError(f"positions: expected (T, J, 3), got {tuple(positions.shape)}")
    t_len = positions.shape[0]
    if pelvis is not None:
        pelvis = torch.as_tensor(pelvis).to(positions)
        if tuple(pelvis.shape) != (t_len, 3):
            raise ValueError(f"pelvis: expected ({t_len}, 3), got {tuple(pelvis.shape)}")
        ok = torch.isfinite(pelvis).all(-1)
        if bool(ok.any()) and float((pelvis[ok] - pelvis[ok][:1]).norm(dim=-1).max()) \
                >= tolerance:
            return _fill_nearest(pelvis, ok), True
    rel = positions - positions[:, :1]
    root = positions.new_zeros(t_len, 3)
    root[:, up_axis] = -rel[..., up_axis].amin()
    return root, False


def _fill_nearest(x: torch.Tensor, ok: torch.Tensor) -> torch.Tensor:
    """Rows of ``x (T, 3)`` where ``ok`` is False replaced by the nearest finite row."""
    if bool(ok.all()):
        return x.clone()
    t = torch.arange(x.shape[0], device=x.device)
    good = t[ok]
    right = torch.searchsorted(good, t).clamp(max=good.numel() - 1)
    left = (right - 1).clamp(min=0)
    use_left = (t - good[left]).abs() <= (good[right] - t).abs()
    return x[torch.where(use_left, good[left], good[right])]
