"""BVH writer: a fitted motion as a file that animation tools import as it is.

Defaults are what Blender's and MotionBuilder's importers expect: **Y up** (``up="y"``: Y up,
Z forward, X left, as the CMU and Mixamo files; ``up="z"`` keeps our Z-up frame), and the
skeleton's **rest pose as the bind pose**: OFFSETs are the rest-pose bone vectors in the
world axes, every joint's BVH frame is world-aligned at rest, so all-zero rotation channels
give the standing rest pose and the channels hold only the motion (the rest orientations are
moved out of them). Reading conventions as in :mod:`.bvh` (position channels are the joint's
translation).
"""

from __future__ import annotations

import os

import numpy as np
import torch

from ..core.motion import check_fps, unwrap_euler
from ..core.rotations import rotmat_to_euler
from ..core.skeleton import Skeleton
from ..core.units import unit_scale
from .atomic import atomic_write, check_writable
from .placement import UP_CHOICES, root_trajectory, world_rotation
from .tables import MotionArray, motion_arrays

__all__ = ["write_bvh", "end_site_offsets"]


def _dfs(children: list[list[int]]) -> list[int]:
    order, stack = [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    return order


def end_site_offsets(skeleton: Skeleton) -> torch.Tensor:
    """``(J, 3)`` End Site vectors of the leaf joints in our global rest frame (0 elsewhere).

    A leaf continues its parent link by a quarter of its length (a hand, the top of the head)
    unless it is a foot (a leaf whose parent link points down, within ~45 deg of -Z, and that
    stands within a tenth of the skeleton's height of its lowest joint): a foot points forward
    (+X) by 0.35 of the link. Importers then draw a visible bone of a plausible direction.
    """
    pos = torch.as_tensor(skeleton.rest_positions, dtype=torch.float64).cpu()
    out = torch.zeros_like(pos)
    low = float(pos[:, 2].min())
    height = float(pos[:, 2].max()) - low
    for j, kids in enumerate(skeleton.joint_children):
        par = skeleton.parents[j]
        if kids or par < 0:
            continue
        link = pos[j] - pos[par]
        n = float(link.norm())
        if n == 0.0:
            continue
        if float(link[2]) < -0.7 * n and float(pos[j, 2]) - low <= 0.1 * height:
            out[j] = torch.tensor([0.35 * n, 0.0, 0.0], dtype=torch.float64)
        else:
            out[j] = 0.25 * link
    return out


def write_bvh(path: str | os.PathLike, skeleton: Skeleton, *, fps: float,
              local_rotations: MotionArray = None, global_rotations: MotionArray = None,
              params: MotionArray = None, angles: MotionArray = None,
              root_positions: MotionArray = None, units: str | None = None,
              channel_order: str = "ZYX", up: str = "y", rest_frames: str = "world",
              decimals: int = 6, overwrite: bool = False) -> None:
    """Write a motion of ``skeleton`` as BVH, atomically.

    Give one of ``local_rotations`` / ``global_rotations`` ``(T, J, 3, 3)``, ``params (T, P)``
    or ``angles (T, J, 3)``. With ``C`` the rotation from our frame to the file's
    (:func:`~kinepose_torch.io.placement.world_rotation`):

    * ``rest_frames="world"`` (default, the bind pose): OFFSETs are ``C (p_j - p_parent)`` of
      the rest positions, channels hold ``C Rrest_j R_j Rrest_jᵀ Cᵀ`` and the BVH joint
      frames are ``C G_j Rrest_jᵀ Cᵀ``: all-zero channels = our rest pose, standing.
    * ``rest_frames="baked"``: the BVH joint frames are our joint frames ``C G_j``, OFFSETs our
      ``rest_offsets`` and the channels ``L_j R_j`` (the root's ``C L_0 R_0``): zero channels
      are then not our rest pose.

    Joint positions are ``C`` times our FK either way. Every joint gets three rotation
    channels in ``channel_order`` (intrinsic, stated in the file), Euler angles unwrapped
    across frames; the root also gets ``X/Y/Zposition`` (its translation, :mod:`.bvh`) and as
    its OFFSET the rest root position raised so that the bind pose stands on the floor. Leaf
    joints end in an End Site (:func:`end_site_offsets`).

    Args:
        path: Output ``.bvh``.
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton`.
        fps: Frames per second.
        root_positions: optional ``(T, 3)`` root translation in world space, skeleton units,
            our frame (e.g. :func:`~kinepose_torch.io.placement.root_trajectory`). Default:
            the root above the origin, the lowest joint of the clip on the floor.
        units: Output length units (``"m"``, ``"cm"``, ``"mm"``; None = skeleton units).
        channel_order: Permutation of ``"XYZ"``.
        up: ``"y"`` (default) or ``"z"`` (our frame).
        rest_frames: ``"world"`` or ``"baked"`` (above).
        decimals: Decimals written per value.
        overwrite: Replace an existing file.
    Raises:
        ValueError: a bad option, a joint name with whitespace, motion arrays of the wrong
            shape; FileExistsError: ``path`` exists and ``overwrite`` is False.
    """
    fps = check_fps(fps)
    if not (isinstance(channel_order, str) and len(channel_order) == 3
            and sorted(channel_order) == ["X", "Y", "Z"]):
        raise ValueError(f"channel_order must be a permutation of 'XYZ', got {channel_order!r}")
    if rest_frames not in ("baked", "world"):
        raise ValueError(f"rest_frames must be 'baked' or 'world', got {rest_frames!r}")
    if up not in UP_CHOICES:
        raise ValueError(f"up must be one of {list(UP_CHOICES)}, got {up!r}")
    bad = [n for n in skeleton.joint_names if not n or any(c.isspace() for c in n)]
    if bad:
        raise ValueError(f"joint names with whitespace cannot be written to BVH: {bad}")
    scale = unit_scale(skeleton.config.units, units)
    check_writable(path, overwrite)
    m = motion_arrays(skeleton, params, angles, local_rotations, global_rotations, root_positions)
    loc = m["local_rotations"]
    t_len = loc.shape[0]
    c = world_rotation(up)
    rest = torch.as_tensor(skeleton.rest_rotations, dtype=torch.float64).cpu()
    pos0 = torch.as_tensor(skeleton.rest_positions, dtype=torch.float64).cpu()
    ends = end_site_offsets(skeleton)
    if rest_frames == "baked":
        chan_rot = torch.as_tensor(skeleton.rest_local_rotations, dtype=torch.float64).cpu() @ loc
        chan_rot[:, 0] = c @ chan_rot[:, 0]
        offsets = torch.as_tensor(skeleton.rest_offsets, dtype=torch.float64).cpu().clone()
        ends = (rest.transpose(-1, -2) @ ends[..., None])[..., 0]
    else:
        chan_rot = c @ rest @ loc @ rest.transpose(-1, -2) @ c.T
        par = torch.tensor([max(p, 0) for p in skeleton.parents])
        offsets = (pos0 - pos0[par]) @ c.T
        ends = ends @ c.T
    # the root's OFFSET (its channels replace it) places the bind pose: standing on the floor
    offsets[0] = c @ (pos0[0] - torch.tensor([0.0, 0.0, float(pos0[:, 2].min())],
                                             dtype=torch.float64))
    eul = unwrap_euler(rotmat_to_euler(chan_rot, channel_order), channel_order)
    deg = torch.rad2deg(eul)
    if root_positions is None:
        root = root_trajectory(m["positions"])[0]
    else:
        root = m["positions"][:, 0]
    order = _dfs(skeleton.joint_children)
    data = torch.cat([(root @ c.T) * scale, deg[:, order].reshape(t_len, -1)], dim=1).numpy()
    rot_names = " ".join(f"{a}rotation" for a in channel_order)
    out = ["HIERARCHY"]

    def fmt3(v: torch.Tensor) -> str:
        o = v.numpy() * scale
        return f"{o[0]:.{decimals}f} {o[1]:.{decimals}f} {o[2]:.{decimals}f}"

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        out.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} {skeleton.joint_names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {fmt3(offsets[j])}")
        if j == 0:
            out.append(f"{ind}\tCHANNELS 6 Xposition Yposition Zposition {rot_names}")
        else:
            out.append(f"{ind}\tCHANNELS 3 {rot_names}")
        for k in skeleton.joint_children[j]:
            emit(k, depth + 1)
        if not skeleton.joint_children[j]:
            out.extend([f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {fmt3(ends[j])}",
                        f"{ind}\t}}"])
        out.append(f"{ind}}}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {t_len}", f"Frame Time: {1.0 / fps:.8f}"]
    with atomic_write(path, "w", overwrite=overwrite) as fh:
        fh.write("\n".join(out) + "\n")
        np.savetxt(fh, data, fmt=f"%.{decimals}f", delimiter=" ")
