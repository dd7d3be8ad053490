"""Adaptive temporal weights: per frame and joint, from what the keypoints can and cannot tell.

The paper's temporal term (Eq. 8/10) weighs every joint and frame alike with one lambda, and
:func:`~kinepose_torch.ik.objective.motion_scale` divides lambda by the clip's median per-frame
step of the target link directions — a step that keypoint noise inflates (10 mm of noise:
0.0125 -> 0.126 rad/frame), so the temporal term fades exactly when it is needed. This module
estimates, from the target directions alone:

* the **noise** of each loss vector's direction, ``sigma_v`` (radians per tangent component),
  from the high-frequency residual: for a smooth motion the second difference
  ``u[t+1] - 2 u[t] + u[t-1]`` is pure noise (variance ``6 sigma^2`` per component), and its
  median is robust to the occasional genuine jump (:func:`direction_noise`);
* a **motion scale** noise does not inflate: lag-2 differences of the directions with their
  noise bias ``4 sigma^2`` removed, median over frames (:func:`lag_motion_scale`);
* per step and joint, the **local motion** the keypoints show beyond their noise band
  (:func:`local_motion`): a still stance and a fast swing in one clip need different scales;
* per frame and angle, the **variance** the data leave (:func:`angle_variance`), from the
  Jacobian of the loss vectors, their confidence over their noise variance, and the ROM;

and turns them into multipliers ``(B, M-1, 3J)`` of the temporal term per frame step and
per-joint angle (:func:`temporal_angle_weights`): ``1 + kappa * var / (s^2 + q)`` with
``var`` the variance the data alone leave for the angle (:func:`angle_variance`; the ROM as
a prior) and ``q`` the step's local squared speed — strong where the data cannot tell (a
straight limb's twist, noisy short links, low confidence, gaps) and the motion is slow, 1
where the data can tell (a bent limb) or the joint moves fast (a swing) — and a data-driven
Huber factor where a link genuinely jumps (a knee straightening within a frame), where the
noise multiplier is dropped. The defaults (:data:`KAPPA`, :data:`CAP`, :data:`ROBUST_NOISE`,
:data:`LOCAL_SIGMAS`) are those measured by ``experiments/noise_benchmark.py`` and
``experiments/fast_motion.py``.
"""

from __future__ import annotations

import math

import torch

from ..core.skeleton import Skeleton
from .problem import IKProblem

__all__ = [
    "direction_noise",
    "robust_motion_scale",
    "crossing_vectors",
    "moved_vectors",
    "lag_motion_scale",
    "local_motion",
    "angle_variance",
    "temporal_angle_weights",
    "KAPPA",
    "CAP",
    "ROBUST_NOISE",
    "LOCAL_SIGMAS",
]

_RAYLEIGH_MEDIAN = math.sqrt(2 * math.log(2))  # median of |x|, x ~ N(0, I_2)
#: Defaults measured with experiments/noise_benchmark.py (README, "Real data"): the weight of
#: the data-to-motion variance ratio, the largest multiplier, and the robust rounds' chord
#: floor in units of a vector's estimated noise (a Huber data term).
KAPPA, CAP, ROBUST_NOISE = 1.0, 100.0, 4.0
#: Detection threshold of local motion (:func:`local_motion`) in units of the noise variance
#: of a difference; ``math.inf`` turns the local motion scale off (one clip-wide scale).
LOCAL_SIGMAS = 20.0
_VAR_FLOOR = 1e-6  # rad^-2 of information every parameter has (a variance cap of 1e6 rad^2)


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


def robust_motion_scale(speed: torch.Tensor, floor: float = 2e-3) -> torch.Tensor:
    """Typical per-frame speed ``(...,)``: median over frames of the mean over vectors.

    Args:
        speed: ``(..., T, V)`` per-frame speeds (NaN = unknown).
        floor: lower bound, rad/frame (as :func:`~kinepose_torch.ik.objective.motion_scale`).
    """
    per_frame = speed.nanmean(dim=-1)
    return torch.nan_to_num(per_frame.nanmedian(dim=-1).values, nan=floor).clamp_min(floor)


