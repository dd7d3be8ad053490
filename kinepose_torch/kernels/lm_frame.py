"""Numba kernels of the fused LM (:mod:`kinepose_torch.ik.solvers.lm.fused`): one frame's FK,
residuals, sparse Jacobian and normal equations, the temporal blocks, a block-Thomas solve over
time and the whole LM schedule (least squares, then IRLS rounds) per problem, all in float64.

Same mathematics, step for step, as the torch reference
:func:`kinepose_torch.ik.solvers.lm.solve_lm` (see its module docstring); the differences are of
implementation only: structure of arrays per frame, the Jacobian kept as its ~200 nonzero (loss
vector, column) 3-vectors and accumulated straight into the upper triangle of ``J^T J``, the
temporal off-diagonal blocks stored as a diagonal plus the 3 x 3 root block, and the
block-tridiagonal system solved by block Thomas (block Cholesky forward, back substitution) in one
pass over the frames. Importing this module needs ``numba`` (the ``fast`` extra); :mod:`.support`
checks for it.

Layout arrays (built by :class:`kinepose_torch.ik.solvers.lm.fused.FusedLayout`): ``parents (J,)``,
``rest_local (J, 3, 3)``, ``offsets (J, 3)``, ``pidx (J, 3)`` (param of each joint angle, ``P`` =
none), ``fixed (J, 3)``, ``eax (J, 3)`` (axis of each Euler letter), ``intr (J,)`` (intrinsic
order), ``pairs (V, 2)``, ``vs (V + 1,)`` (each vector's Jacobian pairs ``vs[v]:vs[v+1]``), ``kcol
(K,)`` (``3 * joint + axis``), ``kpar (K,)`` (parameter), ``ia, ib (K,)`` (the joints whose
position difference the column turns), ``root_rest (3, 3)``, ``root_identity``, ``dn_floor``,
``kind (J,)`` (bit 0: extrinsic ``"xyz"``, bit 1: identity rest rotation), and each vector's
distinct parameters ``upar[uvs[v]:uvs[v+1]]`` (increasing) with ``kslot (K,)`` the slot of each
pair among them (a DOF shared by two joints gets one Jacobian column, the sum).
"""

from __future__ import annotations

import math

from .jit import jit_fastmath
from .rotations import cos_sin, elementary, mm, rotvec_to_rotmat


@jit_fastmath
def _euler(ang, eax, intr, rot, axes, e1, e2, e3, tmp):
    """Local rotation ``rot`` and axis rows ``axes[c]`` (storage axis c) of one joint."""
    elementary(eax[0], ang[eax[0]], e1)
    elementary(eax[1], ang[eax[1]], e2)
    elementary(eax[2], ang[eax[2]], e3)
    if intr:  # R = R1 R2 R3; w0 = e0, w1 = R1 e1, w2 = R1 R2 e2
        mm(e1, e2, tmp)
        mm(tmp, e3, rot)
        for c in range(3):
            axes[eax[0], c] = 1.0 if c == eax[0] else 0.0
            axes[eax[1], c] = e1[c, eax[1]]
            axes[eax[2], c] = tmp[c, eax[2]]
    else:  # R = R3 R2 R1; w0 = R3 R2 e0, w1 = R3 e1, w2 = e2
        mm(e3, e2, tmp)
        mm(tmp, e1, rot)
        for c in range(3):
            axes[eax[0], c] = tmp[c, eax[0]]
            axes[eax[1], c] = e3[c, eax[1]]
            axes[eax[2], c] = 1.0 if c == eax[2] else 0.0


@jit_fastmath
def _euler_xyz(ang, rot, axes):
    """Closed form of :func:`_euler` for extrinsic ``"xyz"`` (``R = Rz Ry Rx``)."""
    cx, sx = cos_sin(ang[0])
    cy, sy = cos_sin(ang[1])
    cz, sz = cos_sin(ang[2])
    czsy, szsy = cz * sy, sz * sy
    rot[0, 0], rot[0, 1], rot[0, 2] = cy * cz, czsy * sx - sz * cx, czsy * cx + sz * sx
    rot[1, 0], rot[1, 1], rot[1, 2] = cy * sz, szsy * sx + cz * cx, szsy * cx - cz * sx
    rot[2, 0], rot[2, 1], rot[2, 2] = -sy, cy * sx, cy * cx
    axes[0, 0], axes[0, 1], axes[0, 2] = cy * cz, cy * sz, -sy
    axes[1, 0], axes[1, 1], axes[1, 2] = -sz, cz, 0.0
    axes[2, 0], axes[2, 1], axes[2, 2] = 0.0, 0.0, 1.0


@jit_fastmath
def jinv(phi, rr, identity, out, tmp, k):
    """Inverse left Jacobian of SO(3) at ``phi``, times ``rr^T`` unless ``identity``."""
    th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    th = math.sqrt(max(th2, 1e-12))
    if th < 0.3:
        beta = 1.0 / 12 + th2 / 720 + th2 * th2 / 30240
    else:
        beta = 1.0 / (th * th) - 0.5 / (th * math.tan(0.5 * th))
    k[:, :] = 0.0
    k[0, 1], k[0, 2], k[1, 0], k[1, 2], k[2, 0], k[2, 1] = -phi[2], phi[1], phi[2], -phi[0], \
        -phi[1], phi[0]
    mm(k, k, tmp)
    for i in range(3):
        for j in range(3):
            out[i, j] = (1.0 if i == j else 0.0) - 0.5 * k[i, j] + beta * tmp[i, j]
    if not identity:
        tmp[:, :] = out
        for i in range(3):
            for j in range(3):
                out[i, j] = tmp[i, 0] * rr[j, 0] + tmp[i, 1] * rr[j, 1] + tmp[i, 2] * rr[j, 2]


