"""Fidelity guard: a temporal fit must not end far from what each frame's data allow.

The frame-by-frame fit (the sequence fit's pre-fit) shows per frame how well the chain can
match the keypoints: ``L_frame`` of that fit is what the data allow. A temporal fit may end
above it by the smoothing it does on noise, but not by a whole limb: a sequence LM started
where a straight limb's twist is ambiguous can carry a wrong twist branch through the bent
phases too (an arm ~105 deg off in every frame of a clean clip, the solver's stopping test
unmet, nothing reported). This module measures the excess of the temporal fit's frame loss
over the frame fit's and decides which sequences deviate:

* ``excess[t] = max(0, L_fit[t] - L_frame_fit[t])`` (radians, per frame);
* a sequence deviates when its mean excess is above ``MEAN_FLOOR`` or a run of at least
  ``RUN_FRAMES`` frames has an excess above ``RUN_FLOOR``, each floor raised to ``NOISE_K``
  times the clip's median direction noise (:func:`.temporal_weights.direction_noise`), so
  the smoothing of noisy keypoints is not mistaken for a wrong branch.

:meth:`~kinepose_torch.ik.fitter.KinePose.fit` re-solves the deviating stretches (the
paper's uniform temporal term from the frame fit, then the default term from there) in
windows around them, spliced into the clip (:mod:`.segments`; a clip mostly deviating is
solved whole), and keeps, per sequence, the answer with the smallest mean excess; a sequence
that still deviates is reported: ``FitResult.local_minimum`` and the stop reason
``"local_minimum"``. The reference itself can be stuck (a frame LM stops in a local minimum
too): its frames that stand out from their neighbours are solved again from other starts
first (:func:`robust_reference`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from . import segments
from .gaps import nearest_frames
from .objective import frame_losses
from .problem import IKProblem
from .result import SolverResult
from .segments import solve_windows, stretch_windows
from .temporal_weights import direction_noise

__all__ = ["MEAN_FLOOR", "RUN_FLOOR", "RUN_FRAMES", "NOISE_K", "REFERENCE_HALF_WINDOW",
           "ROBUST_REFERENCE", "frame_loss_excess", "deviating", "deviating_frames",
           "longest_run", "clip_noise", "local_floor", "robust_reference", "GuardOutcome",
           "guard_sequence_fit"]

#: Mean excess (rad) above which a sequence deviates (1 deg; clean fits measure < 0.1 deg)
MEAN_FLOOR = math.radians(1.0)
#: Per-frame excess (rad) of a run of deviating frames (3 deg: one limb ~45 deg off)
RUN_FLOOR = math.radians(3.0)
#: Frames of such a run
RUN_FRAMES = 5
#: Floors raised to this multiple of the median direction noise of the clip
NOISE_K = 3.0
#: Half width (frames) of the neighbourhood a frame fit's stuck frame stands out from
REFERENCE_HALF_WINDOW = 15
#: Solve the frame fit's stuck frames again (:func:`robust_reference`); read at each call
ROBUST_REFERENCE = True


def frame_loss_excess(fit_loss: torch.Tensor, frame_fit_loss: torch.Tensor) -> torch.Tensor:
    """``(B, T)`` excess ``max(0, fit - frame fit)`` of the per-frame losses (radians)."""
    return (fit_loss - frame_fit_loss).clamp_min(0.0)


def longest_run(mask: torch.Tensor) -> torch.Tensor:
    """``(B,)`` long: the longest run of consecutive True frames of ``mask (B, T)``."""
    run = torch.zeros(mask.shape[0], dtype=torch.long, device=mask.device)
    best = run.clone()
    for t in range(mask.shape[1]):  # T steps of (B,) ops; T is a clip's frames
        run = torch.where(mask[:, t], run + 1, torch.zeros_like(run))
        best = torch.maximum(best, run)
    return best


def _floors(excess: torch.Tensor, noise: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(B,)`` mean and run floors (radians), raised by the clip's direction noise."""
    mean_floor = torch.full_like(excess[:, 0], MEAN_FLOOR)
    run_floor = torch.full_like(excess[:, 0], RUN_FLOOR)
    if noise is not None:
        n = torch.nan_to_num(noise.to(excess), nan=0.0)
        mean_floor = torch.maximum(mean_floor, NOISE_K * n)
        run_floor = torch.maximum(run_floor, 2 * NOISE_K * n)
    return mean_floor, run_floor


