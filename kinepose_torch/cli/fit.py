"""``kinepose fit``, ``formats`` and ``plot`` (see :mod:`kinepose_torch.cli.main`)."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.units import KEYPOINT_UNITS, UNIT_M
from ..ik.fitter import MODES
from ..ik.solvers import METHODS
from ..io.placement import UP_CHOICES
from ..io.readers import READERS
from ..keypoints.formats import AXES

__all__ = ["add_fit_parsers", "run_command", "fit_file", "fit_path", "export_fitted", "FittedClip",
           "check_output", "input_files"]

OUT_TYPES = (".bvh", ".mot", ".npz", ".csv")  # what _export writes
IN_TYPES = tuple(READERS)
DEFAULT_FPS = 50.0  # when neither --fps nor the file gives a frame rate
ON_BOUND_TOL = 1e-4  # rad: a parameter this close to a ROM bound counts as on it


def add_fit_parsers(sub: Any) -> None:
    """Add the ``fit``, ``formats`` and ``plot`` sub-commands."""
    f = sub.add_parser(
        "fit", help="fit a keypoint file (or every file in a folder) and export the motion",
        description="Fit the skeleton to 3D keypoints and write joint orientations. INPUT is a "
                    f"keypoint file ({' '.join(IN_TYPES)}) or a folder of them; "
                    f"OUT a file ({' '.join(OUT_TYPES)}) or, for a folder, an output folder.")
    f.add_argument("input", help="keypoint file or folder")
    f.add_argument("--out", required=True, help="output file (.bvh/.mot/.npz/.csv) or folder")
    f.add_argument("--ext", default="bvh", choices=[e[1:] for e in OUT_TYPES],
                   help="output type in folder mode (default bvh)")
    f.add_argument("--format", default=None,
                   help="keypoint format of the input: a name (see `kinepose formats`) or a "
                        "format YAML (e.g. a marker-to-keypoint mapping for .trc/.c3d); "
                        "default h36m17, for .bvh chosen from its joint names")
    f.add_argument("--skeleton", default="kinepose19",
                   help="built-in skeleton name or skeleton YAML path (default kinepose19)")
    f.add_argument("--mode", choices=MODES, default=None,
                   help="algorithm: frame (paper 1a/1b), patch (paper 2), sequence (default)")
    f.add_argument("--temporal", action="store_true",
                   help="temporal fit: patches with --patch M, else the whole sequence")
    f.add_argument("--warm-start", action="store_true", help="frame mode: start from the "
                   "previous frame (paper 1b)")
    f.add_argument("--patch", type=int, default=None, help="patch size M (implies --mode patch)")
    f.add_argument("--lambda", dest="lam", type=float, default=None,
                   help="temporal weight lambda, motion-scaled (default 0.5 sequence, 0.1 patch)")
    f.add_argument("--method", default="lm", choices=METHODS,
                   help="solver (default lm)")
    f.add_argument("--fps", type=float, default=None,
                   help="frame rate (default: from the file, else 50)")
    f.add_argument("--up-axis", choices=AXES[:6], default=None,
                   help="input up axis (default: the format's)")
    f.add_argument("--forward-axis", choices=AXES[:6], default=None,
                   help="input forward axis (default: the format's)")
    f.add_argument("--units", choices=KEYPOINT_UNITS, default=None,
                   help="input units (default: the file's or the format's)")
    f.add_argument("--out-units", choices=tuple(UNIT_M), default="m",
                   help="units of BVH offsets / translations (default m)")
    f.add_argument("--bvh-up", choices=UP_CHOICES, default="y",
                   help="BVH output: up axis of the file (default y, as Blender and "
                        "MotionBuilder expect; z keeps ours)")
    f.add_argument("--no-scale", action="store_true",
                   help="keep the skeleton's link lengths (default: scale them to the subject)")
    f.add_argument("--save-skeleton", default=None,
                   help="also write the subject-scaled skeleton YAML here")
    f.add_argument("--key", default=None, help=".npz input: the array name")
    f.add_argument("--online", action="store_true", help="fit causally frame by frame with "
                   "KinePoseStream (as a live stream would; --lag frames of delay)")
    f.add_argument("--lag", type=int, default=0, help="--online: frames of delay (default 0)")
    f.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    f.add_argument("--float64", action="store_true", help="fit in float64 (default float32)")
    f.add_argument("--force", action="store_true", help="overwrite existing outputs")
    from .fit_distributed import add_distributed_arguments

    add_distributed_arguments(f)

    fm = sub.add_parser("formats", help="list the keypoint formats and their defaults")
    fm.add_argument("name", nargs="?", help="show one format's keypoints")

    pl = sub.add_parser("plot", help="plot a fitted motion (.npz written by `kinepose fit`)")
    pl.add_argument("input", help=".npz from `kinepose fit --out X.npz`")
    pl.add_argument("--out", required=True, help="output folder for the PNG / GIF files")
    pl.add_argument("--frames", default=None,
                    help="comma-separated frames for the 3D views (default: 4 spread frames)")
    pl.add_argument("--animate", action="store_true", help="also write an animation (GIF)")
    pl.add_argument("--force", action="store_true", help="overwrite existing outputs")


def run_command(args: argparse.Namespace) -> int:
    """Dispatch ``fit`` / ``formats`` / ``plot``."""
    if args.command == "formats":
        return _formats(args)
    if args.command == "plot":
        return _plot(args)
    return _fit(args)


def _formats(args: argparse.Namespace) -> int:
    from ..keypoints.formats import list_formats, load_keypoint_format
    from ..keypoints.reference_frames import frame_defaults

    if args.name:
        fmt = load_keypoint_format(args.name)
        print(f"{fmt.name}: {fmt.num_keypoints} keypoints")
        for i, n in enumerate(fmt.keypoints):
            print(f"  {i:>3} {n}")
        for n, parts in fmt.derived.items():
            print(f"  derived {n} = mean({', '.join(parts)})")
        return 0
    print(f"{'format':<14}{'K':>4}  {'up':<4}{'forward':<9}{'units':<11}description")
    for name in list_formats():
        fmt = load_keypoint_format(name)
        d = frame_defaults(fmt)
        print(f"{name:<14}{fmt.num_keypoints:>4}  {str(d.get('up_axis')):<4}"
              f"{str(d.get('forward_axis')):<9}{str(d.get('units')):<11}"
              f"{getattr(fmt, 'description', '') or ''}")
    return 0


def _mode(args: argparse.Namespace) -> tuple[str, int]:
    if args.patch is not None and args.patch < 1:
        raise ValueError(f"--patch: must be >= 1, got {args.patch}")
    mode = args.mode
    if mode is None:
        mode = "patch" if args.patch else ("sequence" if args.temporal or not args.warm_start
                                           else "frame")
    return mode, args.patch or 5


def fit_file(path: Path, out: Path, args: argparse.Namespace, quiet: bool = False) -> dict:
    """Fit one keypoint file and write ``out``; returns a summary dict."""
    check_output(out, args)
    t0 = time.perf_counter()
    fitted = fit_path(path, args)
    export_fitted(out, fitted, args)
    summary = {"input": str(path), "output": str(out), **fitted.summary,
               "wall_s": time.perf_counter() - t0}
    if not quiet:
        res = fitted.result
        print(f"{path.name}: {res.num_frames} frames -> {out} in {summary['wall_s']:.2f} s "
              f"(fit {res.time_s:.2f} s, {res.fps:,.0f} frames/s, {summary['mode']}/"
              f"{args.method}); mean link-direction error {summary['link_error_deg']:.2f} deg; "
              f"{summary['frames_on_bound']} frames with a DOF on a ROM bound")
        top = sorted(summary["frames_on_bound_per_dof"].items(), key=lambda kv: -kv[1])[:5]
        if top:
            print("  frames on a bound per DOF (top 5): "
                  + ", ".join(f"{n} {c}" for n, c in top))
    return summary


def check_output(out: Path, args: argparse.Namespace) -> None:
    """Refuse an unknown output type, or an existing output without ``--force``."""
    if out.suffix.lower() not in OUT_TYPES:
        raise ValueError(f"--out: unknown output type {out.suffix!r}; use one of {OUT_TYPES}")
    if out.exists() and not args.force:
        raise FileExistsError(f"{out} exists; pass --force to overwrite")


@dataclass
class FittedClip:
    """What :func:`fit_path` computed for one file, ready for :func:`export_fitted`.

    Attributes:
        skeleton: The (subject-scaled) chain the motion was fitted with.
        result: The :class:`~kinepose_torch.ik.fitter.FitResult`.
        root: ``(T, 3)`` root translation (the keypoints' pelvis), metres.
        canonical: ``(T, 17, 3)`` the keypoints in the canonical H36M-17 layout, metres.
        fps: Frame rate.
        summary: Quality figures (``frames``, ``fit_s``, ``link_error_deg``, ...).
    """

    skeleton: Any
    result: Any
    root: Any
    canonical: Any
    fps: float
    summary: dict


def fit_path(path: Path, args: argparse.Namespace) -> FittedClip:
    """Read, convert, scale and fit one keypoint file (no output written)."""
    import torch

    from .. import KinePose, load_skeleton
    from ..eval.metrics import link_direction_error
    from ..io.bvh_keypoints import default_format
    from ..io.placement import root_trajectory
    from ..io.readers import read_keypoints
    from ..keypoints.formats import CANONICAL_NAMES, as_format, joint_points, to_canonical
    from ..keypoints.reference_frames import to_skeleton_frame

    fmt = as_format(args.format or default_format(path))
    points, meta = read_keypoints(path, fmt, key=args.key)
    units = args.units or meta.get("units")
    pts = to_skeleton_frame(points, up_axis=args.up_axis, forward_axis=args.forward_axis,
                            units=units, fmt=fmt)
    fps = float(args.fps or meta.get("fps") or DEFAULT_FPS)
    dtype = torch.float64 if args.float64 else torch.float32
    sk = load_skeleton(args.skeleton, dtype=dtype)
    scale_report = None
    if not args.no_scale:
        from ..core.skeleton import Skeleton
        from ..keypoints.scaling import scale_skeleton

        cfg, scale_report = scale_skeleton(sk, pts, fmt, units="m")
        sk = Skeleton(cfg, dtype=dtype)
        if args.save_skeleton:
            from ..keypoints.scaling import write_skeleton_yaml

            write_skeleton_yaml(cfg, args.save_skeleton, overwrite=args.force)
    sk = sk.to(args.device)
    mode, patch = _mode(args)
    conf = meta.get("confidence")
    kpt = torch.as_tensor(pts, dtype=dtype, device=args.device)
    conf_t = None if conf is None else torch.as_tensor(conf)
    if getattr(args, "online", False):
        from ..ik.stream import KinePoseStream

        res = KinePoseStream(sk, lag=args.lag, keypoint_format=fmt,
                             **({} if args.lam is None else {"temporal_weight": args.lam})
                             ).run(kpt, conf_t)
        mode = "online"
    else:
        res = KinePose(sk).fit(kpt, keypoint_format=fmt, mode=mode, warm_start=args.warm_start,
                               patch_size=patch, temporal_weight=args.lam, method=args.method,
                               confidence=conf_t)
    # world-space input keeps its pelvis; root-relative input stands on the floor
    root, _ = root_trajectory(res.positions.detach(), joint_points(sk, kpt, fmt)[:, 0])
    canon = to_canonical(kpt, fmt)
    err = link_direction_error(res.positions, canon, sk, sk.target_indices(list(CANONICAL_NAMES)))
    lo, hi = sk.lower.to(res.params), sk.upper.to(res.params)
    at = ((res.params - lo).abs() < ON_BOUND_TOL) | ((hi - res.params).abs() < ON_BOUND_TOL)
    summary = {"frames": res.num_frames, "fit_s": res.time_s,
               "link_error_deg": float(err.mean()),
               "frames_on_bound": int(at.any(-1).sum()),
               "frames_on_bound_per_dof": {n: int(c) for n, c in
                                           zip(sk.param_names, at.sum(0).tolist(), strict=True)
                                           if c},
               "mode": mode, "method": args.method, "fps": fps}
    if scale_report is not None:
        summary["scale"] = scale_report
    return FittedClip(sk, res, root, canon, fps, summary)


def export_fitted(out: Path, fitted: FittedClip, args: argparse.Namespace) -> None:
    """Write a fitted clip by suffix of ``out`` (atomically: the writers use
    :mod:`kinepose_torch.io.atomic`)."""
    _export(out, fitted.skeleton, fitted.result, fitted.root, fitted.canonical, fitted.fps, args)


def _export(out: Path, sk, res, root, canon, fps: float, args: argparse.Namespace) -> None:
    kw = dict(fps=fps, params=res.params, overwrite=args.force)
    suffix = out.suffix.lower()
    if suffix == ".bvh":
        from ..io.bvh import write_bvh

        write_bvh(out, sk, root_positions=root, units=args.out_units,
                  up=getattr(args, "bvh_up", "y"), **kw)
    elif suffix == ".mot":
        from ..io.opensim import write_opensim

        write_opensim(out, sk, root_positions=root, **kw)  # and the model, <stem>.osim
    elif suffix == ".npz":
        from ..io.tables import write_npz

        write_npz(out, sk, root_positions=root,
                  extra={"frame_loss": res.frame_loss.detach().cpu().numpy(),
                         "keypoints": canon.detach().cpu().numpy()}, **kw)
    else:
        from ..io.tables import write_motion_csv

        write_motion_csv(out, sk, root_positions=root, frame_loss=res.frame_loss, **kw)


def _fit(args: argparse.Namespace) -> int:
    src, out = Path(args.input), Path(args.out)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such file or folder")
    if getattr(args, "devices", None) is not None:
        from .fit_distributed import fit_distributed

        return fit_distributed(src, out, args)
    if src.is_file():
        fit_file(src, out, args)
        return 0
    files = input_files(src)
    out.mkdir(parents=True, exist_ok=True)
    failed = 0
    for p in _progress(files, "fitting"):
        try:
            fit_file(p, out / f"{p.stem}.{args.ext}", args, quiet=True)
        except (ValueError, FileExistsError) as e:
            failed += 1
            print(f"kinepose fit: {p.name}: {e}", file=sys.stderr)
    print(f"fitted {len(files) - failed}/{len(files)} files into {out}")
    return 1 if failed else 0


def input_files(src: Path) -> list[Path]:
    """The keypoint files of a folder, sorted by name."""
    files = sorted(p for p in src.iterdir() if p.suffix.lower() in IN_TYPES)
    if not files:
        raise ValueError(f"{src}: no keypoint files ({', '.join(IN_TYPES)})")
    return files


def _progress(items, desc: str):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return items
    return tqdm(items, desc=desc, unit="file", file=sys.stderr)


def _plot(args: argparse.Namespace) -> int:
    from types import SimpleNamespace

    import torch

    from .. import load_skeleton, parse_skeleton_config
    from ..core.skeleton import Skeleton
    from ..io.tables import read_npz
    from ..viz.plot import plot_all

    data = read_npz(args.input)
    cfg = data.get("skeleton")
    sk = (Skeleton(parse_skeleton_config(cfg, source=str(args.input)), dtype=torch.float64)
          if isinstance(cfg, dict) else load_skeleton(dtype=torch.float64))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if "params" not in data:
        raise ValueError(f"{args.input}: key 'params' missing; write it with `kinepose fit`")
    params = torch.as_tensor(data["params"], dtype=torch.float64)
    motion = sk(params)
    loss = data.get("frame_loss")
    result = SimpleNamespace(params=params, angles=sk.params_to_angles(params),
                             positions=motion.positions, skeleton=sk,
                             frame_loss=None if loss is None else torch.as_tensor(loss))
    frames = [int(f) for f in args.frames.split(",")] if args.frames else None
    kpts = data.get("keypoints")
    written = plot_all(out, result, keypoints=kpts, fps=float(data["fps"]), frames=frames,
                       animation="gif" if args.animate else None, overwrite=args.force)
    for w in written:
        print(w)
    return 0
