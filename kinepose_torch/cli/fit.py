"""``kinepose fit``: read a keypoint file, check and convert it, fit once, write every output.

One input gives any number of outputs (``--out a.bvh --out a.mot --out a.npz``) from one fit.
The arguments become one :class:`~kinepose_torch.pipeline.FileFitConfig`
(:func:`.options.file_fit_config`) and the file pipeline (:mod:`kinepose_torch.pipeline`)
does the work: every output is checked before the input is read (suffix, folder, ``--force``,
not the input itself) and written through a temporary file; ``--save-skeleton`` is written
after them, so a failed fit leaves nothing behind. Folder mode is in :mod:`.batch`, Lightning
folder fits in :mod:`.fit_distributed`.
"""

from __future__ import annotations

import argparse
import functools
from pathlib import Path

from ..core.progress import is_quiet
from .errors import print_warning, strict_exit
from .options import check_device, check_fit_options, file_fit_config

__all__ = ["run_command", "fit_command", "single_outputs"]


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
    config = file_fit_config(args)
    src = Path(args.input)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such file or folder")
    if getattr(args, "devices", None) is not None:
        from .fit_distributed import fit_distributed

        if len(args.out) != 1 or (args.ext and len(args.ext) > 1):
            raise ValueError("--devices: one --out folder and at most one --ext")
        ext = (args.ext or ["bvh"])[0]  # the Lightning path writes one type per file
        return fit_distributed(src, Path(args.out[0]), config, ext, args)
    if src.is_dir():
        from .batch import fit_folder

        return fit_folder(src, [Path(o) for o in args.out], args.ext or ["bvh"], config, args)
    from ..pipeline import fit_and_export

    summary = fit_and_export(src, single_outputs(src, args), config,
                             on_warning=functools.partial(print_warning, src))
    if is_quiet():
        return strict_exit(args, summary["warnings"])
    print(summary["line"])
    for line in summary["quality_lines"]:
        print(f"  {line}")
    if summary["sidecars"]:
        print(f"  quality report: {', '.join(summary['sidecars'])}")
    return strict_exit(args, summary["warnings"])


def single_outputs(src: Path, args: argparse.Namespace) -> list[Path]:
    """The outputs of a one-file fit: the ``--out`` files, or ``FOLDER/<stem>.<ext>`` per
    ``--ext`` when the only ``--out`` is an existing folder."""
    from ..pipeline import OUT_TYPES

    outs = [Path(o) for o in args.out]
    for o in outs:
        if o.is_dir() and o.suffix.lower() in OUT_TYPES:
            raise ValueError(f"--out {o}: is a folder, not a {o.suffix} file ({src} is one "
                             f"file); name a file, or a folder without the {o.suffix} suffix")
    if len(outs) == 1 and outs[0].is_dir():
        return [outs[0] / f"{src.stem}.{e}" for e in (args.ext or ["bvh"])]
    if args.ext:
        raise ValueError(f"--ext {args.ext[0]} applies when --out is a folder; name the files "
                         "instead (--out motion.bvh --out motion.npz)")
    return outs
