"""``kinepose fit``: read a keypoint file, check and convert it, fit once, write every output.

One input gives any number of outputs (``--out a.bvh --out a.mot --out a.npz``) from one fit.
Every output is checked before the input is read (suffix, folder, ``--force``, not the input
itself) and written through a temporary file; ``--save-skeleton`` is written after them, so a
failed fit leaves nothing behind. The units and up axis are checked against the subject's
anatomy (:mod:`kinepose_torch.keypoints.anatomy`): implausible values are an error unless
the option was given explicitly (then a warning). Folder mode is in :mod:`.batch`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .options import (
    IN_TYPES,
    OUT_TYPES,
    add_fit_parsers,
    check_device,
    check_fit_options,
    resolve_mode,
)

__all__ = ["add_fit_parsers", "run_command", "fit_file", "fit_path", "export_fitted",
           "FittedClip", "check_output", "check_outputs", "input_files", "single_outputs",
           "IN_TYPES", "OUT_TYPES", "DEFAULT_FPS"]

DEFAULT_FPS = 50.0  # when neither --fps nor the file gives a frame rate
ON_BOUND_TOL = 1e-4  # rad: a parameter this close to a ROM bound counts as on it


def run_command(args: argparse.Namespace) -> int:
    """Dispatch ``fit`` / ``formats`` / ``plot``."""
    if args.command == "formats":
        from .plot import formats_command

        return formats_command(args)
    if args.command == "plot":
        from .plot import plot_command

        return plot_command(args)
    return fit_command(args)


def fit_command(args: argparse.Namespace) -> int:
    """``kinepose fit INPUT --out ...``: one file, or every keypoint file of a folder."""
    check_fit_options(args)
    check_device(args.device)
    src = Path(args.input)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such file or folder")
    if getattr(args, "devices", None) is not None:
        from .fit_distributed import fit_distributed

        if len(args.out) != 1 or (args.ext and len(args.ext) > 1):
            raise ValueError("--devices: one --out folder and at most one --ext")
        args.ext = (args.ext or ["bvh"])[0]  # the Lightning path writes one type per file
        return fit_distributed(src, Path(args.out[0]), args)
    if src.is_dir():
        from .batch import fit_folder

        return fit_folder(src, args)
    summary = fit_file(src, single_outputs(src, args), args)
    return 0 if summary else 1


def single_outputs(src: Path, args: argparse.Namespace) -> list[Path]:
    """The outputs of a one-file fit: the ``--out`` files, or ``FOLDER/<stem>.<ext>`` per
    ``--ext`` when the only ``--out`` is an existing folder."""
    outs = [Path(o) for o in args.out]
    if len(outs) == 1 and outs[0].is_dir():
        return [outs[0] / f"{src.stem}.{e}" for e in (args.ext or ["bvh"])]
    if args.ext:
        raise ValueError(f"--ext {args.ext[0]} applies when --out is a folder; name the files "
                         "instead (--out motion.bvh --out motion.npz)")
    return outs


def check_outputs(outputs: list[Path], inputs: list[Path], force: bool) -> None:
    """Validate every output before any work: known suffix, distinct, writable folder, not an
    existing file without ``--force``, never an input file."""
    from ..io.atomic import check_writable

    seen: dict[str, Path] = {}
    ins = {str(p.resolve()) for p in inputs}
    for out in outputs:
        if out.suffix.lower() not in OUT_TYPES:
            raise ValueError(f"--out {out}: unknown output type {out.suffix or '(none)'!r}; "
                             f"use one of {', '.join(OUT_TYPES)}")
        key = str(out.resolve())
        if key in seen:
            raise ValueError(f"--out {out}: given twice")
        if key in ins:
            raise ValueError(f"--out {out}: is the input file; choose another name")
        seen[key] = out
        companions = [out.with_suffix(".osim")] if out.suffix.lower() == ".mot" else []
        for p in [out] + companions:  # a .mot comes with its OpenSim model
            try:
                check_writable(p, force)
            except FileExistsError:
                raise FileExistsError(f"{p} exists; pass --force to overwrite it") from None


def _frame_options(args: argparse.Namespace, meta: dict[str, Any], fmt, path: Path
                   ) -> tuple[str, str | None, str]:
    from ..core.units import KEYPOINT_UNITS as UNITS

    up = args.up_axis or fmt.default_up_axis
    fwd = args.forward_axis if args.forward_axis or args.up_axis else fmt.default_forward_axis
    units = args.units or meta.get("units") or fmt.default_units or "m"
    if units not in UNITS:
        raise ValueError(f"{path}: the file gives its units as {units!r}, not one of "
                         f"{', '.join(UNITS)}; pass --units")
    return up, fwd, units


def _check_anatomy(points, fmt, up: str, units: str, args: argparse.Namespace, path: Path,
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
        if args.units is None:
            raise ValueError(f"{path}: {what} (or --units {units} to fit it anyway)")
        notes.append(f"{what}; fitting anyway as --units {units} was given")
    if chk.up_plausible is False:
        what = (f"the data's up direction (hips to head) is {chk.up_angle_deg:.0f} deg from "
                f"--up-axis {up} and closest to {chk.data_up_axis}: pass --up-axis "
                f"{chk.data_up_axis}")
        if args.up_axis is None:
            raise ValueError(f"{path}: {what} (or --up-axis {up} if the subject really lies "
                             "that way)")
        notes.append(f"{what}; fitting anyway as --up-axis {up} was given")
    if chk.mirrored and args.handedness is None:
        notes.append(f"the keypoints look mirrored (agreement {chk.handedness:.2f}): the input "
                     "axes are left-handed or left/right labels are swapped; pass "
                     "--handedness left if the axes are left-handed")


def _fps(args: argparse.Namespace, meta: dict[str, Any]) -> tuple[float, str]:
    from ..io.text_readers import fps_from_time

    if args.fps is not None:
        return float(args.fps), "--fps"
    if meta.get("fps") is not None:
        return float(meta["fps"]), "file"
    if meta.get("time") is not None:
        f = fps_from_time(meta["time"])
        if f is not None:
            return f, "time column"
    return DEFAULT_FPS, "default; pass --fps"


@dataclass
class FittedClip:
    """What :func:`fit_path` computed for one file, ready for :func:`export_fitted`.

    Attributes:
        skeleton: The (subject-scaled) chain the motion was fitted with.
        result: The :class:`~kinepose_torch.ik.fitter.FitResult`.
        root: ``(T, 3)`` root translation, metres (world pelvis, or on the floor).
        canonical: ``(T, 17, 3)`` the keypoints in the canonical H36M-17 layout, metres.
        quality: ``(T,)`` link-direction error per frame, degrees
            (:func:`~kinepose_torch.eval.metrics.fit_quality`).
        fps: Frame rate.
        summary: Quality figures (``frames``, ``fit_s``, ``link_error_deg``, ...).
        config: The subject-scaled ``SkeletonConfig`` (``None`` with ``--no-scale``).
    """

    skeleton: Any
    result: Any
    root: Any
    canonical: Any
    quality: Any
    fps: float
    summary: dict
    config: Any = None


def check_output(out: Path, args: argparse.Namespace) -> None:
    """Refuse an output that cannot be written (see :func:`check_outputs`)."""
    check_outputs([Path(out)], [], args.force)


def input_files(src: Path) -> list[Path]:
    """The keypoint files of a folder, sorted by name."""
    files = sorted(p for p in src.iterdir() if p.is_file() and p.suffix.lower() in IN_TYPES)
    if not files:
        raise ValueError(f"{src}: no keypoint files ({', '.join(IN_TYPES)})")
    return files


def fit_file(path: Path, outputs: list[Path] | Path, args: argparse.Namespace,
             quiet: bool = False, echo=print) -> dict:
    """Fit one keypoint file once and write every output; returns a summary dict.

    Every output (and ``--save-skeleton``) is checked before the input is read; the skeleton
    YAML is written after the outputs. Warnings (the units/axis notes, and any raised while
    reading or fitting) are printed as ``kinepose fit: FILE: warning: ...`` and kept in
    ``summary["warnings"]``.

    Raises:
        ValueError, FileExistsError: bad options, input or outputs (nothing written).
    """
    outputs = [Path(outputs)] if isinstance(outputs, (str, Path)) else [Path(o) for o in outputs]
    check_outputs(outputs, [path], args.force)
    if args.save_skeleton:
        from ..io.atomic import check_writable

        try:
            check_writable(args.save_skeleton, args.force)
        except FileExistsError:
            raise FileExistsError(f"--save-skeleton {args.save_skeleton} exists; pass --force "
                                  "to overwrite it") from None
    bvh_out = any(o.suffix.lower() == ".bvh" for o in outputs)
    for opt, value in (("--out-units", args.out_units),
                       ("--bvh-up", getattr(args, "bvh_up", None))):
        if value is not None and not bvh_out:
            raise ValueError(f"{opt} {value} applies to .bvh outputs only")
    t0 = time.perf_counter()
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fitted = fit_path(path, args, notes)
            for out in outputs:
                export_fitted(out, fitted, args)
        finally:
            notes += [str(w.message) for w in caught
                      if not issubclass(w.category, DeprecationWarning)]
            for n in dict.fromkeys(notes):
                print(f"kinepose fit: {path.name}: warning: {n}", file=sys.stderr)
    if args.save_skeleton and fitted.config is not None:
        from ..keypoints.scaling import write_skeleton_yaml

        write_skeleton_yaml(fitted.config, args.save_skeleton, overwrite=args.force,
                            comment=f"subject-scaled {fitted.config.name} from {path.name} "
                                    "(kinepose fit --save-skeleton)")
    summary = {"input": str(path), "outputs": [str(o) for o in outputs], **fitted.summary,
               "wall_s": time.perf_counter() - t0, "warnings": list(dict.fromkeys(notes))}
    res = fitted.result
    fps_from = summary["fps_from"]
    fps_note = "" if fps_from in ("--fps", "file") else f", {fitted.fps:g} fps ({fps_from})"
    summary["line"] = (f"{path.name}: {res.num_frames} frames -> "
                       f"{', '.join(str(o) for o in outputs)} in {summary['wall_s']:.2f} s "
                       f"(fit {res.time_s:.2f} s, {res.fps:,.0f} frames/s, {summary['mode']}/"
                       f"{args.method}{fps_note}); {summary['quality']}; "
                       f"{summary['frames_on_bound']} frames with a DOF on a ROM bound"
                       + (f"; {summary['frames_bridged']} frames bridged (no keypoint observed)"
                          if summary.get("frames_bridged") else ""))
    if not quiet:
        echo(summary["line"])
        top = sorted(summary["frames_on_bound_per_dof"].items(), key=lambda kv: -kv[1])[:5]
        if top:
            echo("  frames on a bound per DOF (top 5): " + ", ".join(f"{n} {c}" for n, c in top))
    return summary


def bridged_frames(observed: Any) -> int:
    """Frames in which no joint is observed (filled by the temporal term), from
    :attr:`FitResult.observed` ``(T, J)`` bool tensor; 0 when the result carries no mask."""
    if observed is None:
        return 0
    return int((~observed.reshape(-1, observed.shape[-1]).any(-1)).sum())


def fit_path(path: Path, args: argparse.Namespace, notes: list[str] | None = None
             ) -> FittedClip:
    """Read, check (units and up axis against anatomy), convert, scale and fit one keypoint
    file; no output is written. ``notes`` collects the warnings worded for the CLI."""
    import torch

    from .. import KinePose, load_skeleton
    from ..eval.metrics import fit_quality, on_bound, quality_line
    from ..io.bvh_keypoints import default_format
    from ..io.placement import root_trajectory
    from ..io.readers import read_keypoints
    from ..keypoints.formats import as_format, joint_points, to_canonical
    from ..keypoints.reference_frames import to_skeleton_frame

    notes = [] if notes is None else notes
    fmt = as_format(args.format or default_format(path))
    device = check_device(args.device)
    points, meta = read_keypoints(path, fmt, key=args.key)
    up, fwd, units = _frame_options(args, meta, fmt, path)
    _check_anatomy(points, fmt, up, units, args, path, notes)
    pts = to_skeleton_frame(points, up_axis=up, forward_axis=fwd, units=units, fmt=fmt,
                            handedness=getattr(args, "handedness", None) or "right",
                            check=False)
    fps, fps_from = _fps(args, meta)
    dtype = torch.float64 if args.float64 else torch.float32
    sk = load_skeleton(args.skeleton, dtype=dtype)
    scale_report, cfg = None, None
    if not args.no_scale:
        from ..core.skeleton import Skeleton
        from ..keypoints.scaling import scale_skeleton

        cfg, scale_report = scale_skeleton(sk, pts, fmt, units="m")
        sk = Skeleton(cfg, dtype=dtype)
    sk = sk.to(device)
    mode, patch = resolve_mode(args)
    conf = meta.get("confidence")
    kpt = torch.as_tensor(pts, dtype=torch.float64).to(device=device, dtype=dtype)
    conf_t = None if conf is None else torch.as_tensor(conf)
    if getattr(args, "online", False):
        from ..ik.stream import KinePoseStream

        if args.min_confidence and conf_t is not None:  # the stream takes no threshold
            low = conf_t.to(kpt.device) < args.min_confidence
            kpt = torch.where(low[..., None], torch.full_like(kpt, math.nan), kpt)

        res = KinePoseStream(sk, lag=args.lag, keypoint_format=fmt,
                             **({} if args.lam is None else {"temporal_weight": args.lam})
                             ).run(kpt, conf_t)
        mode = "online"
    else:
        res = KinePose(sk).fit(kpt, keypoint_format=fmt, mode=mode, warm_start=args.warm_start,
                               patch_size=patch, temporal_weight=args.lam, method=args.method,
                               confidence=conf_t, min_confidence=args.min_confidence)
    if not bool(torch.isfinite(res.params).all()):
        raise ValueError(f"{path}: the fit gave non-finite angles (nothing written); check the "
                         "keypoints for extreme values")
    # world-space input keeps its pelvis; root-relative input stands on the floor
    root, _ = root_trajectory(res.positions.detach(), joint_points(sk, kpt, fmt)[:, 0])
    canon = to_canonical(kpt, fmt)
    quality = fit_quality(res.positions, canon, sk)
    at = on_bound(res.params, sk, ON_BOUND_TOL)
    q = quality[torch.isfinite(quality)]
    summary = {"frames": res.num_frames, "fit_s": res.time_s,
               "link_error_deg": float(q.mean()) if q.numel() else math.nan,
               "quality": quality_line(quality),
               "frames_on_bound": int(at.any(-1).sum()),
               "frames_bridged": bridged_frames(res.observed),
               "frames_on_bound_per_dof": {n: int(c) for n, c in
                                           zip(sk.param_names, at.sum(0).tolist(), strict=True)
                                           if c},
               "mode": mode, "method": args.method, "fps": fps, "fps_from": fps_from}
    if scale_report is not None:
        summary["scale"] = scale_report
    return FittedClip(sk, res, root, canon, quality, fps, summary, cfg)


def export_fitted(out: Path, fitted: FittedClip, args: argparse.Namespace) -> None:
    """Write a fitted clip by the suffix of ``out`` (atomically: the writers use
    :mod:`kinepose_torch.io.atomic`)."""
    _export(Path(out), fitted.skeleton, fitted.result, fitted.root, fitted.canonical,
            fitted.quality, fitted.fps, args)


def _export(out: Path, sk, res, root, canon, quality, fps: float,
            args: argparse.Namespace) -> None:
    kw = dict(fps=fps, params=res.params, overwrite=args.force)
    suffix = out.suffix.lower()
    if suffix == ".bvh":
        from ..io.bvh import write_bvh

        write_bvh(out, sk, root_positions=root, units=args.out_units or "m",
                  up=getattr(args, "bvh_up", None) or "y", **kw)
    elif suffix == ".mot":
        from ..io.opensim import write_opensim

        write_opensim(out, sk, root_positions=root, **kw)  # and the model, <stem>.osim
    elif suffix == ".npz":
        from ..io.tables import write_npz

        write_npz(out, sk, root_positions=root,
                  extra={"frame_loss": res.frame_loss.detach().cpu().numpy(),
                         "keypoints": canon.detach().cpu().numpy(),
                         "link_error_deg": quality.detach().cpu().double().numpy()}, **kw)
    else:
        from ..io.tables import write_motion_csv

        write_motion_csv(out, sk, root_positions=root, frame_loss=res.frame_loss, **kw)
