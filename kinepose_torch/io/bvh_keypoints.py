"""A BVH's joint positions as keypoints, and the keypoint format chosen from its joint names.

``kinepose fit motion.bvh`` fits a motion-capture or animation BVH: :func:`read_bvh_points`
(the ``.bvh`` entry of :data:`kinepose_torch.io.readers.READERS`) returns every joint's (and
End Site's) world position per frame (:meth:`~kinepose_torch.io.bvh.BvhMotion.joint_positions`,
position channels read as the joint's translation), named as :func:`~kinepose_torch.io.bvh.
read_bvh` names them with any namespace prefix dropped (``mixamorig:Hips`` -> ``Hips``);
:func:`detect_format` picks the built-in format whose keypoints the file has:

* ``cmu_bvh``: the CMU mocap conversion (``Hips, LHipJoint, LeftUpLeg, ...``),
* ``mixamo``: Mixamo-style rigs (``Hips, Spine, Spine1, Spine2, LeftUpLeg, LeftArm, ...``),
* ``bandai``: the Bandai-Namco motion dataset (``Hips, Chest, UpperLeg_L, LowerArm_R, ...``).

The most specific one (most keypoints) wins when several fit; ``--format`` overrides it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..keypoints.formats import KeypointFormat, list_formats, load_keypoint_format

__all__ = ["read_bvh_points", "detect_format", "default_format", "BVH_FORMATS"]

BVH_FORMATS = ("cmu_bvh", "mixamo", "bandai")
"""Built-in formats for BVH joint names, tried by :func:`detect_format`."""


def _strip_namespace(name: str) -> str:
    return name.rsplit(":", 1)[-1]


def read_bvh_points(path: Path, fmt: KeypointFormat | None = None, **_: Any
                    ) -> tuple[np.ndarray, None, list[str], dict[str, Any]]:
    """Reader for ``.bvh`` files (the :data:`~kinepose_torch.io.readers.READERS` layout).

    Returns:
        ``(points (T, J, 3), None, names, meta)``: world positions of every joint and End Site
        in the file's units and axes, their names (namespace prefixes dropped), and
        ``meta`` with ``fps``, ``bvh_joint_names`` (as in the file) and, when no ``fmt`` was
        given, ``detected_format`` (:func:`detect_format`, or None).
    Raises:
        ValueError: a malformed file (file and line named) or two joints with one name once
            prefixes are dropped.
    """
    from .bvh import read_bvh

    mot = read_bvh(path)
    names = [_strip_namespace(n) for n in mot.joint_names]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{path}: joint names {dup} repeat once namespace prefixes are dropped")
    meta: dict[str, Any] = {"fps": mot.fps, "bvh_joint_names": list(mot.joint_names)}
    if fmt is None:
        meta["detected_format"] = detect_format(names)
    return mot.joint_positions(), None, names, meta


def detect_format(names: list[str], candidates: tuple[str, ...] | None = None) -> str | None:
    """The keypoint format whose keypoints are all among ``names`` (the one with the most
    keypoints when several are), or None.

    Args:
        names: Joint / marker names of a file (namespace prefixes dropped).
        candidates: Formats to try (default :data:`BVH_FORMATS`, then every other built-in).
    """
    have = {_strip_namespace(n) for n in names}
    cands = candidates or BVH_FORMATS + tuple(f for f in list_formats()
                                              if f not in BVH_FORMATS)
    best, best_k = None, 0
    for name in cands:
        fmt = load_keypoint_format(name)
        if set(fmt.keypoints) <= have and fmt.num_keypoints > best_k:
            best, best_k = name, fmt.num_keypoints
    return best


def default_format(path: str | Path, fallback: str = "h36m17") -> str:
    """The keypoint format to read ``path`` with when none is given: for a ``.bvh``, the one
    :func:`detect_format` picks from its joint names; else ``fallback``.

    Raises:
        ValueError: a ``.bvh`` whose joints match no built-in format (the message lists some
            of its joints and says to pass ``--format``).
    """
    path = Path(path)
    if path.suffix.lower() != ".bvh":
        return fallback
    from .bvh import read_bvh

    names = [_strip_namespace(n) for n in read_bvh(path).joint_names]
    found = detect_format(names, BVH_FORMATS)
    if found is None:
        raise ValueError(f"{path}: its joints ({', '.join(names[:6])}, ...) match none of the "
                         f"built-in BVH formats {list(BVH_FORMATS)}; pass --format with a "
                         "format YAML mapping them (see `kinepose formats cmu_bvh`)")
    return found
