"""Block cyclic reduction vs a dense solve."""

from __future__ import annotations

import pytest
import torch

from kinepose_torch.ik.solvers.blocktri import blocktri_matvec, blocktri_solve, blocktri_to_dense

F64 = torch.float64


def _spd_blocktri(b, m, p, gen, dtype=F64):
    """Random SPD block-tridiagonal ``F^T F + 0.1 I`` with ``F`` block-bidiagonal."""
    a = torch.randn(b, m, p, p, generator=gen, dtype=dtype)
    c = torch.randn(b, m, p, p, generator=gen, dtype=dtype)
    diag = a.mT @ a + c.mT @ c + 0.1 * torch.eye(p, dtype=dtype)
    upper = a[:, :-1].mT @ c[:, 1:]
    return diag, upper


@pytest.mark.parametrize("m,p", [(1, 4), (2, 3), (3, 5), (4, 2), (5, 3), (30, 4), (31, 2),
                                 (900, 2)])
def test_matches_dense_solve(m, p):
    gen = torch.Generator().manual_seed(m * 10 + p)
    diag, upper = _spd_blocktri(2, m, p, gen)
    rhs = torch.randn(2, m, p, generator=gen, dtype=F64)
    x = blocktri_solve(diag, upper, rhs)
    dense = blocktri_to_dense(diag, upper)
    for i in range(2):  # unbatched dense solves (batched LU of large matrices is unreliable)
        ref = torch.linalg.solve(dense[i], rhs[i].reshape(-1)).reshape(m, p)
        torch.testing.assert_close(x[i], ref, rtol=1e-9, atol=1e-10)
    torch.testing.assert_close(blocktri_matvec(diag, upper, x), rhs, rtol=1e-9, atol=1e-9)


def test_leading_batch_dims_and_float32():
    gen = torch.Generator().manual_seed(1)
    diag, upper = _spd_blocktri(6, 7, 3, gen, torch.float32)
    rhs = torch.randn(6, 7, 3, generator=gen)
    x = blocktri_solve(diag.reshape(2, 3, 7, 3, 3), upper.reshape(2, 3, 6, 3, 3),
                       rhs.reshape(2, 3, 7, 3))
    assert x.shape == (2, 3, 7, 3) and x.dtype == torch.float32
    torch.testing.assert_close(blocktri_matvec(diag, upper, x.reshape(6, 7, 3)), rhs,
                               rtol=1e-3, atol=1e-3)


def test_not_positive_definite_gives_nan_for_that_problem_only():
    gen = torch.Generator().manual_seed(2)
    diag, upper = _spd_blocktri(2, 9, 3, gen)
    diag[1, 4] = -torch.eye(3, dtype=F64)
    x = blocktri_solve(diag, upper, torch.ones(2, 9, 3, dtype=F64))
    assert torch.isfinite(x[0]).all() and torch.isnan(x[1]).all()


def test_bad_shapes():
    d = torch.eye(2, dtype=F64).expand(1, 3, 2, 2)
    with pytest.raises(ValueError, match="upper"):
        blocktri_solve(d, torch.zeros(1, 3, 2, 2, dtype=F64), torch.zeros(1, 3, 2, dtype=F64))
    with pytest.raises(ValueError, match="rhs"):
        blocktri_solve(d, torch.zeros(1, 2, 2, 2, dtype=F64), torch.zeros(1, 3, 3, dtype=F64))
    with pytest.raises(ValueError, match="diag"):
        blocktri_solve(torch.zeros(3, 2), torch.zeros(1, 2), torch.zeros(3, 2))