def deviating_frames(excess: torch.Tensor, noise: torch.Tensor | None = None) -> torch.Tensor:
    """``(B, T)`` bool: the frames that make a sequence deviate (:func:`deviating`): those
    above the run floor, and, where the mean excess is above its floor, those above it."""
    mean_floor, run_floor = _floors(excess, noise)
    by_mean = (excess.mean(-1) > mean_floor)[:, None] & (excess > mean_floor[:, None])
    return (excess > run_floor[:, None]) | by_mean


def deviating(excess: torch.Tensor, noise: torch.Tensor | None = None) -> torch.Tensor:
    """``(B,)`` bool: sequences whose temporal fit deviates from the frame fit.

    Args:
        excess: ``(B, T)`` :func:`frame_loss_excess` (radians).
        noise: optional ``(B,)`` direction noise of the keypoints (radians).
    """
    mean_floor, run_floor = _floors(excess, noise)
    runs = longest_run(excess > run_floor[:, None])
    return (excess.mean(-1) > mean_floor) | (runs >= min(RUN_FRAMES, excess.shape[1]))


def clip_noise(problem: IKProblem) -> torch.Tensor:
    """``(B,)`` median direction noise of the clip's loss vectors (radians)."""
    u = torch.cat([problem.target_local, problem.target_global], 2)
    w = torch.cat([problem.weight_local, problem.weight_global], 2)
    return direction_noise(u, w).median(-1).values


def local_floor(loss: torch.Tensor, half: int = REFERENCE_HALF_WINDOW) -> torch.Tensor:
    """``(B, T)`` lower quartile of ``loss (B, T)`` over the ``2 half + 1`` frames around each
    frame (edges repeated): the level a frame's loss stands out from."""
    t_n = loss.shape[-1]
    idx = (torch.arange(t_n, device=loss.device)[:, None]
           + torch.arange(-half, half + 1, device=loss.device)).clamp(0, t_n - 1)
    return loss[:, idx].quantile(0.25, dim=-1)


