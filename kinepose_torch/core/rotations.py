"""Rotation helpers (pure functions) in scipy's conventions, with roma's algorithms.

The rotation-vector, quaternion and Euler maps are roma's (1.8) written out here, operation for
operation (tested equal to roma, values and gradients, and to scipy): importing roma loads
``torch._dynamo`` (seconds at start-up), which a fit never needs.

Euler orders follow :class:`scipy.spatial.transform.Rotation`: lower case ``"xyz"`` is extrinsic
(about the fixed rest axes, ``R = Rz @ Ry @ Rx``), upper case ``"XYZ"`` intrinsic
(``R = Rx @ Ry @ Rz``). Angles in radians. Gradient-safe where it matters: every angle is an
``atan2`` of a safely-normed cross product, never an ``acos``.
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "euler_to_rotmat",
    "rotmat_to_euler",
    "euler_twin",
    "rotvec_to_rotmat",
    "rotvec_to_rotmat_smooth",
    "rotmat_to_rotvec",
    "rotmat_to_unitquat",
    "safe_norm",
    "angle_between",
    "geodesic_angle",
    "euler_axis_frames",
]


def safe_norm(x: torch.Tensor, dim: int = -1, keepdim: bool = False) -> torch.Tensor:
    """Euclidean norm whose gradient is 0 (not NaN) at the zero vector.

    Args:
        x: ``(..., D)`` tensor.
    Returns:
        ``(...)`` (or ``(..., 1)`` with ``keepdim``) norms.
    """
    sq = (x * x).sum(dim=dim, keepdim=keepdim)
    tiny = torch.finfo(x.dtype).tiny ** 0.5
    pos = sq > tiny
    # double-where: the sqrt never sees 0, so its backward never divides by 0
    return torch.where(pos, torch.sqrt(torch.where(pos, sq, torch.ones_like(sq))),
                       torch.zeros_like(sq))


def angle_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Unsigned angle between vectors, ``atan2(|a x b|, a . b)``, in radians.

    Finite gradients for aligned and opposite vectors (there the gradient is 0).

    Args:
        a, b: ``(..., 3)`` broadcastable vectors (any length, need not be unit).
    Returns:
        ``(...)`` angles in ``[0, pi]``.
    """
    a, b = torch.broadcast_tensors(a, b)
    return torch.atan2(safe_norm(torch.linalg.cross(a, b)), (a * b).sum(-1))


def geodesic_angle(r1: torch.Tensor, r2: torch.Tensor) -> torch.Tensor:
    """Geodesic distance (screw angle of ``r1^T r2``) between rotation matrices, radians.

    Uses ``atan2(|axis * sin|, cos)`` of the relative rotation, stable at 0 and near pi.

    Args:
        r1, r2: ``(..., 3, 3)`` rotation matrices.
    Returns:
        ``(...)`` angles in ``[0, pi]``.
    """
    rel = r1.transpose(-1, -2) @ r2
    skew = torch.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                        rel[..., 1, 0] - rel[..., 0, 1]], dim=-1)
    cos = (rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) * 0.5
    return torch.atan2(0.5 * safe_norm(skew), cos)


def euler_to_rotmat(angles: torch.Tensor, order: str = "xyz") -> torch.Tensor:
    """Cardan angles to rotation matrices (scipy convention, see module doc).

    Composes the three elementary rotations with two batched matmuls (tested against scipy).

    Args:
        angles: ``(..., 3)`` radians, one per letter of ``order``.
        order: e.g. ``"xyz"`` (extrinsic) or ``"XYZ"`` (intrinsic).
    Returns:
        ``(..., 3, 3)``.
    """
    r = [_axis_rotation(angles[..., i], c) for i, c in enumerate(order.lower())]
    return r[2] @ r[1] @ r[0] if order.islower() else r[0] @ r[1] @ r[2]


