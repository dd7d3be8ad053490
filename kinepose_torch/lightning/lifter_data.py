"""2D-to-3D lifting data from motion capture: random cameras, detector-like 2D errors.

Real motion capture (BVH clips, e.g. the Bandai-Namco set: ``<motion>_<style>_<take>.bvh``)
is read with :func:`~kinepose_torch.lightning.data.load_clips` into the skeleton frame (Z up,
metres) and the canonical H36M-17 layout. Clips are split **by motion and style**, never by
frame (:func:`split_motion_style`). Each window is seen by a static pinhole camera drawn at
random around the subject (:func:`random_cameras`; fresh per epoch for training, fixed per
window / clip for validation and test); its 2D keypoints (:func:`project`, normalised image
coordinates: 1 = half the image width) get detector-like errors (:func:`detector_noise`:
jitter, a per-keypoint bias, rare outliers, dropped detections). The 3D target is the
root-relative pose in the camera frame (VideoPose3D's convention), metres.

Every random draw takes a ``torch.Generator`` seeded from ``(seed, split, index, draw)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset

from ..eval.noise import smooth_noise
from .data import ClipSet, load_clips

__all__ = ["MotionClip", "CameraRig", "DetectorNoise", "LifterSplit", "load_motion_clips",
           "split_motion_style", "random_cameras", "project", "detector_noise",
           "LifterWindows", "LifterDataModule", "seed_of"]


@dataclass
class MotionClip:
    """One motion-capture clip.

    Attributes:
        points: ``(T, 17, 3)`` keypoints, skeleton frame (Z up), metres.
        name: File name.
        motion, style: From ``<motion>_<style>_<take>.bvh`` (``style="other"`` otherwise).
    """

    points: torch.Tensor
    name: str
    motion: str
    style: str


@dataclass
class CameraRig:
    """Where the random cameras stand (all uniform draws between the bounds).

    Attributes:
        distance: Metres from the subject's mean hip.
        elevation_deg: Degrees above the horizontal the camera looks down from.
        height: Metres of the point the camera looks at, above the ground (Z = 0).
        focal: Focal length in normalised image units (2.0: a 1000-px focal on a 1000-px
            wide image).
    """

    distance: tuple[float, float] = (3.5, 6.5)
    elevation_deg: tuple[float, float] = (-5.0, 25.0)
    height: tuple[float, float] = (0.8, 1.2)
    focal: float = 2.0


@dataclass
class DetectorNoise:
    """Detector-like 2D errors, normalised image units (0.002 = 1 px of a 1000-px image).

    Attributes:
        std: Per-frame jitter.
        smooth_frames: Temporal correlation of the jitter (Gaussian std, frames; 0: white).
        bias_std: Constant offset per window and keypoint.
        outlier_prob: Probability that a detection is far off (a swapped / confused part).
        outlier_std: Size of such an error.
        drop_prob: Probability that a detection is missing (input ``(0, 0, 0)``).
    """

    std: float = 0.006
    smooth_frames: float = 1.0
    bias_std: float = 0.004
    outlier_prob: float = 0.005
    outlier_std: float = 0.05
    drop_prob: float = 0.03


@dataclass
class LifterSplit:
    """Which motions and styles are held out (a clip is test if either matches).

    Attributes:
        test_motions: Motions held out entirely (every style).
        test_styles: Styles held out (every motion).
        val_styles: Styles for validation (of the remaining clips).
    """

    test_motions: list[str] = field(default_factory=lambda: ["guide", "slash"])
    test_styles: list[str] = field(default_factory=lambda: ["old", "proud", "childish"])
    val_styles: list[str] = field(default_factory=lambda: ["sad"])


def seed_of(*parts: int) -> int:
    """A 62-bit seed from integers (SplitMix64-style mixing), the same in every process."""
    x = 0x9E3779B97F4A7C15
    for p in parts:
        x = (x ^ (int(p) & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        x ^= x >> 31
    return x & (2**62 - 1)


def _motion_style(name: str) -> tuple[str, str]:
    parts = Path(name).stem.split("_")
    return (parts[0], parts[1]) if len(parts) >= 3 else (Path(name).stem, "other")


def load_motion_clips(path: str, keypoint_format: str = "bandai", bvh_unit_m: float = 0.01,
                      frame_step: int = 1, max_frames: int | None = None) -> list[MotionClip]:
    """Every BVH (or keypoint file) of ``path`` as :class:`MotionClip` s, sorted by name.

    Args:
        path: A folder or one file.
        keypoint_format: The format naming the file's joints (``bandai``, ``cmu_bvh``, ...).
        bvh_unit_m: Metres per BVH unit (Bandai: 0.01, CMU: 0.056444).
        frame_step: Keep every ``frame_step``-th frame (e.g. 4 for 120 fps CMU to 30 fps).
        max_frames: Keep at most this many frames (after the step).
    Raises:
        ValueError: a missing path or an unknown format (named).
    """
    if frame_step < 1:
        raise ValueError(f"frame_step: at least 1, got {frame_step}")
    clips = load_clips([ClipSet(path=path, keypoint_format=keypoint_format,
                                bvh_unit_m=bvh_unit_m)], None)
    out = []
    for c in clips:
        pts = c.points[::frame_step][:max_frames]
        motion, style = _motion_style(c.name)
        out.append(MotionClip(pts.nan_to_num(0.0), c.name, motion, style))
    return out


def split_motion_style(clips: list[MotionClip], split: LifterSplit) -> dict[str, list[int]]:
    """``{"train": [...], "val": [...], "test": [...]}`` clip indices by motion / style.

    Raises:
        ValueError: a split is empty.
    """
    out: dict[str, list[int]] = {"train": [], "val": [], "test": []}
    for i, c in enumerate(clips):
        if c.motion in split.test_motions or c.style in split.test_styles:
            out["test"].append(i)
        elif c.style in split.val_styles:
            out["val"].append(i)
        else:
            out["train"].append(i)
    for k, v in out.items():
        if not v:
            raise ValueError(f"split: no {k} clip (motions / styles {split})")
    return out


def random_cameras(target: torch.Tensor, rig: CameraRig, generator: torch.Generator
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Static cameras looking at ``target`` from a random direction.

    Args:
        target: ``(N, 3)`` points (metres, Z up) each camera's azimuth circles; the camera
            looks at their ``x, y`` at a random height of ``rig.height``.
        rig: Distance, elevation and height ranges.
        generator: Source of the draws (CPU).
    Returns:
        ``(R (N, 3, 3), centre (N, 3))``: camera coordinates are ``(X - centre) @ R.T``
        (x right, y down, z forward).
    """
    n, dt = target.shape[0], target.dtype

    def uniform(lo_hi: tuple[float, float]) -> torch.Tensor:
        lo, hi = lo_hi
        return lo + (hi - lo) * torch.rand(n, generator=generator, dtype=dt)

    az = 2 * math.pi * torch.rand(n, generator=generator, dtype=dt)
    el = torch.deg2rad(uniform(rig.elevation_deg))
    dist = uniform(rig.distance)
    look = torch.stack([target[:, 0], target[:, 1], uniform(rig.height)], -1)
    back = torch.stack([el.cos() * az.cos(), el.cos() * az.sin(), el.sin()], -1)
    centre = look + dist[:, None] * back
    fwd = -back
    up = torch.tensor([0.0, 0.0, 1.0], dtype=dt).expand_as(fwd)
    right = torch.linalg.cross(fwd, up)
    right = right / right.norm(dim=-1, keepdim=True)
    down = torch.linalg.cross(fwd, right)
    return torch.stack([right, down, fwd], -2), centre


