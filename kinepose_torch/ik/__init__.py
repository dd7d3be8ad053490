"""Inverse kinematics: the fitter (``KinePose``), the stream, the differentiable layer and
loss, their options and results, the problem built from keypoints, the objective's terms,
the analytic initialisation and the solvers (``ik.solvers``).

The names load on first use (:mod:`kinepose_torch.core.lazy_exports`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.lazy_exports import lazy_exports

if TYPE_CHECKING:
    from .fitter import KinePose
    from .initialization import analytic_init
    from .layer import KinePoseLayer
    from .objective import (
        KinePoseLoss,
        bone_length_loss,
        direction_loss,
        plausibility_loss,
        problem_loss,
        rom_violation_loss,
        temporal_energy,
    )
    from .options import (
        MODES,
        FitOptions,
        LayerOptions,
        LBFGSOptions,
        LMOptions,
        SLSQPOptions,
        StreamOptions,
        split_options,
    )
    from .problem import IKProblem, build_problem
    from .result import FitResult, FittedPose, SolverResult, StopReason, StreamResult
    from .solvers import METHODS, get_solver
    from .stream import KinePoseStream
    from .threads import torch_threads

#: public name -> the module that defines it (imported on first access)
_EXPORTS: dict[str, str] = {
    "KinePose": ".fitter",
    "FitResult": ".result",
    "FittedPose": ".result",
    "SolverResult": ".result",
    "StopReason": ".result",
    "StreamResult": ".result",
    "KinePoseStream": ".stream",
    "KinePoseLayer": ".layer",
    "KinePoseLoss": ".objective",
    "FitOptions": ".options",
    "LMOptions": ".options",
    "LBFGSOptions": ".options",
    "SLSQPOptions": ".options",
    "LayerOptions": ".options",
    "StreamOptions": ".options",
    "MODES": ".options",
    "split_options": ".options",
    "METHODS": ".solvers",
    "get_solver": ".solvers",
    "torch_threads": ".threads",
    "analytic_init": ".initialization",
    "IKProblem": ".problem",
    "build_problem": ".problem",
    "problem_loss": ".objective",
    "plausibility_loss": ".objective",
    "rom_violation_loss": ".objective",
    "bone_length_loss": ".objective",
    "direction_loss": ".objective",
    "temporal_energy": ".objective",
}

__all__ = [
    "KinePose",
    "FitResult",
    "FittedPose",
    "SolverResult",
    "StopReason",
    "StreamResult",
    "KinePoseStream",
    "KinePoseLayer",
    "KinePoseLoss",
    "FitOptions",
    "LMOptions",
    "LBFGSOptions",
    "SLSQPOptions",
    "LayerOptions",
    "StreamOptions",
    "MODES",
    "split_options",
    "METHODS",
    "get_solver",
    "torch_threads",
    "analytic_init",
    "IKProblem",
    "build_problem",
    "problem_loss",
    "plausibility_loss",
    "rom_violation_loss",
    "bone_length_loss",
    "direction_loss",
    "temporal_energy",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
