"""From what a caller passes to :meth:`~kinepose_torch.ik.fitter.KinePose.fit` to the two
options objects a fit runs with: :class:`FitOptions` and the method's solver options.

* :func:`fit_options` — ``options`` / ``solver_options`` plus the two common keywords
  ``mode`` and ``method`` (which override the same fields of ``options``).
* :func:`split_options` — one flat mapping of option names (a config file's section, a
  sweep's trial) split into the two objects.
* :func:`removed_keywords` — the error for a keyword that ``fit`` no longer takes, naming
  the options object that holds it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

from ...core.errors import OptionsError
from .base import OptionsBase
from .fit import FitOptions
from .solvers import SOLVER_OPTIONS, solver_options

__all__ = ["FIT_KEYWORDS", "fit_options", "split_options", "removed_keywords"]

#: The keywords of :meth:`KinePose.fit` besides ``points``.
FIT_KEYWORDS = ("keypoint_format", "confidence", "options", "solver_options", "mode", "method")


def fit_options(options: FitOptions | None = None,
                solver: OptionsBase | Mapping[str, Any] | None = None, *,
                mode: str | None = None, method: str | None = None
                ) -> tuple[FitOptions, Any]:
    """The :class:`FitOptions` and solver options of a fit.

    Args:
        options: The fit's options (default: :class:`FitOptions`'s defaults).
        solver: The solver's options object (its type sets the method when neither
            ``method`` nor ``options`` names another one) or a mapping of its option names.
        mode, method: Override ``options.mode`` / ``options.method`` (``None``: keep them).
    Returns:
        ``(fit_options, solver_options)``, both validated.
    Raises:
        OptionsError: ``options`` not a FitOptions, an unknown or invalid option, solver
            options of another method.
    """
    base = options if options is not None else FitOptions()
    if not isinstance(base, FitOptions):
        raise OptionsError(f"options: expected FitOptions, got {type(base).__name__}")
    changes: dict[str, Any] = {k: v for k, v in (("mode", mode), ("method", method))
                               if v is not None}
    if method is None and solver is not None and not isinstance(solver, Mapping):
        for name, cls in SOLVER_OPTIONS.items():
            if type(solver) is cls:
                changes["method"] = name
    opts = dataclasses.replace(base, **changes) if changes else base
    return opts, solver_options(opts.method, solver)


def split_options(values: Mapping[str, Any], base: FitOptions | None = None
                  ) -> tuple[FitOptions, Any]:
    """:class:`FitOptions` and the method's solver options from one flat mapping of names,
    e.g. ``{"mode": "patch", "patch_size": 3, "max_iter": 50}``.

    Args:
        values: Fields of :class:`FitOptions` and of the solver options of the method they
            name (``values["method"]``, else ``base.method``, else ``"lm"``).
        base: Options whose fields are kept where ``values`` does not set them.
    Raises:
        OptionsError: a name of neither class (listing the valid ones), an invalid value.
    """
    fit_names = set(FitOptions.names())
    fit = FitOptions.from_kwargs(base, where="options",
                                 **{k: v for k, v in values.items() if k in fit_names})
    rest = {k: v for k, v in values.items() if k not in fit_names}
    return fit, solver_options(fit.method, rest)


def removed_keywords(names: Iterable[str], method: str = "lm", where: str = "fit"
                     ) -> OptionsError:
    """The error for keywords that ``fit`` does not take: each one's options object
    (``fit(mode=...)`` still works; ``fit(warm_start=True)`` becomes
    ``fit(options=FitOptions(warm_start=True))``, ``fit(max_iter=5)``
    ``fit(solver_options=LMOptions(max_iter=5))``).

    Args:
        names: The keywords given.
        method: The fit's solver method (whose options class is suggested first).
        where: The function's name in the message.
    """
    own = SOLVER_OPTIONS.get(method)
    hints: list[str] = []
    unknown: list[str] = []
    for name in sorted(names):
        if name in FitOptions.names():
            hints.append(f"{where}({name}=...) was removed: pass "
                         f"options=FitOptions({name}=...)")
            continue
        owners = [cls for cls in SOLVER_OPTIONS.values() if name in cls.names()]
        if own is not None and own in owners:
            owners = [own]
        if owners:
            hints.append(f"{where}({name}=...) was removed: pass solver_options="
                         f"{owners[0].__name__}({name}=...)")
        else:
            unknown.append(name)
    if unknown:
        solver = own.__name__ if own is not None else "the solver's options"
        hints.append(f"{where}(): unknown keyword(s) {unknown}; it takes {list(FIT_KEYWORDS)}, "
                     f"the fit's options in FitOptions {list(FitOptions.names())} and the "
                     f"solver's in {solver}")
    return OptionsError("; ".join(hints))
