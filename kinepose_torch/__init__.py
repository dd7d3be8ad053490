"""kinepose_torch: biomechanically constrained, temporally optimised inverse kinematics after
any 3D pose estimator (KinePose, IMVIP 2022), in PyTorch.

>>> import kinepose_torch as kp
>>> model = kp.KinePose(kp.load_skeleton("kinepose19"))
>>> result = model.fit(points)          # points (T, 17, 3), H36M-17 order, Z up
>>> result.global_rotations.shape       # (T, 19, 3, 3)
"""

from .core.config import JointConfig, SkeletonConfig, load_skeleton_config, parse_skeleton_config
from .core.skeleton import FKOutput, Skeleton, load_skeleton
from .ik.fitter import MODES, FitResult, KinePose
from .ik.initialization import analytic_init
from .ik.losses import KinePoseLoss, direction_loss, temporal_energy
from .ik.problem import IKProblem, SolverOutput, build_problem, problem_loss
from .ik.solvers import METHODS, get_solver
from .keypoints.formats import KeypointFormat, load_keypoint_format

__version__ = "0.1.0"

__all__ = [
    "JointConfig",
    "SkeletonConfig",
    "load_skeleton_config",
    "parse_skeleton_config",
    "Skeleton",
    "FKOutput",
    "load_skeleton",
    "KeypointFormat",
    "load_keypoint_format",
    "KinePose",
    "FitResult",
    "MODES",
    "METHODS",
    "get_solver",
    "analytic_init",
    "KinePoseLoss",
    "direction_loss",
    "temporal_energy",
    "IKProblem",
    "SolverOutput",
    "build_problem",
    "problem_loss",
]
