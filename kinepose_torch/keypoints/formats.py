"""Keypoint formats (``configs/keypoints/*.yaml``): names in file order, derived points,
the map to the H36M-17 canonical layout the fit consumes, and frame defaults.

A format YAML has these keys (unknown keys raise a ``ValueError`` naming them)::

    name: coco17                      # defaults to the file stem
    description: one line for `kinepose formats`
    source: where the order comes from
    keypoints: [nose, left_eye, ...]  # file order, K names
    derived:                          # optional: name -> keypoints (or earlier derived
      mid_hip: [left_hip, right_hip]  #   points) whose mean defines it
    targets:                          # H36M-17 name -> own keypoint or derived name
      Hip: mid_hip                    #   (canonical names absent here are NaN); also the
      RHeel: right_heel               #   foot points of FOOT_NAMES (optional targets)
    anterior: [[mid_ear, nose]]       # optional [from, to] pairs pointing forward,
                                      #   for the handedness check (reference_frames.py)
    default_up_axis: -y               # x, y, z, -x, -y, -z
    default_forward_axis: -z          # or null (completed by reference_frames.default_forward)
    default_units: m                  # m, cm, mm or normalized
    metres_per_unit: 0.0564           # optional: the documented scale of normalized data

The canonical layout is Human3.6M-17 (VideoPose3D / MotionBERT order), see
:data:`CANONICAL_NAMES`; :func:`to_canonical` maps any format onto it. A chain with feet
(``kinepose19_feet``) also targets the foot points :data:`FOOT_NAMES` (heel, big toe, small
toe per side): :data:`EXTENDED_NAMES` is the 17 then those 6, and a format without them
leaves them NaN (the foot is then unobserved, not an error: :func:`missing_for` does not
ask for them; nor for the ``Head``: :data:`OPTIONAL_NAMES`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.config import SkeletonConfig, config_dir, read_yaml, resolve_config
from ..core.errors import FormatError
from ..core.units import KEYPOINT_UNITS

__all__ = ["CANONICAL_FORMAT", "CANONICAL_NAMES", "FOOT_NAMES", "EXTENDED_NAMES", "OPTIONAL_NAMES",
           "KeypointFormat", "canonical_names_for", "has_feet", "load_keypoint_format",
           "list_formats", "as_format", "named_points", "to_canonical", "canonical_confidence",
           "missing_for", "joint_points", "as_skeleton_config"]

CANONICAL_FORMAT = "h36m17"
CANONICAL_NAMES: tuple[str, ...] = (
    "Hip", "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "Spine", "Thorax", "Nose",
    "Head", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist")
FOOT_NAMES: tuple[str, ...] = ("RHeel", "RBigToe", "RSmallToe", "LHeel", "LBigToe", "LSmallToe")
EXTENDED_NAMES: tuple[str, ...] = CANONICAL_NAMES + FOOT_NAMES
OPTIONAL_NAMES: tuple[str, ...] = FOOT_NAMES + ("Head",)
"""Targets a format may lack (the joints they drive are then unobserved and stay neutral):
the feet, and the head (OpenCap's video keypoints have none)."""
AXES = ("x", "y", "z", "-x", "-y", "-z", "+x", "+y", "+z")
_KEYS = {"name", "description", "source", "keypoints", "derived", "targets", "anterior",
         "default_up_axis", "default_forward_axis", "default_units", "metres_per_unit"}


@dataclass(frozen=True)
class KeypointFormat:
    """A keypoint layout.

    Attributes:
        name: Format name, e.g. ``"h36m17"``.
        keypoints: Names in file order (``K`` entries).
        derived: Extra points, name -> names (keypoints or earlier derived points) whose
            mean defines it; evaluated in insertion order.
        default_up_axis: Up axis of data in this format (``"z"``, ``"-y"``, ...).
        default_units: Units of data in this format (``"m"``, ``"mm"``, ``"normalized"``...).
        metres_per_unit: The documented length of one data unit, metres, for a format whose
            data are ``"normalized"`` (e.g. CMU BVH: 0.0564); ``None``: none documented.
        targets: Canonical (H36M-17) name -> own keypoint or derived name.
        default_forward_axis: Subject's forward axis, ``None`` if not fixed by the format.
        anterior: ``[from, to]`` name pairs whose vector points forward (handedness check).
        description: One line for listings.
        source: Where the keypoint order comes from.
    """

    name: str
    keypoints: tuple[str, ...]
    derived: dict[str, tuple[str, ...]] = field(default_factory=dict)
    default_up_axis: str = "z"
    default_units: str = "m"
    metres_per_unit: float | None = None
    targets: dict[str, str] = field(default_factory=dict)
    default_forward_axis: str | None = None
    anterior: tuple[tuple[str, str], ...] = ()
    description: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        if not self.targets:
            ident = {n: n for n in EXTENDED_NAMES if n in self.keypoints or n in self.derived}
            object.__setattr__(self, "targets", ident)
        _validate(self, f"keypoint format {self.name!r}")

    @property
    def num_keypoints(self) -> int:
        """Number of keypoints ``K`` in a file of this format."""
        return len(self.keypoints)

    @property
    def names(self) -> tuple[str, ...]:
        """Keypoint names then derived names (what :func:`named_points` returns)."""
        return self.keypoints + tuple(self.derived)


def _validate(fmt: KeypointFormat, where: str) -> None:
    if len(set(fmt.keypoints)) != len(fmt.keypoints):
        dup = sorted({k for k in fmt.keypoints if fmt.keypoints.count(k) > 1})
        raise FormatError(f"{where}: key 'keypoints' has duplicate names {dup}")
    known = set(fmt.keypoints)
    for name, parts in fmt.derived.items():
        if name in known:
            raise FormatError(f"{where}: key 'derived.{name}' clashes with an existing name")
        if not parts:
            raise FormatError(f"{where}: key 'derived.{name}' needs at least one name")
        bad = [p for p in parts if p not in known]
        if bad:
            raise FormatError(f"{where}: key 'derived.{name}': unknown names {bad} (keypoints or "
                             "earlier derived points)")
        known.add(name)
    for canon, own in fmt.targets.items():
        if canon not in EXTENDED_NAMES:
            raise FormatError(f"{where}: key 'targets.{canon}': not an H36M-17 name or foot "
                             f"point; use one of {list(EXTENDED_NAMES)}")
        if own not in known:
            raise FormatError(f"{where}: key 'targets.{canon}': unknown keypoint {own!r}")
    for i, pair in enumerate(fmt.anterior):
        if len(pair) != 2 or any(p not in known for p in pair):
            raise FormatError(f"{where}: key 'anterior[{i}]' must be [from, to] known names, "
                             f"got {list(pair)!r}")
    for key, val in (("default_up_axis", fmt.default_up_axis),
                     ("default_forward_axis", fmt.default_forward_axis)):
        if val is not None and val not in AXES:
            raise FormatError(f"{where}: key '{key}' must be one of {AXES[:6]}, got {val!r}")
    mpu = fmt.metres_per_unit
    if mpu is not None and (isinstance(mpu, bool) or not isinstance(mpu, (int, float))
                            or not 0 < mpu < float("inf")):
        raise FormatError(f"{where}: key 'metres_per_unit' must be a positive number, got "
                         f"{mpu!r}")
    if fmt.default_units not in KEYPOINT_UNITS:
        raise FormatError(f"{where}: key 'default_units' must be one of {KEYPOINT_UNITS}, "
                         f"got {fmt.default_units!r}")


def _names(value: Any, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise FormatError(f"{what} must be a list of names, got {value!r}")
    return tuple(value)


def parse_keypoint_format(data: Any, source: str = "<format>", default_name: str = "format"
                          ) -> KeypointFormat:
    """Validate a format mapping (as loaded from YAML) into a :class:`KeypointFormat`."""
    if not isinstance(data, dict):
        raise FormatError(f"{source}: a keypoint format must be a mapping")
    unknown = set(data) - _KEYS
    if unknown:
        raise FormatError(f"{source}: unknown key(s) {sorted(unknown)}; allowed {sorted(_KEYS)}")
    if "keypoints" not in data:
        raise FormatError(f"{source}: key 'keypoints' (a list of names) missing")
    kps = _names(data["keypoints"], f"{source}: key 'keypoints'")
    derived_raw = data.get("derived") or {}
    targets_raw = data.get("targets") or {}
    if not isinstance(derived_raw, dict) or not isinstance(targets_raw, dict):
        raise FormatError(f"{source}: keys 'derived' and 'targets' must be mappings")
    derived = {str(k): _names(v, f"{source}: key 'derived.{k}'") for k, v in derived_raw.items()}
    anterior = data.get("anterior") or []
    if not isinstance(anterior, list):
        raise FormatError(f"{source}: key 'anterior' must be a list of [from, to] pairs")
    fwd = data.get("default_forward_axis")
    try:
        return KeypointFormat(
            name=str(data.get("name", default_name)), keypoints=kps, derived=derived,
            default_up_axis=str(data.get("default_up_axis", "z")),
            default_units=str(data.get("default_units", "m")),
            metres_per_unit=data.get("metres_per_unit"),
            targets={str(k): str(v) for k, v in targets_raw.items()},
            default_forward_axis=None if fwd is None else str(fwd),
            anterior=tuple(tuple(p) if isinstance(p, list) else (p,) for p in anterior),
            description=str(data.get("description", "")), source=str(data.get("source", "")))
    except ValueError as e:
        raise FormatError(f"{source}: {e}") from None


def load_keypoint_format(name_or_path: str | Path) -> KeypointFormat:
    """Load a built-in keypoint format (``"h36m17"``) or a format YAML by path.

    Raises:
        ValueError: unknown format name, invalid YAML or schema (key named).
    """
    path = resolve_config(name_or_path, "keypoints")
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key in _FORMAT_CACHE:  # parsing the YAML was ~2 ms of every fit call
        return _FORMAT_CACHE[key]
    try:
        data = read_yaml(path.read_text())
    except yaml.YAMLError as e:
        raise FormatError(f"{path}: not valid YAML: {e}") from e
    fmt = parse_keypoint_format(data, source=str(path), default_name=path.stem)
    _FORMAT_CACHE[key] = fmt
    return fmt


_FORMAT_CACHE: dict[tuple[str, int], KeypointFormat] = {}  # (path, mtime) -> parsed format


def list_formats() -> list[str]:
    """Names of the built-in keypoint formats, sorted."""
    return sorted(f.stem for f in (config_dir() / "keypoints").glob("*.yaml"))


def as_format(fmt: str | Path | KeypointFormat) -> KeypointFormat:
    """A :class:`KeypointFormat` from itself, a built-in name or a YAML path (a built-in
    name is looked up once: no file-system calls on later calls but one ``exists``)."""
    if isinstance(fmt, KeypointFormat):
        return fmt
    builtin = isinstance(fmt, str) and Path(fmt).suffix not in (".yaml", ".yml") and \
        not os.path.exists(fmt)
    if builtin and fmt in _BUILTIN_CACHE:
        return _BUILTIN_CACHE[fmt]
    out = load_keypoint_format(fmt)
    if builtin:
        _BUILTIN_CACHE[str(fmt)] = out
    return out


_BUILTIN_CACHE: dict[str, KeypointFormat] = {}  # built-in name -> parsed format


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def _stack(xs: list[Any], dim: int, like: Any) -> Any:
    """``np.stack`` or ``torch.stack`` following the kind of ``like`` (torch imported lazily)."""
    if _is_torch(like):
        import torch
        return torch.stack(xs, dim)
    return np.stack(xs, dim)


def named_points(points: Any, fmt: str | KeypointFormat) -> dict[str, Any]:
    """Every named point of a format: its keypoints and derived points.

    Args:
        points: ``(..., K, 3)`` numpy array or torch tensor in ``fmt`` order.
        fmt: The format (object, name or path).

    Returns:
        name -> ``(..., 3)`` array of the same kind (a derived point is the plain mean of its
        parts, so NaN in any part gives NaN).
    """
    fmt = as_format(fmt)
    shape = tuple(points.shape)
    if len(shape) < 2 or shape[-1] != 3 or shape[-2] != fmt.num_keypoints:
        raise FormatError(f"points: expected shape (..., {fmt.num_keypoints}, 3) for format "
                         f"{fmt.name!r}, got {shape}")
    out = {n: points[..., i, :] for i, n in enumerate(fmt.keypoints)}
    for name, parts in fmt.derived.items():
        out[name] = _stack([out[p] for p in parts], -2, points).mean(-2)
    return out


def _gather(named: dict[str, Any], names: list[str | None], like: Any) -> Any:
    """Stack ``named[n]`` for each name along a new ``-2`` axis, NaN where ``None``."""
    cols = [like[..., 0, :] * float("nan") if n is None else named[n] for n in names]
    return _stack(cols, -2, like)


def has_feet(fmt: str | KeypointFormat) -> bool:
    """Whether a format has a target for every foot point of :data:`FOOT_NAMES` but the
    small toes (MediaPipe has heel and foot index only)."""
    fmt = as_format(fmt)
    return all(n in fmt.targets for n in ("RHeel", "RBigToe", "LHeel", "LBigToe"))


def canonical_names_for(skeleton: Any) -> tuple[str, ...]:
    """The canonical layout a skeleton's targets need: :data:`EXTENDED_NAMES` when it
    targets a foot point, else :data:`CANONICAL_NAMES`."""
    cfg = as_skeleton_config(skeleton)
    feet = set(FOOT_NAMES) & set(cfg.targets.values())
    return EXTENDED_NAMES if feet else CANONICAL_NAMES


def to_canonical(points: Any, fmt: str | KeypointFormat,
                 names: tuple[str, ...] = CANONICAL_NAMES) -> Any:
    """Points of any format in the H36M-17 layout that ``KinePose.fit`` consumes.

    Args:
        points: ``(..., K, 3)`` numpy array or torch tensor in ``fmt`` order (any units).
        fmt: The source format.
        names: The layout: :data:`CANONICAL_NAMES` (default) or :data:`EXTENDED_NAMES`.

    Returns:
        ``(..., len(names), 3)`` in ``names`` order, same kind, dtype and device; NaN where
        the format has no target (e.g. ``Nose`` for SMPL, the feet for H36M-17).
    """
    fmt = as_format(fmt)
    if not (_is_torch(points) or isinstance(points, np.ndarray)):
        points = np.asarray(points, dtype=float)
    named = named_points(points, fmt)
    return _gather(named, [fmt.targets.get(n) for n in names], points)


def canonical_confidence(confidence: Any, fmt: str | KeypointFormat,
                         names: tuple[str, ...] = CANONICAL_NAMES) -> Any:
    """Per-keypoint confidence ``(..., K)`` mapped like :func:`to_canonical` to ``(..., 17)``.

    A derived point takes the minimum confidence of its parts; a missing target gets 0.
    """
    fmt = as_format(fmt)
    if tuple(confidence.shape)[-1:] != (fmt.num_keypoints,):
        raise FormatError(f"confidence: expected shape (..., {fmt.num_keypoints}), got "
                         f"{tuple(confidence.shape)}")
    c = {n: confidence[..., i] for i, n in enumerate(fmt.keypoints)}
    for name, parts in fmt.derived.items():
        c[name] = _stack([c[p] for p in parts], -1, confidence).min(-1)
        if _is_torch(confidence):
            c[name] = c[name].values
    zero = confidence[..., 0] * 0
    zero[...] = 0  # a new array: NaN confidence must not leak into missing targets
    cols = [c[fmt.targets[n]] if n in fmt.targets else zero for n in names]
    return _stack(cols, -1, confidence)


def as_skeleton_config(skeleton: Any) -> SkeletonConfig:
    """The :class:`SkeletonConfig` of a ``Skeleton``, a config, a built-in name or a YAML path.

    Raises:
        ValueError: ``skeleton`` is none of these.
    """
    if isinstance(skeleton, SkeletonConfig):
        return skeleton
    if isinstance(skeleton, (str, Path)):
        from ..core.config import load_skeleton_config
        return load_skeleton_config(skeleton)
    cfg = getattr(skeleton, "config", None)
    if isinstance(cfg, SkeletonConfig):
        return cfg
    raise FormatError(f"skeleton: expected a Skeleton, SkeletonConfig or name, got "
                     f"{type(skeleton).__name__}")


def _lookup(cfg: SkeletonConfig, fmt: KeypointFormat, kp_name: str) -> str | None:
    """Name in ``fmt`` of the skeleton's target keypoint ``kp_name`` (``None``: absent)."""
    own = cfg.keypoint_format is not None and cfg.keypoint_format == fmt.name
    if own and kp_name in fmt.names:
        return kp_name
    if cfg.keypoint_format in (None, CANONICAL_FORMAT) or not own:
        if kp_name in fmt.targets:
            return fmt.targets[kp_name]
    return kp_name if kp_name in fmt.names else None


def _needed_joints(cfg: SkeletonConfig) -> list[str]:
    order = [j.name for j in cfg.joints]
    need = {n for pair in cfg.local_vectors + cfg.global_vectors for n in pair}
    return [n for n in order if n in need]


def missing_for(skeleton: Any, fmt: str | KeypointFormat, *, raise_error: bool = True
                ) -> list[str]:
    """Keypoints a skeleton's loss vectors need that a format cannot supply.

    The skeleton's ``targets`` name keypoints of its ``keypoint_format`` (H36M-17 for the
    built-in chain); they are looked up through the format's ``targets`` map (or directly,
    when the skeleton was written for this format).

    Args:
        skeleton: :class:`~kinepose_torch.core.skeleton.Skeleton`, ``SkeletonConfig`` or name.
        fmt: The format of the data.
        raise_error: Raise instead of returning a non-empty list.

    Returns:
        ``"Joint (keypoint 'Name')"`` entries, empty when the format is complete.

    Raises:
        ValueError: listing the missing keypoints (when ``raise_error``).
    """
    cfg = as_skeleton_config(skeleton)
    fmt = as_format(fmt)
    missing = []
    for j in _needed_joints(cfg):
        kp = cfg.targets.get(j)
        if kp in OPTIONAL_NAMES:
            continue  # optional: a format without feet leaves the foot unobserved
        if kp is None or _lookup(cfg, fmt, kp) is None:
            missing.append(f"{j} (keypoint {kp!r})")
    if missing and raise_error:
        raise FormatError(f"keypoint format {fmt.name!r} lacks keypoints that skeleton "
                         f"{cfg.name!r} needs: {missing}; add them to the format's 'targets' "
                         "or 'derived' points")
    return missing


def joint_points(skeleton: Any, points: Any, fmt: str | KeypointFormat) -> Any:
    """The target point of every skeleton joint, ``(..., J, 3)`` (NaN where a joint has none).

    Args:
        skeleton: Skeleton, ``SkeletonConfig`` or name.
        points: ``(..., K, 3)`` numpy array or tensor in ``fmt`` order.
        fmt: The data's format.
    """
    cfg = as_skeleton_config(skeleton)
    fmt = as_format(fmt)
    if not (_is_torch(points) or isinstance(points, np.ndarray)):
        points = np.asarray(points, dtype=float)
    named = named_points(points, fmt)
    names = []
    for j in cfg.joints:
        kp = cfg.targets.get(j.name)
        names.append(None if kp is None else _lookup(cfg, fmt, kp))
    return _gather(named, names, points)
