"""Adaptive temporal weights: per frame and joint, from what the keypoints can and cannot tell.

The paper's temporal term (Eq. 8/10) weighs every joint and frame alike with one lambda, and
:func:`~kinepose_torch.ik.losses.motion_scale` divides lambda by the clip's median per-frame
step of the target link directions — a step that keypoint noise inflates (10 mm of noise:
0.0125 -> 0.126 rad/frame), so the temporal term fades exactly when it is needed. This module
estimates, from the target directions alone:

* the **noise** of each loss vector's direction, ``sigma_v`` (radians per tangent component),
  from the high-frequency residual: for a smooth motion the second difference
  ``u[t+1] - 2 u[t] + u[t-1]`` is pure noise (variance ``6 sigma^2`` per component), and its
  median is robust to the occasional genuine jump (:func:`direction_noise`);
* a **motion scale** noise does not inflate: the per-frame speed of each link from a local
  line fit over ``2h + 1`` frames, its noise bias ``2 sigma^2 / sum k^2`` removed
  (:func:`noise_free_speed`, :func:`robust_motion_scale`);
* per frame and joint, the **information** the data carry about that joint: the loss vectors
  that cross it (the joint lies on the chain path between their two ends), each weighted by
  its confidence over its noise variance. A joint whose vectors are short (noisy), of low
  confidence or missing gets ``sigma_j(t)`` large.

and turns them into multipliers ``(B, M-1, J)`` of the temporal term per frame step and joint
(:func:`temporal_joint_weights`):

    m(t, j) = min(1 + kappa * (sigma_j(t) / s)^2, cap) * min(1, tau * s / v_j(t))

``s`` the motion scale, ``v_j(t)`` the noise-free speed of joint ``j``'s links: strong where
the data cannot tell (noisy, low-confidence or missing keypoints: a Bayesian smoother's
noise-to-motion variance ratio), weak where a joint genuinely moves fast (the linear, Huber
regime of the robust rounds from the start). The twist of a straight limb needs no special
case: its data term is flat in that direction, so the temporal term alone decides it.
"""

from __future__ import annotations

import math

import torch

from ..core.skeleton import Skeleton

__all__ = [
    "direction_noise",
    "noise_free_speed",
    "robust_motion_scale",
    "crossing_vectors",
    "temporal_joint_weights",
    "TemporalWeighting",
]

_RAYLEIGH_MEDIAN = math.sqrt(2 * math.log(2))  # median of |x|, x ~ N(0, I_2)


def _valid(weights: torch.Tensor) -> torch.Tensor:
    return torch.nan_to_num(weights, nan=0.0) > 0


def direction_noise(directions: torch.Tensor, weights: torch.Tensor | None = None,
                    floor: float = 1e-4) -> torch.Tensor:
    """Noise of unit direction sequences, radians per tangent component.

    ``median_t |u[t+1] - 2 u[t] + u[t-1]| / (sqrt(6) * 1.1774)`` over frames where all three
    are observed (the second difference of i.i.d. tangent noise ``N(0, sigma^2 I_2)`` has
    Rayleigh-distributed length with median ``sqrt(6) * 1.1774 * sigma``).

    Args:
        directions: ``(..., T, V, 3)`` unit vectors (any where ``weights == 0``).
        weights: optional ``(..., T, V)``; 0 = missing.
        floor: lower bound of the result.
    Returns:
        ``(..., V)`` noise; a vector with fewer than 3 consecutive observed frames gets the
        median over the other vectors (``floor`` if none).
    """
    t_n = directions.shape[-3]
    if t_n < 3:
        return directions.new_full(directions.shape[:-3] + directions.shape[-2:-1], floor)
    ok = torch.ones(directions.shape[:-1], dtype=torch.bool, device=directions.device) \
        if weights is None else _valid(weights)
    d2 = directions[..., 2:, :, :] - 2 * directions[..., 1:-1, :, :] + directions[..., :-2, :, :]
    ok3 = ok[..., 2:, :] & ok[..., 1:-1, :] & ok[..., :-2, :]
    mag = torch.where(ok3, d2.norm(dim=-1), torch.nan)
    sig = mag.nanmedian(dim=-2).values / (math.sqrt(6) * _RAYLEIGH_MEDIAN)  # (..., V)
    fill = torch.nan_to_num(sig.nanmedian(dim=-1, keepdim=True).values, nan=floor)
    return torch.where(torch.isnan(sig), fill.expand_as(sig), sig).clamp_min(floor)


