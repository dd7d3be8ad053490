"""Numba kernels of the fused LM, part 2: the problem evaluation, block-Thomas solve, the
LM loop and the IRLS schedule per problem (see :mod:`.lm_frame` for the frame evaluation
and the layout, :mod:`.lm_temporal` for the temporal and soft-ROM terms,
:func:`kinepose_torch.ik.solvers.lm.solve_lm` for the mathematics this reproduces step by step).

Temporal off-diagonal blocks ``U_m`` (frames ``m``, ``m+1``) are a diagonal ``ud (M-1, P)``
plus the root block ``ur (M-1, 3, 3)`` (``ud[:, :3]`` unused): that is all the forward
differences of per-joint angles couple, so the Schur complements of the block-Thomas solve
need only elementwise products with each frame's explicit inverse.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit_fastmath
from .lm_frame import frame_eval
from .lm_temporal import (
    huber_weights,
    root_relative_blocks,
    soft_rom_terms,
    temporal_blocks,
)
from .rotations import mm, rotmat_to_rotvec, rotvec_to_rotmat


@jit_fastmath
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


@jit_fastmath
def spd_inverse(a, n, row):
    """In-place inverse of the symmetric positive definite ``a[:n, :n]`` (both triangles
    read and written) by the sweep operator: Gauss-Jordan without pivoting, backward stable
    for SPD matrices like the Cholesky factorisation it replaces, and made of full-row
    updates that vectorise (``n^3`` multiply-adds). ``row (n,)``: workspace. False if a
    pivot is not positive (not positive definite, or NaN)."""
    for k in range(n):
        d = a[k, k]
        if not d > 0.0:
            return False
        inv = 1.0 / d
        for j in range(n):
            row[j] = a[k, j] * inv
        row[k] = -inv
        for i in range(n):
            if i == k:
                continue
            f = a[i, k]
            ai = a[i]
            for j in range(n):
                ai[j] -= f * row[j]
            ai[k] = f * inv
        for j in range(n):
            a[k, j] = row[j]
    for i in range(n):  # the sweeps leave -a^-1
        for j in range(n):
            a[i, j] = -a[i, j]
    return True


@jit_fastmath
def spd_solve(a, b, n):
    """Solve ``a[:n, :n] x = b`` in place (``b`` becomes ``x``; ``a``'s lower triangle
    becomes its Cholesky factor) for a symmetric positive definite ``a``: ``n^3 / 6``
    multiply-adds, a third of the :func:`spd_inverse` a one-frame problem does not need.
    False if a pivot is not positive (not positive definite, or NaN)."""
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        a[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s * inv
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * b[k]
        b[i] = s / a[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= a[k, i] * b[k]
        b[i] = s / a[i, i]
    return True


@jit_fastmath
def _matvec(a, x, out):
    n = x.shape[0]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += a[i, j] * x[j]
        out[i] = s


@jit_fastmath
def blocktri_thomas(a, ud, ur, b, y, row):
    """Solve the SPD block-tridiagonal system ``a (M, P, P)`` (full symmetric blocks;
    overwritten by the inverses ``S_m^-1`` of the forward Schur complements), upper
    off-diagonal blocks ``U_m = blockdiag(ur[m] (3, 3), diag(ud[m, 3:]))``, right side
    ``b (M, P)`` (overwritten by the solution; one block, ``M = 1``: :func:`spd_solve`,
    ``a`` then holds its Cholesky factor). ``y, row (P,)``: workspace. Returns False
    where a Schur complement is not positive definite.

    Forward: ``S_m = A_m - U_{m-1}^T S_{m-1}^-1 U_{m-1}``, ``y_m = b_m - U_{m-1}^T S_{m-1}^-1
    y_{m-1}``; backward ``x_m = S_m^-1 (y_m - U_m x_{m+1})``. ``U`` being diagonal outside
    the root block, ``U^T S^-1 U`` is ``u_i u_k (S^-1)_ik`` there: per frame one explicit
    SPD inverse (:func:`spd_inverse`) and a few ``P^2`` passes.
    """
    m_n, p_n = b.shape
    if m_n == 1:  # one block: a Cholesky solve (``a`` then holds its factor, not the inverse)
        return spd_solve(a[0], b[0], p_n)
    for m in range(m_n):
        if m > 0:
            si, am, u, rr = a[m - 1], a[m], ud[m - 1], ur[m - 1]
            for i in range(3, p_n):
                ui = u[i]
                for j in range(3, p_n):
                    am[i, j] -= ui * u[j] * si[i, j]
                for k in range(3):
                    t = ui * (si[i, 0] * rr[0, k] + si[i, 1] * rr[1, k] + si[i, 2] * rr[2, k])
                    am[i, k] -= t
                    am[k, i] -= t
            for i in range(3):
                for k in range(3):
                    s = 0.0
                    for c in range(3):
                        s += rr[c, i] * (si[c, 0] * rr[0, k] + si[c, 1] * rr[1, k] +
                                         si[c, 2] * rr[2, k])
                    am[i, k] -= s
            _matvec(si, b[m - 1], y)
            bm = b[m]
            for i in range(3, p_n):
                bm[i] -= u[i] * y[i]
            for i in range(3):
                bm[i] -= rr[0, i] * y[0] + rr[1, i] * y[1] + rr[2, i] * y[2]
        if not spd_inverse(a[m], p_n, row):
            return False
    _matvec(a[m_n - 1], b[m_n - 1], y)
    b[m_n - 1, :] = y
    for m in range(m_n - 2, -1, -1):
        u, rr, xn, bm = ud[m], ur[m], b[m + 1], b[m]
        for i in range(3, p_n):
            bm[i] -= u[i] * xn[i]
        for i in range(3):
            bm[i] -= rr[i, 0] * xn[0] + rr[i, 1] * xn[1] + rr[i, 2] * xn[2]
        _matvec(a[m], bm, y)
        bm[:] = y
    return True


@jit_fastmath
def _retract(x, step, root, rr, identity, lower, upper, out, t1, t2, rv):
    for m in range(x.shape[0]):
        rotvec_to_rotmat(step[m, :3], t1)
        if not identity:  # delta = rr^T exp(step) rr
            mm(t1, rr, t2)
            for i in range(3):
                for j in range(3):
                    t1[i, j] = rr[0, i] * t2[0, j] + rr[1, i] * t2[1, j] + rr[2, i] * t2[2, j]
        mm(t1, root[m], t2)
        rotmat_to_rotvec(t2, rv)
        out[m, 0], out[m, 1], out[m, 2] = rv[0], rv[1], rv[2]
        for p in range(3, x.shape[1]):
            out[m, p] = max(min(x[m, p] + step[m, p], upper[p]), lower[p])


@jit_fastmath
def lm_run(x, tl, sw, tem, lay, bounds, opt, st, stn, ws, lin):
    """The LM loop of one problem from ``x (M, P)`` (updated in place); returns
    ``(iterations, stop code)`` (0 converged, 1 iteration limit, 2 damping limit: the
    :class:`~kinepose_torch.ik.result.StopReason` values). ``opt`` = (max_iter, tol,
    damping, atol, diag_floor, max_damping, min_accept, eps, tiny)."""
    max_iter, tol, damping, atol, diag_floor, max_damping, min_accept, eps, tiny = opt
    lower, upper = bounds
    a, rhs, yv, row, xn, fr, scale, t1, t2, rv = lin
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
        ok = blocktri_thomas(a, ud, ur, rhs, yv, row)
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


@jit_fastmath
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
    lin = (np.zeros((m_n, p_n, p_n)), np.zeros((m_n, p_n)), np.zeros(p_n), np.zeros(p_n),
           np.zeros((m_n, p_n)), np.zeros((m_n, p_n)), np.zeros((m_n, p_n)), np.zeros((3, 3)),
           np.zeros((3, 3)), np.zeros(3))
    tw, twp = np.ones((mt, a_n)), np.ones(a_n)
    sw = np.zeros((m_n, v_n))
    opt_r = (min(robust_cap, opt[0]),) + opt[1:]
    lp = np.zeros((3, 3))
    for b in range(nb):
        tw[:, :] = tw0s[b]
        twp[:] = 1.0
        rotvec_to_rotmat(prevs[b, 0:3], lp)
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
