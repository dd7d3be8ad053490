"""3D views and animations of a fit: the fitted skeleton over its keypoints.

Keypoints are drawn in the skeleton's frame: the fit sees link *directions*, so the keypoints
may come in any scale and offset. They are scaled by the ratio of mean link lengths (fitted
skeleton / keypoints, over all frames and the joint-to-nearest-targeted-ancestor links whose
ends both have a keypoint target) and translated per frame so the root's keypoint lands on the
fitted root (when the root has no target, the mean offset of the targeted joints is used).
No rotation is applied: the fitted root orientation already carries the keypoints' frame.
matplotlib is imported only inside the functions; files are written as in :mod:`.plot`.
"""

from __future__ import annotations

import contextlib
import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..core.progress import progress
from ..core.skeleton import Skeleton
from ..io.atomic import atomic_path
from ..keypoints.sides import body_side
from .plot_common import (
    IMAGE_SUFFIXES,
    SIDE_COLORS,
    check_array,
    check_nonempty,
    check_target,
    import_matplotlib,
    new_figure,
    save_figure,
    to_numpy,
)

__all__ = ["align_keypoints", "plot_pose_3d", "animate"]


# ---------------------------------------------------------------------------- 3D
def _links(skeleton: Skeleton, targets: np.ndarray | None) -> list[tuple[int, int]]:
    """(ancestor joint, joint) pairs whose ends both have a keypoint target."""
    if targets is None:
        return []
    pairs = []
    for j, p in enumerate(skeleton.parents):
        while p >= 0 and targets[p] < 0:
            p = skeleton.parents[p]
        if p >= 0 and targets[j] >= 0:
            pairs.append((p, j))
    return pairs


def _default_targets(skeleton: Skeleton, K: int) -> np.ndarray | None:
    fmt = skeleton.config.keypoint_format
    if fmt:
        from ..keypoints.formats import load_keypoint_format

        with contextlib.suppress(ValueError, OSError):
            names = load_keypoint_format(fmt).keypoints
            if len(names) == K:
                return np.asarray(skeleton.target_indices(list(names)).cpu())
    return np.arange(K) if K == skeleton.num_joints else None


def align_keypoints(skeleton: Skeleton, positions: torch.Tensor | np.ndarray,
                    keypoints: torch.Tensor | np.ndarray,
                    targets: torch.Tensor | np.ndarray | None = None) -> np.ndarray:
    """Scale and translate keypoints onto the fitted skeleton (see the module doc).

    Args:
        skeleton: The chain.
        positions: ``(T, J, 3)`` fitted joint positions, skeleton units.
        keypoints: ``(T, K, 3)`` keypoints in the skeleton's axes, any scale and offset.
        targets: ``(J,)`` keypoint index per joint (``-1``: none). Default: the skeleton's
            ``keypoint_format`` (H36M-17 for kinepose19) when ``K`` matches its size, else
            identity when ``K == J``. Pass it for any other layout of the same size.
    Returns:
        ``(T, K, 3)`` keypoints in skeleton units over the fit. Without targets they are
        scaled by RMS spread and centred on the skeleton's centroid.
    """
    J = skeleton.num_joints
    pos = check_array(positions, "positions", (None, J, 3))
    kp = check_array(keypoints, "keypoints", (pos.shape[0], None, 3))
    tg = _targets(skeleton, targets, kp.shape[1])
    if tg is None:
        c_kp, c_sk = np.nanmean(kp, axis=1, keepdims=True), pos.mean(axis=1, keepdims=True)
        s = np.sqrt(((pos - c_sk) ** 2).sum(-1).mean()) / np.sqrt(
            np.nanmean(((kp - c_kp) ** 2).sum(-1)))
        return (kp - c_kp) * s + c_sk
    links = _links(skeleton, tg)
    if links:
        a, b = np.array(links).T
        lk = np.linalg.norm(kp[:, tg[b]] - kp[:, tg[a]], axis=-1)  # (T, links)
        ok = np.isfinite(lk)
        ls = np.linalg.norm(pos[:, b] - pos[:, a], axis=-1)[ok].sum()  # same links and frames
        s = ls / lk[ok].sum() if ok.any() and lk[ok].sum() > 0 else 1.0
    else:
        s = 1.0
    has = np.flatnonzero(tg >= 0)
    off = pos[:, has] - s * kp[:, tg[has]]  # (T, n, 3) joint minus scaled keypoint
    with warnings.catch_warnings():  # all-NaN frames: nanmean warns, NaN is handled below
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(off, axis=1) if has.size else np.zeros((pos.shape[0], 3))
    root = off[:, 0] if has.size and has[0] == 0 else mean
    shift = np.where(np.isfinite(root), root, np.nan_to_num(mean))
    return s * kp + shift[:, None, :]


