"""``KeypointDataModule``: sources, windows and masks, seeded splits, lifter-like corruption."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("lightning")

from kinepose_torch import load_skeleton  # noqa: E402
from kinepose_torch.eval.synthetic import paper_sequences  # noqa: E402
from kinepose_torch.lightning.data import (  # noqa: E402
    ClipSet,
    Corruption,
    KeypointDataModule,
    SyntheticClips,
    corrupt_keypoints,
    split_groups,
)

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


def test_corruption_statistics_and_determinism():
    pts = torch.zeros(64, 40, 17, 3, dtype=torch.float64)
    a, vis = corrupt_keypoints(pts, torch.Generator().manual_seed(0), noise_std=0.02,
                               noise_frames=3.0, bias_std=0.0, drop_prob=0.1)
    b, _ = corrupt_keypoints(pts, torch.Generator().manual_seed(0), noise_std=0.02,
                             noise_frames=3.0, bias_std=0.0, drop_prob=0.1)
    assert torch.equal(torch.isnan(a), torch.isnan(b))
    assert torch.equal(torch.nan_to_num(a), torch.nan_to_num(b))
    assert torch.equal(vis, torch.isfinite(a).all(-1))
    assert abs(float((~vis).double().mean()) - 0.1) < 0.01
    ok = torch.nan_to_num(a)
    assert abs(float(ok[vis].std()) - 0.02) < 0.002  # the std survives the smoothing
    # temporally correlated: neighbouring frames agree far more than white noise would
    x = torch.where(vis.unsqueeze(-1), a, torch.zeros_like(a))
    m = (vis[:, 1:] & vis[:, :-1]).unsqueeze(-1)
    lag1 = (x[:, 1:] * x[:, :-1] * m).sum() / (x[:, :-1].square() * m).sum()
    assert float(lag1) > 0.9
    c, _ = corrupt_keypoints(pts, torch.Generator().manual_seed(0), 0.0, 0.0, 0.05, 0.0)
    assert torch.allclose(c[:, :1].expand_as(c), c)  # bias: constant in time
    assert abs(float(c[:, 0].std()) - 0.05) < 0.005
    with pytest.raises(ValueError, match="drop_prob"):
        corrupt_keypoints(pts, torch.Generator(), drop_prob=1.0)
    with pytest.raises(ValueError, match="points"):
        corrupt_keypoints(pts[..., :2], torch.Generator())


def test_split_keeps_groups_and_is_seeded():
    groups = [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7]
    tr, va, te = split_groups(groups, (0.25, 0.25), seed=3)
    assert sorted(tr + va + te) == list(range(16)) and len(va) == len(te) == 4
    for part in (tr, va, te):
        others = set(range(16)) - set(part)
        assert not {groups[i] for i in part} & {groups[i] for i in others}
    assert split_groups(groups, (0.25, 0.25), seed=3) == (tr, va, te)
    assert split_groups(groups, (0.25, 0.25), seed=4) != (tr, va, te)
    with pytest.raises(ValueError, match="no training"):
        split_groups([0, 1], (0.5, 0.5), seed=0)


def test_synthetic_windows_masks_and_fixed_validation():
    dm = KeypointDataModule(synthetic=SyntheticClips(per_speed=2, frames=12), window=5,
                            batch_size=4, val_fraction=0.3, seed=1,
                            corruption=Corruption(drop_prob=0.05))
    dm.setup("fit")
    assert len(dm.clips) == 12
    train, val = dm.dataset("train"), dm.dataset("val")
    # 12 frames in windows of 5: starts 0, 5 and a last one at 7 covering the tail
    assert [s for c, s in train.index if c == 0] == [0, 5, 7]
    item = train[0]
    assert item["points"].shape == (5, 17, 3) and item["gt_global_rotations"].shape == \
        (5, 19, 3, 3)
    assert bool(item["has_gt"]) and bool(item["mask"].all())
    assert torch.equal(item["visible"], torch.isfinite(item["points"]).all(-1))
    again = train[0]  # training: fresh corruption at each access
    assert not torch.equal(torch.nan_to_num(item["points"]), torch.nan_to_num(again["points"]))
    v1, v2 = val[0], val[0]  # validation: fixed
    assert torch.equal(torch.nan_to_num(v1["points"]), torch.nan_to_num(v2["points"]))
    batch = next(iter(dm.val_dataloader()))
    assert batch["points"].shape[1:] == (5, 17, 3)
    twins = {dm.clips[i].group for i in dm.split["val"]}
    assert not twins & {dm.clips[i].group for i in dm.split["train"]}


def test_file_folder_and_padding(tmp_path):
    sk = load_skeleton(dtype=torch.float64)
    pts = paper_sequences(sk, seed=2, frames=7).keypoints[0].numpy() * 1000.0  # mm, Z up
    np.save(tmp_path / "a.npy", pts)
    np.save(tmp_path / "b.npy", pts[:3])
    dm = KeypointDataModule(clips=[ClipSet(str(tmp_path), keypoint_format="h36m17",
                                           units="mm", fps=25.0)],
                            window=4, val_fraction=0.0)
    ds = dm.dataset("all")
    assert [dm.clips[c].name for c, _ in ds.index] == ["a.npy", "a.npy", "b.npy"]
    last = ds[2]  # b.npy: 3 frames padded to 4 with its last frame, masked out
    assert last["mask"].tolist() == [True, True, True, False]
    assert torch.equal(last["points"][3], last["points"][2])
    assert not bool(last["has_gt"])
    np.testing.assert_allclose(ds[0]["clean"][0].numpy(), pts[0] / 1000.0, rtol=1e-6,
                               atol=1e-7)
    assert dm.clips[0].fps == 25.0


@pytest.mark.skipif(not (DATA / "cmu_01_01.bvh").is_file(), reason="shared CMU clip absent")
def test_bvh_clips():
    dm = KeypointDataModule(clips=[ClipSet(str(DATA / "cmu_01_01.bvh"), max_frames=60)],
                            window=30, val_fraction=0.0)
    ds = dm.dataset("all")
    assert len(ds) == 2 and dm.clips[0].fps == pytest.approx(120.0, rel=1e-4)
    p = ds[0]["clean"]
    assert bool(torch.isfinite(p).all())
    # Z up after the frame conversion: the head sits above the pelvis, a person is ~1.7 m
    assert float((p[:, 10, 2] - p[:, 0, 2]).mean()) > 0.4


@pytest.mark.parametrize("kw, needle", [
    ({}, "give clips"),
    ({"clips": [ClipSet("/no/such/dir")]}, "/no/such/dir"),
    ({"clips": [ClipSet(__file__, keypoint_format="nope17")]}, "nope17"),
    ({"synthetic": SyntheticClips(), "window": 1}, "window"),
    ({"synthetic": SyntheticClips(), "val_fraction": 1.5}, "val_fraction"),
])
def test_bad_arguments(kw, needle):
    with pytest.raises(ValueError, match=needle):
        KeypointDataModule(**kw)
