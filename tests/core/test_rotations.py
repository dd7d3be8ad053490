"""Rotation helpers vs scipy, gradient safety, Euler angular-velocity axes."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from kinepose_torch.core.rotations import (
    angle_between,
    euler_axis_frames,
    euler_to_rotmat,
    euler_twin,
    geodesic_angle,
    rotmat_to_euler,
    rotmat_to_rotvec,
    rotmat_to_unitquat,
    rotvec_to_rotmat,
    safe_norm,
)

Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

ORDERS = ["".join(p) for p in itertools.permutations("xyz")]
ORDERS = ORDERS + [o.upper() for o in ORDERS]  # 6 extrinsic + 6 intrinsic


def _angles(n: int, seed: int = 0) -> np.ndarray:
    """Euler angles away from gimbal lock: middle angle in (-1.4, 1.4)."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, size=(n, 3))
    a[:, 1] = rng.uniform(-1.4, 1.4, size=n)
    return a


@pytest.mark.parametrize("order", ORDERS)
def test_euler_to_rotmat_vs_scipy(order, dtype):
    a = _angles(64)
    want = Rotation.from_euler(order, a).as_matrix()
    got = euler_to_rotmat(torch.tensor(a, dtype=dtype), order)
    assert got.dtype == dtype and got.shape == (64, 3, 3)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    np.testing.assert_allclose(got.numpy(), want, atol=tol)


@pytest.mark.parametrize("order", ORDERS)
def test_rotmat_to_euler_vs_scipy(order, dtype):
    a = _angles(64, seed=1)
    mat = Rotation.from_euler(order, a).as_matrix()
    got = rotmat_to_euler(torch.tensor(mat, dtype=dtype), order)
    want = Rotation.from_matrix(mat).as_euler(order)
    tol = 1e-9 if dtype == torch.float64 else 1e-4
    np.testing.assert_allclose(got.numpy(), want, atol=tol)
    np.testing.assert_allclose(got.double().numpy(), a, atol=tol)  # and back to the source


@pytest.mark.parametrize("order", ORDERS)
def test_euler_twin_same_rotation_other_angles(order):
    a = _angles(64, seed=3)
    twin = euler_twin(torch.tensor(a, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(Rotation.from_euler(order, twin).as_matrix(),
                               Rotation.from_euler(order, a).as_matrix(), atol=1e-12)
    assert np.all((twin >= -np.pi) & (twin < np.pi))
    # the middle angle leaves (-pi/2, pi/2): a genuinely different triple
    assert np.all(np.abs(twin[:, 1]) > np.pi / 2)
    np.testing.assert_allclose(euler_twin(torch.tensor(twin)).numpy(), a, atol=1e-12)


def test_euler_round_trip_batch_shapes():
    a = torch.tensor(_angles(6, seed=2)).reshape(2, 3, 3)
    r = euler_to_rotmat(a, "zyx")
    assert r.shape == (2, 3, 3, 3)
    torch.testing.assert_close(rotmat_to_euler(r, "zyx"), a)
    assert euler_to_rotmat(a[0, 0], "XYZ").shape == (3, 3)


def test_rotvec_vs_scipy(dtype):
    rng = np.random.default_rng(3)
    v = rng.normal(size=(64, 3))
    v *= (rng.uniform(0, np.pi - 1e-3, size=64) / np.linalg.norm(v, axis=1))[:, None]
    v[0] = 0.0
    v[1] = [1e-9, -2e-9, 0.0]
    tol = 1e-10 if dtype == torch.float64 else 2e-5
    r = rotvec_to_rotmat(torch.tensor(v, dtype=dtype))
    np.testing.assert_allclose(r.numpy(), Rotation.from_rotvec(v).as_matrix(), atol=tol)
    back = rotmat_to_rotvec(torch.tensor(Rotation.from_rotvec(v).as_matrix(), dtype=dtype))
    np.testing.assert_allclose(back.numpy(), v, atol=tol * 10)


def test_rotvec_norm_above_pi_same_rotation():
    v = torch.tensor([0.0, 0.0, 4.0], dtype=torch.float64)
    w = v * (4.0 - 2 * np.pi) / 4.0
    torch.testing.assert_close(rotvec_to_rotmat(v), rotvec_to_rotmat(w))
    assert rotmat_to_rotvec(rotvec_to_rotmat(v)).norm() <= np.pi + 1e-12


def _rel_angle_scipy(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    return (Rotation.from_matrix(r1).inv() * Rotation.from_matrix(r2)).magnitude()


def test_geodesic_angle_vs_scipy(dtype):
    rng = np.random.default_rng(4)
    r1 = Rotation.random(50, random_state=rng)
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    ang = np.concatenate([[0.0, 1e-7, 1e-4, 0.3, 1.0, 3.0, np.pi - 1e-4, np.pi - 1e-6, np.pi],
                          rng.uniform(0, np.pi, size=41)])
    r2 = r1 * Rotation.from_rotvec(axes * ang[:, None])
    m1, m2 = r1.as_matrix(), r2.as_matrix()
    want = _rel_angle_scipy(m1, m2)
    got = geodesic_angle(torch.tensor(m1, dtype=dtype), torch.tensor(m2, dtype=dtype))
    if dtype == torch.float64:
        np.testing.assert_allclose(got.numpy(), want, atol=1e-7)
        np.testing.assert_allclose(got.numpy()[:5], ang[:5], atol=1e-12, rtol=1e-6)
    else:
        np.testing.assert_allclose(got.numpy(), want, atol=2e-3)
    assert ((got >= 0) & (got <= np.pi + 1e-6)).all()


@pytest.mark.parametrize("angle", [0.0, 1e-6, 1.0, np.pi - 1e-3, np.pi])
def test_geodesic_angle_gradient_finite(angle):
    r1 = rotvec_to_rotmat(torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64))
    r2 = (r1 @ rotvec_to_rotmat(torch.tensor([0.0, angle, 0.0], dtype=torch.float64))
          ).requires_grad_(True)
    r1.requires_grad_(True)
    ang = geodesic_angle(r1, r2)
    torch.testing.assert_close(ang.detach(), torch.tensor(angle, dtype=torch.float64),
                               rtol=0, atol=1e-7)
    g = torch.autograd.grad(ang, (r1, r2))
    assert all(torch.isfinite(x).all() for x in g)
    if 1e-3 < angle < np.pi - 1e-4:  # smooth there: d(angle)/d(turn about the axis) = 1
        t = torch.zeros((), dtype=torch.float64, requires_grad=True)
        turn = torch.stack([t * 0, angle + t, t * 0])
        (dt,) = torch.autograd.grad(geodesic_angle(r1.detach(), r1.detach() @ rotvec_to_rotmat(
            turn)), t)
        torch.testing.assert_close(dt, torch.tensor(1.0, dtype=torch.float64), rtol=0,
                                   atol=1e-6)


VECTOR_CASES = {
    "aligned": ([1.0, 2.0, 3.0], [2.0, 4.0, 6.0], 0.0),
    "opposite": ([1.0, 2.0, 3.0], [-1.0, -2.0, -3.0], np.pi),
    "zero_a": ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], None),
    "both_zero": ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], None),
    "orthogonal": ([1.0, 0.0, 0.0], [0.0, 5.0, 0.0], np.pi / 2),
}


