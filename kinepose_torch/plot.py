"""Pictures of a fit: joint-angle curves with ROM bands, loss per frame, 3D views, animations.

matplotlib is optional (``pip install "kinepose_torch[plot]"``) and imported only inside these
functions. No pyplot state is touched: every figure is a ``matplotlib.figure.Figure`` drawn by
the Agg canvas, so the caller's backend (a notebook, a GUI) is left alone.

The functions take plain tensors or arrays plus the :class:`~kinepose_torch.skeleton.Skeleton`,
so they serve any source; :func:`from_result` unpacks a ``FitResult``-like object.

Every writer refuses to replace an existing file unless ``overwrite=True``, writes to a
temporary file in the target's folder and renames it into place (``os.replace``), so a failure
leaves no half-written output.

Keypoints in 3D views are drawn in the skeleton's frame: the fit sees link *directions*, so the
keypoints may come in any scale and offset. They are scaled by the ratio of mean link lengths
(fitted skeleton / keypoints, over all frames and the joint-to-nearest-targeted-ancestor links
whose ends both have a keypoint target) and translated per frame so the root's keypoint lands on the
fitted root (when the root has no target, the mean offset of the targeted joints is used).
No rotation is applied: the fitted root orientation already carries the keypoints' frame.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .skeleton import Skeleton

__all__ = ["PlotInputs", "from_result", "align_keypoints", "plot_joint_angles",
           "plot_frame_loss", "plot_pose_3d", "animate", "plot_all"]

_INSTALL = 'matplotlib is needed for plotting: pip install "kinepose_torch[plot]"'
_COLORS = {"L": "tab:blue", "R": "tab:red", "C": "0.15"}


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
    lead = tuple(np.shape(_np(result.params))[:-2])
    if lead and index is None:
        raise ValueError(f"result: batched (leading dims {lead}); pass index= to pick a sequence")
    idx = () if index is None else (index if isinstance(index, tuple) else (index,))

    def pick(name: str) -> np.ndarray | None:
        v = getattr(result, name, None)
        return None if v is None else _np(v)[idx]

    return PlotInputs(result.skeleton, pick("params"), pick("angles"), pick("positions"),
                      pick("frame_loss"))


# ---------------------------------------------------------------------------- helpers
def _np(x: Any) -> np.ndarray:
    if torch.is_tensor(x):
        return x.detach().to("cpu", torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


def _check(x: Any, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """``x`` as float64 NumPy with ``shape`` (``None`` = any size >= 1)."""
    try:
        a = _np(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from None
    want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s
                                   for i, s in enumerate(shape)) or 0 in a.shape:
        raise ValueError(f"{name}: expected shape {want}, got {tuple(a.shape)}")
    return a


def _mpl():
    """Import matplotlib lazily; clear message when missing."""
    try:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ImportError(_INSTALL) from e
    return matplotlib, Figure, FigureCanvasAgg


def _figure(figsize: tuple[float, float], layout: str | None = "constrained"):
    _, Figure, Canvas = _mpl()
    fig = Figure(figsize=figsize, layout=layout)
    Canvas(fig)
    return fig


def _target(path: str | os.PathLike, overwrite: bool, suffixes: Sequence[str]) -> Path:
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"path: {str(p)!r} must end with one of {list(suffixes)}")
    if not p.parent.is_dir():
        raise ValueError(f"path: folder {str(p.parent)!r} does not exist")
    if p.exists() and not overwrite:
        raise FileExistsError(f"{str(p)!r} exists; pass overwrite=True to replace it")
    return p


@contextlib.contextmanager
def _atomic(path: Path):
    """Yield a temp path beside ``path``; rename it to ``path`` on success, delete on error."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes 0600; give the file ordinary permissions
    try:
        yield tmp
        if os.path.getsize(tmp) == 0:
            raise RuntimeError(f"writing {str(path)!r} produced an empty file")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _save(fig, path: Path, dpi: int) -> Path:
    with _atomic(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:].lower(), dpi=dpi)
    return path


def _time_axis(T: int, fps: float | None) -> tuple[np.ndarray, str]:
    if fps is None:
        return np.arange(T, dtype=float), "frame"
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise ValueError(f"fps: must be a positive number, got {fps!r}")
    return np.arange(T) / float(fps), "time (s)"


def _side(name: str) -> str:
    low = name.lower()
    for s, word in (("L", "left"), ("R", "right")):
        if (name.endswith(s) or low.startswith(word) or low.endswith("_" + s.lower())
                or (len(name) > 1 and name[0] == s and name[1].isupper())):
            return s
    return "C"


