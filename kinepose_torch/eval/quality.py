"""How good a fit is, from the fit itself: :class:`FitQuality` (``FitResult.quality``).

Real data have no ground-truth orientation, so a fit is judged the way OpenSim's IK reports
marker errors and SmoothNet-style evaluations report acceleration error:

* **link-direction error** per frame and link: the angle between each chain link and its
  keypoint link (the figure the fit minimises), with the worst frames and links;
* **ROM bounds**: per joint, the fraction of frames in which one of its DOFs sits on a ROM
  bound — a chain too tight for the subject, or keypoints that are wrong;
* **input bone-length spread**: per link, the coefficient of variation of the keypoint
  distance over frames (a rigid body has 0; lifters ~0.02-0.1);
* **jitter**: mean ``|Δ²|`` of root-relative joint positions (mm/frame²; the input's scaled
  to the chain's size) and of the joint angles (deg/frame²), for input and output; with the
  frame rate also per s²; with ground-truth positions SmoothNet's Accel error;
* **repairs**: keypoints rejected as outliers, frames bridged (no keypoint observed), far
  jumps left in the motion, how the solver stopped.

:func:`evaluate_fit` computes it (pure: nothing is changed); :class:`QualityThresholds` holds
the named thresholds of its warnings, each with advice. The text, JSON and table forms are in
:mod:`.quality_report`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import torch

from ..core.rotations import angle_between
from ..core.units import UNIT_M
from ..ik.gaps import bridged_frames
from ..ik.objective import link_vectors
from ..keypoints.subject_scale import ANKLE_HEIGHT_FRACTION
from .jitter import accel_error, mean_jitter
from .metrics import far_jumps, on_bound
from .quality_warnings import QualityThresholds, QualityWarning, quality_warnings

__all__ = ["FitQuality", "QualityThresholds", "QualityWarning", "evaluate_fit",
           "ON_BOUND_TOL", "standing_height"]

ON_BOUND_TOL = 1e-4
"""Radians: a DOF this close to a ROM bound counts as on it."""


@dataclass(frozen=True)
class FitQuality:
    """The quality report of one fitted clip (see the module doc).

    Attributes:
        frames: ``T``.
        num_keypoints: ``K``, keypoints per frame of the input compared.
        fps: Frame rate used for the per-second figures (``None``: unknown).
        link_names: ``L`` names ``"Parent->Child"`` of the chain links compared.
        link_error_deg: ``(T, L)`` link-direction error, degrees (NaN: keypoint missing).
        frame_error_deg: ``(T,)`` mean over the observed links (NaN: none observed).
        mean_link_error_deg: Mean of ``frame_error_deg`` over observed frames.
        worst_frames: Up to ``top_k`` ``(frame, degrees)``, worst first.
        worst_links: Up to ``top_k`` ``(link, mean degrees, worst frame, its degrees)``.
        rom_bound_fraction: Joint name -> fraction of frames with a DOF on a ROM bound
            (joints with DOFs).
        frames_on_bound: Frames with any DOF on a bound.
        frames_on_bound_fraction: Their fraction of the frames.
        frames_on_bound_per_dof: Parameter name -> its frames on a bound (those ever on one).
        untargeted_joints: Joints with DOFs but no keypoint of their own (kinepose19: the
            lower spine and the clavicles), set only through their children's links: a
            bound is their usual answer, so they do not warn.
        bone_length_cv: Input link name -> coefficient of variation of its length.
        input_jitter_mm: Input keypoints (root-relative, at the chain's size), mm/frame².
        output_jitter_mm: Fitted joints (root-relative), mm/frame².
        output_jitter_deg: Fitted joint angles (non-root DOFs), deg/frame².
        accel_error_mm: SmoothNet's Accel error against ground truth, mm/frame² (``None``:
            no ground truth).
        outliers: Keypoints rejected as outliers (frame-keypoint pairs).
        outlier_keypoints: Keypoint name -> how many of its detections were rejected.
        outlier_list: The first 100 rejected ``(frame, keypoint name)`` pairs, in time order.
        frames_bridged: Frames without any observed joint (filled by the temporal term).
        joints_bridged_fraction: Fraction of joint-frames not observed.
        far_jumps: Steps where a joint turns > 90 deg while its links barely move.
        stop_reason: How the solver stopped (worst over the solves).
        subject_height_m: Standing height of the chain (``None``: its units unknown).
        warnings: The findings, each with advice (:class:`QualityWarning`).
        thresholds: The :class:`QualityThresholds` the warnings used.
    """

    frames: int
    num_keypoints: int
    fps: float | None
    link_names: tuple[str, ...]
    link_error_deg: torch.Tensor = field(repr=False)
    frame_error_deg: torch.Tensor = field(repr=False)
    mean_link_error_deg: float
    worst_frames: tuple[tuple[int, float], ...]
    worst_links: tuple[tuple[str, float, int, float], ...]
    rom_bound_fraction: dict[str, float]
    frames_on_bound: int
    frames_on_bound_fraction: float
    frames_on_bound_per_dof: dict[str, int]
    untargeted_joints: tuple[str, ...]
    bone_length_cv: dict[str, float]
    input_jitter_mm: float
    output_jitter_mm: float
    output_jitter_deg: float
    accel_error_mm: float | None
    outliers: int
    outlier_keypoints: dict[str, int]
    outlier_list: tuple[tuple[int, str], ...]
    frames_bridged: int
    joints_bridged_fraction: float
    far_jumps: int
    stop_reason: str
    subject_height_m: float | None
    warnings: tuple[QualityWarning, ...]
    thresholds: QualityThresholds = field(default_factory=QualityThresholds, repr=False)

    @property
    def ok(self) -> bool:
        """No warning."""
        return not self.warnings

    def per_second(self, per_frame2: float) -> float | None:
        """A per-frame² figure per s² (``None`` without a frame rate)."""
        return None if self.fps is None else per_frame2 * self.fps ** 2


def standing_height(skeleton: Any) -> float | None:
    """Standing height (metres) of a chain's rest pose: ankle-to-head height over
    ``1 - ANKLE_HEIGHT_FRACTION``; ``None`` when its units are not a length or it has no
    ankle and head joints."""
    units = skeleton.config.units
    names = list(skeleton.joint_names)
    ankles = [i for i, n in enumerate(names) if n.lower().startswith("ankle")]
    heads = [i for i, n in enumerate(names) if n.lower() == "head"]
    if units not in UNIT_M or not ankles or not heads:
        return None
    z = torch.as_tensor(skeleton.rest_positions, dtype=torch.float64).cpu()[:, 2]
    above = float(z[heads[0]] - z[ankles].min()) * UNIT_M[units]
    return above / (1.0 - ANKLE_HEIGHT_FRACTION)


def _nanmean(x: torch.Tensor) -> float:
    x = x[torch.isfinite(x)]
    return float(x.mean()) if x.numel() else math.nan


def _joint_names(sk, pairs: torch.Tensor) -> list[str]:
    return [f"{sk.joint_names[a]}->{sk.joint_names[b]}" for a, b in pairs.tolist()]


def _bound_use(params: torch.Tensor, sk) -> tuple[dict[str, float], int, dict[str, int]]:
    """Per joint the fraction of frames with a DOF on a ROM bound; the frames with any DOF
    on one; per DOF (those ever on one) its frames on a bound."""
    at = on_bound(params, sk, ON_BOUND_TOL)  # (T, P)
    owner = [own[0][0] for own in sk.param_owners]
    per_joint: dict[str, float] = {}
    for j in sorted(set(owner)):
        cols = [p for p, o in enumerate(owner) if o == j]
        per_joint[sk.joint_names[j]] = float(at[:, cols].any(-1).to(torch.float64).mean())
    per_dof = {n: int(c) for n, c in zip(sk.param_names, at.sum(0).tolist(), strict=True) if c}
    return per_joint, int(at.any(-1).sum()), per_dof


def _size_factor(pos_links: torch.Tensor, kp_links: torch.Tensor) -> float:
    """Median ratio of chain to keypoint link lengths (input scale -> chain units)."""
    a = torch.linalg.vector_norm(pos_links, dim=-1)
    b = torch.linalg.vector_norm(kp_links, dim=-1)
    r = a / b
    r = r[torch.isfinite(r) & (b > 0)]
    return float(r.median()) if r.numel() else math.nan


def evaluate_fit(result: Any, keypoints: torch.Tensor | None = None,
                 keypoint_names: list[str] | tuple[str, ...] | None = None, *,
                 fps: float | None = None, ground_truth: torch.Tensor | None = None,
                 outliers: torch.Tensor | None = None, assumed_units: str | None = None,
                 thresholds: QualityThresholds | None = None) -> FitQuality:
    """The quality report of one fitted sequence.

    Args:
        result: A one-sequence :class:`~kinepose_torch.ik.result.FitResult` (``T`` frames).
        keypoints: ``(T, K, 3)`` the keypoints the fit consumed (default the result's own,
            ``result.keypoints``), any scale.
        keypoint_names: Their ``K`` names (default the result's).
        fps: Frame rate, for per-second figures.
        ground_truth: optional ``(T, J, 3)`` true joint positions in the chain's units.
        outliers: ``(T, K)`` bool, keypoints rejected as outliers (default the result's).
        assumed_units: How the input's units were decided (e.g. ``"m (--units)"``); given,
            a chain whose standing height lies outside ``thresholds.subject_height_m`` warns.
        thresholds: :class:`QualityThresholds` (default its defaults).
    Returns:
        :class:`FitQuality`.
    Raises:
        ValueError: a batched result, or no keypoints to compare with.
    """
    th = thresholds or QualityThresholds()
    if result.params.dim() != 2:
        raise ValueError(f"result: one sequence expected, got leading dims "
                         f"{tuple(result.params.shape[:-2])}; index the batch first")
    kp = result.keypoints if keypoints is None else keypoints
    names = result.keypoint_names if keypoint_names is None else keypoint_names
    if kp is None or names is None:
        raise ValueError("keypoints: the result carries none; pass keypoints= and "
                         "keypoint_names=")
    sk = result.skeleton
    pos = result.positions.detach().to(torch.float64)
    kp = torch.as_tensor(kp).detach().to(device=pos.device, dtype=torch.float64)
    t_n = pos.shape[0]
    if kp.shape[0] != t_n:
        raise ValueError(f"keypoints: {kp.shape[0]} frames for a fit of {t_n}")
    targets = sk.target_indices(list(names)).to(pos.device)
    pairs = sk.local_pairs.to(pos.device)
    kp_pairs = targets[pairs]
    pl, kl = link_vectors(pos, pairs), link_vectors(kp, kp_pairs)
    ok = torch.isfinite(kl).all(-1)
    err = torch.rad2deg(angle_between(pl, torch.nan_to_num(kl)))
    err = torch.where(ok, err, torch.full_like(err, math.nan))  # (T, L)
    n_obs = ok.sum(-1)
    frame_err = torch.where(n_obs > 0, torch.nan_to_num(err).sum(-1) / n_obs.clamp_min(1),
                            torch.full_like(err[:, 0], math.nan))
    link_names = tuple(_joint_names(sk, pairs))
    fe = torch.nan_to_num(frame_err, nan=-1.0)
    order = torch.argsort(fe, descending=True)[:th.top_k]
    worst_frames = tuple((int(t), float(frame_err[t])) for t in order if fe[t] >= 0)
    link_mean = torch.stack([torch.nanmean(err[:, i]) for i in range(err.shape[1])])
    links = torch.argsort(torch.nan_to_num(link_mean, nan=-1.0), descending=True)[:th.top_k]
    worst_links = []
    for i in links.tolist():
        if not math.isfinite(float(link_mean[i])):
            continue
        t = int(torch.argmax(torch.nan_to_num(err[:, i], nan=-1.0)))
        worst_links.append((link_names[i], float(link_mean[i]), t, float(err[t, i])))
    rom, on_bound_frames, dof_frames = _bound_use(result.params.detach(), sk)
    lengths = torch.linalg.vector_norm(kl, dim=-1)  # (T, L)
    cv = {}
    for i, n in enumerate(link_names):
        x = lengths[:, i][torch.isfinite(lengths[:, i])]
        cv[n] = float(x.std() / x.mean()) if x.numel() > 1 and float(x.mean()) > 0 else math.nan
    mm = UNIT_M.get(sk.config.units, 1.0) * 1000.0
    root_kp = kp[:, targets[0]] if int(targets[0]) >= 0 else torch.nanmean(kp, dim=1)
    used = sorted({int(k) for k in kp_pairs.flatten().tolist()})
    kp_rel = (kp[:, used] - root_kp[:, None]) * _size_factor(pl, kl) * mm
    pos_rel = (pos - pos[:, :1]) * mm
    dof = [p for p, own in enumerate(sk.param_owners) if own[0][0] != 0]
    angles = torch.rad2deg(result.params.detach().to(torch.float64)[:, dof])
    acc = None
    if ground_truth is not None:
        gt = torch.as_tensor(ground_truth).to(pos)
        if tuple(gt.shape) != tuple(pos.shape):
            raise ValueError(f"ground_truth: expected shape {tuple(pos.shape)}, got "
                             f"{tuple(gt.shape)}")
        acc = accel_error(pos_rel, (gt - gt[:, :1]) * mm)
    out_mask = getattr(result, "outliers", None) if outliers is None else outliers
    per_kp: dict[str, int] = {}
    found: list[tuple[int, str]] = []
    if out_mask is not None:
        mask = torch.as_tensor(out_mask).reshape(t_n, -1)
        per_kp = {str(names[k]): int(c) for k, c in enumerate(mask.sum(0).tolist()) if c}
        found = [(int(t), str(names[k])) for t, k in mask.nonzero()[:100].tolist()]
    observed = getattr(result, "observed", None)
    bridged, joint_gap = 0, 0.0
    if observed is not None:
        obs = observed.reshape(t_n, -1)
        bridged = bridged_frames(obs)
        joint_gap = float((~obs).to(torch.float64).mean())
    jumps = int(far_jumps(result.global_rotations.detach(), kp.to(result.global_rotations),
                          sk, targets).sum()) if t_n > 1 else 0
    height = standing_height(sk) if assumed_units is not None else None
    q = dict(frames=t_n, num_keypoints=int(kp.shape[1]), fps=fps, link_names=link_names,
             link_error_deg=err, frame_error_deg=frame_err, mean_link_error_deg=_nanmean(frame_err),
             worst_frames=worst_frames, worst_links=tuple(worst_links),
             rom_bound_fraction=rom, frames_on_bound=on_bound_frames,
             frames_on_bound_fraction=on_bound_frames / max(t_n, 1),
             frames_on_bound_per_dof=dof_frames,
             untargeted_joints=tuple(n for n in rom if n not in sk.config.targets),
             bone_length_cv=cv,
             input_jitter_mm=mean_jitter(kp_rel), output_jitter_mm=mean_jitter(pos_rel),
             output_jitter_deg=mean_jitter(angles, vector=False), accel_error_mm=acc,
             outliers=sum(per_kp.values()), outlier_keypoints=per_kp,
             outlier_list=tuple(found), frames_bridged=bridged,
             joints_bridged_fraction=joint_gap, far_jumps=jumps,
             stop_reason=str(result.stop_reason), subject_height_m=height)
    stuck = getattr(result, "local_minimum", None)
    excess = getattr(result, "frame_fit_excess", None)
    far = None
    if excess is not None:
        e = torch.rad2deg(excess.detach().reshape(-1).to(torch.float64))
        far = (int((e > 3.0).sum()), float(e.max()) if e.numel() else 0.0)
    advice = quality_warnings(q, th, assumed_units=assumed_units,
                              stuck=None if stuck is None else bool(stuck.any()), excess=far)
    return FitQuality(**q, warnings=tuple(advice), thresholds=th)
