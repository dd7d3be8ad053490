"""Validation curve and accuracy with / without training of a ``kinepose-lightning`` run.

Reads the CSV log of ``kinepose-lightning fit --config CONFIG`` (``--run``: the
``version_<n>`` folder), plots ``val_mpjas`` per epoch against the IK of the noisy input
(``val_mpjas_input``), and validates on the same held-out windows: the refiner as
initialised (untrained) and at its best checkpoint. Writes a small PNG and JSON.

    kinepose-lightning fit --config configs/experiments/refiner.yaml
    python experiments/refiner_curve.py --run lightning_logs/refiner/version_0
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import config_parser, machine_info, md_table, write_json  # noqa: E402

from kinepose_torch.lightning.cli import RefinerCLI  # noqa: E402
from kinepose_torch.lightning.data import KeypointDataModule  # noqa: E402
from kinepose_torch.lightning.refiner import RefinerModule  # noqa: E402


def _epochs(metrics: Path) -> list[dict]:
    by_epoch: dict[int, dict] = {}
    with open(metrics, newline="") as fh:
        for row in csv.DictReader(fh):
            e = int(row["epoch"])
            by_epoch.setdefault(e, {"epoch": e}).update(
                {k: float(v) for k, v in row.items() if v not in ("", None) and k != "epoch"})
    return [by_epoch[e] for e in sorted(by_epoch)]


def _validate(config: str, ckpt: str | None) -> dict:
    cfg = yaml.safe_load(Path(config).read_text())
    for key in ("ckpt_path", "weights_only"):  # a `fit` run's config holds its subcommand's
        cfg.pop(key, None)
    cli = RefinerCLI(RefinerModule, KeypointDataModule, run=False, save_config_callback=None,
                     args=["--config", yaml.safe_dump(cfg), "--trainer.logger=false",
                           "--trainer.enable_progress_bar=false"],
                     auto_configure_optimizers=False)
    out = cli.trainer.validate(cli.model, datamodule=cli.datamodule, ckpt_path=ckpt,
                               verbose=False)
    return {k: float(v) for k, v in out[0].items()}


def main(argv: list[str] | None = None) -> dict:
    ap = config_parser("refiner_curve", __doc__.split("\n")[0])
    ap.add_argument("--run", default="lightning_logs/refiner/version_0")
    ap.add_argument("--train_config", default="configs/experiments/refiner.yaml")
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    run = Path(args.run)
    epochs = [e for e in _epochs(run / "metrics.csv") if "val_mpjas" in e]
    ckpts = sorted(p for p in (run / "checkpoints").glob("refiner-*.ckpt"))
    best = min(ckpts, key=lambda p: float(p.stem.split("val_mpjas=")[-1])) if ckpts else None
    config = str(run / "config.yaml") if (run / "config.yaml").is_file() else args.train_config
    untrained = _validate(config, None)
    trained = _validate(config, str(best)) if best else {}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.0, 3.2))
    xs = [e["epoch"] + 1 for e in epochs]
    ax.plot(xs, [e["val_mpjas"] for e in epochs], "o-", label="IK after the refiner")
    ax.axhline(epochs[0]["val_mpjas_input"], color="k", ls="--", label="IK of the noisy input")
    ax.axhline(untrained["val_mpjas"], color="0.6", ls=":", label="untrained refiner")
    ax.set_xlabel("epoch")
    ax.set_ylabel("val MPJAS (rad)")
    ax.set_title("refiner: downstream IK accuracy, held-out synthetic", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    png = out / "refiner_val_curve.png"
    fig.savefig(png, dpi=80)
    plt.close(fig)
    rows = [["noisy input, no refiner", f"{trained.get('val_mpjas_input', 0):.4f}",
             f"{trained.get('val_link_error_input', 0):.2f}"],
            ["untrained refiner", f"{untrained['val_mpjas']:.4f}",
             f"{untrained['val_link_error']:.2f}"],
            [f"trained ({best.name if best else '-'})", f"{trained.get('val_mpjas', 0):.4f}",
             f"{trained.get('val_link_error', 0):.2f}"]]
    print(md_table(["IK input", "val MPJAS (rad)", "link error (deg)"], rows))
    report = {"machine": machine_info(), "run": str(run), "best_checkpoint": str(best),
              "epochs": epochs, "untrained": untrained, "trained": trained, "figure": str(png)}
    write_json(out / "refiner_training.json", report)
    return report


if __name__ == "__main__":
    main()
