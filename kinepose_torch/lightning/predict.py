"""Fitting many keypoint files at scale with ``Trainer.predict`` (one file per step).

``kinepose fit DIR --out OUT --devices N --strategy ddp [--num-nodes M] [--accelerator cpu|gpu]``
builds a :class:`FitFilesModule` over the sorted files of ``DIR`` and runs
``Trainer.predict`` with a :class:`FitWriter`:

* :class:`ShardSampler` gives rank ``r`` of ``W`` the files ``r, r + W, r + 2W, ...`` — no
  padding, unlike ``DistributedSampler``, so every input is fitted and written exactly once.
* ``predict_step`` fits a file exactly as the single-process ``kinepose fit`` does
  (:func:`kinepose_torch.pipeline.fit_file`: same reader, frame conversion, subject scaling
  and ``KinePose.fit`` options, one torch thread), so the outputs are identical.
* A file that fails (unreadable, bad shape, existing output without ``--force``) is reported
  with its path and the rank goes on with its other files; the predict loop has no collective
  per step, so no rank ever waits on another's failure.
* :class:`FitWriter` writes each result through the atomic writers of
  :mod:`kinepose_torch.io` (temporary file + rename: a killed rank leaves no half-written
  output) and, at the end, its rank's report ``OUT/.kinepose_fit/rank<r>.json``. Rank 0 merges
  the reports it finds into ``OUT/fit_report.json``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import BasePredictionWriter
from torch.utils.data import DataLoader, Dataset, Sampler

from ..io.atomic import atomic_write
from ..pipeline import FileFitConfig, check_outputs, export, fit_file, output_names

__all__ = ["FileList", "ShardSampler", "FitFilesModule", "FitWriter", "FileOutcome",
           "REPORT_DIR", "merge_reports"]

REPORT_DIR = ".kinepose_fit"


class FileList(Dataset):
    """Index -> ``(index, path)`` over a fixed, sorted list of files."""

    def __init__(self, files: Sequence[str | Path]):
        self.files = [str(f) for f in files]

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, i: int) -> tuple[int, str]:
        return i, self.files[i]


class ShardSampler(Sampler[int]):
    """Indices ``rank, rank + world, ...`` of ``n`` items: a partition, no padding.

    Args:
        n: Number of items.
        rank: This process's global rank, ``0 <= rank < world``.
        world: Number of processes.
    Raises:
        ValueError: ``world < 1`` or ``rank`` outside ``[0, world)``.
    """

    def __init__(self, n: int, rank: int, world: int):
        if world < 1 or not 0 <= rank < world:
            raise ValueError(f"rank {rank} / world {world}: need 0 <= rank < world")
        self.n, self.rank, self.world = n, rank, world

    def __iter__(self):
        return iter(range(self.rank, self.n, self.world))

    def __len__(self) -> int:
        return len(range(self.rank, self.n, self.world))


def _as_list(batch: list) -> list:
    return batch


@dataclass
class FileOutcome:
    """One input's fate: fitted (``fitted``) or failed (``error``, with the path)."""

    index: int
    path: str
    output: str
    fitted: Any = None
    error: str | None = None
    summary: dict = field(default_factory=dict)


class FitFilesModule(L.LightningModule):
    """``predict_step`` fits one keypoint file with ``KinePose.fit``.

    Args:
        files: Input files (the order fixes which rank fits which file).
        out_dir: Output folder.
        config: The options of each file's fit (its ``device`` is replaced by the
            module's).
        ext: Output type (``bvh``, ``mot``, ``npz``, ``csv``).
    """

    def __init__(self, files: list[str], out_dir: str, config: FileFitConfig,
                 ext: str = "bvh"):
        super().__init__()
        self.files = [str(f) for f in files]
        self.out_dir = Path(out_dir)
        self._names = output_names([Path(f) for f in self.files])
        self.config = config
        self.ext = ext

    def output_for(self, path: str) -> Path:
        """``OUT/<stem>.<ext>``, as the single-process folder mode names it (inputs that
        share a stem, ``pose.npy`` and ``pose.csv``, keep their whole names apart:
        :func:`~kinepose_torch.pipeline.output_names`)."""
        return self.out_dir / f"{self._names.get(Path(path), Path(path).stem)}.{self.ext}"

    def predict_dataloader(self) -> DataLoader:
        world = self.trainer.world_size if self._trainer is not None else 1
        rank = self.trainer.global_rank if self._trainer is not None else 0
        data = FileList(self.files)
        return DataLoader(data, batch_size=1, sampler=ShardSampler(len(data), rank, world),
                          collate_fn=_as_list, num_workers=0)

    def predict_step(self, batch: list[tuple[int, str]], batch_idx: int = 0
                     ) -> list[FileOutcome]:
        """Fit the files of ``batch``; a failure becomes an outcome with its error."""
        config = dataclasses.replace(self.config, device=str(self.device))
        outcomes = []
        for index, path in batch:
            out = self.output_for(path)
            o = FileOutcome(int(index), path, str(out))
            t0 = time.perf_counter()
            try:
                check_outputs([out], [], config.overwrite)
                o.fitted = fit_file(Path(path), config)
                o.summary = {**o.fitted.summary, "fit_wall_s": time.perf_counter() - t0}
            except Exception as e:  # noqa: BLE001 - any failure of one file is reported
                o.error = f"{type(e).__name__}: {e}"
            outcomes.append(o)
        return outcomes


