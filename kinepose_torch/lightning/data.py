"""``KeypointDataModule``: keypoint clips as fixed-length windows with masks, for Lightning.

Sources (any mix):

* :class:`ClipSet` — a keypoint file or a folder of them in any format ``read_keypoints``
  reads (``.npy .npz .txt .csv .json .trc .c3d``), or BVH motion-capture files (``.bvh``: the
  joint positions as keypoints), each set with its own ``keypoint_format``, up / forward
  axis, units and fps.
* :class:`SyntheticClips` — the paper's synthetic protocol
  (:func:`kinepose_torch.eval.synthetic.generate_sequences`), with ground-truth rotations.

Every clip is converted to the skeleton frame (Z up, X forward, metres) and the canonical
H36M-17 layout (:func:`~kinepose_torch.keypoints.formats.to_canonical`), cut into windows of
``window`` frames (``stride`` apart; the last one edge-padded, ``mask`` marks real frames),
and split by clip — bent / extended twins of the synthetic protocol stay together — into
train / val / test with a seeded permutation.

:func:`corrupt_keypoints` imitates a lifter's errors for training a refiner: temporally
correlated noise (:func:`kinepose_torch.eval.noise.smooth_noise`: white noise smoothed by a
Gaussian of ``noise_frames`` frames, rescaled to ``noise_std``), a per-clip per-joint bias
and dropped detections (NaN). All draws come from a ``torch.Generator``: the training windows
from ``(seed, window index, draw count)`` (fresh noise every epoch, reproducible), validation
/ test windows from ``(seed, index)`` (fixed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from ..core.skeleton import load_skeleton
from ..eval.noise import smooth_noise
from ..keypoints.formats import CANONICAL_NAMES, as_format, to_canonical
from ..keypoints.reference_frames import to_skeleton_frame

__all__ = ["ClipSet", "SyntheticClips", "Corruption", "Clip", "corrupt_keypoints",
           "WindowDataset", "KeypointDataModule", "load_clips", "split_groups"]

_SPLITS = {"train": 1, "val": 2, "test": 3, "all": 4}
_KEYPOINT_SUFFIXES = (".npy", ".npz", ".txt", ".csv", ".json", ".trc", ".c3d", ".bvh")


@dataclass
class ClipSet:
    """A keypoint file, or a folder of them, with its dataset's conventions.

    Attributes:
        path: File or folder (a folder: every file with a keypoint suffix, sorted).
        keypoint_format: Layout of the keypoints (``kinepose formats``); for ``.bvh`` files
            a format naming the BVH joints (default ``cmu_bvh``).
        up_axis, forward_axis: Input axes (default: the format's).
        units: ``m``, ``cm``, ``mm`` or ``normalized`` (default: the file's, else the
            format's). BVH positions are multiplied by ``bvh_unit_m`` and are then metres.
        fps: Frame rate (default: the file's, else 50).
        key: ``.npz`` array name.
        bvh_unit_m: Metres per BVH offset unit (CMU files: 0.056444).
        max_frames: Keep at most this many frames of each clip.
    """

    path: str
    keypoint_format: str | None = None
    up_axis: str | None = None
    forward_axis: str | None = None
    units: str | None = None
    fps: float | None = None
    key: str | None = None
    bvh_unit_m: float = 0.056444
    max_frames: int | None = None


@dataclass
class SyntheticClips:
    """Synthetic sequences of the paper's protocol, with ground truth.

    Attributes:
        per_speed: Bent sequences per speed (each with an extended & bent twin if
            ``extended``).
        frames: Frames per sequence.
        speeds: Speed labels (``a``, ``b``, ``c``).
        extended: Also the extended & bent twins.
        seed: Seed of the generator.
        noise_std: Keypoint noise of the generator itself, metres (usually 0: use
            :class:`Corruption`).
        limb_jitter: Relative per-frame limb-length jitter.
    """

    per_speed: int = 8
    frames: int = 30
    speeds: list[str] = field(default_factory=lambda: ["a", "b", "c"])
    extended: bool = True
    seed: int = 0
    noise_std: float = 0.0
    limb_jitter: float = 0.0


@dataclass
class Corruption:
    """Lifter-like errors (see :func:`corrupt_keypoints`); all in metres and frames."""

    noise_std: float = 0.02
    noise_frames: float = 3.0
    bias_std: float = 0.01
    drop_prob: float = 0.02


@dataclass
class Clip:
    """One clip in the skeleton frame and canonical layout.

    Attributes:
        points: ``(T, 17, 3)`` float32 metres, NaN = missing.
        name: File name (and index) or ``synthetic:<i>``.
        group: Clips of one group go to the same split.
        fps: Frame rate.
        gt_global_rotations: ``(T, J, 3, 3)`` ground truth, or ``None``.
    """

    points: torch.Tensor
    name: str
    group: int
    fps: float = 50.0
    gt_global_rotations: torch.Tensor | None = None


def corrupt_keypoints(points: torch.Tensor, generator: torch.Generator, noise_std: float = 0.02,
                      noise_frames: float = 3.0, bias_std: float = 0.01,
                      drop_prob: float = 0.02) -> tuple[torch.Tensor, torch.Tensor]:
    """Add a lifter's kind of errors to keypoint sequences.

    Args:
        points: ``(..., T, K, 3)`` keypoints (metres).
        generator: Source of every random draw (on ``points``' device).
        noise_std: Standard deviation of the per-coordinate noise, metres.
        noise_frames: Its temporal correlation: white noise is smoothed along time by a
            Gaussian of this standard deviation in frames (0: white), normalised to keep
            ``noise_std``.
        bias_std: Standard deviation of a constant offset per sequence and keypoint, metres.
        drop_prob: Probability that a keypoint of a frame is not detected (NaN).
    Returns:
        ``(corrupted (..., T, K, 3), visible (..., T, K) bool)``; device and dtype of
        ``points``.
    Raises:
        ValueError: a negative parameter, ``drop_prob`` outside ``[0, 1)``, or ``points`` not
            ``(..., T, K, 3)``.
    """
    if points.dim() < 3 or points.shape[-1] != 3:
        raise ValueError(f"points: expected (..., T, K, 3), got {tuple(points.shape)}")
    for name, v in (("noise_std", noise_std), ("noise_frames", noise_frames),
                    ("bias_std", bias_std)):
        if not v >= 0:
            raise ValueError(f"{name}: must be >= 0, got {v}")
    if not 0 <= drop_prob < 1:
        raise ValueError(f"drop_prob: must be in [0, 1), got {drop_prob}")
    kw: dict[str, Any] = dict(generator=generator, device=points.device, dtype=points.dtype)
    *lead, T, K, _ = points.shape
    if noise_frames > 0:
        unit = smooth_noise(tuple(points.shape), -3, noise_frames, generator,
                            dtype=points.dtype, device=points.device)
    else:
        unit = torch.randn(tuple(points.shape), **kw)
    noise = unit * noise_std
    bias = torch.randn((*lead, 1, K, 3), **kw) * bias_std
    drop = torch.rand((*lead, T, K), **kw) < drop_prob
    visible = torch.isfinite(points).all(-1) & ~drop
    out = torch.where(visible.unsqueeze(-1), points + noise + bias,
                      torch.full_like(points, math.nan))
    return out, visible


def _mix(*parts: int) -> int:
    """A 62-bit seed from integers (SplitMix64-style), stable across processes."""
    x = 0x9E3779B97F4A7C15
    for p in parts:
        x = (x ^ (int(p) & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        x ^= x >> 31
    return x & (2**62 - 1)


class WindowDataset(Dataset):
    """Windows of ``window`` frames over clips; items are dicts of tensors.

    Item keys: ``points (W, 17, 3)`` (corrupted if ``corruption``; NaN = missing),
    ``clean (W, 17, 3)`` (the source keypoints), ``mask (W,)`` real frames, ``visible
    (W, 17)``, ``gt_global_rotations (W, J, 3, 3)`` (zeros without ground truth),
    ``has_gt ()``, ``clip ()`` and ``start ()``.

    Args:
        clips: The clips.
        window: Frames per window.
        stride: Frames between window starts (default ``window``).
        corruption: Lifter-like errors to add (``None``: none).
        seed: Seed of the corruption draws.
        fresh: New corruption at every access (training) instead of fixed per window.
        num_joints: ``J`` of the ground-truth rotations (for the zero placeholder).
    """

    def __init__(self, clips: list[Clip], window: int, stride: int | None = None,
                 corruption: Corruption | None = None, seed: int = 0, fresh: bool = False,
                 num_joints: int = 19):
        self.clips, self.window, self.stride = clips, window, stride or window
        self.corruption, self.seed, self.fresh = corruption, seed, fresh
        self.num_joints = num_joints
        self.index = [(c, s) for c, clip in enumerate(clips)
                      for s in range(0, max(clip.points.shape[0] - window, 0) + 1, self.stride)]
        for c, clip in enumerate(clips):  # a last, partial window covers the tail
            T = clip.points.shape[0]
            last = self.index[-1][1] if self.index and self.index[-1][0] == c else 0
            if T > window and last + window < T:
                self.index.append((c, T - window))
        self.index.sort()
        self._draws = [0] * len(self.index)

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        c, s = self.index[i]
        clip = self.clips[c]
        pts = clip.points[s:s + self.window]
        n = pts.shape[0]
        pad = self.window - n
        take = torch.cat([torch.arange(n), torch.full((pad,), n - 1)]) if pad else None
        clean = pts if take is None else pts[take]
        gt = clip.gt_global_rotations
        if gt is None:
            gt = clean.new_zeros((self.window, self.num_joints, 3, 3))
        else:
            gt = gt[s:s + self.window]
            gt = gt if take is None else gt[take]
        points, visible = clean, torch.isfinite(clean).all(-1)
        if self.corruption is not None:
            draw = self._draws[i] if self.fresh else 0
            self._draws[i] += 1
            g = torch.Generator().manual_seed(_mix(self.seed, i, draw))
            cc = self.corruption
            points, visible = corrupt_keypoints(clean, g, cc.noise_std, cc.noise_frames,
                                                cc.bias_std, cc.drop_prob)
        return {"points": points, "clean": clean, "mask": torch.arange(self.window) < n,
                "visible": visible, "gt_global_rotations": gt.to(clean.dtype),
                "has_gt": torch.tensor(clip.gt_global_rotations is not None),
                "clip": torch.tensor(c), "start": torch.tensor(s)}


def _files(cs: ClipSet) -> list[Path]:
    p = Path(cs.path)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in _KEYPOINT_SUFFIXES)
        if not files:
            raise ValueError(f"clips.path: {p}: no keypoint or BVH files "
                             f"({', '.join(_KEYPOINT_SUFFIXES)})")
        return files
    if not p.is_file():
        raise ValueError(f"clips.path: {p}: no such file or folder")
    return [p]


def check_clip_set(cs: ClipSet) -> None:
    """Fail early (before any work) on a missing path, unknown format, bad axes or units."""
    _files(cs)
    as_format(cs.keypoint_format or "h36m17")
    for name in ("up_axis", "forward_axis"):
        v = getattr(cs, name)
        if v is not None and v not in ("x", "y", "z", "-x", "-y", "-z"):
            raise ValueError(f"clips.{name}: one of x, y, z, -x, -y, -z; got {v!r}")
    if cs.units is not None and cs.units not in ("m", "cm", "mm", "normalized"):
        raise ValueError(f"clips.units: one of m, cm, mm, normalized; got {cs.units!r}")


def _read_clip(path: Path, cs: ClipSet) -> tuple[np.ndarray, float]:
    """``(points (T, 17, 3) canonical metres, fps)`` of one file."""
    if path.suffix.lower() == ".bvh":
        from ..io.bvh import read_bvh

        fmt = as_format(cs.keypoint_format or "cmu_bvh")
        motion = read_bvh(path)
        names = list(motion.joint_names)
        lack = [n for n in fmt.keypoints if n not in names]
        if lack:
            raise ValueError(f"{path}: BVH lacks joints of format {fmt.name!r}: {lack[:5]}")
        pos = motion.joint_positions()[:, [names.index(n) for n in fmt.keypoints]]
        pts = to_skeleton_frame(pos * cs.bvh_unit_m, cs.up_axis, cs.forward_axis, "m", fmt=fmt)
        fps = cs.fps or motion.fps
    else:
        from ..io.readers import read_keypoints

        fmt = as_format(cs.keypoint_format or "h36m17")
        raw, meta = read_keypoints(path, fmt, key=cs.key)
        pts = to_skeleton_frame(raw, cs.up_axis, cs.forward_axis, cs.units or meta.get("units"),
                                fmt=fmt)
        fps = cs.fps or meta.get("fps") or 50.0
    pts = to_canonical(np.asarray(pts, dtype=np.float64), fmt)
    if cs.max_frames is not None:
        pts = pts[:cs.max_frames]
    return pts, float(fps)


def load_clips(clip_sets: list[ClipSet], synthetic: SyntheticClips | None,
               skeleton: str = "kinepose19") -> list[Clip]:
    """All clips of the sources, in order (files sorted per set, then synthetic)."""
    clips: list[Clip] = []
    for cs in clip_sets:
        for f in _files(cs):
            pts, fps = _read_clip(f, cs)
            clips.append(Clip(torch.as_tensor(pts, dtype=torch.float32), f.name, len(clips),
                              fps))
    if synthetic is not None:
        from ..eval.synthetic import generate_sequences

        sk = load_skeleton(skeleton, dtype=torch.float64)
        data = generate_sequences(sk, tuple(synthetic.speeds), synthetic.per_speed,
                                  synthetic.frames, synthetic.extended,
                                  torch.Generator().manual_seed(synthetic.seed),
                                  noise_std=synthetic.noise_std,
                                  limb_jitter=synthetic.limb_jitter)
        kp = data.keypoints  # generated in the H36M-17 (canonical) layout
        base = len(clips)
        for i in range(len(data)):
            pair = min(i, int(data.twin[i])) if int(data.twin[i]) >= 0 else i
            clips.append(Clip(kp[i].float(), f"synthetic:{i}:{data.speed[i]}:{data.kind[i]}",
                              base + pair, 50.0, data.gt_global_rotations[i].float()))
    return clips


def split_groups(groups: list[int], fractions: tuple[float, float], seed: int
                 ) -> tuple[list[int], list[int], list[int]]:
    """Indices of (train, val, test) items, whole groups per split, seeded.

    Args:
        groups: Group id of each item.
        fractions: ``(val, test)`` fractions of the groups (rounded; at least one group each
            when the fraction is positive and there are enough groups).
        seed: Seed of the permutation.
    """
    ids = sorted(set(groups))
    perm = torch.randperm(len(ids), generator=torch.Generator().manual_seed(seed)).tolist()
    order = [ids[i] for i in perm]
    n_val, n_test = (max(1, round(f * len(ids))) if f > 0 else 0 for f in fractions)
    if n_val + n_test >= len(ids):
        raise ValueError(f"val_fraction / test_fraction: leave no training clip "
                         f"({len(ids)} clip groups)")
    val, test = set(order[:n_val]), set(order[n_val:n_val + n_test])
    split: tuple[list[int], list[int], list[int]] = ([], [], [])
    for i, g in enumerate(groups):
        split[1 if g in val else 2 if g in test else 0].append(i)
    return split


class KeypointDataModule(L.LightningDataModule):
    """Keypoint windows from files, BVH and the synthetic protocol (see module doc).

    Args:
        clips: Keypoint / BVH file sets.
        synthetic: Synthetic sequences (with ground-truth rotations for MPJAS).
        skeleton: Skeleton of the synthetic motion (built-in name or YAML).
        window: Frames per window.
        stride: Frames between training windows (default ``window``).
        eval_stride: Frames between validation / test / predict windows (default
            ``window``: no overlap).
        batch_size: Windows per batch.
        val_fraction, test_fraction: Shares of clip groups held out.
        seed: Seed of the split, the shuffling and the corruption.
        corruption: Lifter-like errors added to ``points`` (train: fresh, val/test: fixed).
        num_workers: DataLoader workers.
    Raises:
        ValueError: no source, a missing path, unknown format, bad sizes — before any work.
    """

    def __init__(self, clips: list[ClipSet] | None = None,
                 synthetic: SyntheticClips | None = None, skeleton: str = "kinepose19",
                 window: int = 30, stride: int | None = None,
                 eval_stride: int | None = None, batch_size: int = 16,
                 val_fraction: float = 0.25, test_fraction: float = 0.0, seed: int = 0,
                 corruption: Corruption | None = None, num_workers: int = 0):
        super().__init__()
        self.clip_sets = list(clips or [])
        if not self.clip_sets and synthetic is None:
            raise ValueError("data: give clips (files / folders) and/or synthetic sequences")
        for cs in self.clip_sets:
            check_clip_set(cs)
        if window < 2:
            raise ValueError(f"window: at least 2 frames, got {window}")
        for name, st in (("stride", stride), ("eval_stride", eval_stride)):
            if st is not None and st < 1:
                raise ValueError(f"{name}: at least 1, got {st}")
        if batch_size < 1:
            raise ValueError(f"batch_size: at least 1, got {batch_size}")
        for name, f in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
            if not 0 <= f < 1:
                raise ValueError(f"{name}: must be in [0, 1), got {f}")
        self.synthetic, self.skeleton_name = synthetic, skeleton
        self.window, self.stride, self.batch_size = window, stride, batch_size
        self.eval_stride = eval_stride
        self.fractions = (val_fraction, test_fraction)
        self.seed, self.corruption, self.num_workers = seed, corruption, num_workers
        self.clips: list[Clip] | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.clips is not None:
            return
        self.clips = load_clips(self.clip_sets, self.synthetic, self.skeleton_name)
        self.num_joints = load_skeleton(self.skeleton_name).num_joints
        tr, va, te = split_groups([c.group for c in self.clips], self.fractions, self.seed)
        self.split = {"train": tr, "val": va, "test": te}

    def dataset(self, split: str) -> WindowDataset:
        """The windows of ``split`` (``train``, ``val``, ``test`` or ``all``)."""
        if split not in _SPLITS:
            raise ValueError(f"split: one of {list(_SPLITS)}, got {split!r}")
        self.setup()
        clips = self.clips or []
        idx = range(len(clips)) if split == "all" else self.split[split]
        stride = self.stride if split == "train" else self.eval_stride
        return WindowDataset([clips[i] for i in idx], self.window, stride,
                             self.corruption, _mix(self.seed, _SPLITS[split]),
                             fresh=split == "train", num_joints=self.num_joints)

    def _loader(self, split: str, shuffle: bool = False) -> DataLoader:
        g = torch.Generator().manual_seed(self.seed) if shuffle else None
        return DataLoader(self.dataset(split), batch_size=self.batch_size, shuffle=shuffle,
                          generator=g, num_workers=self.num_workers)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._loader("test" if self.split["test"] else "val")

    def predict_dataloader(self) -> DataLoader:
        return self._loader("all")

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """Names of the 17 canonical keypoints of every window."""
        return tuple(CANONICAL_NAMES)
