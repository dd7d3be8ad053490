"""Held-out evaluation of a 2D-to-3D lifter, raw and after KinePose IK.

:func:`lift_heldout` runs a lifter over whole held-out clips (one forward pass each);
:func:`pose_metrics` scores 3D poses against the truth; :class:`IKEvaluator` fits the chain to
them (``KinePose.fit``) and scores the fit. Units: millimetres, degrees, percent.

* ``mpjpe`` / ``pa_mpjpe`` (mm): root-relative / after a per-frame similarity.
* ``bone_cv`` (%): per chunk and bone, std / mean of its length over the frames; mean over
  bones and chunks.
* ``accel`` (mm/frame^2, SmoothNet's Accel error): mean over frames and joints of
  ``|a_pred - a_true|``, ``a_t = x_{t+1} - 2 x_t + x_{t-1}``.
* ``rom_frames`` (%): frames in which the pose leaves the chain's ROMs: a soft-ROM frame fit
  (``FitOptions(mode="frame", soft_rom=...)``, the box widened by pi/4) has a DOF more than
  ``rom_tol_deg`` past its bound.
Every metric is computed over the same frames: the clips cut into chunks of ``chunk`` frames
(the tail dropped; all chunks are fitted as one batch).

* after IK (``KinePose.fit``, sequence mode, default options): ``mpjas`` (deg)
  against the same fit of the true poses, ``link_error`` (deg) of the fitted chain against the
  true keypoints' link directions, and the pose metrics of the fit re-posed with the lifter's
  per-clip mean bone lengths (:func:`~.lifter_losses.rebuild`).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from ..core.skeleton import Skeleton
from ..eval.jitter import accel_error
from ..eval.metrics import link_direction_error, mpjas
from ..ik.fitter import KinePose
from ..ik.objective.terms import rom_excess
from ..ik.options import FitOptions
from ..keypoints.formats import CANONICAL_NAMES
from .lifter_losses import (
    bone_lengths,
    chain_keypoint_joints,
    edge_lengths,
    fit_directions,
    pa_mpjpe,
    rebuild,
)
from .lifter_model import TemporalLifter

__all__ = ["lift_heldout", "pose_metrics", "IKEvaluator", "truth_floor", "mean_spread"]


@torch.no_grad()
def lift_heldout(net: TemporalLifter, items: list[dict]) -> list[torch.Tensor]:
    """World-frame root-relative 3D of each held-out item ``(T, 17, 3)`` (m), eval mode."""
    was = net.training
    net.eval()
    try:
        return [net.lift_clip(it["input"]) @ it["rotation"] for it in items]
    finally:
        net.train(was)


def pose_metrics(preds: list[torch.Tensor], truths: list[torch.Tensor]) -> dict[str, float]:
    """``mpjpe``, ``pa_mpjpe`` (mm), ``bone_cv`` (%), ``accel`` (mm/frame^2) over clips.

    Args:
        preds, truths: Per clip ``(T, 17, 3)`` root-relative poses, metres, one frame.
    """
    err, pa, acc, n_f, n_a = 0.0, 0.0, 0.0, 0, 0
    cvs = []
    for p, t in zip(preds, truths, strict=True):
        p, t = p.double(), t.double()
        err += float((p - t).norm(dim=-1).mean(-1).sum())
        pa += float(pa_mpjpe(p, t).sum())
        n_f += p.shape[0]
        if p.shape[0] >= 3:
            acc += accel_error(p, t) * (p.shape[0] - 2)
            n_a += p.shape[0] - 2
        length = bone_lengths(p)
        cvs.append(float((length.std(0) / length.mean(0).clamp_min(1e-9)).mean()))
    return {"mpjpe": 1000 * err / n_f, "pa_mpjpe": 1000 * pa / n_f,
            "bone_cv": 100 * sum(cvs) / len(cvs), "accel": 1000 * acc / max(n_a, 1)}


class IKEvaluator:
    """The chain fitted to held-out poses, and the metrics that need a fit.

    Args:
        skeleton: The chain (float64 recommended for evaluation).
        truths: Per clip ``(T, 17, 3)`` true root-relative world poses (m).
        chunk: Frames per fitted chunk (clips are cut into whole chunks, the tail dropped,
            so that all chunks fit as one batch).
        max_chunks: At most this many chunks per clip (``None``: all).
        soft_rom: Weight of the soft-ROM fit of the ``rom_frames`` metric.
        rom_tol_deg: Excess past a bound that counts as a violation, degrees.
        truth_cache: A file holding the fit of the true poses (read if it exists, else
            written), so that several evaluators fit them once.
    """

    def __init__(self, skeleton: Skeleton, truths: list[torch.Tensor], chunk: int = 64,
                 max_chunks: int | None = None, soft_rom: float = 1.0,
                 rom_tol_deg: float = 5.0, truth_cache: str | Path | None = None):
        self.skeleton, self.chunk, self.max_chunks = skeleton, chunk, max_chunks
        self.soft_rom, self.rom_tol = soft_rom, math.radians(rom_tol_deg)
        self.fitter = KinePose(skeleton)
        self.joints = chain_keypoint_joints(skeleton)
        self.targets = skeleton.target_indices(list(CANONICAL_NAMES))
        self.truths = truths
        self.true_chunks, self.owner = self._chunks(truths)
        if self.true_chunks.shape[0] == 0:
            raise ValueError(f"truths: no clip has {chunk} frames (chunk)")
        cache = Path(truth_cache) if truth_cache is not None else None
        if cache is not None and cache.is_file():
            saved = torch.load(cache, weights_only=True)
            self.true_rotations, self.true_positions = saved["rotations"], saved["positions"]
            self.true_rom_frames = float(saved["rom_frames"])
        else:
            fit = self._fit(self.true_chunks)
            self.true_rotations, self.true_positions = fit.global_rotations, fit.positions
            self.true_rom_frames = self.rom_frames(list(self.true_chunks))
            if cache is not None:
                from ..io.atomic import atomic_path

                with atomic_path(cache, overwrite=True) as tmp:
                    torch.save({"rotations": self.true_rotations,
                                "positions": self.true_positions,
                                "rom_frames": self.true_rom_frames}, tmp)

    def _chunks(self, clips: list[torch.Tensor]) -> tuple[torch.Tensor, list[int]]:
        out, owner = [], []
        for i, c in enumerate(clips):
            n = c.shape[0] // self.chunk
            for k in range(n if self.max_chunks is None else min(n, self.max_chunks)):
                out.append(c[k * self.chunk:(k + 1) * self.chunk])
                owner.append(i)
        dt = self.skeleton.rest_positions.dtype
        if not out:
            return torch.zeros((0, self.chunk, len(CANONICAL_NAMES), 3), dtype=dt), owner
        return torch.stack(out).to(dt), owner

    def _fit(self, chunks: torch.Tensor):
        return self.fitter.fit(chunks, keypoint_format="h36m17", options=FitOptions())

    def rom_frames(self, clips: list[torch.Tensor]) -> float:
        """Percentage of frames with a DOF more than ``rom_tol_deg`` past its ROM."""
        pts = torch.cat(clips).to(self.skeleton.rest_positions.dtype)
        res = self.fitter.fit(pts, keypoint_format="h36m17",
                              options=FitOptions(mode="frame", soft_rom=self.soft_rom))
        excess = rom_excess(res.params, self.skeleton).abs().amax(-1)
        return 100 * float((excess > self.rom_tol).to(torch.float64).mean())

    def evaluate(self, preds: list[torch.Tensor], with_rebuilt_rom: bool = True
                 ) -> dict[str, dict[str, float]]:
        """``{"raw": ..., "ik": ...}`` metrics of the lifter's poses and of their IK.

        Args:
            preds: Per clip ``(T, 17, 3)`` root-relative world poses (m), as ``truths``.
            with_rebuilt_rom: Also the ``rom_frames`` of the re-posed fit (one more fit).
        """
        chunks, owner = self._chunks(preds)
        raw = pose_metrics(list(chunks), list(self.true_chunks))
        raw["rom_frames"] = self.rom_frames(list(chunks))
        fit = self._fit(chunks)
        ik = {"mpjas": math.degrees(float(mpjas(fit.global_rotations,
                                                self.true_rotations.to(fit.global_rotations),
                                                skeleton=self.skeleton))),
              "link_error": float(link_direction_error(
                  fit.positions, self.true_chunks, self.skeleton, self.targets).mean())}
        lengths = torch.stack([edge_lengths(preds[i].to(chunks)).mean(0) for i in owner])
        rebuilt = rebuild(fit_directions(fit.positions.to(chunks), self.joints),
                          lengths[:, None], chunks[..., 0, :])
        ik.update(pose_metrics(list(rebuilt), list(self.true_chunks)))
        if with_rebuilt_rom:
            ik["rom_frames"] = self.rom_frames(list(rebuilt))
        return {"raw": raw, "ik": ik}


def truth_floor(evaluator: IKEvaluator) -> dict[str, float]:
    """What the true poses themselves score: ``rom_frames`` (%), and after their IK the
    ``link_error`` (deg) and the re-posed ``mpjpe`` / ``pa_mpjpe`` (mm) — the floors of the
    metrics after IK (the chain cannot follow every real bone exactly)."""
    ev = evaluator
    chunks = ev.true_chunks
    pos = ev.true_positions.to(chunks)
    lengths = torch.stack([edge_lengths(ev.truths[i].to(chunks)).mean(0) for i in ev.owner])
    rebuilt = rebuild(fit_directions(pos, ev.joints), lengths[:, None], chunks[..., 0, :])
    out = {"rom_frames": ev.true_rom_frames,
           "link_error": float(link_direction_error(pos, chunks, ev.skeleton,
                                                    ev.targets).mean())}
    out.update({f"ik_{k}": v for k, v in pose_metrics(list(rebuilt), list(chunks)).items()})
    return out


def mean_spread(values: list[float]) -> tuple[float, float]:
    """``(mean, half the range)`` of per-seed values."""
    if not values:
        return math.nan, math.nan
    return sum(values) / len(values), (max(values) - min(values)) / 2
