"""No flips in the default sequence fit (kinepose_torch.ik.continuity; issue 11, "flips")."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from kinepose_torch import KinePose, load_skeleton
from kinepose_torch.core.rotations import geodesic_angle
from kinepose_torch.eval.metrics import far_jumps
from kinepose_torch.eval.synthetic_keypoints import keypoints_from_fk
from kinepose_torch.ik.continuity import far_jump_steps, repair_far_jumps, stiffen
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.keypoints.formats import load_keypoint_format

F64, F32 = torch.float64, torch.float32
NAMES = load_keypoint_format("h36m17").keypoints


@pytest.fixture(scope="module")
def sk64():
    return load_skeleton("kinepose19", dtype=F64)


@pytest.fixture(scope="module")
def model():
    return KinePose(load_skeleton("kinepose19", dtype=F32))


def _keypoints(sk, p):
    fk = sk(p)
    return keypoints_from_fk(sk, fk.global_rotations, fk.positions, NAMES), fk


def _jumps(model, res, kp):
    sk = model.skeleton
    return far_jumps(res.global_rotations, kp.to(F32), sk, sk.target_indices(list(NAMES)))


def test_pelvis_rotation_vector_near_pi_no_far_jump(sk64, model):
    """A walk-like clip whose heading turns through pi (the rotation vector, norm <= pi,
    flips sign there), 5 mm noise: the default sequence fit has no far jump and the pelvis
    turns smoothly (the issue: the whole body flipped, 38 joint-steps > 90 deg)."""
    t_n = 16
    p = sk64.rest_params((t_n,), dtype=F64).clone()
    t = torch.arange(t_n, dtype=F64)
    yaw = 2.9 + 0.04 * t
    p[:, 2] = torch.where(yaw > math.pi, yaw - 2 * math.pi, yaw)
    names = sk64.param_names
    for n, amp, f in (("HipR.x", -0.4, 0.3), ("HipL.x", 0.4, 0.3), ("KneeR.y", 0.6, 0.3),
                      ("KneeL.y", 0.6, 0.25), ("ElbowR.z", 0.8, 0.2), ("ElbowL.z", -0.8, 0.2)):
        p[:, names.index(n)] = amp * (0.5 + 0.5 * torch.sin(f * t))
    assert float(p[:, :3].norm(dim=-1).max()) <= math.pi and bool((p[1:, 2] * p[:-1, 2] < 0).any())
    kp, fk = _keypoints(sk64, p)
    kp = kp + 0.005 * torch.randn(kp.shape, generator=torch.Generator().manual_seed(0),
                                  dtype=F64)
    res = model.fit(kp.to(F32))
    assert int(_jumps(model, res, kp).sum()) == 0
    pelvis = geodesic_angle(res.global_rotations[1:, 0], res.global_rotations[:-1, 0])
    assert math.degrees(float(pelvis.max())) < 10.0  # the true step: 2.3 deg
    err = geodesic_angle(res.global_rotations[:, 0].to(F64), fk.global_rotations[:, 0])
    assert math.degrees(float(err.max())) < 10.0


def _rom_clip(sk64):
    """9 frames, the right upper arm raised near its flexion bound (-2.8 rad) and in frame 4
    1 rad past it: the ROMs forbid that frame's pose."""
    p = sk64.rest_params((9,), dtype=F64).clone()
    names = sk64.param_names
    p[:, names.index("ElbowR.z")] = 1.2
    p[:, names.index("ShoulderR.y")] = -0.3
    x = names.index("ShoulderR.x")
    p[:, x] = -2.6 + 0.02 * torch.arange(9, dtype=F64)
    p[4, x] = -3.6
    return _keypoints(sk64, p)[0]


