"""Numba kernels of the fused LM, part 2: the problem evaluation, block-Thomas solve, the
LM loop and the IRLS schedule per problem (see :mod:`.lm_kernels` for the frame evaluation
and the layout, :mod:`.lm_kernels_temporal` for the temporal and soft-ROM terms,
:func:`.lm.solve_lm` for the mathematics this reproduces step by step).

Temporal off-diagonal blocks ``U_m`` (frames ``m``, ``m+1``) are a diagonal ``ud (M-1, P)``
plus the root block ``ur (M-1, 3, 3)`` (``ud[:, :3]`` unused): that is all the forward
differences of per-joint angles couple, and it makes ``L^{-1} U`` lower triangular outside
the root columns.
"""

from __future__ import annotations

import math

import numpy as np

from .lm_kernels import _jit, _mm, _rotmat_to_rotvec, _rotvec_to_rotmat, frame_eval
from .lm_kernels_temporal import (
    huber_weights,
    root_relative_blocks,
    soft_rom_terms,
    temporal_blocks,
)


@_jit
def evaluate(x, tl, sw, tem, lay, st, ws):
    """Cost of a problem ``x (M, P)``; normal equations into ``st`` = (g, d, ud, ur, ang, jr,
    root, r). ``tem`` = (temporal, c2, c2p, prev, has_prev, tw, twp, apar, rel, lp, soft,
    slo, shi): the temporal term (``rel``: relative root steps, ``lp (3, 3)`` the previous
    root) and the soft-ROM weight ``soft`` (0 = off) over the hard box ``slo, shi (P,)``."""
    g, d, ud, ur, ang, jr, root, r = st
    (temporal, c2, c2p, prev, has_prev, tw, twp, apar, rel, lp, soft, slo, shi) = tem
    total = 0.0
    for m in range(x.shape[0]):
        total += frame_eval(x[m], tl[m], sw[m], lay, g[m], d[m], ang[m], jr[m], root[m], r[m],
                            ws)
    if soft > 0.0:
        total += soft_rom_terms(x, soft, slo, shi, g, d)
    if temporal:
        ud[:, :] = 0.0
        total += temporal_blocks(ang, jr, c2, c2p, prev, has_prev, tw, twp, apar, g, d, ud, ur,
                                 rel)
        if rel:
            total += root_relative_blocks(root, lp, has_prev, c2, c2p, tw, twp, lay[13],
                                          lay[14], g, d, ur)
    return total


@_jit
def _chol(a, n):
    """In-place lower Cholesky ``a = L L^T`` of ``a[:n, :n]`` (lower triangle read and
    written; left-looking, inner loops are contiguous dot products); False if not positive
    definite."""
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        if not s > 0.0:
            return False
        s = math.sqrt(s)
        a[j, j] = s
        inv = 1.0 / s
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= a[i, k] * a[j, k]
            a[i, j] = t * inv
    return True


@_jit
def _lsolve(lo, b, n):
    """``b <- L^{-1} b``."""
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= lo[i, k] * b[k]
        b[i] = s / lo[i, i]


@_jit
def _ltsolve(lo, b, n):
    """``b <- L^{-T} b``."""
    for i in range(n - 1, -1, -1):
        z = b[i] / lo[i, i]
        b[i] = z
        for k in range(i):
            b[k] -= lo[i, k] * z


@_jit
def blocktri_thomas(a, ud, ur, b, wt, xt, y):
    """Solve the SPD block-tridiagonal system ``a (M, P, P)`` (lower triangles overwritten
    by the blocks' Cholesky factors ``L_m``), off-diagonal ``diag(ud) + root block ur``,
    right side ``b (M, P)`` (overwritten by the solution). ``wt, xt (P, P)``, ``y (P,)``:
    workspace. Returns False where a factorisation fails.

    Forward: ``W = L_{m-1}^{-1} U_{m-1}``, ``a_m -= W^T W``, ``z_m = L_m^{-1} (b_m - W^T
    z_{m-1})``; backward ``x_m = L_m^{-T} (z_m - L_m^{-1} U_m x_{m+1})`` (no W stored).
    ``X = L^{-1}`` is lower triangular and ``W`` shares its pattern outside the 3 root
    columns; both are kept transposed (``xt``, ``wt``: row = column) so that every inner
    loop is a dot product over contiguous memory, over the nonzero triangle only.
    """
    m_n, p_n = b.shape
    for m in range(m_n):
        if m > 0:
            lp = a[m - 1]
            for c in range(p_n):  # column c of X = L^{-1} (rows i >= c)
                xt[c, c] = 1.0 / lp[c, c]
                for i in range(c + 1, p_n):
                    s = 0.0
                    for k in range(c, i):
                        s += lp[i, k] * xt[c, k]
                    xt[c, i] = -s / lp[i, i]
            for k in range(3):  # root columns of W = X U
                for i in range(p_n):
                    s = 0.0
                    for c in range(min(i, 2) + 1):
                        s += xt[c, i] * ur[m - 1, c, k]
                    wt[k, i] = s
            for k in range(3, p_n):
                u = ud[m - 1, k]
                for i in range(k, p_n):
                    wt[k, i] = xt[k, i] * u
            am, bm, zp = a[m], b[m], b[m - 1]
            for i in range(p_n):  # a_m -= W^T W (lower), b_m -= W^T z
                lo_i = 0 if i < 3 else i
                for k in range(i + 1):
                    lo = max(lo_i, 0 if k < 3 else k)
                    s = 0.0
                    for r in range(lo, p_n):
                        s += wt[i, r] * wt[k, r]
                    am[i, k] -= s
                s = 0.0
                for r in range(lo_i, p_n):
                    s += wt[i, r] * zp[r]
                bm[i] -= s
        if not _chol(a[m], p_n):
            return False
        _lsolve(a[m], b[m], p_n)
    _ltsolve(a[m_n - 1], b[m_n - 1], p_n)
    for m in range(m_n - 2, -1, -1):
        for i in range(3, p_n):
            y[i] = ud[m, i] * b[m + 1, i]
        for i in range(3):
            y[i] = ur[m, i, 0] * b[m + 1, 0] + ur[m, i, 1] * b[m + 1, 1] + ur[m, i, 2] * b[m + 1, 2]
        _lsolve(a[m], y, p_n)
        for i in range(p_n):
            b[m, i] -= y[i]
        _ltsolve(a[m], b[m], p_n)
    return True


