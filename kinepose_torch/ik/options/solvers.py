"""The options of each solver (:mod:`kinepose_torch.ik.solvers`): :class:`LMOptions`,
:class:`LBFGSOptions`, :class:`SLSQPOptions`, the registry :data:`SOLVER_OPTIONS` and
:func:`solver_options`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from ...core.errors import OptionsError
from ...kernels.support import BACKENDS
from .base import OptionsBase, numeric_spec

__all__ = ["LMOptions", "LBFGSOptions", "SLSQPOptions", "SolverOptions", "SOLVER_OPTIONS",
           "solver_options"]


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
        "max_iter": numeric_spec("int", 0),
        "tol": numeric_spec("float", 0),
        "damping": numeric_spec("float", 0, strict=True),
        "atol": numeric_spec("float", 0, optional=True),
        "diag_floor": numeric_spec("float", 0),
        "max_damping": numeric_spec("float", 0, strict=True),
        "min_accept": numeric_spec("float", 0),
        "num_threads": numeric_spec("int", 1, optional=True),
        "compact": ("bool",),
        "robust": numeric_spec("int", 0),
        "robust_eps": numeric_spec("float", 0, strict=True),
        "huber": numeric_spec("float", 0),
        "robust_iter": numeric_spec("int", 1, optional=True),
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
        "max_iter": numeric_spec("int", 1),
        "history": numeric_spec("int", 1, optional=True),
        "tol": numeric_spec("float", 0, optional=True),
        "margin": numeric_spec("float", 0),
        "smooth": ("bool",),
        "optimizer": ("choice", ("batched", "torch.optim")),
        "gtol": numeric_spec("float", 0),
        "penalty": numeric_spec("float", 0),
        "max_ls": numeric_spec("int", 1),
        "step0": numeric_spec("float", 0, strict=True),
        "track_cost_history": ("bool",),
        "dense_max": numeric_spec("int", 0),
        "atol": numeric_spec("float", 0, optional=True),
        "smooth_iter": numeric_spec("int", 0, optional=True),
        "precondition": ("choice", ("none", "frames", "all")),
        "precondition_damping": numeric_spec("float", 0, strict=True),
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
        "max_iter": numeric_spec("int", 1),
        "ftol": numeric_spec("float", 0, strict=True),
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