def rotmat_to_euler(rotmat: torch.Tensor, order: str = "xyz", epsilon: float = 1e-7
                    ) -> torch.Tensor:
    """Rotation matrices to Cardan angles ``(..., 3)`` (scipy convention; radians in
    ``[-pi, pi]``; in gimbal lock, within ``epsilon``, the third angle is 0).

    Through Markley's quaternion and scipy's quaternion-to-Euler method, as
    ``roma.rotmat_to_euler``.
    """
    q = rotmat_to_unitquat(rotmat)
    shape = q.shape[:-1]
    q = q.reshape(-1, 4)
    extrinsic = order.islower()
    conv = order if extrinsic else order.lower()[::-1]
    i, j, k = ("xyz".index(c) for c in conv)
    if i == j or j == k:
        raise ValueError(f"order: consecutive axes must differ, got {order!r}")
    symmetric = i == k
    if symmetric:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2  # +1 for an even permutation, -1 odd
    if symmetric:
        a, b, c, d = q[:, 3], q[:, i], q[:, j], q[:, k] * sign
    else:
        a, b = q[:, 3] - q[:, j], q[:, i] + q[:, k] * sign
        c, d = q[:, j] + q[:, 3], q[:, k] * sign - q[:, i]
    first, third = (0, 2) if extrinsic else (2, 0)
    angles: list[torch.Tensor] = [q[:, 0]] * 3
    angles[1] = 2 * torch.atan2(torch.hypot(c, d), torch.hypot(a, b))
    case1 = torch.abs(angles[1]) <= epsilon
    case2 = torch.abs(angles[1] - math.pi) <= epsilon
    half_sum, half_diff = torch.atan2(b, a), torch.atan2(d, c)
    angles[first] = half_sum - half_diff
    angles[third] = half_sum + half_diff
    angles[2] = torch.where(case1 | case2, torch.zeros_like(angles[2]), angles[2])
    angles[0] = torch.where(case1, 2 * half_sum, angles[0])
    angles[0] = torch.where(case2, 2 * (-1 if extrinsic else 1) * half_diff, angles[0])
    if not symmetric:
        angles[third] = angles[third] * sign
        angles[1] = angles[1] - math.pi / 2
    out = []
    for ang in angles:
        ang = torch.where(ang < -math.pi, ang + 2 * math.pi, ang)
        out.append(torch.where(ang > math.pi, ang - 2 * math.pi, ang))
    return torch.stack(out, dim=-1).reshape(shape + (3,))


def euler_twin(angles: torch.Tensor) -> torch.Tensor:
    """The other Tait-Bryan solution of the same rotation: ``(a + pi, pi - b, c + pi)``.

    Every rotation has two Cardan angle triples in a Tait-Bryan order (three distinct axes,
    intrinsic or extrinsic); this maps one to the other.

    Args:
        angles: ``(..., 3)`` radians, one per letter of the order.
    Returns:
        ``(..., 3)`` radians, wrapped to ``[-pi, pi)``.
    """
    twin = torch.stack([angles[..., 0] + math.pi, math.pi - angles[..., 1],
                        angles[..., 2] + math.pi], dim=-1)
    return torch.remainder(twin + math.pi, 2 * math.pi) - math.pi


def rotvec_to_rotmat(rotvec: torch.Tensor, epsilon: float = 1e-6) -> torch.Tensor:
    """Rotation vectors ``(..., 3)`` (axis * angle, radians) to matrices ``(..., 3, 3)``.

    Rodrigues' formula, its first-order expansion below ``epsilon`` (``roma.rotvec_to_rotmat``).
    """
    shape = rotvec.shape[:-1]
    v = rotvec.reshape(-1, 3)
    theta = torch.norm(v, dim=-1)
    small = theta < epsilon
    axis = v / torch.clamp_min(theta[..., None], epsilon)  # finite gradients for small angles
    kx, ky, kz = axis[:, 0], axis[:, 1], axis[:, 2]
    sin_t, one_minus_cos = torch.sin(theta), 1 - torch.cos(theta)
    xs, ys, zs = kx * sin_t, ky * sin_t, kz * sin_t
    xyc, xzc, yzc = kx * ky * one_minus_cos, kx * kz * one_minus_cos, ky * kz * one_minus_cos
    xxc, yyc, zzc = kx**2 * one_minus_cos, ky**2 * one_minus_cos, kz**2 * one_minus_cos
    rodrigues = torch.stack([1 - yyc - zzc, xyc - zs, xzc + ys,
                             xyc + zs, 1 - xxc - zzc, -xs + yzc,
                             xzc - ys, xs + yzc, 1 - xxc - yyc], dim=-1).reshape(-1, 3, 3)
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    one = torch.ones_like(vx)
    first = torch.stack([one, -vz, vy, vz, one, -vx, -vy, vx, one], dim=-1).reshape(-1, 3, 3)
    return torch.where(small[:, None, None], first, rodrigues).reshape(shape + (3, 3))


