"""Synthetic fast motion: a still stance, then a fast swing of bent arms (issue 11).

The paper's protocol moves every angle at most ``pi/70`` rad per frame; real clips (a bat
swing, a throw) turn a bent forearm by ~40 degrees per frame right after a still stance. A
single clip-wide temporal weight cannot serve both. :func:`fast_motion_clips` draws ``S``
clips of the chain (H36M-17 keypoints of the ground truth, skeleton frame and units):

* **stance** (``stance_frames``): a pose near neutral (each DOF within +-0.1 rad of 0, knees
  slightly bent, elbows bent at the swing's start value) with a slow sway (0.02 rad
  amplitude per DOF, ~0.25 deg/frame);
* **swing** (``N`` frames, chosen so that the fastest forearm step is ``step_deg``): both
  shoulders (mirrored) flex, abduct and twist with a minimum-jerk profile from a start to
  an end pose drawn per clip, the elbows unbend from 60-80 to 30-45 degrees (never straight:
  the forearm's twist is fixed by the data) and the pelvis turns 0.6-1.0 rad;
* **follow-through** (``follow_frames``): the end pose with the same slow sway.

All angles stay inside the chain's ROMs (the draws are clamped 2 % inside each range). All
randomness comes from the caller's ``torch.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from ..core.rotations import angle_between
from ..core.skeleton import Skeleton
from ..keypoints.formats import load_keypoint_format
from .synthetic_keypoints import realistic_keypoints

__all__ = ["FastMotionClips", "fast_motion_clips", "forearm_steps"]

_SWAY = 0.02  # rad, stance sway amplitude per DOF
_SWAY_PERIOD = 40.0  # frames
_MARGIN = 0.02  # fraction of each ROM kept free at both ends
#: Right-arm swing, start -> end (radians, xyz Cardan of ShoulderR), before the per-clip
#: draw of +-0.15 rad; the left arm mirrors it (y, z and the elbow negated).
_SHOULDER_START = (0.3, -0.4, -1.2)
_SHOULDER_END = (-2.0, -1.3, 0.3)


@dataclass
class FastMotionClips:
    """``S`` clips of ``T`` frames with hidden ground truth.

    Attributes:
        keypoints: ``(S, T, K, 3)`` keypoints (H36M-17 order), skeleton units.
        gt_params: ``(S, T, P)`` GT parameters (radians; root = rotation vector).
        gt_local_rotations: ``(S, T, J, 3, 3)``.
        gt_global_rotations: ``(S, T, J, 3, 3)``.
        gt_positions: ``(S, T, J, 3)`` before noise.
        phase: ``(S, T)`` long, 0 stance, 1 swing, 2 follow-through.
        forearm_step: ``(S, T-1)`` the larger of the two forearms' direction change per
            step, radians.
        keypoint_names: Names of the ``K`` keypoints.
    """

    keypoints: torch.Tensor
    gt_params: torch.Tensor
    gt_local_rotations: torch.Tensor
    gt_global_rotations: torch.Tensor
    gt_positions: torch.Tensor
    phase: torch.Tensor
    forearm_step: torch.Tensor
    keypoint_names: tuple[str, ...]

    def __len__(self) -> int:
        return self.keypoints.shape[0]


def _min_jerk(n: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``(n + 1,)`` the minimum-jerk profile 0 -> 1 over ``n`` steps."""
    tau = torch.linspace(0.0, 1.0, n + 1, dtype=dtype, device=device)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


def forearm_steps(skeleton: Skeleton, positions: torch.Tensor) -> torch.Tensor:
    """``(..., T-1)`` the larger of the two forearms' (Elbow -> Wrist) direction change per
    frame step, radians, from joint positions ``(..., T, J, 3)``."""
    out = []
    for side in "LR":
        e, w = skeleton.index(f"Elbow{side}"), skeleton.index(f"Wrist{side}")
        d = positions[..., w, :] - positions[..., e, :]
        out.append(angle_between(d[..., 1:, :], d[..., :-1, :]))
    return torch.maximum(*out)


def _param(skeleton: Skeleton, name: str) -> int:
    return skeleton.param_names.index(name)


