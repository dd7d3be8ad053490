"""The adult-ROM chain (configs/skeletons/kinepose19_adult.yaml), soft ROMs and the ROM report."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.core.rotations import angle_between
from kinepose_torch.eval.metrics import rom_report
from kinepose_torch.ik.objective import problem_loss, rom_excess
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.lm import LMSetup, solve_lm
from kinepose_torch.keypoints.formats import load_keypoint_format

F64 = torch.float64
DEG = math.pi / 180


@pytest.fixture(scope="module")
def adult():
    return load_skeleton("kinepose19_adult", dtype=F64)


@pytest.fixture(scope="module")
def paper():
    return load_skeleton("kinepose19", dtype=F64)


def _pose(sk, **values):
    p = sk.rest_params((1,), dtype=F64).clone()
    for name, v in values.items():
        p[0, sk.param_names.index(name.replace("_", "."))] = v
    return sk(p).positions[0]


def _link(pos, sk, a, b):
    return pos[sk.index(b)] - pos[sk.index(a)]


def test_same_chain_as_the_paper_wider_where_real_clips_bind(adult, paper):
    assert adult.joint_names == paper.joint_names and adult.param_names == paper.param_names
    assert torch.equal(adult.local_pairs, paper.local_pairs)
    assert adult.config.targets == paper.config.targets
    assert torch.equal(adult.rest_positions, paper.rest_positions)
    for name in ("spine.x", "spine.y", "spine.z", "ClavicleL.y", "ClavicleR.y", "Neck.x"):
        p = adult.param_names.index(name)
        assert adult.lower[p] < paper.lower[p] and adult.upper[p] > paper.upper[p], name
    # clavicle elevation (where real clips bind) wider; depression 10 deg, the paper's 11.5
    assert adult.upper[adult.param_names.index("ClavicleL.z")] > 0.2
    assert adult.lower[adult.param_names.index("ClavicleR.z")] < -0.2
    assert bool((adult.rest_params() == paper.rest_params()).all())  # rest pose inside both


def test_rom_bounds_are_the_published_motions(adult):
    """The mapping stated in the YAML, checked by FK: at each bound the limb has turned by
    the AAOS angle in the anatomical direction (Z up, X forward, Y left)."""
    down = torch.tensor([0.0, 0.0, -1.0], dtype=F64)
    fwd, up = torch.tensor([1.0, 0.0, 0.0], dtype=F64), -down
    lo = {n: float(v) for n, v in zip(adult.param_names, adult.lower, strict=True)}
    hi = {n: float(v) for n, v in zip(adult.param_names, adult.upper, strict=True)}
    # hip flexion 120: the thigh swings forward, 120 deg from hanging
    thigh = _link(_pose(adult, HipR_x=lo["HipR.x"]), adult, "HipR", "KneeR")
    assert float(angle_between(thigh, down)) == pytest.approx(120 * DEG, abs=1e-3)
    assert float(thigh[0]) > 0
    # hip extension 30: backward
    thigh = _link(_pose(adult, HipL_x=hi["HipL.x"]), adult, "HipL", "KneeL")
    assert float(angle_between(thigh, down)) == pytest.approx(30 * DEG, abs=1e-3)
    assert float(thigh[0]) < 0
    # hip abduction 45 (outward: -Y for the right leg, +Y for the left)
    r = _link(_pose(adult, HipR_z=lo["HipR.z"]), adult, "HipR", "KneeR")
    l_ = _link(_pose(adult, HipL_z=hi["HipL.z"]), adult, "HipL", "KneeL")
    assert float(angle_between(r, down)) == pytest.approx(45 * DEG, abs=1e-3) and r[1] < 0
    assert float(angle_between(l_, down)) == pytest.approx(45 * DEG, abs=1e-3) and l_[1] > 0
    # knee flexion 135: the shank swings backward
    shank = _link(_pose(adult, KneeR_y=hi["KneeR.y"]), adult, "KneeR", "AnkleR")
    assert float(angle_between(shank, down)) == pytest.approx(135 * DEG, abs=1e-3)
    assert float(shank[0]) < 0
    # shoulder flexion 180: the arm points up (through the front)
    arm = _link(_pose(adult, ShoulderL_x=lo["ShoulderL.x"]), adult, "ShoulderL", "ElbowL")
    assert float(angle_between(arm, up)) == pytest.approx(0.0, abs=2e-3)
    arm = _link(_pose(adult, ShoulderL_x=-0.5), adult, "ShoulderL", "ElbowL")
    assert float(arm[0]) > 0
    # elbow flexion 150 about the forward axis, forward once the arm is in anatomical neutral
    # (shoulder y = +90 deg left / -90 deg right)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        e = f"Elbow{side}.z"
        bound = lo[e] if side == "L" else hi[e]
        pos = _pose(adult, **{f"Shoulder{side}_y": sign * math.pi / 2, f"Elbow{side}_z": bound})
        fore = _link(pos, adult, f"Elbow{side}", f"Wrist{side}")
        assert float(angle_between(fore, down)) == pytest.approx(150 * DEG, abs=1e-3)
        assert float(angle_between(fore, fwd)) < 61 * DEG  # in front of the body
    # spine: flexion 80 in total over its two joints (one shared angle set)
    trunk = _link(_pose(adult, spine_x=lo["spine.x"]), adult, "SpineUp", "Neck")
    assert float(angle_between(trunk, up)) == pytest.approx(80 * DEG, abs=0.2 * DEG)
    assert float(trunk[0]) > 0  # forward



def test_clavicle_bounds_are_the_published_sc_motions(adult):
    """Neumann's sternoclavicular ranges by FK: elevation 45, depression 10, protraction and
    retraction 30 deg, in the anatomical direction on each side."""
    lo = {n: float(v) for n, v in zip(adult.param_names, adult.lower, strict=True)}
    hi = {n: float(v) for n, v in zip(adult.param_names, adult.upper, strict=True)}
    for side, out in (("L", 1.0), ("R", -1.0)):
        z, y = f"Clavicle{side}.z", f"Clavicle{side}_y"
        up_, down_ = (hi[z], lo[z]) if side == "L" else (lo[z], hi[z])
        for value, deg, vertical in ((up_, 45, 1.0), (down_, 10, -1.0)):
            c = _link(_pose(adult, **{z.replace(".", "_"): value}), adult,
                      f"Clavicle{side}", f"Shoulder{side}")
            assert float(torch.atan2(c[2], out * c[1])) == pytest.approx(vertical * deg * DEG,
                                                                         abs=0.1 * DEG)
        for value in (lo[f"Clavicle{side}.y"], hi[f"Clavicle{side}.y"]):
            c = _link(_pose(adult, **{y: value}), adult, f"Clavicle{side}", f"Shoulder{side}")
            assert float(torch.atan2(c[0].abs(), out * c[1])) == pytest.approx(30 * DEG,
                                                                             abs=0.1 * DEG)


def test_shoulder_is_not_gimbal_locked_at_anatomical_neutral(adult):
    """Arm hanging, forearm forward (y = +-90 deg, elbow 90 deg): the three shoulder angles
    move the arm and forearm independently (the default xyz order loses one there)."""
    for side, sign in (("L", 1.0), ("R", -1.0)):
        names = [f"Shoulder{side}.{a}" for a in "xyz"]
        idx = [adult.param_names.index(n) for n in names]
        p0 = adult.rest_params((1,), dtype=F64).clone()
        p0[0, idx[1]] = sign * math.pi / 2
        p0[0, adult.param_names.index(f"Elbow{side}.z")] = -sign * math.pi / 2

        def links(q, p0=p0, idx=idx, side=side):
            p = p0.clone()
            p[0, idx] = q
            pos = adult(p).positions[0]
            return torch.cat([_link(pos, adult, f"Shoulder{side}", f"Elbow{side}"),
                              _link(pos, adult, f"Elbow{side}", f"Wrist{side}")])

        jac = torch.autograd.functional.jacobian(links, p0[0, idx])
        assert int(torch.linalg.matrix_rank(jac, atol=1e-6)) == 3, side


def lm_normal_equations(problem, params):
    """The LM's cost and normal equations at ``params (B, M, P)``."""
    with torch.no_grad():
        return LMSetup(problem).evaluate(params.reshape(-1, params.shape[-1]))


