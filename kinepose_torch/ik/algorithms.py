"""The paper's algorithms over an :class:`~kinepose_torch.ik.problem.IKProblem`: the
warm-started frame loop (1b), the stitched patches (2) and the fidelity guard of a whole-
sequence fit. Each takes the problem and a ``run`` / ``solve`` callback (the fitter's: it
keeps the solver results for the tallies) and returns parameters ``(B, T, P)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import torch

from .fidelity import GuardOutcome, guard_sequence_fit
from .problem import IKProblem

__all__ = ["warm_started_frames", "stitched_patches", "guarded_sequence_fit"]


def warm_started_frames(full: IKProblem, start: Callable, run: Callable,
                        chain: bool = False) -> torch.Tensor:
    """Paper 1b: frames in order, each from its predecessor's solution (batched over B).

    Args:
        full: The clip's problem ``(B, T)``; its temporal term is not used.
        start: The first frame's start from a one-frame problem (``(B, 1, P)``).
        run: Solves a problem (``run(problem, split=T, warm_chain=T)`` for ``chain``).
        chain: In one call of the fused LM (``warm_chain``): the same answer.
    Returns:
        ``(B, T, P)``.
    """
    t_n = full.frames
    no_temporal = torch.zeros_like(full.temporal_weight)
    if chain:
        prob = full.as_frames()
        init = prob.init.reshape(full.batch, t_n, -1).clone()
        first = dataclasses.replace(full.window(0, 1), temporal_weight=no_temporal)
        init[:, 0] = start(first)[:, 0]
        prob = dataclasses.replace(prob, init=init.reshape(prob.init.shape))
        return run(prob, split=t_n, warm_chain=t_n).reshape(full.batch, t_n, -1)
    sols: list[torch.Tensor] = []
    for t in range(t_n):
        prob = dataclasses.replace(full.window(t, t + 1), temporal_weight=no_temporal)
        init = start(prob) if t == 0 else sols[-1].unsqueeze(1)
        sols.append(run(dataclasses.replace(prob, init=init))[:, 0])
    return torch.stack(sols, dim=1)


def stitched_patches(full: IKProblem, pre: torch.Tensor, lam: torch.Tensor, m: int,
                     run: Callable) -> torch.Tensor:
    """Paper 2: patches of ``m`` frames with the temporal term ``lam (B,)``, started from
    ``pre (B, T, P)``, each stitched to the previous patch's last frame (Fig. 5)."""
    t_n = full.frames
    sols: list[torch.Tensor] = []
    stitched = torch.ones(full.batch, dtype=torch.bool, device=pre.device)
    for s in range(0, t_n, m):
        prob = dataclasses.replace(full.window(s, min(s + m, t_n)), init=pre[:, s:s + m],
                                   temporal_weight=lam)
        if sols:
            prob = dataclasses.replace(prob, previous=sols[-1][:, -1], previous_mask=stitched)
        sols.append(run(prob))
    return torch.cat(sols, dim=1)


def guarded_sequence_fit(full: IKProblem, plain: IKProblem, lam: torch.Tensor,
                         lam_plain: torch.Tensor, params: torch.Tensor, frame_fit: Any,
                         solve: Callable) -> GuardOutcome:
    """The fidelity guard (:mod:`~kinepose_torch.ik.fidelity`) of a sequence fit: deviating
    sequences are solved again from the frame fit with the paper's uniform term (``plain``,
    ``lam_plain``), then with the fit's own term from there (adaptive weights); with the
    uniform term, from the frame fit."""
    own = dataclasses.replace(full, temporal_weight=lam)
    restarts: list[tuple[IKProblem, str | None]] = [(own, "frame")]
    if full.temporal_weights is not None:
        restarts = [(dataclasses.replace(plain, temporal_weight=lam_plain), "frame"),
                    (own, None)]
    return guard_sequence_fit(own, params, frame_fit, restarts, solve)
