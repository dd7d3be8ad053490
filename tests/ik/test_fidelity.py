"""Fidelity guard (kinepose_torch.ik.fidelity): no silent local minimum."""

import dataclasses
import math

import pytest
import torch

from kinepose_torch import KinePose
from kinepose_torch.eval.holdout_motion import holdout_clips
from kinepose_torch.ik.fidelity import (
    deviating,
    frame_loss_excess,
    guard_sequence_fit,
    longest_run,
)
from kinepose_torch.ik.objective import frame_losses
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.result import StopReason
from kinepose_torch.ik.solvers.lm import solve_lm
from kinepose_torch.keypoints.formats import load_keypoint_format


@pytest.fixture(scope="module")
def sk(skeleton64):
    return skeleton64  # the shared float64 paper chain of tests/conftest.py


@pytest.fixture(scope="module")
def clip(sk):
    return holdout_clips(sk, 2, 24, torch.Generator().manual_seed(3))


def _problem(sk, clip):
    t = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
    return build_problem(sk, clip.keypoints, t, temporal_weight=0.005)


def _arm_off(sk, params):
    """Clip 0's right shoulder turned ~105 deg in every frame (a wrong branch)."""
    wrong = params.clone()
    i = sk.param_names.index("ShoulderR.y")
    v, turn = params[0, :, i], math.radians(105)
    wrong[0, :, i] = torch.where(v - turn >= sk.lower[i], v - turn, v + turn)
    return sk.clamp_params(wrong)


def test_runs_and_thresholds():
    mask = torch.tensor([[0, 1, 1, 0, 1, 1, 1], [0, 0, 0, 0, 0, 0, 0]], dtype=torch.bool)
    assert longest_run(mask).tolist() == [3, 0]
    ex = torch.zeros(3, 30, dtype=torch.float64)
    ex[0] = math.radians(1.5)  # mean above 1 deg
    ex[1, 10:16] = math.radians(4.0)  # a 6-frame run above 3 deg
    ex[2, 10:13] = math.radians(4.0)  # 3 frames only: not a run
    assert deviating(ex).tolist() == [True, True, False]
    # noisy keypoints raise the floors
    assert not bool(deviating(ex, torch.full((3,), math.radians(1.0), dtype=ex.dtype)).any())
    fit = torch.tensor([[0.1, 0.5]])
    assert frame_loss_excess(fit, torch.tensor([[0.25, 0.25]])).tolist() == [[0.0, 0.25]]


def test_wrong_branch_is_resolved_or_reported(sk, clip):
    pr = _problem(sk, clip)
    truth = clip.params
    wrong = _arm_off(sk, truth)
    excess = frame_loss_excess(frame_losses(pr, wrong), frame_losses(pr, truth))
    assert deviating(excess).tolist() == [True, False]

    def solve(p):
        return solve_lm(p, robust=0, max_iter=30)

    # re-solved from the frame fit (here: the truth, an exact frame fit) -> fixed
    out = guard_sequence_fit(pr, wrong, truth, [(pr, "frame")], solve)
    assert out.resolved.tolist() == [True, False]
    assert out.local_minimum.tolist() == [False, False]
    assert float(out.excess[0].mean()) < math.radians(0.5) < float(excess[0].mean())  # 0.2
    # a restart that cannot leave the wrong branch: reported, never silent
    stay = guard_sequence_fit(pr, wrong, lambda i: truth[i], [(pr, "frame")],
                              lambda p: solve_lm(dataclasses.replace(p, init=_arm_off(
                                  sk, p.init)), max_iter=0, robust=0))
    assert stay.local_minimum.tolist() == [True, False]
    assert float(stay.excess[0].mean()) > math.radians(1.0)


def test_fit_reports_fidelity(sk, clip):
    model = KinePose(sk)
    res = model.fit(clip.keypoints)
    assert res.local_minimum is not None and res.local_minimum.shape == (2,)
    assert res.frame_fit_excess.shape == (2, 24)
    assert not bool(res.local_minimum.any())
    assert "local_minimum" not in res.stop_reason
    assert StopReason.LOCAL_MINIMUM.label == "local_minimum"
    one = res.sequence(1)
    assert one.local_minimum.shape == () and one.frame_fit_excess.shape == (24,)
    frame = model.fit(clip.keypoints, mode="frame")
    assert frame.local_minimum is None
