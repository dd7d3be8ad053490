"""``kinepose fit DIR --out OUT --devices N --strategy ddp``: folder fits on Lightning.

The single-process ``kinepose fit`` is untouched when ``--devices`` is absent. With it, the
files of ``DIR`` are fitted by ``Trainer.predict`` over ``N`` processes per node (``M``
nodes), each rank its share (:mod:`kinepose_torch.lightning.predict`). On one machine
Lightning launches the other ranks itself; on a cluster start one process per device with
``torchrun`` or ``srun`` (SLURM) and the same command (see the README).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ..core.progress import is_quiet

if TYPE_CHECKING:
    from ..pipeline import FileFitConfig

__all__ = ["add_distributed_arguments", "fit_distributed"]


def add_distributed_arguments(f: argparse.ArgumentParser) -> None:
    """The ``--devices/--strategy/--num-nodes/--accelerator`` options of ``kinepose fit``."""
    g = f.add_argument_group(
        "fitting at scale (Lightning, `pip install kinepose_torch[lightning]`)",
        "with --devices, a folder is fitted by Trainer.predict over N processes per node")
    g.add_argument("--devices", type=int, default=None,
                   help="processes (CPU) or GPUs per node; absent: the single-process path")
    g.add_argument("--strategy", default="ddp",
                   help="Lightning strategy (default ddp; ddp_spawn also works)")
    g.add_argument("--num-nodes", type=int, default=1, help="nodes (default 1)")
    g.add_argument("--accelerator", default="cpu", choices=["cpu", "gpu", "cuda", "auto"],
                   help="cpu (gloo) or gpu (nccl); default cpu")


def fit_distributed(src: Path, out: Path, config: FileFitConfig, ext: str,
                    args: argparse.Namespace) -> int:
    """Fit every keypoint file of ``src`` into the folder ``out`` (``OUT/<stem>.<ext>``) on a
    Lightning Trainer; ``args`` gives the ``--devices/--strategy/...`` options."""
    if not src.is_dir():
        raise ValueError(f"--devices: needs a folder of keypoint files, got the file {src}")
    if args.devices < 1 or args.num_nodes < 1:
        raise ValueError(f"--devices / --num-nodes: must be >= 1, got {args.devices} / "
                         f"{args.num_nodes}")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {out} is a file; with a folder input it must be a folder")
    try:
        import lightning as L
    except ImportError:
        raise ImportError("--devices needs Lightning: pip install 'kinepose_torch[lightning]'"
                          ) from None
    from ..lightning.predict import FitFilesModule, FitWriter, merge_reports
    from ..pipeline import input_files

    files = [str(p) for p in input_files(src)]
    out.mkdir(parents=True, exist_ok=True)
    module = FitFilesModule(files, str(out), config, ext)
    writer = FitWriter(config, out)
    trainer = L.Trainer(accelerator="gpu" if args.accelerator == "cuda" else args.accelerator,
                        devices=args.devices, num_nodes=args.num_nodes, strategy=args.strategy,
                        callbacks=[writer], logger=False, enable_checkpointing=False,
                        enable_progress_bar=not is_quiet(), enable_model_summary=False,
                        use_distributed_sampler=False)
    t0 = time.perf_counter()
    trainer.predict(module, return_predictions=False)
    if trainer.global_rank != 0:
        return 1 if any(not r["ok"] for r in writer.records) else 0
    _wait_for_local_ranks(trainer)
    report = merge_reports(out, trainer.world_size, files)
    report["wall_s"] = time.perf_counter() - t0
    report["world_size"] = trainer.world_size
    _write_report(out / "fit_report.json", report)
    n_fail = len(report["failed"]) + len(report["not_reported"])
    print(f"fitted {report['ok']}/{len(files)} files into {out} on {trainer.world_size} "
          f"process(es) in {report['wall_s']:.1f} s")
    if report["missing_ranks"]:
        print(f"kinepose fit: no report yet from rank(s) {report['missing_ranks']} (other "
              "nodes still running?); see their logs", file=sys.stderr)
    for rec in report["failed"]:
        print(f"kinepose fit: failed: {rec['input']}: {rec['error']}", file=sys.stderr)
    return 1 if n_fail else 0


def _wait_for_local_ranks(trainer) -> None:
    """Wait for the ranks Lightning launched on this node (process exit, not a collective)."""
    launcher = getattr(trainer.strategy, "launcher", None)
    for proc in getattr(launcher, "procs", []) or []:
        proc.wait()


def _write_report(path: Path, report: dict) -> None:
    import json

    from ..io.atomic import atomic_write

    with atomic_write(path, overwrite=True) as fh:
        json.dump(report, fh, indent=1)
