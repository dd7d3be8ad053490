"""Skeleton configuration: frozen dataclasses mirroring the skeleton YAML, with validation.

Every error is a :class:`ValueError` naming the key and the joint. Angles are radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ConfigError

__all__ = ["JointConfig", "SkeletonConfig", "parse_skeleton_config", "config_dir", "resolve_config",
           "read_yaml"]

_AXES = ("x", "y", "z")
_JOINT_KEYS = {"name", "parent", "position", "axes", "type", "euler", "rom", "dof_group"}
_TOP_KEYS = {"name", "units", "euler", "keypoint_format", "joints", "targets", "loss_vectors"}
_TYPES = ("root", "euler", "fixed")


@dataclass(frozen=True)
class JointConfig:
    """One joint of a chain.

    Attributes:
        name: Unique joint name.
        parent: Parent joint name, ``None`` for the root.
        position: Rest position ``(3,)`` in the global frame (skeleton units).
        axes: Rest local axes, rows = local x, y, z in global coordinates ``(3, 3)``.
        type: ``"root"`` (free rotation), ``"euler"`` (Cardan DOFs) or ``"fixed"``.
        euler: Cardan order in scipy's convention (``"xyz"`` extrinsic, ``"XYZ"`` intrinsic).
        rom: Per local axis ``(lo, hi)`` in radians, ``None`` where the axis is not a DOF.
        dof_group: Joints sharing a group name share one set of angles.
    """

    name: str
    parent: str | None
    position: tuple[float, float, float]
    axes: tuple[tuple[float, float, float], ...]
    type: str
    euler: str
    rom: tuple[tuple[float, float] | None, ...]
    dof_group: str | None = None


@dataclass(frozen=True)
class SkeletonConfig:
    """A whole chain, as read from YAML (see ``configs/skeletons/kinepose19.yaml``)."""

    name: str
    units: str
    joints: tuple[JointConfig, ...]
    targets: dict[str, str] = field(default_factory=dict)
    keypoint_format: str | None = None
    local_vectors: tuple[tuple[str, str], ...] = ()
    global_vectors: tuple[tuple[str, str], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that :func:`parse_skeleton_config` reads back."""
        joints = []
        for j in self.joints:
            d: dict[str, Any] = {"name": j.name, "parent": j.parent,
                                 "position": [float(v) for v in j.position],
                                 "axes": [[float(v) for v in row] for row in j.axes],
                                 "type": j.type, "euler": j.euler}
            rom = {a: [float(r[0]), float(r[1])] for a, r in zip(_AXES, j.rom, strict=True)
                   if r is not None}
            if rom:
                d["rom"] = rom
            if j.dof_group:
                d["dof_group"] = j.dof_group
            joints.append(d)
        out: dict[str, Any] = {"name": self.name, "units": self.units, "joints": joints}
        if self.keypoint_format:
            out["keypoint_format"] = self.keypoint_format
        if self.targets:
            out["targets"] = dict(self.targets)
        if self.local_vectors or self.global_vectors:
            out["loss_vectors"] = {"local": [list(v) for v in self.local_vectors],
                                   "global": [list(v) for v in self.global_vectors]}
        return out


