"""The package's errors: one base, :class:`KinePoseError`, a ``ValueError`` (so callers that
catch ``ValueError`` keep working), and one subclass per kind of mistake. Every message names
the argument, option, file (and line) or shape at fault.
"""

from __future__ import annotations

__all__ = ["KinePoseError", "InputError", "FormatError", "ConfigError", "OptionsError"]


class KinePoseError(ValueError):
    """Base of every error kinepose_torch raises on bad input, files or options."""


class InputError(KinePoseError):
    """Keypoints, confidences or parameters of the wrong shape, type or values."""


class FormatError(KinePoseError):
    """A file that cannot be read as the format it claims (names the file and line), or a
    keypoint format that is unknown or lacks what is needed."""


class ConfigError(KinePoseError):
    """An invalid skeleton config (YAML or dict): names the key and the file."""


class OptionsError(KinePoseError):
    """An unknown option name (the valid ones are listed), a value outside its range, or
    options that contradict each other."""