_IMAGES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")
_ON_BOUND = 0.05  # degrees: a parameter this close to a ROM bound counts as on it


# ---------------------------------------------------------------------------- joint angles
def plot_joint_angles(path: str | os.PathLike, skeleton: Skeleton, params, fps: float | None = None,
                      joints: Sequence[str | int] | None = None, gt_params=None,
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
    q = np.degrees(_check(params, "params", (None, P)))
    T = q.shape[0]
    gt = None if gt_params is None else np.degrees(_check(gt_params, "gt_params", (T, P)))
    keep = list(range(P))
    if joints is not None:
        js = {int(j) if isinstance(j, numbers.Integral) else skeleton.index(j) for j in joints}
        if any(not 0 <= j < skeleton.num_joints for j in js):
            raise ValueError(f"joints: index out of range 0..{skeleton.num_joints - 1}")
        keep = [i for i, own in enumerate(skeleton.param_owners) if any(o[0] in js for o in own)]
        if not keep:
            raise ValueError(f"joints: {list(joints)} have no DOF parameters")
    out = _target(path, overwrite, _IMAGES)
    t, xlabel = _time_axis(T, fps)
    lo, hi = np.degrees(_np(skeleton.lower)), np.degrees(_np(skeleton.upper))
    ncols = max(1, min(int(ncols), len(keep)))
    nrows = math.ceil(len(keep) / ncols)
    w, h = 3.2 * ncols, 2.1 * nrows + 0.8
    fig = _figure((w, h), layout=None)  # fixed margins: constrained layout is slow at 28 panels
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
    handles, labels = {}, []
    for ax in axes.flat:
        for art, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, art)
    labels = list(handles)
    fig.legend([handles[k] for k in labels], labels, loc="upper center", ncols=len(labels),
               fontsize=8, frameon=False, bbox_to_anchor=(0.5, 1 - 0.32 / h))
    fig.suptitle(title or f"Joint angles ({skeleton.config.name}), ROM shaded", fontsize=11,
                 y=1 - 0.08 / h, va="top")
    return _save(fig, out, dpi)