def config_dir() -> Path:
    """Folder of the bundled configs (installed wheel or source checkout)."""
    here = Path(__file__).resolve().parent.parent
    for cand in (here / "_configs", here.parent / "configs"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("bundled configs not found next to kinepose_torch")


def resolve_config(name_or_path: str | Path, kind: str) -> Path:
    """Path of a built-in config (``kind`` = ``"skeletons"`` or ``"keypoints"``) or a file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ConfigError(f"{kind[:-1]} config file not found: {p}")
        return p
    cand = config_dir() / kind / f"{name_or_path}.yaml"
    if not cand.is_file():
        import difflib

        known = sorted(f.stem for f in (config_dir() / kind).glob("*.yaml"))
        close = difflib.get_close_matches(str(name_or_path).lower(), known, n=1, cutoff=0.6)
        hint = f"did you mean {close[0]!r}? " if close else ""
        what = {"keypoints": "keypoint format", "skeletons": "skeleton"}.get(kind, kind[:-1])
        raise ConfigError(f"unknown {what} {name_or_path!r}; {hint}built-in: {known}")
    return cand


def _vec3(value: Any, what: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{what} must be 3 numbers, got {value!r}") from e
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{what} must be 3 finite numbers, got {value!r}")
    return _triple(arr)


def _triple(row: Any) -> tuple[float, float, float]:
    """Three numbers as a tuple of floats."""
    x, y, z = (float(v) for v in row)
    return x, y, z


def _parse_joint(raw: Any, index: int, default_euler: str) -> JointConfig:
    if not isinstance(raw, dict):
        raise ConfigError(f"joints[{index}] must be a mapping, got {type(raw).__name__}")
    name = raw.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"joints[{index}]: key 'name' missing or not a string")
    where = f"joint {name!r}"
    unknown = set(raw) - _JOINT_KEYS
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; "
                         f"allowed {sorted(_JOINT_KEYS)}")
    if "parent" not in raw:
        raise ConfigError(f"{where}: key 'parent' missing (use null for the root)")
    if "position" not in raw:
        raise ConfigError(f"{where}: key 'position' missing")
    parent = raw["parent"]
    if parent is not None and not isinstance(parent, str):
        raise ConfigError(f"{where}: key 'parent' must be a joint name or null")
    position = _vec3(raw["position"], f"{where}: key 'position'")
    try:
        axes = np.eye(3) if raw.get("axes") is None else np.asarray(raw["axes"], dtype=float)
    except (TypeError, ValueError):
        axes = np.full((0,), np.nan)  # reported just below, naming the joint
    if axes.shape != (3, 3) or not np.all(np.isfinite(axes)):
        raise ConfigError(f"{where}: key 'axes' must be a 3x3 list of numbers")
    if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-6) or np.linalg.det(axes) < 0:
        raise ConfigError(f"{where}: key 'axes' is not a right-handed orthonormal matrix")
    jtype = raw.get("type", "root" if parent is None else "euler")
    if jtype not in _TYPES:
        raise ConfigError(f"{where}: key 'type' must be one of {_TYPES}, got {jtype!r}")
    euler = raw.get("euler", default_euler)
    if (not isinstance(euler, str) or len(euler) != 3 or not (euler.islower() or euler.isupper())
            or sorted(euler.lower()) != ["x", "y", "z"]):
        raise ConfigError(f"{where}: key 'euler' must be a permutation of xyz (extrinsic) or "
                         f"XYZ (intrinsic), got {euler!r}")
    rom_raw = raw.get("rom") or {}
    if not isinstance(rom_raw, dict):
        raise ConfigError(f"{where}: key 'rom' must map axes x/y/z to [lo, hi]")
    bad = set(rom_raw) - set(_AXES)
    if bad:
        raise ConfigError(f"{where}: key 'rom' has unknown axis {sorted(bad)}; use x, y, z")
    rom: list[tuple[float, float] | None] = []
    for a in _AXES:
        r = rom_raw.get(a)
        if r is None:
            rom.append(None)
            continue
        try:
            lo, hi = (float(v) for v in r)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{where}: key 'rom.{a}' must be [lo, hi], got {r!r}") from e
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ConfigError(f"{where}: key 'rom.{a}' must be finite")
        if lo > hi:
            raise ConfigError(f"{where}: key 'rom.{a}' has lo > hi ({lo} > {hi})")
        rom.append((lo, hi))
    if jtype != "euler" and any(r is not None for r in rom):
        raise ConfigError(f"{where}: key 'rom' given for a joint of type {jtype!r}")
    group = raw.get("dof_group")
    if group is not None and (not isinstance(group, str) or jtype != "euler"):
        raise ConfigError(f"{where}: key 'dof_group' must be a string on an euler joint")
    return JointConfig(name=name, parent=parent, position=position,
                       axes=(_triple(axes[0]), _triple(axes[1]), _triple(axes[2])),
                       type=jtype, euler=euler, rom=tuple(rom), dof_group=group)


def _parse_pairs(raw: Any, key: str, names: set[str]) -> tuple[tuple[str, str], ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ConfigError(f"key '{key}' must be a list of [from, to] joint pairs")
    out = []
    for i, pair in enumerate(raw):
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2):
            raise ConfigError(f"key '{key}[{i}]' must be [from, to], got {pair!r}")
        for n in pair:
            if n not in names:
                raise ConfigError(f"key '{key}[{i}]': unknown joint {n!r}")
        if pair[0] == pair[1]:
            raise ConfigError(f"key '{key}[{i}]': from and to are the same joint {pair[0]!r}")
        out.append((str(pair[0]), str(pair[1])))
    return tuple(out)


def parse_skeleton_config(data: Any, source: str = "<config>") -> SkeletonConfig:
    """Validate a skeleton mapping (as loaded from YAML) into a :class:`SkeletonConfig`.

    Args:
        data: The mapping.
        source: Shown in error messages (e.g. the file path).

    Raises:
        ValueError: unknown or missing keys, duplicate names, bad or cyclic parents, a root
            that is not first, ``lo > hi`` in a ROM, non-orthonormal axes, inconsistent
            DOF groups, unknown joints in targets or loss vectors.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a skeleton config must be a mapping")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {sorted(unknown)}; allowed "
                          f"{sorted(_TOP_KEYS)}")
    if not data.get("joints"):
        raise ConfigError(f"{source}: key 'joints' missing or empty")
    if not isinstance(data["joints"], list):
        raise ConfigError(f"{source}: key 'joints' must be a list")
    default_euler = data.get("euler", "xyz")
    try:
        joints = [_parse_joint(j, i, default_euler) for i, j in enumerate(data["joints"])]
    except ValueError as e:  # name the file too
        raise ConfigError(f"{source}: {e}") from None
    seen: dict[str, int] = {}
    for i, j in enumerate(joints):
        if j.name in seen:
            raise ConfigError(f"{source}: joint {j.name!r} defined twice")
        if j.parent is None:
            if i != 0:
                raise ConfigError(f"{source}: joint {j.name!r} has no parent but is not the "
                                 "first joint (one root, listed first)")
        elif j.parent == j.name:
            raise ConfigError(f"{source}: joint {j.name!r}: key 'parent' is itself (cycle)")
        elif j.parent not in seen:
            later = {k.name for k in joints}
            why = "is listed after it (or forms a cycle)" if j.parent in later else "does not exist"
            raise ConfigError(f"{source}: joint {j.name!r}: key 'parent' {j.parent!r} {why}")
        seen[j.name] = i
    if joints[0].parent is not None:
        raise ConfigError(f"{source}: the first joint {joints[0].name!r} must be the root "
                         "(parent: null)")
    for j in joints[1:]:
        if j.type == "root":
            raise ConfigError(f"{source}: joint {j.name!r}: type 'root' only for the first joint")
    groups: dict[str, JointConfig] = {}
    for j in joints:
        if j.dof_group is None:
            continue
        first = groups.setdefault(j.dof_group, j)
        # shared angles are one set of parameters: a second ROM could not be honoured
        if first.rom != j.rom or first.euler != j.euler:
            raise ConfigError(f"{source}: joint {j.name!r}: key 'dof_group' {j.dof_group!r} "
                             f"needs the same 'rom' and 'euler' as {first.name!r}")
    names = set(seen)
    targets_raw = data.get("targets") or {}
    if not isinstance(targets_raw, dict):
        raise ConfigError(f"{source}: key 'targets' must map joint names to keypoint names")
    for jn in targets_raw:
        if jn not in names:
            raise ConfigError(f"{source}: key 'targets': unknown joint {jn!r}")
    lv = data.get("loss_vectors") or {}
    if not isinstance(lv, dict) or set(lv) - {"local", "global"}:
        raise ConfigError(f"{source}: key 'loss_vectors' must have only 'local' and 'global'")
    local_vectors = _parse_pairs(lv.get("local"), "loss_vectors.local", names)
    global_vectors = _parse_pairs(lv.get("global"), "loss_vectors.global", names)
    for key, vecs in (("local", local_vectors), ("global", global_vectors)):
        for a, b in vecs:
            for n in (a, b):
                if targets_raw and n not in targets_raw:
                    raise ConfigError(f"{source}: key 'loss_vectors.{key}': joint {n!r} has no "
                                     "entry in 'targets'")
    return SkeletonConfig(name=str(data.get("name", "skeleton")), units=str(data.get("units", "m")),
                          joints=tuple(joints),
                          targets={str(k): str(v) for k, v in targets_raw.items()},
                          keypoint_format=data.get("keypoint_format"),
                          local_vectors=local_vectors, global_vectors=global_vectors)


#: libyaml's safe loader where PyYAML was built with it (the same documents, ~8x faster: a
#: ``kinepose fit`` process reads ~20 configuration files), else the pure-Python one
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml(text: str) -> Any:
    """``yaml.safe_load(text)`` through libyaml when available (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=_SAFE_LOADER)  # noqa: S506 - a safe loader


def load_skeleton_config(name_or_path: str | Path) -> SkeletonConfig:
    """Read and validate a built-in (``"kinepose19"``) or user skeleton YAML."""
    path = resolve_config(name_or_path, "skeletons")
    try:
        data = read_yaml(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from e
    return parse_skeleton_config(data, source=str(path))
