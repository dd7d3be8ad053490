"""What the browser viewer and the HTML report show of one fitted motion: :class:`MotionView`.

Plain NumPy (float64, metres, our frame: Z up, X forward), built from a fitted ``.npz``
(:func:`motion_view_from_npz`), from a :class:`~kinepose_torch.ik.result.FitResult` and its
keypoints (:func:`motion_view_from_result`), or from a glTF written by
:func:`~kinepose_torch.io.gltf.write_gltf` (:func:`motion_view_from_gltf`, positions only).

Per frame and joint it carries the *link error* (the angle between a fitted link and its
keypoint link, for the links the fit's local loss vectors name, averaged over the links that
start at the joint, degrees) and the *ROM use* (per DOF ``|2 (x - lo) / (hi - lo) - 1|``: 0 at
the middle of the range, 1 on a bound; per joint the largest over its DOFs). The quality
figures (:func:`quality_figures`) summarise them.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..core.skeleton import Skeleton

__all__ = ["MotionView", "fit_quality_lines", "motion_view_from_npz", "motion_view_from_result",
           "motion_view_from_gltf", "motion_view_from_arrays", "quality_figures",
           "keypoint_links", "ON_BOUND_USE"]

ON_BOUND_USE = 0.999
"""ROM use at or above which a DOF counts as on its bound (0.05 % of its range)."""


@dataclass
class MotionView:
    """One motion as the viewer and the report show it (NumPy, float64).

    Attributes:
        name: A label (the file stem, ``"fit"``, ...).
        joint_names: ``J`` names; ``parents``: ``J`` parent indices (-1 = root).
        fps: Frame rate.
        positions: ``(T, J, 3)`` joint positions, metres, Z up.
        keypoints: ``(T, K, 3)`` keypoints scaled and translated onto the fit (metres), or
            ``None``; ``keypoint_links``: pairs of keypoint indices to draw as lines.
        param_names: ``P`` DOF names; ``params_deg``: ``(T, P)`` the DOFs, degrees (``None``
            without a skeleton); ``lower_deg`` / ``upper_deg``: ``(P,)`` ROM bounds, degrees
            (``nan`` where unbounded); ``param_joint``: ``(P,)`` the joint of each DOF.
        link_error_deg: ``(T,)`` mean link-direction error per frame, degrees, or ``None``.
        joint_error_deg: ``(T, J)`` link error per joint (over the links starting at it),
            degrees, ``nan`` where none.
        rom_use: ``(T, J)`` ROM use per joint (see the module doc), ``nan`` where no bounded
            DOF.
        info: What ran (method, mode, options, fit time, source file), JSON-serialisable.
    """

    name: str
    joint_names: list[str]
    parents: list[int]
    fps: float
    positions: np.ndarray
    keypoints: np.ndarray | None = None
    keypoint_links: list[tuple[int, int]] = field(default_factory=list)
    param_names: list[str] = field(default_factory=list)
    params_deg: np.ndarray | None = None
    lower_deg: np.ndarray | None = None
    upper_deg: np.ndarray | None = None
    param_joint: list[int] = field(default_factory=list)
    link_error_deg: np.ndarray | None = None
    joint_error_deg: np.ndarray | None = None
    rom_use: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        """Frames ``T``."""
        return int(self.positions.shape[0])


def keypoint_links(skeleton: Skeleton, targets: np.ndarray) -> list[tuple[int, int]]:
    """Keypoint index pairs to draw: for every joint with a target, a line from the target of
    its nearest targeted ancestor."""
    out = []
    for j, p in enumerate(skeleton.parents):
        while p >= 0 and targets[p] < 0:
            p = skeleton.parents[p]
        if p >= 0 and targets[j] >= 0:
            out.append((int(targets[p]), int(targets[j])))
    return out


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.degrees(np.arctan2(cross, np.sum(a * b, axis=-1)))


def joint_link_errors(skeleton: Skeleton, positions: np.ndarray, keypoints: np.ndarray,
                      targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and per joint link errors, degrees.

    Args:
        positions: ``(T, J, 3)`` fitted joints; keypoints: ``(T, K, 3)`` (NaN = missing);
        targets: ``(J,)`` keypoint index per joint.
    Returns:
        ``(per_frame (T,), per_joint (T, J))``, ``nan`` where no link is observed.
    """
    pairs = skeleton.local_pairs.cpu().numpy()
    t_len, n_joints = positions.shape[:2]
    per_joint = np.full((t_len, n_joints), np.nan)
    if not len(pairs):
        return np.full(t_len, np.nan), per_joint
    a, b = pairs[:, 0], pairs[:, 1]
    kv = keypoints[:, targets[b]] - keypoints[:, targets[a]]
    err = _angle_deg(positions[:, b] - positions[:, a], kv)  # (T, L)
    err = np.where(np.isfinite(kv).all(-1), err, np.nan)
    with np.errstate(invalid="ignore"):
        for j in np.unique(a):
            sel = err[:, a == j]
            n = np.isfinite(sel).sum(-1)
            per_joint[:, j] = np.where(n > 0, np.nansum(sel, -1) / np.maximum(n, 1), np.nan)
        n = np.isfinite(err).sum(-1)
        per_frame = np.where(n > 0, np.nansum(err, -1) / np.maximum(n, 1), np.nan)
    return per_frame, per_joint


