"""IK solvers, one calling convention: ``solve(problem, options) -> SolverResult``.

- ``lm``: batched, bound-projected Levenberg-Marquardt with an analytic geometric Jacobian and
  a block-tridiagonal temporal system (:mod:`.lm`, options :class:`LMOptions`).
- ``lbfgs``: batched L-BFGS on sigmoid-reparameterised ROM bounds (:mod:`.lbfgs`,
  :class:`LBFGSOptions`).
- ``slsqp``: SciPy SLSQP per problem, the paper's algorithm, as a reference (:mod:`.slsqp`,
  :class:`SLSQPOptions`).

Every solver takes an :class:`~kinepose_torch.ik.problem.IKProblem` and its options object
(or keyword options, mapped into it) and returns a
:class:`~kinepose_torch.ik.result.SolverResult`. :data:`METHODS` is the registry the fitter
and the command line read.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from ..options import SOLVER_OPTIONS, LBFGSOptions, LMOptions, SLSQPOptions

__all__ = ["METHODS", "get_solver", "options_class", "LMOptions", "LBFGSOptions",
           "SLSQPOptions"]

#: Solver method names (``KinePose.fit(method=...)``, ``kinepose fit --method``).
METHODS: tuple[str, ...] = tuple(SOLVER_OPTIONS)

#: method -> (module, function); imported lazily (SLSQP pulls in SciPy).
_SOLVERS = {"lm": (".lm", "solve_lm"), "lbfgs": (".lbfgs", "solve_lbfgs"),
            "slsqp": (".slsqp", "solve_slsqp")}


def get_solver(method: str) -> Callable:
    """The solve function of ``method``: ``solve(problem, options=None, **options)``.

    Raises:
        ValueError: unknown method (listing :data:`METHODS`).
    """
    if method not in _SOLVERS:
        raise ValueError(f"method: unknown solver {method!r}; choose one of {METHODS}")
    if method not in _RESOLVED:  # import once (import_module costs ~0.1 ms per fit call)
        module, name = _SOLVERS[method]
        _RESOLVED[method] = getattr(importlib.import_module(module, __name__), name)
    return _RESOLVED[method]


_RESOLVED: dict[str, Callable] = {}


def options_class(method: str) -> type:
    """The options dataclass of ``method`` (e.g. :class:`LMOptions` for ``"lm"``)."""
    if method not in SOLVER_OPTIONS:
        raise ValueError(f"method: unknown solver {method!r}; choose one of {METHODS}")
    return SOLVER_OPTIONS[method]