def _hyperextended(sk):
    """Keypoints of a pose whose right elbow is bent 0.3 rad the wrong way."""
    gt = sk.rest_params((1, 1), dtype=F64).clone()
    gt[..., sk.param_names.index("ShoulderR.z")] = -0.4
    gt[..., sk.param_names.index("ElbowR.z")] = -0.3
    names = list(load_keypoint_format("h36m17").keypoints)
    tg = sk.target_indices(names)
    pos = sk(gt).positions
    kp = torch.zeros(1, 1, 17, 3, dtype=F64)
    kp[:, :, tg[tg >= 0]] = pos[:, :, tg >= 0]
    return kp, tg


def test_soft_rom_goes_past_the_wall_and_reports_it(paper):
    kp, tg = _hyperextended(paper)
    e = paper.param_names.index("ElbowR.z")
    hard = build_problem(paper, kp, tg)
    ph = solve_lm(hard, max_iter=40).params
    assert float(ph[0, 0, e]) == pytest.approx(0.0, abs=1e-9)  # on the wall
    soft = build_problem(paper, kp, tg)
    soft = dataclasses.replace(soft, soft_rom=0.01)
    ps = solve_lm(soft, max_iter=40).params
    assert -0.3 - 1e-3 < float(ps[0, 0, e]) < -0.2  # most of the way to the data
    report = rom_report(ps, paper)
    assert report[0]["name"] == "ElbowR.z" and report[0]["frames_outside"] == 1.0
    assert report[0]["max_below"] == pytest.approx(-float(ps[0, 0, e]), abs=1e-6)
    assert report[0]["max_above"] == 0.0
    assert rom_report(ph, paper) == []
    stiff = build_problem(paper, kp, tg)
    stiff = dataclasses.replace(stiff, soft_rom=1e4)
    pk = solve_lm(stiff, max_iter=40).params
    assert -0.01 < float(pk[0, 0, e]) <= 0.0  # a stiff penalty acts as the wall
    wide = build_problem(paper, kp, tg)
    wide = dataclasses.replace(wide, soft_rom=0.01, soft_rom_margin=0.1)
    assert float(solve_lm(wide, max_iter=40).params[0, 0, e]) == pytest.approx(-0.1, abs=1e-9)