class FitWriter(BasePredictionWriter):
    """Writes each fitted file atomically, reports failures, and one report per rank.

    Args:
        config: The options of the fit (for the writers: ``overwrite``, ``out_units``).
        out_dir: Output folder (the rank reports go to ``out_dir/.kinepose_fit/``).
        quiet: Do not print per-file failures to stderr.
    """

    def __init__(self, config: FileFitConfig, out_dir: str | Path, quiet: bool = False):
        super().__init__(write_interval="batch")
        self.config = config
        self.out_dir = Path(out_dir)
        self.quiet = quiet
        self.records: list[dict] = []

    def setup(self, trainer, pl_module, stage: str) -> None:
        # drop this rank's report of an earlier run (before the run-stage barrier, so no
        # rank can merge a stale one)
        stale = self.out_dir / REPORT_DIR / f"rank{trainer.global_rank}.json"
        stale.unlink(missing_ok=True)

    def write_on_batch_end(self, trainer, pl_module, prediction, batch_indices, batch,
                           batch_idx, dataloader_idx=0) -> None:
        for o in prediction:
            if o.error is None:
                try:
                    export(Path(o.output), o.fitted, self.config)
                except Exception as e:  # noqa: BLE001 - reported, the others go on
                    o.error = f"{type(e).__name__}: {e}"
            o.fitted = None  # free the motion: return_predictions=False keeps nothing else
            rec = {"index": o.index, "input": o.path, "output": o.output,
                   "rank": trainer.global_rank, "ok": o.error is None}
            if o.error is None:
                rec.update(o.summary)
            else:
                rec["error"] = o.error
                if not self.quiet:
                    print(f"kinepose fit: {o.path}: {o.error}", file=sys.stderr, flush=True)
            self.records.append(rec)

    def on_predict_end(self, trainer, pl_module) -> None:
        folder = self.out_dir / REPORT_DIR
        folder.mkdir(parents=True, exist_ok=True)
        report = {"rank": trainer.global_rank, "world_size": trainer.world_size,
                  "files": _jsonable(self.records)}
        with atomic_write(folder / f"rank{trainer.global_rank}.json", overwrite=True) as fh:
            json.dump(report, fh, indent=1)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if torch.is_tensor(x):
        return _jsonable(x.tolist())
    if hasattr(x, "as_dict"):
        return _jsonable(x.as_dict())
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    if hasattr(x, "__dict__"):
        return _jsonable(vars(x))
    return str(x)


def merge_reports(out_dir: str | Path, world_size: int, files: list[str]) -> dict:
    """Merge the rank reports found under ``out_dir/.kinepose_fit/``.

    Returns:
        ``{"files": [...] (by input order), "missing_ranks": [...], "not_reported": [...],
        "failed": [...], "ok": int}``.
    """
    folder = Path(out_dir) / REPORT_DIR
    records, missing = [], []
    for r in range(world_size):
        p = folder / f"rank{r}.json"
        if p.is_file():
            records += json.loads(p.read_text())["files"]
        else:
            missing.append(r)
    records.sort(key=lambda rec: rec["index"])
    seen = {rec["input"] for rec in records}
    return {"files": records, "missing_ranks": missing,
            "not_reported": [f for f in files if f not in seen],
            "failed": [rec for rec in records if not rec["ok"]],
            "ok": sum(rec["ok"] for rec in records)}
