"""Synthetic motion in the paper's assessment protocol (KinePose, IMVIP 2022, Sec. 3.3.4).

The paper's generator was never published; this one follows every stated property:

* Sequences of ``frames`` (30) frames, all angles inside the ROM box (strictly, with a margin
  of 2 % of each range), three speeds: the largest change of any Cardan angle between two
  frames is exactly ``pi/500`` (a), ``pi/200`` (b) or ``pi/70`` (c).
* Each angle follows a smooth trajectory, a sum of three random sinusoids (0.2 to 1.2 cycles
  per 30 frames), affinely scaled so that its largest per-frame step is ``u * limit`` with
  ``u ~ U(0.25, 1)`` (less where the ROM is too narrow for that amplitude) and placed at a
  random offset inside its range. One "lead" angle per sequence (a wide-ROM angle that is
  not a knee or elbow) gets ``u = 1``, so the measured maximum equals the limit.
* "Bent" sequences keep knees and elbows at least ``bend_min`` (0.3 rad) from straight.
  Each has an "extended & bent" twin, identical except that knees and elbows are 0 (straight)
  in the phases 3 extended / 9 bent / 6 extended / 9 bent / 3 extended frames (scaled to
  other lengths). Entering and leaving an extended phase is a prescribed jump, the only
  place where a per-frame change exceeds the limit.
* The root turns too: heading (any start), pitch and roll (within +-0.25 rad) follow the same
  kind of trajectories and speed bound; the root parameters are the rotation vector of
  ``Rz(yaw) Ry(pitch) Rx(roll)``, unwrapped in time (a norm may exceed pi).

Keypoints are the FK joint positions of the ground truth (GT) in Human3.6M-17 order, in the
skeleton's frame (Z up, X forward) and units (m). Keypoint 9 ("Nose") has no chain joint: it
is a point rigidly carried by the head segment (the Neck joint's frame), at rest halfway from
Neck to Head and 0.9 head-segment lengths forward. The solver must see ``keypoints`` only.

Optional realism (off by default): Gaussian keypoint noise, per-frame limb-length jitter
(directions kept, lengths scaled by ``1 + N(0, jitter)`` per link and frame) and a global
scale; a direction-only solver is blind to the last.

All randomness comes from the caller's ``torch.Generator`` (default: a CPU generator seeded
with ``seed``); the paper set and the ablation set draw from different child streams.

Keypoint synthesis (:func:`keypoints_from_fk`, the Nose point, the optional realism) lives in
:mod:`.synthetic_keypoints` and is re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import torch

from ..core.rotations import euler_to_rotmat, rotmat_to_unitquat
from ..core.skeleton import Skeleton
from ..keypoints.formats import load_keypoint_format
from .synthetic_keypoints import keypoints_from_fk, realistic_keypoints

#: The paper's algorithms by name -> :meth:`~kinepose_torch.KinePose.fit` keywords (1a, 1b:
#: frame mode cold / warm; 2_M: patches of M frames; seq: the whole clip).
PAPER_ALGORITHMS: dict[str, dict] = {
    "1a": {"mode": "frame", "warm_start": False},
    "1b": {"mode": "frame", "warm_start": True},
    "2_3": {"mode": "patch", "patch_size": 3},
    "2_5": {"mode": "patch", "patch_size": 5},
    "seq": {"mode": "sequence"},
}

__all__ = [
    "PAPER_ALGORITHMS",
    "SPEEDS",
    "EXTENDED_PHASES",
    "SyntheticSet",
    "root_rotvecs",
    "paper_sequences",
    "ablation_sequences",
    "generate_sequences",
    "extended_phase_mask",
    "hinge_params",
    "keypoints_from_fk",
]

#: Largest per-frame Cardan angle change of each speed, radians/frame.
SPEEDS: dict[str, float] = {"a": math.pi / 500, "b": math.pi / 200, "c": math.pi / 70}
#: Extended / bent / extended / bent / extended phase lengths of a 30-frame sequence.
EXTENDED_PHASES: tuple[int, ...] = (3, 9, 6, 9, 3)

_STREAM_PAPER, _STREAM_ABLATION = 0x5EED_0001, 0x5EED_0002
_ROM_MARGIN = 0.02  # fraction of each ROM range kept free at both ends
_MIN_SPEED_FRACTION = 0.25  # u ~ U(_MIN_SPEED_FRACTION, 1) of the speed limit per angle
_ROOT_TILT = 0.25  # rad: root pitch and roll range +-_ROOT_TILT
_CYCLE_FRAMES = 30.0  # sinusoid frequencies are 0.2-1.2 cycles per this many frames


@dataclass
class SyntheticSet:
    """``S`` synthetic sequences of ``T`` frames with hidden ground truth.

    Attributes:
        keypoints: ``(S, T, K, 3)`` keypoints (H36M-17 order by default), skeleton units.
        gt_params: ``(S, T, P)`` GT parameters (radians; root = rotation vector).
        gt_local_rotations: ``(S, T, J, 3, 3)`` GT reorientations in each joint's rest frame.
        gt_global_rotations: ``(S, T, J, 3, 3)`` GT joint frames in the global frame.
        gt_positions: ``(S, T, J, 3)`` GT joint positions (before noise / jitter / scale).
        speed: ``S`` labels ``"a"``, ``"b"``, ``"c"``.
        kind: ``S`` labels ``"bent"`` or ``"extended"`` (extended & bent).
        max_step: ``(S,)`` measured largest per-frame change of any non-root angle of the
            bent motion (the extended twins' prescribed jumps excluded), radians.
        twin: ``(S,)`` long, index of the other member of a bent/extended pair (-1: none).
        extended_mask: ``(S, T)`` bool, frames with straight knees and elbows.
        keypoint_names: Names of the ``K`` keypoints.
    """

    keypoints: torch.Tensor
    gt_params: torch.Tensor
    gt_local_rotations: torch.Tensor
    gt_global_rotations: torch.Tensor
    gt_positions: torch.Tensor
    speed: list[str]
    kind: list[str]
    max_step: torch.Tensor
    twin: torch.Tensor
    extended_mask: torch.Tensor
    keypoint_names: tuple[str, ...]

    def __len__(self) -> int:
        return self.keypoints.shape[0]

    @property
    def frames(self) -> int:
        """Frames per sequence ``T``."""
        return self.keypoints.shape[1]

    def indices(self, speed: str | None = None, kind: str | None = None) -> list[int]:
        """Indices of the sequences with the given speed and/or kind label."""
        return [i for i in range(len(self)) if (speed is None or self.speed[i] == speed)
                and (kind is None or self.kind[i] == kind)]

    def subset(self, index: list[int] | torch.Tensor) -> SyntheticSet:
        """The sequences ``index`` (twin links that leave the subset become -1)."""
        idx = torch.as_tensor(index, dtype=torch.long).reshape(-1).tolist()
        remap = {old: new for new, old in enumerate(idx)}
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "twin":
                v = torch.tensor([remap.get(int(self.twin[i]), -1) for i in idx],
                                 dtype=torch.long, device=v.device)
            elif torch.is_tensor(v):
                v = v[torch.tensor(idx, dtype=torch.long, device=v.device)]
            elif isinstance(v, list):
                v = [v[i] for i in idx]
            out[f.name] = v
        return SyntheticSet(**out)

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None
           ) -> SyntheticSet:
        """A copy with floating tensors on ``device`` / in ``dtype``."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if torch.is_tensor(v):
                v = v.to(device=device, dtype=dtype) if v.is_floating_point() else v.to(device)
            out[f.name] = v
        return replace(self, **out)


def extended_phase_mask(frames: int, phases: tuple[int, ...] = EXTENDED_PHASES,
                        device: torch.device | str | None = None) -> torch.Tensor:
    """``(frames,)`` bool, True in the extended phases (even-numbered phases, from 0).

    Phase lengths are given for 30 frames and scaled (rounded) to ``frames``.
    """
    if frames < 1:
        raise ValueError(f"frames: must be >= 1, got {frames}")
    total = sum(phases)
    edges = [round(sum(phases[:i + 1]) * frames / total) for i in range(len(phases))]
    mask = torch.zeros(frames, dtype=torch.bool, device=device)
    start = 0
    for i, end in enumerate(edges):
        if i % 2 == 0:
            mask[start:end] = True
        start = end
    return mask


def hinge_params(skeleton: Skeleton) -> list[int]:
    """Parameters of straightening hinges (knees, elbows).

    A hinge is a one-DOF joint whose ROM has 0 (straight) as a bound.
    """
    out = []
    for j in range(1, skeleton.num_joints):
        idx = skeleton.param_index[j][skeleton.dof_mask[j]].tolist()
        if len(idx) == 1:
            p = idx[0]
            if float(skeleton.lower[p]) == 0.0 or float(skeleton.upper[p]) == 0.0:
                out.append(p)
    return out


def _smooth_signals(shape: tuple[int, ...], frames: int, g: torch.Generator) -> torch.Tensor:
    """``shape + (frames,)`` sums of 3 random sinusoids, 0.2-1.2 cycles per 30 frames."""
    kw: dict[str, Any] = dict(generator=g, dtype=torch.float64, device=g.device)
    amp = 0.5 + 0.5 * torch.rand(shape + (3, 1), **kw)
    freq = 0.2 + torch.rand(shape + (3, 1), **kw)
    phase = 2 * math.pi * torch.rand(shape + (3, 1), **kw)
    t = torch.arange(frames, dtype=torch.float64, device=g.device)
    return (amp * torch.sin(2 * math.pi * freq * t / _CYCLE_FRAMES + phase)).sum(-2)


def _fit_signals(sig: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor, vel: torch.Tensor,
                 g: torch.Generator) -> torch.Tensor:
    """Scale ``sig (N, T)`` to max step ``vel (N,)`` (less if wider than ``[lo, hi]``)."""
    step = (sig[:, 1:] - sig[:, :-1]).abs().amax(-1).clamp_min(1e-300)
    rng = (sig.amax(-1) - sig.amin(-1)).clamp_min(1e-300)
    scale = vel / step
    width = hi - lo
    scale = torch.where(scale * rng > width, width / rng, scale)
    slack = width - scale * rng
    u = torch.rand(sig.shape[0], generator=g, dtype=torch.float64, device=g.device)
    base = lo + u * slack
    return base[:, None] + scale[:, None] * (sig - sig.amin(-1, keepdim=True))


def root_rotvecs(yaw_pitch_roll: torch.Tensor) -> torch.Tensor:
    """``(N, T, 3)`` heading/pitch/roll to rotation vectors, continuous along ``T``.

    The unit quaternions' signs are made continuous in time (cumulative sign flips), then
    ``angle = 2 atan2(|v|, w)`` lies in ``[0, 2 pi]``: no jump where the angle crosses pi.
    """
    ypr = yaw_pitch_roll
    rot = euler_to_rotmat(torch.stack([ypr[..., 2], ypr[..., 1], ypr[..., 0]], -1), "xyz")
    q = rotmat_to_unitquat(rot)  # (N, T, 4) XYZW
    dots = (q[:, 1:] * q[:, :-1]).sum(-1)
    flips = torch.cat([torch.ones_like(dots[:, :1]), torch.where(dots < 0, -1.0, 1.0)], 1)
    q = q * torch.cumprod(flips, 1)[..., None]
    v, w = q[..., :3], q[..., 3]
    nv = v.norm(dim=-1, keepdim=True)
    ang = 2 * torch.atan2(nv, w[..., None])
    return torch.where(nv > 1e-12, v / nv.clamp_min(1e-12) * ang, 2 * v)


def generate_sequences(skeleton: Skeleton, speeds: list[str] | tuple[str, ...] = ("a", "b", "c"),
                       per_speed: int = 4, frames: int = 30, extended: bool = True,
                       generator: torch.Generator | None = None, seed: int = 0,
                       bend_min: float = 0.3, noise_std: float = 0.0,
                       limb_jitter: float = 0.0, scale: float | tuple[float, float] = 1.0,
                       keypoint_format: str = "h36m17", dtype: torch.dtype = torch.float64,
                       device: torch.device | str | None = None) -> SyntheticSet:
    """Random sequences in the paper's protocol (see module doc).

    Order: for each speed, ``per_speed`` bent sequences, then (with ``extended``) their
    ``per_speed`` extended & bent twins in the same order.

    Args:
        skeleton: The chain (its ROMs bound the motion).
        speeds: Speed labels (keys of :data:`SPEEDS`).
        per_speed: Bent sequences per speed.
        frames: Frames per sequence ``T`` (>= 2).
        extended: Also make the extended & bent twins.
        generator: Source of randomness (its device is used for drawing); default a CPU
            generator seeded with ``seed``.
        seed: Seed of the default generator.
        bend_min: Smallest knee / elbow flexion in bent frames, radians.
        noise_std: Keypoint noise standard deviation, skeleton units (before ``scale``).
        limb_jitter: Relative standard deviation of per-frame, per-link length jitter.
        scale: Global keypoint scale, or ``(lo, hi)`` for a uniform random scale per sequence.
        keypoint_format: Keypoint layout of ``keypoints``.
        dtype, device: Of the returned tensors (generation runs in float64).
    Returns:
        A :class:`SyntheticSet` with ``S = len(speeds) * per_speed * (2 if extended else 1)``.
    Raises:
        ValueError: bad speed label, ``frames < 2`` or ``per_speed < 1``, or no angle's ROM is
            wide enough to reach the speed limit.
    """
    bad = [s for s in speeds if s not in SPEEDS]
    if bad:
        raise ValueError(f"speeds: unknown labels {bad}; known: {sorted(SPEEDS)}")
    if frames < 2 or per_speed < 1:
        raise ValueError(f"frames (>= 2) / per_speed (>= 1): got {frames} / {per_speed}")
    g = generator if generator is not None else torch.Generator().manual_seed(seed)
    sk = Skeleton(skeleton.config, dtype=torch.float64)  # a float64 copy; caller's untouched
    n, p_count = len(speeds) * per_speed, sk.num_params
    lim = torch.tensor([SPEEDS[s] for s in speeds for _ in range(per_speed)],
                       dtype=torch.float64, device=g.device)

    lo, hi = sk.lower.clone(), sk.upper.clone()
    cardan = torch.isfinite(lo)
    margin = torch.where(cardan, _ROM_MARGIN * (hi - lo), torch.zeros_like(lo))
    lo, hi = lo + margin, hi - margin
    hinges = hinge_params(sk)
    for p in hinges:  # bent: keep away from straight (0)
        if float(sk.lower[p]) == 0.0:
            lo[p] = max(float(lo[p]), bend_min)
        else:
            hi[p] = min(float(hi[p]), -bend_min)
    lo = torch.where(cardan, lo, torch.zeros_like(lo))
    hi = torch.where(cardan, hi, torch.zeros_like(hi))

    sig = _smooth_signals((n, p_count), frames, g)
    step = (sig[..., 1:] - sig[..., :-1]).abs().amax(-1)
    need = lim[:, None] * (sig.amax(-1) - sig.amin(-1)) / step  # range at full speed
    cand = cardan.clone()
    cand[hinges] = False
    fits = cand[None] & (need <= (hi - lo)[None])
    if not bool(fits.any(-1).all()):
        raise ValueError(f"frames={frames}: no angle's ROM is wide enough for the speed limit")
    key = torch.rand((n, p_count), generator=g, dtype=torch.float64, device=g.device)
    lead = torch.where(fits, key, torch.full_like(key, -1.0)).argmax(-1)
    frac = _MIN_SPEED_FRACTION + (1 - _MIN_SPEED_FRACTION) * torch.rand(
        (n, p_count), generator=g, dtype=torch.float64, device=g.device)
    frac[torch.arange(n), lead] = 1.0
    vel = (lim[:, None] * frac).reshape(-1)
    params = _fit_signals(sig.reshape(n * p_count, frames), lo.repeat(n), hi.repeat(n), vel, g)
    params = params.reshape(n, p_count, frames).transpose(1, 2).contiguous()  # (n, T, P)

    # root: heading (free), pitch and roll (+-_ROOT_TILT), same speed bound
    rsig = _smooth_signals((n, 3), frames, g).reshape(n * 3, frames)
    rfrac = _MIN_SPEED_FRACTION + (1 - _MIN_SPEED_FRACTION) * torch.rand(
        (n * 3,), generator=g, dtype=torch.float64, device=g.device)
    rlo = torch.tensor([-math.pi, -_ROOT_TILT, -_ROOT_TILT], dtype=torch.float64,
                       device=g.device).repeat(n)
    ypr = _fit_signals(rsig, rlo, -rlo, lim.repeat_interleave(3) * rfrac, g)
    ypr = ypr.reshape(n, 3, frames).transpose(1, 2)
    params[..., ~cardan] = root_rotvecs(ypr)

    diffs = (params[:, 1:] - params[:, :-1]).abs()[..., cardan]
    max_step = diffs.amax(dim=(-1, -2))
    speed_labels = [s for s in speeds for _ in range(per_speed)]
    kind = ["bent"] * n
    twin = torch.full((n,), -1, dtype=torch.long)
    ext_mask = torch.zeros((n, frames), dtype=torch.bool)
    if extended:
        phase = extended_phase_mask(frames, device=g.device)
        ext = params.clone()
        ext[:, phase.nonzero()[:, 0][:, None], torch.tensor(hinges, device=g.device)] = 0.0
        order = [i for s in range(len(speeds)) for i in
                 list(range(s * per_speed, (s + 1) * per_speed)) +
                 list(range(n + s * per_speed, n + (s + 1) * per_speed))]
        params = torch.cat([params, ext])[order]
        max_step = torch.cat([max_step, max_step])[order]
        speed_labels = [(speed_labels + speed_labels)[i] for i in order]
        kind = [(kind + ["extended"] * n)[i] for i in order]
        twin = torch.tensor([(i + n) % (2 * n) for i in range(2 * n)])
        inv = torch.empty(2 * n, dtype=torch.long)
        inv[torch.tensor(order)] = torch.arange(2 * n)
        twin = inv[twin[torch.tensor(order)]]
        ext_mask = torch.cat([ext_mask, phase.cpu().expand(n, frames)])[order]

    fk = sk(params)
    names = load_keypoint_format(keypoint_format).keypoints
    kp = realistic_keypoints(sk, fk.global_rotations, fk.positions, names, g, noise_std,
                              limb_jitter, scale)
    f: dict[str, Any] = dict(device=device, dtype=dtype)
    return SyntheticSet(keypoints=kp.to(**f), gt_params=params.to(**f),
                        gt_local_rotations=fk.local_rotations.to(**f),
                        gt_global_rotations=fk.global_rotations.to(**f),
                        gt_positions=fk.positions.to(**f), speed=speed_labels, kind=kind,
                        max_step=max_step.to(**f), twin=twin.to(device),
                        extended_mask=ext_mask.to(device), keypoint_names=tuple(names))


def _child(generator: torch.Generator | None, seed: int, stream: int) -> torch.Generator:
    parent = generator if generator is not None else torch.Generator().manual_seed(seed)
    draw = int(torch.randint(0, 2**62, (1,), generator=parent, device=parent.device))
    return torch.Generator(device=parent.device).manual_seed(draw ^ stream)


def paper_sequences(skeleton: Skeleton, generator: torch.Generator | None = None,
                    frames: int = 30, seed: int = 0, dtype: torch.dtype = torch.float64,
                    device: torch.device | str | None = None, **options: Any) -> SyntheticSet:
    """The 24 assessment sequences: 3 speeds x {bent, extended & bent} x 4.

    Args:
        skeleton: The chain.
        generator: Caller's generator (a child stream is derived from it); default seeded
            with ``seed``.
        frames: Frames per sequence (paper: 30).
        dtype, device: Of the returned tensors.
        **options: ``bend_min``, ``noise_std``, ``limb_jitter``, ``scale``,
            ``keypoint_format`` of :func:`generate_sequences`.
    """
    return generate_sequences(skeleton, ("a", "b", "c"), 4, frames, True,
                              _child(generator, seed, _STREAM_PAPER), dtype=dtype,
                              device=device, **options)


def ablation_sequences(skeleton: Skeleton, generator: torch.Generator | None = None,
                       frames: int = 30, seed: int = 0, dtype: torch.dtype = torch.float64,
                       device: torch.device | str | None = None, **options: Any
                       ) -> SyntheticSet:
    """The 12 lambda-ablation sequences: per speed 2 bent + their 2 extended & bent twins.

    Drawn from a different child stream than :func:`paper_sequences` (same arguments).
    """
    return generate_sequences(skeleton, ("a", "b", "c"), 2, frames, True,
                              _child(generator, seed, _STREAM_ABLATION), dtype=dtype,
                              device=device, **options)
