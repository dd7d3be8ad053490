"""A skeleton config from a BVH hierarchy, so a character's own chain can be fitted.

:func:`skeleton_from_bvh` turns a file's joints into a
:class:`~kinepose_torch.core.config.SkeletonConfig`: rest positions from the summed OFFSETs, each
joint's rotation channels as an intrinsic ``euler`` joint (BVH conventions as in :mod:`.bvh`),
the root free, channel-less joints and End Sites fixed, and optionally one local loss vector
per link. It reads files with :func:`.bvh.read_bvh` (:mod:`.bvh` does not import this module).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..core.config import SkeletonConfig, parse_skeleton_config
from .bvh import BvhMotion, read_bvh

__all__ = ["skeleton_from_bvh"]


def skeleton_from_bvh(source: str | os.PathLike | BvhMotion,
                      rom: tuple[float, float] | Mapping[str, Mapping[str, tuple[float, float]]]
                      | None = None, units: str | None = None, name: str | None = None,
                      loss_vectors: bool = True) -> SkeletonConfig:
    """A skeleton config from a BVH hierarchy, so a character's own chain can be fitted.

    Rest positions are the summed OFFSETs (BVH rest pose, axes = identity); each joint with
    rotation channels becomes an ``euler`` joint with the channels' intrinsic order (missing
    axes appended as non-DOFs), the root a free ``root`` joint, joints without rotation
    channels and End Sites ``fixed`` joints. With this skeleton, ``BvhMotion.joint_angles()``
    are its ``angles`` and ``BvhMotion.local_rotations()`` its local rotations. A non-root joint
    with position channels (its translation, replacing its ``OFFSET``, see :mod:`.bvh`) takes
    their median over the clip as its rest translation, so that this skeleton's FK reproduces
    :meth:`BvhMotion.joint_positions` wherever those channels are constant (a warning says
    when they vary: bone lengths are not fitted).

    Args:
        source: A ``.bvh`` path or a :class:`BvhMotion`.
        rom: ``None`` (full, +-pi on every channel axis), one ``(lo, hi)`` for all, or a
            mapping joint name -> {axis: (lo, hi)} (radians; joints absent stay full).
        units: Length units of the file (stored in the config; e.g. ``"cm"``).
        name: Skeleton name (default: the file stem).
        loss_vectors: Add ``targets`` (each joint -> a keypoint of the same name) and one
            local loss vector per parent -> child link of nonzero length (end sites included).
    """

    mot = source if isinstance(source, BvhMotion) else read_bvh(source)
    trans = mot.translations()
    offsets = mot.offsets.copy()
    if mot.num_frames:
        offsets[1:] = np.median(trans[:, 1:], axis=0)
    spread = np.abs(trans[:, 1:] - offsets[1:]).max(axis=(0, 2)) if mot.num_frames else []
    tol = 1e-6 * max(1.0, float(np.abs(offsets).max()))
    varying = [mot.joint_names[j + 1] for j, s in enumerate(spread) if s > tol]
    if varying:
        warnings.warn(f"{mot.source}: position channels of joint(s) {varying} vary over the "
                      "clip; the skeleton takes their median as the rest translation",
                      stacklevel=2)
    pos = np.zeros_like(offsets)
    for j, p in enumerate(mot.parents):
        pos[j] = offsets[j] + (pos[p] if p >= 0 else 0.0)
    orders = mot.rotation_orders
    if rom is not None and not isinstance(rom, Mapping):
        pair: Any = tuple(rom)  # checked with the rest of the config
        rom = {n: {a: pair for a in "xyz"} for n in mot.joint_names}
    rom = dict(rom or {})
    unknown = set(rom) - set(mot.joint_names)
    if unknown:
        raise ValueError(f"rom: unknown joint(s) {sorted(unknown)}")
    joints = []
    for j, jn in enumerate(mot.joint_names):
        d: dict[str, Any] = {
            "name": jn, "parent": None if j == 0 else mot.joint_names[mot.parents[j]],
            "position": [float(v) for v in pos[j]]}
        o = orders[j]
        if j == 0:
            d["type"] = "root"
        elif not o:
            d["type"] = "fixed"
        else:
            d["type"] = "euler"
            d["euler"] = o + "".join(c for c in "XYZ" if c not in o)
            given = rom.get(jn, {})
            d["rom"] = {a.lower(): list(given.get(a.lower(), (-math.pi, math.pi))) for a in o}
        joints.append(d)
    data: dict[str, Any] = {"name": name or Path(mot.source).stem, "units": units or "unknown",
                            "joints": joints}
    if loss_vectors:
        tol = 1e-9 * max(1.0, float(np.abs(offsets).max()))
        data["targets"] = {n: n for n in mot.joint_names}
        data["loss_vectors"] = {"local": [[mot.joint_names[p], mot.joint_names[j]]
                                          for j, p in enumerate(mot.parents)
                                          if p >= 0 and np.linalg.norm(offsets[j]) > tol]}
    return parse_skeleton_config(data, source=mot.source)
