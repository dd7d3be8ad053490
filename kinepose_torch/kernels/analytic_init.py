"""Numba kernel of the analytic initialisation
(:func:`~kinepose_torch.ik.initialization.analytic_init`).

The same computation as the torch implementation in :mod:`kinepose_torch.ik.initialization`, frame
by frame in float64 (tested equal to it, ``tests/ik/test_initialization.py``): per joint, top-down,
the regularised Kabsch fit of its rest vectors to the targets (the nearest rotation from Horn's
quaternion, as roma, with a Jacobi eigensolver), projected onto the joint's DOFs (the exact 1-DOF
angle, or Cardan angles with the twin solution tried) and clamped into its ROM. A Python loop over
joints costs the torch path some 200 small tensor operations per call whatever the batch; here one
call does all frames. Importing this module needs ``numba`` (the ``fast`` extra);
:mod:`kinepose_torch.ik.initialization` falls back to torch without it.

Tables (from the per-joint plan of :mod:`kinepose_torch.ik.initialization`), per joint
``j``: ``kind[j]`` (0 identity, 1 root rotation vector, 2 one-DOF projection, 3 Cardan
projection, 4 copy of joint ``src[j]``'s angles: a DOF group), ``parent``, ``rest (J, 3, 3)``
(rest local rotations), constraints ``cs[j]:cs[j+1]`` into ``c_src`` (0 local, 1 global
vector), ``c_idx``, ``c_vec (C, 3)``, ``c_w``; a hinge ``h_on, h_i1, h_i2, h_axis (J, 3),
h_sign``; ``dof (J, 3)`` bool, ``lo, hi, fixed (J, 3)``; the Euler order as ``eax (J, 3)``
(axis of each letter), ``intr`` (intrinsic) and roma's quaternion-to-Euler constants
``eq (J, 6)`` (i, j, k, symmetric, sign, extrinsic); ``one_axis (J,)`` for 1-DOF joints.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit
from .rotations import euler_to_rotmat, mm, rotmat_to_quat, rotmat_to_rotvec

_REG = 1e-3  # as .initialization
_HINGE_SIN_STRAIGHT = 0.03
_HINGE_SIN_BENT = 0.15
_EULER_EPS = 1e-7  # roma's gimbal-lock tolerance


@jit
def _mtv(a, v, out):
    """``out = a^T v`` for a 3 x 3 matrix and a 3-vector."""
    for i in range(3):
        out[i] = a[0, i] * v[0] + a[1, i] * v[1] + a[2, i] * v[2]


@jit
def _wrap(a):
    if a < -math.pi:
        a += 2 * math.pi
    elif a > math.pi:
        a -= 2 * math.pi
    return a


@jit
def _euler(r, eq, out):
    """Cardan angles (in the order's letters) of a rotation matrix: roma's
    ``rotmat_to_euler`` (scipy's algorithm on Markley's quaternion)."""
    qx, qy, qz, qw = rotmat_to_quat(r)
    quat = (qx, qy, qz, qw)
    i, j, k, symmetric, sign, extrinsic = eq[0], eq[1], eq[2], eq[3], eq[4], eq[5]
    if symmetric:
        a, b, c, d = qw, quat[i], quat[j], quat[k] * sign
    else:
        a = qw - quat[j]
        b = quat[i] + quat[k] * sign
        c = quat[j] + qw
        d = quat[k] * sign - quat[i]
    first, third = (0, 2) if extrinsic else (2, 0)
    mid = 2 * math.atan2(math.hypot(c, d), math.hypot(a, b))
    case1 = abs(mid) <= _EULER_EPS
    case2 = abs(mid - math.pi) <= _EULER_EPS
    half_sum, half_diff = math.atan2(b, a), math.atan2(d, c)
    out[1] = mid
    out[first] = half_sum - half_diff
    out[third] = half_sum + half_diff
    if case1 or case2:
        out[2] = 0.0
    if case1:
        out[0] = 2 * half_sum
    if case2:
        out[0] = 2 * (-1 if extrinsic else 1) * half_diff
    if not symmetric:
        out[third] *= sign
        out[1] -= math.pi / 2
    for t in range(3):
        out[t] = _wrap(out[t])


@jit
def _jacobi_top(a, v):
    """Unit eigenvector of the largest eigenvalue of a symmetric 4 x 4 matrix ``a``
    (overwritten), by cyclic Jacobi rotations; ``v (4, 4)`` scratch. Returns (w, x, y, z)."""
    for i in range(4):
        for k in range(4):
            v[i, k] = 1.0 if i == k else 0.0
    for _ in range(30):
        off = 0.0
        scale = 0.0
        for i in range(4):
            scale += a[i, i] * a[i, i]
            for k in range(i + 1, 4):
                off += a[i, k] * a[i, k]
        if off <= 1e-30 * scale:  # off-diagonal ~1e-15 of the diagonal: converged
            break
        for p in range(3):
            for q in range(p + 1, 4):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1))
                c = 1.0 / math.sqrt(t * t + 1)
                sn = t * c
                for k in range(4):  # a <- a J (columns p, q)
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - sn * akq
                    a[k, q] = sn * akp + c * akq
                for k in range(4):  # a <- J^T a (rows p, q)
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - sn * aqk
                    a[q, k] = sn * apk + c * aqk
                for k in range(4):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p] = c * vkp - sn * vkq
                    v[k, q] = sn * vkp + c * vkq
    top = 0
    for i in range(1, 4):
        if a[i, i] > a[top, top]:
            top = i
    w, x, y, z = v[0, top], v[1, top], v[2, top], v[3, top]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


@jit
def _nearest_rotation(m, out, s4, v4):
    """The rotation maximising ``tr(R^T m)`` (special orthogonal Procrustes): Horn's
    quaternion, the top eigenvector of his symmetric 4 x 4 matrix (as roma)."""
    for a in range(3):
        for b in range(3):
            if not math.isfinite(m[a, b]):
                out[:, :] = np.nan
                return
    sxx, sxy, sxz = m[0, 0], m[1, 0], m[2, 0]  # S = m^T
    syx, syy, syz = m[0, 1], m[1, 1], m[2, 1]
    szx, szy, szz = m[0, 2], m[1, 2], m[2, 2]
    s4[0, 0], s4[0, 1], s4[0, 2], s4[0, 3] = sxx + syy + szz, syz - szy, szx - sxz, sxy - syx
    s4[1, 1], s4[1, 2], s4[1, 3] = sxx - syy - szz, sxy + syx, szx + sxz
    s4[2, 2], s4[2, 3] = -sxx + syy - szz, syz + szy
    s4[3, 3] = -sxx - syy + szz
    for i in range(4):
        for k in range(i):
            s4[i, k] = s4[k, i]
    w, x, y, z = _jacobi_top(s4, v4)
    out[0, 0], out[0, 1], out[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), \
        2 * (x * z + y * w)
    out[1, 0], out[1, 1], out[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), \
        2 * (y * z - x * w)
    out[2, 0], out[2, 1], out[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), \
        1 - 2 * (x * x + y * y)


@jit
def _clamp_axes(ang, j, dof, lo, hi, fixed, out):
    for a in range(3):
        out[a] = min(max(ang[a], lo[j, a]), hi[j, a]) if dof[j, a] else fixed[j, a]


@jit
def _frame(tl, wl, tg, wg, tabs, angles, g, sc, s4, v4):
    """One frame: joint angles ``angles (J, 3)``; ``g (J, 3, 3)`` global frames, ``sc (4, 3,
    3)``, ``s4, v4 (4, 4)`` scratch."""
    (kind, parent, src, rest, cs, c_src, c_idx, c_vec, c_w, h_on, h_i1, h_i2, h_axis, h_sign,
     dof, lo, hi, fixed, eax, intr, eq, one_axis) = tabs
    j_n = kind.shape[0]
    frame, rot, cand_rot, m = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), \
        np.empty((3, 3))
    eul, xyz, best, tmp, tp, vp = np.empty(3), np.empty(3), np.empty(3), np.empty(3), \
        np.empty(3), np.empty(3)
    ts = np.empty((c_vec.shape[0] + 1, 3))
    vs = np.empty((c_vec.shape[0] + 1, 3))
    ws = np.empty(c_vec.shape[0] + 1)
    for j in range(j_n):
        p = parent[j]
        if p < 0:
            frame[:, :] = rest[j]
        else:
            mm(g[p], rest[j], frame)
        angles[j, :] = 0.0
        kd = kind[j]
        if kd == 0:
            g[j, :, :] = frame
            continue
        if kd == 4:
            angles[j, :] = angles[src[j]]
            euler_to_rotmat(angles[j], eax[j], intr[j], rot, sc)
            mm(frame, rot, g[j])
            continue
        n_c = 0
        for c in range(cs[j], cs[j + 1]):
            if c_src[c] == 0:
                t3, w = tl[c_idx[c]], wl[c_idx[c]]
            else:
                t3, w = tg[c_idx[c]], wg[c_idx[c]]
            vs[n_c] = c_vec[c]
            ts[n_c] = t3
            ws[n_c] = w * c_w[c]
            n_c += 1
        if h_on[j]:
            a3, b3 = tl[h_i1[j]], tl[h_i2[j]]
            nx = a3[1] * b3[2] - a3[2] * b3[1]
            ny = a3[2] * b3[0] - a3[0] * b3[2]
            nz = a3[0] * b3[1] - a3[1] * b3[0]
            s = math.sqrt(nx * nx + ny * ny + nz * nz)
            bend = (s - _HINGE_SIN_STRAIGHT) / (_HINGE_SIN_BENT - _HINGE_SIN_STRAIGHT)
            ramp = min(max(bend, 0.0), 1.0) * wl[h_i1[j]] * wl[h_i2[j]]
            hs = h_sign[j] / max(s, 1e-12)
            vs[n_c] = h_axis[j]
            ts[n_c, 0], ts[n_c, 1], ts[n_c, 2] = hs * nx, hs * ny, hs * nz
            ws[n_c] = ramp
            n_c += 1
        # targets in the frame before R_j: t' = frame^T t
        m[:, :] = 0.0
        for c in range(n_c):
            _mtv(frame, ts[c], tp)
            for a in range(3):
                for b in range(3):
                    m[a, b] += ws[c] * tp[a] * vs[c, b]
        for a in range(3):
            m[a, a] += _REG
        _nearest_rotation(m, rot, s4, v4)
        if kd == 1:
            rotmat_to_rotvec(rot, angles[j])
        elif kd == 2:  # exact optimal angle about the one axis
            ax = one_axis[j]
            num = 0.0
            den = 0.0
            for c in range(n_c):
                _mtv(frame, ts[c], tp)
                vp[:] = vs[c]
                vp[ax] = 0.0
                tp[ax] = 0.0
                a1, a2 = (ax + 1) % 3, (ax + 2) % 3  # (cross(vp, tp))[ax]
                num += ws[c] * (vp[a1] * tp[a2] - vp[a2] * tp[a1])
                den += ws[c] * (vp[0] * tp[0] + vp[1] * tp[1] + vp[2] * tp[2])
            xyz[:] = fixed[j]
            xyz[ax] = math.atan2(num, den)
            _clamp_axes(xyz, j, dof, lo, hi, fixed, angles[j])
            euler_to_rotmat(angles[j], eax[j], intr[j], rot, sc)
        else:  # Cardan angles, the twin solution tried as well
            _euler(rot, eq[j], eul)
            best_err = np.inf
            for twin in range(2):
                if twin:
                    e0 = _wrap_twin(eul[0] + math.pi)
                    e1 = _wrap_twin(math.pi - eul[1])
                    e2 = _wrap_twin(eul[2] + math.pi)
                    eul[0], eul[1], eul[2] = e0, e1, e2
                for i in range(3):
                    xyz[eax[j, i]] = eul[i]
                tmp[:] = xyz
                _clamp_axes(tmp, j, dof, lo, hi, fixed, xyz)
                euler_to_rotmat(xyz, eax[j], intr[j], cand_rot, sc)
                err = 0.0
                for a in range(3):
                    for b in range(3):
                        err += (cand_rot[a, b] - rot[a, b]) ** 2
                if twin == 0 or err < best_err:
                    best_err = err
                    best[:] = xyz
            angles[j, :] = best
            euler_to_rotmat(angles[j], eax[j], intr[j], rot, sc)
        mm(frame, rot, g[j])


@jit
def _wrap_twin(a):
    """``remainder(a + pi, 2 pi) - pi`` (torch's remainder: the sign of the divisor)."""
    two = 2 * math.pi
    r = (a + math.pi) % two
    return r - math.pi


@jit
def init_frames(tl, wl, tg, wg, tabs, out):
    """All frames: angles ``out (N, J, 3)`` from ``tl (N, L, 3)``, ``wl (N, L)``, ``tg (N, A,
    3)``, ``wg (N, A)`` (float64)."""
    j_n = tabs[0].shape[0]
    g = np.empty((j_n, 3, 3))
    sc = np.empty((4, 3, 3))
    s4, v4 = np.empty((4, 4)), np.empty((4, 4))
    for n in range(tl.shape[0]):
        _frame(tl[n], wl[n], tg[n], wg[n], tabs, out[n], g, sc, s4, v4)
