"""Tests for kinepose_torch.core.motion: angular velocity, rotation conversions, Euler unwrap."""

from __future__ import annotations

import math

import pytest
import torch

from kinepose_torch.core.motion import (
    angular_velocity,
    complete_motion,
    global_to_local_rotations,
    linear_velocity,
    local_rotations_to_angles,
    unwrap_euler,
)
from kinepose_torch.core.rotations import euler_to_rotmat, rotvec_to_rotmat


def _constant_omega(omega: torch.Tensor, r0: torch.Tensor, fps: float, n: int, frame: str):
    t = torch.arange(n, dtype=omega.dtype)[:, None] / fps
    step = rotvec_to_rotmat(t * omega)  # (T, 3, 3)
    return step @ r0 if frame == "world" else r0 @ step


@pytest.mark.parametrize("frame", ["world", "body"])
def test_constant_angular_velocity_is_recovered(frame):
    g = torch.Generator().manual_seed(1)
    omega = torch.tensor([1.3, -2.1, 0.7], dtype=torch.float64)  # rad/s, |w| ~ 2.6
    r0 = rotvec_to_rotmat(torch.randn(3, generator=g, dtype=torch.float64))
    rots = _constant_omega(omega, r0, 30.0, 40, frame)
    w = angular_velocity(rots, 30.0, frame=frame, time_dim=-3)
    assert w.shape == (40, 3)
    torch.testing.assert_close(w, omega.expand(40, 3), atol=1e-9, rtol=0)


def test_world_and_body_velocities_are_related_by_the_rotation():
    g = torch.Generator().manual_seed(2)
    rots = rotvec_to_rotmat(torch.cumsum(0.1 * torch.randn(20, 4, 3, generator=g,
                                                           dtype=torch.float64), 0))
    ws = angular_velocity(rots, 50.0, "world")
    wb = angular_velocity(rots, 50.0, "body")
    assert ws.shape == (20, 4, 3)
    # central difference: body velocity at t is expressed in R_{t-1}; the ends are one-sided
    prev = torch.cat([rots[:1], rots[:-1]])
    torch.testing.assert_close((prev @ wb[..., None])[..., 0], ws, atol=1e-9, rtol=0)


def test_angular_velocity_shapes_and_errors():
    eye = torch.eye(3).expand(2, 1, 5, 3, 3)  # (B, T=1, J, 3, 3)
    assert torch.equal(angular_velocity(eye, 10.0), torch.zeros(2, 1, 5, 3))
    with pytest.raises(ValueError, match="fps"):
        angular_velocity(torch.eye(3).expand(3, 2, 3, 3), 0.0)
    with pytest.raises(ValueError, match="frame"):
        angular_velocity(torch.eye(3).expand(3, 2, 3, 3), 10.0, frame="local")
    with pytest.raises(ValueError, match="rotations"):
        angular_velocity(torch.eye(3).expand(3, 3, 3), 10.0)  # needs (T, J, 3, 3)


def test_linear_velocity_of_uniform_motion():
    v = torch.tensor([0.5, -1.0, 2.0], dtype=torch.float64)
    t = torch.arange(10, dtype=torch.float64)[:, None, None] / 25.0
    pos = t * v + torch.ones(1, 3, 3, dtype=torch.float64)
    torch.testing.assert_close(linear_velocity(pos, 25.0), v.expand(10, 3, 3))


def test_rotation_conversions_invert_the_skeleton(skeleton64):
    g = torch.Generator().manual_seed(3)
    p = skeleton64.clamp_params(torch.randn(6, skeleton64.num_params, generator=g,
                                            dtype=torch.float64))
    out = skeleton64(p)
    local = global_to_local_rotations(skeleton64, out.global_rotations)
    torch.testing.assert_close(local, out.local_rotations, atol=1e-12, rtol=0)
    angles = local_rotations_to_angles(skeleton64, out.local_rotations)
    torch.testing.assert_close(angles, skeleton64.params_to_angles(p), atol=1e-9, rtol=0)
    for key in ("params", "angles", "local_rotations", "global_rotations"):
        src = {"params": p, "angles": angles, "local_rotations": out.local_rotations,
               "global_rotations": out.global_rotations}[key]
        m = complete_motion(skeleton64, **{key: src})
        torch.testing.assert_close(m["positions"], out.positions, atol=1e-9, rtol=0)
        torch.testing.assert_close(m["params"], p, atol=1e-9, rtol=0)
    with pytest.raises(ValueError, match="give one of"):
        complete_motion(skeleton64)


@pytest.mark.parametrize("order", ["ZYX", "xyz", "ZXY"])
def test_unwrap_euler_removes_jumps_and_keeps_rotations(order):
    t = torch.linspace(0, 4 * math.pi, 200, dtype=torch.float64)
    true = torch.stack([t, 1.4 * torch.sin(0.5 * t), -0.8 * t], -1)  # passes +-pi often
    rots = euler_to_rotmat(true, order)
    from kinepose_torch.core.rotations import rotmat_to_euler
    raw = rotmat_to_euler(rots, order)
    assert (raw[1:] - raw[:-1]).abs().max() > 3.0  # the raw angles do jump
    un = unwrap_euler(raw, order)
    assert (un[1:] - un[:-1]).abs().max() < 0.2
    torch.testing.assert_close(euler_to_rotmat(un, order), rots, atol=1e-10, rtol=0)
