"""L-BFGS on sigmoid-reparameterised ROM boxes: a batched solver and ``torch.optim`` baseline.

The default optimizer runs ``B`` independent L-BFGS solves at once: per-problem histories
``(B, m, n)``, a per-problem two-loop recursion, per-problem step sizes from a batched weak
Wolfe line search (bisection / doubling, Lewis & Overton 2013, which copes with the kinks of
the angle losses), per-problem stopping tests; converged or failed problems freeze and drop
out of the evaluations. A non-finite value in one problem only affects that problem.
``optimizer="torch.optim"`` runs :class:`torch.optim.LBFGS` (strong Wolfe) on the summed loss of all
problems: one history and one step length for the whole batch (the naive approach, kept for
comparison).

Bounds: ``x = lo' + (hi' - lo') sigmoid(u)`` on the ROM box widened by ``margin``, the loss
evaluated at the point clamped into the true box plus ``penalty * excess**2``
(:mod:`kinepose_torch.ik.solvers.bounds`). Outputs are always inside the true box.

Phases and defaults (measured in ``experiments/slsqp_compare.py`` and
``experiments/bench_lbfgs_sequence.py``): one-frame problems first run ``smooth_iter``
iterations on the smooth least-squares counterpart of the objective
(:mod:`~kinepose_torch.ik.solvers.lbfgs_smooth`: chordal, no kink at a zero angle), then the
paper's objective from there, by dense BFGS started from the inverse of the Gauss-Newton
matrix of the smooth objective (``precondition``). Problems of ``n = M * P <= dense_max``
variables run dense BFGS, larger ones (whole sequences) L-BFGS with memory
:data:`AUTO_MEMORY`, whose cost per iteration is linear in ``n``. A problem whose paper
objective is at most ``atol`` (an exact fit) stops.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from ..objective import least_squares_cost, least_squares_residuals, problem_loss
from ..objective.least_squares import Residuals
from ..options import LBFGSOptions
from ..problem import IKProblem
from ..result import SolverResult, StopReason
from .bounds import box_penalty, box_to_sigmoid, sigmoid_to_box, widen_box
from .lbfgs_smooth import BlockPreconditioner

__all__ = ["solve_lbfgs", "LBFGSOptions", "AUTO_MEMORY", "AUTO_SMOOTH_ITER"]

#: L-BFGS memory where ``history`` is None and a problem has more than ``dense_max`` variables
AUTO_MEMORY = 20
#: Smooth first-phase iterations of one-frame problems where ``smooth_iter`` is None
AUTO_SMOOTH_ITER = 50


class _Objective:
    """Loss of ``u (k, n)`` for a sub-batch, with its gradient; counts evaluations.

    ``least_squares``: the least-squares objective (:mod:`..objective.least_squares`)
    instead of the paper's.
    """

    def __init__(self, problem: IKProblem, margin: float, squared: bool, penalty: float,
                 least_squares: bool = False):
        self.problem = problem
        self.least_squares = least_squares
        self.shape = problem.init.shape[1:]
        self.lower, self.upper = problem.lower, problem.upper
        self.wlower, self.wupper = widen_box(self.lower, self.upper, margin)
        self.squared, self.penalty = squared, penalty
        self.calls = 0
        self.problem_evals = 0

    def to_u(self, params: torch.Tensor) -> torch.Tensor:
        """``(B, M, P)`` params to ``(B, M * P)`` unconstrained values."""
        u = box_to_sigmoid(params, self.wlower, self.wupper)
        return u.reshape(params.shape[0], -1)

    def to_params(self, u: torch.Tensor) -> torch.Tensor:
        """``(k, n)`` to params ``(k, M, P)`` clamped into the true box."""
        x = sigmoid_to_box(u.reshape((-1,) + tuple(self.shape)), self.wlower, self.wupper)
        return box_penalty(x, self.lower, self.upper)[0]

    def value(self, u: torch.Tensor, index: torch.Tensor | None = None) -> torch.Tensor:
        """Objective ``(k,)`` (differentiable in ``u``)."""
        sub = self.problem if index is None else self.problem.select(index)
        x = sigmoid_to_box(u.reshape((-1,) + tuple(self.shape)), self.wlower, self.wupper)
        clamped, excess = box_penalty(x, self.lower, self.upper)
        loss = (least_squares_cost(sub, clamped) if self.least_squares
                else problem_loss(sub, clamped, squared=self.squared))
        return loss + self.penalty * excess.sum(-1)

    def residuals(self, u: torch.Tensor) -> Residuals:
        """:func:`~..objective.least_squares_residuals` of all problems at ``u (B, n)``, the box
        excess (times ``sqrt(penalty)``) appended to the frame residuals."""
        x = sigmoid_to_box(u.reshape((-1,) + tuple(self.shape)), self.wlower, self.wupper)
        clamped = box_penalty(x, self.lower, self.upper)[0]
        frame, temporal, offset = least_squares_residuals(self.problem, clamped)
        return torch.cat([frame, self.penalty ** 0.5 * (x - clamped)], -1), temporal, offset

    def __call__(self, u: torch.Tensor, index: torch.Tensor | None = None
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        """Objective ``(k,)`` and gradient ``(k, n)``; non-finite entries become ``inf``/0."""
        self.calls += 1
        self.problem_evals += u.shape[0]
        with torch.enable_grad():
            u = u.detach().requires_grad_(True)
            f = self.value(u, index)
            (g,) = torch.autograd.grad(f.sum(), u)
        f, g = f.detach(), g.detach()
        bad = ~(torch.isfinite(f) & torch.isfinite(g).all(-1))
        f = torch.where(bad, torch.full_like(f, float("inf")), f)
        g = torch.where(bad[:, None], torch.zeros_like(g), g)
        return f, g


def _two_loop(g: torch.Tensor, s: torch.Tensor, y: torch.Tensor, rho: torch.Tensor,
              h0: Callable[[torch.Tensor], torch.Tensor] | None = None) -> torch.Tensor:
    """Batched L-BFGS direction ``-H g`` from histories (newest last; ``rho = 0``: empty).

    ``h0``: the initial inverse Hessian ``q -> H0 q`` (a preconditioner), scaled by
    ``s^T y / y^T H0 y`` of the newest pair; None: the identity, scaled alike."""
    q = g.clone()
    m = s.shape[1]
    alpha = torch.zeros_like(rho)
    for i in range(m - 1, -1, -1):
        alpha[:, i] = rho[:, i] * (s[:, i] * q).sum(-1)
        q = q - alpha[:, i, None] * y[:, i]
    sy = (s[:, -1] * y[:, -1]).sum(-1)
    yy = (y[:, -1] * (y[:, -1] if h0 is None else h0(y[:, -1]))).sum(-1)
    gamma = torch.where(rho[:, -1] > 0, sy / yy.clamp_min(torch.finfo(g.dtype).tiny),
                        torch.ones_like(sy))
    r = gamma[:, None] * (q if h0 is None else h0(q))
    for i in range(m):
        beta = rho[:, i] * (y[:, i] * r).sum(-1)
        r = r + (alpha[:, i] - beta)[:, None] * s[:, i]
    return -r


def _wolfe(obj: _Objective, u, f, g, d, gd, t0, index, max_ls: int, c1=1e-4, c2=0.9):
    """Batched weak Wolfe search by bisection/doubling; returns accepted ``t, f, g, ok``.

    ``ok`` is False where no point with sufficient decrease was found (``t = 0``).
    """
    k = u.shape[0]
    lo = torch.zeros_like(f)
    hi = torch.full_like(f, float("inf"))
    t = t0.clone()
    t_acc, f_acc, g_acc = torch.zeros_like(f), f.clone(), g.clone()
    searching = torch.ones(k, dtype=torch.bool, device=u.device)
    dmax = d.abs().amax(-1)
    tiny = torch.finfo(u.dtype).eps
    for _ in range(max_ls):
        s_idx = searching.nonzero().squeeze(1)
        if s_idx.numel() == 0:
            break
        ts = t[s_idx]
        ft, gt = obj(u[s_idx] + ts[:, None] * d[s_idx], index[s_idx])
        armijo = ft <= f[s_idx] + c1 * ts * gd[s_idx]
        curv = (gt * d[s_idx]).sum(-1) >= c2 * gd[s_idx]
        acc = armijo & (ts > t_acc[s_idx])
        a_idx = s_idx[acc]
        t_acc[a_idx], f_acc[a_idx], g_acc[a_idx] = ts[acc], ft[acc], gt[acc]
        hi[s_idx] = torch.where(armijo, hi[s_idx], ts)
        lo[s_idx] = torch.where(armijo & ~curv, ts, lo[s_idx])
        h, lw = hi[s_idx], lo[s_idx]
        t[s_idx] = torch.where(torch.isfinite(h), 0.5 * (lw + h), 2.0 * lw)
        collapsed = torch.isfinite(h) & ((h - lw) * dmax[s_idx] <= tiny * 10)
        searching[s_idx] = ~((armijo & curv) | collapsed)
    return t_acc, f_acc, g_acc, t_acc > 0


def _bfgs_update(h: torch.Tensor, s: torch.Tensor, y: torch.Tensor, fresh: torch.Tensor,
                 base: torch.Tensor) -> torch.Tensor:
    """Batched dense inverse-Hessian BFGS update ``(k, n, n)`` (fresh rows start from
    ``base (k, n, n)``, the identity or the preconditioner, scaled by ``s^T y / y^T base y``)."""
    sy = (s * y).sum(-1)
    yy = (y * (base @ y[..., None])[..., 0]).sum(-1)
    h = torch.where(fresh[:, None, None], (sy / yy.clamp_min(torch.finfo(h.dtype).tiny))
                    [:, None, None] * base, h)
    rho = 1.0 / sy.clamp_min(torch.finfo(h.dtype).tiny)
    hy = (h @ y[..., None])[..., 0]
    yhy = (y * hy).sum(-1)
    outer = s[:, :, None] * hy[:, None, :]
    coef = (rho * rho * yhy + rho)[:, None, None]
    return h - rho[:, None, None] * (outer + outer.transpose(1, 2)) + coef * (
        s[:, :, None] * s[:, None, :])


def _batched_lbfgs(obj: _Objective, u: torch.Tensor, max_iter: int, history: int | None,
                   tol: float, gtol: float, max_ls: int, step0: float, track: bool = False,
                   precond: BlockPreconditioner | None = None, atol: float = 0.0):
    """Returns ``u``, iterations ``(B,)``, converged ``(B,)``, failed ``(B,)`` (non-finite
    start) and the objective history ``(B, L)`` (``(B, 0)`` unless ``track``). A problem
    whose objective is at most ``atol`` has converged.

    ``precond``: initial inverse Hessian (dense BFGS: its start and reset matrix; L-BFGS:
    ``H0`` of the two-loop recursion); a preconditioned first step is tried at full length
    (a Gauss-Newton step, capped at a change of 1 in ``u``)."""
    b, n = u.shape
    dev = u.device
    dense = history is None
    m = 1 if history is None else history
    f, g = obj(u)
    active = torch.isfinite(f)
    s_hist = u.new_zeros(b, m, n)
    y_hist = u.new_zeros(b, m, n)
    rho = u.new_zeros(b, m)
    eye = torch.eye(n, dtype=u.dtype, device=dev)
    everyone = torch.arange(b, device=dev)
    base = (eye.expand(b if dense else 0, n, n) if precond is None or not dense
            else precond.dense(everyone))
    hess = base.clone()  # dense BFGS only (else empty)
    fresh = torch.ones(b, dtype=torch.bool, device=dev)  # dense: H is an unscaled identity
    iters = torch.zeros(b, dtype=torch.long, device=dev)
    converged = torch.zeros(b, dtype=torch.bool, device=dev)
    eps = torch.finfo(u.dtype).eps
    failed = ~active
    converged |= active & ((g.abs().amax(-1) <= gtol) | (f <= atol))
    active &= ~converged
    hist = [f.clone()] if track else []
    for _ in range(max_iter):
        idx = active.nonzero().squeeze(1)
        if idx.numel() == 0:
            break
        ua, fa, ga = u[idx], f[idx], g[idx]
        sa, ya, ra = s_hist[idx], y_hist[idx], rho[idx]
        if dense:
            ha, fr, ba = hess[idx], fresh[idx], base[idx]
            d = -(ha @ ga[..., None])[..., 0]
        else:
            h0 = None if precond is None else (lambda q, i=idx: precond.apply(q, i))
            d = _two_loop(ga, sa, ya, ra, h0)
        gd = (ga * d).sum(-1)
        restart = ~(gd < 0)
        fallback = -ga if precond is None else -precond.apply(ga, idx)
        d = torch.where(restart[:, None], fallback, d)
        gd = torch.where(restart, (ga * fallback).sum(-1), gd)
        steep = ~(gd < 0)  # (H0 is positive definite: only at this precision's limit)
        d = torch.where(steep[:, None], -ga, d)
        gd = torch.where(steep, -(ga * ga).sum(-1), gd)
        if dense:
            fr = fr | restart
            empty = fr
        else:
            ra = torch.where(restart[:, None], torch.zeros_like(ra), ra)
            empty = (ra == 0).all(-1)
        first = step0 if precond is None else 1.0
        t0 = torch.where(empty, (first / d.abs().amax(-1).clamp_min(eps)).clamp(max=1.0),
                         torch.ones_like(fa))
        t, fn, gn, ok = _wolfe(obj, ua, fa, ga, d, gd, t0, idx, max_ls)
        s = t[:, None] * d
        y = gn - ga
        sy, yy = (s * y).sum(-1), (y * y).sum(-1)
        upd = ok & (sy > eps * yy)
        if dense:
            fr = fr | ~ok  # failed step: forget the curvature estimate
            hn = _bfgs_update(ha, s, y, fr, ba)
            ha = torch.where(upd[:, None, None], hn, torch.where(fr[:, None, None], ba, ha))
            hess[idx], fresh[idx] = ha, fr & ~upd
        else:
            ra = torch.where(~ok[:, None], torch.zeros_like(ra), ra)  # failed: drop memory
            sa = torch.where(upd[:, None, None], torch.cat([sa[:, 1:], s[:, None]], 1), sa)
            ya = torch.where(upd[:, None, None], torch.cat([ya[:, 1:], y[:, None]], 1), ya)
            new_rho = 1.0 / sy.clamp_min(torch.finfo(u.dtype).tiny)
            ra = torch.where(upd[:, None], torch.cat([ra[:, 1:], new_rho[:, None]], 1), ra)
            s_hist[idx], y_hist[idx], rho[idx] = sa, ya, ra
        u[idx] = ua + s
        f[idx], g[idx] = fn, gn
        iters[idx] += 1
        # relative test (losses near 0 on clean data, squared ones even nearer)
        small_f = ok & ((fa - fn) <= tol * torch.maximum(fa.abs(), fn.abs()))
        small_g = ok & (gn.abs().amax(-1) <= gtol)
        stalled = ~ok & empty  # no decrease even along -g: flat at this precision
        stop = small_f | small_g | stalled | (fn <= atol)
        converged[idx] = stop
        active[idx] = ~stop
        if track:
            hist.append(f.clone())
    out = torch.stack(hist, -1) if track else u.new_zeros(b, 0)
    return u, iters, converged, failed, out


def _torch_lbfgs(obj: _Objective, u: torch.Tensor, max_iter: int, history: int, tol: float,
                 gtol: float):
    param = torch.nn.Parameter(u.clone())
    opt = torch.optim.LBFGS([param], lr=1.0, max_iter=max_iter, max_eval=max_iter * 5 // 4,
                            tolerance_grad=gtol, tolerance_change=tol, history_size=history,
                            line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        obj.calls += 1
        obj.problem_evals += param.shape[0]
        with torch.enable_grad():
            loss = obj.value(param).sum()
            loss.backward()
        return loss

    opt.step(closure)
    state = opt.state[param]
    n_iter = int(state.get("n_iter", 0))
    b = u.shape[0]
    iters = torch.full((b,), n_iter, dtype=torch.long, device=u.device)
    conv = torch.full((b,), n_iter < max_iter and int(state.get("func_evals", 0)) <
                      max_iter * 5 // 4, dtype=torch.bool, device=u.device)
    return param.detach(), iters, conv


def solve_lbfgs(problem: IKProblem, options: LBFGSOptions | None = None, *,
                stats: dict | None = None, **kwargs) -> SolverResult:
    """Solve ``B`` IK problems with L-BFGS under sigmoid-reparameterised ROM bounds.

    Args:
        problem: ``B`` problems of ``M`` frames, ``P`` params (:class:`IKProblem`).
        options: :class:`~kinepose_torch.ik.options.LBFGSOptions` (default: its defaults).
        stats: Optional dict, filled with ``evaluations`` (batched objective+gradient calls)
            and ``problem_evaluations`` (summed sub-batch sizes).
        **kwargs: Fields of :class:`~kinepose_torch.ik.options.LBFGSOptions` overriding
            ``options`` (e.g. ``solve_lbfgs(problem, smooth=True)``).
    Returns:
        :class:`~kinepose_torch.ik.result.SolverResult`: params ``(B, M, P)`` in the ROM box,
        loss ``(B,)`` (:func:`problem_loss` at params), iterations, converged and stop codes
        ``(B,)`` (``failed`` where the start or the answer is not finite; a problem never ends
        worse than its start), and with ``track_cost_history`` the optimised objective
        ``(B, L)`` at the start and after each iteration, held once a problem stopped.
    Raises:
        ValueError: unknown option (listing the valid ones), invalid value, bad problem.
    """
    opt = LBFGSOptions.from_kwargs(options, where="solve_lbfgs", **kwargs)
    problem.check_init()
    tol, atol = opt.tol, opt.atol
    double = problem.init.dtype == torch.float64
    if tol is None:
        tol = 1e-10 if double else 1e-6
    if atol is None:
        atol = 1e-9 if double else 1e-6
    obj = _Objective(problem, opt.margin, opt.smooth, opt.penalty)
    lsq = _Objective(problem, opt.margin, False, opt.penalty, least_squares=True)
    init = problem.skeleton.clamp_params(torch.nan_to_num(problem.init.detach()))
    u = obj.to_u(init)
    n = u.shape[1]
    memory = opt.history if opt.history is not None or n <= opt.dense_max else AUTO_MEMORY
    smooth_iter = opt.smooth_iter
    if smooth_iter is None:
        smooth_iter = AUTO_SMOOTH_ITER if problem.frames == 1 else 0
    phases = ([(lsq, smooth_iter)] if smooth_iter > 0 else []) + [(obj, opt.max_iter)]
    iters = torch.zeros(u.shape[0], dtype=torch.long, device=u.device)
    failed = torch.zeros(u.shape[0], dtype=torch.bool, device=u.device)
    histories = []
    with torch.no_grad():
        for phase, cap in phases:
            if opt.optimizer == "batched":
                use = opt.precondition == "all" or (
                    opt.precondition == "frames" and problem.frames == 1)
                pre = (BlockPreconditioner(lsq.residuals, u, problem.frames, init.shape[-1],
                                           opt.precondition_damping) if use else None)
                u, it, conv, bad, hist = _batched_lbfgs(
                    phase, u.clone(), cap, memory, tol, opt.gtol, opt.max_ls, opt.step0,
                    opt.track_cost_history, pre, atol ** 2 if phase is lsq else atol)
                failed, iters = failed | bad, iters + it
                histories.append(hist)
            else:
                u, it, conv = _torch_lbfgs(phase, u, cap, memory or n, tol, opt.gtol)
                iters = iters + it
        params = obj.to_params(u)
        loss = problem_loss(problem, params)
        start = problem_loss(problem, init)
        # never return worse than the start, nor a non-finite point
        worse = ~(loss <= start)
        params = torch.where(worse[:, None, None], init, params)
        loss = torch.where(worse, start, loss)
        failed = failed | ~torch.isfinite(loss)
        conv = conv & ~failed
    if stats is not None:
        stats["evaluations"] = obj.calls + lsq.calls
        stats["problem_evaluations"] = obj.problem_evals + lsq.problem_evals
    code = torch.where(conv, int(StopReason.CONVERGED), torch.where(
        failed, int(StopReason.FAILED), int(StopReason.MAX_ITER))).long()
    return SolverResult(params=params, loss=loss, iterations=iters, converged=conv,
                        stop_code=code,
                        cost_history=torch.cat(histories, -1) if opt.track_cost_history
                        else None)