def rom_use(params: np.ndarray, lower: np.ndarray, upper: np.ndarray, param_joint: list[int],
            n_joints: int) -> np.ndarray:
    """ROM use ``(T, J)`` from radians ``params (T, P)`` and bounds ``(P,)`` (module doc)."""
    finite = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
    span = np.where(finite, upper - lower, 1.0)
    use = np.abs(2.0 * (params - np.where(finite, lower, 0.0)) / span - 1.0)
    use = np.where(finite, np.clip(use, 0.0, 1.0), np.nan)
    out = np.full((params.shape[0], n_joints), np.nan)
    for k, j in enumerate(param_joint):
        if finite[k]:
            out[:, j] = np.fmax(out[:, j], use[:, k])
    return out


def motion_view_from_arrays(skeleton: Skeleton, params: Any, *, fps: float,
                            root_positions: Any = None, keypoints: Any = None,
                            keypoint_names: list[str] | None = None, name: str = "fit",
                            info: dict[str, Any] | None = None) -> MotionView:
    """A :class:`MotionView` from a skeleton, its ``params (T, P)`` (radians) and optionally
    ``root_positions (T, 3)`` and keypoints ``(T, K, 3)`` (skeleton frame; any scale and
    offset: they are aligned onto the fit; default layout the canonical H36M-17)."""
    from ..io.tables import float64_skeleton
    from ..keypoints.formats import CANONICAL_NAMES
    from .plot3d import align_keypoints

    sk = float64_skeleton(skeleton)
    p = torch.as_tensor(np.asarray(params.detach().cpu() if torch.is_tensor(params) else params,
                                   dtype=np.float64))
    if p.dim() != 2 or p.shape[1] != sk.num_params:
        raise ValueError(f"params: expected (T, {sk.num_params}), got {tuple(p.shape)}")
    root = None
    if root_positions is not None:
        root = torch.as_tensor(np.asarray(root_positions.detach().cpu() if torch.is_tensor(
            root_positions) else root_positions, dtype=np.float64))
    from ..core.units import UNIT_M

    scale = UNIT_M.get(sk.config.units, 1.0)
    pos = sk(p, root_position=root).positions.numpy()
    lower, upper = sk.lower.numpy(), sk.upper.numpy()
    param_joint = [own[0][0] for own in sk.param_owners]
    view = MotionView(
        name=name, joint_names=list(sk.joint_names), parents=list(sk.parents), fps=float(fps),
        positions=pos * scale, param_names=list(sk.param_names),
        params_deg=np.degrees(p.numpy()),
        lower_deg=np.where(np.isfinite(lower), np.degrees(lower), np.nan),
        upper_deg=np.where(np.isfinite(upper), np.degrees(upper), np.nan), param_joint=param_joint,
        rom_use=rom_use(p.numpy(), lower, upper, param_joint, sk.num_joints),
        info=dict(info or {}))
    if keypoints is not None:
        kp = np.asarray(keypoints.detach().cpu() if torch.is_tensor(keypoints) else keypoints,
                        dtype=np.float64)
        names = list(keypoint_names or CANONICAL_NAMES)
        if kp.ndim != 3 or kp.shape[0] != pos.shape[0] or kp.shape[1:] != (len(names), 3):
            raise ValueError(f"keypoints: expected ({pos.shape[0]}, {len(names)}, 3), got "
                             f"{kp.shape}")
        targets = sk.target_indices(names).numpy()
        view.keypoints = align_keypoints(sk, pos, kp, targets) * scale
        view.keypoint_links = keypoint_links(sk, targets)
        view.link_error_deg, view.joint_error_deg = joint_link_errors(sk, pos, kp, targets)
    return view


