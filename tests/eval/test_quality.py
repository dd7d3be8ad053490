"""FitResult.quality: link errors per frame and link, ROM summary, jitter, repairs, warnings."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from kinepose_torch import KinePose
from kinepose_torch.eval.jitter import accel_error, mean_jitter, second_difference
from kinepose_torch.eval.quality import FitQuality, QualityThresholds, evaluate_fit
from kinepose_torch.eval.quality_report import (
    quality_dict,
    quality_lines,
    quality_row,
    quality_table,
)
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.eval.synthetic_keypoints import keypoints_from_fk
from kinepose_torch.ik.fast_eval import forward_nograd


@pytest.fixture(scope="module")
def sk(skeleton64):
    return skeleton64  # the shared float64 paper chain of tests/conftest.py


@pytest.fixture(scope="module")
def data(sk):
    return generate_sequences(sk, ("b",), 2, 24, False, seed=3, noise_std=0.005)


@pytest.fixture(scope="module")
def fitted(sk, data):
    return KinePose(sk).fit(data.keypoints, keypoint_format=list(data.keypoint_names),
                            mode="frame")


def test_jitter_of_known_motion():
    t = torch.arange(10, dtype=torch.float64)
    x = torch.zeros(10, 2, 3, dtype=torch.float64)
    x[:, 0, 0] = 0.5 * 3.0 * t ** 2  # constant acceleration 3 per frame^2
    assert second_difference(x).shape == (8, 2, 3)
    assert mean_jitter(x) == pytest.approx(1.5)  # joint 0: 3, joint 1: 0
    assert mean_jitter(x[:, :, 0], vector=False) == pytest.approx(1.5)
    assert accel_error(x, x) == 0.0
    assert accel_error(x, torch.zeros_like(x)) == pytest.approx(1.5)
    assert math.isnan(mean_jitter(x[:2]))
    with pytest.raises(ValueError, match="pred"):
        accel_error(x, x[:5])


def test_report_shapes_and_figures(fitted, data, sk):
    batch = fitted.quality
    assert isinstance(batch, tuple) and len(batch) == 2
    q = batch[0]
    assert isinstance(q, FitQuality) and q.frames == 24 and q.num_keypoints == 17
    assert q.link_error_deg.shape == (24, len(q.link_names)) == (24, sk.local_pairs.shape[0])
    assert q.link_names[0] == "Pelvis->HipR"
    assert 0 < q.mean_link_error_deg < 10
    assert q.worst_frames[0][1] == pytest.approx(float(q.frame_error_deg.max()))
    assert len(q.worst_frames) == 5 and len(q.worst_links) == 5
    assert set(q.rom_bound_fraction) >= {"KneeL", "ElbowR"}
    assert all(0 <= v <= 1 for v in q.rom_bound_fraction.values())
    assert all(v < 0.2 for v in q.bone_length_cv.values())  # rigid chain + 5 mm noise
    assert q.input_jitter_mm > 0 and q.output_jitter_mm > 0 and q.output_jitter_deg > 0
    assert q.outliers == 0 and q.frames_bridged == 0 and q.accel_error_mm is None
    # ground truth: SmoothNet's accel error, in mm/frame^2 (skeleton in metres)
    one = fitted.sequence(0)
    gq = evaluate_fit(one, fps=30.0, ground_truth=data.gt_positions[0])
    assert gq.accel_error_mm is not None and gq.accel_error_mm > 0
    assert gq.per_second(2.0) == pytest.approx(1800.0)
    assert "30 fps" in "\n".join(quality_lines(gq))


def test_rom_summary_names_the_joint_that_binds(sk, data):
    """Keypoints whose left knee bends the wrong way: the fit holds KneeL on its bound in
    every frame, and the report warns naming it."""
    params = data.gt_params[0].clone()
    p = next(i for i, n in enumerate(sk.param_names) if n.startswith("KneeL"))
    lo, hi = float(sk.lower[p]), float(sk.upper[p])
    params[:, p] = lo - 0.6 if abs(lo) < abs(hi) else hi + 0.6  # past the straight-knee wall
    out = forward_nograd(sk, params[None])
    g, pos = out.global_rotations[0], out.positions[0]
    kp = keypoints_from_fk(sk, g, pos, data.keypoint_names)
    res = KinePose(sk).fit(kp, keypoint_format=list(data.keypoint_names), mode="frame")
    q = res.quality
    assert q.rom_bound_fraction["KneeL"] > 0.9
    rom = [w for w in q.warnings if w.code == "rom_bound"]
    assert rom and "KneeL" in rom[0].message
    lenient = evaluate_fit(res, thresholds=QualityThresholds(rom_bound_fraction=1.0))
    assert not [w for w in lenient.warnings if w.code == "rom_bound"]


def test_outliers_bridged_and_far_jumps_reported(sk, data):
    kp = data.keypoints[0].clone()
    kp[10, 13] += torch.tensor([50.0, 0.0, 0.0], dtype=kp.dtype)  # LWrist, 50 m off
    kp[15:18] = float("nan")  # three frames without any detection
    res = KinePose(sk).fit(kp, keypoint_format=list(data.keypoint_names))
    q = res.quality
    assert q.outliers == 1 and q.outlier_keypoints == {"LWrist": 1}
    assert q.frames_bridged == 3 and q.joints_bridged_fraction > 0
    assert q.far_jumps == 0
    assert bool(res.outliers[10, 13]) and int(res.outliers.sum()) == 1


def test_warnings_thresholds_and_json(fitted):
    one = fitted.sequence(1)
    strict = QualityThresholds(mean_link_error_deg=0.0, worst_frame_deg=0.0)
    q = evaluate_fit(one, thresholds=strict)
    codes = [w.code for w in q.warnings]
    assert "link_error" in codes and "worst_frame" in codes and not q.ok
    d = quality_dict(q)
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text)["frames"] == 24 and len(d["frame_error_deg"]) == 24
    assert d["thresholds"]["mean_link_error_deg"] == 0.0
    table = quality_table([quality_row("a.npy", q)])
    assert table.count("\n") == 3 and "link_error" in table
    with pytest.raises(ValueError, match="rom_bound_fraction"):
        QualityThresholds(rom_bound_fraction=-1)
    with pytest.raises(ValueError, match="one sequence"):
        evaluate_fit(fitted)
    assert dataclasses.replace(strict, top_k=2).top_k == 2


def test_subject_height_warns_naming_the_units(sk, fitted):
    big = sk.config
    joints = tuple(dataclasses.replace(j, position=tuple(10 * np.asarray(j.position)))
                   for j in big.joints)
    from kinepose_torch.core.skeleton import Skeleton

    giant = Skeleton(dataclasses.replace(big, joints=joints), dtype=torch.float64)
    res = dataclasses.replace(fitted.sequence(0), skeleton=giant)
    q = evaluate_fit(res, assumed_units="normalized units of format cmu_bvh")
    w = [w for w in q.warnings if w.code == "subject_height"]
    assert q.subject_height_m > 10 and w and "cmu_bvh" in w[0].message
    ok = evaluate_fit(fitted.sequence(0), assumed_units="m")
    assert 1.0 < ok.subject_height_m < 2.3
    assert not [w for w in ok.warnings if w.code == "subject_height"]


def test_local_minimum_verdict_warns(fitted):
    one = fitted.sequence(0)
    excess = torch.zeros(one.num_frames, dtype=torch.float64)
    excess[5:9] = math.radians(12.0)
    stuck = dataclasses.replace(one, local_minimum=torch.tensor(True), frame_fit_excess=excess)
    w = [w for w in evaluate_fit(stuck).warnings if w.code == "stuck"]
    assert w and "4 frames end > 3 deg above the frame-by-frame fit, at most 12 deg" in \
        w[0].message
    assert not [w for w in evaluate_fit(one).warnings if w.code == "stuck"]
