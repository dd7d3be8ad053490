"""Folder mode of ``kinepose fit``: every keypoint file of a folder, one output per ``--ext``.

A file that fails (bad data, an implausible unit, any error) is reported on its own line,
``kinepose fit: FILE: error: ...``, and the batch goes on; the exit code is 1 when any file
failed. Inputs that share a stem (``pose.npy``, ``pose.csv``) get outputs named after the
whole file name (``pose.npy.bvh``, ``pose.csv.bvh``) so none overwrites another.
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from ..core.progress import is_quiet, progress
from ..pipeline import OUT_TYPES, FileFitConfig, fit_and_export, input_files, output_names
from .errors import describe_error, print_warning, strict_exit

__all__ = ["fit_folder"]


def fit_folder(src: Path, outs: list[Path], exts: list[str], config: FileFitConfig,
               strict: argparse.Namespace | None = None) -> int:
    """Fit every keypoint file of ``src`` into the ``--out`` folder (``outs``, one), one
    output per ``--ext`` (``exts``), and write the table of their quality figures
    (:data:`TABLE_NAME`); 1 if any failed, else :data:`~.errors.STRICT_EXIT` with
    ``strict.strict`` when any file gave a warning."""
    if len(outs) != 1:
        raise ValueError(f"{src} is a folder: give one output folder (--out results/), not "
                         f"{len(outs)} --out values")
    out = Path(outs[0])
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: {src} is a folder, so --out must be a folder too")
    if out.suffix.lower() in OUT_TYPES and not out.exists():
        raise ValueError(f"--out {out}: {src} is a folder, so --out must be a folder (use "
                         f"--ext {out.suffix[1:]} for the output type)")
    if config.save_skeleton:
        raise ValueError("--save-skeleton writes one subject's skeleton; fit the files of a "
                         "folder one by one to save each")
    files = input_files(src)
    names = output_names(files)
    renamed = [p.name for p in files if names[p] != p.stem]
    if renamed:
        print(f"kinepose fit: inputs share a name: outputs of {', '.join(renamed)} are named "
              "after the whole file name", file=sys.stderr)
    from ..eval.quality_report import TABLE_COLUMNS, quality_row, quality_table
    from ..io.atomic import atomic_write

    table = out / TABLE_NAME  # rewritten by every run over the folder
    out.mkdir(parents=True, exist_ok=True)
    failed: list[str] = []
    rows: list[list[str]] = []
    warned = 0
    said: list[str] = []
    bar = progress(total=len(files), desc="kinepose fit", unit="file")
    try:
        for p in files:
            bar.set_postfix_str(p.name, refresh=False)
            outputs = [out / f"{names[p]}.{e}" for e in exts]
            try:
                s = fit_and_export(p, outputs, config,
                                   on_warning=functools.partial(print_warning, p))
            except KeyboardInterrupt:
                raise
            except Exception as e:  # one bad file must not end the batch
                failed.append(p.name)
                msg = describe_error(e)
                msg = msg[len(str(p)) + 2:] if msg.startswith(f"{p}: ") else msg
                bar.write(f"kinepose fit: {p.name}: error: {msg}", file=sys.stderr)
                rows.append([p.name] + ["-"] * (len(TABLE_COLUMNS) - 2) + [f"error: {msg}"])
                continue
            finally:
                bar.update(1)
            if not is_quiet():
                bar.write(s["line"], file=sys.stdout)
            rows.append(quality_row(p.name, s["quality_report"]))
            warned += bool(s["warnings"])
            said += s["warnings"]
    finally:
        bar.close()
    with atomic_write(table, overwrite=True) as fh:
        fh.write(f"# Quality of the fits in {out}\n\n" + quality_table(rows))
    done = len(files) - len(failed)
    tail = f"; failed: {', '.join(failed)}" if failed else ""
    if not is_quiet() or failed:
        print(f"fitted {done}/{len(files)} files into {out}{tail}; {warned} with warnings; "
              f"quality table {table}")
    if failed:
        return 1
    return strict_exit(strict, said)


TABLE_NAME = "quality.md"
"""The folder run's table of every file's quality figures, in the output folder."""
