"""The ``kinepose`` command line: ``demo``, ``fit``, ``formats``, ``plot``, ``sweep``, ``view``,
``report``, ``warmup``.

Run ``kinepose --help`` or ``kinepose COMMAND --help``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import signal
import sys

from ..core.progress import quiet
from ..ik.options import MODES
from ..ik.solvers import METHODS
from .argtypes import nonnegative_float, normalize_argv, positive_int
from .errors import describe_error

__all__ = ["main", "build_parser", "COMMANDS", "Terminated"]



class Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so ``finally`` blocks (temporary files) run."""

_EPILOG = """examples:
  kinepose warmup                       compile the numba kernels once, after installing
  kinepose demo                         fit the paper's synthetic protocol, print accuracy, speed
  kinepose formats                                list keypoint formats (and their axes / units)
  kinepose fit pose.npy --format h36m17 --out motion.bvh
  kinepose fit pose.npy --out motion.mot --mode patch --patch 5 --lambda 0.1 --fps 50
  kinepose fit folder_of_npy/ --out results/ --ext bvh     batch mode over a folder
  kinepose plot motion.npz --out plots/           angle curves with ROM bands, loss, 3D views
  kinepose fit pose.npy --out motion.glb          glTF for engines, three.js, Blender
  kinepose report motion.npz --out report.html    one offline HTML file to send
  kinepose view motion.npz other.npz              both in the browser, side by side
  kinepose fit folder/ --out results/ --devices 2 --strategy ddp    fit a folder on 2 processes
  kinepose sweep configs/sweeps/temporal_weight.yaml --trials 8 --out sweeps/tw   Optuna sweep
"""


#: sub-command -> (one-line help, "module:function" adding its arguments). A command's module
#: is imported only when its parser is needed, so ``kinepose --version`` and ``--help`` import
#: no torch.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("generate the paper's 24 synthetic sequences, fit them, print accuracy (MPJAS) "
             "and speed", "kinepose_torch.cli.main:add_demo_arguments"),
    "fit": ("fit a keypoint file (or every file in a folder) and export the motion",
            "kinepose_torch.cli.options:add_fit_arguments"),
    "formats": ("list the keypoint formats and their defaults",
                "kinepose_torch.cli.options:add_formats_arguments"),
    "plot": ("plot a fitted motion (.npz written by `kinepose fit`)",
             "kinepose_torch.cli.options:add_plot_arguments"),
    "sweep": ("Optuna sweep of a config (configs/sweeps/*.yaml) on a study database",
              "kinepose_torch.cli.sweep:add_sweep_arguments"),
    "view": ("show fitted motions in the browser (local viser server)",
             "kinepose_torch.cli.view:add_view_arguments"),
    "report": ("write one self-contained offline HTML report of a fit",
               "kinepose_torch.cli.view:add_report_arguments"),
    "warmup": ("compile and cache the numba kernels once after installing (later runs load "
               "them)", "kinepose_torch.cli.warmup:add_warmup_arguments"),
}

