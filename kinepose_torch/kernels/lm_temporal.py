"""Numba kernels of the fused LM, part 3: the temporal and soft-ROM terms of one problem (forward
differences of the Euler angles, the root's relative-rotation steps, their Huber weights, the
soft-ROM penalty), as :mod:`kinepose_torch.ik.solvers.lm.temporal` and ``LMSetup.evaluate`` compute
them in torch (see :mod:`.lm_loop` for the LM loop that calls them).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit_fastmath
from .lm_frame import jinv
from .rotations import relative_rotvec


@jit_fastmath
def temporal_blocks(ang, jr, c2, c2p, prev, has_prev, tw, twp, apar, g, d, ud, ur, rel):
    """Add the temporal cost's gradient / diagonal blocks to ``g (M, P)``, ``d (M, P, P)``;
    write ``ud (M-1, P)``, ``ur (M-1, 3, 3)``; return the cost. ``rel``: the root's steps
    are relative rotations (:func:`root_relative_blocks` adds them), so its angles
    (``i < 3``) are skipped here."""
    m_n, a_n = ang.shape
    p_n = g.shape[1]
    i0 = 3 if rel else 0
    cost = 0.0
    cnt = np.zeros(a_n)
    ga = np.zeros(a_n)
    for m in range(m_n):
        cnt[:] = 0.0
        ga[:] = 0.0
        if m > 0:
            for i in range(i0, a_n):
                w = c2 * tw[m - 1, i]
                cnt[i] += w
                ga[i] += w * (ang[m, i] - ang[m - 1, i])
        elif has_prev:
            for i in range(i0, a_n):
                w = c2p * twp[i]
                e = ang[0, i] - prev[i]
                cost += w * e * e
                cnt[i] += w
                ga[i] += w * e
        if m < m_n - 1:
            for i in range(i0, a_n):
                w = c2 * tw[m, i]
                e = ang[m + 1, i] - ang[m, i]
                cost += w * e * e
                cnt[i] += w
                ga[i] -= w * e
                p = apar[i]
                if p < p_n:
                    ud[m, p] -= w
            if not rel:
                for i in range(3):
                    for k in range(3):
                        s = 0.0
                        for c in range(3):
                            s += jr[m, c, i] * c2 * tw[m, c] * jr[m + 1, c, k]
                        ur[m, i, k] = -s
        for i in range(i0, a_n):
            p = apar[i]
            if p < p_n:
                g[m, p] += ga[i]
                d[m, p, p] += cnt[i]
        if not rel:
            for i in range(3):
                g[m, i] += jr[m, 0, i] * ga[0] + jr[m, 1, i] * ga[1] + jr[m, 2, i] * ga[2]
                for k in range(3):
                    d[m, i, k] += jr[m, 0, i] * cnt[0] * jr[m, 0, k] + \
                        jr[m, 1, i] * cnt[1] * jr[m, 1, k] + jr[m, 2, i] * cnt[2] * jr[m, 2, k]
    return cost


@jit_fastmath
def root_relative_blocks(root, lp, has_prev, c2, c2p, tw, twp, rr, identity, g, d, ur):
    """The root's temporal residuals as relative rotations ``log(L_{m+1} L_m^T)`` (as
    ``lm_temporal.temporal_terms(relative=True)``): Jacobians by the global increments of
    frames ``m+1`` and ``m`` are ``Jl^-1(phi) R^T`` and ``-Jl^-1(phi)^T R^T``
    (``Jl^-1(phi)^T = Jl^-1(-phi)``). ``root (M, 3, 3)`` local root rotations, ``lp (3, 3)``
    the previous frame's. Adds to ``g[:, :3]``, ``d[:, :3, :3]``, writes ``ur``; returns the
    cost."""
    m_n = root.shape[0]
    cost = 0.0
    t, tmp, k = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    ja, jb = np.empty((3, 3)), np.empty((3, 3))
    phi, mphi, wp = np.empty(3), np.empty(3), np.empty(3)
    for m in range(m_n - 1):
        relative_rotvec(root[m], root[m + 1], phi, t)
        jinv(phi, rr, identity, jb, tmp, k)
        for c in range(3):
            mphi[c] = -phi[c]
        jinv(mphi, rr, identity, ja, tmp, k)  # minus the Jacobian by frame m
        for c in range(3):
            w = c2 * tw[m, c]
            cost += w * phi[c] * phi[c]
            wp[c] = w * phi[c]
        for i in range(3):
            g[m, i] -= ja[0, i] * wp[0] + ja[1, i] * wp[1] + ja[2, i] * wp[2]
            g[m + 1, i] += jb[0, i] * wp[0] + jb[1, i] * wp[1] + jb[2, i] * wp[2]
            for kk in range(3):
                da, db, u = 0.0, 0.0, 0.0
                for c in range(3):
                    w = c2 * tw[m, c]
                    da += ja[c, i] * w * ja[c, kk]
                    db += jb[c, i] * w * jb[c, kk]
                    u -= ja[c, i] * w * jb[c, kk]
                d[m, i, kk] += da
                d[m + 1, i, kk] += db
                ur[m, i, kk] = u
    if has_prev:
        relative_rotvec(lp, root[0], phi, t)
        jinv(phi, rr, identity, jb, tmp, k)
        for c in range(3):
            w = c2p * twp[c]
            cost += w * phi[c] * phi[c]
            wp[c] = w * phi[c]
        for i in range(3):
            g[0, i] += jb[0, i] * wp[0] + jb[1, i] * wp[1] + jb[2, i] * wp[2]
            for kk in range(3):
                s = 0.0
                for c in range(3):
                    s += jb[c, i] * c2p * twp[c] * jb[c, kk]
                d[0, i, kk] += s
    return cost


@jit_fastmath
def soft_rom_terms(x, c, lo, hi, g, d):
    """The soft-ROM penalty ``c * excess^2`` per parameter past ``[lo, hi]`` (the hard
    ROM, ``(P,)``; the root's entries infinite): adds to ``g (M, P)``, ``d (M, P, P)``;
    returns the cost."""
    cost = 0.0
    for m in range(x.shape[0]):
        for p in range(x.shape[1]):
            e = max(x[m, p] - hi[p], 0.0) - max(lo[p] - x[m, p], 0.0)
            if e != 0.0:
                cost += c * e * e
                g[m, p] += c * e
                d[m, p, p] += c
    return cost


@jit_fastmath
def huber_weights(ang, prev, has_prev, huber, tw, twp, rel, root, lp):
    """Huber weights of the temporal differences (as ``lm_temporal.temporal_huber_weights``;
    ``rel``: the root's change is the angle of its relative rotation, from ``root (M, 3,
    3)`` and the previous frame's ``lp (3, 3)``)."""
    m_n, a_n = ang.shape
    j_n = a_n // 3
    nrm = np.empty((m_n - 1, j_n))
    n0 = np.empty(j_n)
    vals = np.empty(max(m_n - 1, 1) * j_n)
    phi, t = np.empty(3), np.empty((3, 3))
    if has_prev:
        for j in range(j_n):
            e0, e1, e2 = ang[0, 3 * j] - prev[3 * j], ang[0, 3 * j + 1] - prev[3 * j + 1], \
                ang[0, 3 * j + 2] - prev[3 * j + 2]
            n0[j] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if rel:
            relative_rotvec(lp, root[0], phi, t)
            n0[0] = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    for m in range(m_n - 1):
        for j in range(j_n):
            e0 = ang[m + 1, 3 * j] - ang[m, 3 * j]
            e1 = ang[m + 1, 3 * j + 1] - ang[m, 3 * j + 1]
            e2 = ang[m + 1, 3 * j + 2] - ang[m, 3 * j + 2]
            nrm[m, j] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if rel:
            relative_rotvec(root[m], root[m + 1], phi, t)
            nrm[m, 0] = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    n = 0
    if m_n == 1 and has_prev:  # a one-frame patch: the median of its stitch
        for j in range(j_n):
            if n0[j] > 1e-9:
                vals[n] = n0[j]
                n += 1
    for m in range(m_n - 1):
        for j in range(j_n):
            if nrm[m, j] > 1e-9:
                vals[n] = nrm[m, j]
                n += 1
    med = 1.0 if n == 0 else np.sort(vals[:n])[(n - 1) // 2]  # lower median (torch)
    thr = max(huber * med, 1e-6)
    for m in range(m_n - 1):
        for j in range(j_n):
            w = min(thr / max(nrm[m, j], 1e-12), 1.0)
            tw[m, 3 * j], tw[m, 3 * j + 1], tw[m, 3 * j + 2] = w, w, w
    if has_prev:
        for j in range(j_n):
            w = min(thr / max(n0[j], 1e-12), 1.0)
            twp[3 * j], twp[3 * j + 1], twp[3 * j + 2] = w, w, w
