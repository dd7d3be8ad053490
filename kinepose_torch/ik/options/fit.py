"""The options of :meth:`~kinepose_torch.ik.fitter.KinePose.fit`: :class:`FitOptions` (the
algorithm, not the solver), the modes and starts."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ...core.errors import OptionsError
from .base import OptionsBase, check_choice, check_flag, numeric_spec
from .solvers import SOLVER_OPTIONS

__all__ = ["MODES", "INITS", "FitOptions"]

#: Fit algorithms (:class:`FitOptions.mode`).
MODES = ("frame", "patch", "sequence")
#: Starts of a fit (:class:`FitOptions.init`).
INITS = ("analytic", "rest", "previous")


@dataclass(frozen=True)
class FitOptions(OptionsBase):
    """How :meth:`~kinepose_torch.ik.fitter.KinePose.fit` fits (the algorithm, not the solver).

    Attributes:
        mode: ``"frame"`` (paper 1a / 1b), ``"patch"`` (paper 2) or ``"sequence"`` (the
            whole clip as one temporal problem).
        method: Solver, a key of :data:`SOLVER_OPTIONS` (``"lm"``, ``"lbfgs"``, ``"slsqp"``).
        warm_start: Frame mode: frame ``t`` starts from frame ``t - 1``'s answer (paper 1b).
        patch_size: Patch mode: frames per patch ``M`` (>= 1).
        temporal_weight: lambda of Eq. 10 (>= 0), motion-scaled (see
            :mod:`kinepose_torch.ik.fitter`); ``None``: the mode's default
            (:attr:`resolved_temporal_weight`).
        preoptimize: Temporal modes: start from a frame-mode fit (the paper's Algorithm 1
            before 2) instead of the start ``init``; ``None``: True for ``patch``, False for
            ``sequence`` (:attr:`resolved_preoptimize`).
        init: ``"analytic"`` (swing/twist from link directions), ``"rest"`` (the paper's
            rest-pose start) or ``"previous"`` (frame mode: as ``warm_start=True``).
        num_threads: torch intra-op threads while fitting, restored afterwards on every path
            (:func:`kinepose_torch.ik.threads.torch_threads`); ``None`` keeps the caller's.
            Default 1: the solvers run many small batched ops, where more threads mostly add
            synchronisation (timings: README, "Speed").
        temporal: Temporal weighting of the temporal modes: ``"adaptive"`` (per frame and
            angle, from the data's noise and observability,
            :mod:`kinepose_torch.ik.temporal_weights`) or ``"paper"`` (Eq. 8/10 uniform,
            lambda over the clip's median link-direction step).
        soft_rom: Soft ROMs (``lm`` only): weight of a penalty per rad^2 past a ROM bound
            instead of the wall (0 = hard walls); see ``metrics.rom_report``.
        min_confidence: Keypoints of lower confidence count as missing.
        root_temporal: The root's change in the temporal term: ``"relative"`` (the relative
            rotation, no flip where the rotation vector wraps) or ``"vector"`` (the
            rotation-vector difference, quadratic in the parameters).
        outlier_threshold: Keypoints further than this many robust scales from a robust
            local fit of their own trajectory (or ending a link whose length changes
            suddenly) count as missing and are bridged like gaps
            (:mod:`kinepose_torch.keypoints.outliers`; reported in ``FitResult.outliers``);
            0 turns the test off. Default 6: no keypoint of the shared real clips is
            rejected (largest score 2.3 on VideoPose3D, 3.7 over 169 mocap clips).
    """

    mode: str = "sequence"
    method: str = "lm"
    warm_start: bool = False
    patch_size: int = 5
    temporal_weight: float | None = None
    preoptimize: bool | None = None
    init: str = "analytic"
    num_threads: int | None = 1
    temporal: str = "adaptive"
    soft_rom: float = 0.0
    min_confidence: float = 0.0
    root_temporal: str = "relative"
    outlier_threshold: float = 6.0

    _spec: ClassVar[dict[str, tuple]] = {
        "temporal": ("choice", ("adaptive", "paper")),
        "soft_rom": numeric_spec("float", 0),
        "min_confidence": numeric_spec("float", 0),
        "root_temporal": ("choice", ("relative", "vector")),
        "outlier_threshold": numeric_spec("float", 0),
        "mode": ("choice", MODES),
        "warm_start": ("bool",),
        "patch_size": numeric_spec("int", 1),
        "temporal_weight": numeric_spec("float", 0, optional=True),
        "init": ("choice", INITS),
        "num_threads": numeric_spec("int", 1, optional=True),
    }

    #: Default lambda per mode: the optima of the lambda ablation (experiments/paper_tables.py).
    DEFAULT_TEMPORAL_WEIGHT: ClassVar[dict[str, float]] = {"sequence": 0.5, "patch": 0.1}

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("FitOptions", "method", self.method, tuple(SOLVER_OPTIONS))
        if self.soft_rom > 0 and self.method != "lm":
            raise OptionsError(f"FitOptions.soft_rom: soft ROMs need method='lm', got "
                             f"method={self.method!r}")
        if self.preoptimize is not None:
            check_flag("FitOptions", "preoptimize", self.preoptimize)
        # options that another one makes meaningless are errors, not silently ignored
        if self.warm_start and self.mode != "frame":
            raise OptionsError(f"FitOptions.warm_start: applies to mode='frame', not "
                             f"mode={self.mode!r}; drop one of them")
        if self.init == "previous" and self.mode != "frame":
            raise OptionsError(f"FitOptions.init: 'previous' applies to mode='frame', not "
                             f"mode={self.mode!r}; use 'analytic' or 'rest'")
        # (0 is no temporal term: the layer and frame-mode callers pass it explicitly)
        if self.temporal_weight not in (None, 0) and self.mode == "frame":
            raise OptionsError(f"FitOptions.temporal_weight: mode='frame' has no temporal term "
                             f"(got temporal_weight={self.temporal_weight:g}); use mode "
                             "'patch' or 'sequence', or drop it")
        if self.preoptimize is not None and self.mode == "frame":
            raise OptionsError("FitOptions.preoptimize: the frame-mode pre-fit applies to the "
                             "temporal modes, not mode='frame'; drop it")

    @property
    def resolved_temporal_weight(self) -> float:
        """``temporal_weight``, or the mode's default (0 in frame mode)."""
        if self.temporal_weight is not None:
            return float(self.temporal_weight)
        return self.DEFAULT_TEMPORAL_WEIGHT.get(self.mode, 0.0)

    @property
    def resolved_preoptimize(self) -> bool:
        """``preoptimize``, or its default for the mode (True for ``patch``)."""
        return self.mode == "patch" if self.preoptimize is None else self.preoptimize

    @property
    def resolved_warm_start(self) -> bool:
        """Whether frames start from their predecessor (``warm_start`` or ``init="previous"``)."""
        return self.warm_start or self.init == "previous"
