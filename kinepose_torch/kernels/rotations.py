"""Numba 3 x 3 rotation primitives shared by every kernel module (the fused LM's
:mod:`.lm_frame`, the analytic init's :mod:`.analytic_init`, the set-up and result
kernels of :mod:`.frames`): products, elementary and Cardan rotations, rotation
vector <-> matrix (Rodrigues, first order below 1e-6; Markley's quaternion then the shortest
arc, as roma), the relative rotation of two frames. Float64 in, ``out`` arrays written in
place. Importing this module needs ``numba`` (the ``fast`` extra).
"""

from __future__ import annotations

import math

from .jit import jit

__all__ = ["cos_sin", "mm", "elementary", "euler_to_rotmat", "rotvec_to_rotmat",
           "rotmat_to_quat", "rotmat_to_rotvec", "relative_rotvec"]


@jit
def cos_sin(a):
    """``(cos a, sin a)``, exact and without the calls for a zero angle (non-DOF axes)."""
    if a == 0.0:
        return 1.0, 0.0
    return math.cos(a), math.sin(a)


@jit
def mm(a, b, out):
    """``out = a @ b`` for 3 x 3 matrices (no BLAS call)."""
    for i in range(3):
        for k in range(3):
            out[i, k] = a[i, 0] * b[0, k] + a[i, 1] * b[1, k] + a[i, 2] * b[2, k]


@jit
def elementary(axis, ang, out):
    """The rotation by ``ang`` about coordinate axis ``axis`` (0, 1, 2)."""
    c, s = cos_sin(ang)
    out[:, :] = 0.0
    if axis == 0:
        out[0, 0], out[1, 1], out[1, 2], out[2, 1], out[2, 2] = 1.0, c, -s, s, c
    elif axis == 1:
        out[0, 0], out[0, 2], out[1, 1], out[2, 0], out[2, 2] = c, s, 1.0, -s, c
    else:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1], out[2, 2] = c, -s, s, c, 1.0


@jit
def euler_to_rotmat(xyz, ax, intr, out, sc):
    """Local rotation of Cardan angles ``xyz`` (about x, y, z) in the order ``ax`` (the axis
    of each letter), intrinsic (``R1 R2 R3``) or extrinsic (``R3 R2 R1``); ``sc (4, 3, 3)``
    scratch."""
    r0, r1, r2, tmp = sc[0], sc[1], sc[2], sc[3]
    elementary(ax[0], xyz[ax[0]], r0)
    elementary(ax[1], xyz[ax[1]], r1)
    elementary(ax[2], xyz[ax[2]], r2)
    if intr:
        mm(r0, r1, tmp)
        mm(tmp, r2, out)
    else:
        mm(r2, r1, tmp)
        mm(tmp, r0, out)


@jit
def rotvec_to_rotmat(v, out):
    """Rodrigues (first order below 1e-6, as roma)."""
    th = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if th < 1e-6:
        out[0, 0], out[0, 1], out[0, 2] = 1.0, -v[2], v[1]
        out[1, 0], out[1, 1], out[1, 2] = v[2], 1.0, -v[0]
        out[2, 0], out[2, 1], out[2, 2] = -v[1], v[0], 1.0
        return
    kx, ky, kz = v[0] / th, v[1] / th, v[2] / th
    s, c = math.sin(th), math.cos(th)
    t = 1.0 - c
    out[0, 0], out[0, 1], out[0, 2] = 1 - (ky * ky + kz * kz) * t, kx * ky * t - kz * s, \
        kx * kz * t + ky * s
    out[1, 0], out[1, 1], out[1, 2] = kx * ky * t + kz * s, 1 - (kx * kx + kz * kz) * t, \
        ky * kz * t - kx * s
    out[2, 0], out[2, 1], out[2, 2] = kx * kz * t - ky * s, ky * kz * t + kx * s, \
        1 - (kx * kx + ky * ky) * t


@jit
def rotmat_to_quat(r):
    """Markley's unit quaternion ``(x, y, z, w)`` of a rotation matrix (as roma; either
    sign)."""
    a11, a12, a13 = r[0, 0], r[1, 0], r[2, 0]  # A = R^T
    a21, a22, a23 = r[0, 1], r[1, 1], r[2, 1]
    a31, a32, a33 = r[0, 2], r[1, 2], r[2, 2]
    d = (1 + a11 - a22 - a33, 1 + a22 - a33 - a11, 1 + a33 - a11 - a22, 1 + a11 + a22 + a33)
    i = 0
    for k in range(1, 4):
        if d[k] > d[i]:
            i = k
    if i == 0:
        q = (d[0], a12 + a21, a13 + a31, a23 - a32)
    elif i == 1:
        q = (a21 + a12, d[1], a23 + a32, a31 - a13)
    elif i == 2:
        q = (a31 + a13, a32 + a23, d[2], a12 - a21)
    else:
        q = (a23 - a32, a31 - a13, a12 - a21, d[3])
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q[0] / n, q[1] / n, q[2] / n, q[3] / n


@jit
def rotmat_to_rotvec(r, out):
    """Shortest-arc rotation vector (norm <= pi) of a rotation matrix (as roma)."""
    x, y, z, w = rotmat_to_quat(r)
    if not w > 0:
        x, y, z, w = -x, -y, -z, -w
    half = math.atan2(math.sqrt(x * x + y * y + z * z), w)
    scale = 2.0 * (1 + half * half / 6 + 7 * half ** 4 / 360 if abs(half) < 1e-4
                   else half / math.sin(half))
    out[0], out[1], out[2] = scale * x, scale * y, scale * z


@jit
def relative_rotvec(la, lb, phi, t):
    """``phi = log(lb la^T)`` of two rotation matrices (``t (3, 3)`` workspace)."""
    for i in range(3):
        for j in range(3):
            t[i, j] = lb[i, 0] * la[j, 0] + lb[i, 1] * la[j, 1] + lb[i, 2] * la[j, 2]
    rotmat_to_rotvec(t, phi)
