"""Lightning integration (``pip install "kinepose_torch[lightning]"``).

Three uses, each built on Lightning itself:

* :mod:`.data` — :class:`~.data.KeypointDataModule`: keypoint clips (folders / files in any
  supported format, BVH motion capture, the synthetic protocol) as fixed-length windows with
  masks, seeded splits and optional lifter-like corruption.
* :mod:`.predict` — fitting many files at scale with ``Trainer.predict`` (one file per step,
  every input exactly once across ranks, atomic writes): ``kinepose fit DIR --devices N``.
* :mod:`.refiner` — a temporal network refining noisy keypoint windows, trained from configs
  with the ``kinepose-lightning`` LightningCLI (:mod:`.cli`).
* :mod:`.sweep` — Optuna sweeps over fit options or training hyperparameters on a study
  database: ``kinepose sweep CONFIG``.

Nothing here is imported by ``import kinepose_torch``; names load on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "KeypointDataModule": ".data",
    "ClipSet": ".data",
    "SyntheticClips": ".data",
    "Corruption": ".data",
    "corrupt_keypoints": ".data",
    "FitFilesModule": ".predict",
    "FitWriter": ".predict",
    "ShardSampler": ".predict",
    "TemporalRefiner": ".refiner",
    "RefinerModule": ".refiner",
    "run_sweep": ".sweep",
    "load_sweep_config": ".sweep",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        return getattr(importlib.import_module(_NAMES[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
