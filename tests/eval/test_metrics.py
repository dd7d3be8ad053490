"""Tests for kinepose_torch.eval.metrics (MPJAS, swing/twist, link errors, ROM checks)."""

from __future__ import annotations

import math

import pytest
import torch

from kinepose_torch.core.rotations import euler_to_rotmat, rotvec_to_rotmat
from kinepose_torch.eval.metrics import (
    frames_on_bound,
    link_direction_error,
    link_twist_axes,
    mpjas,
    parent_relative,
    rom_violations,
    swing_twist_error,
)


@pytest.fixture
def fk_pair(skeleton64, make_params, gen):
    params = make_params(skeleton64, (4, 6), gen, margin=0.05)
    return params, skeleton64(params)


def test_mpjas_zero_and_known_offset(skeleton64, fk_pair):
    _, fk = fk_pair
    g = fk.global_rotations
    assert float(mpjas(g, g, skeleton=skeleton64)) == pytest.approx(0.0, abs=1e-7)
    # rotate every joint by 0.3 rad about a random axis: MPJAS = 0.3
    axis = torch.tensor([0.1, -0.2, 0.2], dtype=torch.float64)
    off = rotvec_to_rotmat(axis / axis.norm() * 0.3)
    assert float(mpjas(g @ off, g, skeleton=skeleton64)) == pytest.approx(0.3, abs=1e-9)
    assert float(mpjas(off @ g, g)) == pytest.approx(0.3, abs=1e-9)


def test_mpjas_joint_selection_and_per_joint(skeleton64, fk_pair):
    _, fk = fk_pair
    g = fk.global_rotations
    pred = g.clone()
    pred[..., 2, :, :] = g[..., 2, :, :] @ rotvec_to_rotmat(
        torch.tensor([0.0, 0.0, 0.7], dtype=torch.float64))
    sel = skeleton64.reoriented_joints
    assert len(sel) == 14
    pj = mpjas(pred, g, skeleton=skeleton64, per_joint=True)
    assert pj.shape == (14,)
    assert float(pj[sel.index(2)]) == pytest.approx(0.7, abs=1e-9)
    assert float(pj.sum()) == pytest.approx(0.7, abs=1e-9)
    assert float(mpjas(pred, g, skeleton=skeleton64)) == pytest.approx(0.7 / 14, abs=1e-9)
    assert float(mpjas(pred, g, joints=[2, 3])) == pytest.approx(0.35, abs=1e-9)
    assert float(mpjas(pred, g)) == pytest.approx(0.7 / 19, abs=1e-9)  # all joints
    per_seq = mpjas(pred, g, skeleton=skeleton64, keep_dims=1)
    assert per_seq.shape == (4,)
    assert mpjas(pred, g, skeleton=skeleton64, keep_dims=1, per_joint=True).shape == (4, 14)


def test_mpjas_local_frame(skeleton64, fk_pair):
    params, fk = fk_pair
    # a change in one hip moves the whole leg globally but only the hip locally
    p2 = params.clone()
    p2[..., skeleton64.param_names.index("HipR.y")] += 0.1
    fk2 = skeleton64(p2)
    glob = mpjas(fk2.global_rotations, fk.global_rotations, skeleton=skeleton64, per_joint=True)
    loc = mpjas(fk2.global_rotations, fk.global_rotations, skeleton=skeleton64, frame="local",
                per_joint=True)
    sel = skeleton64.reoriented_joints
    hip, knee = sel.index(1), sel.index(2)
    assert float(glob[knee]) == pytest.approx(0.1, abs=1e-6)
    assert float(loc[hip]) == pytest.approx(0.1, abs=1e-6)
    assert float(loc[knee]) == pytest.approx(0.0, abs=1e-6)
    # local MPJAS equals the angle between local reorientations
    direct = mpjas(fk2.local_rotations, fk.local_rotations, skeleton=skeleton64)
    loc_all = mpjas(fk2.global_rotations, fk.global_rotations, skeleton=skeleton64,
                    frame="local")
    torch.testing.assert_close(loc_all, direct)
    rel = parent_relative(fk.global_rotations, skeleton64.parents)
    assert rel.shape == fk.global_rotations.shape


def test_mpjas_errors(skeleton64, fk_pair):
    _, fk = fk_pair
    g = fk.global_rotations
    with pytest.raises(ValueError, match="shape"):
        mpjas(g, g[:1])
    with pytest.raises(ValueError, match="frame"):
        mpjas(g, g, frame="world")
    with pytest.raises(ValueError, match="skeleton"):
        mpjas(g, g, frame="local")
    with pytest.raises(ValueError, match="joints"):
        mpjas(g, g, joints=[25])


