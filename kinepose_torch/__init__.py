"""kinepose_torch: biomechanically constrained, temporally optimised inverse kinematics after
any 3D pose estimator (KinePose, IMVIP 2022), in PyTorch.

>>> import kinepose_torch as kp
>>> model = kp.KinePose(kp.load_skeleton("kinepose19"))
>>> result = model.fit(points)          # points (T, 17, 3), H36M-17 order, Z up
>>> result.global_rotations.shape       # (T, 19, 3, 3)

The top level holds what a user of the fitter, the stream and the layer needs; the rest is
one attribute further, in its subpackage: ``kp.ik`` (solvers, problems, objective terms,
threads), ``kp.io`` (readers and writers), ``kp.eval`` (metrics, the paper's protocol, the
quality report), ``kp.keypoints`` (formats, frames, scaling), ``kp.core`` (configs, FK).

The names load on first use (PEP 562): ``import kinepose_torch`` imports nothing heavy,
not even torch, so the command line answers ``--version`` and ``--help`` at once; the first
``kinepose_torch.KinePose`` imports the fitter (and torch).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .core.lazy_exports import lazy_exports

if TYPE_CHECKING:
    from .core.errors import ConfigError, FormatError, InputError, KinePoseError, OptionsError
    from .core.pose import Pose
    from .core.skeleton import Skeleton, load_skeleton
    from .ik.fitter import KinePose
    from .ik.layer import KinePoseLayer
    from .ik.objective import KinePoseLoss
    from .ik.options import (
        FitOptions,
        LayerOptions,
        LBFGSOptions,
        LMOptions,
        SLSQPOptions,
        StreamOptions,
    )
    from .ik.result import FitResult, StreamResult
    from .ik.stream import KinePoseStream
    from .io.readers import read_keypoints
    from .keypoints.formats import KeypointFormat, load_keypoint_format
    from .keypoints.reference_frames import to_skeleton_frame
    from .viz.viewer import view

__version__ = "0.1.0"

#: public name -> the module that defines it (imported on first access)
_EXPORTS: dict[str, str] = {
    "KinePose": ".ik.fitter",
    "FitOptions": ".ik.options",
    "LMOptions": ".ik.options",
    "LBFGSOptions": ".ik.options",
    "SLSQPOptions": ".ik.options",
    "FitResult": ".ik.result",
    "KinePoseStream": ".ik.stream",
    "StreamOptions": ".ik.options",
    "StreamResult": ".ik.result",
    "KinePoseLayer": ".ik.layer",
    "LayerOptions": ".ik.options",
    "KinePoseLoss": ".ik.objective",
    "Skeleton": ".core.skeleton",
    "load_skeleton": ".core.skeleton",
    "Pose": ".core.pose",
    "KeypointFormat": ".keypoints.formats",
    "load_keypoint_format": ".keypoints.formats",
    "to_skeleton_frame": ".keypoints.reference_frames",
    "read_keypoints": ".io.readers",
    "KinePoseError": ".core.errors",
    "InputError": ".core.errors",
    "FormatError": ".core.errors",
    "ConfigError": ".core.errors",
    "OptionsError": ".core.errors",
    "view": ".viz.viewer",
}

#: subpackages reachable as attributes (``kinepose_torch.io.read_bvh``)
_SUBPACKAGES = ("core", "eval", "ik", "io", "keypoints", "kernels", "pipeline", "viz", "cli",
                "lightning")

__all__ = [
    "KinePose",
    "FitOptions",
    "LMOptions",
    "LBFGSOptions",
    "SLSQPOptions",
    "FitResult",
    "KinePoseStream",
    "StreamOptions",
    "StreamResult",
    "KinePoseLayer",
    "LayerOptions",
    "KinePoseLoss",
    "Skeleton",
    "load_skeleton",
    "Pose",
    "KeypointFormat",
    "load_keypoint_format",
    "to_skeleton_frame",
    "read_keypoints",
    "KinePoseError",
    "InputError",
    "FormatError",
    "ConfigError",
    "OptionsError",
    "view",
]

#: names that were top-level before the API was trimmed -> where they live now (the error
#: for ``kinepose_torch.<name>`` says so)
_MOVED: dict[str, str] = {
    **{n: "core" for n in ("FKOutput", "SkeletonConfig", "JointConfig", "load_skeleton_config",
                           "parse_skeleton_config")},
    **{n: "ik" for n in ("SolverResult", "StopReason", "torch_threads", "MODES", "METHODS",
                         "get_solver", "analytic_init", "IKProblem", "build_problem",
                         "problem_loss", "plausibility_loss", "rom_violation_loss",
                         "bone_length_loss", "direction_loss", "temporal_energy")},
    **{n: "keypoints" for n in ("scale_skeleton", "write_skeleton_yaml")},
    **{n: "eval" for n in ("mpjas", "paper_sequences", "generate_sequences")},
    **{n: "io" for n in ("BvhMotion", "read_bvh", "write_bvh", "skeleton_from_bvh", "read_mot",
                         "write_mot", "write_opensim", "write_osim", "read_npz", "write_npz",
                         "read_csv", "write_csv", "write_motion_csv", "skeleton_from_urdf",
                         "skeleton_to_urdf")},
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__, _SUBPACKAGES, moved=_MOVED)
