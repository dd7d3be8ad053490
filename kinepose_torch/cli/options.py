"""Options of ``kinepose fit``, ``formats`` and ``plot``: parsers, value checks, conflicts.

Value checks run in argparse (``--fps 0`` is a usage error, exit code 2); combinations that
contradict each other (``--patch 5 --mode frame``) and unavailable devices raise a
``ValueError`` worded in command-line spelling (exit code 1). Axis values that start with a
dash (``--up-axis -y``) are accepted as written (:func:`.argtypes.normalize_argv`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..core.units import KEYPOINT_UNITS, UNIT_M
from ..ik.options import MODES
from ..ik.solvers import METHODS
from ..io.opensim_coords import CONVENTIONS
from ..io.placement import UP_CHOICES
from ..keypoints.formats import AXES as _ALL_AXES
from ..pipeline.config import IN_TYPES, OUT_TYPES, FileFitConfig, check_device
from .argtypes import nonnegative_float, positive_float, positive_int
from .fit_distributed import add_distributed_arguments

__all__ = ["AXES", "add_fit_arguments", "add_formats_arguments", "add_plot_arguments",
           "check_fit_options", "check_device", "file_fit_config", "resolve_mode"]

AXES = list(_ALL_AXES[:6])  # x y z -x -y -z (the "+x" spellings are accepted in Python only)


def add_fit_arguments(f: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose fit``."""
    f.description = ("Fit the skeleton to 3D keypoints and write joint orientations. INPUT is "
                     f"a keypoint file ({' '.join(IN_TYPES)}) or a folder of them; "
                     f"OUT a file ({' '.join(OUT_TYPES)}; repeat --out for several from one "
                     "fit) or, for a folder, an output folder.")
    f.add_argument("input", help="keypoint file or folder")
    f.add_argument("--out", required=True, action="append",
                   help="output file (.bvh/.mot/.npz/.csv/.trc/.glb/.gltf/.fbx), repeatable: "
                        "--out a.bvh --out a.mot writes both from one fit (a .mot comes with "
                        "its .osim model; a .trc holds the fitted joint centres); or an output "
                        "folder")
    f.add_argument("--ext", action="append", choices=[e[1:] for e in OUT_TYPES], default=None,
                   help="output type(s) when --out is a folder, repeatable (default bvh)")
    f.add_argument("--format", default=None,
                   help="keypoint format of the input: a name (see `kinepose formats`) or a "
                        "format YAML (e.g. a marker-to-keypoint mapping for .trc/.c3d); "
                        "default: chosen from the file's keypoint names (Pose2Sim, OpenCap, "
                        "OpenPose, MediaPipe, BVH joints, ...), else h36m17")
    f.add_argument("--skeleton", default=None,
                   help="built-in skeleton name or skeleton YAML path (default: "
                        "kinepose19_feet when the format has foot keypoints, else "
                        "kinepose19_adult; kinepose19 is the paper's chain)")
    f.add_argument("--static", default=None,
                   help="static trial (a keypoint file) to scale the skeleton from, instead "
                        "of the motion itself")
    f.add_argument("--ground", action="store_true",
                   help="root-relative input (a lifter's): walk on the ground, the stance foot "
                        "held still and the pelvis path derived from it (heights >= 0)")
    f.add_argument("--convention", choices=CONVENTIONS, default="opensim",
                   help=".mot coordinates: opensim (Rajagopal, LaiUhlrich 2022, Pose2Sim "
                        "models: knee flexion positive; default) or gait2392 (legacy "
                        "gait2392/2354: knee flexion negative)")
    f.add_argument("--mode", choices=MODES, default=None,
                   help="algorithm: frame (paper 1a/1b), patch (paper 2), sequence (default)")
    f.add_argument("--temporal-fit", dest="temporal_fit", action="store_true",
                   help="a temporal fit (patches with --patch M, else the whole sequence; the "
                        "default): refuses --mode frame")
    f.add_argument("--temporal", choices=("adaptive", "paper"), default=None,
                   help="temporal weighting, as the API's temporal=: adaptive (per frame and "
                        "joint from the data; default) or paper (the paper's uniform Eq. 8/10)")
    f.add_argument("--warm-start", action="store_true", help="frame mode: start from the "
                   "previous frame (paper 1b)")
    f.add_argument("--patch", type=positive_int, default=None,
                   help="patch size M (implies --mode patch)")
    f.add_argument("--lambda", dest="lam", type=nonnegative_float, default=None,
                   help="temporal weight lambda, motion-scaled (default 0.5 sequence, 0.1 patch)")
    f.add_argument("--method", default=None, choices=METHODS,
                   help="solver (default lm)")
    f.add_argument("--min-confidence", dest="min_confidence", type=nonnegative_float,
                   default=None, help="keypoints whose confidence (from the file: MediaPipe "
                   "visibility, COCO/OpenPose scores, a 4th column) is below this count as "
                   "missing; the temporal term bridges them")
    f.add_argument("--fps", type=positive_float, default=None,
                   help="frame rate (default: from the file or its time column, else 50)")
    f.add_argument("--up-axis", choices=AXES, default=None,
                   help="input up axis, e.g. --up-axis -y (default: the format's; checked "
                        "against the data unless given)")
    f.add_argument("--forward-axis", choices=AXES, default=None,
                   help="input forward axis (default: the format's)")
    f.add_argument("--handedness", choices=["right", "left"], default=None,
                   help="handedness of the input axes (default right; left mirrors, e.g. Unity)")
    f.add_argument("--units", choices=KEYPOINT_UNITS, default=None,
                   help="input units (default: the file's or the format's; checked against "
                        "the subject's height unless given)")
    f.add_argument("--out-units", choices=tuple(UNIT_M), default=None,
                   help="units of BVH offsets / translations (default m)")
    f.add_argument("--bvh-up", choices=UP_CHOICES, default=None,
                   help="BVH output: up axis of the file (default y, as Blender and "
                        "MotionBuilder expect; z keeps ours)")
    f.add_argument("--no-scale", action="store_true",
                   help="keep the skeleton's link lengths (default: scale them to the subject)")
    f.add_argument("--save-skeleton", default=None,
                   help="also write the subject-scaled skeleton YAML here (after the fit)")
    f.add_argument("--key", default=None, help=".npz input: the array name")
    f.add_argument("--device", default="cpu", help="torch device (cpu, cuda, cuda:1, mps)")
    f.add_argument("--float64", action="store_true", help="fit in float64 (default float32)")
    f.add_argument("--force", action="store_true", help="overwrite existing outputs")
    f.add_argument("--online", action="store_true", help="fit causally frame by frame with "
                   "KinePoseStream (as a live stream would; --lag frames of delay)")
    f.add_argument("--lag", type=int, default=None,
                   help="--online: frames of delay (default 0)")
    f.add_argument("--subject-height", dest="subject_height", type=positive_float,
                   default=None, help="the subject's standing height in metres: the keypoints "
                   "are scaled to it whatever their units (default: from --units, the file "
                   "or the format's documented scale)")
    f.add_argument("--strict", action="store_true",
                   help="exit with code 3 when the fit gives any warning (outputs are still "
                        "written): for pipelines that must not pass a doubtful result on")
    add_distributed_arguments(f)



