"""Subject-specific chain: link lengths measured from keypoints, written as a skeleton YAML.

A *segment* joins a joint that has a keypoint target to its nearest ancestor that has one
(``Pelvis -> SpineUp`` passes through ``SpineLow``; ``SpineUp -> ShoulderL`` through
``ClavicleL``). Its length per frame is the keypoint distance; the robust estimate over
frames drops outliers (more than ``outlier_mads`` scaled MADs from the median), then frames
where the segment is foreshortened (shorter than ``foreshorten`` times its robust maximum,
the ``max_percentile`` percentile of the inliers), and takes the median of what is left.

Every rest offset on a segment's path is multiplied by ``measured / template`` length, so
directions are kept and joints without keypoints (clavicles, ``SpineLow``) scale with their
segment; a joint on several segments takes their mean factor, one on none takes its
parent's (the overall median at the root). The root keeps its rest position.

A segment through joints with DOFs (``SpineLow``, the clavicles) is not rigid: when they
bend its keypoint distance falls slightly below the rest distance (under 1 % within the
kinepose19 ROMs), and the foreshortening trim keeps the straighter frames.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.config import SkeletonConfig
from ..core.units import KEYPOINT_UNITS, UNIT_M, UNIT_SCALE
from ..io.atomic import atomic_write
from .formats import KeypointFormat, as_format, as_skeleton_config, joint_points
from .sides import mirror_name

__all__ = ["LinkLength", "ScalingReport", "robust_length", "scale_skeleton",
           "write_skeleton_yaml"]

_MAD_TO_STD = 1.4826  # median absolute deviation times this = std, for normal data


@dataclass(frozen=True)
class LinkLength:
    """One measured segment (lengths in skeleton units).

    Attributes:
        parent: Nearest ancestor joint with a keypoint.
        child: The joint.
        keypoints: Their keypoint names (the skeleton's target names).
        template: Rest length in the template chain.
        measured: Robust estimate from the keypoints (NaN: too few frames).
        length: Length used (``measured``, left/right mean if symmetric, or the template
            times the overall factor when unmeasured).
        factor: ``length / template``.
        iqr: Interquartile range of the kept frames' lengths.
        mad: Median absolute deviation of the kept frames' lengths.
        frames_used: Frames kept after trimming.
        frames_total: Frames where both keypoints exist.
    """

    parent: str
    child: str
    keypoints: tuple[str, str]
    template: float
    measured: float
    length: float
    factor: float
    iqr: float
    mad: float
    frames_used: int
    frames_total: int


@dataclass(frozen=True)
class ScalingReport:
    """Per-segment lengths and spread; ``overall_factor`` is the median factor."""

    links: tuple[LinkLength, ...]
    units: str
    overall_factor: float
    keep_size: bool
    symmetric: bool

    def table(self) -> str:
        """A plain-text table, one line per segment."""
        head = (f"{'segment':<22}{'template':>9}{'measured':>10}{'used':>9}{'factor':>8}"
                f"{'IQR':>8}{'MAD':>8}{'frames':>12}")
        lines = [f"link lengths ({self.units}); overall factor {self.overall_factor:.3f}", head]
        for k in self.links:
            lines.append(f"{k.parent + '->' + k.child:<22}{k.template:>9.4f}{k.measured:>10.4f}"
                         f"{k.length:>9.4f}{k.factor:>8.3f}{k.iqr:>8.4f}{k.mad:>8.4f}"
                         f"{f'{k.frames_used}/{k.frames_total}':>12}")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (for JSON)."""
        return {"units": self.units, "overall_factor": self.overall_factor,
                "keep_size": self.keep_size, "symmetric": self.symmetric,
                "links": [dataclasses.asdict(k) for k in self.links]}


def robust_length(lengths: np.ndarray, outlier_mads: float = 3.0, foreshorten: float = 0.85,
                  max_percentile: float = 95.0, min_frames: int = 3
                  ) -> tuple[float, float, float, int]:
    """Robust length of one segment from per-frame lengths ``(T,)`` (NaN ignored).

    Returns:
        ``(length, iqr, mad, frames_used)``; NaN length when fewer than ``min_frames``.
    """
    x = np.asarray(lengths, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    if len(x) < min_frames:
        return float("nan"), float("nan"), float("nan"), 0
    med = np.median(x)
    mad = np.median(np.abs(x - med))
    x = x[np.abs(x - med) <= max(outlier_mads * _MAD_TO_STD * mad, 1e-9 * med)]  # floor: rounding
    hi = np.percentile(x, max_percentile)
    x = x[x >= foreshorten * hi]
    q25, q50, q75 = np.percentile(x, [25, 50, 75])
    return float(q50), float(q75 - q25), float(np.median(np.abs(x - q50))), int(len(x))


def scale_skeleton(skeleton_or_config: Any, points: Any, fmt: str | KeypointFormat = "h36m17",
                   *, units: str | None = None, keep_size: bool | None = None,
                   symmetric: bool = False, outlier_mads: float = 3.0,
                   foreshorten: float = 0.85, max_percentile: float = 95.0,
                   min_frames: int = 3, name: str | None = None
                   ) -> tuple[SkeletonConfig, ScalingReport]:
    """A copy of a chain with link lengths measured from keypoints.

    Args:
        skeleton_or_config: ``Skeleton``, ``SkeletonConfig`` or a skeleton name / YAML path.
        points: ``(T, K, 3)`` keypoints in ``fmt`` order (numpy or torch), any frame (lengths
            only), in ``units``.
        fmt: Their keypoint format.
        units: Units of ``points`` (``m``, ``cm``, ``mm``, ``normalized``); ``None``: the
            format's default. Lengths are converted to the skeleton's units.
        keep_size: Rescale all factors so their median is 1 (proportions only); default on
            for ``"normalized"`` data, whose absolute size is unknown.
        symmetric: Use the mean of left and right segment lengths.
        outlier_mads, foreshorten, max_percentile, min_frames: Trimming, see module doc.
        name: Name of the new chain (default ``"<name>_scaled"``).

    Returns:
        The scaled ``SkeletonConfig`` (same joints, axes, ROMs, targets) and its report.

    Raises:
        ValueError: bad shapes, unknown units, a skeleton in units other than m/cm/mm, no
            measurable segment.
    """
    cfg = as_skeleton_config(skeleton_or_config)
    fmt = as_format(fmt)
    units = fmt.default_units if units is None else units
    if units not in UNIT_SCALE:
        raise ValueError(f"units: must be one of {KEYPOINT_UNITS}, got {units!r}")
    if cfg.units not in UNIT_M:
        raise ValueError(f"skeleton {cfg.name!r}: units {cfg.units!r} not one of {list(UNIT_M)}")
    if type(points).__module__.startswith("torch"):
        points = points.detach().cpu().double().numpy()
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 3 or pts.shape[-1] != 3 or pts.shape[-2] != fmt.num_keypoints:
        raise ValueError(f"points: expected shape (T, {fmt.num_keypoints}, 3) for format "
                         f"{fmt.name!r}, got {pts.shape}")
    keep_size = units == "normalized" if keep_size is None else keep_size
    jp = joint_points(cfg, pts, fmt) * (UNIT_SCALE[units] / UNIT_SCALE[cfg.units])
    names = [j.name for j in cfg.joints]
    parents = [-1 if j.parent is None else names.index(j.parent) for j in cfg.joints]
    rest = np.array([j.position for j in cfg.joints], dtype=float)
    has_kp = np.isfinite(jp).all(-1).any(0)

    segments = []  # (ancestor, joint, path of joints whose offsets scale)
    for j in range(1, len(names)):
        if not has_kp[j]:
            continue
        path, a = [j], parents[j]
        while a >= 0 and not has_kp[a]:
            path.append(a)
            a = parents[a]
        if a >= 0 and np.linalg.norm(rest[j] - rest[a]) > 0:
            segments.append((a, j, path))
    if not segments:
        raise ValueError(f"no segment of skeleton {cfg.name!r} has finite keypoints at both "
                         f"ends in the data (format {fmt.name!r})")
    stats = {}
    for a, j, _ in segments:
        per_frame = np.linalg.norm(jp[:, j] - jp[:, a], axis=-1)
        stats[(a, j)] = robust_length(per_frame, outlier_mads, foreshorten, max_percentile,
                                      min_frames) + (int(np.isfinite(per_frame).sum()),)
    kp_name = {j: cfg.targets.get(names[j], names[j]) for j in range(len(names))}
    measured = {s: v[0] for s, v in stats.items()}
    used = dict(measured)
    if symmetric:
        by_kp = {(kp_name[a], kp_name[j]): (a, j) for a, j in measured}
        for (ka, kj), s in by_kp.items():
            m = by_kp.get((mirror_name(ka), mirror_name(kj)))
            if m is not None and m != s and np.isfinite(measured[m]) and np.isfinite(measured[s]):
                used[s] = 0.5 * (measured[s] + measured[m])
    template = {(a, j): float(np.linalg.norm(rest[j] - rest[a])) for a, j, _ in segments}
    factors = {s: used[s] / template[s] for s in used}
    finite = [f for f in factors.values() if np.isfinite(f)]
    if not finite:
        raise ValueError(f"too few frames (< {min_frames}) with keypoints to measure any "
                         f"segment of skeleton {cfg.name!r}")
    overall = float(np.median(finite))
    norm = overall if keep_size else 1.0
    factors = {s: (f if np.isfinite(f) else overall) / norm for s, f in factors.items()}

    per_joint: list[list[float]] = [[] for _ in names]
    for a, j, path in segments:
        for p in path:
            per_joint[p].append(factors[(a, j)])
    new = rest.copy()
    joint_factor = np.ones(len(names))
    for j in range(1, len(names)):
        f = per_joint[j]
        joint_factor[j] = (np.mean(f) if f else
                           (joint_factor[parents[j]] if parents[j] > 0 else overall / norm))
        new[j] = new[parents[j]] + joint_factor[j] * (rest[j] - rest[parents[j]])
    joints = tuple(dataclasses.replace(jc, position=(float(x), float(y), float(z)))
                   for (x, y, z), jc in zip(new, cfg.joints, strict=True))
    out = dataclasses.replace(cfg, name=name or f"{cfg.name}_scaled", joints=joints)
    links = []
    for a, j, _ in segments:
        length, iqr, mad, n_used, n_total = stats[(a, j)]
        links.append(LinkLength(parent=names[a], child=names[j],
                                keypoints=(kp_name[a], kp_name[j]), template=template[(a, j)],
                                measured=length, length=factors[(a, j)] * template[(a, j)],
                                factor=factors[(a, j)], iqr=iqr, mad=mad, frames_used=n_used,
                                frames_total=n_total))
    return out, ScalingReport(links=tuple(links), units=cfg.units, overall_factor=overall,
                              keep_size=keep_size, symmetric=symmetric)


def write_skeleton_yaml(config: SkeletonConfig, path: str | Path, overwrite: bool = False,
                        comment: str | None = None) -> Path:
    """Write a chain as a skeleton YAML that ``load_skeleton(path)`` reads back.

    Written atomically (:func:`~kinepose_torch.io.atomic.atomic_write`); a missing folder is
    created.

    Args:
        config: The chain.
        path: Output ``.yaml`` / ``.yml`` file.
        overwrite: Replace an existing file (default: refuse).
        comment: Optional text put as ``#`` lines at the top.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
        ValueError: the suffix is not ``.yaml`` / ``.yml``.
    """

    path = Path(path)
    if path.suffix not in (".yaml", ".yml"):
        raise ValueError(f"path: a skeleton YAML must end in .yaml or .yml, got {path}")
    text = yaml.safe_dump(config.to_dict(), sort_keys=False, default_flow_style=None, width=100)
    if comment:
        text = "".join(f"# {line}\n" for line in comment.splitlines()) + text
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "w", overwrite=overwrite) as fh:
        fh.write(text)
    return path