#: commands whose arguments include their own ``--quiet``
_OWN_QUIET = ("view", "report", "formats")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and docs): every sub-command's arguments, or
    (``command``) only that one's ("" for none: the top-level options and command list)."""
    from .. import __version__

    p = argparse.ArgumentParser(
        prog="kinepose",
        description="Joint orientations of a biomechanically constrained skeleton from the 3D "
                    "keypoints of any pose estimator (KinePose, IMVIP 2022).",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"kinepose {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_text, where) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text[:1].upper() + help_text[1:])
        if command is None or command == name:
            module, function = where.split(":")
            getattr(importlib.import_module(module), function)(sp)
            if name not in _OWN_QUIET:
                sp.add_argument("--quiet", action="store_true",
                                help="no progress bars or info lines (warnings and errors only)")
    return p


def add_demo_arguments(d: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose demo``."""
    d.add_argument("--method", default="lm", choices=METHODS,
                   help="solver (default: lm)")
    d.add_argument("--mode", default="sequence", choices=MODES,
                   help="algorithm (default: sequence)")
    d.add_argument("--patch", type=positive_int, default=5, help="patch size M for --mode patch")
    d.add_argument("--lambda", dest="lam", type=nonnegative_float, default=None,
                   help="temporal weight lambda (motion-scaled; default 0.5 sequence, 0.1 patch)")
    d.add_argument("--frames", type=positive_int, default=30,
                   help="frames per sequence (default 30)")
    d.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    d.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    d.add_argument("--float64", action="store_true", help="fit in float64 (default float32)")


def _command_of(argv: list[str]) -> str:
    """The sub-command named in ``argv`` ("" when none: help, version or a usage error)."""
    for tok in argv:
        if tok == "--" or not tok.startswith("-"):
            return tok if tok in COMMANDS else ""
    return ""


def demo(args: argparse.Namespace) -> int:
    """``kinepose demo``: the paper's protocol end to end on a bundled default."""
    import torch

    from .. import FitOptions, KinePose, load_skeleton
    from ..eval.metrics import mpjas
    from ..eval.synthetic import paper_sequences
    from .options import check_device

    check_device(args.device)
    dtype = torch.float64 if args.float64 else torch.float32
    if args.frames < 2:
        raise ValueError(f"--frames: need at least 2, got {args.frames}")
    sk = load_skeleton("kinepose19", dtype=dtype).to(args.device)
    data = paper_sequences(sk, frames=args.frames, seed=args.seed, dtype=dtype,
                           device=args.device)
    model = KinePose(sk)
    model.fit(data.keypoints[:1, :2], mode=args.mode, method=args.method)  # warm-up
    opts = FitOptions(mode=args.mode, method=args.method, patch_size=args.patch,
                      temporal_weight=args.lam)
    res = model.fit(data.keypoints, keypoint_format=list(data.keypoint_names), options=opts)
    gt = data.gt_global_rotations
    print(f"kinepose demo: {len(data)} sequences x {data.frames} frames (paper protocol, "
          f"seed {args.seed}), method={args.method}, mode={args.mode}, "
          f"{str(dtype).replace('torch.', '')}, {args.device}")
    print(f"{'subset':<22}{'MPJAS (rad)':>12}{'(deg)':>8}")
    rows = [("all 24", data.indices())]
    rows += [(f"speed {s}", data.indices(speed=s)) for s in "abc"]
    rows += [("bent limbs only", data.indices(kind="bent")),
             ("extended & bent", data.indices(kind="extended"))]
    for name, idx in rows:
        e = float(mpjas(res.global_rotations[idx], gt[idx], skeleton=sk))
        print(f"{name:<22}{e:>12.4f}{math.degrees(e):>8.2f}")
    print(f"paper's best (2, M=5): 0.0653 rad. speed: {res.fps:,.0f} frames/s "
          f"({res.time_s * 1e3:.0f} ms for {res.params[..., 0].numel()} frames), "
          f"converged {int(res.converged.sum())}/{len(data)}")
    return 0


@contextlib.contextmanager
def _sigterm_raises():
    """SIGTERM -> :class:`Terminated` while the command runs (main thread only)."""
    def handler(signum, frame):
        raise Terminated(signum)

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):  # not the main thread, or no signals here
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kinepose`` console script.

    Returns the exit code: 0 done, 1 an error (one line ``kinepose CMD: error: ...`` on
    stderr, no traceback; set ``KINEPOSE_DEBUG=1`` for one), 130 interrupted (Ctrl-C), 143
    terminated (SIGTERM; temporary files are removed). Usage errors exit through argparse
    with code 2.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command_of(argv))
    argv = normalize_argv(argv, parser)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    cmd = f"kinepose {args.command}"
    debug = bool(os.environ.get("KINEPOSE_DEBUG"))
    try:
        with _sigterm_raises(), quiet(bool(getattr(args, "quiet", False))):
            from .warmup import first_run, run_warmup_command

            if args.command == "warmup":
                return run_warmup_command(args)
            if args.command == "sweep":
                from .sweep import run_sweep_command

                return run_sweep_command(args)
            if args.command in ("view", "report"):
                from .view import report_command, view_command

                return (view_command if args.command == "view" else report_command)(args)
            # compile in the background only for one file in a terminal (someone waiting);
            # folders, scripts and CI compile in this process, announced
            one_file = not os.path.isdir(str(getattr(args, "input", "")))
            with first_run(args.command, background=one_file and sys.stderr.isatty()):
                if args.command == "demo":
                    return demo(args)
                from .fit import run_command

                return run_command(args)
    except KeyboardInterrupt:
        print(f"{cmd}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{cmd}: terminated", file=sys.stderr)
        return 143
    except Exception as e:
        if debug:
            raise
        print(f"{cmd}: error: {describe_error(e)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
