"""Windows re-solved and spliced (kinepose_torch.ik.segments), the guard's robust reference."""

from __future__ import annotations

import math

import pytest
import torch

from kinepose_torch.eval.holdout_motion import holdout_clips
from kinepose_torch.ik.fidelity import guard_sequence_fit, local_floor, robust_reference
from kinepose_torch.ik.objective import frame_losses
from kinepose_torch.ik.options import LMOptions
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.segments import Window, grouped_windows, solve_windows, stretch_windows
from kinepose_torch.ik.solvers.lm import solve_lm
from kinepose_torch.keypoints.formats import load_keypoint_format


def _mask(t_n, *frames):
    m = torch.zeros(1, t_n, dtype=torch.bool)
    m[0, list(frames)] = True
    return m


def test_stretch_windows():
    assert stretch_windows(torch.zeros(2, 50, dtype=torch.bool)) == []
    (w,) = stretch_windows(_mask(100, 40, 41, 42), margin=5)
    assert (w.start, w.stop, w.core_start, w.core_stop) == (35, 48, 40, 43)
    two = stretch_windows(_mask(100, 10, 60), margin=5)  # far apart: two windows
    assert [(w.start, w.stop) for w in two] == [(5, 16), (55, 66)]
    assert len(stretch_windows(_mask(100, 10, 18), margin=5)) == 1  # touching: merged
    (whole,) = stretch_windows(_mask(30, 5, 25), margin=10)  # > half the clip: all of it
    assert (whole.start, whole.stop) == (0, 30)
    edge = stretch_windows(_mask(100, 0, 99), margin=3)
    assert [(w.start, w.stop) for w in edge] == [(0, 4), (96, 100)]


def test_grouped_windows_equal_widths_no_overlap():
    wins = [Window(0, 5, 16, 10, 11), Window(0, 20, 37, 25, 32), Window(1, 90, 100, 95, 100)]
    groups = grouped_windows(wins, 100, step=8)
    for width, ws in groups.items():
        assert width % 8 == 0 and all(w.stop - w.start == width for w in ws)
        assert all(0 <= w.start and w.stop <= 100 and w.start <= w.core_start
                   and w.core_stop <= w.stop for w in ws)
    flat = sorted((w for ws in groups.values() for w in ws), key=lambda w: (w.seq, w.start))
    for a, b in zip(flat, flat[1:], strict=False):
        assert a.seq != b.seq or a.stop <= b.start


@pytest.fixture(scope="module")
def clip(skeleton64):
    c = holdout_clips(skeleton64, 1, 60, torch.Generator().manual_seed(5))
    t = skeleton64.target_indices(list(load_keypoint_format("h36m17").keypoints))
    return build_problem(skeleton64, c.keypoints, t, temporal_weight=0.005), c.params


def _arm_off(sk, params, frames):
    wrong = params.clone()
    i = sk.param_names.index("ShoulderR.y")
    v, turn = params[0, frames, i], math.radians(100)
    wrong[0, frames, i] = torch.where(v - turn >= sk.lower[i], v - turn, v + turn)
    return sk.clamp_params(wrong)


def _solve(p):
    return solve_lm(p, LMOptions(robust=0, max_iter=30))


def test_solve_windows_splices_only_around_the_stretch(skeleton64, clip):
    pr, truth = clip
    wrong = _arm_off(skeleton64, truth, slice(28, 34))
    wins = stretch_windows(_mask(60, *range(28, 34)), margin=8)
    out, iters = solve_windows(pr, wrong, truth, wins, _solve)
    assert int(iters[0]) > 0
    assert torch.equal(out[0, :18], wrong[0, :18]) and torch.equal(out[0, 44:], wrong[0, 44:])
    loss = frame_losses(pr, out)[0]
    assert float(loss[28:34].max()) < math.radians(0.5) < float(frame_losses(pr, wrong)[0, 30])
    step = (out[0, 1:] - out[0, :-1]).abs().amax(-1)  # spliced without a jump
    assert float(step.max()) < float((truth[0, 1:] - truth[0, :-1]).abs().amax()) + 0.05


def test_guard_resolves_a_stretch_with_windows(skeleton64, clip):
    pr, truth = clip
    wrong = _arm_off(skeleton64, truth, slice(28, 36))
    out = guard_sequence_fit(pr, wrong, truth, [(pr, "frame")], _solve, margin=8)
    assert out.resolved.tolist() == [True] and out.local_minimum.tolist() == [False]
    assert float(out.excess.max()) < math.radians(1.0)
    assert torch.equal(out.params[0, :18], wrong[0, :18])  # far frames untouched


def test_robust_reference_repairs_stuck_frames(skeleton64, clip):
    pr, truth = clip
    ff = _arm_off(skeleton64, truth, slice(10, 13))  # a frame fit stuck on three frames
    before = frame_losses(pr, ff)
    assert float(before[0, 11]) > math.radians(5)
    assert float(local_floor(before)[0, 11]) < math.radians(0.5)  # they stand out
    noise = torch.zeros(1, dtype=truth.dtype)
    got, ref, iters = robust_reference(pr, ff, ff, noise, _solve)  # the sequence fit as stuck
    assert float(ref[0, 10:13].max()) < math.radians(0.5) and int(iters[0]) > 0
    assert torch.equal(got[0, 20:], ff[0, 20:]) and bool((ref <= before + 1e-12).all())
    same, ref2, it2 = robust_reference(pr, truth, truth, noise, _solve)
    assert same is truth and int(it2[0]) == 0  # nothing stands out: nothing solved