def _swing_params(sk: Skeleton, g: torch.Generator, n_swing: int, stance: int, follow: int,
                  draws: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """``(T, P)`` parameters of one clip and its ``(T,)`` phase labels."""
    kw: dict[str, Any] = dict(dtype=torch.float64, device=g.device)
    lo, hi = sk.lower.to(**kw), sk.upper.to(**kw)
    width = torch.where(torch.isfinite(hi - lo), hi - lo, torch.zeros_like(lo))
    lo_m = torch.where(torch.isfinite(lo), lo + _MARGIN * width, lo)
    hi_m = torch.where(torch.isfinite(hi), hi - _MARGIN * width, hi)
    start, end = draws["base"].clone(), draws["base"].clone()
    for side, sgn in (("R", 1.0), ("L", -1.0)):
        for k, ax in enumerate("xyz"):
            p = _param(sk, f"Shoulder{side}.{ax}")
            m = 1.0 if ax == "x" else sgn
            start[p] = m * (_SHOULDER_START[k] + draws["start"][k])
            end[p] = m * (_SHOULDER_END[k] + draws["end"][k])
        p = _param(sk, f"Elbow{side}.z")
        start[p], end[p] = sgn * draws["elbow"][0], sgn * draws["elbow"][1]
    rz = _param(sk, "Pelvis.rz")
    end[rz] = start[rz] + draws["turn"]
    start = torch.minimum(torch.maximum(start, lo_m), hi_m)
    end = torch.minimum(torch.maximum(end, lo_m), hi_m)
    s = _min_jerk(n_swing, **kw)
    swing = start + s[:, None] * (end - start)  # (n_swing + 1, P)
    t_n = stance + n_swing + follow
    t = torch.arange(t_n, **kw)
    sway = _SWAY * torch.sin(2 * math.pi * t[:, None] / _SWAY_PERIOD + draws["phase"])
    sway[:, :3] = 0.0  # the root only turns in the swing
    params = torch.cat([start.expand(stance, -1), swing[1:], end.expand(follow, -1)])
    params = torch.minimum(torch.maximum(params + sway, lo_m), hi_m)
    phase = torch.cat([torch.zeros(stance, dtype=torch.long), torch.ones(n_swing, dtype=torch.long),
                       torch.full((follow,), 2, dtype=torch.long)]).to(g.device)
    return params, phase


def fast_motion_clips(skeleton: Skeleton, generator: torch.Generator, clips: int = 2,
                      stance_frames: int = 20, follow_frames: int = 10,
                      step_deg: float = 40.0, noise_std: float = 0.0,
                      keypoint_format: str = "h36m17") -> FastMotionClips:
    """``clips`` stance -> swing -> follow-through clips (see module doc).

    Args:
        skeleton: The chain (its ROMs bound every angle; it needs the kinepose19 joints).
        generator: Source of every random draw (its device is the output's).
        clips: ``S``.
        stance_frames, follow_frames: Frames of the still phases (>= 1).
        step_deg: The fastest forearm direction change of the swing, degrees per frame (the
            swing's length is the one of 3..60 frames whose fastest step is closest to it).
        noise_std: i.i.d. Gaussian keypoint noise, skeleton units (0: none).
        keypoint_format: Keypoint layout of the output.
    Returns:
        :class:`FastMotionClips`; the clips share ``T`` (the longest swing; shorter ones
        get a longer follow-through).
    Raises:
        ValueError: on a non-positive count or speed.
    """
    if clips < 1 or stance_frames < 1 or follow_frames < 1:
        raise ValueError(f"clips, stance_frames, follow_frames: must be >= 1, got {clips}, "
                         f"{stance_frames}, {follow_frames}")
    if not step_deg > 0:
        raise ValueError(f"step_deg: must be > 0, got {step_deg}")
    sk = skeleton.to(dtype=torch.float64, device=generator.device)
    kw: dict[str, Any] = dict(generator=generator, dtype=torch.float64, device=generator.device)
    p_n = sk.num_params
    per_clip = []
    for _ in range(clips):
        base = 0.1 * (2 * torch.rand(p_n, **kw) - 1)
        base[:3] = 0.0
        base[2] = 2 * torch.rand(1, **kw)[0] - 1  # heading in [-1, 1] rad
        for side in "LR":
            base[_param(sk, f"Knee{side}.y")] = 0.2 + 0.2 * torch.rand(1, **kw)[0]
        draws = {"base": base, "start": 0.15 * (2 * torch.rand(3, **kw) - 1),
                 "end": 0.15 * (2 * torch.rand(3, **kw) - 1),
                 "elbow": torch.deg2rad(torch.stack([60 + 20 * torch.rand(1, **kw)[0],
                                                     30 + 15 * torch.rand(1, **kw)[0]])),
                 "turn": 0.6 + 0.4 * torch.rand(1, **kw)[0],
                 "phase": 2 * math.pi * torch.rand(p_n, **kw)}
        best = None
        for n in range(3, 61):
            params, _ = _swing_params(sk, generator, n, 1, 1, draws)
            peak = math.degrees(float(forearm_steps(sk, sk(params).positions).max()))
            if best is None or abs(peak - step_deg) < best[1]:
                best = (n, abs(peak - step_deg))
        per_clip.append((draws, best[0] if best else 3))
    longest = max(n for _, n in per_clip)
    out = [_swing_params(sk, generator, n, stance_frames, follow_frames + longest - n, d)
           for d, n in per_clip]
    params = torch.stack([p for p, _ in out])
    phase = torch.stack([ph for _, ph in out])
    fk = sk(params)
    names = load_keypoint_format(keypoint_format).keypoints
    kp = realistic_keypoints(sk, fk.global_rotations, fk.positions, names, generator,
                             noise_std, 0.0, 1.0)
    return FastMotionClips(keypoints=kp, gt_params=params,
                           gt_local_rotations=fk.local_rotations,
                           gt_global_rotations=fk.global_rotations, gt_positions=fk.positions,
                           phase=phase, forearm_step=forearm_steps(sk, fk.positions),
                           keypoint_names=tuple(names))