@jit_fastmath
def frame_eval(x, tl, sw, lay, g, h, ang, jr, root, r_out, ws):
    """Cost of one frame; writes ``g (P,)`` = J^T r, ``h (P, P)`` = J^T J (zeroed first),
    ``ang (3J,)`` angles, ``jr (3, 3)``, ``root (3, 3)`` local root rotation, ``r_out (V, 3)``.
    """
    (parents, rest_local, offsets, pidx, fixed, eax, intr, pairs, vs, kcol, kpar, ia, ib,
     root_rest, root_identity, dn_floor, kind, uvs, upar, kslot) = lay
    gl, pos, omega, rot, axes, e1, e2, e3, tmp, du = ws
    j_n, p_n = parents.shape[0], x.shape[0]
    for j in range(j_n):
        for c in range(3):
            p = pidx[j, c]
            ang[3 * j + c] = (x[p] if p < p_n else 0.0) + fixed[j, c]
    for j in range(j_n):
        if j == 0:
            rotvec_to_rotmat(ang[0:3], rot)
            root[:, :] = rot
            for c in range(3):
                for i in range(3):
                    axes[c, i] = root_rest[c, i]
            frame = rest_local[0]
            mm(frame, rot, gl[0])
            for i in range(3):
                pos[0, i] = offsets[0, i]
        else:
            if kind[j] & 1:
                _euler_xyz(ang[3 * j:3 * j + 3], rot, axes)
            else:
                _euler(ang[3 * j:3 * j + 3], eax[j], intr[j], rot, axes, e1, e2, e3, tmp)
            par = parents[j]
            if kind[j] & 2:  # identity rest rotation
                e1[:, :] = gl[par]
            else:
                mm(gl[par], rest_local[j], e1)  # the frame the joint's axes live in
            frame = e1
            mm(frame, rot, gl[j])
            for i in range(3):
                pos[j, i] = pos[par, i] + gl[par, i, 0] * offsets[j, 0] + \
                    gl[par, i, 1] * offsets[j, 1] + gl[par, i, 2] * offsets[j, 2]
        for c in range(3):
            for i in range(3):
                omega[3 * j + c, i] = frame[i, 0] * axes[c, 0] + frame[i, 1] * axes[c, 1] + \
                    frame[i, 2] * axes[c, 2]
    g[:] = 0.0
    h[:, :] = 0.0
    cost = 0.0
    for v in range(pairs.shape[0]):
        a, b = pairs[v, 0], pairs[v, 1]
        d0, d1, d2 = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
        dn = max(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), dn_floor)
        u0, u1, u2 = d0 / dn, d1 / dn, d2 / dn
        s = sw[v]
        r0, r1, r2 = s * (u0 - tl[v, 0]), s * (u1 - tl[v, 1]), s * (u2 - tl[v, 2])
        r_out[v, 0], r_out[v, 1], r_out[v, 2] = r0, r1, r2
        cost += r0 * r0 + r1 * r1 + r2 * r2
        if s == 0.0:
            continue
        coef = s / dn
        n0, n_u = uvs[v], uvs[v + 1] - uvs[v]
        for i in range(n_u):
            du[i, 0], du[i, 1], du[i, 2] = 0.0, 0.0, 0.0
        for k in range(vs[v], vs[v + 1]):
            kc, kb, ka = kcol[k], ib[k], ia[k]
            w0, w1, w2 = omega[kc, 0], omega[kc, 1], omega[kc, 2]
            q0 = pos[kb, 0] - pos[ka, 0]
            q1 = pos[kb, 1] - pos[ka, 1]
            q2 = pos[kb, 2] - pos[ka, 2]
            c0, c1, c2 = w1 * q2 - w2 * q1, w2 * q0 - w0 * q2, w0 * q1 - w1 * q0
            ud = u0 * c0 + u1 * c1 + u2 * c2
            i = kslot[k]  # columns of one shared parameter add up
            du[i, 0] += (c0 - u0 * ud) * coef
            du[i, 1] += (c1 - u1 * ud) * coef
            du[i, 2] += (c2 - u2 * ud) * coef
        for i in range(n_u):  # upar is increasing within a vector: the upper triangle
            pi = upar[n0 + i]
            a0, a1, a2 = du[i, 0], du[i, 1], du[i, 2]
            g[pi] += a0 * r0 + a1 * r1 + a2 * r2
            for m in range(i, n_u):
                h[pi, upar[n0 + m]] += a0 * du[m, 0] + a1 * du[m, 1] + a2 * du[m, 2]
    for i in range(p_n):
        for m in range(i + 1, p_n):
            h[m, i] = h[i, m]
    jinv(x[0:3], root_rest, root_identity, jr, tmp, e2)
    return cost
