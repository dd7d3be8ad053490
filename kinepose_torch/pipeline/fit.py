"""Fit one keypoint file: read, check (units and up axis against the subject's anatomy),
convert to the skeleton's frame, scale the skeleton to the subject and fit; nothing is
written (:func:`~kinepose_torch.pipeline.export` writes, :mod:`.run` does both)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import DEFAULT_FPS, FileFitConfig, check_device

MIRRORED_ERROR = -0.5
"""Handedness agreement (:func:`~kinepose_torch.keypoints.reference_frames.check_handedness`)
at or below which mirrored input is an error unless ``handedness`` is given (above, down to
-0.2, a warning): left/right swapped in every frame gives -1."""

__all__ = ["FittedClip", "fit_file", "default_skeleton", "read_points",
           "closest_formats"]


@dataclass
class FittedClip:
    """What :func:`fit_file` computed for one file, ready for
    :func:`~kinepose_torch.pipeline.export`.

    Attributes:
        skeleton: The (subject-scaled) chain the motion was fitted with.
        result: The :class:`~kinepose_torch.ik.result.FitResult`.
        root: ``(T, 3)`` root translation, metres (world pelvis, or on the floor).
        canonical: ``(T, K, 3)`` the keypoints in the canonical H36M-17 layout (K = 17, or 23
            with the foot points for a chain with feet), metres.
        time: ``(T,)`` the input's time stamps (s) when it has a time column, else None.
        quality: ``(T,)`` link-direction error per frame, degrees: the quality report's
            ``frame_error_deg`` (NaN where no link is observed).
        fps: Frame rate.
        summary: Quality figures (``frames``, ``fit_s``, ``link_error_deg``, ...), taken from
            ``report``.
        config: The subject-scaled ``SkeletonConfig`` (``None`` when not scaled).
        report: The quality report (:class:`~kinepose_torch.eval.quality.FitQuality`).
        units: How one data unit became metres, in words (e.g. ``"mm (--units)"``).
    """

    skeleton: Any
    result: Any
    root: Any
    canonical: Any
    quality: Any
    fps: float
    summary: dict
    config: Any = None
    time: Any = None
    report: Any = None
    units: str = ""


def _frame_options(config: FileFitConfig, meta: dict[str, Any], fmt, path: Path
                   ) -> tuple[str, str | None, str]:
    from ..core.units import KEYPOINT_UNITS as UNITS

    # the options, then a format given by name (its YAML describes the data), then the
    # file's own convention (a .trc: OpenSim's Y-up ground), then the format's defaults
    file_axes = {} if config.format is not None else meta
    up = config.up_axis or file_axes.get("up_axis") or fmt.default_up_axis
    fwd = (config.forward_axis if config.forward_axis or config.up_axis
           else file_axes.get("forward_axis") or fmt.default_forward_axis)
    units = config.units or meta.get("units") or fmt.default_units or "m"
    if units not in UNITS:
        raise ValueError(f"{path}: the file gives its units as {units!r}, not one of "
                         f"{', '.join(UNITS)}; pass --units")
    return up, fwd, units


def _check_anatomy(points, fmt, up: str, units: str, config: FileFitConfig, path: Path,
                   notes: list[str]) -> None:
    """Units and up axis against the subject (error unless the option was explicit)."""
    from ..keypoints.anatomy import PLAUSIBLE_HEIGHT_M, check_frame

    chk = check_frame(points, fmt, up, units)
    lo, hi = PLAUSIBLE_HEIGHT_M
    if chk.units_plausible is False:
        h = chk.height
        what = (f"the subject would be {h:.3g} m tall (ankle to head) with --units {units}, "
                f"implausible for a person (expected {lo:g}-{hi:g} m)")
        if chk.suggested_units:
            what += f"; the file looks like {chk.suggested_units}: pass --units " \
                    f"{chk.suggested_units}"
        else:
            what += "; no --units makes it plausible: check the data"
        if config.units is None:
            raise ValueError(f"{path}: {what} (or --units {units} to fit it anyway)")
        notes.append(f"{what}; fitting anyway as --units {units} was given")
    if chk.up_plausible is False:
        what = (f"the data's up direction (hips to head) is {chk.up_angle_deg:.0f} deg from "
                f"--up-axis {up} and closest to {chk.data_up_axis}: pass --up-axis "
                f"{chk.data_up_axis}")
        if config.up_axis is None:
            raise ValueError(f"{path}: {what} (or --up-axis {up} if the subject really lies "
                             "that way)")
        notes.append(f"{what}; fitting anyway as --up-axis {up} was given")
    if chk.mirrored and config.handedness is None:
        what = (f"the keypoints look mirrored (agreement {chk.handedness:.2f}): the input "
                "axes are left-handed or left/right labels are swapped; pass "
                "--handedness left if the axes are left-handed")
        if chk.handedness is not None and chk.handedness <= MIRRORED_ERROR:
            raise ValueError(f"{path}: {what}, swap the labels if they are swapped (or "
                             "--handedness right to fit it anyway)")
        notes.append(what)


def _check_layout(points, fmt, meta: dict[str, Any], config: FileFitConfig, path: Path,
                  notes: list[str]) -> None:
    """Unnamed points in a layout their geometry contradicts (COCO order read as H36M):
    an error when the format was not given, else a warning."""
    if meta.get("named_by_file") or points.shape[0] < 3:
        return  # the file names its points: the reader put them in the format's order
    from ..keypoints.layout import check_layout

    chk = check_layout(points, fmt)
    if chk.ok:
        return
    own = next(s for s in chk.scores if s.format == fmt.name)
    best = chk.scores[0]
    what = (f"the keypoints look like {chk.likely!r}, not {fmt.name!r} (as {fmt.name}, link "
            f"lengths vary {own.constancy:.2f} and left/right differ {own.symmetry:.2f}; as "
            f"{best.format}: {best.constancy:.2f} / {best.symmetry:.2f}): pass --format "
            f"{chk.likely}")
    if config.format is None:
        raise ValueError(f"{path}: {what} (or --format {fmt.name} to fit it anyway)")
    notes.append(f"{what}; fitting anyway as --format {fmt.name} was given")


def _units_source(config: FileFitConfig, meta: dict[str, Any], fmt, scale) -> str:
    """The assumption behind the data's size, in command-line words."""
    if scale.source == "subject_height":
        return f"scaled to --subject-height {config.subject_height:g} m"
    if scale.source == "units":
        where = ("--units" if config.units else "the file's units" if meta.get("units")
                 else f"format {fmt.name}'s default units")
        return f"{scale.units} ({where})"
    if scale.source == "format":
        return scale.description
    return f"{scale.description.replace('(give subject_height)', '')}".strip() + \
        " (pass --subject-height)"


