"""Keypoint formats (``configs/keypoints/*.yaml``): names in order, derived points, defaults."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .config import resolve_config

__all__ = ["KeypointFormat", "load_keypoint_format"]


@dataclass(frozen=True)
class KeypointFormat:
    """A keypoint layout.

    Attributes:
        name: Format name, e.g. ``"h36m17"``.
        keypoints: Names in file order (``K`` entries).
        derived: Extra points, name -> list of keypoint names whose mean defines it.
        default_up_axis: Up axis of data in this format (e.g. ``"z"``, ``"-y"``).
        default_units: Units of data in this format (``"m"``, ``"mm"``, ...).
    """

    name: str
    keypoints: tuple[str, ...]
    derived: dict[str, tuple[str, ...]] = field(default_factory=dict)
    default_up_axis: str = "z"
    default_units: str = "m"


def load_keypoint_format(name_or_path: str | Path) -> KeypointFormat:
    """Load a built-in keypoint format (``"h36m17"``) or a format YAML by path."""
    path = resolve_config(name_or_path, "keypoints")
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict) or not isinstance(data.get("keypoints"), list):
        raise ValueError(f"{path}: key 'keypoints' (a list of names) missing")
    derived = {str(k): tuple(v) for k, v in (data.get("derived") or {}).items()}
    return KeypointFormat(name=str(data.get("name", path.stem)),
                          keypoints=tuple(str(k) for k in data["keypoints"]), derived=derived,
                          default_up_axis=str(data.get("default_up_axis", "z")),
                          default_units=str(data.get("default_units", "m")))
