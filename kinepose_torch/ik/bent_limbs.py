"""A temporal fit must not hold a bent limb back: find such limb-frames and release them.

Where the keypoints bend a limb clearly (upper arm and forearm, thigh and shank more than
~30 degrees apart), they fix the limb's whole orientation in every frame, twist included: a
frame-by-frame fit follows them to within its noise. A temporal term that smooths such a
limb in a fast swing (a punch, a slash, a dance turn) pulls it behind the keypoints by tens
of degrees (measured on real motion-capture clips, ``experiments/bandai_fast.py``). After a
sequence fit with adaptive temporal weights, :func:`release_bent_limbs`:

1. screens every limb-frame (:func:`held_limbs`): the limb is bent in the targets and one
   of its two links ends further from its target direction than :data:`RELEASE_DEG`, also
   on average over the 3 frames around it, where that average must also exceed
   :data:`NOISE_SIGMAS` times its noise: a lag persists over frames, while a smoothed fit
   of noisy keypoints ends a few noise widths from them in a different direction every
   frame (that is the smoothing, not a lag). The frame fit is not needed: an error of at
   most 10 deg cannot be 10 deg beyond anything, so on clean keypoints the screen catches
   every limb-frame that could break the rule "no bent limb more than 10 deg beyond the
   frame fit" (and a few that a ROM keeps away from the keypoints in the frame fit too,
   released to no loss);
2. lowers the temporal multipliers of the limb's two joints (shoulder and elbow, hip and
   knee) on the steps into and out of those frames to :data:`RELEASE_WEIGHT`, widening the
   window by one step each further round (:func:`release`);
3. solves again from the fit, up to :data:`RELEASE_ROUNDS` times while some limb-frame is
   still held and the last round freed some; per sequence the result with fewer held
   limb-frames is kept. (The far-jump
   repair, :mod:`~kinepose_torch.ik.continuity`, runs after it.)

A sequence with no held limb-frame costs one FK and one screen.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import torch

from ..core.rotations import angle_between
from ..core.skeleton import Skeleton
from .problem import IKProblem
from .temporal_weights import direction_noise

__all__ = ["limb_vectors", "held_limbs", "release", "release_bent_limbs", "BENT_DEG",
           "RELEASE_DEG", "NOISE_SIGMAS", "RELEASE_WEIGHT", "RELEASE_ROUNDS"]

#: A limb is bent where its target links are more than this apart, degrees.
BENT_DEG = 30.0
#: A bent limb's link further than this from its target direction (degrees) and than
#: ``NOISE_SIGMAS`` times its direction noise is held back.
RELEASE_DEG, NOISE_SIGMAS = 10.0, 3.5
#: The temporal multiplier of a released joint-step, and the most rounds.
RELEASE_WEIGHT, RELEASE_ROUNDS = 0.02, 3


def limb_vectors(skeleton: Skeleton, local_pairs: torch.Tensor
                 ) -> list[tuple[int, int, int, int]]:
    """The chain's limbs as ``(v_in, v_out, a, j)``: local loss vectors ``v_in = (a, j)`` and
    ``v_out = (j, c)`` meeting at a hinge ``j`` (a joint of one DOF: the elbow, the knee;
    ``a`` the shoulder or hip). Cached on the skeleton per ``local_pairs``."""
    key = ("limb_vectors", tuple(map(tuple, local_pairs.tolist())))
    return skeleton.cached(key, lambda: _limbs(skeleton, key[1]))


def _limbs(skeleton: Skeleton, pairs: tuple) -> list[tuple[int, int, int, int]]:
    joints = skeleton.config.joints
    hinge = [jc.type == "euler" and sum(r is not None for r in jc.rom) == 1 for jc in joints]
    return [(vi, vo, a, j) for vi, (a, j) in enumerate(pairs) if hinge[j]
            for vo, (j2, _) in enumerate(pairs) if j2 == j and vo != vi]


def held_limbs(problem: IKProblem, params: torch.Tensor, bent_deg: float = BENT_DEG,
               release_deg: float = RELEASE_DEG, noise_sigmas: float = NOISE_SIGMAS
               ) -> torch.Tensor:
    """``(B, M, N)`` bool per limb of :func:`limb_vectors`: bent in the targets (both links
    observed) and a link further than ``release_deg`` from its target direction, also on
    average over the 3 frames around (the fit's unit link minus the target's), where that
    average must exceed ``noise_sigmas`` times its noise too (the link's direction noise,
    :func:`~kinepose_torch.ik.temporal_weights.direction_noise`, over sqrt(3)).

    Args:
        problem: ``B`` problems of ``M`` frames (local target directions and weights).
        params: ``(B, M, P)`` the fit.
        bent_deg, release_deg: Thresholds, degrees.
        noise_sigmas: Threshold in units of the link's direction noise.
    """
    limbs = limb_vectors(problem.skeleton, problem.local_pairs)
    b, m = params.shape[:2]
    if not limbs:
        return torch.zeros(b, m, 0, dtype=torch.bool, device=params.device)
    sk = problem.skeleton
    with torch.no_grad():
        pos = sk(params.reshape(b * m, -1)).positions.reshape(b, m, sk.num_joints, 3)
    u = problem.target_local.to(pos)
    ok = torch.nan_to_num(problem.weight_local.to(pos), nan=0.0) > 0
    pairs = problem.local_pairs.to(pos.device)
    links = pos[:, :, pairs[:, 1]] - pos[:, :, pairs[:, 0]]  # (B, M, L, 3)
    err = angle_between(links, u)
    # a lag persists over frames, the smoothing of jitter does not: the fit-minus-target
    # vector averaged over 3 frames against the noise of a 3-frame mean
    r = torch.nn.functional.normalize(links, dim=-1) - u
    r = torch.where(ok[..., None], r, torch.zeros_like(r))
    n_ok = ok.to(r.dtype)
    pad = (0, 0, 0, 0, 1, 1)
    r_sum = torch.nn.functional.pad(r, pad)
    n_sum = torch.nn.functional.pad(n_ok, pad[2:])
    r_mean = (r_sum[:, 2:] + r_sum[:, 1:-1] + r_sum[:, :-2]) / (
        n_sum[:, 2:] + n_sum[:, 1:-1] + n_sum[:, :-2]).clamp_min(1)[..., None]
    noise = direction_noise(u, n_ok)[:, None, :]  # (B, 1, L)
    floor = math.radians(release_deg)
    far = (err > floor) & (r_mean.norm(dim=-1) > (noise_sigmas * noise / math.sqrt(3))
                           .clamp_min(floor))
    vi = torch.tensor([x[0] for x in limbs], device=pos.device)
    vo = torch.tensor([x[1] for x in limbs], device=pos.device)
    bent = (angle_between(u[:, :, vi], u[:, :, vo]) > math.radians(bent_deg)) \
        & ok[:, :, vi] & ok[:, :, vo]
    return bent & (far[:, :, vi] | far[:, :, vo])


def release(weights: torch.Tensor, held: torch.Tensor,
            limbs: list[tuple[int, int, int, int]], window: int = 1,
            value: float = RELEASE_WEIGHT) -> torch.Tensor:
    """Temporal multipliers ``(B, M-1, 3J)`` with the held limbs' joints lowered to ``value``
    (at most) on the steps within ``window`` of a held frame.

    Args:
        weights: ``(B, M-1, 3J)`` multipliers.
        held: ``(B, M, N)`` from :func:`held_limbs`.
        limbs: :func:`limb_vectors` of the problem.
        window: Steps into and out of a held frame (1: the two steps touching it).
        value: The released multiplier.
    """
    m = held.shape[1]
    out = weights.clone()
    for n, (_, _, a, j) in enumerate(limbs):
        hp = torch.nn.functional.pad(held[:, :, n].to(torch.uint8), (window, window)) > 0
        near = torch.zeros_like(held[:, 1:, n])  # (B, M-1): step s joins frames s, s+1
        for d in range(1 - window, window + 1):  # step s touches frame s + d
            near = near | hp[:, window + d: window + d + m - 1]
        for joint in (a, j):
            cols = slice(3 * joint, 3 * joint + 3)
            out[:, :, cols] = torch.where(near[:, :, None], out[:, :, cols].clamp(max=value),
                                          out[:, :, cols])
    return out


def release_bent_limbs(problem: IKProblem, params: torch.Tensor,
                       solve: Callable[[IKProblem], torch.Tensor],
                       rounds: int | None = None) -> tuple[IKProblem, torch.Tensor]:
    """Screen, release and solve again (module doc); per sequence, the solution with fewer
    held limb-frames than the one it replaces.

    Args:
        problem: The temporal problem with its ``temporal_weights`` ``(B, M-1, 3J)``.
        params: ``(B, M, P)`` its solution.
        solve: Solves a problem (warm-started from its ``init``), returns ``(B, M, P)``.
        rounds: At most this many solves (only while some limb-frame is held and the last
            round lowered some sequence's count); default
            :data:`RELEASE_ROUNDS`, read at call time (0: off).
    Returns:
        The problem with the weights kept per sequence, and the parameters.
    Raises:
        ValueError: ``problem.temporal_weights`` is None.
    """
    tw = problem.angle_temporal_weights()
    rounds = RELEASE_ROUNDS if rounds is None else rounds
    limbs = limb_vectors(problem.skeleton, problem.local_pairs)
    if not limbs or params.shape[1] < 2 or rounds <= 0:
        return problem, params
    held = held_limbs(problem, params)
    count = held.sum((-1, -2))
    if not bool((count > 0).any()):
        return problem, params
    best_p, best_tw, best_c = params, tw, count
    acc = held
    for r in range(rounds):
        tw = release(tw, acc, limbs, window=1 + r)
        trial = dataclasses.replace(problem, temporal_weights=tw, init=best_p)
        params = solve(trial)
        held = held_limbs(trial, params)
        count = held.sum((-1, -2))
        better = count < best_c
        best_p = torch.where(better[:, None, None], params, best_p)
        best_tw = torch.where(better[:, None, None], tw, best_tw)
        best_c = torch.where(better, count, best_c)
        acc = acc | held
        if not bool((best_c > 0).any()) or not bool(better.any()):
            break  # all released, or a round that freed nothing: a wider one rarely does
    return dataclasses.replace(problem, temporal_weights=best_tw), best_p