def _fps(config: FileFitConfig, meta: dict[str, Any]) -> tuple[float, str]:
    from ..io.text_readers import fps_from_time

    if config.fps is not None:
        return float(config.fps), "--fps"
    if meta.get("fps") is not None:
        return float(meta["fps"]), "file"
    if meta.get("time") is not None:
        f = fps_from_time(meta["time"])
        if f is not None:
            return f, "time column"
    return DEFAULT_FPS, "default; pass --fps"


def fit_file(path: str | Path, config: FileFitConfig, notes: list[str] | None = None
             ) -> FittedClip:
    """Read, check, convert, scale and fit one keypoint file; no output is written.

    Args:
        path: Keypoint file (any reader of :data:`~kinepose_torch.pipeline.IN_TYPES`).
        config: The options of the fit.
        notes: Collects the warnings worded for the command line (implausible but explicit
            units or axes, mirrored input).
    Returns:
        :class:`FittedClip`.
    Raises:
        ValueError: unreadable or implausible input, bad options, or non-finite angles.
    """
    import torch

    from ..core.skeleton import load_skeleton
    from ..eval.metrics import quality_line
    from ..ik.fitter import KinePose
    from ..io.placement import root_trajectory
    from ..keypoints.formats import canonical_names_for, joint_points, to_canonical

    path = Path(path)
    notes = [] if notes is None else notes
    device = check_device(config.device)
    fmt, pts, meta = read_points(path, config, notes)
    units_said = meta.get("units_assumed", "")
    fps, fps_from = _fps(config, meta)
    dtype = config.torch_dtype
    sk = load_skeleton(config.skeleton or default_skeleton(fmt), dtype=dtype)
    scale_report, cfg = None, None
    if config.static is not None and not config.scale:
        raise ValueError("--static scales the skeleton from a static trial; with --no-scale "
                         "nothing is scaled (drop one of them)")
    if config.scale:
        from ..core.skeleton import Skeleton
        from ..keypoints.scaling import scale_skeleton

        s_fmt, s_pts = fmt, pts
        if config.static is not None:
            s_fmt, s_pts, _ = read_points(Path(config.static), config, notes)
        cfg, scale_report = scale_skeleton(sk, s_pts, s_fmt, units="m")
        sk = Skeleton(cfg, dtype=dtype)
    sk = sk.to(device)
    opts = config.fit
    mode = opts.mode
    conf = meta.get("confidence")
    kpt = torch.as_tensor(pts, dtype=torch.float64).to(device=device, dtype=dtype)
    conf_t = None if conf is None else torch.as_tensor(conf)
    if config.online:
        from ..ik.stream import KinePoseStream

        if opts.min_confidence and conf_t is not None:  # the stream takes no threshold
            low = conf_t.to(kpt.device) < opts.min_confidence
            kpt = torch.where(low[..., None], torch.full_like(kpt, math.nan), kpt)
        stream = (KinePoseStream(sk, lag=config.lag, keypoint_format=fmt)
                  if opts.temporal_weight is None else
                  KinePoseStream(sk, lag=config.lag, keypoint_format=fmt,
                                 temporal_weight=opts.temporal_weight))
        res = stream.run(kpt, conf_t)
        mode = "online"
    else:
        res = KinePose(sk).fit(kpt, keypoint_format=fmt, options=opts, confidence=conf_t)
    if not bool(torch.isfinite(res.params).all()):
        raise ValueError(f"{path}: the fit gave non-finite angles (nothing written); check the "
                         "keypoints for extreme values")
    # world-space input keeps its pelvis; root-relative input stands on the floor, or walks
    # on it (config.ground: the stance foot held still)
    root, world = root_trajectory(res.positions.detach(), joint_points(sk, kpt, fmt)[:, 0])
    contact = _ground(res.positions.detach(), sk, fps, root, world, config, notes)
    if contact is not None and config.ground and not world:
        root = contact[0]
    canon = to_canonical(kpt, fmt, canonical_names_for(sk))
    report = _quality(res, canon, canonical_names_for(sk), fps,
                      units_said if config.scale else None, config)
    # the fit's figures are the quality report's (one definition of each)
    summary = {"frames": res.num_frames, "fit_s": res.time_s,
               "link_error_deg": report.mean_link_error_deg,
               "quality": quality_line(report.frame_error_deg),
               "frames_on_bound": report.frames_on_bound,
               "frames_bridged": report.frames_bridged,
               "frames_on_bound_per_dof": dict(report.frames_on_bound_per_dof),
               "mode": mode, "method": opts.method, "fps": fps, "fps_from": fps_from}
    if scale_report is not None:
        summary["scale"] = scale_report
    summary["format"], summary["skeleton"] = fmt.name, sk.config.name
    if contact is not None:
        summary["foot_sliding_mm"] = contact[1]
    stamps = meta.get("time")
    if stamps is not None and len(stamps) != res.num_frames:
        stamps = None
    summary.update(units=units_said, quality_report=report)
    notes.extend(w.message for w in report.warnings)
    return FittedClip(sk, res, root, canon, report.frame_error_deg, fps, summary, cfg, stamps,
                      report, units_said)