def crossing_vectors(skeleton: Skeleton, pairs: torch.Tensor) -> torch.Tensor:
    """``(J, V)`` bool: loss vector ``v = (a, b)`` crosses joint ``j`` (``j`` rotates the one
    end relative to the other: ``j`` is on the chain path from ``a`` to ``b``, not its top).

    Cached on the skeleton per ``pairs`` and device (do not modify the result).

    Args:
        skeleton: The chain.
        pairs: ``(V, 2)`` joint index pairs (local then global vectors).
    """
    key = ("crossing_vectors", tuple(map(tuple, pairs.tolist())), str(pairs.device))
    return skeleton.cached(key, lambda: _crossing(skeleton, key[1]).to(pairs.device))


def _crossing(skeleton: Skeleton, pairs: tuple) -> torch.Tensor:
    j_n = skeleton.num_joints
    anc = [[False] * j_n for _ in range(j_n)]  # anc[x][j]: j is x or an ancestor of x
    for x in range(j_n):
        k = x
        while k >= 0:
            anc[x][k] = True
            k = skeleton.parents[k]
    out = [[False] * len(pairs) for _ in range(j_n)]
    for v, (a, b) in enumerate(pairs):
        for j in range(j_n):
            # j moves b (a strict ancestor of b) but not a, or the other way round
            moves_b = anc[b][j] and j != b
            moves_a = anc[a][j] and j != a
            out[j][v] = moves_b != moves_a
    return torch.tensor(out, dtype=torch.bool).reshape(j_n, len(pairs))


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


def moved_vectors(skeleton: Skeleton, pairs: torch.Tensor) -> torch.Tensor:
    """``(J, V)`` bool: joint ``j`` turns loss vector ``v = (a, b)`` (``j`` is a strict
    ancestor of ``a`` or of ``b``: the vector crosses ``j`` or hangs below it).

    Cached on the skeleton per ``pairs`` and device (do not modify the result).

    Args:
        skeleton: The chain.
        pairs: ``(V, 2)`` joint index pairs.
    """
    key = ("moved_vectors", tuple(map(tuple, pairs.tolist())), str(pairs.device))
    return skeleton.cached(key, lambda: _moved(skeleton, key[1]).to(pairs.device))


def _moved(skeleton: Skeleton, pairs: tuple) -> torch.Tensor:
    out = torch.zeros(skeleton.num_joints, len(pairs), dtype=torch.bool)
    for v, (a, b) in enumerate(pairs):
        for x in (a, b):
            k = skeleton.parents[x]
            while k >= 0:
                out[k, v] = True
                k = skeleton.parents[k]
    return out


def local_motion(directions: torch.Tensor, noise: torch.Tensor, ok: torch.Tensor,
                 moved: torch.Tensor, sigmas: float, span: int = 3) -> torch.Tensor:
    """Per step and joint, the squared speed of genuine motion that the keypoints show,
    ``(B, M-1, J)`` (rad/frame)^2.

    Per vector and step ``t``, the change over the ``span`` steps centred on it (clamped to
    the clip), ``|u[t+1+h] - u[t-h]|^2`` with ``h = span // 2``: genuine motion grows with
    the span, its noise stays ``4 sigma_v^2`` (mean). What lies beyond ``sigmas`` times that
    noise, over ``span^2``, is the local squared speed; per joint the upper median over the
    vectors it turns (``moved``, :func:`moved_vectors`: a swinging forearm speeds up its
    elbow and shoulder, not the pelvis). 0 within the noise band. For white noise a false
    detection has probability ``exp(-sigmas)`` per vector and step; lifter-like noise
    (drift, which the second-difference ``sigma_v`` does not see) needs a wide band
    (:data:`LOCAL_SIGMAS` = 20: at 9 its drift counts as motion, measured).

    Args:
        directions: ``(B, M, V, 3)`` unit target directions.
        noise: ``(B, V)`` direction noise (:func:`direction_noise`).
        ok: ``(B, M, V)`` bool, observed vectors.
        moved: ``(J, V)`` bool.
        sigmas: detection threshold in units of the noise variance of a difference.
        span: steps of the difference (odd).
    """
    m = directions.shape[1]
    h = span // 2
    t = torch.arange(m - 1, device=directions.device)
    lo, hi = (t - h).clamp_min(0), (t + 1 + h).clamp_max(m - 1)
    d = directions[:, hi] - directions[:, lo]  # (B, M-1, V, 3)
    n_steps = (hi - lo).to(directions.dtype)[None, :, None]
    q = ((d * d).sum(-1) - sigmas * 4 * noise[:, None, :] ** 2).clamp_min(0) / n_steps ** 2
    q = torch.where(ok[:, hi] & ok[:, lo], q, torch.zeros_like(q))
    qj = torch.where(moved[None, None], q[:, :, None, :], torch.nan)
    return torch.nan_to_num(torch.nanquantile(qj, 0.5, dim=-1, interpolation="higher"),
                            nan=0.0)


