"""Isolated far jumps of a temporal fit and the weights that keep those frames continuous.

Where the ROMs forbid the pose the keypoints show, the constrained optimum of a frame can
switch branch (an upper arm twisted 100 deg the other way round) while its links barely
move; a temporal term weakened there (fast motion nearby, a weight capped by the adaptive
rules) lets the sequence fit follow that switch. :func:`far_jump_steps` finds such steps in
a fit — a joint's global rotation turning more than ``rotation_deg`` while each of its
target links (the local loss vectors that start at it) turns less than ``link_deg``, the
criterion of :func:`kinepose_torch.eval.metrics.far_jumps` — and :func:`stiffen` raises the
temporal multipliers of that joint, its parent and its children around each of them, for
another solve; :func:`repair_far_jumps` runs up to :data:`REPAIR_ROUNDS` such rounds, only
where it finds a far jump, and keeps a sequence's new solution only where it has fewer far
jumps (``KinePose.fit`` in the adaptive sequence mode).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import torch

from ..core.rotations import angle_between, geodesic_angle
from ..core.skeleton import Skeleton
from .problem import IKProblem

__all__ = ["far_jump_steps", "stiffen", "repair_far_jumps", "STIFF_WINDOW", "STIFF_VALUE",
           "REPAIR_ROUNDS", "REPAIR_LM_SCHEDULE"]

#: Steps on each side of a far jump whose multipliers :func:`stiffen` raises, the value they
#: are raised to (the adaptive weights' cap), and how many detect-stiffen-solve rounds
#: ``KinePose.fit`` runs at most.
STIFF_WINDOW, STIFF_VALUE, REPAIR_ROUNDS = 2, 100.0, 3
#: LM schedule of a repair solve, which starts from the converged fit: 8 least-squares
#: iterations and robust rounds of 4 (the default 20 + 3 x 8 doubled the cost of a clip with
#: a far jump; on the 900-frame VideoPose3D clip this one gives 1.12 s instead of 1.50 s,
#: link error 3.560 deg instead of 3.557, 0 far jumps either way).
REPAIR_LM_SCHEDULE: dict = {"max_iter": 8, "robust_iter": 4}


def far_jump_steps(problem: IKProblem, params: torch.Tensor, rotation_deg: float = 90.0,
                   link_deg: float = 45.0) -> torch.Tensor:
    """``(B, M-1, J)`` bool: steps where a joint turns far while its target links do not.

    Args:
        problem: ``B`` problems of ``M`` frames (its local target directions and weights).
        params: ``(B, M, P)`` the fit.
        rotation_deg, link_deg: thresholds, degrees.
    Returns:
        True where joint ``j``'s global rotation turns more than ``rotation_deg`` from frame
        ``t`` to ``t+1`` while every local loss vector starting at ``j`` is observed in both
        frames and turns less than ``link_deg`` (joints without such a vector: False).
    """
    sk = problem.skeleton
    b, m = params.shape[:2]
    g = sk(params.reshape(b * m, -1)).global_rotations.reshape(b, m, sk.num_joints, 3, 3)
    turn = geodesic_angle(g[:, 1:], g[:, :-1])  # (B, M-1, J)
    u = problem.target_local.to(params)
    ok = torch.nan_to_num(problem.weight_local.to(params), nan=0.0) > 0
    move = angle_between(u[:, 1:], u[:, :-1])  # (B, M-1, L)
    calm_link = ok[:, 1:] & ok[:, :-1] & (move < math.radians(link_deg))
    pairs = problem.local_pairs.to(params.device)
    owner = pairs[:, 0][None, :] == torch.arange(sk.num_joints, device=params.device)[:, None]
    calm = ~((~calm_link)[..., None, :] & owner).any(-1) & owner.any(-1)  # (B, M-1, J)
    return calm & (turn > math.radians(rotation_deg))


def stiffen(weights: torch.Tensor, jumps: torch.Tensor, skeleton: Skeleton,
            window: int = STIFF_WINDOW, value: float = STIFF_VALUE) -> torch.Tensor:
    """Temporal multipliers raised to at least ``value`` around each far jump.

    Args:
        weights: ``(B, M-1, 3J)`` per-step, per-angle multipliers.
        jumps: ``(B, M-1, J)`` bool (:func:`far_jump_steps`).
        skeleton: The chain (a jump stiffens its joint, the parent and the children).
        window: steps on each side.
        value: the lowest multiplier there.
    Returns:
        A new ``(B, M-1, 3J)`` tensor.
    """
    out = weights.clone()
    n = weights.shape[1]
    kids: dict[int, list[int]] = {}
    for j, p in enumerate(skeleton.parents):
        kids.setdefault(p, []).append(j)
    for b, t, j in jumps.nonzero().tolist():
        lo, hi = max(0, t - window), min(n, t + window + 1)
        for k in [j, skeleton.parents[j], *kids.get(j, [])]:
            if k < 0:
                continue
            sl = out[b, lo:hi, 3 * k:3 * k + 3]
            out[b, lo:hi, 3 * k:3 * k + 3] = sl.clamp_min(value)
    return out


def repair_far_jumps(problem: IKProblem, params: torch.Tensor,
                     solve: Callable[[IKProblem], torch.Tensor],
                     rounds: int = REPAIR_ROUNDS) -> tuple[IKProblem, torch.Tensor]:
    """Detect far jumps, stiffen around them (cumulatively: a jump the stiffer term pushes
    to a neighbouring step is held there in the next round), solve again; per sequence, the
    solution with the fewest far jumps (the first on ties: no change without a gain).

    Args:
        problem: The temporal problem with its ``temporal_weights`` ``(B, M-1, 3J)``.
        params: ``(B, M, P)`` its solution.
        solve: Solves a problem (warm-started from its ``init``), returns ``(B, M, P)``.
        rounds: At most this many solves (only while some sequence has a far jump).
    Returns:
        The problem with the weights kept per sequence, and the parameters.
    Raises:
        ValueError: ``problem.temporal_weights`` is None.
    """
    tw = problem.angle_temporal_weights()
    jumps = far_jump_steps(problem, params)
    count = jumps.sum((-1, -2))
    best_p, best_tw, best_c = params, tw, count
    for _ in range(rounds):
        if not bool((best_c > 0).any()) or not bool(jumps.any()):
            break
        tw = stiffen(tw, jumps, problem.skeleton)  # accumulates: a jump pushed aside is
        trial = dataclasses.replace(problem, temporal_weights=tw, init=params)  # held too
        params = solve(trial)
        jumps = far_jump_steps(trial, params)
        count = jumps.sum((-1, -2))
        better = (count < best_c)[:, None, None]
        best_p = torch.where(better, params, best_p)
        best_tw = torch.where(better, tw, best_tw)
        best_c = torch.where(better[:, 0, 0], count, best_c)
    return dataclasses.replace(problem, temporal_weights=best_tw), best_p
