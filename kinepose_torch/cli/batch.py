"""Folder mode of ``kinepose fit``: every keypoint file of a folder, one output per ``--ext``.

A file that fails (bad data, an implausible unit, any error) is reported on its own line,
``kinepose fit: FILE: error: ...``, and the batch goes on; the exit code is 1 when any file
failed. Inputs that share a stem (``pose.npy``, ``pose.csv``) get outputs named after the
whole file name (``pose.npy.bvh``, ``pose.csv.bvh``) so none overwrites another.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["fit_folder", "output_names"]


def output_names(files: list[Path]) -> dict[Path, str]:
    """Base name of each input's outputs: its stem, or its whole name where stems collide
    (compared case-insensitively, as on macOS and Windows file systems)."""
    by_stem: dict[str, list[Path]] = {}
    for p in files:
        by_stem.setdefault(p.stem.lower(), []).append(p)
    names = {p: (p.stem if len(by_stem[p.stem.lower()]) == 1 else p.name) for p in files}
    taken: dict[str, Path] = {}
    for p in files:  # a whole name may still meet another file's stem (a.npy vs a.npy.csv)
        base, i = names[p], 1
        while base.lower() in taken:
            i += 1
            base = f"{names[p]}_{i}"
        names[p] = base
        taken[base.lower()] = p
    return names


def fit_folder(src: Path, args: argparse.Namespace) -> int:
    """Fit every keypoint file of ``src`` into the ``--out`` folder; 1 if any failed."""
    from .fit import fit_file, input_files

    if len(args.out) != 1:
        raise ValueError(f"{src} is a folder: give one output folder (--out results/), not "
                         f"{len(args.out)} --out values")
    out = Path(args.out[0])
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: {src} is a folder, so --out must be a folder too")
    if out.suffix.lower() in (".bvh", ".mot", ".npz", ".csv") and not out.exists():
        raise ValueError(f"--out {out}: {src} is a folder, so --out must be a folder (use "
                         f"--ext {out.suffix[1:]} for the output type)")
    if args.save_skeleton:
        raise ValueError("--save-skeleton writes one subject's skeleton; fit the files of a "
                         "folder one by one to save each")
    files = input_files(src)
    exts = args.ext or ["bvh"]
    names = output_names(files)
    renamed = [p.name for p in files if names[p] != p.stem]
    if renamed:
        print(f"kinepose fit: inputs share a name: outputs of {', '.join(renamed)} are named "
              "after the whole file name", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    failed: list[str] = []
    for p in files:
        outputs = [out / f"{names[p]}.{e}" for e in exts]
        try:
            s = fit_file(p, outputs, args, quiet=True)
        except KeyboardInterrupt:
            raise
        except Exception as e:  # one bad file must not end the batch
            failed.append(p.name)
            msg = describe_error(e)
            msg = msg[len(str(p)) + 2:] if msg.startswith(f"{p}: ") else msg
            print(f"kinepose fit: {p.name}: error: {msg}", file=sys.stderr)
            continue
        print(s["line"])
    done = len(files) - len(failed)
    tail = f"; failed: {', '.join(failed)}" if failed else ""
    print(f"fitted {done}/{len(files)} files into {out}{tail}")
    return 1 if failed else 0


def describe_error(e: BaseException) -> str:
    """One line for an error: the message of the expected kinds, else the type too."""
    from .main import EXPECTED_ERRORS

    msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
    if isinstance(e, EXPECTED_ERRORS):
        return msg or type(e).__name__
    return f"internal error ({type(e).__name__}: {msg}); please report it (KINEPOSE_DEBUG=1 " \
           "shows the traceback)"
