"""Batched solves of symmetric positive-definite block-tridiagonal systems.

The temporal Gauss-Newton normal equations of a patch of ``M`` frames have this structure
(forward-difference temporal residuals couple only neighbouring frames). They are solved by
block cyclic reduction: each level eliminates the odd-indexed blocks of every problem at once
(one batched Cholesky, one batched triangular solve and one batched matmul), halving the
system, so an ``M``-block system takes ``O(log M)`` batched levels instead of ``M`` sequential
block-Thomas steps. Work is ``O(M P^3)`` like block Cholesky; memory ``O(M P^2)``. No dense
``(M P) x (M P)`` matrix is ever formed (except for the last 2-3 blocks).

Small batched LAPACK calls gain nothing from more threads (each 28 x 28 matrix is too small to
split; threads add start-up and synchronisation), so they run under :func:`lapack_threads`
(one thread by default); this only changes ``torch.get_num_threads()`` for the duration of
each call.
"""

from __future__ import annotations

import contextlib

import torch

from ..threads import torch_threads

__all__ = ["blocktri_solve", "blocktri_to_dense", "blocktri_matvec", "lapack_threads"]

_LAPACK_THREADS = 1


def lapack_threads(n: int | None = None) -> contextlib.AbstractContextManager[None]:
    """Context: run small batched LAPACK calls with ``n`` threads (default 1) on CPU.

    ``n <= 0`` leaves the setting alone; see :func:`~kinepose_torch.ik.threads.torch_threads`.
    """
    n = _LAPACK_THREADS if n is None else n
    return torch_threads(n if n > 0 else None)


def _check(diag: torch.Tensor, upper: torch.Tensor, rhs: torch.Tensor) -> None:
    if diag.dim() < 3 or diag.shape[-1] != diag.shape[-2]:
        raise ValueError(f"diag: expected (..., M, P, P), got {tuple(diag.shape)}")
    m, p = diag.shape[-3], diag.shape[-1]
    want = diag.shape[:-3] + (max(m - 1, 0), p, p)
    if tuple(upper.shape) != tuple(want):
        raise ValueError(f"upper: expected {tuple(want)}, got {tuple(upper.shape)}")
    if tuple(rhs.shape[:-1]) != tuple(diag.shape[:-3] + (m,)) or rhs.shape[-1] != p:
        raise ValueError(f"rhs: expected {tuple(diag.shape[:-2])}, got {tuple(rhs.shape)}")