def add_formats_arguments(fm: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose formats``."""
    fm.add_argument("name", nargs="?", help="show one format's keypoints")


def add_plot_arguments(pl: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose plot``."""
    pl.add_argument("input", help=".npz from `kinepose fit --out X.npz`")
    pl.add_argument("--out", required=True, help="output folder for the PNG / GIF files")
    pl.add_argument("--frames", default=None,
                    help="comma-separated frames for the 3D views (default: 4 spread frames)")
    pl.add_argument("--animate", action="store_true", help="also write an animation (GIF)")
    pl.add_argument("--force", action="store_true", help="overwrite existing outputs")


def resolve_mode(args: argparse.Namespace) -> tuple[str, int]:
    """``(mode, patch size)`` from ``--mode``, ``--patch``, ``--warm-start``."""
    mode = args.mode
    if mode is None:
        mode = "patch" if args.patch else ("frame" if args.warm_start else "sequence")
    return mode, args.patch or 5


def check_fit_options(args: argparse.Namespace) -> None:
    """Refuse option combinations where one would be silently ignored.

    Raises:
        ValueError: naming the options in command-line spelling.
    """
    mode, _ = resolve_mode(args)
    if args.online:
        given = [o for o, v in (("--mode", args.mode), ("--patch", args.patch),
                                ("--warm-start", args.warm_start or None),
                                ("--temporal", args.temporal or None),
                                ("--method", args.method)) if v is not None]
        if given:
            raise ValueError(f"--online fits frame by frame with the stream's own LM solver; "
                             f"{' / '.join(given)} would be ignored: drop one of them")
    elif args.lag is not None:
        raise ValueError(f"--lag {args.lag} applies to --online; add --online or drop --lag")
    if args.lag is not None and args.lag < 0:
        raise ValueError(f"--lag: frames of delay, >= 0, got {args.lag}")
    if args.patch is not None and mode != "patch":
        raise ValueError(f"--patch {args.patch} applies to --mode patch, not --mode {mode}; "
                         "drop one of them")
    if args.warm_start and mode != "frame":
        raise ValueError(f"--warm-start applies to --mode frame, not --mode {mode}; drop one "
                         "of them")
    if args.temporal_fit and mode == "frame":
        raise ValueError("--temporal-fit asks for a temporal fit, --mode frame/--warm-start "
                         "for a frame-by-frame one; drop one of them")
    if args.temporal is not None and mode == "frame":
        raise ValueError(f"--temporal {args.temporal} weights the temporal term; --mode frame "
                         "has none (use --mode patch or sequence, or drop --temporal)")
    if args.static is not None and args.no_scale:
        raise ValueError("--static scales the skeleton from a static trial; with --no-scale "
                         "nothing is scaled (drop one of them)")
    if args.lam is not None and mode == "frame":
        raise ValueError(f"--lambda {args.lam:g} is the temporal weight; --mode frame has no "
                         "temporal term (use --mode patch or sequence, or drop --lambda)")
    if args.save_skeleton is not None and args.no_scale:
        raise ValueError("--save-skeleton writes the subject-scaled skeleton; with --no-scale "
                         "nothing is scaled (drop one of them)")
    if args.save_skeleton is not None and Path(args.save_skeleton).suffix.lower() not in (
            ".yaml", ".yml"):
        raise ValueError(f"--save-skeleton {args.save_skeleton}: must end in .yaml or .yml")
    if args.forward_axis is not None and args.up_axis is not None \
            and args.forward_axis.lstrip("-") == args.up_axis.lstrip("-"):
        raise ValueError(f"--forward-axis {args.forward_axis} must be perpendicular to "
                         f"--up-axis {args.up_axis}")


def file_fit_config(args: argparse.Namespace) -> FileFitConfig:
    """The :class:`~kinepose_torch.pipeline.FileFitConfig` of ``kinepose fit``'s arguments
    (after :func:`check_fit_options`): the one place an argument becomes an option."""
    from ..ik.options import FitOptions

    mode, patch = resolve_mode(args)
    fit = FitOptions(mode=mode, method=args.method or "lm", warm_start=args.warm_start,
                     patch_size=patch, temporal_weight=args.lam,
                     min_confidence=args.min_confidence or 0.0,
                     **({} if args.temporal is None else {"temporal": args.temporal}))
    return FileFitConfig(
        format=args.format, skeleton=args.skeleton, static=args.static,
        convention=args.convention, ground=args.ground, fit=fit, online=args.online,
        lag=args.lag or 0, fps=args.fps, subject_height=args.subject_height,
        up_axis=args.up_axis, forward_axis=args.forward_axis,
        handedness=args.handedness, units=args.units, key=args.key,
        scale=not args.no_scale, save_skeleton=args.save_skeleton, out_units=args.out_units,
        bvh_up=args.bvh_up, overwrite=args.force, device=args.device,
        dtype="float64" if args.float64 else "float32")
