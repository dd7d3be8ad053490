"""``kinepose-lightning``: train, validate, test and predict the refiner from configs.

A :class:`~lightning.pytorch.cli.LightningCLI` over :class:`~.refiner.RefinerModule` and
:class:`~.data.KeypointDataModule` (subcommands ``fit``, ``validate``, ``test``, ``predict``
as LightningCLI gives them)::

    kinepose-lightning fit --config configs/experiments/refiner.yaml
    kinepose-lightning fit --config configs/experiments/refiner.yaml --trainer.max_epochs 2 \\
        --model.lr 3e-3 --data.batch_size 8
    kinepose-lightning validate --config configs/experiments/refiner.yaml --ckpt_path best.ckpt
    kinepose-lightning fit --print_config          # every option and its default

A config whose ``model`` (and ``data``) name a ``class_path`` runs any LightningModule /
LightningDataModule (LightningCLI's subclass mode), e.g. the 2D-to-3D lifter::

    kinepose-lightning fit --config configs/experiments/lifter_mpjpe.yaml
    kinepose-lightning fit --config configs/experiments/lifter_kinepose.yaml \\
        --model.init_args.layer_every 2 --trainer.max_epochs 3

Every key of a config can be overridden on the command line. An unknown key, a wrong type
or a missing file stops with an error naming it before any work starts. By default the
trainer logs to CSV (``<save_dir>/<name>/version_<n>/metrics.csv``) and checkpoints the
best ``val_mpjas`` (TensorBoard: ``--trainer.logger TensorBoardLogger``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.loggers import CSVLogger

from .data import KeypointDataModule
from .refiner import RefinerModule

__all__ = ["main", "RefinerCLI", "ModuleCLI", "names_class_path"]


class RefinerCLI(LightningCLI):
    """LightningCLI with the refiner's defaults (CSV log, best-``val_mpjas`` checkpoint)."""

    def add_arguments_to_parser(self, parser) -> None:
        parser.add_lightning_class_args(ModelCheckpoint, "checkpoint")
        parser.set_defaults({"checkpoint.monitor": "val_mpjas", "checkpoint.mode": "min",
                             "checkpoint.save_last": True,
                             "checkpoint.filename": "refiner-{epoch:02d}-{val_mpjas:.4f}"})


class ModuleCLI(LightningCLI):
    """LightningCLI for any module / data module named by ``class_path`` (checkpoints of the
    config's ``checkpoint.monitor``, and the last one)."""

    def add_arguments_to_parser(self, parser) -> None:
        parser.add_lightning_class_args(ModelCheckpoint, "checkpoint")
        parser.set_defaults({"checkpoint.save_last": True})


def names_class_path(args: list[str]) -> bool:
    """Whether a ``--config`` file among ``args`` gives ``model`` as ``class_path`` (the
    subclass mode of :class:`ModuleCLI`) rather than the refiner's own keys."""
    import yaml

    files = [a.split("=", 1)[1] for a in args if a.startswith("--config=")]
    files += [b for a, b in zip(args, args[1:], strict=False) if a == "--config"]
    for f in files:
        p = Path(f)
        if not p.is_file():
            continue
        try:
            cfg = yaml.safe_load(p.read_text())
        except yaml.YAMLError:
            return False  # LightningCLI reports it, naming the file
        if isinstance(cfg, dict) and isinstance(cfg.get("model"), dict) and \
                "class_path" in cfg["model"]:
            return True
    return False


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``kinepose-lightning`` console script."""
    argv = list(sys.argv[1:] if args is None else args)
    try:
        if names_class_path(argv):
            ModuleCLI(None, None, subclass_mode_model=True, subclass_mode_data=True,
                      trainer_defaults={"logger": {
                          "class_path": f"{CSVLogger.__module__}.CSVLogger",
                          "init_args": {"save_dir": "lightning_logs", "name": "lifter"}}},
                      save_config_kwargs={"overwrite": True}, args=args)
            return 0
        RefinerCLI(RefinerModule, KeypointDataModule,
                   trainer_defaults={"logger": {"class_path": f"{CSVLogger.__module__}.CSVLogger",
                                                "init_args": {"save_dir": "lightning_logs",
                                                              "name": "refiner"}}},
                   save_config_kwargs={"overwrite": True}, args=args,
                   auto_configure_optimizers=False)
    except (ValueError, FileNotFoundError) as e:
        print(f"kinepose-lightning: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
