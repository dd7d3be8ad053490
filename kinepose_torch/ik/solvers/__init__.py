"""IK solvers. Each is ``solve_<name>(problem: IKProblem, **options) -> SolverOutput``.

- ``lm``: batched, bound-projected Levenberg-Marquardt with an analytic geometric Jacobian and
  a block-tridiagonal temporal system (:mod:`.lm`).
- ``lbfgs``: batched L-BFGS on sigmoid-reparameterised ROM bounds (:mod:`.lbfgs`).
- ``slsqp``: SciPy SLSQP per problem, the paper's algorithm, as a reference (:mod:`.slsqp`).
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["METHODS", "get_solver"]

METHODS = ("lm", "lbfgs", "slsqp")


def get_solver(method: str) -> Callable:
    """The solve function for ``method`` (imported lazily: SLSQP pulls in SciPy)."""
    if method == "lm":
        from .lm import solve_lm

        return solve_lm
    if method == "lbfgs":
        from .lbfgs import solve_lbfgs

        return solve_lbfgs
    if method == "slsqp":
        from .slsqp import solve_slsqp

        return solve_slsqp
    raise ValueError(f"method: unknown solver {method!r}; choose one of {METHODS}")