def blocktri_to_dense(diag: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """Dense ``(..., M P, M P)`` matrix of a symmetric block-tridiagonal one (for tests).

    Args:
        diag: ``(..., M, P, P)`` diagonal blocks.
        upper: ``(..., M-1, P, P)`` blocks ``(m, m+1)``; blocks ``(m+1, m)`` are their
            transposes.
    """
    m, p = diag.shape[-3], diag.shape[-1]
    out = diag.new_zeros(diag.shape[:-3] + (m * p, m * p))
    for i in range(m):
        out[..., i * p:(i + 1) * p, i * p:(i + 1) * p] = diag[..., i, :, :]
        if i + 1 < m:
            out[..., i * p:(i + 1) * p, (i + 1) * p:(i + 2) * p] = upper[..., i, :, :]
            out[..., (i + 1) * p:(i + 2) * p, i * p:(i + 1) * p] = upper[..., i, :, :].mT
    return out


def blocktri_matvec(diag: torch.Tensor, upper: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``A @ x`` for a symmetric block-tridiagonal ``A``; ``x (..., M, P)`` -> ``(..., M, P)``."""
    y = (diag @ x[..., None])[..., 0]
    if x.shape[-2] > 1:
        y = y.clone()
        y[..., :-1, :] += (upper @ x[..., 1:, :, None])[..., 0]
        y[..., 1:, :] += (upper.mT @ x[..., :-1, :, None])[..., 0]
    return y


def blocktri_solve(diag: torch.Tensor, upper: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
    """Solve ``A x = rhs`` for SPD block-tridiagonal ``A`` by batched block cyclic reduction.

    Args:
        diag: ``(..., M, P, P)`` symmetric positive-definite diagonal blocks.
        upper: ``(..., M-1, P, P)`` off-diagonal blocks ``A[m, m+1]`` (``A[m+1, m]`` is the
            transpose).
        rhs: ``(..., M, P)``.
    Returns:
        ``x (..., M, P)``. Where a problem's matrix is not numerically positive definite (a
        Cholesky factorisation fails) that problem's solution is all NaN, so callers can
        reject the step; the other problems are unaffected.
    Raises:
        ValueError: inconsistent shapes.
    """
    _check(diag, upper, rhs)
    lead, (m, p) = diag.shape[:-3], diag.shape[-3::2]
    d = diag.reshape((-1, m, p, p))
    u = upper.reshape((d.shape[0], max(m - 1, 0), p, p))
    b = rhs.reshape((-1, m, p, 1))
    ok = torch.ones(d.shape[0], dtype=torch.bool, device=d.device)
    with lapack_threads():
        x, ok = _reduce(d, u, b, ok)
    x = torch.where(ok[:, None, None, None], x, torch.full_like(x, float("nan")))
    return x.reshape(lead + (m, p))


def _dense_solve(d: torch.Tensor, u: torch.Tensor, b: torch.Tensor, ok: torch.Tensor):
    """Direct Cholesky solve of a system of ``n <= 3`` blocks."""
    nb, n, p = d.shape[:3]
    if n == 1:
        a, rhs = d[:, 0], b[:, 0]
    else:
        a = blocktri_to_dense(d, u)
        rhs = b.reshape(nb, n * p, -1)
    chol, info = torch.linalg.cholesky_ex(a)
    y = torch.linalg.solve_triangular(chol, rhs, upper=False)
    x = torch.linalg.solve_triangular(chol.mT, y, upper=True)
    return x.reshape(nb, n, p, -1), ok & (info == 0)


def _reduce(d: torch.Tensor, u: torch.Tensor, b: torch.Tensor, ok: torch.Tensor):
    """One cyclic-reduction level, then recurse on the even blocks.

    ``d (N, n, P, P)``, ``u (N, n-1, P, P)``, ``b (N, n, P, R)``, ``ok (N,)``.
    """
    nb, n, p = d.shape[:3]
    if n <= 3:
        return _dense_solve(d, u, b, ok)
    pad = n % 2 == 0
    if pad:  # append a decoupled identity block so that n is odd
        d = torch.cat([d, torch.eye(p, dtype=d.dtype, device=d.device).expand(nb, 1, p, p)], 1)
        u = torch.cat([u, u.new_zeros(nb, 1, p, p)], 1)
        b = torch.cat([b, b.new_zeros(nb, 1, p, b.shape[-1])], 1)
        n += 1
    q = (n - 1) // 2
    d_even, d_odd = d[:, 0::2], d[:, 1::2]           # q+1, q blocks
    u_left, u_right = u[:, 0::2], u[:, 1::2]          # A[2i, 2i+1], A[2i+1, 2i+2]
    chol, info = torch.linalg.cholesky_ex(d_odd)
    ok = ok & (info == 0).all(-1)
    r = b.shape[-1]
    # Y = L^{-1} [A[o, l], A[o, r], b_o]; the Schur complement of the odd blocks is Y^T Y
    y = torch.linalg.solve_triangular(chol, torch.cat([u_left.mT, u_right, b[:, 1::2]], -1),
                                      upper=False)
    s_l = y[..., :p].mT @ y                            # [S_ll, S_lr, s_lb]  (N, q, P, 2P+R)
    s_r = y[..., p:2 * p].mT @ y[..., p:]              # [S_rr, s_rb]        (N, q, P, P+R)
    d_new = d_even.clone()
    d_new[:, :q] -= s_l[..., :p]
    d_new[:, 1:] -= s_r[..., :p]
    b_new = b[:, 0::2].clone()
    b_new[:, :q] -= s_l[..., 2 * p:]
    b_new[:, 1:] -= s_r[..., p:]
    x_even, ok = _reduce(d_new, -s_l[..., p:2 * p], b_new, ok)
    # back substitution: x_o = L^{-T} (Y_b - Y_l x_{2i} - Y_r x_{2i+2})
    z = y[..., 2 * p:] - y[..., :2 * p] @ torch.cat([x_even[:, :q], x_even[:, 1:]], -2)
    x_odd = torch.linalg.solve_triangular(chol.mT, z, upper=True)
    x = torch.cat([torch.stack([x_even[:, :q], x_odd], 2).reshape(nb, 2 * q, p, r),
                   x_even[:, q:]], 1)
    return (x[:, :-1] if pad else x), ok