def _targets(skeleton: Skeleton, targets, K: int) -> np.ndarray | None:
    if targets is None:
        return _default_targets(skeleton, K)
    tg = np.asarray(to_numpy(targets)).astype(np.int64)
    if tg.shape != (skeleton.num_joints,) or tg.max() >= K or tg.min() < -1:
        raise ValueError(f"targets: expected ({skeleton.num_joints},) indices in -1..{K - 1}, "
                         f"got shape {tg.shape}")
    return tg


class _Scene:
    """Bones and keypoint lines of one 3D axis, updatable per frame (for animation)."""

    def __init__(self, ax, skeleton: Skeleton, links: list[tuple[int, int]], tg, with_kp: bool):
        self.links, self.tg = links, tg
        self.bones = [(p, j, ax.plot([], [], [], lw=2.6, color=SIDE_COLORS[body_side(
            skeleton.joint_names[j])])[0]) for j, p in enumerate(skeleton.parents) if p >= 0]
        self.joints = ax.plot([], [], [], "o", ms=3, color="0.1", label="fitted skeleton")[0]
        self.kp_lines = [ax.plot([], [], [], lw=1, color="tab:green", alpha=0.8)[0]
                         for _ in links] if with_kp else []
        self.kp = ax.plot([], [], [], "x", ms=4, color="tab:green",
                          label="keypoints (aligned)")[0] if with_kp else None

    def update(self, pos: np.ndarray, kp: np.ndarray | None) -> None:
        for p, j, line in self.bones:
            line.set_data_3d(*pos[[p, j]].T)
        self.joints.set_data_3d(*pos.T)
        if kp is not None and self.kp is not None:
            self.kp.set_data_3d(*kp.T)
            for (a, b), line in zip(self.links, self.kp_lines, strict=True):
                line.set_data_3d(*kp[[self.tg[a], self.tg[b]]].T)


def _limits(ax, pts: np.ndarray, elev: float, azim: float) -> None:
    """Equal aspect cube around all finite points ``(..., 3)``, Z up."""
    p = pts.reshape(-1, 3)
    p = p[np.isfinite(p).all(1)]
    if p.size == 0:
        p = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    c = 0.5 * (p.min(0) + p.max(0))
    r = 0.55 * float((p.max(0) - p.min(0)).max()) or 1.0
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x", fontsize=7, labelpad=-8)
    ax.set_ylabel("y", fontsize=7, labelpad=-8)
    ax.set_zlabel("z (up)", fontsize=7, labelpad=-8)
    ax.tick_params(labelsize=6, pad=-2)
    ax.locator_params(nbins=4)


def _pose_inputs(skeleton, positions, keypoints, targets):
    J = skeleton.num_joints
    pos = check_array(positions, "positions", (None, J, 3))
    if keypoints is None:
        return pos, None, None, []
    kp_raw = check_array(keypoints, "keypoints", (pos.shape[0], None, 3))
    tg = _targets(skeleton, targets, kp_raw.shape[1])
    kp = align_keypoints(skeleton, pos, kp_raw, tg)
    return pos, kp, tg, _links(skeleton, tg)