def angle_variance(problem: IKProblem, params: torch.Tensor, noise: torch.Tensor,
                   ridge: float = 1e-9) -> torch.Tensor:
    """Per frame, the variance of each per-joint angle that the data alone leave, rad^2.

    The diagonal of ``(J^T S J)^-1`` per frame: ``J`` the Jacobian of the unit chain vectors
    by the parameters at ``params`` (:func:`~kinepose_torch.ik.solvers.lm.jacobian.lm_state`),
    ``S = diag(w_v / sigma_v^2)`` the vectors' confidence over their noise variance. A
    direction the data cannot see (the twist of a straight limb, a joint whose keypoints
    are missing or of no confidence) gets its ROM's variance (a uniform prior on the box,
    ``width^2 / 12``; ``1 / (ridge * mean diag)`` for the unbounded root); short, noisy links
    large values; long, clean ones small.

    Args:
        problem: ``B`` problems of ``M`` frames.
        params: ``(B, M, P)``.
        noise: ``(B, V)`` direction noise per vector (:func:`direction_noise`).
        ridge: relative regulariser of the inversion.
    Returns:
        ``(B, M, 3J)`` variances in the layout of ``params_to_angles(...).flatten(-2)``
        (root rows: the rotation increments; rows that are not DOFs: 0).
    """
    from .solvers.lm.jacobian import LMLayout, lm_state

    b, m, p_n = params.shape
    lay = LMLayout.of(problem)
    tl = torch.cat([problem.target_local, problem.target_global], 2).to(params)
    w = torch.cat([problem.weight_local, problem.weight_global], 2).to(params)
    sw = torch.nan_to_num(w, nan=0.0).clamp_min(0).sqrt() / noise[:, None, :].to(params)
    st = lm_state(problem, lay, params.reshape(-1, p_n), tl.reshape(b * m, -1, 3),
                  sw.reshape(b * m, -1), False)
    h = st.jtj.to(torch.float64)
    eye = torch.eye(p_n, dtype=h.dtype, device=h.device)
    # the ROM as prior information: a uniform box of width d has variance d^2 / 12
    width = (problem.upper - problem.lower).to(h)
    prior = torch.where(torch.isfinite(width), 12.0 / width.clamp_min(1e-6) ** 2, 0.0)
    dg = h.diagonal(dim1=-2, dim2=-1)
    reg = ridge * dg.mean(-1)[:, None] + prior + _VAR_FLOOR  # no data: variance <= 1e6
    a = h + torch.diag_embed(reg)  # SPD: the diagonal of its inverse from its Cholesky factor
    chol, info = torch.linalg.cholesky_ex(a)
    if bool((info == 0).all()):
        inv_l = torch.linalg.solve_triangular(chol, eye.expand_as(h), upper=False)
        var_p = (inv_l * inv_l).sum(-2)  # diag(A^-1) = column sums of L^-1 squared
    else:  # numerically indefinite somewhere: the general solve
        var_p = torch.linalg.solve(a, eye.expand_as(h)).diagonal(dim1=-2, dim2=-1)
    var_p = torch.nan_to_num(var_p, nan=1 / _VAR_FLOOR,
                             posinf=1 / _VAR_FLOOR).clamp(0, 1 / _VAR_FLOOR).to(params.dtype)
    var = var_p @ lay.angle_select.T  # (N, 3J): each Euler angle row its parameter
    var = torch.cat([var_p[:, :3], var[:, 3:]], -1)
    return var.reshape(b, m, -1)