def project(points: torch.Tensor, rotation: torch.Tensor, centre: torch.Tensor, focal: float
            ) -> tuple[torch.Tensor, torch.Tensor]:
    """Pinhole projection.

    Args:
        points: ``(N, T, K, 3)`` world points, metres.
        rotation, centre: ``(N, 3, 3)``, ``(N, 3)`` from :func:`random_cameras`.
        focal: Normalised focal length.
    Returns:
        ``(uv (N, T, K, 2) normalised image coordinates, camera points (N, T, K, 3) m)``.
    """
    cam = (points - centre[:, None, None]) @ rotation[:, None].transpose(-1, -2)
    depth = cam[..., 2:].clamp_min(1e-3)
    return focal * cam[..., :2] / depth, cam


def detector_noise(uv: torch.Tensor, noise: DetectorNoise, generator: torch.Generator
                   ) -> torch.Tensor:
    """Detector-like errors on 2D keypoints.

    Args:
        uv: ``(N, T, K, 2)`` clean normalised image coordinates.
        noise: Error sizes.
        generator: Source of the draws (CPU).
    Returns:
        ``(N, T, K, 3)``: noisy ``u, v`` and a visibility flag; dropped detections are
        ``(0, 0, 0)``.
    """
    g, dt = generator, uv.dtype
    shape = tuple(uv.shape)
    if noise.smooth_frames > 0:
        jitter = smooth_noise(shape, -3, noise.smooth_frames, g, dtype=dt)
    else:
        jitter = torch.randn(shape, generator=g, dtype=dt)
    out = uv + noise.std * jitter
    out = out + noise.bias_std * torch.randn((shape[0], 1, shape[2], 2), generator=g, dtype=dt)
    far = torch.rand(shape[:-1], generator=g, dtype=dt) < noise.outlier_prob
    out = out + far[..., None] * noise.outlier_std * torch.randn(shape, generator=g, dtype=dt)
    keep = (torch.rand(shape[:-1], generator=g, dtype=dt) >= noise.drop_prob).to(dt)
    return torch.cat([out * keep[..., None], keep[..., None]], -1)


