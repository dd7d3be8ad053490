"""Pictures of a fit: joint-angle curves with ROM bands, loss per frame, 3D views, animations.

matplotlib is optional (``pip install "kinepose_torch[plot]"``) and imported only inside these
functions. No pyplot state is touched: every figure is a ``matplotlib.figure.Figure`` drawn by
the Agg canvas, so the caller's backend (a notebook, a GUI) is left alone.

The functions take plain tensors or arrays plus the :class:`~kinepose_torch.core.skeleton.Skeleton`,
so they serve any source; :func:`from_result` unpacks a ``FitResult``-like object.

Every writer refuses to replace an existing file unless ``overwrite=True``, writes to a
temporary file in the target's folder and renames it into place (``os.replace``), so a failure
leaves no half-written output.

The 3D views and the animation (:func:`align_keypoints`, :func:`plot_pose_3d`,
:func:`animate`) live in :mod:`.plot3d` and are re-exported here; shared helpers are in
:mod:`.plot_common`.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..core.skeleton import Skeleton
from .plot3d import align_keypoints, animate, plot_pose_3d
from .plot_common import (
    IMAGE_SUFFIXES,
    check_array,
    check_target,
    import_matplotlib,
    new_figure,
    save_figure,
    to_numpy,
)

__all__ = ["PlotInputs", "from_result", "align_keypoints", "plot_joint_angles",
           "plot_frame_loss", "plot_pose_3d", "animate", "plot_all"]

_ON_BOUND = 0.05  # degrees: a parameter this close to a ROM bound counts as on it


@dataclass
class PlotInputs:
    """What the plot functions need from one fitted sequence (NumPy, float64).

    Attributes:
        skeleton: The fitted chain.
        params: ``(T, P)`` parameters, radians.
        angles: ``(T, J, 3)`` per-joint angles, radians (``None`` if absent).
        positions: ``(T, J, 3)`` joint positions, skeleton units.
        frame_loss: ``(T,)`` ``L_frame`` per frame, radians (``None`` if absent).
    """

    skeleton: Skeleton
    params: np.ndarray
    angles: np.ndarray | None
    positions: np.ndarray
    frame_loss: np.ndarray | None


def from_result(result: Any, index: int | tuple[int, ...] | None = None) -> PlotInputs:
    """Unpack a ``FitResult``-like object (attributes ``params``, ``angles``, ``positions``,
    ``frame_loss``, ``skeleton``) into :class:`PlotInputs`.

    Args:
        result: The fit; ``params`` ``(..., T, P)``.
        index: Which sequence of a batched result (leading dims ``...``); required when the
            result has leading dims.
    Raises:
        ValueError: a required attribute is missing, or a batched result without ``index``.
    """
    for name in ("params", "positions", "skeleton"):
        if getattr(result, name, None) is None:
            raise ValueError(f"result: has no attribute {name!r} (expected a FitResult)")
    lead = tuple(np.shape(to_numpy(result.params))[:-2])
    if lead and index is None:
        raise ValueError(f"result: batched (leading dims {lead}); pass index= to pick a sequence")
    idx = () if index is None else (index if isinstance(index, tuple) else (index,))

    def pick(name: str) -> np.ndarray | None:
        v = getattr(result, name, None)
        return None if v is None else to_numpy(v)[idx]

    def need(name: str) -> np.ndarray:  # checked above: present
        return to_numpy(getattr(result, name))[idx]

    return PlotInputs(result.skeleton, need("params"), pick("angles"), need("positions"),
                      pick("frame_loss"))


# ---------------------------------------------------------------------------- helpers
def _time_axis(T: int, fps: float | None) -> tuple[np.ndarray, str]:
    if fps is None:
        return np.arange(T, dtype=float), "frame"
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise ValueError(f"fps: must be a positive number, got {fps!r}")
    return np.arange(T) / float(fps), "time (s)"


# ---------------------------------------------------------------------------- joint angles
def plot_joint_angles(path: str | os.PathLike, skeleton: Skeleton,
                      params: torch.Tensor | np.ndarray, fps: float | None = None,
                      joints: Sequence[str | int] | None = None,
                      gt_params: torch.Tensor | np.ndarray | None = None,
                      overwrite: bool = False, ncols: int = 4, dpi: int = 110,
                      title: str | None = None) -> Path:
    """One panel per DOF parameter: its curve over time in degrees, the ROM band shaded.

    Args:
        path: Output image (``.png``; ``.pdf``/``.svg``/``.jpg`` also work).
        skeleton: The chain; gives ``param_names``, ``lower``/``upper`` (radians).
        params: ``(T, P)`` fitted parameters, radians. The root's rotation-vector components
            are drawn too (no band: unbounded).
        fps: Frame rate; the x axis is in seconds when given, frames otherwise.
        joints: Only the parameters of these joints (names or indices; a shared DOF group is
            shown when any of its joints is listed). Default: all.
        gt_params: Optional ``(T, P)`` reference parameters, drawn dashed.
        overwrite: Replace an existing ``path``.
        ncols: Panels per row.
    Returns:
        The written path.
    Raises:
        ValueError: bad shapes, unknown joint, bad path; ``FileExistsError``: ``path`` exists.
    """
    P = skeleton.num_params
    q = np.degrees(check_array(params, "params", (None, P)))
    T = q.shape[0]
    gt = None if gt_params is None else np.degrees(check_array(gt_params, "gt_params", (T, P)))
    keep = list(range(P))
    if joints is not None:
        js = {int(j) if isinstance(j, numbers.Integral) else skeleton.index(str(j))
              for j in joints}
        if any(not 0 <= j < skeleton.num_joints for j in js):
            raise ValueError(f"joints: index out of range 0..{skeleton.num_joints - 1}")
        keep = [i for i, own in enumerate(skeleton.param_owners) if any(o[0] in js for o in own)]
        if not keep:
            raise ValueError(f"joints: {list(joints)} have no DOF parameters")
    out = check_target(path, overwrite, IMAGE_SUFFIXES)
    t, xlabel = _time_axis(T, fps)
    lo, hi = np.degrees(to_numpy(skeleton.lower)), np.degrees(to_numpy(skeleton.upper))
    ncols = max(1, min(int(ncols), len(keep)))
    nrows = math.ceil(len(keep) / ncols)
    w, h = 3.2 * ncols, 2.1 * nrows + 0.8
    fig = new_figure((w, h), layout=None)  # fixed margins: constrained layout is slow at 28 panels
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, gridspec_kw=dict(
        left=0.75 / w, right=1 - 0.15 / w, bottom=0.5 / h, top=1 - 0.85 / h, wspace=0.25,
        hspace=0.45))
    for k, ax in enumerate(axes.flat):
        if k >= len(keep):
            ax.set_visible(False)
            continue
        i = keep[k]
        name = skeleton.param_names[i]
        bounded = bool(np.isfinite(lo[i]) and np.isfinite(hi[i]))
        if bounded:
            ax.axhspan(lo[i], hi[i], color="tab:green", alpha=0.12, lw=0, label="ROM")
            for b in (lo[i], hi[i]):
                ax.axhline(b, color="tab:green", lw=0.8, alpha=0.6)
        if gt is not None:
            ax.plot(t, gt[:, i], "--", color="0.3", lw=1.2, label="reference")
        ax.plot(t, q[:, i], color="tab:blue", lw=1.4, label="fit")
        kind = " (rot. vector)"
        if bounded:
            at = (q[:, i] <= lo[i] + _ON_BOUND) | (q[:, i] >= hi[i] - _ON_BOUND)
            if at.any():
                ax.plot(t[at], q[at, i], "o", ms=2.5, color="tab:orange", label="on bound")
            curves = q[:, i] if gt is None else np.concatenate([q[:, i], gt[:, i]])
            pad = 0.08 * (hi[i] - lo[i])
            ax.set_ylim(min(lo[i], np.nanmin(curves)) - pad, max(hi[i], np.nanmax(curves)) + pad)
            kind = f"  [{100 * at.mean():.0f}% on bound]" if at.any() else ""
        ax.set_title(name + kind, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.locator_params(nbins=4)  # fewer tick artists: drawing 28 panels stays quick
        if k % ncols == 0:
            ax.set_ylabel("angle (deg)", fontsize=8)
        if k >= len(keep) - ncols:
            ax.set_xlabel(xlabel, fontsize=8)
            ax.xaxis.set_tick_params(labelbottom=True)
    handles: dict[str, Any] = {}
    labels: list[str] = []
    for ax in axes.flat:
        for art, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, art)
    labels = list(handles)
    fig.legend([handles[k] for k in labels], labels, loc="upper center", ncols=len(labels),
               fontsize=8, frameon=False, bbox_to_anchor=(0.5, 1 - 0.32 / h))
    fig.suptitle(title or f"Joint angles ({skeleton.config.name}), ROM shaded", fontsize=11,
                 y=1 - 0.08 / h, va="top")
    return save_figure(fig, out, dpi, overwrite)


# ---------------------------------------------------------------------------- loss
def plot_frame_loss(path: str | os.PathLike, frame_loss: torch.Tensor | np.ndarray,
                    fps: float | None = None, overwrite: bool = False, logy: bool = False,
                    dpi: int = 110, title: str | None = None, label: str = "fit",
                    ylabel: str = "L_frame (deg)", mean_label: str = "mean") -> Path:
    """Loss per frame (``L_frame``, Eq. 9) in degrees, with its mean.

    Args:
        path: Output image (``.png``, ...).
        frame_loss: ``(T,)`` per-frame loss, radians (NaN frames are gaps).
        fps: x axis in seconds when given.
        overwrite: Replace an existing ``path``.
        logy: Logarithmic y axis.
        ylabel: y axis label; ``mean_label``: legend text before the mean's value (the
            command line draws its quality figure with ``"mean link-direction error"``).
    Returns:
        The written path.
    """
    loss = np.degrees(check_array(frame_loss, "frame_loss", (None,)))
    out = check_target(path, overwrite, IMAGE_SUFFIXES)
    t, xlabel = _time_axis(loss.shape[0], fps)
    fig = new_figure((7.0, 3.0))
    ax = fig.add_subplot()
    ax.plot(t, loss, color="tab:blue", lw=1.3, marker="." if loss.size < 60 else None,
            label=label)
    if np.isfinite(loss).any():
        m = float(np.nanmean(loss))
        ax.axhline(m, color="tab:orange", ls="--", lw=1, label=f"{mean_label} {m:.2f} deg")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, frameon=False)
    ax.set_title(title or "Link-direction loss per frame", fontsize=11)
    return save_figure(fig, out, dpi, overwrite)


# ---------------------------------------------------------------------------- all at once
def plot_all(folder: str | os.PathLike, result: Any,
             keypoints: torch.Tensor | np.ndarray | None = None,
             targets: torch.Tensor | np.ndarray | None = None,
             fps: float | None = None, frames: Sequence[int] | None = None,
             animation: str | None = "gif", index: int | tuple[int, ...] | None = None,
             joints: Sequence[str | int] | None = None, max_frames: int = 300,
             overwrite: bool = False, prefix: str = "", link_error=None) -> list[Path]:
    """Write every picture of a fit into ``folder``: ``angles.png``, ``loss.png``,
    ``pose3d.png`` and ``animation.gif``/``.mp4`` (``animation=None`` skips it).

    Args:
        folder: Existing output folder.
        result: A ``FitResult``-like object (see :func:`from_result`).
        keypoints: Optional ``(T, K, 3)`` keypoints the fit consumed (or the batch
            ``(..., T, K, 3)``, indexed like the result).
        index: Sequence of a batched result.
        joints: Joints whose parameters ``angles.png`` shows (default all).
        max_frames: The animation draws at most this many frames (every ``ceil(T /
            max_frames)``-th, still in real time); about 0.15 s of CPU per frame.
        prefix: Prepended to every file name.
        link_error: Optional ``(T,)`` per-frame link-direction error in degrees
            (:func:`kinepose_torch.eval.metrics.fit_quality`); when given, ``loss.png`` shows
            it with its mean (the figure ``kinepose fit`` prints) instead of ``L_frame``.
    Returns:
        The written paths. Existing files are checked before anything is written.
    """
    d = from_result(result, index)
    folder = Path(folder)
    if animation not in (None, "gif", "mp4"):
        raise ValueError(f"animation: must be 'gif', 'mp4' or None, got {animation!r}")
    if not (isinstance(max_frames, int) and max_frames >= 1):
        raise ValueError(f"max_frames: must be a positive int, got {max_frames!r}")
    if keypoints is not None and index is not None and np.ndim(keypoints) > 3:
        keypoints = to_numpy(keypoints)[index]  # batched keypoints: the same sequence
    has_loss = d.frame_loss is not None or link_error is not None
    names = ["angles.png", "pose3d.png"] + (["loss.png"] if has_loss else [])
    names += [f"animation.{animation}"] if animation else []
    paths = {n: folder / (prefix + n) for n in names}
    for p in paths.values():
        check_target(p, overwrite, IMAGE_SUFFIXES + (".gif", ".mp4"))
    if animation == "mp4":
        import_matplotlib()
        from matplotlib import animation as mpl_animation

        if not mpl_animation.writers.is_available("ffmpeg"):
            raise RuntimeError("animation='mp4' needs ffmpeg, which is not installed; use 'gif'")
    written = [plot_joint_angles(paths["angles.png"], d.skeleton, d.params, fps, joints,
                                 overwrite=overwrite)]
    if link_error is not None:
        from ..eval.metrics import QUALITY_NAME

        written.append(plot_frame_loss(paths["loss.png"], np.radians(to_numpy(link_error)), fps,
                                       overwrite=overwrite, ylabel="link-direction error (deg)",
                                       mean_label=QUALITY_NAME,
                                       title="Link-direction error per frame"))
    elif d.frame_loss is not None:
        written.append(plot_frame_loss(paths["loss.png"], d.frame_loss, fps, overwrite=overwrite))
    written.append(plot_pose_3d(paths["pose3d.png"], d.skeleton, d.positions, keypoints, frames,
                                targets, fps, overwrite=overwrite))
    if animation:
        written.append(animate(paths[f"animation.{animation}"], d.skeleton, d.positions,
                               keypoints, fps or 25.0, targets, overwrite=overwrite,
                               step=max(1, math.ceil(d.positions.shape[0] / max_frames))))
    return written