def test_swing_twist_known_cases():
    z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    eye = torch.eye(3, dtype=torch.float64)
    tw = euler_to_rotmat(torch.tensor([0.0, 0.0, 0.4], dtype=torch.float64), "xyz")
    sw = euler_to_rotmat(torch.tensor([0.25, 0.0, 0.0], dtype=torch.float64), "xyz")
    s, t = swing_twist_error(tw, eye, z)
    assert (float(s), float(t)) == pytest.approx((0.0, 0.4), abs=1e-9)
    s, t = swing_twist_error(sw, eye, z)
    assert (float(s), float(t)) == pytest.approx((0.25, 0.0), abs=1e-9)
    s, t = swing_twist_error(sw @ tw, eye, 3.0 * z)  # E = swing @ twist; any axis length
    assert (float(s), float(t)) == pytest.approx((0.25, 0.4), abs=1e-9)
    # relative to a non-identity GT, batched
    gt = rotvec_to_rotmat(torch.tensor([[0.3, -0.1, 0.5]] * 2, dtype=torch.float64))
    s, t = swing_twist_error(gt @ sw @ tw, gt, z)
    assert s.shape == (2,)
    torch.testing.assert_close(s, torch.full((2,), 0.25, dtype=torch.float64))
    torch.testing.assert_close(t, torch.full((2,), 0.4, dtype=torch.float64))


def test_link_twist_axes(skeleton64):
    ax = link_twist_axes(skeleton64)
    assert ax.shape == (19, 3)
    assert float(ax[0].norm()) == 0.0
    # the knee's limb axis, carried to global rest coordinates, points down
    knee = skeleton64.index("KneeR")
    down = skeleton64.rest_rotations[knee] @ ax[knee]
    torch.testing.assert_close(down, torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64))


def test_link_direction_error(skeleton64, fk_pair, make_keypoints, h36m_names):
    params, fk = fk_pair
    kp = make_keypoints(skeleton64, params, scale=7.0)
    tgt = skeleton64.target_indices(list(h36m_names))
    err = link_direction_error(fk.positions, kp, skeleton64, tgt)
    assert err.shape == (4, 6)
    assert float(err.abs().max()) < 1e-5
    # bend the right knee by 0.2 rad: one of 13 local links (shin) off by 0.2 rad
    p2 = params.clone()
    p2[..., skeleton64.param_names.index("KneeR.y")] += 0.2
    err = link_direction_error(skeleton64(p2).positions, kp, skeleton64, tgt)
    torch.testing.assert_close(err, torch.full_like(err, math.degrees(0.2) / 13))
    kp[..., 3, :] = float("nan")  # missing RAnkle: that link is left out
    err = link_direction_error(skeleton64(p2).positions, kp, skeleton64, tgt)
    assert float(err.abs().max()) < 1e-5
    both = link_direction_error(fk.positions, kp, skeleton64, tgt, include_global=True)
    assert bool(torch.isfinite(both).all())


def test_rom_checks(skeleton64):
    p = skeleton64.rest_params((5,)).clone()  # knees/elbows at 0 = on a bound
    k = skeleton64.param_names.index("KneeR.y")
    h = skeleton64.param_names.index("HipR.x")
    p[0, h] = 0.59 + 0.01
    p[1, k] = -0.1
    v = rom_violations(p, skeleton64)
    assert v.shape == (5, 28)
    assert float(v[0, h]) == pytest.approx(0.01 - 1e-6, abs=1e-9)
    assert float(v[1, k]) == pytest.approx(0.1 - 1e-6, abs=1e-9)
    assert int((v > 0).sum()) == 2
    f = frames_on_bound(p, skeleton64)
    assert f.shape == (28,)
    assert float(f[k]) == pytest.approx(4 / 5)
    assert float(f[:3].abs().sum()) == 0.0
    with pytest.raises(ValueError, match="params"):
        rom_violations(p[:, :5], skeleton64)


def test_far_jumps_flags_a_flip_not_genuine_motion(skeleton, h36m_names):
    from kinepose_torch.eval.metrics import far_jumps
    from kinepose_torch.eval.synthetic_keypoints import keypoints_from_fk

    sk = skeleton
    p = sk.rest_params((4,), dtype=torch.float64).clone()
    e = sk.param_names.index("ElbowR.z")
    s = sk.param_names.index("ShoulderR.x")
    p[:, e] = 1.0
    p[2:, s] = -1.2  # frames 2, 3: the upper arm swings 69 deg: genuine
    fk = sk(p)
    kp = keypoints_from_fk(sk, fk.global_rotations, fk.positions, h36m_names)
    g = fk.global_rotations.clone()
    wrist = sk.index("ElbowR")
    flip = torch.tensor([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]], dtype=torch.float64)
    g[1, wrist] = g[1, wrist] @ flip  # frame 1: the elbow frame turned 180 deg, keypoints still
    targets = sk.target_indices(list(h36m_names))
    jumps = far_jumps(g, kp, sk, targets)
    assert jumps.shape == (3, sk.num_joints)
    assert bool(jumps[0, wrist]) and bool(jumps[1, wrist])  # into and out of the flip
    assert int(jumps.sum()) == 2  # the genuine swing (step 1 -> 2) is not a jump
    kp[1, 15] = float("nan")  # an unobserved link: no verdict
    assert not bool(far_jumps(g, kp, sk, targets)[0, wrist])