class LifterWindows(Dataset):
    """Windows of ``window`` output frames over clips, each with its own camera.

    Item keys: ``input (window + R - 1, 17, 3)`` noisy 2D + visibility (edge-padded at the
    clip's ends), ``target (window, 17, 3)`` root-relative camera-frame 3D (m),
    ``rotation (3, 3)`` the camera's (world = camera @ rotation), ``clip ()``, ``start ()``.
    A batch is built at once (``__getitems__``: one gather, one camera and noise draw for all
    its windows), from a generator seeded by ``(seed, first index, draw)``: fresh draws per
    access for training, the same every time otherwise.

    Args:
        clips: The clips.
        window: Output frames per item.
        receptive_field: The lifter's (odd).
        rig, noise: Cameras and 2D errors.
        seed: Seed of the draws.
        stride: Frames between window starts (default ``window``).
        fresh: New camera and noise at every access (training), else fixed.
    """

    def __init__(self, clips: list[MotionClip], window: int, receptive_field: int,
                 rig: CameraRig, noise: DetectorNoise, seed: int = 0,
                 stride: int | None = None, fresh: bool = False):
        if window < 1 or receptive_field < 1 or receptive_field % 2 == 0:
            raise ValueError(f"window >= 1 and an odd receptive_field, got {window} / "
                             f"{receptive_field}")
        self.window, self.half = window, receptive_field // 2
        self.rig, self.noise, self.seed, self.fresh = rig, noise, seed, fresh
        step = stride or window
        self.index = torch.tensor([(c, s) for c, clip in enumerate(clips)
                                   for s in range(0, max(clip.points.shape[0] - window, 0) + 1,
                                                  step)], dtype=torch.long).reshape(-1, 2)
        self.points = torch.cat([c.points for c in clips])  # every clip's frames, in order
        lengths = torch.tensor([c.points.shape[0] for c in clips])
        self.offset, self.length = torch.cumsum(lengths, 0) - lengths, lengths
        self._draws = 0

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return self.__getitems__([i])[0]

    def __getitems__(self, indices: list[int]) -> list[dict[str, torch.Tensor]]:
        idx = torch.as_tensor(indices, dtype=torch.long)
        c, s = self.index[idx, 0], self.index[idx, 1]
        rel = torch.arange(-self.half, self.window + self.half)
        local = (s[:, None] + rel).clamp_min(0).minimum(self.length[c][:, None] - 1)
        world = self.points[self.offset[c][:, None] + local]  # (N, W + R - 1, K, 3)
        draw = self._draws if self.fresh else 0
        self._draws += 1
        g = torch.Generator().manual_seed(seed_of(self.seed, int(idx[0]), draw))
        core = world[:, self.half:world.shape[1] - self.half]
        rot, centre = random_cameras(core[:, :, 0].mean(1), self.rig, g)
        uv, cam = project(world, rot, centre, self.rig.focal)
        inp = detector_noise(uv, self.noise, g)
        cam = cam[:, self.half:cam.shape[1] - self.half]
        target = cam - cam[:, :, :1]
        return [{"input": inp[n], "target": target[n], "rotation": rot[n], "clip": c[n],
                 "start": s[n]} for n in range(idx.shape[0])]