def _ground(positions: Any, sk: Any, fps: float, root: Any, world: bool,
            config: FileFitConfig, notes: list[str]) -> tuple[Any, dict] | None:
    """``(derived root path, foot sliding figures)`` for a chain with ankles, else None:
    sliding of the stance feet in mm per stance frame for the root as exported (``output``)
    and, for root-relative input, with the pelvis fixed (``fixed``) and on the path that
    ``--ground`` gives (``ground``) (:mod:`kinepose_torch.io.foot_contact`)."""
    from ..core.units import UNIT_M, unit_scale
    from ..io.foot_contact import foot_groups, foot_sliding, ground_root_path

    if not foot_groups(sk):
        if config.ground:
            raise ValueError(f"--ground: skeleton {sk.config.name!r} has no ankles or feet")
        return None
    mm = 1000.0 * (unit_scale(sk.config.units, "m") if sk.config.units in UNIT_M else 1.0)
    contact = ground_root_path(positions, sk, fps)
    rel = positions.to(root.dtype) - positions[:, :1].to(root.dtype)
    figures = {"stance_fraction": contact.stance_fraction}
    if config.ground and world:
        notes.append("--ground applies to root-relative input; this file's pelvis moves in "
                     "the world and is kept")
    if not world:
        figures["fixed"] = contact.sliding_before * mm
        figures["ground"] = contact.sliding_after * mm
    out_root = contact.root.to(root.dtype) if (config.ground and not world) else root
    figures["output"] = foot_sliding(rel + out_root[:, None], foot_groups(sk), contact.stance) * mm
    return contact.root, figures