# ---------------------------------------------------------------------------- loss
def plot_frame_loss(path: str | os.PathLike, frame_loss, fps: float | None = None,
                    overwrite: bool = False, logy: bool = False, dpi: int = 110,
                    title: str | None = None, label: str = "fit") -> Path:
    """Loss per frame (``L_frame``, Eq. 9) in degrees, with its mean.

    Args:
        path: Output image (``.png``, ...).
        frame_loss: ``(T,)`` per-frame loss, radians (NaN frames are gaps).
        fps: x axis in seconds when given.
        overwrite: Replace an existing ``path``.
        logy: Logarithmic y axis.
    Returns:
        The written path.
    """
    loss = np.degrees(_check(frame_loss, "frame_loss", (None,)))
    out = _target(path, overwrite, _IMAGES)
    t, xlabel = _time_axis(loss.shape[0], fps)
    fig = _figure((7.0, 3.0))
    ax = fig.add_subplot()
    ax.plot(t, loss, color="tab:blue", lw=1.3, marker="." if loss.size < 60 else None,
            label=label)
    if np.isfinite(loss).any():
        m = float(np.nanmean(loss))
        ax.axhline(m, color="tab:orange", ls="--", lw=1, label=f"mean {m:.2f} deg")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("L_frame (deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, frameon=False)
    ax.set_title(title or "Link-direction loss per frame", fontsize=11)
    return _save(fig, out, dpi)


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
        from .keypoints import load_keypoint_format

        with contextlib.suppress(ValueError, OSError):
            names = load_keypoint_format(fmt).keypoints
            if len(names) == K:
                return np.asarray(skeleton.target_indices(list(names)).cpu())
    return np.arange(K) if K == skeleton.num_joints else None


def align_keypoints(skeleton: Skeleton, positions, keypoints, targets=None) -> np.ndarray:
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
    pos = _check(positions, "positions", (None, J, 3))
    kp = _check(keypoints, "keypoints", (pos.shape[0], None, 3))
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
    tg = np.asarray(_np(targets)).astype(np.int64)
    if tg.shape != (skeleton.num_joints,) or tg.max() >= K or tg.min() < -1:
        raise ValueError(f"targets: expected ({skeleton.num_joints},) indices in -1..{K - 1}, "
                         f"got shape {tg.shape}")
    return tg


class _Scene:
    """Bones and keypoint lines of one 3D axis, updatable per frame (for animation)."""

    def __init__(self, ax, skeleton: Skeleton, links: list[tuple[int, int]], tg, with_kp: bool):
        self.links, self.tg = links, tg
        self.bones = [(p, j, ax.plot([], [], [], lw=2.6, color=_COLORS[_side(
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
    pos = _check(positions, "positions", (None, J, 3))
    if keypoints is None:
        return pos, None, None, []
    kp_raw = _check(keypoints, "keypoints", (pos.shape[0], None, 3))
    tg = _targets(skeleton, targets, kp_raw.shape[1])
    kp = align_keypoints(skeleton, pos, kp_raw, tg)
    return pos, kp, tg, _links(skeleton, tg)


def plot_pose_3d(path: str | os.PathLike, skeleton: Skeleton, positions, keypoints=None,
                 frames: Sequence[int] | None = None, targets=None, fps: float | None = None,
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
    out = _target(path, overwrite, _IMAGES)
    _mpl()
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)

    ncols = max(1, min(int(ncols), len(frames)))
    nrows = math.ceil(len(frames) / ncols)
    fig = _figure((3.4 * ncols, 3.6 * nrows + 0.3))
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
    return _save(fig, out, dpi)


# ---------------------------------------------------------------------------- animation
def animate(path: str | os.PathLike, skeleton: Skeleton, positions, keypoints=None,
            fps: float = 25.0, targets=None, step: int = 1, overwrite: bool = False,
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
    out = _target(path, overwrite, (".gif", ".mp4"))
    matplotlib, _, _ = _mpl()
    import mpl_toolkits.mplot3d  # noqa: F401
    from matplotlib import animation

    if out.suffix.lower() == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise RuntimeError(f"cannot write {str(out)!r}: ffmpeg is not installed; "
                               "install ffmpeg or write a .gif")
        writer = animation.FFMpegWriter(fps=fps / step)
    else:
        writer = animation.PillowWriter(fps=fps / step)
    fig = _figure((size, size))
    ax = fig.add_subplot(projection="3d")
    scene = _Scene(ax, skeleton, links, tg, kp is not None)
    _limits(ax, pos if kp is None else np.concatenate([pos, kp], axis=1), elev, azim)
    ax.legend(fontsize=7, loc="upper left", frameon=False)
    label = ax.set_title("", fontsize=9)
    with _atomic(out) as tmp, writer.saving(fig, tmp, dpi):
        for f in range(0, pos.shape[0], step):
            scene.update(pos[f], None if kp is None else kp[f])
            label.set_text(f"frame {f} ({f / fps:.2f} s)")
            writer.grab_frame()
    return out


# ---------------------------------------------------------------------------- all at once
def plot_all(folder: str | os.PathLike, result: Any, keypoints=None, targets=None,
             fps: float | None = None, frames: Sequence[int] | None = None,
             animation: str | None = "gif", index: int | tuple[int, ...] | None = None,
             joints: Sequence[str | int] | None = None, max_frames: int = 300,
             overwrite: bool = False, prefix: str = "") -> list[Path]:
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
        keypoints = _np(keypoints)[index]  # batched keypoints: the same sequence
    names = ["angles.png", "pose3d.png"] + (["loss.png"] if d.frame_loss is not None else [])
    names += [f"animation.{animation}"] if animation else []
    paths = {n: folder / (prefix + n) for n in names}
    for p in paths.values():
        _target(p, overwrite, _IMAGES + (".gif", ".mp4"))
    if animation == "mp4":
        _mpl()
        from matplotlib import animation as mpl_animation

        if not mpl_animation.writers.is_available("ffmpeg"):
            raise RuntimeError("animation='mp4' needs ffmpeg, which is not installed; use 'gif'")
    written = [plot_joint_angles(paths["angles.png"], d.skeleton, d.params, fps, joints,
                                 overwrite=overwrite)]
    if d.frame_loss is not None:
        written.append(plot_frame_loss(paths["loss.png"], d.frame_loss, fps, overwrite=overwrite))
    written.append(plot_pose_3d(paths["pose3d.png"], d.skeleton, d.positions, keypoints, frames,
                                targets, fps, overwrite=overwrite))
    if animation:
        written.append(animate(paths[f"animation.{animation}"], d.skeleton, d.positions,
                               keypoints, fps or 25.0, targets, overwrite=overwrite,
                               step=max(1, math.ceil(d.positions.shape[0] / max_frames))))
    return written
