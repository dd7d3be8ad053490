"""The paper's solver as a reference: scipy SLSQP, one problem at a time.

Each of the ``B`` problems is minimised by :func:`scipy.optimize.minimize` with
``method="SLSQP"`` (Kraft 1988) in float64, with the ROM box as bounds (none for the root's
rotation vector) and the exact autograd gradient of :func:`problem_loss`. The Python loop over
problems is inherent to scipy; use it for reference results, not for speed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import torch

from ..objective import problem_loss
from ..options import SLSQPOptions
from ..problem import IKProblem
from ..result import SolverResult, StopReason

__all__ = ["solve_slsqp", "SLSQPOptions"]

_SLSQP_ITERATION_LIMIT = 9  # scipy's SLSQP exit mode "Iteration limit reached"


def _as_float64(problem: IKProblem) -> IKProblem:
    """A float64 copy of the problem (the skeleton is copied, never converted in place)."""
    if problem.init.dtype == torch.float64 and problem.skeleton.lower.dtype == torch.float64:
        return problem
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(problem):
        v = getattr(problem, f.name)
        if torch.is_tensor(v) and v.is_floating_point():
            fields[f.name] = v.detach().to(torch.float64)
    fields["skeleton"] = copy.deepcopy(problem.skeleton).to(torch.float64)
    return dataclasses.replace(problem, **fields)


def solve_slsqp(problem: IKProblem, options: SLSQPOptions | None = None,
                **kwargs) -> SolverResult:
    """Solve each problem with scipy's SLSQP under the ROM bounds (paper, Sec. 3.3.3).

    Args:
        problem: ``B`` problems of ``M`` frames, ``P`` params.
        options: :class:`~kinepose_torch.ik.options.SLSQPOptions` (default: its defaults).
        **kwargs: Fields of :class:`~kinepose_torch.ik.options.SLSQPOptions` overriding
            ``options``.
    Returns:
        :class:`~kinepose_torch.ik.result.SolverResult` on the problem's device and dtype:
        params ``(B, M, P)`` in the ROM box, loss ``(B,)`` (:func:`problem_loss`), iterations
        ``(B,)`` (SLSQP's ``nit``), converged ``(B,)`` (scipy's ``success``), stop codes
        (``max_iter`` for scipy's iteration limit, ``line_search`` for its other failures,
        ``failed`` if scipy raised, returned a non-finite point or ended worse than the
        clamped start, which is then returned), and with ``track_cost_history`` the
        objective ``(B, L)`` at the start and after each iteration, held once a problem
        stopped.
    Raises:
        ValueError: unknown option (listing the valid ones), invalid value, bad problem.
    """
    import numpy as np
    from scipy.optimize import minimize

    opt = SLSQPOptions.from_kwargs(options, where="solve_slsqp", **kwargs)
    problem.check_init()
    p64 = _as_float64(problem)
    b, m, p = p64.init.shape
    lo, hi = p64.lower.cpu().numpy(), p64.upper.cpu().numpy()
    bounds = [(float(a) if math.isfinite(a) else None, float(c) if math.isfinite(c) else None)
              for a, c in zip(np.tile(lo, m), np.tile(hi, m), strict=True)]
    init = p64.skeleton.clamp_params(torch.nan_to_num(p64.init))
    out = init.clone()
    iters = torch.zeros(b, dtype=torch.long)
    conv = torch.zeros(b, dtype=torch.bool)
    code = torch.full((b,), int(StopReason.FAILED), dtype=torch.long)
    histories: list[list[float]] = []
    for i in range(b):
        sub = p64.select(torch.tensor([i], device=init.device))

        def fun(x: np.ndarray, sub: IKProblem = sub) -> tuple[float, np.ndarray]:
            t = torch.as_tensor(x, dtype=torch.float64, device=init.device)
            t = t.reshape(1, m, p).requires_grad_(True)
            with torch.enable_grad():
                f = problem_loss(sub, t, squared=opt.smooth).sum()
                (g,) = torch.autograd.grad(f, t)
            fv = float(f.detach())
            if not math.isfinite(fv):  # let SLSQP back off instead of raising
                return 1e10, np.zeros(m * p)
            return fv, np.nan_to_num(g.detach().cpu().numpy().reshape(-1))

        x0 = init[i].detach().cpu().numpy().reshape(-1)
        hist = [fun(x0)[0]] if opt.track_cost_history else []
        histories.append(hist)
        callback = (lambda xk, fun=fun, hist=hist: hist.append(fun(xk)[0])) \
            if opt.track_cost_history else None
        try:
            res = minimize(fun, x0, jac=True, method="SLSQP", bounds=bounds, callback=callback,
                           options={"maxiter": opt.max_iter, "ftol": opt.ftol})
        except (ValueError, ArithmeticError, RuntimeError, np.linalg.LinAlgError):
            continue
        x = np.clip(res.x, np.tile(lo, m), np.tile(hi, m))
        if not np.all(np.isfinite(x)):
            continue
        out[i] = torch.as_tensor(x, dtype=torch.float64, device=init.device).reshape(m, p)
        iters[i] = int(getattr(res, "nit", 0))
        conv[i] = bool(res.success)
        code[i] = int(StopReason.CONVERGED if res.success else StopReason.MAX_ITER
                      if int(getattr(res, "status", -1)) == _SLSQP_ITERATION_LIMIT
                      else StopReason.LINE_SEARCH)
    with torch.no_grad():
        loss = problem_loss(p64, out)
        start = problem_loss(p64, init)
        worse = ~(loss <= start)
        out = torch.where(worse[:, None, None], init, out)
        loss = torch.where(worse, start, loss)
        conv = conv.to(loss.device) & ~worse & torch.isfinite(loss)
    code = torch.where((worse | ~torch.isfinite(loss)).cpu(), int(StopReason.FAILED), code)
    dt, dev = problem.init.dtype, problem.init.device
    cost_history = None
    if opt.track_cost_history:
        n = max(len(h) for h in histories)
        cost_history = torch.tensor([h + h[-1:] * (n - len(h)) for h in histories],
                                    dtype=dt, device=dev)
    return SolverResult(params=problem.skeleton.clamp_params(out.to(dev, dt)),
                        loss=loss.to(dev, dt), iterations=iters.to(dev),
                        converged=conv.to(dev), stop_code=code.to(dev),
                        cost_history=cost_history)
