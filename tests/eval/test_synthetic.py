"""Tests for the paper-protocol synthetic generator (kinepose_torch.eval.synthetic)."""

from __future__ import annotations

import math

import pytest
import torch

from kinepose_torch.core.rotations import rotvec_to_rotmat
from kinepose_torch.eval.synthetic import (
    SPEEDS,
    ablation_sequences,
    extended_phase_mask,
    generate_sequences,
    hinge_params,
    keypoints_from_fk,
    paper_sequences,
)


@pytest.fixture(scope="module")
def paper(skeleton64):
    return paper_sequences(skeleton64, torch.Generator().manual_seed(0))


def test_shapes_and_labels(paper, skeleton64):
    s = paper
    assert len(s) == 24 and s.frames == 30
    assert s.keypoints.shape == (24, 30, 17, 3)
    assert s.gt_params.shape == (24, 30, skeleton64.num_params)
    assert s.gt_global_rotations.shape == (24, 30, 19, 3, 3)
    assert s.gt_local_rotations.shape == (24, 30, 19, 3, 3)
    assert s.extended_mask.shape == (24, 30)
    for sp in "abc":
        assert len(s.indices(sp, "bent")) == 4 and len(s.indices(sp, "extended")) == 4
    # twins pair a bent and an extended sequence of the same speed
    for i in range(24):
        j = int(s.twin[i])
        assert int(s.twin[j]) == i and s.kind[i] != s.kind[j] and s.speed[i] == s.speed[j]


def test_determinism_and_streams(skeleton64, paper):
    again = paper_sequences(skeleton64, torch.Generator().manual_seed(0))
    assert torch.equal(again.keypoints, paper.keypoints)
    other = paper_sequences(skeleton64, torch.Generator().manual_seed(1))
    assert not torch.allclose(other.keypoints, paper.keypoints)
    abl = ablation_sequences(skeleton64, torch.Generator().manual_seed(0))
    assert len(abl) == 12 and abl.indices("a", "bent") == [0, 1]
    assert not torch.allclose(abl.gt_params, paper.gt_params[:12])


def test_inside_rom_and_bent(paper, skeleton64):
    p, lo, hi = paper.gt_params, skeleton64.lower, skeleton64.upper
    assert bool(((p >= lo) & (p <= hi)).all())
    hinges = hinge_params(skeleton64)
    assert len(hinges) == 4  # knees and elbows
    bent = paper.gt_params[paper.indices(kind="bent")][..., hinges]
    assert float(bent.abs().min()) >= 0.3 - 1e-12


def test_max_step_equals_speed_limit(paper, skeleton64):
    cardan = torch.isfinite(skeleton64.lower)
    hinges = hinge_params(skeleton64)
    for i in range(len(paper)):
        lim = SPEEDS[paper.speed[i]]
        d = (paper.gt_params[i, 1:] - paper.gt_params[i, :-1]).abs()
        if paper.kind[i] == "extended":  # hinge switches are prescribed jumps
            d[:, hinges] = 0
        measured = float(d[:, cardan].max())
        assert abs(measured - lim) < 1e-6
        assert abs(float(paper.max_step[i]) - lim) < 1e-6


def test_extended_twin(paper, skeleton64):
    mask = extended_phase_mask(30)
    assert mask.int().tolist() == [1] * 3 + [0] * 9 + [1] * 6 + [0] * 9 + [1] * 3
    hinges = hinge_params(skeleton64)
    others = [p for p in range(skeleton64.num_params) if p not in hinges]
    for i in paper.indices(kind="extended"):
        j = int(paper.twin[i])
        a, b = paper.gt_params[i], paper.gt_params[j]
        assert torch.equal(a[:, others], b[:, others])
        assert torch.equal(a[~mask][:, hinges], b[~mask][:, hinges])
        assert bool((a[mask][:, hinges] == 0).all())
        assert torch.equal(paper.extended_mask[i], mask)
        assert not bool(paper.extended_mask[j].any())


def test_keypoints_are_fk_of_gt(paper, skeleton64):
    fk = skeleton64(paper.gt_params)
    kp = keypoints_from_fk(skeleton64, fk.global_rotations, fk.positions, paper.keypoint_names)
    torch.testing.assert_close(kp, paper.keypoints)
    torch.testing.assert_close(fk.global_rotations, paper.gt_global_rotations)
    hip = paper.keypoint_names.index("Hip")
    head = paper.keypoint_names.index("Head")
    assert torch.equal(paper.keypoints[..., hip, :], fk.positions[..., 0, :])
    torch.testing.assert_close(paper.keypoints[..., head, :],
                               fk.positions[..., skeleton64.index("Head"), :])
    nose = paper.keypoints[..., paper.keypoint_names.index("Nose"), :]
    assert bool(torch.isfinite(nose).all())
    # the nose is carried rigidly by the neck: fixed distance from it
    d = (nose - fk.positions[..., skeleton64.index("Neck"), :]).norm(dim=-1)
    torch.testing.assert_close(d, torch.full_like(d, float(d[0, 0])))


def test_root_varies_and_is_continuous(paper):
    rv = paper.gt_params[..., :3]
    rot = rotvec_to_rotmat(rv)
    torch.testing.assert_close(rot, paper.gt_global_rotations[..., 0, :, :])
    assert float((rv[:, 1:] - rv[:, :-1]).norm(dim=-1).max()) < 0.2  # no wrap jumps
    heading = torch.atan2(rot[:, 0, 1, 0], rot[:, 0, 0, 0])
    assert float(heading.std()) > 0.5


def test_realism_knobs_and_dtype(skeleton64):
    g = torch.Generator().manual_seed(3)
    clean = generate_sequences(skeleton64, ("b",), 1, 10, generator=g)
    g = torch.Generator().manual_seed(3)
    noisy = generate_sequences(skeleton64, ("b",), 1, 10, generator=g, noise_std=0.01,
                               limb_jitter=0.05, scale=1000.0, dtype=torch.float32)
    assert noisy.keypoints.dtype == torch.float32
    torch.testing.assert_close(noisy.gt_params, clean.gt_params.float())
    diff = noisy.keypoints.double() / 1000.0 - clean.keypoints
    assert 1e-3 < float(diff.abs().mean()) < 0.1
    g = torch.Generator().manual_seed(3)
    ranged = generate_sequences(skeleton64, ("b",), 2, 10, generator=g, scale=(0.5, 2.0))
    ratio = ranged.keypoints[..., 3, :].norm(dim=-1) / ranged.gt_positions[..., 3, :].norm(dim=-1)
    assert float(ratio.std(dim=1).max()) < 1e-9 and float(ratio[:, 0].std()) > 0


def test_longer_sequences_and_errors(skeleton64):
    s = generate_sequences(skeleton64, ("c",), 1, 300, extended=False,
                           generator=torch.Generator().manual_seed(0))
    assert s.keypoints.shape[:2] == (1, 300)
    assert abs(float(s.max_step[0]) - math.pi / 70) < 1e-6
    assert int(extended_phase_mask(60).sum()) == 24
    with pytest.raises(ValueError, match="speeds"):
        generate_sequences(skeleton64, ("d",))
    with pytest.raises(ValueError, match="frames"):
        generate_sequences(skeleton64, frames=1)
