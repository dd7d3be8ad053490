"""The LM entry point: :func:`solve_lm`, and :func:`lm_backend`, the one function that
chooses between the torch reference (:mod:`.reference`) and the fused numba kernels
(:mod:`.fused`); the fitter asks it too."""

from __future__ import annotations

from ....kernels.support import use_numba
from ...options import LMOptions
from ...problem import IKProblem
from ...result import SolverResult
from .fused import fused_applies, solve_lm_fused
from .reference import solve_lm_torch

__all__ = ["solve_lm", "lm_backend"]


def lm_backend(problem: IKProblem, options: LMOptions | None = None) -> str:
    """The backend :func:`solve_lm` runs ``problem`` with: ``"numba"`` or ``"torch"``.

    ``options.backend`` ``"auto"``: the fused numba kernels for a CPU problem with a
    ``"root"`` joint when numba is installed and no cost history is tracked, else torch;
    ``"torch"``: torch; ``"numba"``: the kernels.

    Raises:
        ValueError: ``backend="numba"`` where the kernels cannot run (numba missing, a CUDA
            problem, a cost history wanted).
    """
    opt = options or LMOptions()
    if opt.track_cost_history and opt.backend == "numba":
        raise ValueError("solve_lm: track_cost_history needs backend='torch' or 'auto'")
    applies = fused_applies(problem) and not opt.track_cost_history
    return "numba" if use_numba(opt.backend, applies, "lm", "solve_lm") else "torch"


def solve_lm(problem: IKProblem, options: LMOptions | None = None, **kwargs) -> SolverResult:
    """Batched projected Levenberg-Marquardt on the least-squares counterpart of the paper's loss.

    See :mod:`kinepose_torch.ik.solvers.lm` for the residuals. Problems with ``temporal_weight ==
    0`` and no previous frame are split into independent frames (each its own damping and stopping
    test); otherwise each problem's ``M`` frames are solved jointly with block cyclic reduction.
    Converged problems stop changing while the others continue (and are dropped from the batch once
    they are at most half of it, so stragglers iterate cheaply). After the least-squares solve,
    ``options.robust`` iteratively-reweighted rounds turn the chordal data term into the paper's
    sum of angles (see :class:`~kinepose_torch.ik.options.LMOptions`).

    Args:
        problem: ``B`` problems of ``M`` frames (:class:`~kinepose_torch.ik.problem.IKProblem`).
        options: :class:`~kinepose_torch.ik.options.LMOptions` (default: its defaults).
        **kwargs: Fields of :class:`~kinepose_torch.ik.options.LMOptions` overriding
            ``options`` (e.g. ``solve_lm(problem, robust=0, max_iter=50)``); and
            ``warm_chain=T`` (fused backend, frame problems): frame ``t`` of each run of
            ``T`` consecutive problems starts from frame ``t - 1``'s answer (paper 1b).
            ``backend`` (:func:`lm_backend`).
    Returns:
        :class:`~kinepose_torch.ik.result.SolverResult`: ``params (B, M, P)`` inside the ROM
        box (root rotation vectors of norm <= pi), ``loss`` = :func:`problem_loss` (the
        paper's objective), ``iterations (B,)`` summed over the rounds, ``converged (B,)`` and
        ``stop_code (B,)`` of the last round (for split problems: the most iterations of any
        frame, whether all frames converged, the worst stop reason), and with
        ``track_cost_history`` the least-squares cost ``(B, L)`` at the start and after each
        iteration of every round (rounds concatenated; each round reweights the cost),
        held at its last value once a problem has stopped.
    Raises:
        ValueError: unknown option (listing the valid ones) or invalid value.
    """
    warm_chain = int(kwargs.pop("warm_chain", 0))
    opt = LMOptions.from_kwargs(options, where="solve_lm", **kwargs)
    if lm_backend(problem, opt) == "numba":
        return solve_lm_fused(problem, opt, warm_chain=warm_chain)
    if warm_chain:
        raise ValueError("solve_lm: warm_chain needs the numba backend (numba, CPU)")
    return solve_lm_torch(problem, opt)
