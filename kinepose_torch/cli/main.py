"""The ``kinepose`` command line: ``demo``, ``fit``, ``formats``, ``plot``, ``sweep``.

Run ``kinepose --help`` or ``kinepose COMMAND --help``.
"""

from __future__ import annotations

import argparse
import math
import sys

from ..ik.fitter import MODES
from ..ik.solvers import METHODS

__all__ = ["main", "build_parser"]

_EPILOG = """examples:
  kinepose demo                         fit the paper's synthetic protocol, print accuracy, speed
  kinepose formats                                list keypoint formats (and their axes / units)
  kinepose fit pose.npy --format h36m17 --out motion.bvh
  kinepose fit pose.npy --out motion.mot --mode patch --patch 5 --lambda 0.1 --fps 50
  kinepose fit folder_of_npy/ --out results/ --ext bvh     batch mode over a folder
  kinepose plot motion.npz --out plots/           angle curves with ROM bands, loss, 3D views
  kinepose fit folder/ --out results/ --devices 2 --strategy ddp    fit a folder on 2 processes
  kinepose sweep configs/sweeps/temporal_weight.yaml --trials 8 --out sweeps/tw   Optuna sweep
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and docs)."""
    p = argparse.ArgumentParser(
        prog="kinepose",
        description="Joint orientations of a biomechanically constrained skeleton from the 3D "
                    "keypoints of any pose estimator (KinePose, IMVIP 2022).",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    d = sub.add_parser("demo", help="generate the paper's 24 synthetic sequences, fit them, "
                       "print accuracy (MPJAS) and speed")
    d.add_argument("--method", default="lm", choices=METHODS,
                   help="solver (default: lm)")
    d.add_argument("--mode", default="sequence", choices=MODES,
                   help="algorithm (default: sequence)")
    d.add_argument("--patch", type=int, default=5, help="patch size M for --mode patch")
    d.add_argument("--lambda", dest="lam", type=float, default=None,
                   help="temporal weight lambda (motion-scaled; default 0.5 sequence, 0.1 patch)")
    d.add_argument("--frames", type=int, default=30, help="frames per sequence (default 30)")
    d.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    d.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    d.add_argument("--float64", action="store_true", help="fit in float64 (default float32)")

    from .fit import add_fit_parsers

    add_fit_parsers(sub)
    from .sweep import add_sweep_parser

    add_sweep_parser(sub)
    return p


def demo(args: argparse.Namespace) -> int:
    """``kinepose demo``: the paper's protocol end to end on a bundled default."""
    import torch

    from .. import KinePose, load_skeleton
    from ..eval.metrics import mpjas
    from ..eval.synthetic import paper_sequences

    dtype = torch.float64 if args.float64 else torch.float32
    if args.frames < 2:
        raise ValueError(f"--frames: need at least 2, got {args.frames}")
    sk = load_skeleton("kinepose19", dtype=dtype).to(args.device)
    data = paper_sequences(sk, frames=args.frames, seed=args.seed, dtype=dtype,
                           device=args.device)
    model = KinePose(sk)
    model.fit(data.keypoints[:1, :2], mode=args.mode, method=args.method)  # warm-up
    res = model.fit(data.keypoints, keypoint_format=list(data.keypoint_names), mode=args.mode,
                    patch_size=args.patch, temporal_weight=args.lam, method=args.method)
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


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kinepose`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        if args.command == "demo":
            return demo(args)
        if args.command == "sweep":
            from .sweep import run_sweep_command

            return run_sweep_command(args)
        from .fit import run_command

        return run_command(args)
    except (ValueError, FileExistsError, FileNotFoundError, ImportError) as e:
        print(f"kinepose {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
