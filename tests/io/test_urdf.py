"""Tests for kinepose_torch.io.urdf: FK against pytorch-kinematics, URDF round trip."""

from __future__ import annotations

import pytest
import torch

from kinepose_torch import Skeleton
from kinepose_torch.core.rotations import rotmat_to_euler
from kinepose_torch.io.urdf import skeleton_from_urdf, skeleton_to_urdf, urdf_joint_values

pk = pytest.importorskip("pytorch_kinematics")


@pytest.fixture()
def params(skeleton64):
    g = torch.Generator().manual_seed(0)
    lo, hi = skeleton64.lower.clamp(min=-3.0), skeleton64.upper.clamp(max=3.0)
    return lo + (hi - lo) * torch.rand(16, skeleton64.num_params, generator=g,
                                       dtype=torch.float64)


def test_fk_matches_pytorch_kinematics(skeleton64, params):
    urdf = skeleton_to_urdf(skeleton64)
    assert 'effort="100.0"' in urdf and 'velocity="10.0"' in urdf
    chain = pk.build_chain_from_urdf(urdf).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    assert len(names) == 3 + 3 * sum(t == "euler" for t in skeleton64.joint_types)
    vals = urdf_joint_values(skeleton64, skeleton64.params_to_angles(params))
    fk = chain.forward_kinematics(torch.stack([vals[n] for n in names], -1))
    out = skeleton64(params)
    for j, n in enumerate(skeleton64.joint_names):
        m = fk[n].get_matrix()
        # pytorch-kinematics parses origins in float32: 1e-6 is its precision, not ours
        torch.testing.assert_close(m[:, :3, :3], out.global_rotations[:, j], atol=2e-6, rtol=0)
        torch.testing.assert_close(m[:, :3, 3], out.positions[:, j], atol=2e-6, rtol=0)
    lim = chain.get_joint_limits()
    knee = names.index("KneeR_y")
    assert abs(float(lim[0][knee]) - 0.0) < 1e-7 and abs(float(lim[1][knee]) - 2.4) < 1e-6


def test_urdf_round_trip(skeleton64, params):
    cfg = skeleton_from_urdf(skeleton_to_urdf(skeleton64))
    sk2 = Skeleton(cfg, dtype=torch.float64)
    assert sk2.joint_names[0] == "Pelvis_base" and set(skeleton64.joint_names) <= set(
        sk2.joint_names)
    # every Euler joint merged back into one joint with the same matrix order and ROMs
    for jc in skeleton64.config.joints[1:]:
        j2 = cfg.joints[sk2.index(jc.name)]
        assert j2.type == jc.type
        if jc.type == "euler":
            assert j2.euler == (jc.euler if jc.euler.isupper() else jc.euler[::-1].upper())
            for r1, r2 in zip(jc.rom, j2.rom, strict=True):
                assert (r1 is None and r2 == (0.0, 0.0)) or r1 == pytest.approx(r2)
    # same FK: the old root rotation lives in the new "Pelvis" Euler joint (XYZ)
    a1 = skeleton64.params_to_angles(params)
    a2 = torch.zeros(params.shape[0], sk2.num_joints, 3, dtype=torch.float64)
    for j, n in enumerate(skeleton64.joint_names):
        a2[:, sk2.index(n)] = a1[:, j]
    root = skeleton64.params_to_local_rotations(params)[:, 0]
    a2[:, sk2.index("Pelvis")] = rotmat_to_euler(root, "XYZ")
    g2, p2 = sk2.forward_kinematics(sk2.angles_to_local_rotations(a2))
    out = skeleton64(params)
    idx = [sk2.index(n) for n in skeleton64.joint_names]
    torch.testing.assert_close(p2[:, idx], out.positions, atol=1e-10, rtol=0)
    torch.testing.assert_close(g2[:, idx], out.global_rotations, atol=1e-10, rtol=0)


def test_skeleton_from_urdf_single_and_skew_axes():
    urdf = """<robot name="arm">
      <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
        <origin xyz="0 0 1" rpy="0 0 0.5"/><axis xyz="0 0 -1"/>
        <limit lower="-1" upper="2" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
        <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 0.6 0.8"/>
        <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
      <joint name="j3" type="fixed"><parent link="l2"/><child link="l3"/>
        <origin xyz="0.3 0 0" rpy="0 0 0"/></joint>
    </robot>"""
    cfg = skeleton_from_urdf(urdf)
    assert [j.name for j in cfg.joints] == ["base", "l1", "l2", "l3"]
    assert cfg.joints[1].rom[2] == (-2.0, 1.0)  # axis -z: angle -q, ROM mirrored
    assert cfg.joints[2].rom[0] == (-0.5, 0.5) and cfg.joints[3].type == "fixed"
    sk = Skeleton(cfg, dtype=torch.float64)
    chain = pk.build_chain_from_urdf(urdf).to(dtype=torch.float64)
    q = torch.tensor([[0.7, -0.3], [-0.9, 0.4]], dtype=torch.float64)
    order = chain.get_joint_parameter_names()
    fk = chain.forward_kinematics(q[:, [order.index("j1"), order.index("j2")]])
    angles = torch.zeros(2, 4, 3, dtype=torch.float64)
    angles[:, 1, 2] = -q[:, 0]
    angles[:, 2, 0] = q[:, 1]
    _, pos = sk.forward_kinematics(sk.angles_to_local_rotations(angles))
    for j, n in enumerate(["base", "l1", "l2", "l3"]):
        torch.testing.assert_close(pos[:, j], fk[n].get_matrix()[:, :3, 3], atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="prismatic"):
        skeleton_from_urdf(urdf.replace('type="revolute"', 'type="prismatic"', 1))