@_jit
def _retract(x, step, root, rr, identity, lower, upper, out, t1, t2, rv):
    for m in range(x.shape[0]):
        _rotvec_to_rotmat(step[m, :3], t1)
        if not identity:  # delta = rr^T exp(step) rr
            _mm(t1, rr, t2)
            for i in range(3):
                for j in range(3):
                    t1[i, j] = rr[0, i] * t2[0, j] + rr[1, i] * t2[1, j] + rr[2, i] * t2[2, j]
        _mm(t1, root[m], t2)
        _rotmat_to_rotvec(t2, rv)
        out[m, 0], out[m, 1], out[m, 2] = rv[0], rv[1], rv[2]
        for p in range(3, x.shape[1]):
            out[m, p] = max(min(x[m, p] + step[m, p], upper[p]), lower[p])


@_jit
def lm_run(x, tl, sw, tem, lay, bounds, opt, st, stn, ws, lin):
    """The LM loop of one problem from ``x (M, P)`` (updated in place); returns
    ``(iterations, stop code)`` (0 converged, 1 iteration limit, 2 damping limit: the
    :class:`~kinepose_torch.ik.result.StopReason` values). ``opt`` = (max_iter, tol,
    damping, atol, diag_floor, max_damping, min_accept, eps, tiny)."""
    max_iter, tol, damping, atol, diag_floor, max_damping, min_accept, eps, tiny = opt
    lower, upper = bounds
    a, rhs, wt, xw, yv, xn, fr, scale, t1, t2, rv = lin
    m_n, p_n = x.shape
    root_rest, identity = lay[13], lay[14]
    total = evaluate(x, tl, sw, tem, lay, st, ws)
    mu, nu, it, code = damping, 2.0, 0, 1
    for _ in range(max_iter):
        g, d, ud, ur, root = st[0], st[1], st[2], st[3], st[6]
        mean = 0.0
        for m in range(m_n):
            for p in range(p_n):
                mean += d[m, p, p]
        mean = max(mean / (m_n * p_n), eps)
        for m in range(m_n):
            for p in range(p_n):
                f = not ((x[m, p] <= lower[p] and g[m, p] > 0) or
                         (x[m, p] >= upper[p] and g[m, p] < 0))
                fr[m, p] = 1.0 if f else 0.0
                scale[m, p] = d[m, p, p] + diag_floor * mean
        for m in range(m_n):
            for i in range(p_n):
                for k in range(p_n):
                    a[m, i, k] = d[m, i, k] * fr[m, i] * fr[m, k]
                a[m, i, i] += mu * scale[m, i] * fr[m, i] + (1.0 - fr[m, i])
                rhs[m, i] = g[m, i] * fr[m, i]
        if m_n > 1:
            for m in range(m_n - 1):
                for i in range(p_n):
                    ud[m, i] *= fr[m, i] * fr[m + 1, i]
                for i in range(3):
                    for k in range(3):
                        ur[m, i, k] *= fr[m, i] * fr[m + 1, k]
        ok = blocktri_thomas(a, ud, ur, rhs, wt, xw, yv)
        pred = 0.0
        for m in range(m_n):
            for p in range(p_n):
                s = -rhs[m, p]  # the step
                rhs[m, p] = s
                pred += -(g[m, p] * s) + mu * scale[m, p] * s * s
        if ok and pred <= tol * total + atol:
            code = 0
            break
        accept, gain = False, math.nan
        if ok:
            _retract(x, rhs, root, root_rest, identity, lower, upper, xn, t1, t2, rv)
            tot_n = evaluate(xn, tl, sw, tem, lay, stn, ws)
            gain = total - tot_n
            accept = gain > min_accept * pred and gain > 0
        if accept:
            rho = gain / max(pred, tiny)
            mu = mu * max(1.0 - (2.0 * rho - 1.0) ** 3, 1.0 / 3.0)
            nu = 2.0
        else:
            mu, nu = mu * nu, nu * 2.0
        mu = max(mu, 1e-15)
        it += 1
        if accept:
            x[:, :] = xn
            total = tot_n
            st, stn = stn, st
        if mu > max_damping:
            code = 2
            break
    return it, code