@pytest.mark.parametrize("case", list(VECTOR_CASES))
def test_angle_between_gradient_finite(case, dtype):
    a0, b0, want = VECTOR_CASES[case]
    a = torch.tensor(a0, dtype=dtype, requires_grad=True)
    b = torch.tensor(b0, dtype=dtype, requires_grad=True)
    ang = angle_between(a, b)
    ga, gb = torch.autograd.grad(ang, (a, b))
    assert torch.isfinite(ang) and torch.isfinite(ga).all() and torch.isfinite(gb).all()
    if want is not None:
        assert ang.item() == pytest.approx(want, abs=1e-6)


def test_angle_between_values_and_broadcast():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 30, 3))
    want = np.arccos(np.clip(np.sum(a * b, 1) / np.linalg.norm(a, axis=1)
                             / np.linalg.norm(b, axis=1), -1, 1))
    got = angle_between(torch.tensor(a), torch.tensor(b))
    np.testing.assert_allclose(got.numpy(), want, atol=1e-10)
    got_b = angle_between(torch.tensor(a).reshape(5, 6, 3), torch.tensor(b[0]))
    assert got_b.shape == (5, 6)
    # small angles keep precision (acos would not)
    tiny = angle_between(torch.tensor([1.0, 0, 0], dtype=torch.float64),
                         torch.tensor([1.0, 1e-9, 0], dtype=torch.float64))
    assert tiny.item() == pytest.approx(1e-9, rel=1e-6)


def test_safe_norm():
    x = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    n = safe_norm(x)
    (g,) = torch.autograd.grad(n.sum(), x)
    assert n.tolist() == [0.0, 0.0] and torch.isfinite(g).all()
    y = torch.tensor([[3.0, 4.0, 0.0]], dtype=torch.float64)
    assert safe_norm(y, keepdim=True).shape == (1, 1)
    assert safe_norm(y).item() == 5.0


def _skew_to_vec(m: torch.Tensor) -> torch.Tensor:
    return torch.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], dim=-1)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_axis_frames_vs_finite_differences(order):
    a = torch.tensor(_angles(8, seed=6), dtype=torch.float64)
    w = euler_axis_frames(a, order)
    assert w.shape == (8, 3, 3)
    r = euler_to_rotmat(a, order)
    h = 1e-6
    for i in range(3):
        e = torch.zeros(3, dtype=torch.float64)
        e[i] = h
        dr = (euler_to_rotmat(a + e, order) - euler_to_rotmat(a - e, order)) / (2 * h)
        omega = dr @ r.transpose(-1, -2)  # = [w_i]x
        torch.testing.assert_close(omega, -omega.transpose(-1, -2), atol=1e-8, rtol=0)
        torch.testing.assert_close(_skew_to_vec(omega), w[:, i], atol=1e-8, rtol=0)