def temporal_angle_weights(problem: IKProblem, params: torch.Tensor, kappa: float = KAPPA,
                           tau: float = 4.0, jump_sigmas: float = 3.0, cap: float = CAP,
                           local_sigmas: float | None = None
                           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-step, per-angle multipliers of the temporal term, the motion scale and the noise.

    Per step ``t -> t+1`` and angle ``a`` of joint ``j``: the mean over both frames of
    ``min(1 + kappa * var_a / (s^2 + q_j(t)), cap)`` with ``var`` from :func:`angle_variance`
    at ``params``, ``s`` :func:`lag_motion_scale` and ``q`` :func:`local_motion` (a Bayesian
    smoother's ratio of the data's variance to the motion's, the motion's local where the
    keypoints show fast motion). Per step and joint, a
    data-driven Huber factor ``h = min(1, thr_v / |u_v[t+1] - u_v[t]|)``, ``thr_v = tau * s +
    jump_sigmas * 2 sigma_v``, the lower median over the vectors that cross the joint
    (:func:`crossing_vectors`): a genuine jump (a knee straightening within a frame, a
    swing) is not smoothed away. Step multiplier ``(m(t) + m(t+1)) / 2`` where ``h = 1``, else
    ``h`` (a detected jump is motion, not noise to smooth).

    Args:
        problem: ``B`` problems of ``M >= 2`` frames (targets, weights, skeleton).
        params: ``(B, M, P)`` a first estimate (e.g. the analytic initialisation).
        kappa: weight of the variance ratio (0: no noise adaptation).
        tau: steps faster than ``tau * s`` (plus the noise band) weaken the term.
        jump_sigmas: width of the noise band of the jump test.
        cap: largest multiplier.
        local_sigmas: threshold of :func:`local_motion` (default :data:`LOCAL_SIGMAS`,
            read at call time; ``math.inf``: no local motion scale).
    Returns:
        ``(B, M-1, 3J)`` multipliers (>= 0), ``(B,)`` motion scale ``s`` (rad/frame) and
        ``(B, V)`` direction noise ``sigma_v`` (rad).
    """
    sk = problem.skeleton
    u = torch.cat([problem.target_local, problem.target_global], 2).to(params)
    w = torch.cat([problem.weight_local, problem.weight_global], 2).to(params)
    pairs = torch.cat([problem.local_pairs, problem.global_pairs])
    noise = direction_noise(u, w)  # (B, V)
    scale = lag_motion_scale(u, noise, w)  # (B,)
    var = angle_variance(problem, params, noise)  # (B, M, 3J)
    sig_local = LOCAL_SIGMAS if local_sigmas is None else local_sigmas
    ok = _valid(w)
    both = ok[:, 1:] & ok[:, :-1]
    jump = (u[:, 1:] - u[:, :-1]).norm(dim=-1)  # (B, M-1, V)
    cross = crossing_vectors(sk, pairs).to(u.device)  # (J, V)
    s2 = scale[:, None, None] ** 2
    if math.isfinite(sig_local):
        q = local_motion(u, noise, ok, moved_vectors(sk, pairs).to(u.device), sig_local)
        s2 = s2 + q.repeat_interleave(3, -1)  # the step's motion scale, squared
    step = 0.5 * ((1.0 + kappa * var[:, 1:] / s2).clamp(max=cap)
                  + (1.0 + kappa * var[:, :-1] / s2).clamp(max=cap))
    if math.isfinite(tau):
        thr = tau * scale[:, None, None] + jump_sigmas * 2 * noise[:, None, :]
        h = (thr / jump.clamp_min(1e-12)).clamp(max=1.0)
        h = torch.where(both, h, torch.ones_like(h))
        hj = torch.where(cross[None, None], h[:, :, None, :], torch.nan)
        hj = torch.nan_to_num(hj.nanmedian(dim=-1).values, nan=1.0)  # (B, M-1, J)
        hj = hj.repeat_interleave(3, -1)
        step = torch.where(hj < 1, hj, step)
    return step, scale, noise