def rotvec_to_rotmat_smooth(rotvec: torch.Tensor) -> torch.Tensor:
    """:func:`rotvec_to_rotmat` that is smooth to every order, also at the identity.

    Rodrigues ``R = I + a K + b K^2`` with ``K = [rotvec]_x``, ``a = sin(t) / t`` and ``b = (1 -
    cos(t)) / t^2`` as functions of ``t^2``, switching to their Taylor series below ``t = 1e-2``
    (double ``where``): first and second derivatives are exact and finite at the identity,
    where roma's first-order branch (below 1e-6) has a zero Hessian. Used where second
    derivatives matter (the differentiable layer's exact Hessian).
    """
    t2 = (rotvec * rotvec).sum(-1)
    small = t2 < 1e-4
    safe = torch.where(small, torch.ones_like(t2), t2)
    t = safe.sqrt()
    a = torch.where(small, 1 - t2 / 6 * (1 - t2 / 20), torch.sin(t) / t)
    b = torch.where(small, 0.5 - t2 / 24 * (1 - t2 / 30), (1 - torch.cos(t)) / safe)
    x, y, z = rotvec.unbind(-1)
    o = torch.zeros_like(x)
    k = torch.stack([o, -z, y, z, o, -x, -y, x, o], -1).reshape(rotvec.shape + (3,))
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def rotmat_to_unitquat(rotmat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` to unit quaternions ``(..., 4)`` (XYZW), Markley's
    method (unit also for slightly non-orthonormal input; ``roma.rotmat_to_unitquat``)."""
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = (
        row.unbind(-1) for row in rotmat.transpose(-1, -2).unbind(-2))
    x = torch.stack([1 + a11 - a22 - a33, a12 + a21, a13 + a31, a23 - a32,
                     a21 + a12, 1 + a22 - a33 - a11, a23 + a32, a31 - a13,
                     a31 + a13, a32 + a23, 1 + a33 - a11 - a22, a12 - a21,
                     a23 - a32, a31 - a13, a12 - a21, 1 + a11 + a22 + a33],
                    dim=-1).unflatten(-1, (4, 4))
    i = x.diagonal(dim1=-2, dim2=-1).argmax(dim=-1)
    x_i = torch.gather(x, -2, i[..., None, None].expand(*i.shape, 1, 4))[..., 0, :]
    return x_i / torch.norm(x_i, dim=-1, keepdim=True)


def rotmat_to_rotvec(rotmat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` to rotation vectors ``(..., 3)`` with norm in [0, pi]
    (Markley's quaternion, then the shortest arc; ``roma.rotmat_to_rotvec``)."""
    q = rotmat_to_unitquat(rotmat)
    shape = q.shape[:-1]
    q = q.reshape(-1, 4)
    q = q * ((q[:, 3] > 0).to(q.dtype) * 2.0 - 1.0)[:, None]  # w >= 0: angle in [0, pi]
    half = torch.atan2(torch.norm(q[:, :3], dim=1), q[:, 3])
    threshold = 2.0 * torch.finfo(half.dtype).eps ** (1 / 6)  # roma's inv_sinc switch
    mask = torch.abs(half) < threshold
    den = torch.where(mask, torch.ones_like(half), torch.sin(half))
    inv_sinc = torch.where(mask, 1 + half**2 / 6 + 7 * half**4 / 360, half / den)
    return ((2.0 * inv_sinc)[:, None] * q[:, :3]).reshape(shape + (3,))


def _axis_rotation(angle: torch.Tensor, axis: str) -> torch.Tensor:
    """Elementary rotation ``(..., 3, 3)`` about ``axis`` (x, y or z) by ``angle (...)``."""
    c, s = torch.cos(angle), torch.sin(angle)
    o, z = torch.ones_like(c), torch.zeros_like(c)
    rows = {"x": (o, z, z, z, c, -s, z, s, c),
            "y": (c, z, s, z, o, z, -s, z, c),
            "z": (c, -s, z, s, c, z, z, z, o)}[axis.lower()]
    return torch.stack(rows, dim=-1).reshape(angle.shape + (3, 3))


def euler_axis_frames(angles: torch.Tensor, order: str) -> torch.Tensor:
    """Angular-velocity axes of each Cardan angle, in the joint's rest frame.

    For ``R(angles)`` built in ``order``, ``dR/d(angle_i) = [w_i]x R`` with ``w_i`` the
    returned column ``i`` (the axis of letter ``i`` of ``order``, carried through the rotations
    applied after it). This is what a geometric Jacobian needs.

    Args:
        angles: ``(..., 3)`` radians in ``order``.
        order: Euler order (scipy convention).
    Returns:
        ``(..., 3, 3)``: row ``i`` is ``w_i`` for letter ``i`` of ``order``.
    """
    eye = torch.eye(3, dtype=angles.dtype, device=angles.device)
    letters = order.lower()
    e = [eye["xyz".index(c)].expand(angles.shape[:-1] + (3,)) for c in letters]
    r = [_axis_rotation(angles[..., i], letters[i]) for i in range(3)]
    if order.islower():  # extrinsic: R = R3 R2 R1
        w0 = (r[2] @ r[1] @ e[0][..., None])[..., 0]
        w1 = (r[2] @ e[1][..., None])[..., 0]
        w2 = e[2]
    else:  # intrinsic: R = R1 R2 R3
        w0 = e[0]
        w1 = (r[0] @ e[1][..., None])[..., 0]
        w2 = (r[0] @ r[1] @ e[2][..., None])[..., 0]
    return torch.stack([w0, w1, w2], dim=-2)
