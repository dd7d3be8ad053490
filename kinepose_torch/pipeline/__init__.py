"""The file pipeline: fit keypoint files and write their motion, without any command line.

:class:`FileFitConfig` holds every option of a file fit; :func:`fit_file` reads, checks and
fits one file; :func:`export` writes a fitted clip by its suffix; :func:`check_outputs`
refuses outputs that cannot be written before any work; :func:`fit_and_export` does all of it
for one file. ``kinepose fit`` (:mod:`kinepose_torch.cli`) maps its arguments to a
:class:`FileFitConfig`; Lightning's folder fits and the sweeps call these functions directly.

Imports run one way: ``cli -> lightning -> pipeline -> ik, io, keypoints, eval, core``.
"""

from .config import DEFAULT_FPS, IN_TYPES, OUT_TYPES, FileFitConfig, check_device
from .fit import FittedClip, fit_file
from .outputs import check_outputs, export, input_files, output_names
from .run import fit_and_export

__all__ = ["FileFitConfig", "FittedClip", "fit_file", "export", "check_outputs",
           "fit_and_export", "input_files", "output_names", "check_device", "DEFAULT_FPS",
           "IN_TYPES", "OUT_TYPES"]