def default_skeleton(fmt: Any) -> str:
    """The chain for a format when none is asked for: ``kinepose19_feet`` when the format
    has foot keypoints (:func:`~kinepose_torch.keypoints.formats.has_feet`), else
    ``kinepose19_adult`` (the paper's chain with published adult ROMs: on the shared real
    clips 35 % / 0 % of frames on a bound against 100 % / 93 % with ``kinepose19``, link error
    1.25 / 0.33 deg against 3.83 / 1.57, docs/real-data.md). The paper's protocol names
    ``kinepose19`` itself."""
    from ..keypoints.formats import has_feet

    return "kinepose19_feet" if has_feet(fmt) else "kinepose19_adult"


def read_points(path: Path, config: FileFitConfig, notes: list[str]
                ) -> tuple[Any, Any, dict[str, Any]]:
    """``(format, points (T, K, 3) in the skeleton frame, metres, meta)`` of one keypoint
    file: the format given, else the one detected from the file's keypoint names (a .bvh:
    from its joints), else h36m17; the file's axes (a .trc: OpenSim's Y-up ground frame,
    kept by the outputs); the layout of unnamed points, the units and the up axis checked
    against the subject; metres through
    :func:`~kinepose_torch.keypoints.subject_scale.input_scale` (``meta["units_assumed"]``
    says how).

    Raises:
        ValueError: named keypoints that match no built-in format (the two closest named),
            unreadable or implausible input.
    """
    from ..io.bvh_keypoints import default_format
    from ..io.readers import read_keypoints
    from ..keypoints.formats import as_format
    from ..keypoints.reference_frames import to_skeleton_frame
    from ..keypoints.subject_scale import input_scale

    names = None
    if config.format is not None or path.suffix.lower() == ".bvh":
        fmt = as_format(config.format or default_format(path))
    else:
        points, meta = read_keypoints(path, None, key=config.key)
        names = meta.get("keypoint_names")
        fmt = as_format(meta.get("detected_format") or "h36m17")
    try:
        points, meta = read_keypoints(path, fmt, key=config.key)
    except ValueError as e:
        if names is None or config.format is not None:
            raise
        raise ValueError(f"{e}; its keypoint names ({', '.join(names[:6])}, ...) match no "
                         f"built-in format ({closest_formats(names)}): pass --format with a "
                         "format YAML mapping them (`kinepose formats` lists them)") from None
    up, fwd, units = _frame_options(config, meta, fmt, path)
    _check_layout(points, fmt, meta, config, path, notes)
    if config.subject_height is None:
        _check_anatomy(points, fmt, up, units, config, path, notes)
    scale = input_scale(points, fmt, units, config.subject_height)
    meta["units_assumed"] = _units_source(config, meta, fmt, scale)
    pts = to_skeleton_frame(points, up_axis=up, forward_axis=fwd, units="normalized",
                            fmt=fmt, handedness=config.handedness or "right",
                            check=False) * scale.metres_per_unit
    return fmt, pts, meta


def closest_formats(names: list[str], count: int = 2) -> str:
    """The built-in formats sharing the most keypoints with ``names``, and what they lack."""
    from ..keypoints.formats import list_formats, load_keypoint_format

    have = set(names)
    scored = []
    for name in list_formats():
        fmt = load_keypoint_format(name)
        lack = [k for k in fmt.keypoints if k not in have]
        scored.append((len(lack), name, lack))
    scored.sort()
    return "; ".join(f"{n} lacks {', '.join(lack[:4])}" for _, n, lack in scored[:count])


def _quality(res, canon, names, fps: float, units: str | None, config: FileFitConfig):
    """The fit's quality report (the stream's result carries no keypoints: the canonical
    ones are passed)."""
    from ..eval.quality import evaluate_fit

    own = res.keypoints is not None
    return evaluate_fit(res, None if own else canon, None if own else names,
                        fps=fps, assumed_units=units, thresholds=config.quality)
