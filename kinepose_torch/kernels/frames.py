"""Numba kernels of one frame's forward kinematics and ``L_frame``
(:mod:`kinepose_torch.ik.fast_eval`).

The same computation as :meth:`~kinepose_torch.core.skeleton.Skeleton.forward` and
:func:`~kinepose_torch.ik.objective.link_direction_loss`, frame by frame in float64 (tested
equal to them, ``tests/ik/test_fast_eval.py``): per joint the local reorientation (the root's
rotation vector by Rodrigues, first order below 1e-6 as roma; Cardan angles in the joint's
order), ``G_j = G_parent L_j R_j``, ``p_j = p_parent + G_parent o_j``; then per loss vector
the angle ``atan2(|d x t|, d . t)`` and the weighted mean per group. For the small batches of
a streaming step or a one-frame fit the torch versions cost some 80 tensor operations each
whatever the batch. Importing this module needs ``numba`` (the ``fast`` extra).

Tables (:func:`.tables.fk_tables`): ``parents (J,)``, ``rest (J, 3, 3)`` rest local
rotations, ``offsets (J, 3)``, ``pidx (J, 3)`` (parameter of each joint angle, ``P`` =
none), ``fixed (J, 3)``, ``eax (J, 3)`` (axis of each Euler letter), ``intr (J,)``
(intrinsic order), ``rotvec_root``.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit
from .rotations import euler_to_rotmat, mm, relative_rotvec, rotvec_to_rotmat


@jit
def fk_frames(params, tabs, local, glob, pos):
    """``local, glob (N, J, 3, 3)`` and ``pos (N, J, 3)`` of ``params (N, P)`` (float64)."""
    parents, rest, offsets, pidx, fixed, eax, intr, rotvec_root = tabs
    j_n, p_n = parents.shape[0], params.shape[1]
    xyz = np.empty(3)
    r = np.empty((4, 3, 3))
    a = np.empty((3, 3))
    for n in range(params.shape[0]):
        x = params[n]
        for j in range(j_n):
            for k in range(3):
                i = pidx[j, k]
                xyz[k] = (x[i] if i < p_n else 0.0) + fixed[j, k]
            if j == 0 and rotvec_root:
                rotvec_to_rotmat(xyz, local[n, j])
            else:
                euler_to_rotmat(xyz, eax[j], intr[j], local[n, j], r)
            mm(rest[j], local[n, j], a)  # L_j R_j
            p = parents[j]
            if p < 0:
                glob[n, j] = a
                pos[n, j] = offsets[j]
            else:
                mm(glob[n, p], a, glob[n, j])
                g = glob[n, p]
                o = offsets[j]
                for k in range(3):
                    pos[n, j, k] = pos[n, p, k] + g[k, 0] * o[0] + g[k, 1] * o[1] + \
                        g[k, 2] * o[2]


@jit
def _group_loss(pos, pairs, t, w, squared, eps, tiny_norm):
    num = 0.0
    den = 0.0
    for v in range(pairs.shape[0]):
        a, b = pairs[v, 0], pairs[v, 1]
        d0 = pos[b, 0] - pos[a, 0]
        d1 = pos[b, 1] - pos[a, 1]
        d2 = pos[b, 2] - pos[a, 2]
        c0 = d1 * t[v, 2] - d2 * t[v, 1]
        c1 = d2 * t[v, 0] - d0 * t[v, 2]
        c2 = d0 * t[v, 1] - d1 * t[v, 0]
        sq = c0 * c0 + c1 * c1 + c2 * c2
        cr = math.sqrt(sq) if sq > tiny_norm else 0.0
        ang = math.atan2(cr, d0 * t[v, 0] + d1 * t[v, 1] + d2 * t[v, 2])
        if squared:
            ang = ang * ang
        num += w[v] * ang
        den += w[v]
    return num / max(den, eps)


@jit
def frame_losses(pos, local_pairs, global_pairs, tl, tg, wl, wg, squared, eps, tiny_norm,
                 out):
    """``L_frame`` ``out (N,)`` of positions ``pos (N, J, 3)`` against unit targets ``tl (N,
    L, 3)``, ``tg (N, A, 3)`` with weights ``wl (N, L)``, ``wg (N, A)``; ``eps`` the weight-sum
    floor and ``tiny_norm`` the squared-norm floor of the working dtype (as torch)."""
    for n in range(pos.shape[0]):
        loss = _group_loss(pos[n], local_pairs, tl[n], wl[n], squared, eps, tiny_norm)
        if global_pairs.shape[0]:
            loss += _group_loss(pos[n], global_pairs, tg[n], wg[n], squared, eps, tiny_norm)
        out[n] = loss


@jit
def _log_rel(a, b, ra, rb, rel, out):
    """``out = log(R(a) R(b)^T)`` (rotation vectors ``a``, ``b``; shortest arc, as roma)."""
    rotvec_to_rotmat(a, ra)
    rotvec_to_rotmat(b, rb)
    relative_rotvec(rb, ra, out, rel)


@jit
def temporal_energy(angles, prev, use_prev, relative, tw, has_tw, tiny_norm, out):
    """``E_dTheta`` (Eq. 8) per problem, ``out (B,)``, of ``angles (B, M, J, 3)``: changes by
    central differences (one-sided at the ends) over the frames, ``prev (B, J, 3)`` prepended
    where ``use_prev``; the root's as the log of its relative rotation when ``relative``;
    each frame's changes weighted by ``sqrt`` of the per-frame mean of the step multipliers
    ``tw (B, M - 1, J, 3)`` when ``has_tw`` (1 for the previous frame)."""
    b_n, m_n, j_n = angles.shape[0], angles.shape[1], angles.shape[2]
    d = np.empty(3)
    ra, rb, rel = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for b in range(b_n):
        up = 1 if use_prev[b] else 0
        n = m_n + up
        if n < 2:
            out[b] = 0.0
            continue
        total = 0.0
        for i in range(n):
            hi, lo = min(i + 1, n - 1), max(i - 1, 0)
            sc = 1.0 if i == 0 or i == n - 1 else 0.5
            xa = prev[b] if (up and hi == 0) else angles[b, hi - up]
            xb = prev[b] if (up and lo == 0) else angles[b, lo - up]
            k = i - up  # patch frame of seq frame i (-1: the previous frame)
            for j in range(j_n):
                if j == 0 and relative:
                    _log_rel(xa[0], xb[0], ra, rb, rel, d)
                    for c in range(3):
                        d[c] *= sc
                else:
                    for c in range(3):
                        d[c] = (xa[j, c] - xb[j, c]) * sc
                if has_tw and m_n > 1 and k >= 0:
                    for c in range(3):
                        if k == 0:
                            w = tw[b, 0, j, c]
                        elif k == m_n - 1:
                            w = tw[b, m_n - 2, j, c]
                        else:
                            w = 0.5 * (tw[b, k, j, c] + tw[b, k - 1, j, c])
                        d[c] *= math.sqrt(w)
                sq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                total += math.sqrt(sq) if sq > tiny_norm else 0.0
        out[b] = total / n


@jit
def _unit_pair(kp, conf, a, b, fmax, tiny, t_out):
    """Unit vector ``kp[b] - kp[a]`` into ``t_out`` (0 if of zero length); its weight."""
    for c in range(3):
        va, vb = kp[a, c], kp[b, c]
        va = 0.0 if math.isnan(va) else min(max(va, -fmax), fmax)
        vb = 0.0 if math.isnan(vb) else min(max(vb, -fmax), fmax)
        t_out[c] = vb - va
    n = math.sqrt(t_out[0] * t_out[0] + t_out[1] * t_out[1] + t_out[2] * t_out[2])
    if n > 0:
        den = max(n, tiny)
        for c in range(3):
            t_out[c] /= den
    else:
        t_out[:] = 0.0
    nz = abs(t_out[0]) + abs(t_out[1]) + abs(t_out[2]) > 0
    return conf[a] * conf[b] if nz else 0.0


@jit
def keypoint_directions(kp, conf, has_conf, local_kp, global_kp, fmax, tiny, tl, tg, wl, wg):
    """Unit target directions and weights of the loss vectors, ``tl (N, L, 3)``, ``tg (N, A,
    3)``, ``wl (N, L)``, ``wg (N, A)``, from keypoints ``kp (N, K, 3)`` (NaN = missing;
    infinities clipped to ``+-fmax`` as ``nan_to_num``) and, where ``has_conf``,
    confidences ``conf (N, K)`` (NaN = 0, negatives 0); ``tiny`` the length floor."""
    k_n = kp.shape[1]
    c = np.empty(k_n)
    for n in range(kp.shape[0]):
        for k in range(k_n):
            ok = math.isfinite(kp[n, k, 0]) and math.isfinite(kp[n, k, 1]) and \
                math.isfinite(kp[n, k, 2])
            if not ok:
                c[k] = 0.0
            elif has_conf:
                v = conf[n, k]
                c[k] = 0.0 if math.isnan(v) else min(max(v, 0.0), fmax)
            else:
                c[k] = 1.0
        for v in range(local_kp.shape[0]):
            wl[n, v] = _unit_pair(kp[n], c, local_kp[v, 0], local_kp[v, 1], fmax, tiny,
                                  tl[n, v])
        for v in range(global_kp.shape[0]):
            wg[n, v] = _unit_pair(kp[n], c, global_kp[v, 0], global_kp[v, 1], fmax, tiny,
                                  tg[n, v])