def test_frame_beyond_the_rom_stays_continuous(sk64, model):
    """Frame mode: the constrained optimum of frame 4 switches branch (the shoulder turns
    ~95 deg there and back, the forearm's frame with it: far jumps of the elbow, whose link
    moves < 45 deg); the default sequence fit keeps it continuous."""
    kp = _rom_clip(sk64)
    j = model.skeleton.index("ShoulderR")
    frame = model.fit(kp.to(F32), mode="frame")
    assert int(_jumps(model, frame, kp).sum()) >= 1
    step = geodesic_angle(frame.global_rotations[1:, j], frame.global_rotations[:-1, j])
    assert math.degrees(float(step.max())) > 90.0
    seq = model.fit(kp.to(F32))
    assert int(_jumps(model, seq, kp).sum()) == 0
    step = geodesic_angle(seq.global_rotations[1:, j], seq.global_rotations[:-1, j])
    assert math.degrees(float(step.max())) < 45.0


def test_far_jump_steps_and_stiffen(sk64):
    """The problem-side detector agrees with the metric; stiffen raises the jumping joint,
    its parent and its children around the jump, nothing else."""
    p = sk64.rest_params((4,), dtype=F64).clone()
    p[:, sk64.param_names.index("ElbowR.z")] = 1.0
    kp, _ = _keypoints(sk64, p)
    prob = build_problem(sk64, kp[None], sk64.target_indices(list(NAMES)))
    bad = p.clone()
    bad[2, sk64.param_names.index("ShoulderR.z")] = -2.0  # frame 2: the shoulder turned
    jumps = far_jump_steps(prob, bad[None])  # 115 deg (the keypoints did not move)
    metric = far_jumps(sk64(bad).global_rotations, kp, sk64, sk64.target_indices(list(NAMES)))
    assert torch.equal(jumps[0], metric)
    sh = sk64.index("ShoulderR")
    assert jumps[0, :, sh].tolist() == [False, True, True]
    assert not bool(jumps[0, 0].any())
    flags = torch.zeros(1, 9, sk64.num_joints, dtype=torch.bool)
    el = sk64.index("ElbowR")
    flags[0, 4, el] = True
    w = stiffen(torch.ones(1, 9, 3 * sk64.num_joints, dtype=F64), flags, sk64, window=2,
                value=50.0)
    raised = {sk64.joint_names[k // 3] for k in (w[0] > 1).any(0).nonzero()[:, 0].tolist()}
    assert raised == {"ElbowR", "ShoulderR", "WristR"}
    assert bool((w[0, 2:7, 3 * el:3 * el + 3] == 50.0).all())
    assert bool((w[0, :2] == 1).all()) and bool((w[0, 7:] == 1).all())


def test_repair_keeps_the_solve_with_fewest_far_jumps(sk64):
    p = sk64.rest_params((2, 4), dtype=F64).clone()
    p[..., sk64.param_names.index("ElbowR.z")] = 1.0
    kp, _ = _keypoints(sk64, p)
    prob = build_problem(sk64, kp, sk64.target_indices(list(NAMES)))
    prob = dataclasses.replace(  # per joint
        prob, temporal_weights=torch.ones(2, 3, sk64.num_joints, dtype=F64))
    bad = p.clone()
    bad[:, 2, sk64.param_names.index("ShoulderR.z")] = -2.0  # both sequences flip in frame 2
    seen = []

    def solve(trial):  # sequence 0: the clean motion; sequence 1: no better
        seen.append(trial.temporal_weights)
        return torch.stack([p[0], bad[1]])

    out_prob, out = repair_far_jumps(prob, bad, solve, rounds=3)
    assert len(seen) == 3 and seen[0].shape == (2, 3, 3 * sk64.num_joints)  # seq 1 retried
    assert torch.equal(out[0], p[0]) and torch.equal(out[1], bad[1])
    tw = out_prob.temporal_weights
    assert float(tw[0].max()) == 100.0 and float(tw[1].max()) == 1.0
    with pytest.raises(ValueError, match="temporal_weights"):
        repair_far_jumps(build_problem(sk64, kp, sk64.target_indices(list(NAMES))), p, solve)
