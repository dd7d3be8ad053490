"""The keypoint refiner and ``kinepose-lightning`` (LightningCLI) from configs."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

pytest.importorskip("lightning")
pytest.importorskip("jsonargparse")

from kinepose_torch import load_skeleton  # noqa: E402
from kinepose_torch.eval.synthetic import paper_sequences  # noqa: E402
from kinepose_torch.lightning.cli import main  # noqa: E402
from kinepose_torch.lightning.data import corrupt_keypoints  # noqa: E402
from kinepose_torch.lightning.refiner import RefinerModule, TemporalRefiner  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "experiments" / "refiner.yaml"
TINY = ["--trainer.max_epochs=1", "--trainer.check_val_every_n_epoch=1",
        "--trainer.limit_train_batches=2",
        "--trainer.limit_val_batches=1", "--data.synthetic.per_speed=1",
        "--data.synthetic.frames=10", "--data.window=10", "--data.batch_size=4",
        "--data.val_fraction=0.3", "--model.hidden=16", "--model.plausibility_iters=2"]


@pytest.fixture(scope="module")
def windows():
    data = paper_sequences(load_skeleton(dtype=torch.float64), seed=0, frames=10)
    clean = data.keypoints[:4].float()
    noisy, vis = corrupt_keypoints(clean, torch.Generator().manual_seed(0), 0.02, 2.0, 0.01,
                                   0.1)
    return clean, noisy, vis


def test_refiner_starts_as_identity_and_fills_gaps(windows):
    clean, noisy, vis = windows
    net = TemporalRefiner(hidden=16, layers=2)
    out = net(noisy, vis)
    assert out.shape == noisy.shape and bool(torch.isfinite(out).all())
    torch.testing.assert_close(out[vis], noisy[vis], rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="points"):
        net(noisy[..., :2])
    with pytest.raises(ValueError, match="kernel_size"):
        TemporalRefiner(kernel_size=4)


def test_losses_have_finite_gradients(windows):
    clean, noisy, vis = windows
    module = RefinerModule(hidden=16, layers=2, plausibility_iters=3)
    mask = torch.ones(clean.shape[:2], dtype=torch.bool)
    batch = {"points": noisy, "visible": vis, "clean": clean, "mask": mask}
    out = module._losses(batch)
    out["loss"].backward()
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    assert grads and all(bool(torch.isfinite(g).all()) for g in grads)
    # plausibility: ~0 for keypoints the chain produced, larger for corrupted ones,
    # with a finite gradient w.r.t. the keypoints
    x = noisy.nan_to_num(0.0).clone().requires_grad_(True)
    p_noisy = module.plausibility(x, mask)
    p_noisy.backward()
    assert bool(torch.isfinite(x.grad).all()) and float(x.grad.abs().sum()) > 0
    assert float(module.plausibility(clean, mask)) < 0.2 * float(p_noisy)
    with pytest.raises(ValueError, match="lr"):
        RefinerModule(lr=-1.0)


def test_cli_fit_writes_checkpoint_and_validates(tmp_path, capsys):
    logs = tmp_path / "logs"
    assert main(["fit", "--config", str(CONFIG), *TINY,
                 f"--trainer.logger.init_args.save_dir={logs}",
                 f"--trainer.default_root_dir={tmp_path}"]) == 0
    run = logs / "refiner" / "version_0"
    ckpts = sorted((run / "checkpoints").glob("*.ckpt"))
    assert any(c.name == "last.ckpt" for c in ckpts) and len(ckpts) == 2
    metrics = (run / "metrics.csv").read_text()
    for key in ("val_mpjas", "val_mpjas_input", "val_link_error", "train_loss"):
        assert key in metrics
    assert main(["validate", "--config", str(CONFIG), *TINY,
                 f"--trainer.logger.init_args.save_dir={logs}",
                 f"--ckpt_path={run / 'checkpoints' / 'last.ckpt'}"]) == 0


@pytest.mark.parametrize("args, needle", [
    (["--model.hiden=3"], "hiden"),
    (["--model.lr=fast"], "model.lr"),
    (["--data.clips=[{path: /no/such/folder}]"], "/no/such/folder"),
])
def test_cli_bad_config_is_named_before_work(tmp_path, capsys, args, needle):
    try:
        rc = main(["fit", "--config", str(CONFIG), *args,
                   f"--trainer.logger.init_args.save_dir={tmp_path}"])
    except SystemExit as e:  # jsonargparse reports parse errors and exits
        rc = e.code
    assert rc == 2
    assert needle in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing ran


def test_cli_missing_config_file(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["fit", "--config", str(tmp_path / "none.yaml")])
    assert e.value.code == 2
    assert "none.yaml" in capsys.readouterr().err
