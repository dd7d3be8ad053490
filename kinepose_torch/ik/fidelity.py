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

:meth:`~kinepose_torch.ik.fitter.KinePose.fit` re-solves the deviating sequences (the
paper's uniform temporal term from the frame fit, then the default term from there) and
keeps, per sequence, the answer with the smallest mean excess; a sequence that still
deviates is reported: ``FitResult.local_minimum`` and the stop reason ``"local_minimum"``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from .objective import frame_losses
from .problem import IKProblem
from .result import SolverResult
from .temporal_weights import direction_noise

__all__ = ["MEAN_FLOOR", "RUN_FLOOR", "RUN_FRAMES", "NOISE_K", "frame_loss_excess",
           "deviating", "longest_run", "clip_noise", "GuardOutcome", "guard_sequence_fit"]

#: Mean excess (rad) above which a sequence deviates (1 deg; clean fits measure < 0.1 deg)
MEAN_FLOOR = math.radians(1.0)
#: Per-frame excess (rad) of a run of deviating frames (3 deg: one limb ~45 deg off)
RUN_FLOOR = math.radians(3.0)
#: Frames of such a run
RUN_FRAMES = 5
#: Floors raised to this multiple of the median direction noise of the clip
NOISE_K = 3.0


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


def deviating(excess: torch.Tensor, noise: torch.Tensor | None = None) -> torch.Tensor:
    """``(B,)`` bool: sequences whose temporal fit deviates from the frame fit.

    Args:
        excess: ``(B, T)`` :func:`frame_loss_excess` (radians).
        noise: optional ``(B,)`` direction noise of the keypoints (radians).
    """
    mean_floor = torch.full_like(excess[:, 0], MEAN_FLOOR)
    run_floor = torch.full_like(excess[:, 0], RUN_FLOOR)
    if noise is not None:
        n = torch.nan_to_num(noise.to(excess), nan=0.0)
        mean_floor = torch.maximum(mean_floor, NOISE_K * n)
        run_floor = torch.maximum(run_floor, 2 * NOISE_K * n)
    runs = longest_run(excess > run_floor[:, None])
    return (excess.mean(-1) > mean_floor) | (runs >= min(RUN_FRAMES, excess.shape[1]))


def clip_noise(problem: IKProblem) -> torch.Tensor:
    """``(B,)`` median direction noise of the clip's loss vectors (radians)."""
    u = torch.cat([problem.target_local, problem.target_global], 2)
    w = torch.cat([problem.weight_local, problem.weight_global], 2)
    return direction_noise(u, w).median(-1).values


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
                       solve: Callable[[IKProblem], SolverResult]) -> GuardOutcome:
    """Compare a sequence fit with the frame fit; re-solve the sequences that deviate.

    A sequence whose own frame losses pass :func:`deviating` cannot deviate from any frame
    fit (the excess is at most the frame loss), so a frame fit is only needed, and only run
    where ``frame_fit`` is a callable, for the others.

    Args:
        problem: ``B`` sequences, the fit's final problem (its temporal weight set).
        params: ``(B, T, P)`` the sequence fit.
        frame_fit: ``(B, T, P)`` the frame-by-frame fit (what the data allow per frame), or
            ``index (k,) -> (k, T, P)`` computing it for some sequences.
        restarts: ``(problem', start)`` pairs of ``B`` sequences each, tried in order on the
            deviating ones: ``problem'`` (with its temporal weight) solved from ``start``:
            ``"frame"`` the frame fit, ``None`` the answer of the previous restart.
        solve: The solver (problem -> result).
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
        ref = frame_losses(sub, ff)
        excess[idx] = frame_loss_excess(own[idx], ref)
        bad = torch.zeros_like(maybe)
        bad[idx] = deviating(excess[idx], noise[idx])
        if not bool(bad.any()):
            return GuardOutcome(params, excess, bad, bad.clone(), iters)
        keep = bad[idx]
        idx, ff, ref = idx[keep], ff[keep], ref[keep]
        sub = problem.select(idx)
        cands, prev = [params[idx]], ff
        for prob, begin in restarts:
            out = solve(dataclasses.replace(prob.select(idx), init=ff if begin == "frame"
                                            else prev))
            iters[idx] += out.iterations
            prev = out.params
            cands.append(out.params)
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