class LifterDataModule(L.LightningDataModule):
    """Lifter windows from motion-capture clips (see the module doc).

    Args:
        path: Folder (or file) of the main clips.
        keypoint_format, bvh_unit_m: Of ``path`` (Bandai: ``bandai``, 0.01).
        extra_train: More clips for training only (e.g. the CMU BVH), or ``None``.
        extra_format, extra_unit_m, extra_frame_step: Of ``extra_train``.
        split: Held-out motions and styles.
        window: Output frames per training window.
        stride: Frames between training windows (default ``window``).
        receptive_field: The lifter's.
        batch_size: Windows per batch.
        rig, noise: Cameras and 2D errors.
        seed: Seed of the cameras, noise and shuffling.
        max_frames: Frames kept per clip (``None``: all).
    Raises:
        ValueError: a missing path, an unknown format or an empty split — before any work.
    """

    def __init__(self, path: str = "../shared/data/bandai", keypoint_format: str = "bandai",
                 bvh_unit_m: float = 0.01, extra_train: str | None = None,
                 extra_format: str = "cmu_bvh", extra_unit_m: float = 0.056444,
                 extra_frame_step: int = 4, split: LifterSplit | None = None, window: int = 16,
                 stride: int | None = None, receptive_field: int = 27, batch_size: int = 64,
                 rig: CameraRig | None = None, noise: DetectorNoise | None = None,
                 seed: int = 0, max_frames: int | None = None):
        super().__init__()
        for name, p in (("path", path), ("extra_train", extra_train)):
            if p is not None and not Path(p).exists():
                raise ValueError(f"data.{name}: {p}: no such file or folder")
        if batch_size < 1 or window < 1:
            raise ValueError(f"batch_size / window: at least 1, got {batch_size} / {window}")
        self.path, self.fmt, self.unit = path, keypoint_format, bvh_unit_m
        self.extra = (extra_train, extra_format, extra_unit_m, extra_frame_step)
        self.split_spec = split or LifterSplit()
        self.window, self.stride, self.rf = window, stride, receptive_field
        self.batch_size, self.seed, self.max_frames = batch_size, seed, max_frames
        self.rig, self.noise = rig or CameraRig(), noise or DetectorNoise()
        self.clips: list[MotionClip] | None = None
        self.split: dict[str, list[int]] = {}

    def setup(self, stage: str | None = None) -> None:
        if self.clips is not None:
            return
        clips = load_motion_clips(self.path, self.fmt, self.unit, max_frames=self.max_frames)
        self.split = split_motion_style(clips, self.split_spec)
        extra, fmt, unit, step = self.extra
        if extra is not None:
            more = load_motion_clips(extra, fmt, unit, step, self.max_frames)
            self.split["train"] += list(range(len(clips), len(clips) + len(more)))
            clips += more
        self.clips = clips

    def subset(self, split: str) -> list[MotionClip]:
        """The clips of ``split`` (``train``, ``val``, ``test``)."""
        self.setup()
        if split not in self.split:
            raise ValueError(f"split: one of {list(self.split)}, got {split!r}")
        return [(self.clips or [])[i] for i in self.split[split]]

    def dataset(self, split: str) -> LifterWindows:
        """Windows of ``split``: fresh draws for ``train``, fixed ones otherwise."""
        train = split == "train"
        return LifterWindows(self.subset(split), self.window, self.rf, self.rig, self.noise,
                             seed_of(self.seed, ("train", "val", "test").index(split)),
                             self.stride if train else None, fresh=train)

    def train_dataloader(self) -> DataLoader:
        g = torch.Generator().manual_seed(self.seed)
        return DataLoader(self.dataset("train"), batch_size=self.batch_size, shuffle=True,
                          generator=g, drop_last=True)

    def val_dataloader(self) -> DataLoader:
        return DataLoader(self.dataset("val"), batch_size=self.batch_size)

    def test_dataloader(self) -> DataLoader:
        return DataLoader(self.dataset("test"), batch_size=self.batch_size)

    def heldout_clips(self, split: str = "test", cameras: int = 1, chunk: int | None = None,
                      max_chunks: int | None = None) -> list[dict[str, torch.Tensor | str]]:
        """Held-out clips (or chunks of them), each seen by ``cameras`` fixed cameras.

        Args:
            split: ``val`` or ``test``.
            cameras: Cameras per clip / chunk.
            chunk: Cut each clip into chunks of this many frames (the tail dropped, clips
                shorter than a chunk left out), each with its own cameras aimed at the chunk's
                mean hip, as training windows are (``None``: whole clips, aimed at the clip's
                mean hip; a walking subject then crosses the view).
            max_chunks: At most this many chunks per clip.
        Returns:
            One dict per (clip or chunk, camera): ``input (T, 17, 3)`` noisy 2D, ``target
            (T, 17, 3)`` root-relative camera 3D (m), ``world (T, 17, 3)`` root-relative world
            3D (m), ``rotation (3, 3)``, ``name``.
        """
        out: list[dict[str, torch.Tensor | str]] = []
        for c, clip in enumerate(self.subset(split)):
            T = clip.points.shape[0]
            spans = [(0, T)] if chunk is None else [
                (k * chunk, (k + 1) * chunk) for k in range(T // chunk)][:max_chunks]
            for j, (a, b) in enumerate(spans):
                pts = clip.points[a:b]
                for k in range(cameras):
                    g = torch.Generator().manual_seed(seed_of(self.seed, 7, c, j, k))
                    rot, centre = random_cameras(pts[:, 0].mean(0, keepdim=True), self.rig, g)
                    uv, cam = project(pts[None], rot, centre, self.rig.focal)
                    out.append({"input": detector_noise(uv, self.noise, g)[0],
                                "target": cam[0] - cam[0, :, :1], "world": pts - pts[:, :1],
                                "rotation": rot[0], "name": f"{clip.name}@{a}#cam{k}"})
        return out
