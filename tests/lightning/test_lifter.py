"""The 2D-to-3D lifter study: model, data, losses through the layer, training smoke runs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("lightning")
pytest.importorskip("jsonargparse")

import lightning as L  # noqa: E402

from kinepose_torch import load_skeleton  # noqa: E402
from kinepose_torch.eval.synthetic import generate_sequences  # noqa: E402
from kinepose_torch.ik.options import LayerOptions  # noqa: E402
from kinepose_torch.lightning.cli import main, names_class_path  # noqa: E402
from kinepose_torch.lightning.lifter_data import (  # noqa: E402
    CameraRig,
    DetectorNoise,
    LifterDataModule,
    LifterSplit,
    MotionClip,
    project,
    random_cameras,
    split_motion_style,
)
from kinepose_torch.lightning.lifter_losses import (  # noqa: E402
    KinePoseTerms,
    bone_lengths,
    edge_lengths,
    pa_mpjpe,
    rebuild,
    symmetry_loss,
)
from kinepose_torch.lightning.lifter_model import TemporalLifter  # noqa: E402
from kinepose_torch.lightning.lifter_module import LifterModule  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
STYLES = {"walk_normal_001": 0, "walk_happy_001": 1, "run_normal_001": 2, "run_sad_001": 3,
          "walk_old_001": 4, "bow_normal_001": 5}


@pytest.fixture(scope="module")
def poses() -> torch.Tensor:
    """``(6, 40, 17, 3)`` synthetic H36M-17 sequences, metres, Z up, lifted off the ground."""
    sk = load_skeleton("kinepose19_adult", dtype=torch.float64)
    kp = generate_sequences(sk, ("b",), 3, frames=40, seed=0).keypoints.float()
    return kp + torch.tensor([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory, poses) -> Path:
    """Six ``<motion>_<style>_<take>.npy`` clips (H36M-17, mm)."""
    d = tmp_path_factory.mktemp("clips")
    for name, i in STYLES.items():
        np.save(d / f"{name}.npy", 1000 * poses[i].numpy())
    return d


def small_data(clip_dir: Path, **kw) -> LifterDataModule:
    return LifterDataModule(path=str(clip_dir), keypoint_format="h36m17", window=4,
                            receptive_field=9, batch_size=4,
                            split=LifterSplit(test_motions=["bow"], test_styles=["old"],
                                              val_styles=["sad"]), **kw)


def test_lifter_shapes_receptive_field_and_root():
    net = TemporalLifter(channels=16, filter_widths=(3, 3, 3))
    assert net.receptive_field == 27
    out = net(torch.randn(2, 27 + 4, 17, 3))
    assert out.shape == (2, 5, 17, 3)
    assert torch.equal(out[..., 0, :], torch.zeros(2, 5, 3))
    assert net.lift_clip(torch.randn(7, 17, 3)).shape == (7, 17, 3)
    with pytest.raises(ValueError, match="receptive field"):
        net(torch.randn(1, 26, 17, 3))
    with pytest.raises(ValueError, match="filter_widths"):
        TemporalLifter(filter_widths=(3, 2))


def test_cameras_look_at_the_subject_and_invert():
    g = torch.Generator().manual_seed(0)
    target = torch.tensor([[1.0, -2.0, 0.9], [0.0, 0.0, 1.0], [3.0, 1.0, 1.1]])
    rig = CameraRig(height=(1.0, 1.0))
    rot, centre = random_cameras(target, rig, g)
    eye = torch.eye(3).expand(3, 3, 3)
    assert torch.allclose(rot @ rot.transpose(-1, -2), eye, atol=1e-6)
    assert torch.allclose(torch.linalg.det(rot), torch.ones(3), atol=1e-6)
    look = torch.cat([target[:, :2], torch.ones(3, 1)], -1)[:, None, None]
    uv, cam = project(look, rot, centre, rig.focal)
    assert torch.allclose(uv, torch.zeros_like(uv), atol=1e-5)  # the look-at point: centre
    d = cam[..., 2].flatten()
    assert bool(((d >= rig.distance[0] - 1e-4) & (d <= rig.distance[1] + 1e-4)).all())
    pts = torch.randn(3, 2, 17, 3)
    _, cam = project(pts, rot, centre, rig.focal)
    assert torch.allclose(cam @ rot[:, None] + centre[:, None, None], pts, atol=1e-5)
    assert float(rot[:, 1, 2].max()) < 0  # image "down" points down in the world


def test_split_by_motion_and_style_never_by_frame():
    z = torch.zeros(3, 17, 3)
    clips = [MotionClip(z, f"{n}.bvh", *n.split("_")[:2]) for n in STYLES]
    split = split_motion_style(clips, LifterSplit(test_motions=["bow"], test_styles=["old"],
                                                  val_styles=["sad"]))
    names = {k: sorted(clips[i].name for i in v) for k, v in split.items()}
    assert names["test"] == ["bow_normal_001.bvh", "walk_old_001.bvh"]
    assert names["val"] == ["run_sad_001.bvh"]
    assert len(names["train"]) == 3
    with pytest.raises(ValueError, match="no val clip"):
        split_motion_style(clips, LifterSplit(val_styles=["none"]))


def test_windows_are_seeded_fresh_for_training_fixed_for_eval(clip_dir):
    dm = small_data(clip_dir, noise=DetectorNoise(drop_prob=0.2))
    train, val = dm.dataset("train"), dm.dataset("val")
    a, b = train.__getitems__([0, 1]), train.__getitems__([0, 1])
    assert a[0]["input"].shape == (4 + 8, 17, 3) and a[0]["target"].shape == (4, 17, 3)
    assert not torch.equal(a[0]["input"], b[0]["input"])  # a new camera and new noise
    assert torch.equal(val[0]["input"], val[0]["input"])
    dropped = a[0]["input"][..., 2] == 0
    assert bool(dropped.any()) and bool((a[0]["input"][dropped] == 0).all())
    assert torch.equal(a[0]["target"][:, 0], torch.zeros(4, 3))
    held = dm.heldout_clips("test", cameras=2)
    assert len(held) == 4 and held[0]["input"].shape == (40, 17, 3)
    chunks = dm.heldout_clips("test", cameras=1, chunk=16, max_chunks=2)
    want = [f"{n}_001.npy@{a}#cam0" for n in ("bow_normal", "walk_old") for a in (0, 16)]
    assert [c["name"] for c in chunks] == want
    assert torch.equal(chunks[1]["world"][:, 0], torch.zeros(16, 3))


def test_pose_metrics_helpers(poses):
    p = poses[0]
    rot = torch.linalg.qr(torch.randn(3, 3, generator=torch.Generator().manual_seed(1)))[0]
    moved = 1.7 * p @ rot.T + torch.tensor([0.3, -1.0, 2.0])
    assert float(pa_mpjpe(moved, p).max()) < 1e-4
    d = p - p[..., :1, :]
    from kinepose_torch.lightning.lifter_losses import REBUILD_EDGES

    idx = torch.tensor(REBUILD_EDGES)
    v = d[..., idx[:, 1], :] - d[..., idx[:, 0], :]
    again = rebuild(v / v.norm(dim=-1, keepdim=True), edge_lengths(d), d[..., 0, :])
    assert torch.allclose(again, d, atol=1e-5)
    assert bone_lengths(p).shape == (40, 16)
    mirror = p.clone()  # central keypoints on y = 0, left = right reflected across it
    mirror[..., [0, 7, 8, 9, 10], 1] = 0
    mirror[..., [4, 5, 6, 11, 12, 13], :] = mirror[..., [1, 2, 3, 14, 15, 16], :] * torch.tensor(
        [1.0, -1.0, 1.0])
    assert float(symmetry_loss(mirror)) < 1e-10
    longer = mirror.clone()
    longer[..., 13, :] = mirror[..., 12, :] + 1.2 * (mirror[..., 13, :] - mirror[..., 12, :])
    assert float(symmetry_loss(longer)) == pytest.approx((0.2 / 1.1) ** 2 / 6, rel=1e-4)


def test_kinepose_terms_small_on_truth_gradient_finite(poses):
    terms = KinePoseTerms(load_skeleton("kinepose19_adult"),
                          LayerOptions(mode="frame", max_iter=10))
    truth = (poses[:1, :8] - poses[:1, :8, :1]).clone()
    noisy = (truth + 0.03 * torch.randn(truth.shape, generator=torch.Generator().manual_seed(0))
             ).requires_grad_(True)
    clean = terms(truth)
    bad = terms(noisy)
    assert float(clean["consistency"]) < 0.01 and float(clean["plausibility"]) < 0.05
    assert float(bad["consistency"]) > 2 * float(clean["consistency"])
    (bad["consistency"] + bad["plausibility"]).backward()
    assert noisy.grad is not None and bool(torch.isfinite(noisy.grad).all())
    assert float(noisy.grad.abs().sum()) > 0


def _fit_two_batches(dm, **model_kw):
    model = LifterModule(channels=16, filter_widths=[3, 3], layer_frames=8, layer_max_iter=5,
                         **model_kw)
    trainer = L.Trainer(max_epochs=1, limit_train_batches=2, limit_val_batches=1,
                        logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu", devices=1)
    before = [p.detach().clone() for p in model.net.parameters()]
    trainer.fit(model, datamodule=dm)
    moved = any(not torch.equal(a, b) for a, b in zip(before, model.net.parameters(),
                                                      strict=True))
    return model, trainer.callback_metrics, moved


def test_two_batch_training_way_a(clip_dir):
    model, metrics, moved = _fit_two_batches(small_data(clip_dir))
    assert moved and not model.uses_layer
    assert math.isfinite(float(metrics["train_mpjpe"])) and "val_mpjpe" in metrics


def test_two_batch_training_way_c_through_the_layer(clip_dir):
    model, metrics, moved = _fit_two_batches(
        small_data(clip_dir), bone_weight=1.0, symmetry_weight=1.0, consistency_weight=0.5,
        plausibility_weight=0.1, layer_backward="implicit")
    assert moved and model.uses_layer
    for k in ("train_consistency", "train_plausibility", "train_bone", "train_symmetry"):
        assert math.isfinite(float(metrics[k])), k
    assert float(metrics["layer_time_s"]) > 0


def test_cli_runs_the_lifter_config(clip_dir, tmp_path):
    config = ROOT / "configs" / "experiments" / "lifter_mpjpe.yaml"
    assert names_class_path(["fit", "--config", str(config)])
    assert not names_class_path(["fit", "--config",
                                 str(ROOT / "configs/experiments/refiner.yaml")])
    rc = main(["fit", "--config", str(config), "--data.init_args.path", str(clip_dir),
               "--data.init_args.keypoint_format", "h36m17", "--data.init_args.extra_train",
               "null", "--data.init_args.split.test_motions", "[bow]",
               "--data.init_args.split.test_styles", "[old]", "--data.init_args.window", "4",
               "--data.init_args.batch_size", "4",
               "--model.init_args.channels", "8", "--trainer.max_epochs", "1",
               "--trainer.limit_train_batches", "2", "--trainer.limit_val_batches", "1",
               "--trainer.check_val_every_n_epoch", "1",
               "--trainer.logger.init_args.save_dir", str(tmp_path)])
    assert rc == 0
    assert list(tmp_path.glob("lifter_mpjpe/version_0/checkpoints/last.ckpt"))


def test_cli_names_a_bad_lifter_key(tmp_path, capsys):
    config = ROOT / "configs" / "experiments" / "lifter_mpjpe.yaml"
    with pytest.raises(SystemExit):
        main(["fit", "--config", str(config), "--model.init_args.no_such_option", "1",
              "--trainer.logger.init_args.save_dir", str(tmp_path)])
    assert "no_such_option" in capsys.readouterr().err


def test_training_recipe_in_the_docs_runs_as_written():
    text = (ROOT / "docs" / "training.md").read_text()
    start = text.index("<!-- recipe -->")
    block = text[start:].split("```python\n", 1)[1].split("```", 1)[0]
    assert 8 <= len(block.strip().splitlines()) <= 16
    scope: dict = {}
    exec(compile(block, "docs/training.md", "exec"), scope)
    grad = scope["lifter"].weight.grad
    assert grad is not None and bool(torch.isfinite(grad).all()) and float(grad.abs().sum()) > 0


@pytest.mark.parametrize("way", ["mpjpe", "bones", "kinepose", "kinepose_danskin"])
def test_every_lifter_config_parses(way, capsys):
    config = ROOT / "configs" / "experiments" / f"lifter_{way}.yaml"
    with pytest.raises(SystemExit) as e:
        main(["fit", "--config", str(config), "--print_config"])
    assert e.value.code in (0, None)
    assert "LifterModule" in capsys.readouterr().out
