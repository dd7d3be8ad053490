"""kinepose_torch: biomechanically constrained, temporally optimised IK after any 3D pose
estimator (KinePose, IMVIP 2022), in PyTorch."""

from .config import JointConfig, SkeletonConfig, load_skeleton_config, parse_skeleton_config
from .skeleton import FKOutput, Skeleton, load_skeleton

__version__ = "0.1.0"

__all__ = [
    "JointConfig",
    "SkeletonConfig",
    "load_skeleton_config",
    "parse_skeleton_config",
    "Skeleton",
    "FKOutput",
    "load_skeleton",
]