def test_euler_axis_frames_rows_are_unit():
    a = torch.tensor(_angles(5, seed=7), dtype=torch.float32).reshape(5, 1, 3)
    w = euler_axis_frames(a, "xyz")
    assert w.shape == (5, 1, 3, 3) and w.dtype == torch.float32
    torch.testing.assert_close(w.norm(dim=-1), torch.ones(5, 1, 3))


def test_gradcheck_float64():
    g = torch.Generator().manual_seed(8)
    a = (torch.rand(4, 3, generator=g, dtype=torch.float64) - 0.5).requires_grad_(True)
    b = torch.randn(4, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: euler_to_rotmat(x, "xyz"), (a,))
    assert torch.autograd.gradcheck(lambda x: euler_to_rotmat(x, "ZXY"), (a,))
    assert torch.autograd.gradcheck(lambda x: euler_axis_frames(x, "yzx"), (a,))
    assert torch.autograd.gradcheck(rotvec_to_rotmat, (a,))
    assert torch.autograd.gradcheck(angle_between, (a, b))
    assert torch.autograd.gradcheck(safe_norm, (b,))
    r1 = rotvec_to_rotmat(a.detach()).requires_grad_(True)
    r2 = rotvec_to_rotmat(b.detach()).requires_grad_(True)
    assert torch.autograd.gradcheck(geodesic_angle, (r1, r2))
    m = rotvec_to_rotmat(a.detach()).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: rotmat_to_euler(x, "xyz"), (m,))


def test_rotvec_to_rotmat_smooth_matches_scipy_and_second_derivatives_at_identity():
    from kinepose_torch.core.rotations import rotvec_to_rotmat_smooth

    g = torch.Generator().manual_seed(0)
    for scale in (1e-9, 1e-3, 5e-3, 2e-2, 1.0, 3.0):
        v = scale * torch.randn(50, 3, generator=g, dtype=torch.float64)
        np.testing.assert_allclose(rotvec_to_rotmat_smooth(v).numpy(),
                                   Rotation.from_rotvec(v.numpy()).as_matrix(), atol=1e-14)
    # d2 R / dv_i dv_j at 0 = (K_i K_j + K_j K_i) / 2 (K_i = [e_i]x); roma's first-order
    # branch gives 0 there
    hess = torch.autograd.functional.hessian(lambda v: rotvec_to_rotmat_smooth(v)[0, 1],
                                             torch.zeros(3, dtype=torch.float64))
    eye = torch.eye(3, dtype=torch.float64)
    k = torch.stack([torch.linalg.cross(eye[i].expand(3, 3), eye, dim=-1).T for i in range(3)])
    want = torch.stack([torch.stack([(k[i] @ k[j] + k[j] @ k[i])[0, 1] / 2 for j in range(3)])
                        for i in range(3)])
    torch.testing.assert_close(hess, want)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_maps_equal_roma(dtype):
    """The maps written out in core/rotations (so that roma, which loads torch._dynamo, stays
    off the import path) give roma's values and gradients bit for bit."""
    import roma

    g = torch.Generator().manual_seed(5)
    v = (2 * torch.randn(300, 3, generator=g, dtype=torch.float64)).to(dtype)
    v[:5] *= 1e-8  # first-order branch
    v[5:10] *= (math.pi - 1e-6) / v[5:10].norm(dim=-1, keepdim=True)  # near pi
    v[10] = 0
    rot = roma.rotvec_to_rotmat(v)
    pairs = [(lambda x: rotvec_to_rotmat(x), roma.rotvec_to_rotmat, v),
             (lambda x: rotmat_to_rotvec(x), roma.rotmat_to_rotvec, rot),
             (lambda x: rotmat_to_unitquat(x), roma.rotmat_to_unitquat, rot)]
    pairs += [(lambda x, o=o: rotmat_to_euler(x, o), lambda x, o=o: roma.rotmat_to_euler(o, x),
               rot) for o in ("xyz", "ZXY", "yzx", "XZY", "zxz", "YXY")]
    for ours, theirs, x in pairs:
        a, b = x.clone().requires_grad_(), x.clone().requires_grad_()
        ya, yb = ours(a), theirs(b)
        assert torch.equal(ya, yb)
        w = torch.linspace(-1, 1, ya.numel(), dtype=dtype).reshape(ya.shape)
        (ya * w).sum().backward()
        (yb * w).sum().backward()
        torch.testing.assert_close(a.grad, b.grad, rtol=0, atol=0, equal_nan=True)
    assert rotvec_to_rotmat(torch.zeros(3)).shape == (3, 3)
    assert rotmat_to_euler(torch.eye(3).expand(2, 4, 3, 3)).shape == (2, 4, 3)
    with pytest.raises(ValueError, match="order"):
        rotmat_to_euler(torch.eye(3), "xxy")
