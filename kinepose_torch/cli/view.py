"""``kinepose view`` (the fit in the browser) and ``kinepose report`` (one offline HTML file).

Each INPUT is a motion ``.npz`` written by ``kinepose fit``, a ``.glb``/``.gltf`` written by
it (positions only), an OpenSim ``.mot`` (posed by OpenSim on its ``.osim``), or a keypoint
file, which is fitted first with the default options (and ``--temporal``, ``--fps``,
``--format``, ``--units``, ``--up-axis``). Several inputs are shown side by side;
``--compare-temporal`` fits a keypoint file with both temporal weightings.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_view_arguments", "add_report_arguments", "view_command", "report_command",
           "load_views"]

_MOTION_SUFFIXES = (".npz", ".glb", ".gltf")


def _input_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", default=None, help="keypoint format of a keypoint INPUT "
                   "(default h36m17)")
    p.add_argument("--fps", type=float, default=None, help="frame rate of a keypoint INPUT")
    p.add_argument("--units", default=None, help="units of a keypoint INPUT (m, cm, mm)")
    p.add_argument("--up-axis", dest="up_axis", default=None,
                   help="up axis of a keypoint INPUT (x, y, z, -x, ...)")
    p.add_argument("--temporal", choices=("adaptive", "paper"), default="adaptive",
                   help="temporal weighting when fitting a keypoint INPUT (default adaptive)")
    p.add_argument("--compare-temporal", action="store_true",
                   help="fit a keypoint INPUT with both temporal weightings, side by side")
    p.add_argument("--osim", default=None, help="OpenSim model of a .mot INPUT (default: the "
                   ".osim beside it, as `kinepose fit --out X.mot` writes)")
    p.add_argument("--quiet", action="store_true", help="no progress or info lines")


def add_view_arguments(v: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose view``."""
    v.description = ("Serve the fitted skeleton over its keypoints on this machine (viser, "
                     "offline): play/pause, frame slider, speed, joints coloured by link error "
                     "or ROM use, click a joint for its angles and ROM. Several INPUTs side by "
                     "side.")
    v.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="motion .npz / .glb / .gltf / .mot, or a keypoint file (fitted "
                        "first)")
    v.add_argument("--host", default="127.0.0.1",
                   help="address to serve on (default 127.0.0.1: this machine only)")
    v.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    v.add_argument("--frame", type=int, default=0, help="frame shown first")
    _input_options(v)


def add_report_arguments(r: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose report``."""
    r.description = ("One HTML file (no network needed, sized to e-mail): 3D playback, angle "
                     "curves with ROM bands, per-frame error, quality figures and the options "
                     "that ran.")
    r.add_argument("input", metavar="INPUT",
                   help="motion .npz / .glb / .gltf / .mot, or a keypoint file (fitted "
                        "first)")
    r.add_argument("--out", required=True, help="the .html file to write")
    r.add_argument("--title", default=None, help="page title")
    r.add_argument("--force", action="store_true", help="overwrite an existing --out")
    _input_options(r)


def load_views(path: Path, args: argparse.Namespace) -> list[Any]:
    """The :class:`~kinepose_torch.viz.motion_data.MotionView` (s) of one INPUT."""
    from ..viz.motion_data import (
        fit_quality_lines,
        motion_view_from_arrays,
        motion_view_from_gltf,
        motion_view_from_npz,
    )

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            return [motion_view_from_npz(path)]
        except ValueError as e:
            if "not a kinepose motion file" not in str(e) and "'params' missing" not in str(e):
                raise
            # a keypoint .npz, not a fitted motion: fit it below
    elif suffix in (".glb", ".gltf"):
        return [motion_view_from_gltf(path)]
    elif suffix in (".mot", ".sto"):
        from ..viz.opensim_view import motion_view_from_opensim

        return [motion_view_from_opensim(path, getattr(args, "osim", None))]
    from ..core.progress import message
    from ..ik.options import FitOptions
    from ..pipeline import FileFitConfig, fit_file
    from ..pipeline.outputs import fit_metadata

    temporals = ["adaptive", "paper"] if args.compare_temporal else [args.temporal]
    views = []
    for temporal in temporals:
        config = FileFitConfig(format=args.format, fps=args.fps, units=args.units,
                               up_axis=args.up_axis, fit=FitOptions(temporal=temporal))
        message(f"kinepose: fitting {path.name} (temporal={temporal}) ...")
        notes: list[str] = []
        fitted = fit_file(path, config, notes)
        for n in dict.fromkeys(notes):
            print(f"kinepose: {path.name}: warning: {n}", file=sys.stderr)
        name = path.stem if len(temporals) == 1 else f"{path.stem} ({temporal})"
        info = fit_metadata(fitted, config)
        lines = fit_quality_lines(fitted.result)
        if lines:
            info["quality"] = lines
        views.append(motion_view_from_arrays(
            fitted.skeleton, fitted.result.params, fps=fitted.fps, root_positions=fitted.root,
            keypoints=fitted.canonical, name=name, info=info))
    return views


def report_command(args: argparse.Namespace) -> int:
    """``kinepose report INPUT --out report.html``."""
    from ..viz.report import write_report

    out = Path(args.out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"--out {out}: the report is an .html file")
    from ..io.atomic import check_writable

    try:
        check_writable(out, args.force)
    except FileExistsError:
        raise FileExistsError(f"{out} exists; pass --force to overwrite it") from None
    views = load_views(Path(args.input), args)
    size = write_report(out, views[0], title=args.title, overwrite=args.force)
    if not args.quiet:
        print(f"{out}: {size / 1e6:.2f} MB, {views[0].num_frames} frames; open it in any "
              "browser (no network needed)")
    return 0


def view_command(args: argparse.Namespace) -> int:
    """``kinepose view INPUT [INPUT ...]``: serve until Ctrl-C."""
    from ..viz.viewer import MotionViewer

    views = [v for p in args.inputs for v in load_views(Path(p), args)]
    viewer = MotionViewer(views, host=args.host, port=args.port)
    viewer.set_frame(args.frame)
    print(f"kinepose view: {viewer.url}  ({len(views)} motion(s); Ctrl-C to stop)", flush=True)
    viewer.wait()
    return 0