def plot_pose_3d(path: str | os.PathLike, skeleton: Skeleton, positions: torch.Tensor | np.ndarray,
                 keypoints: torch.Tensor | np.ndarray | None = None,
                 frames: Sequence[int] | None = None,
                 targets: torch.Tensor | np.ndarray | None = None, fps: float | None = None,
                 overwrite: bool = False, elev: float = 12.0, azim: float = -60.0,
                 ncols: int = 4, dpi: int = 110, title: str | None = None) -> Path:
    """3D views of the fitted skeleton (bones by ``skeleton.parents``; left blue, right red)
    over the keypoints (green crosses and lines) for chosen frames; equal aspect, Z up.

    Args:
        path: Output image (``.png``, ...).
        skeleton: The chain.
        positions: ``(T, J, 3)`` fitted joint positions, skeleton units.
        keypoints: Optional ``(T, K, 3)`` keypoints in the skeleton's axes, any scale/offset;
            aligned with :func:`align_keypoints`.
        frames: Frame indices to draw (default: first, middle, last).
        targets: ``(J,)`` keypoint index per joint, ``-1`` for none (default: see
            :func:`align_keypoints`); keypoint lines follow the skeleton's links.
        fps: Panel titles show seconds when given.
        overwrite: Replace an existing ``path``.
    Returns:
        The written path.
    """
    pos, kp, tg, links = _pose_inputs(skeleton, positions, keypoints, targets)
    T = pos.shape[0]
    frames = sorted({0, T // 2, T - 1}) if frames is None else [int(f) for f in frames]
    if not frames or any(not -T <= f < T for f in frames):
        raise ValueError(f"frames: indices must lie in 0..{T - 1}, got {frames}")
    out = check_target(path, overwrite, IMAGE_SUFFIXES)
    import_matplotlib()
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)

    ncols = max(1, min(int(ncols), len(frames)))
    nrows = math.ceil(len(frames) / ncols)
    fig = new_figure((3.4 * ncols, 3.6 * nrows + 0.3))
    for k, f in enumerate(frames):
        ax = fig.add_subplot(nrows, ncols, k + 1, projection="3d")
        scene = _Scene(ax, skeleton, links, tg, kp is not None)
        scene.update(pos[f], None if kp is None else kp[f])
        both = pos[f] if kp is None else np.concatenate([pos[f], kp[f]])
        _limits(ax, both, elev, azim)
        f = f % T
        ax.set_title(f"frame {f}" + ("" if fps is None else f" ({f / fps:.2f} s)"), fontsize=9)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left", frameon=False)
    fig.suptitle(title or "Fitted skeleton over keypoints (skeleton units)", fontsize=11)
    return save_figure(fig, out, dpi, overwrite)


# ---------------------------------------------------------------------------- animation
def animate(path: str | os.PathLike, skeleton: Skeleton, positions: torch.Tensor | np.ndarray,
            keypoints: torch.Tensor | np.ndarray | None = None, fps: float = 25.0,
            targets: torch.Tensor | np.ndarray | None = None, step: int = 1,
            overwrite: bool = False,
            elev: float = 12.0, azim: float = -60.0, size: float = 4.0, dpi: int = 80) -> Path:
    """Animate the fitted skeleton over the keypoints: GIF (Pillow) or MP4 (ffmpeg).

    Args:
        path: ``.gif`` or ``.mp4`` output.
        skeleton: The chain.
        positions: ``(T, J, 3)`` fitted joint positions.
        keypoints: Optional ``(T, K, 3)`` keypoints (aligned as in :func:`plot_pose_3d`).
        fps: Frame rate of the source; playback runs at ``fps / step``.
        targets: ``(J,)`` keypoint index per joint (default: see :func:`align_keypoints`).
        step: Draw every ``step``-th frame.
        overwrite: Replace an existing ``path``.
        size: Figure side, inches.
    Returns:
        The written path.
    Raises:
        ValueError: bad shapes / options; ``FileExistsError``; ``RuntimeError`` for ``.mp4``
        when ffmpeg is not installed.
    """
    pos, kp, tg, links = _pose_inputs(skeleton, positions, keypoints, targets)
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise ValueError(f"fps: must be a positive number, got {fps!r}")
    if not (isinstance(step, int) and step >= 1):
        raise ValueError(f"step: must be a positive int, got {step!r}")
    out = check_target(path, overwrite, (".gif", ".mp4"))
    matplotlib, _, _ = import_matplotlib()
    import mpl_toolkits.mplot3d  # noqa: F401
    from matplotlib import animation

    # matplotlib's stubs say int, but both writers take a float frame rate
    rate: Any = fps / step
    writer: animation.AbstractMovieWriter
    if out.suffix.lower() == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise RuntimeError(f"cannot write {str(out)!r}: ffmpeg is not installed; "
                               "install ffmpeg or write a .gif")
        writer = animation.FFMpegWriter(fps=rate)
    else:
        writer = animation.PillowWriter(fps=rate)
    fig = new_figure((size, size))
    ax = fig.add_subplot(projection="3d")
    scene = _Scene(ax, skeleton, links, tg, kp is not None)
    _limits(ax, pos if kp is None else np.concatenate([pos, kp], axis=1), elev, azim)
    ax.legend(fontsize=7, loc="upper left", frameon=False)
    label = ax.set_title("", fontsize=9)
    with atomic_path(out, overwrite) as tmp:
        with writer.saving(fig, tmp, dpi):
            for f in progress(range(0, pos.shape[0], step), desc=f"rendering {out.name}",
                              unit="frame"):
                scene.update(pos[f], None if kp is None else kp[f])
                label.set_text(f"frame {f} ({f / fps:.2f} s)")
                writer.grab_frame()
        check_nonempty(tmp, out)
    return out