def robust_reference(problem: IKProblem, frame_fit: torch.Tensor, params: torch.Tensor,
                     noise: torch.Tensor, solve: Callable[[IKProblem], SolverResult]
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The frame fit as the guard's reference, with its stuck frames solved again.

    A frame-by-frame LM can stop in a local minimum too (on clean keypoints, frame losses of
    several degrees where an exact fit exists); compared with it, a sequence fit stuck on
    the same frames would look fine. Frames whose frame-fit loss stands out from the frames
    around them (:func:`local_floor`) by more than the run floor (:func:`deviating`'s,
    noise-raised) are solved again, as frames, from three other
    starts: the sequence fit's frame and the frame fit's nearest frames before and after that do not
    stand out. Per frame the
    lowest loss is kept.

    Args:
        problem: ``k`` sequences of ``T`` frames (only its frame terms are used).
        frame_fit: ``(k, T, P)`` the frame-by-frame fit.
        params: ``(k, T, P)`` the sequence fit.
        noise: ``(k,)`` :func:`clip_noise`.
        solve: The solver (problem -> result).
    Returns:
        ``(k, T, P)`` the reference, its ``(k, T)`` frame losses (radians) and ``(k,)`` long
        solver iterations spent.
    """
    ref = frame_losses(problem, frame_fit)
    iters = torch.zeros(ref.shape[0], dtype=torch.long, device=ref.device)
    _, run_floor = _floors(ref, noise)
    stuck = ref > local_floor(ref) + run_floor[:, None]
    b, t = stuck.nonzero().unbind(1)
    n, t_n = b.numel(), ref.shape[1]
    if n == 0:
        return frame_fit, ref, iters
    before, after = nearest_frames(~stuck)
    starts = torch.cat([params[b, t], frame_fit[b, before[b, t].clamp_min(0)],
                        frame_fit[b, after[b, t].clamp_max(t_n - 1)]])
    frames = problem.as_frames().select((b * t_n + t).repeat(3))
    out = solve(dataclasses.replace(frames, init=starts[:, None]))
    loss = frame_losses(frames, out.params)[:, 0].reshape(3, n)
    best = loss.argmin(0)
    rows = torch.arange(n, device=ref.device)
    cand = out.params[:, 0].reshape(3, n, -1)[best, rows]
    better = loss[best, rows] < ref[b, t]
    frame_fit, ref = frame_fit.clone(), ref.clone()
    frame_fit[b[better], t[better]] = cand[better]
    ref[b[better], t[better]] = loss[best, rows][better]
    iters.index_add_(0, b.repeat(3), out.iterations.to(torch.long))
    return frame_fit, ref, iters


@dataclass(frozen=True)
class GuardOutcome:
    """What :func:`guard_sequence_fit` returns.

    Attributes:
        params: ``(B, T, P)`` the kept answer per sequence.
        excess: ``(B, T)`` its :func:`frame_loss_excess` (radians).
        local_minimum: ``(B,)`` bool, still deviating after the re-solves.
        resolved: ``(B,)`` bool, sequences that were re-solved.
        iterations: ``(B,)`` long, solver iterations of the re-solves.
    """

    params: torch.Tensor
    excess: torch.Tensor
    local_minimum: torch.Tensor
    resolved: torch.Tensor
    iterations: torch.Tensor


def guard_sequence_fit(problem: IKProblem, params: torch.Tensor,
                       frame_fit: torch.Tensor | Callable[[torch.Tensor], torch.Tensor],
                       restarts: list[tuple[IKProblem, str | None]],
                       solve: Callable[[IKProblem], SolverResult],
                       margin: int | None = None) -> GuardOutcome:
    """Compare a sequence fit with the frame fit; re-solve where the sequences deviate.

    A sequence whose own frame losses pass :func:`deviating` cannot deviate from any frame
    fit (the excess is at most the frame loss), so a frame fit is only needed, and only run
    where ``frame_fit`` is a callable, for the others. The frame fit's own stuck frames are
    solved again first (:func:`robust_reference`). Only windows around the deviating frames
    (:func:`deviating_frames`, ``margin`` frames each side) are re-solved and spliced into
    the clip (:func:`~kinepose_torch.ik.segments.solve_windows`); windows covering more than
    half a clip make it a whole-clip re-solve.

    Args:
        problem: ``B`` sequences, the fit's final problem (its temporal weight set).
        params: ``(B, T, P)`` the sequence fit.
        frame_fit: ``(B, T, P)`` the frame-by-frame fit (what the data allow per frame), or
            ``index (k,) -> (k, T, P)`` computing it for some sequences.
        restarts: ``(problem', start)`` pairs of ``B`` sequences each, tried in order on the
            deviating ones: ``problem'`` (with its temporal weight) solved from ``start``:
            ``"frame"`` the frame fit, ``None`` the answer of the previous restart.
        solve: The solver (problem -> result).
        margin: Frames of each window around the deviating frames (``None``:
            :data:`.segments.MARGIN`, read at the call).
    Returns:
        :class:`GuardOutcome`; per deviating sequence the last of the restarts' answers
        that no longer deviates, else the one with the smallest mean excess (the original
        fit included). ``excess`` is the frame loss itself where no frame fit ran (an upper
        bound of the excess).
    """
    with torch.no_grad():
        noise = clip_noise(problem)
        own = frame_losses(problem, params)
        iters = torch.zeros(params.shape[0], dtype=torch.long, device=params.device)
        maybe = deviating(own, noise)
        excess = own.clone()
        if not bool(maybe.any()):
            return GuardOutcome(params, excess, maybe, maybe.clone(), iters)
        idx = maybe.nonzero().squeeze(1)
        ff = frame_fit(idx) if callable(frame_fit) else frame_fit[idx]
        sub = problem.select(idx)
        if ROBUST_REFERENCE:
            ff, ref, it = robust_reference(sub, ff, params[idx], noise[idx], solve)
            iters[idx] += it
        else:
            ref = frame_losses(sub, ff)
        excess[idx] = frame_loss_excess(own[idx], ref)
        bad = torch.zeros_like(maybe)
        bad[idx] = deviating(excess[idx], noise[idx])
        if not bool(bad.any()):
            return GuardOutcome(params, excess, bad, bad.clone(), iters)
        keep = bad[idx]
        idx, ff, ref = idx[keep], ff[keep], ref[keep]
        sub = problem.select(idx)
        windows = stretch_windows(deviating_frames(excess[idx], noise[idx]),
                                  segments.MARGIN if margin is None else margin)
        base = params[idx]
        cands, prev = [base], ff
        for prob, begin in restarts:
            prev, it = solve_windows(prob.select(idx), base, ff if begin == "frame" else prev,
                                     windows, solve)
            iters[idx] += it
            cands.append(prev)
        ex = torch.stack([frame_loss_excess(frame_losses(sub, c), ref) for c in cands])
        dev = torch.stack([deviating(e, noise[idx]) for e in ex])  # (C, k)
        pick = ex.mean(-1).argmin(0)
        for c in range(len(cands)):  # the last restart that does not deviate wins
            pick = torch.where(~dev[c], c, pick)
        rows = torch.arange(idx.numel(), device=idx.device)
        params = params.clone()
        params[idx] = torch.stack(cands)[pick, rows]
        excess[idx] = ex[pick, rows]
        stuck = torch.zeros_like(bad)
        stuck[idx] = dev[pick, rows]
        return GuardOutcome(params, excess, stuck, bad, iters)
