"""File formats: keypoint readers and result writers (BVH, OpenSim .mot/.osim, CSV, NPZ, URDF).

Re-exported by ``import kinepose_torch`` (numpy/torch only: URDF import loads
pytorch-kinematics and c3d reading the ``c3d`` package when called).

The names load on first use (:mod:`kinepose_torch.core.lazy_exports`): importing this
package, or one of its modules, imports no other format's module.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.lazy_exports import lazy_exports

if TYPE_CHECKING:
    from .bvh import BvhMotion, read_bvh, write_bvh
    from .bvh_skeleton import skeleton_from_bvh
    from .opensim import read_mot, write_mot, write_opensim
    from .osim_model import write_osim
    from .readers import read_keypoints
    from .tables import read_csv, read_npz, write_csv, write_motion_csv, write_npz
    from .urdf import skeleton_from_urdf, skeleton_to_urdf

_EXPORTS: dict[str, str] = {
    "BvhMotion": ".bvh",
    "read_bvh": ".bvh",
    "write_bvh": ".bvh",
    "skeleton_from_bvh": ".bvh_skeleton",
    "read_mot": ".opensim",
    "write_mot": ".opensim",
    "write_opensim": ".opensim",
    "write_osim": ".osim_model",
    "read_keypoints": ".readers",
    "read_csv": ".tables",
    "read_npz": ".tables",
    "write_csv": ".tables",
    "write_motion_csv": ".tables",
    "write_npz": ".tables",
    "skeleton_from_urdf": ".urdf",
    "skeleton_to_urdf": ".urdf",
}

__all__ = ["BvhMotion", "read_bvh", "skeleton_from_bvh", "write_bvh", "read_mot", "write_mot",
           "write_opensim", "write_osim", "read_keypoints", "read_csv", "read_npz", "write_csv",
           "write_motion_csv", "write_npz", "skeleton_from_urdf", "skeleton_to_urdf"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
