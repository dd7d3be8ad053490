"""Options of a fit, as small frozen dataclasses that validate themselves.

* :class:`FitOptions` — the algorithm (paper's 1a / 1b / 2 / whole sequence), the solver
  method, the analytic / rest start and the torch threads of :meth:`KinePose.fit`.
* :class:`LMOptions`, :class:`LBFGSOptions`, :class:`SLSQPOptions` — one per solver of
  :mod:`kinepose_torch.ik.solvers` (registry: :data:`SOLVER_OPTIONS`).

Every field is checked on construction (``__post_init__``): a wrong type (``bool`` where a
number is wanted counts as wrong), a negative, NaN or infinite number, a value outside the
option's range or an unknown choice raises ``ValueError`` naming the option. An unknown
option name raises the same ``ValueError`` for every class, listing the valid names
(:meth:`from_kwargs`). Change a field with :func:`dataclasses.replace` (validated again).

This module imports only the standard library: the registries here are what the CLI and the
fitter read without importing a solver.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

from ..core.errors import OptionsError
from ..kernels.support import BACKENDS

__all__ = [
    "MODES",
    "OptionsBase",
    "INITS",
    "FitOptions",
    "LMOptions",
    "LBFGSOptions",
    "SLSQPOptions",
    "SolverOptions",
    "SOLVER_OPTIONS",
    "solver_options",
    "LayerOptions",
    "StreamOptions",
    "LAYER_MODES",
    "BACKWARDS",
    "HESSIANS",
]

#: Fit algorithms (:class:`FitOptions.mode`).
MODES = ("frame", "patch", "sequence")
#: Starts of a fit (:class:`FitOptions.init`).
INITS = ("analytic", "rest", "previous")

_T = TypeVar("_T", bound="OptionsBase")


def _number(owner: str, name: str, value: Any, *, integer: bool = False,
            minimum: float | None = None, strict: bool = False, optional: bool = False
            ) -> int | float | None:
    """``value`` as an int / float checked against its range, or ``ValueError``."""
    if value is None and optional:
        return None
    kind = "an int" if integer else "a number"
    ok_type = isinstance(value, numbers.Integral if integer else numbers.Real)
    if isinstance(value, bool) or not ok_type:
        extra = " or None" if optional else ""
        raise OptionsError(f"{owner}.{name}: expected {kind}{extra}, got {value!r} "
                         f"({type(value).__name__})")
    out: int | float = int(value) if integer else float(value)
    if not math.isfinite(out):
        raise OptionsError(f"{owner}.{name}: expected a finite number, got {value!r}")
    if minimum is not None and (out <= minimum if strict else out < minimum):
        raise OptionsError(f"{owner}.{name}: must be {'>' if strict else '>='} {minimum}, "
                         f"got {value!r}")
    return out


def _flag(owner: str, name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise OptionsError(f"{owner}.{name}: expected True or False, got {value!r}")
    return value


def _choice(owner: str, name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise OptionsError(f"{owner}.{name}: must be one of {choices}, got {value!r}")
    return value


class OptionsBase:
    """Base of the options dataclasses (FitOptions and the per-solver options): validation
    from ``_spec``, ``from_kwargs`` with one error for unknown names."""

    #: ``{field: spec}`` with spec ``("int" | "float" | "bool", minimum, strict, optional)``
    #: or ``("choice", choices)``.
    _spec: ClassVar[dict[str, tuple]] = {}

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, spec in self._spec.items():
            value = getattr(self, name)
            if spec[0] == "bool":
                new: Any = _flag(owner, name, value)
            elif spec[0] == "choice":
                new = _choice(owner, name, value, spec[1])
            else:
                kind, minimum, strict, optional = spec
                new = _number(owner, name, value, integer=kind == "int", minimum=minimum,
                              strict=strict, optional=optional)
            object.__setattr__(self, name, new)  # normalised (e.g. 1 -> 1.0 for a float)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    @classmethod
    def check_names(cls, names, where: str | None = None) -> None:
        """``ValueError`` listing the valid names if any of ``names`` is not an option."""
        bad = sorted(set(names) - set(cls.names()))
        if bad:
            who = where or cls.__name__
            raise OptionsError(f"{who}: unknown option(s) {bad}; valid options of "
                             f"{cls.__name__}: {list(cls.names())}")

    @classmethod
    def from_kwargs(cls: type[_T], base: _T | None = None, where: str | None = None,
                    **kwargs: Any) -> _T:
        """Options from keyword arguments, optionally on top of ``base``.

        Args:
            base: Options whose fields are kept where ``kwargs`` does not set them.
            where: Prefix of the error message (e.g. ``"solve_lm"``); default the class name.
            **kwargs: Field values.
        Raises:
            ValueError: an unknown name (listing the valid ones) or an invalid value.
        """
        cls.check_names(kwargs, where)
        if base is None:
            return cls(**kwargs)
        if not isinstance(base, cls):
            raise OptionsError(f"{where or cls.__name__}: options must be {cls.__name__}, got "
                             f"{type(base).__name__}")
        return dataclasses.replace(base, **kwargs) if kwargs else base  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (e.g. for JSON records)."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]


def _num(kind: str, minimum: float | None = None, strict: bool = False,
         optional: bool = False) -> tuple:
    return (kind, minimum, strict, optional)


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
        "soft_rom": _num("float", 0),
        "min_confidence": _num("float", 0),
        "root_temporal": ("choice", ("relative", "vector")),
        "outlier_threshold": _num("float", 0),
        "mode": ("choice", MODES),
        "warm_start": ("bool",),
        "patch_size": _num("int", 1),
        "temporal_weight": _num("float", 0, optional=True),
        "init": ("choice", INITS),
        "num_threads": _num("int", 1, optional=True),
    }

    #: Default lambda per mode: the optima of the lambda ablation (experiments/paper_tables.py).
    DEFAULT_TEMPORAL_WEIGHT: ClassVar[dict[str, float]] = {"sequence": 0.5, "patch": 0.1}

    def __post_init__(self) -> None:
        super().__post_init__()
        _choice("FitOptions", "method", self.method, tuple(SOLVER_OPTIONS))
        if self.soft_rom > 0 and self.method != "lm":
            raise OptionsError(f"FitOptions.soft_rom: soft ROMs need method='lm', got "
                             f"method={self.method!r}")
        if self.preoptimize is not None:
            _flag("FitOptions", "preoptimize", self.preoptimize)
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


@dataclass(frozen=True)
class LMOptions(OptionsBase):
    """Options of :func:`~kinepose_torch.ik.solvers.lm.solve_lm` (batched projected LM).

    Attributes:
        max_iter: LM iterations (>= 0; each one FK + Jacobian + one solve). 0 returns the
            (clamped) start.
        tol: Relative stopping test (>= 0): a problem has converged when the cost reduction
            the Gauss-Newton model predicts for the next step is ``<= tol * cost + atol``.
        damping: Initial Marquardt damping ``mu`` (> 0), adapted per problem by Nielsen's
            rule.
        atol: Absolute floor of that test (>= 0); ``None``: ``3 * R * eps**2`` with ``R`` the
            number of frame residuals per problem and ``eps`` the dtype's machine epsilon.
        diag_floor: The damping matrix is ``diag(J^T J) + diag_floor * mean(diag(J^T J))``
            (>= 0), so directions without any effect stay solvable.
        max_damping: A problem whose damping exceeds it stops, not converged (> 0).
        min_accept: A step is accepted when the actual cost reduction is positive and exceeds
            ``min_accept`` times the predicted one (>= 0).
        num_threads: torch intra-op threads while solving, restored afterwards; ``None``
            keeps the caller's. The small batched LAPACK calls always run single-threaded
            (:mod:`~kinepose_torch.ik.solvers.blocktri`).
        compact: Drop finished problems from the working batch.
        robust: Iteratively-reweighted rounds after the least-squares solve (>= 0); each
            reweights every loss vector by ``1 / max(chord, robust_eps)`` so that the data
            term tends to the paper's sum of angles (L1).
        robust_eps: Floor of the chord in that weight (> 0).
        huber: In the robust rounds the temporal differences get Huber weights, quadratic up
            to ``huber`` times the problem's median per-joint change and linear above
            (>= 0; 0 keeps them quadratic).
        robust_iter: Iteration cap of each robust round (>= 1), which starts from the
            previous answer; ``None`` uses ``max_iter``.
        track_cost_history: Record every problem's cost after each iteration in
            :attr:`~kinepose_torch.ik.result.SolverResult.cost_history` (torch backend).
        backend: ``"auto"`` (the fused numba kernels on CPU when numba is installed and no
            cost history is tracked, else torch), ``"torch"`` (the reference implementation,
            CPU and CUDA) or ``"numba"`` (the kernels, :mod:`~kinepose_torch.ik.solvers.lm.fused`;
            an error where they cannot run); :func:`~kinepose_torch.ik.solvers.lm.lm_backend`.
    """

    max_iter: int = 20
    tol: float = 1e-6
    damping: float = 1e-3
    atol: float | None = None
    diag_floor: float = 1e-6
    max_damping: float = 1e10
    min_accept: float = 0.0
    num_threads: int | None = None
    compact: bool = True
    robust: int = 3
    robust_eps: float = 1e-3
    huber: float = 3.0
    robust_iter: int | None = 8
    track_cost_history: bool = False
    backend: str = "auto"

    _spec: ClassVar[dict[str, tuple]] = {
        "max_iter": _num("int", 0),
        "tol": _num("float", 0),
        "damping": _num("float", 0, strict=True),
        "atol": _num("float", 0, optional=True),
        "diag_floor": _num("float", 0),
        "max_damping": _num("float", 0, strict=True),
        "min_accept": _num("float", 0),
        "num_threads": _num("int", 1, optional=True),
        "compact": ("bool",),
        "robust": _num("int", 0),
        "robust_eps": _num("float", 0, strict=True),
        "huber": _num("float", 0),
        "robust_iter": _num("int", 1, optional=True),
        "track_cost_history": ("bool",),
        "backend": ("choice", BACKENDS),
    }


@dataclass(frozen=True)
class LBFGSOptions(OptionsBase):
    """Options of :func:`~kinepose_torch.ik.solvers.lbfgs.solve_lbfgs` (sigmoid-box L-BFGS).

    Attributes:
        max_iter: Iteration limit per problem on the paper's objective (>= 1;
            ``optimizer="torch.optim"``: for the batch), after the ``smooth_iter`` first phase.
        history: L-BFGS memory ``m`` (>= 1); ``None``: dense BFGS, a ``(B, n, n)`` inverse
            Hessian with ``n = M * P``, where ``n <= dense_max``, else L-BFGS with memory
            :data:`~kinepose_torch.ik.solvers.lbfgs.AUTO_MEMORY` (20).
        tol: Stop when an iteration lowers the objective by at most ``tol * |f|`` (>= 0);
            ``None``: ``1e-10`` in float64, ``1e-6`` in float32.
        margin: Widen each finite ROM range by this fraction on both sides before the
            sigmoid map (>= 0; 0 is the plain sigmoid, whose gradient vanishes at the bounds).
        smooth: Minimise squared angles instead of angles (the reported loss is the angles').
        optimizer: ``"batched"`` (per-problem L-BFGS) or ``"torch.optim"``
            (:class:`torch.optim.LBFGS` on the summed loss: one history and step length for
            the whole batch). Both are torch (no numba kernels: no ``backend`` option).
        gtol: Stop when the largest gradient entry (in the unconstrained ``u``) is at most
            this (>= 0).
        penalty: Weight of the squared excess over the true box (>= 0, radians squared).
        max_ls: Line-search trials per iteration (>= 1).
        step0: Largest change of ``u`` on a first (steepest-descent) step (> 0).
        track_cost_history: Record every problem's objective after each iteration
            (``optimizer="batched"`` only; the smooth phase's objective first).
        dense_max: Largest ``n = M * P`` solved by dense BFGS where ``history`` is None
            (>= 0).
        atol: A problem has converged once the paper's objective is at most ``atol``
            radians (the smooth phase: ``atol**2``), (>= 0); ``None``: ``1e-9`` in float64,
            ``1e-6`` in float32.
        smooth_iter: Iterations of a first phase on the smooth least-squares counterpart of
            the objective (chordal frame term, squared temporal changes: the LM's cost,
            :mod:`~kinepose_torch.ik.solvers.lbfgs_smooth`), started from the problem's
            init; the paper's objective follows from its answer (>= 0; 0: none).
            ``None``: 50 for one-frame problems (frame mode, the pre-fit), 0 for temporal
            ones (measured, ``experiments/slsqp_compare.py``: the smooth phase makes frame
            fits 5x faster and more accurate, but temporal fits less accurate).
        precondition: Start (L-)BFGS of one-frame problems (``"frames"``) or of all
            (``"all"``) from the inverse of the per-frame blocks of the Gauss-Newton matrix
            of the smooth objective (L-BFGS: ``H0`` of its two-loop recursion), recomputed
            at the start of each phase (``optimizer="batched"`` only); ``"none"``: a scaled
            identity. Each build costs ``3 P`` forward-mode passes (``P`` for one-frame
            problems). Measured: it makes frame fits faster and more accurate, temporal
            ones slower.
        precondition_damping: Those blocks get ``precondition_damping`` times their mean
            diagonal added (> 0): directions the loss does not see (a limb's twist) stay
            finite.
    """

    max_iter: int = 200
    history: int | None = None
    tol: float | None = None
    margin: float = 1.0
    smooth: bool = False
    optimizer: str = "batched"
    gtol: float = 1e-9
    penalty: float = 1.0
    max_ls: int = 25
    step0: float = 0.1
    track_cost_history: bool = False
    dense_max: int = 256
    atol: float | None = None
    smooth_iter: int | None = None
    precondition: str = "frames"
    precondition_damping: float = 1e-4

    _spec: ClassVar[dict[str, tuple]] = {
        "max_iter": _num("int", 1),
        "history": _num("int", 1, optional=True),
        "tol": _num("float", 0, optional=True),
        "margin": _num("float", 0),
        "smooth": ("bool",),
        "optimizer": ("choice", ("batched", "torch.optim")),
        "gtol": _num("float", 0),
        "penalty": _num("float", 0),
        "max_ls": _num("int", 1),
        "step0": _num("float", 0, strict=True),
        "track_cost_history": ("bool",),
        "dense_max": _num("int", 0),
        "atol": _num("float", 0, optional=True),
        "smooth_iter": _num("int", 0, optional=True),
        "precondition": ("choice", ("none", "frames", "all")),
        "precondition_damping": _num("float", 0, strict=True),
    }


@dataclass(frozen=True)
class SLSQPOptions(OptionsBase):
    """Options of :func:`~kinepose_torch.ik.solvers.slsqp.solve_slsqp` (SciPy, per problem).

    Attributes:
        max_iter: SLSQP iteration limit per problem (>= 1).
        ftol: SLSQP's precision goal on the objective (> 0).
        smooth: Minimise squared angles instead (the reported loss is the angles').
        track_cost_history: Record every problem's objective after each SLSQP iteration.
    """

    max_iter: int = 200
    ftol: float = 1e-10
    smooth: bool = False
    track_cost_history: bool = False

    _spec: ClassVar[dict[str, tuple]] = {
        "max_iter": _num("int", 1),
        "ftol": _num("float", 0, strict=True),
        "smooth": ("bool",),
        "track_cost_history": ("bool",),
    }


SolverOptions = LMOptions | LBFGSOptions | SLSQPOptions

#: Options class per solver method: the solver registry's names (``METHODS``) in order.
SOLVER_OPTIONS: dict[str, type[OptionsBase]] = {
    "lm": LMOptions,
    "lbfgs": LBFGSOptions,
    "slsqp": SLSQPOptions,
}


def solver_options(method: str, options: OptionsBase | Mapping[str, Any] | None = None,
                   **kwargs: Any) -> Any:
    """The options object of ``method`` from an options object and/or keywords.

    Args:
        method: A key of :data:`SOLVER_OPTIONS`.
        options: An instance of the method's options class, a mapping of option names, or
            ``None`` (the defaults).
        **kwargs: Options overriding those of ``options``.
    Raises:
        ValueError: unknown method, an options object of another solver, an unknown option
            name (listing the valid ones) or an invalid value.
    """
    if method not in SOLVER_OPTIONS:
        raise OptionsError(f"method: must be one of {tuple(SOLVER_OPTIONS)}, got {method!r}")
    cls = SOLVER_OPTIONS[method]
    where = f"method={method!r}"
    if isinstance(options, Mapping):
        kwargs = {**options, **kwargs}
        options = None
    if options is not None and not isinstance(options, cls):
        raise OptionsError(f"solver_options: method={method!r} takes {cls.__name__}, got "
                         f"{type(options).__name__}")
    return cls.from_kwargs(options, where=where, **kwargs)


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
        "temporal_weight": _num("float", 0, optional=True),
        "hessian": ("choice", HESSIANS),
        "unroll_steps": _num("int", 1),
        "tol": _num("float", 0, strict=True, optional=True),
        "max_iter": _num("int", 0),
        "ridge": _num("float", 0, optional=True),
        "newton_steps": _num("int", 0, optional=True),
        "init": ("choice", ("analytic", "rest")),
        "num_threads": _num("int", 1, optional=True),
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
        window: Frames solved jointly at each step; ``None``: ``max(4, lag + 2)``; at least
            ``lag + 1``.
        temporal_weight: lambda of Eq. 10, motion-scaled as offline.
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

    _spec: ClassVar[dict[str, tuple]] = {
        "lag": _num("int", 0),
        "window": _num("int", 1, optional=True),
        "temporal_weight": _num("float", 0),
        "max_iter": _num("int", 0),
        "robust": _num("int", 0),
        "robust_iter": _num("int", 0),
        "history": _num("int", 2),
        "num_threads": _num("int", 1, optional=True),
        "root_temporal": ("choice", ("relative", "vector")),
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.window is not None and self.window < self.lag + 1:
            raise OptionsError(f"StreamOptions.window: must be >= lag + 1 = {self.lag + 1}, "
                               f"got {self.window!r}")

    @property
    def resolved_window(self) -> int:
        """``window``, or ``max(4, lag + 2)``."""
        return max(4, self.lag + 2) if self.window is None else self.window