def noise_free_speed(directions: torch.Tensor, noise: torch.Tensor,
                     weights: torch.Tensor | None = None, half_window: int = 3) -> torch.Tensor:
    """Per-frame angular speed of unit directions with the noise bias removed, rad/frame.

    Slope of a least-squares line through ``u[t-h .. t+h]`` (``h = half_window``, shrunk at
    the clip's ends), ``|slope|^2 - 2 sigma^2 / sum k^2`` clamped at 0, square root.

    Args:
        directions: ``(..., T, V, 3)`` unit vectors.
        noise: ``(..., V)`` from :func:`direction_noise`.
        weights: optional ``(..., T, V)``; frames with weight 0 are left out of the fits.
        half_window: ``h``.
    Returns:
        ``(..., T, V)`` speed (NaN where fewer than 2 frames of a window are observed).
    """
    t_n = directions.shape[-3]
    ok = torch.ones(directions.shape[:-1], dtype=directions.dtype, device=directions.device) \
        if weights is None else _valid(weights).to(directions.dtype)
    u = directions * ok[..., None]
    t = torch.arange(t_n, dtype=directions.dtype, device=directions.device)
    # weighted line fit per window: slope = sum w (k - kbar) u / sum w (k - kbar)^2
    h = max(1, min(int(half_window), t_n - 1))
    s0 = torch.zeros_like(ok)
    s1 = torch.zeros_like(ok)
    s2 = torch.zeros_like(ok)
    su = torch.zeros_like(u)
    sku = torch.zeros_like(u)
    for k in range(-h, h + 1):  # 2h + 1 shifted adds over the whole clip (h is small)
        lo, hi = max(0, -k), min(t_n, t_n - k)
        w = ok[..., lo + k:hi + k, :]
        uu = u[..., lo + k:hi + k, :, :]
        s0[..., lo:hi, :] += w
        s1[..., lo:hi, :] += k * w
        s2[..., lo:hi, :] += k * k * w
        su[..., lo:hi, :, :] += uu
        sku[..., lo:hi, :, :] += k * uu
    del t
    var = s2 - s1 * s1 / s0.clamp_min(1)
    slope = (sku - (s1 / s0.clamp_min(1))[..., None] * su) / var.clamp_min(1e-12)[..., None]
    sp2 = (slope * slope).sum(-1) - 2 * noise[..., None, :] ** 2 / var.clamp_min(1e-12)
    out = sp2.clamp_min(0).sqrt()
    return torch.where((s0 >= 2) & (var > 0), out, torch.nan)


def robust_motion_scale(speed: torch.Tensor, floor: float = 2e-3) -> torch.Tensor:
    """Typical per-frame speed ``(...,)``: median over frames of the mean over vectors.

    Args:
        speed: ``(..., T, V)`` from :func:`noise_free_speed` (NaN = unknown).
        floor: lower bound, rad/frame (as :func:`~kinepose_torch.ik.losses.motion_scale`).
    """
    per_frame = speed.nanmean(dim=-1)
    return torch.nan_to_num(per_frame.nanmedian(dim=-1).values, nan=floor).clamp_min(floor)


def crossing_vectors(skeleton: Skeleton, pairs: torch.Tensor) -> torch.Tensor:
    """``(J, V)`` bool: loss vector ``v = (a, b)`` crosses joint ``j`` (``j`` rotates the one
    end relative to the other: ``j`` is on the chain path from ``a`` to ``b``, not its top).

    Args:
        skeleton: The chain.
        pairs: ``(V, 2)`` joint index pairs (local then global vectors).
    """
    j_n = skeleton.num_joints
    anc = [[False] * j_n for _ in range(j_n)]  # anc[x][j]: j is x or an ancestor of x
    for x in range(j_n):
        k = x
        while k >= 0:
            anc[x][k] = True
            k = skeleton.parents[k]
    out = torch.zeros(j_n, pairs.shape[0], dtype=torch.bool)
    for v, (a, b) in enumerate(pairs.tolist()):
        for j in range(j_n):
            # j rotates b's side iff j is an ancestor-or-self of b's parent side ... strictly:
            # j moves b (j is a strict ancestor of b) but not a (j not a strict ancestor of a)
            moves_b = anc[b][j] and j != b
            moves_a = anc[a][j] and j != a
            out[j, v] = moves_b != moves_a
    return out.to(pairs.device)


def lag_motion_scale(directions: torch.Tensor, noise: torch.Tensor,
                     weights: torch.Tensor | None = None, lag: int = 2,
                     floor: float = 2e-3) -> torch.Tensor:
    """Typical per-frame angular speed with the noise bias removed, rad/frame, ``(...,)``.

    ``median_t mean_v sqrt(max(|u[t+lag] - u[t]|^2 - 4 sigma_v^2, 0)) / lag``: over ``lag``
    frames genuine motion grows ``lag`` times while the noise of a difference stays
    ``2 sigma_v`` (RMS of its length), and the median over frames ignores isolated jumps.
    """
    t_n = directions.shape[-3]
    lag = max(1, min(int(lag), t_n - 1))
    if t_n < 2:
        return directions.new_full(directions.shape[:-3], floor)
    ok = torch.ones(directions.shape[:-1], dtype=torch.bool, device=directions.device) \
        if weights is None else _valid(weights)
    d = directions[..., lag:, :, :] - directions[..., :-lag, :, :]
    sq = ((d * d).sum(-1) - 4 * noise[..., None, :] ** 2).clamp_min(0).sqrt() / lag
    sq = torch.where(ok[..., lag:, :] & ok[..., :-lag, :], sq, torch.nan)
    return robust_motion_scale(sq, floor)


