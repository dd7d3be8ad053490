"""The Skeleton module: paper chain data, parameter map, ROMs, buffers, geometric Jacobian."""

from __future__ import annotations

import pytest
import torch

from kinepose_torch.core.config import parse_skeleton_config
from kinepose_torch.core.rotations import euler_axis_frames
from kinepose_torch.core.skeleton import FKOutput, Skeleton, load_skeleton

F64 = torch.float64

# ROM table of the paper chain (reference/kinepose19.md): joint -> {axis: (lo, hi)}
ROM = {
    "HipR": {"x": (-2.16, 0.59), "y": (-0.6, 0.6), "z": (-0.3, 0.3)},
    "KneeR": {"y": (0.0, 2.4)},
    "HipL": {"x": (-2.16, 0.59), "y": (-0.6, 0.6), "z": (-0.3, 0.3)},
    "KneeL": {"y": (0.0, 2.4)},
    "spine": {"x": (-0.05, 0.05), "y": (-0.05, 0.05), "z": (-0.05, 0.05)},
    "Neck": {"x": (-0.5, 0.5), "y": (-0.5, 0.5)},
    "ClavicleL": {"y": (-0.2, 0.2), "z": (-0.2, 0.2)},
    "ShoulderL": {"x": (-2.8, 0.5), "y": (-0.2, 2.8), "z": (-0.5, 1.6)},
    "ElbowL": {"z": (-2.5, 0.0)},
    "ClavicleR": {"y": (-0.2, 0.2), "z": (-0.2, 0.2)},
    "ShoulderR": {"x": (-2.8, 0.5), "y": (-2.8, 0.2), "z": (-1.6, 0.5)},
    "ElbowR": {"z": (0.0, 2.5)},
}


def test_paper_chain_layout(skeleton):
    assert skeleton.num_joints == 19 and skeleton.num_params == 28
    assert skeleton.joint_names[0] == "Pelvis" and skeleton.parents[0] == -1
    assert skeleton.parents[skeleton.index("WristR")] == skeleton.index("ElbowR")
    assert sorted(skeleton.joint_children[skeleton.index("SpineUp")]) == [
        skeleton.index(n) for n in ("Neck", "ClavicleL", "ClavicleR")]
    assert len(skeleton.reoriented_joints) == 14  # the paper's 14 reoriented joints
    assert skeleton.joint_types.count("fixed") == 5
    assert set(skeleton.euler_orders) == {"xyz"}
    assert skeleton.local_pairs.shape == (13, 2) and skeleton.global_pairs.shape == (6, 2)
    assert "kinepose19" in repr(skeleton)


def test_rom_box_matches_paper(skeleton):
    want_lo = [-torch.inf] * 3
    want_hi = [torch.inf] * 3
    names = ["Pelvis.rx", "Pelvis.ry", "Pelvis.rz"]
    for joint, axes in ROM.items():
        for ax, (lo, hi) in axes.items():
            names.append(f"{joint}.{ax}")
            want_lo.append(lo)
            want_hi.append(hi)
    assert skeleton.param_names == names
    assert skeleton.lower.tolist() == want_lo and skeleton.upper.tolist() == want_hi
    # every param has an owner (joint, axis) whose dof_mask is set
    for owners in skeleton.param_owners:
        for j, a in owners:
            assert bool(skeleton.dof_mask[j, a])
    assert int(skeleton.dof_mask.sum()) == 28 + 3  # spine's 3 params drive 6 joint axes


def test_param_angle_round_trip(skeleton, make_params, gen):
    p = make_params(skeleton, (2, 3), gen)
    angles = skeleton.params_to_angles(p)
    assert angles.shape == (2, 3, 19, 3)
    torch.testing.assert_close(skeleton.angles_to_params(angles), p)
    # non-DOF axes are 0
    assert bool((angles[..., ~skeleton.dof_mask] == 0).all())
    # root row is the rotation vector
    torch.testing.assert_close(angles[..., 0, :], p[..., :3])
    # params_to_angles keeps gradients to every parameter
    q = p[0, 0].clone().requires_grad_(True)
    (g,) = torch.autograd.grad(skeleton.params_to_angles(q).sum(), q)
    assert g.tolist() == [len(o) for o in skeleton.param_owners]


def test_local_rotations_are_extrinsic_xyz(skeleton, make_params, gen):
    Rotation = pytest.importorskip("scipy.spatial.transform").Rotation
    p = make_params(skeleton, (), gen)
    angles = skeleton.params_to_angles(p)
    local = skeleton.params_to_local_rotations(p)
    for j in range(1, 19):
        want = Rotation.from_euler("xyz", angles[j].numpy()).as_matrix()
        torch.testing.assert_close(local[j], torch.tensor(want, dtype=F64))
    torch.testing.assert_close(
        local[0], torch.tensor(Rotation.from_rotvec(p[:3].numpy()).as_matrix(), dtype=F64))


def test_forward_returns_fkoutput(skeleton):
    out = skeleton(skeleton.rest_params((2,)))
    assert isinstance(out, FKOutput)
    eye = torch.eye(3, dtype=F64).expand(2, 19, 3, 3)
    torch.testing.assert_close(out.local_rotations, eye)


