"""Hold-out motion: clean clips drawn unlike :mod:`kinepose_torch.eval.synthetic`.

The paper-protocol generator (:mod:`.synthetic`) draws every angle as three sinusoids of
0.2-1.2 cycles per 30 frames with a prescribed largest step, and straightens knees and
elbows in fixed 3/9/6/9/3 phases. Tuning the fitter on it alone overfits it, so this module
draws test motion from other families:

* every non-hinge angle: a mixture of 1-4 sinusoids of log-uniform frequency (0.05-0.3
  cycles per 10 frames), random amplitudes (1/r weights), plus a linear drift, rescaled to a
  random 10-40 % of its ROM width (less where narrow) and placed at a random offset inside the
  ROM (margin 3 %);
* every hinge (knees, elbows; :func:`.synthetic.hinge_params`): alternating straight phases
  (0, 4-20 frames) and bent phases (8-40 frames) in random order; a bent phase rises to a
  level drawn in ``bend`` (20-115 deg, capped by the ROM) through a smoothstep of 2-6
  frames, holds it with a wobble of up to 10 deg, and falls back; arms and legs each
  their own schedule;
* the root: heading turning at up to 1.5 deg/frame, pitch and roll within +-0.2 rad
  (sinusoid mixtures).

Keypoints: the FK joint positions in Human3.6M-17 order (the nose carried by the head
segment), as :func:`.synthetic_keypoints.keypoints_from_fk`. All randomness comes from the
caller's ``torch.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..core.skeleton import Skeleton
from ..keypoints.formats import load_keypoint_format
from .synthetic import hinge_params, root_rotvecs
from .synthetic_keypoints import keypoints_from_fk

__all__ = ["HoldoutClips", "holdout_clips", "BEND_RANGE"]

#: Hinge angle of a bent phase, radians (20 to 115 degrees)
BEND_RANGE = (math.radians(20.0), math.radians(115.0))


@dataclass(frozen=True)
class HoldoutClips:
    """Clips of :func:`holdout_clips`.

    Attributes:
        params: ``(N, T, P)`` ground-truth parameters (radians; root = rotation vector).
        keypoints: ``(N, T, 17, 3)`` Human3.6M-17 keypoints (m, Z up).
        global_rotations: ``(N, T, J, 3, 3)`` ground-truth joint frames.
        straight: ``(N, T, H)`` bool, hinge ``h`` straight (angle 0) in that frame; ``H``
            hinges in the order of :func:`.synthetic.hinge_params`.
    """

    params: torch.Tensor
    keypoints: torch.Tensor
    global_rotations: torch.Tensor
    straight: torch.Tensor

    def __len__(self) -> int:
        return self.params.shape[0]


def _mixtures(n: int, frames: int, g: torch.Generator) -> torch.Tensor:
    """``(n, T)`` sinusoid mixtures with drift, each scaled to the range [0, 1]."""
    kw: dict = dict(generator=g, dtype=torch.float64)
    comps = 4
    count = torch.randint(1, comps + 1, (n, 1), generator=g)
    on = (torch.arange(comps)[None] < count).to(torch.float64)
    freq = torch.exp(math.log(0.05) + (math.log(0.3) - math.log(0.05))
                     * torch.rand(n, comps, **kw)) / 10.0  # cycles per frame
    amp = on / (1.0 + torch.arange(comps, dtype=torch.float64)) * torch.rand(n, comps, **kw)
    phase = 2 * math.pi * torch.rand(n, comps, **kw)
    t = torch.arange(frames, dtype=torch.float64)
    sig = (amp[..., None] * torch.sin(2 * math.pi * freq[..., None] * t + phase[..., None])
           ).sum(1)
    sig = sig + (torch.rand(n, 1, **kw) - 0.5) * t / max(frames, 1)
    lo, hi = sig.amin(-1, keepdim=True), sig.amax(-1, keepdim=True)
    return (sig - lo) / (hi - lo).clamp_min(1e-12)


def _smoothstep(x: torch.Tensor) -> torch.Tensor:
    x = x.clamp(0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _hinge_track(frames: int, upper: float, g: torch.Generator) -> tuple[torch.Tensor,
                                                                          torch.Tensor]:
    """One hinge's magnitude ``(T,)`` (>= 0, radians) and its straight mask ``(T,)``."""
    def rand() -> float:
        return float(torch.rand((), generator=g, dtype=torch.float64))

    out = torch.zeros(frames, dtype=torch.float64)
    straight = torch.zeros(frames, dtype=torch.bool)
    t = 0
    bent = rand() < 0.5
    while t < frames:
        if not bent:
            n = 4 + int(17 * rand())
            straight[t:t + n] = True
        else:
            n = 8 + int(33 * rand())
            level = min(BEND_RANGE[0] + (BEND_RANGE[1] - BEND_RANGE[0]) * rand(),
                        0.97 * upper)
            ramp = 2 + int(5 * rand())
            k = torch.arange(n, dtype=torch.float64)
            env = _smoothstep((k + 1) / ramp) * _smoothstep((n - k) / ramp)
            wobble = math.radians(10.0) * rand() * torch.sin(
                2 * math.pi * (k / max(n, 1)) * (0.5 + 1.5 * rand()) + 2 * math.pi * rand())
            mag = (env * (level + wobble)).clamp(min=0.0)
            end = min(t + n, frames)
            out[t:end] = mag[:end - t]
            straight[t:end] = mag[:end - t] == 0
        t += n
        bent = not bent
    return out, straight


