"""The file pipeline: fit keypoint files and write their motion, without any command line.

:class:`FileFitConfig` holds every option of a file fit; :func:`fit_file` reads, checks and
fits one file; :func:`export` writes a fitted clip by its suffix; :func:`check_outputs`
refuses outputs that cannot be written before any work; :func:`fit_and_export` does all of it
for one file. ``kinepose fit`` (:mod:`kinepose_torch.cli`) maps its arguments to a
:class:`FileFitConfig`; Lightning's folder fits and the sweeps call these functions directly.

Imports run one way: ``cli -> lightning -> pipeline -> ik, io, keypoints, eval, core``.

The names load on first use (:mod:`kinepose_torch.core.lazy_exports`), so that the
command line's parser reads the constants of :mod:`.config` without importing the fit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.lazy_exports import lazy_exports

if TYPE_CHECKING:
    from .config import DEFAULT_FPS, IN_TYPES, OUT_TYPES, FileFitConfig, check_device
    from .fit import FittedClip, fit_file
    from .outputs import check_outputs, export, input_files, output_names
    from .run import fit_and_export

_EXPORTS: dict[str, str] = {
    "DEFAULT_FPS": ".config",
    "IN_TYPES": ".config",
    "OUT_TYPES": ".config",
    "FileFitConfig": ".config",
    "check_device": ".config",
    "FittedClip": ".fit",
    "fit_file": ".fit",
    "check_outputs": ".outputs",
    "export": ".outputs",
    "input_files": ".outputs",
    "output_names": ".outputs",
    "fit_and_export": ".run",
}

__all__ = ["FileFitConfig", "FittedClip", "fit_file", "export", "check_outputs",
           "fit_and_export", "input_files", "output_names", "check_device", "DEFAULT_FPS",
           "IN_TYPES", "OUT_TYPES"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
