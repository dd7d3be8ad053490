"""Options of a fit, as small frozen dataclasses that validate themselves.

* :class:`FitOptions` — the algorithm (paper's 1a / 1b / 2 / whole sequence), the solver
  method, the analytic / rest start and the torch threads of :meth:`KinePose.fit`.
* :class:`LMOptions`, :class:`LBFGSOptions`, :class:`SLSQPOptions` — one per solver of
  :mod:`kinepose_torch.ik.solvers` (registry: :data:`SOLVER_OPTIONS`).
* :func:`fit_options`, :func:`split_options` — the two objects a fit runs with, from what
  ``fit`` was given or from one flat mapping of option names (a config, a sweep trial).

Every field is checked on construction (``__post_init__``): a wrong type (``bool`` where a
number is wanted counts as wrong), a negative, NaN or infinite number, a value outside the
option's range or an unknown choice raises ``ValueError`` naming the option. An unknown
option name raises the same ``ValueError`` for every class, listing the valid names
(:meth:`from_kwargs`). Change a field with :func:`dataclasses.replace` (validated again).

This module imports only the standard library: the registries here are what the CLI and the
fitter read without importing a solver.
"""


from __future__ import annotations

from .base import OptionsBase
from .fit import INITS, MODES, FitOptions
from .layer import BACKWARDS, HESSIANS, LAYER_MODES, LayerOptions, StreamOptions
from .resolve import FIT_KEYWORDS, fit_options, removed_keywords, split_options
from .solvers import (
    SOLVER_OPTIONS,
    LBFGSOptions,
    LMOptions,
    SLSQPOptions,
    SolverOptions,
    solver_options,
)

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
    "FIT_KEYWORDS",
    "fit_options",
    "split_options",
    "removed_keywords",
    "LayerOptions",
    "StreamOptions",
    "LAYER_MODES",
    "BACKWARDS",
    "HESSIANS",
]

