"""kinepose_torch: biomechanically constrained, temporally optimised inverse kinematics after
any 3D pose estimator (KinePose, IMVIP 2022), in PyTorch.

>>> import kinepose_torch as kp
>>> model = kp.KinePose(kp.load_skeleton("kinepose19"))
>>> result = model.fit(points)          # points (T, 17, 3), H36M-17 order, Z up
>>> result.global_rotations.shape       # (T, 19, 3, 3)

The names below load on first use (PEP 562): ``import kinepose_torch`` imports nothing heavy,
not even torch, so the command line answers ``--version`` and ``--help`` at once; the first
``kinepose_torch.KinePose`` imports the fitter (and torch).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .core.lazy_exports import lazy_exports

if TYPE_CHECKING:
    from .core.config import (
        JointConfig,
        SkeletonConfig,
        load_skeleton_config,
        parse_skeleton_config,
    )
    from .core.errors import (
        ConfigError,
        FormatError,
        InputError,
        KinePoseError,
        OptionsError,
    )
    from .core.skeleton import FKOutput, Skeleton, load_skeleton
    from .eval.metrics import mpjas
    from .eval.synthetic import generate_sequences, paper_sequences
    from .ik.fitter import KinePose
    from .ik.initialization import analytic_init
    from .ik.layer import KinePoseLayer
    from .ik.objective import (
        KinePoseLoss,
        bone_length_loss,
        direction_loss,
        plausibility_loss,
        problem_loss,
        rom_violation_loss,
        temporal_energy,
    )
    from .ik.options import MODES, FitOptions, LBFGSOptions, LMOptions, SLSQPOptions
    from .ik.problem import IKProblem, build_problem
    from .ik.result import FitResult, SolverResult, StopReason
    from .ik.solvers import METHODS, get_solver
    from .ik.stream import KinePoseStream, StreamResult
    from .ik.threads import torch_threads
    from .io import (
        BvhMotion,
        read_bvh,
        read_csv,
        read_keypoints,
        read_mot,
        read_npz,
        skeleton_from_bvh,
        skeleton_from_urdf,
        skeleton_to_urdf,
        write_bvh,
        write_csv,
        write_mot,
        write_motion_csv,
        write_npz,
        write_opensim,
        write_osim,
    )
    from .keypoints.formats import KeypointFormat, load_keypoint_format
    from .keypoints.reference_frames import to_skeleton_frame
    from .keypoints.scaling import scale_skeleton, write_skeleton_yaml
    from .viz.viewer import view

__version__ = "0.1.0"

#: public name -> the module that defines it (imported on first access)
_EXPORTS: dict[str, str] = {
    "KinePoseError": ".core.errors",
    "InputError": ".core.errors",
    "FormatError": ".core.errors",
    "ConfigError": ".core.errors",
    "OptionsError": ".core.errors",
    "JointConfig": ".core.config",
    "SkeletonConfig": ".core.config",
    "load_skeleton_config": ".core.config",
    "parse_skeleton_config": ".core.config",
    "Skeleton": ".core.skeleton",
    "FKOutput": ".core.skeleton",
    "load_skeleton": ".core.skeleton",
    "KeypointFormat": ".keypoints.formats",
    "load_keypoint_format": ".keypoints.formats",
    "KinePose": ".ik.fitter",
    "FitResult": ".ik.result",
    "KinePoseStream": ".ik.stream",
    "StreamResult": ".ik.stream",
    "FitOptions": ".ik.options",
    "LMOptions": ".ik.options",
    "LBFGSOptions": ".ik.options",
    "SLSQPOptions": ".ik.options",
    "SolverResult": ".ik.result",
    "StopReason": ".ik.result",
    "torch_threads": ".ik.threads",
    "MODES": ".ik.options",
    "METHODS": ".ik.solvers",
    "get_solver": ".ik.solvers",
    "analytic_init": ".ik.initialization",
    "KinePoseLoss": ".ik.objective",
    "KinePoseLayer": ".ik.layer",
    "plausibility_loss": ".ik.objective",
    "rom_violation_loss": ".ik.objective",
    "bone_length_loss": ".ik.objective",
    "direction_loss": ".ik.objective",
    "temporal_energy": ".ik.objective",
    "IKProblem": ".ik.problem",
    "build_problem": ".ik.problem",
    "problem_loss": ".ik.objective",
    "to_skeleton_frame": ".keypoints.reference_frames",
    "scale_skeleton": ".keypoints.scaling",
    "write_skeleton_yaml": ".keypoints.scaling",
    "mpjas": ".eval.metrics",
    "paper_sequences": ".eval.synthetic",
    "generate_sequences": ".eval.synthetic",
    "BvhMotion": ".io",
    "read_keypoints": ".io",
    "read_bvh": ".io",
    "write_bvh": ".io",
    "skeleton_from_bvh": ".io",
    "read_mot": ".io",
    "write_mot": ".io",
    "write_opensim": ".io",
    "write_osim": ".io",
    "read_npz": ".io",
    "write_npz": ".io",
    "read_csv": ".io",
    "write_csv": ".io",
    "write_motion_csv": ".io",
    "skeleton_from_urdf": ".io",
    "skeleton_to_urdf": ".io",
    "view": ".viz.viewer",
}

#: subpackages reachable as attributes (``kinepose_torch.io.read_bvh``)
_SUBPACKAGES = ("core", "eval", "ik", "io", "keypoints", "kernels", "pipeline", "viz", "cli",
                "lightning")

__all__ = [
    "KinePoseError",
    "InputError",
    "FormatError",
    "ConfigError",
    "OptionsError",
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
    "KinePoseStream",
    "StreamResult",
    "FitOptions",
    "LMOptions",
    "LBFGSOptions",
    "SLSQPOptions",
    "SolverResult",
    "StopReason",
    "torch_threads",
    "MODES",
    "METHODS",
    "get_solver",
    "analytic_init",
    "KinePoseLoss",
    "KinePoseLayer",
    "plausibility_loss",
    "rom_violation_loss",
    "bone_length_loss",
    "direction_loss",
    "temporal_energy",
    "IKProblem",
    "build_problem",
    "problem_loss",
    "to_skeleton_frame",
    "scale_skeleton",
    "write_skeleton_yaml",
    "mpjas",
    "paper_sequences",
    "generate_sequences",
    "BvhMotion",
    "read_keypoints",
    "read_bvh",
    "write_bvh",
    "skeleton_from_bvh",
    "read_mot",
    "write_mot",
    "write_opensim",
    "write_osim",
    "read_npz",
    "write_npz",
    "read_csv",
    "write_csv",
    "write_motion_csv",
    "skeleton_from_urdf",
    "skeleton_to_urdf",
    "view",
]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__, _SUBPACKAGES)