def test_soft_rom_in_objective_and_normal_equations(paper):
    kp, tg = _hyperextended(paper)
    prob = build_problem(paper, kp.expand(1, 3, 17, 3).contiguous(), tg)
    x = prob.init.clone()
    e = paper.param_names.index("ElbowR.z")
    x[..., e] = torch.tensor([-0.2, 0.1, 2.7], dtype=F64)  # below, inside, above (2.5)
    ex = rom_excess(x, paper)
    assert torch.allclose(ex[0, :, e], torch.tensor([-0.2, 0.0, 0.2], dtype=F64))
    base = lm_normal_equations(prob, x)
    l0 = problem_loss(prob, x)
    prob = dataclasses.replace(prob, soft_rom=2.0)
    soft = lm_normal_equations(prob, x)
    # no temporal term: three one-frame problems, each with the full weight
    assert torch.allclose(soft.cost - base.cost, 2.0 * ex[0, :, e] ** 2)
    g = (soft.gradient - base.gradient).reshape(3, -1)
    assert torch.allclose(g[:, e], 2.0 * ex[0, :, e])
    # one 3-frame problem: / M
    prob = dataclasses.replace(prob, temporal_weight=torch.tensor([0.1], dtype=F64))
    b2 = lm_normal_equations(prob, x)
    prob = dataclasses.replace(prob, soft_rom=0.0)
    assert float(b2.cost - lm_normal_equations(prob, x).cost) == pytest.approx(
        2.0 / 3 * 0.08, rel=1e-9)
    prob = dataclasses.replace(prob, soft_rom=2.0, temporal_weight=torch.tensor([0.0], dtype=F64))
    assert float(problem_loss(prob, x) - l0) == pytest.approx(2.0 * 0.08 / 3, rel=1e-9)
    assert float(prob.lower[e]) == pytest.approx(-math.pi / 4)