@_jit
def solve_all(xs, tls, sws, temporal, c2s, c2ps, prevs, hasp, tw0s, apar, lay, bounds, opt,
              robust, reps, huber, robust_cap, chain, iters_out, code_out, rel, soft):
    """The whole schedule (least squares, then ``robust`` IRLS rounds of at most
    ``robust_cap`` iterations) for each of the ``B`` problems ``xs (B, M, P)`` (in place).
    ``tw0s (B, max(M-1, 1), 3J)``: base temporal weights; ``reps (B, M, V)``: chord floors
    of the robust rounds. ``chain > 0``: problem ``b`` starts from problem ``b - 1``'s answer
    unless ``b % chain == 0`` (the paper's 1b warm start over consecutive frames).
    ``rel``: relative-rotation root steps; ``soft`` = (weight, lower, upper): the soft-ROM
    penalty over the hard ROM box (weight 0 = off)."""
    nb, m_n, p_n = xs.shape
    v_n, j_n = tls.shape[2], lay[0].shape[0]
    a_n, k_n = 3 * j_n, lay[9].shape[0]
    mt = max(m_n - 1, 1)

    st = (np.zeros((m_n, p_n)), np.zeros((m_n, p_n, p_n)), np.zeros((mt, p_n)),
          np.zeros((mt, 3, 3)), np.zeros((m_n, a_n)), np.zeros((m_n, 3, 3)),
          np.zeros((m_n, 3, 3)), np.zeros((m_n, v_n, 3)))
    stn = (np.zeros((m_n, p_n)), np.zeros((m_n, p_n, p_n)), np.zeros((mt, p_n)),
           np.zeros((mt, 3, 3)), np.zeros((m_n, a_n)), np.zeros((m_n, 3, 3)),
           np.zeros((m_n, 3, 3)), np.zeros((m_n, v_n, 3)))
    ws = (np.zeros((j_n, 3, 3)), np.zeros((j_n, 3)), np.zeros((a_n, 3)), np.zeros((3, 3)),
          np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)),
          np.zeros((3, 3)), np.zeros((k_n, 3)))
    lin = (np.zeros((m_n, p_n, p_n)), np.zeros((m_n, p_n)), np.zeros((p_n, p_n)),
           np.zeros((p_n, p_n)), np.zeros(p_n), np.zeros((m_n, p_n)), np.zeros((m_n, p_n)),
           np.zeros((m_n, p_n)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3))
    tw, twp = np.ones((mt, a_n)), np.ones(a_n)
    sw = np.zeros((m_n, v_n))
    opt_r = (min(robust_cap, opt[0]),) + opt[1:]
    lp = np.zeros((3, 3))
    for b in range(nb):
        tw[:, :] = tw0s[b]
        twp[:] = 1.0
        _rotvec_to_rotmat(prevs[b, 0:3], lp)
        tem = (temporal, c2s[b], c2ps[b], prevs[b], hasp[b], tw, twp, apar, rel, lp, soft[0],
               soft[1], soft[2])
        x = xs[b]
        if chain > 0 and b % chain != 0:
            x[:, :] = xs[b - 1]
        it, cv = lm_run(x, tls[b], sws[b], tem, lay, bounds, opt, st, stn, ws, lin)
        for _ in range(robust if opt[0] > 0 else 0):
            r, ang = stn[7], stn[4]
            for m in range(m_n):
                frame_eval(x[m], tls[b, m], sws[b, m], lay, stn[0][m], stn[1][m], ang[m],
                           stn[5][m], stn[6][m], r[m], ws)
                for v in range(v_n):
                    base = sws[b, m, v]
                    if base > 0:
                        ch = math.sqrt(r[m, v, 0] ** 2 + r[m, v, 1] ** 2 + r[m, v, 2] ** 2) / \
                            max(base, 1e-30)
                        sw[m, v] = base / math.sqrt(max(ch, reps[b, m, v]))
                    else:
                        sw[m, v] = 0.0
            if temporal and huber > 0:
                huber_weights(ang, prevs[b], hasp[b], huber, tw, twp, rel, stn[6], lp)
                for m in range(mt):
                    for i in range(a_n):
                        tw[m, i] *= tw0s[b, m, i]
            more, cv = lm_run(x, tls[b], sw, tem, lay, bounds, opt_r, st, stn, ws, lin)
            it += more
        iters_out[b] = it
        code_out[b] = cv
