"""File formats: keypoint readers and result writers (BVH, OpenSim .mot/.osim, CSV, NPZ, URDF).

Re-exported by ``import kinepose_torch`` (numpy/torch only: URDF import loads
pytorch-kinematics and c3d reading the ``c3d`` package when called).
"""

from .bvh import BvhMotion, read_bvh, write_bvh
from .bvh_skeleton import skeleton_from_bvh
from .opensim import read_mot, write_mot, write_opensim
from .osim_model import write_osim
from .readers import read_keypoints
from .tables import read_csv, read_npz, write_csv, write_motion_csv, write_npz
from .urdf import skeleton_from_urdf, skeleton_to_urdf

__all__ = ["BvhMotion", "read_bvh", "skeleton_from_bvh", "write_bvh", "read_mot", "write_mot",
           "write_opensim", "write_osim", "read_keypoints", "read_csv", "read_npz", "write_csv",
           "write_motion_csv", "write_npz", "skeleton_from_urdf", "skeleton_to_urdf"]
