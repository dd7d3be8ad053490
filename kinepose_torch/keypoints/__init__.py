"""Keypoint formats (layouts of lifters' outputs), frames of reference and subject scaling.

The names load on first use (:mod:`kinepose_torch.core.lazy_exports`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.lazy_exports import lazy_exports

if TYPE_CHECKING:
    from .formats import KeypointFormat, load_keypoint_format
    from .reference_frames import to_skeleton_frame
    from .scaling import scale_skeleton, write_skeleton_yaml

#: public name -> the module that defines it (imported on first access)
_EXPORTS: dict[str, str] = {
    "KeypointFormat": ".formats",
    "load_keypoint_format": ".formats",
    "to_skeleton_frame": ".reference_frames",
    "scale_skeleton": ".scaling",
    "write_skeleton_yaml": ".scaling",
}

__all__ = [
    "KeypointFormat",
    "load_keypoint_format",
    "to_skeleton_frame",
    "scale_skeleton",
    "write_skeleton_yaml",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