def holdout_clips(skeleton: Skeleton, clips: int, frames: int, generator: torch.Generator
                  ) -> HoldoutClips:
    """Draw ``clips`` clean clips of ``frames`` frames (module docstring).

    Args:
        skeleton: The chain (its ROMs bound every angle; float64 recommended).
        clips, frames: ``N >= 1`` clips of ``T >= 2`` frames.
        generator: The source of all randomness.
    Returns:
        :class:`HoldoutClips` in the skeleton's dtype.
    Raises:
        ValueError: ``clips < 1`` or ``frames < 2``.
    """
    if clips < 1 or frames < 2:
        raise ValueError(f"holdout_clips: need clips >= 1 and frames >= 2, got {clips}, "
                         f"{frames}")
    g = generator
    lo = skeleton.lower.detach().to(torch.float64).cpu()
    hi = skeleton.upper.detach().to(torch.float64).cpu()
    p = skeleton.num_params
    hinges = hinge_params(skeleton)
    params = torch.zeros(clips, frames, p, dtype=torch.float64)
    straight = torch.zeros(clips, frames, len(hinges), dtype=torch.bool)
    finite = torch.isfinite(lo) & torch.isfinite(hi)
    free = [i for i in range(p) if bool(finite[i]) and i not in hinges]
    sig = _mixtures(clips * len(free), frames, g).reshape(clips, len(free), frames)
    width = (hi - lo)[free]
    margin = 0.03 * width
    span = (0.1 + 0.3 * torch.rand(clips, len(free), generator=g, dtype=torch.float64)) * (
        width - 2 * margin)
    slack = width - 2 * margin - span
    base = lo[free] + margin + torch.rand(clips, len(free), generator=g,
                                          dtype=torch.float64) * slack
    params[:, :, free] = (base[..., None] + span[..., None] * sig).transpose(1, 2)
    for c in range(clips):
        for h, i in enumerate(hinges):
            sign = 1.0 if float(hi[i]) > 0 else -1.0
            mag, st = _hinge_track(frames, max(abs(float(lo[i])), abs(float(hi[i]))), g)
            params[c, :, i] = sign * mag
            straight[c, :, h] = st
    # root: heading at up to 1.5 deg/frame, pitch/roll within +-0.2 rad
    ypr = _mixtures(clips * 3, frames, g).reshape(clips, 3, frames).transpose(1, 2)
    rate = math.radians(1.5) * (2 * torch.rand(clips, 1, generator=g, dtype=torch.float64) - 1)
    yaw = 2 * math.pi * torch.rand(clips, 1, generator=g, dtype=torch.float64) + rate * (
        torch.arange(frames, dtype=torch.float64) + 8.0 * ypr[..., 0])
    tilt = 0.4 * (ypr[..., 1:] - 0.5)
    params[:, :, :3] = root_rotvecs(torch.stack([yaw, tilt[..., 0], tilt[..., 1]], -1))
    params = skeleton.clamp_params(params.to(skeleton.lower))
    out = skeleton(params)
    names = list(load_keypoint_format("h36m17").keypoints)
    kp = keypoints_from_fk(skeleton, out.global_rotations, out.positions, names)
    return HoldoutClips(params=params, keypoints=kp, global_rotations=out.global_rotations,
                        straight=straight.to(params.device))
