"""What a file fit is asked to do: :class:`FileFitConfig`, one frozen object of every option.

``kinepose fit`` maps its arguments to one (:func:`kinepose_torch.cli.options.file_fit_config`);
Lightning's folder fits (:mod:`kinepose_torch.lightning.predict`) and the ``link_error`` sweep
build one directly. The pipeline functions (:func:`~kinepose_torch.pipeline.fit_file`,
:func:`~kinepose_torch.pipeline.export`, ...) read nothing else.

Messages name options in command-line spelling (``--units``, ``--force``): the config is the
command's options, and the command is where users meet them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ..core.errors import OptionsError
from ..core.units import KEYPOINT_UNITS, UNIT_M
from ..eval.quality_warnings import QualityThresholds
from ..ik.options import FitOptions, OptionsBase
from ..io.opensim_coords import CONVENTIONS
from ..io.placement import UP_CHOICES
from ..io.readers import READERS
from ..keypoints.formats import AXES

__all__ = ["FileFitConfig", "DEFAULT_FPS", "IN_TYPES", "OUT_TYPES", "check_device"]

DEFAULT_FPS = 50.0  # when neither the config nor the file gives a frame rate
OUT_TYPES = (".bvh", ".mot", ".npz", ".csv", ".trc", ".glb", ".gltf", ".fbx")  # what
# :func:`pipeline.export` writes (.glb/.gltf need pygltflib, .fbx also Blender's bpy)
IN_TYPES = tuple(READERS)
HANDEDNESS = ("right", "left")
DTYPES = ("float32", "float64")


def _optional_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value is not None and (not isinstance(value, str) or value not in choices):
        raise OptionsError(f"FileFitConfig.{name}: one of {choices} or None, got {value!r}")


@dataclass(frozen=True)
class FileFitConfig(OptionsBase):
    """Every option of fitting one keypoint file and writing its outputs.

    ``None`` means "not given": the file's or the format's value is used, and for ``units``
    and ``up_axis`` an implausible value is then an error (a given one only warns).

    Attributes:
        format: Keypoint format name or YAML path; ``None``: chosen from the file's keypoint
            names (.trc, .csv, .c3d, .bvh: Pose2Sim's and OpenCap's marker sets, ...), else
            h36m17.
        skeleton: Built-in skeleton name or skeleton YAML path; ``None``: ``kinepose19_feet``
            when the format has foot keypoints (heels and big toes), else ``kinepose19_adult``.
        static: A static trial (keypoint file, same format rules) to scale the skeleton from
            instead of the motion itself.
        convention: Coordinate convention of ``.mot`` outputs: ``"opensim"`` (modern
            full-body models, knee flexion positive) or ``"gait2392"`` (legacy).
        ground: Root-relative input (a lifter's, the pelvis fixed): give the root the path
            that holds each stance foot still on the ground (stance from foot speed; heights
            >= 0); :mod:`kinepose_torch.io.foot_contact`. World-space input keeps its own.
        fit: How :meth:`~kinepose_torch.ik.fitter.KinePose.fit` fits (mode, method,
            lambda, patch size, minimum confidence, ...).
        online: Fit causally frame by frame with
            :class:`~kinepose_torch.ik.stream.KinePoseStream` (``fit.temporal_weight`` and
            ``fit.min_confidence`` apply), ``lag`` frames of delay.
        lag: Frames of delay of the online fit (>= 0).
        fps: Frame rate (> 0); ``None``: the file's, its time column's, else
            :data:`DEFAULT_FPS`.
        up_axis, forward_axis: Input axes (``"x"`` ... ``"-z"``); ``None``: the format's.
        handedness: ``"right"`` / ``"left"`` input axes; ``None``: right (no mirror note).
        units: Input units (:data:`~kinepose_torch.core.units.KEYPOINT_UNITS`); ``None``: the
            file's or the format's, else metres.
        key: Array name of an ``.npz`` input.
        scale: Scale the skeleton's links to the subject.
        save_skeleton: Also write the subject-scaled skeleton YAML here (after the outputs).
        out_units: Units of BVH offsets and translations (``m``, ``cm``, ``mm``).
        bvh_up: Up axis of written BVH files (``"y"`` default, ``"z"``).
        overwrite: Replace existing outputs (``--force``).
        device: Torch device name (``"cpu"``, ``"cuda:1"``, ...).
        dtype: ``"float32"`` or ``"float64"``.
        subject_height: The subject's standing height, metres (``--subject-height``): the
            data are scaled to it whatever their units
            (:func:`~kinepose_torch.keypoints.subject_scale.input_scale`); ``None``: the
            units (or the format's documented scale) decide.
        quality: Thresholds of the quality report's warnings
            (:class:`~kinepose_torch.eval.quality_warnings.QualityThresholds`).
        sidecar: Write ``<output stem>.quality.json`` beside every output.
    """

    format: str | None = None
    skeleton: str | None = None
    static: str | None = None
    convention: str = "opensim"
    ground: bool = False
    fit: FitOptions = field(default_factory=FitOptions)
    online: bool = False
    lag: int = 0
    fps: float | None = None
    up_axis: str | None = None
    forward_axis: str | None = None
    handedness: str | None = None
    units: str | None = None
    key: str | None = None
    scale: bool = True
    save_skeleton: str | None = None
    out_units: str | None = None
    bvh_up: str | None = None
    overwrite: bool = False
    device: str = "cpu"
    dtype: str = "float32"
    subject_height: float | None = None
    quality: QualityThresholds = field(default_factory=QualityThresholds)
    sidecar: bool = True

    _spec: ClassVar[dict[str, tuple]] = {
        "online": ("bool",),
        "lag": ("int", 0, False, False),
        "fps": ("float", 0, True, True),
        "scale": ("bool",),
        "overwrite": ("bool",),
        "dtype": ("choice", DTYPES),
        "convention": ("choice", CONVENTIONS),
        "ground": ("bool",),
        "subject_height": ("float", 0, True, True),
        "sidecar": ("bool",),
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.quality, QualityThresholds):
            raise ValueError(f"FileFitConfig.quality: expected QualityThresholds, got "
                             f"{type(self.quality).__name__}")
        if self.subject_height is not None and not 0.3 <= self.subject_height <= 3.0:
            raise ValueError(f"--subject-height {self.subject_height:g}: a standing height in "
                             "metres (0.3 to 3.0)")
        if not isinstance(self.fit, FitOptions):
            raise OptionsError(f"FileFitConfig.fit: expected FitOptions, got "
                             f"{type(self.fit).__name__}")
        for name in ("up_axis", "forward_axis"):
            _optional_choice(name, getattr(self, name), AXES)
        _optional_choice("handedness", self.handedness, HANDEDNESS)
        _optional_choice("units", self.units, KEYPOINT_UNITS)
        _optional_choice("out_units", self.out_units, tuple(UNIT_M))
        _optional_choice("bvh_up", self.bvh_up, UP_CHOICES)
        for name in ("format", "key", "save_skeleton", "static", "skeleton"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, str):
                object.__setattr__(self, name, str(v))  # a Path is fine

    @classmethod
    def flat_names(cls) -> tuple[str, ...]:
        """The names :meth:`from_mapping` takes: the fields (but ``fit``), then
        :class:`~kinepose_torch.ik.options.FitOptions`'s."""
        return tuple(n for n in cls.names() if n != "fit") + FitOptions.names()

    @classmethod
    def check_flat_names(cls, names, where: str | None = None) -> None:
        """``ValueError`` listing the valid names if any of ``names`` is not one of
        :meth:`flat_names`."""
        bad = sorted(set(names) - set(cls.flat_names()))
        if bad:
            raise OptionsError(f"{where or cls.__name__}: unknown option(s) {bad}; valid: "
                             f"{sorted(cls.flat_names())}")

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any], where: str | None = None
                     ) -> FileFitConfig:
        """A config from flat option names (:meth:`flat_names`): its own fields and those of
        :class:`~kinepose_torch.ik.options.FitOptions` (``mode``, ``temporal_weight``, ...).

        Raises:
            ValueError: an unknown name (listing the valid ones) or an invalid value.
        """
        cls.check_flat_names(options, where)
        fit_names = set(FitOptions.names())
        fit = {k: v for k, v in options.items() if k in fit_names}
        own = {k: v for k, v in options.items() if k not in fit_names}
        return cls(fit=FitOptions(**fit), **own)

    @property
    def torch_dtype(self):
        """``torch.float32`` or ``torch.float64``."""
        import torch

        return torch.float64 if self.dtype == "float64" else torch.float32


def check_device(name: str):
    """The torch device named by ``--device``, or a ``ValueError`` saying why it cannot be
    used here (unknown name, no CUDA in this torch build or machine, index out of range)."""
    import torch

    try:
        dev = torch.device(name)
    except (RuntimeError, ValueError, TypeError):
        raise OptionsError(f"--device {name}: not a torch device (use cpu, cuda, cuda:N or "
                         "mps)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = (f"built with CUDA {torch.version.cuda}" if torch.version.cuda
                     else "a CPU-only build")
            raise OptionsError(f"--device {name}: CUDA is not available (torch "
                             f"{torch.__version__}, {build}; no usable GPU found); use "
                             "--device cpu, or install a CUDA build of torch (see README, "
                             "Set up)")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise OptionsError(f"--device {name}: only {torch.cuda.device_count()} CUDA "
                             "device(s) here")
    elif dev.type == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise OptionsError(f"--device {name}: MPS is not available here; use --device cpu")
    elif dev.type != "cpu":
        raise OptionsError(f"--device {name}: only cpu, cuda and mps are supported")
    return dev