def temporal_joint_weights(skeleton: Skeleton, directions: torch.Tensor,
                           weights: torch.Tensor, pairs: torch.Tensor, kappa: float = 3.0,
                           tau: float = 4.0, jump_sigmas: float = 3.0, cap: float = 1e3
                           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-step, per-joint multipliers of the temporal term, the motion scale and the noise.

    Per frame ``t`` and joint ``j``: ``m = min(1 + kappa / (I_j(t) s^2), cap)`` with ``I_j(t) =
    sum_v w_v(t) / sigma_v^2`` over the loss vectors crossing ``j`` (its data information);
    per step and joint a data-driven Huber factor ``h = min(1, thr_v / |u_v[t+1] - u_v[t]|)``,
    ``thr_v = tau * s + jump_sigmas * 2 sigma_v``, the lower median over the crossing
    vectors (a genuine jump, e.g. a knee straightening within a frame, is not smoothed
    away). Step multiplier ``(m(t) + m(t+1)) / 2`` where ``h = 1``, else ``h`` (a detected
    jump is genuine motion, not noise to smooth).

    Args:
        skeleton: The chain.
        directions: ``(B, M, V, 3)`` unit target directions (local then global vectors).
        weights: ``(B, M, V)`` their confidence weights (0 = missing).
        pairs: ``(V, 2)`` joint pairs of the vectors.
        kappa: weight of the noise-to-motion variance ratio (0: no noise adaptation).
        tau: steps faster than ``tau * s`` (plus the noise band) weaken the term.
        jump_sigmas: width of the noise band of the jump test.
        cap: largest noise multiplier (frames without data).
    Returns:
        ``(B, M-1, J)`` multipliers (>= 0), ``(B,)`` motion scale ``s`` (rad/frame) and
        ``(B, V)`` direction noise ``sigma_v`` (rad).
    """
    noise = direction_noise(directions, weights)  # (B, V)
    scale = lag_motion_scale(directions, noise, weights)  # (B,)
    cross = crossing_vectors(skeleton, pairs).to(directions)  # (J, V)
    w = torch.nan_to_num(weights.to(directions), nan=0.0).clamp_min(0)
    info = (w / noise[:, None, :] ** 2) @ cross.T  # (B, M, J)
    mult = (1.0 + kappa / (info.clamp_min(1e-30) * scale[:, None, None] ** 2)).clamp(max=cap)
    step = 0.5 * (mult[:, 1:] + mult[:, :-1])
    if math.isfinite(tau):
        jump = (directions[:, 1:] - directions[:, :-1]).norm(dim=-1)  # (B, M-1, V)
        ok = _valid(weights)
        thr = tau * scale[:, None, None] + jump_sigmas * 2 * noise[:, None, :]
        h = (thr / jump.clamp_min(1e-12)).clamp(max=1.0)
        h = torch.where(ok[:, 1:] & ok[:, :-1], h, torch.ones_like(h))
        # lower median over each joint's crossing vectors (non-crossing entries ignored)
        hj = torch.where(cross.bool()[None, None], h[:, :, None, :], torch.nan)
        hj = torch.nan_to_num(hj.nanmedian(dim=-1).values, nan=1.0)  # (B, M-1, J)
        # a detected jump is genuine motion: the noise multiplier does not apply there
        step = torch.where(hj < 1, hj, step)
    return step, scale, noise


class TemporalWeighting:
    """Options of the adaptive temporal weighting (the default of ``KinePose.fit``).

    Args:
        kappa: see :func:`temporal_joint_weights` (0 with ``tau=inf``: uniform weights with
            the noise-free motion scale).
        tau: see :func:`temporal_joint_weights`.
        cap: see :func:`temporal_joint_weights`.
        robust_noise: the robust rounds' per-vector floor ``robust_eps`` becomes this many
            times the vector's estimated noise chord (a Huber data term: quadratic inside
            the noise, linear outside); 0 keeps the solver's fixed floor.
    """

    def __init__(self, kappa: float = 0.3, tau: float = 4.0, cap: float = 1e3,
                 robust_noise: float = 2.0):
        for name, v in (("kappa", kappa), ("tau", tau), ("cap", cap),
                        ("robust_noise", robust_noise)):
            if not (isinstance(v, (int, float)) and v >= 0):
                raise ValueError(f"TemporalWeighting.{name}: a number >= 0, got {v!r}")
        self.kappa, self.tau, self.cap, self.robust_noise = kappa, tau, cap, robust_noise