def motion_view_from_result(result: Any, keypoints: Any = None, *, fps: float = 30.0,
                            keypoint_names: list[str] | None = None,
                            root_positions: Any = None, name: str = "fit") -> MotionView:
    """A :class:`MotionView` of one sequence of a :class:`~kinepose_torch.ik.result.FitResult`
    (``params (T, P)``) and the keypoints it was fitted to (``(T, K, 3)``, skeleton frame;
    default layout H36M-17: pass ``keypoint_names`` for another)."""
    if tuple(result.batch_shape) != ():
        raise ValueError(f"result: one sequence expected, got batch shape "
                         f"{tuple(result.batch_shape)}; pass result[i]-style single fits")
    info = {"method": result.method, "mode": result.mode, "fit_s": float(result.time_s),
            "frames": int(result.num_frames), "stop_reason": str(result.stop_reason)}
    lines = fit_quality_lines(result)
    if lines:
        info["quality"] = lines
    if result.options is not None:
        info["options"] = _jsonable(result.options)
    return motion_view_from_arrays(result.skeleton, result.params, fps=fps,
                                   root_positions=root_positions, keypoints=keypoints,
                                   keypoint_names=keypoint_names, name=name, info=info)


def fit_quality_lines(result: Any) -> list[str] | None:
    """The text form of ``result.quality`` (:mod:`kinepose_torch.eval.quality`), or ``None``
    where the result cannot give one (no keypoints kept, a batch, an older result)."""
    try:
        from ..eval.quality_report import quality_lines

        return quality_lines(result.quality)
    except Exception:  # quality is a bonus here: a result without it still shows
        return None


def motion_view_from_npz(path: str | os.PathLike, name: str | None = None) -> MotionView:
    """A :class:`MotionView` of a motion ``.npz`` written by ``kinepose fit --out X.npz``
    (its ``keypoints``, canonical H36M-17, when stored; ``metadata`` becomes ``info``)."""
    from ..core.config import parse_skeleton_config
    from ..core.skeleton import load_skeleton
    from ..io.tables import read_npz

    data = read_npz(path)
    if "params" not in data:
        raise ValueError(f"{path}: key 'params' missing; write it with `kinepose fit`")
    cfg = data.get("skeleton")
    sk = (Skeleton(parse_skeleton_config(cfg, source=str(path)), dtype=torch.float64)
          if isinstance(cfg, dict) else load_skeleton(dtype=torch.float64))
    params = np.asarray(data["params"], dtype=np.float64)
    if params.ndim != 2 or params.shape[1] != sk.num_params or not np.isfinite(params).all():
        raise ValueError(f"{path}: key 'params' must be finite, shape (T, {sk.num_params}), "
                         f"got {params.shape}")
    kp = data.get("keypoints")
    if kp is not None and np.shape(kp)[:1] != (params.shape[0],):
        kp = None
    root = np.asarray(data["positions"])[:, 0] if "positions" in data else None
    info = dict(data.get("metadata") or {})
    info.setdefault("source", Path(path).name)
    return motion_view_from_arrays(sk, params, fps=float(data["fps"]), root_positions=root,
                                   keypoints=kp, name=name or Path(path).stem, info=info)