def test_index_unknown_joint(skeleton):
    assert skeleton.index("Head") == 10
    with pytest.raises(ValueError, match="Tail"):
        skeleton.index("Tail")


def test_device_and_state_dict(device, dtype):
    sk = load_skeleton("kinepose19", dtype=dtype).to(device)
    assert sk.rest_positions.device.type == device.type and sk.lower.dtype == dtype
    p = sk.rest_params((3,))
    assert p.device.type == device.type and p.dtype == dtype
    out = sk(p)
    assert out.positions.device.type == device.type
    fresh = load_skeleton("kinepose19", dtype=dtype)
    fresh.load_state_dict({k: v.cpu() for k, v in sk.state_dict().items()})
    torch.testing.assert_close(fresh.rest_offsets, sk.rest_offsets.cpu())


def test_geometric_jacobian_from_euler_axis_frames(skeleton, make_params, gen):
    """dp_k/d(angle) = (G_parent L_j w) x (p_k - p_j) for descendants k of joint j."""
    p = make_params(skeleton, (), gen, margin=0.1)
    angles = skeleton.params_to_angles(p)
    jac = torch.autograd.functional.jacobian(lambda a: skeleton.forward_kinematics(
        skeleton.angles_to_local_rotations(a))[1], angles)  # (J, 3, J, 3)
    out = skeleton(p)
    for j in range(1, skeleton.num_joints):
        if not bool(skeleton.dof_mask[j].any()):
            continue
        par = skeleton.parents[j]
        frame = out.global_rotations[par] @ skeleton.rest_local_rotations[j]
        w = euler_axis_frames(angles[j], "xyz")  # rows for letters x, y, z
        for a in range(3):
            axis = frame @ w[a]
            want = torch.linalg.cross(axis.expand(19, 3), out.positions - out.positions[j])
            mask = torch.zeros(19, dtype=torch.bool)
            stack = list(skeleton.joint_children[j])
            while stack:
                k = stack.pop()
                mask[k] = True
                stack.extend(skeleton.joint_children[k])
            want = torch.where(mask[:, None], want, torch.zeros_like(want))
            torch.testing.assert_close(jac[:, :, j, a], want, atol=1e-10, rtol=0)


def test_independent_spine_option():
    """Without the dof_group the two spine joints are independent (31 params)."""
    from kinepose_torch.core.config import load_skeleton_config

    d = load_skeleton_config("kinepose19").to_dict()
    for jd in d["joints"]:
        jd.pop("dof_group", None)
    sk = Skeleton(parse_skeleton_config(d), dtype=F64)
    assert sk.num_params == 31
    assert all(len(o) == 1 for o in sk.param_owners)


def test_euler_groups_and_index_buffers(device):
    """Public accessors instead of privates; the index tensors are (non-persistent) buffers
    that move with the module, so FK copies nothing host-to-device per call."""
    from kinepose_torch.core.config import load_skeleton_config, parse_skeleton_config

    cfg = load_skeleton_config("kinepose19").to_dict()
    cfg["joints"][3]["euler"] = "ZYX"  # a second Euler order
    sk = Skeleton(parse_skeleton_config(cfg), dtype=torch.float64).to(device)
    groups = sk.euler_groups
    assert [g.order for g in groups] == ["ZYX", "xyz"] and sk.rotvec_root
    assert groups[0].joints.tolist() == [3] and groups[0].axes.tolist() == [2, 1, 0]
    joints = sorted([0] + [j for g in groups for j in g.joints.tolist()])
    assert joints == list(range(sk.num_joints))
    names = dict(sk.named_buffers())
    for t in (groups[0].joints, groups[0].axes, sk.euler_inverse, sk.param_first_joint,
              sk.param_first_axis):
        assert t.device.type == device.type and any(t is b for b in names.values())
    state = sk.state_dict()
    assert "euler_inverse" not in state and "param_first_joint" not in state
    # the reordering is consistent: joint 3's rotation composes in its own order
    p = torch.linspace(-0.2, 0.2, sk.num_params, dtype=torch.float64, device=device)
    ang = sk.params_to_angles(p)
    rot = sk.angles_to_local_rotations(ang)
    from scipy.spatial.transform import Rotation

    want = Rotation.from_euler("ZYX", ang[3].cpu().numpy()[[2, 1, 0]]).as_matrix()
    torch.testing.assert_close(rot[3].cpu(), torch.as_tensor(want))
    torch.testing.assert_close(sk.angles_to_params(ang), p)


def test_cached_derived_data_cleared_on_to():
    sk = load_skeleton("kinepose19", dtype=torch.float64)
    calls = []

    def build():
        calls.append(1)
        return sk.lower.clone()

    a = sk.cached("probe", build)
    assert sk.cached("probe", build) is a and len(calls) == 1
    sk.to(torch.float32)  # a cast empties the cache: derived tensors follow the module
    b = sk.cached("probe", build)
    assert len(calls) == 2 and b.dtype == torch.float32
