"""The options of the differentiable layer (:class:`LayerOptions`) and of the stream
(:class:`StreamOptions`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ...core.errors import OptionsError
from .base import OptionsBase, numeric_spec
from .fit import FitOptions

__all__ = ["LayerOptions", "StreamOptions", "LAYER_MODES", "BACKWARDS", "HESSIANS"]

#: Modes of :class:`~kinepose_torch.ik.layer.KinePoseLayer` (:attr:`LayerOptions.mode`).
LAYER_MODES = ("frame", "sequence")
#: Backward passes of the layer (:attr:`LayerOptions.backward`).
BACKWARDS = ("implicit", "unroll", "none")
#: Hessians of the implicit backward (:attr:`LayerOptions.hessian`).
HESSIANS = ("exact", "gauss-newton")


@dataclass(frozen=True)
class LayerOptions(OptionsBase):
    """How :class:`~kinepose_torch.ik.layer.KinePoseLayer` fits and differentiates.

    Attributes:
        mode: ``"sequence"`` (the whole clip as one temporal problem) or ``"frame"`` (every
            frame alone, no temporal term).
        backward: ``"implicit"`` (implicit function theorem at the solution), ``"unroll"``
            (autograd through ``unroll_steps`` Gauss-Newton steps) or ``"none"``.
        temporal_weight: lambda (sequence mode), motion-scaled as in ``fit``; ``None``: the
            sequence mode's default (0.5).
        hessian: ``"exact"`` or ``"gauss-newton"`` for the implicit backward.
        unroll_steps: Gauss-Newton steps kept in the graph for ``backward="unroll"`` (>= 1).
        tol: LM stopping tolerance; ``None``: ``1e-10``.
        max_iter: LM iteration cap.
        ridge: Relative ridge of the backward solve; ``None``:
            :func:`~kinepose_torch.ik.implicit.default_ridge`.
        newton_steps: Newton steps after the LM; ``None``: 2 in float64, 1 in float32.
        init: ``"analytic"`` or ``"rest"``, as in ``fit``.
        num_threads: torch threads during the forward and the implicit backward
            (restored afterwards); ``None`` keeps torch's.
    """

    mode: str = "sequence"
    backward: str = "implicit"
    temporal_weight: float | None = None
    hessian: str = "exact"
    unroll_steps: int = 5
    tol: float | None = None
    max_iter: int = 200
    ridge: float | None = None
    newton_steps: int | None = None
    init: str = "analytic"
    num_threads: int | None = 1

    _spec: ClassVar[dict[str, tuple]] = {
        "mode": ("choice", LAYER_MODES),
        "backward": ("choice", BACKWARDS),
        "temporal_weight": numeric_spec("float", 0, optional=True),
        "hessian": ("choice", HESSIANS),
        "unroll_steps": numeric_spec("int", 1),
        "tol": numeric_spec("float", 0, strict=True, optional=True),
        "max_iter": numeric_spec("int", 0),
        "ridge": numeric_spec("float", 0, optional=True),
        "newton_steps": numeric_spec("int", 0, optional=True),
        "init": ("choice", ("analytic", "rest")),
        "num_threads": numeric_spec("int", 1, optional=True),
    }

    @property
    def resolved_temporal_weight(self) -> float:
        """lambda: ``temporal_weight`` or 0.5 in sequence mode, 0 in frame mode."""
        if self.mode != "sequence":
            return 0.0
        if self.temporal_weight is None:
            return FitOptions.DEFAULT_TEMPORAL_WEIGHT["sequence"]
        return float(self.temporal_weight)


@dataclass(frozen=True)
class StreamOptions(OptionsBase):
    """How :class:`~kinepose_torch.ik.stream.KinePoseStream` fits frame by frame.

    Attributes:
        lag: Frames of delay ``L >= 0``: a step at frame ``t`` returns frame ``t - L``.
        window: Frames solved jointly at each step; ``None``: ``lag + 1`` (the frames not yet
            returned; the returned past is frozen and enters as the prior of the window's
            first frame); at least ``lag + 1``.
        temporal_weight: lambda of Eq. 10, motion-scaled as offline, on noisy keypoints.
        clean_temporal_weight: lambda on keypoints that the chain fits exactly; between the
            two by the recent fit error ``e`` (the lower quartile of the newest frames'
            ``L_frame``, rad): ``clean + (temporal_weight - clean) * e / (e + noise_level)``.
            A small lambda does not hold an observed joint back (at lag 0 the temporal term
            only lags), while any lambda > 0 keeps a straight limb's unobserved twist.
            ``None``: ``temporal_weight`` at any noise.
        noise_level: The fit error ``e`` (rad of ``L_frame``, ~0.005 per mm of keypoint
            noise on an adult) at which lambda and ``extrapolate`` are half-way between
            clean and noisy; ``None``: treat all input as noisy (``temporal_weight``, no
            extrapolation, no polished re-start).
        extrapolate: The frozen past's prior for the window's first frame is the last frozen
            frame moved on by ``extrapolate`` times its last step (a straight limb's twist
            keeps turning as it did; 0: hold it), scaled by ``1 - e / (e + noise_level)``
            (noisy steps are not extrapolated).
        max_iter: LM iterations of the least-squares pass of each step.
        robust: IRLS rounds of each step; ``robust_iter`` their iteration cap.
        history: Past frames of the motion-scale estimate (>= 2).
        num_threads: torch threads while stepping (:func:`~kinepose_torch.ik.threads.
            torch_threads`); ``None`` keeps torch's.
        root_temporal: ``"relative"`` or ``"vector"`` (see
            :class:`~kinepose_torch.ik.problem.IKProblem`).
    """

    lag: int = 0
    window: int | None = None
    temporal_weight: float = 0.5
    max_iter: int = 10
    robust: int = 2
    robust_iter: int = 4
    history: int = 120
    num_threads: int | None = 1
    root_temporal: str = "relative"
    clean_temporal_weight: float | None = 0.02
    noise_level: float | None = 0.002
    extrapolate: float = 0.95

    _spec: ClassVar[dict[str, tuple]] = {
        "lag": numeric_spec("int", 0),
        "window": numeric_spec("int", 1, optional=True),
        "temporal_weight": numeric_spec("float", 0),
        "max_iter": numeric_spec("int", 0),
        "robust": numeric_spec("int", 0),
        "robust_iter": numeric_spec("int", 0),
        "history": numeric_spec("int", 2),
        "num_threads": numeric_spec("int", 1, optional=True),
        "root_temporal": ("choice", ("relative", "vector")),
        "extrapolate": numeric_spec("float", 0),
        "clean_temporal_weight": numeric_spec("float", 0, optional=True),
        "noise_level": numeric_spec("float", 0, strict=True, optional=True),
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.window is not None and self.window < self.lag + 1:
            raise OptionsError(f"StreamOptions.window: must be >= lag + 1 = {self.lag + 1}, "
                               f"got {self.window!r}")

    @property
    def resolved_window(self) -> int:
        """``window``, or ``lag + 1``."""
        return self.lag + 1 if self.window is None else self.window
