"""The chain itself: skeleton configs, the ``Skeleton`` module, batched FK, the pose type,
rotations, motion quantities and the package's errors.

The names load on first use (:mod:`kinepose_torch.core.lazy_exports`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .lazy_exports import lazy_exports as _lazy_exports

if TYPE_CHECKING:
    from .config import JointConfig, SkeletonConfig, load_skeleton_config, parse_skeleton_config
    from .errors import ConfigError, FormatError, InputError, KinePoseError, OptionsError
    from .pose import Pose
    from .skeleton import FKOutput, Skeleton, load_skeleton

#: public name -> the module that defines it (imported on first access)
_EXPORTS: dict[str, str] = {
    "Skeleton": ".skeleton",
    "load_skeleton": ".skeleton",
    "FKOutput": ".skeleton",
    "Pose": ".pose",
    "SkeletonConfig": ".config",
    "JointConfig": ".config",
    "load_skeleton_config": ".config",
    "parse_skeleton_config": ".config",
    "KinePoseError": ".errors",
    "InputError": ".errors",
    "FormatError": ".errors",
    "ConfigError": ".errors",
    "OptionsError": ".errors",
}

__all__ = [
    "Skeleton",
    "load_skeleton",
    "FKOutput",
    "Pose",
    "SkeletonConfig",
    "JointConfig",
    "load_skeleton_config",
    "parse_skeleton_config",
    "KinePoseError",
    "InputError",
    "FormatError",
    "ConfigError",
    "OptionsError",
]

__getattr__, __dir__ = _lazy_exports(__name__, _EXPORTS, __all__)