def motion_view_from_gltf(path: str | os.PathLike, name: str | None = None) -> MotionView:
    """A :class:`MotionView` (positions only) of a glTF/GLB written by ``write_gltf``."""
    from ..io.gltf import read_gltf_motion

    m = read_gltf_motion(path)
    return MotionView(name=name or Path(path).stem, joint_names=m["joint_names"],
                      parents=m["parents"], fps=m["fps"] or 30.0, positions=m["positions"],
                      info={"source": Path(path).name})


def _finite_stats(x: np.ndarray | None) -> dict[str, float] | None:
    if x is None:
        return None
    v = np.asarray(x, dtype=np.float64).reshape(-1)
    v = v[np.isfinite(v)]
    if not v.size:
        return None
    return {"mean": float(v.mean()), "median": float(np.median(v)),
            "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def quality_figures(view: MotionView) -> dict[str, Any]:
    """The fit's quality figures, JSON-serialisable.

    ``link_error_deg`` (mean / median / p95 / max over frames), ``worst_frames`` (the five
    highest per-frame errors), ``joint_error_deg`` (mean per joint), ``rom_on_bound`` (per
    DOF, the fraction of frames on a bound, only DOFs ever on one), ``frames_on_bound``
    (frames with any DOF on a bound), ``jitter_mm`` (mean, per joint and frame, of the
    second difference of positions, mm: high values are shake, not motion).
    """
    out: dict[str, Any] = {"frames": view.num_frames, "fps": view.fps,
                           "duration_s": view.num_frames / view.fps}
    out["link_error_deg"] = _finite_stats(view.link_error_deg)
    if view.link_error_deg is not None:
        e = np.nan_to_num(view.link_error_deg, nan=-1.0)
        worst = np.argsort(-e)[:5]
        out["worst_frames"] = [[int(t), float(view.link_error_deg[t])] for t in worst
                               if math.isfinite(view.link_error_deg[t])]
    if view.joint_error_deg is not None:
        with warnings.catch_warnings():  # all-NaN joints: nanmean warns, NaN is dropped
            warnings.simplefilter("ignore", RuntimeWarning)
            m = np.nanmean(view.joint_error_deg, axis=0)
        out["joint_error_deg"] = {n: float(v) for n, v in zip(view.joint_names, m, strict=True)
                                  if math.isfinite(v)}
    if view.params_deg is not None and view.lower_deg is not None and view.upper_deg is not None:
        lo, hi = view.lower_deg, view.upper_deg
        span = np.where(np.isfinite(hi - lo), hi - lo, np.inf)
        tol = (1 - ON_BOUND_USE) / 2 * span
        on = (np.abs(view.params_deg - lo) <= tol) | (np.abs(hi - view.params_deg) <= tol)
        frac = on.mean(0)
        out["rom_on_bound"] = {n: float(f) for n, f in zip(view.param_names, frac, strict=True)
                               if f > 0}
        out["frames_on_bound"] = int(on.any(-1).sum())
    if view.num_frames >= 3:
        acc = view.positions[2:] - 2 * view.positions[1:-1] + view.positions[:-2]
        out["jitter_mm"] = float(np.linalg.norm(acc, axis=-1).mean() * 1000.0)
    return out


def _jsonable(x: Any) -> Any:
    """A JSON-friendly copy of options objects (dataclasses, tensors, paths)."""
    import dataclasses

    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if torch.is_tensor(x):
        return x.tolist() if x.numel() <= 64 else f"tensor{tuple(x.shape)}"
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)
