"""``kinepose sweep CONFIG --trials N --out DIR [--workers W] [--storage URL]``.

Optuna sweeps over fit options or training hyperparameters on a study database
(:mod:`kinepose_torch.lightning.sweep`; needs ``pip install "kinepose_torch[lightning]"``).
"""

from __future__ import annotations

import argparse

__all__ = ["add_sweep_arguments", "run_sweep_command"]


def add_sweep_arguments(s: argparse.ArgumentParser) -> None:
    """The arguments of ``kinepose sweep``."""
    s.description = ("Run N more trials of the sweep CONFIG. The study is kept in DIR/study.db "
                     "(or --storage URL): running the command again adds N trials to it. "
                     "Rewrites DIR/results.csv, DIR/results.md and DIR/objective_vs_params.png.")
    s.add_argument("config", help="sweep YAML (e.g. configs/sweeps/temporal_weight.yaml)")
    s.add_argument("--trials", type=int, required=True, help="trials to add in this run")
    s.add_argument("--out", required=True, help="output folder (study.db, results.*)")
    s.add_argument("--workers", type=int, default=1,
                   help="worker processes running trials in parallel (default 1)")
    s.add_argument("--storage", default=None,
                   help="study database URL (default sqlite:///DIR/study.db; e.g. "
                        "postgresql://user@host/db for workers on many machines)")


def run_sweep_command(args: argparse.Namespace) -> int:
    """``kinepose sweep``: returns 0 when at least one trial of the study is complete."""
    try:
        from ..lightning.sweep import run_sweep
    except ImportError as e:
        raise ImportError(f"kinepose sweep needs Optuna and Lightning ({e}): pip install "
                          "'kinepose_torch[lightning]'") from None
    summary = run_sweep(args.config, args.trials, args.out, args.workers, args.storage)
    return 0 if summary["complete"] else 1
