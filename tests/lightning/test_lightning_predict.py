"""Fitting a folder at scale: ``kinepose fit DIR --devices 2 --strategy ddp`` (CPU, gloo)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("lightning")

import kinepose_torch as kp  # noqa: E402
from kinepose_torch.cli.main import main  # noqa: E402
from kinepose_torch.eval.synthetic import paper_sequences  # noqa: E402
from kinepose_torch.lightning.predict import ShardSampler, merge_reports  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    ds = paper_sequences(kp.load_skeleton(dtype=torch.float64), seed=3, frames=8)
    src = tmp_path_factory.mktemp("clips")
    for i in range(5):
        np.save(src / f"clip{i}.npy", (ds.keypoints[i] * 1000.0).numpy())
    np.save(src / "broken.npy", np.zeros((4, 5)))  # not (T, K, 3): must fail alone
    return src


def test_shard_sampler_partitions_without_padding():
    for n in (0, 1, 5, 6):
        for world in (1, 2, 3):
            shards = [list(ShardSampler(n, r, world)) for r in range(world)]
            assert sorted(i for s in shards for i in s) == list(range(n))
            assert [len(ShardSampler(n, r, world)) for r in range(world)] == \
                [len(s) for s in shards]
    with pytest.raises(ValueError, match="rank"):
        ShardSampler(3, 2, 2)


@pytest.mark.slow
def test_ddp_two_processes_match_single_process(folder, tmp_path, capsys):
    single, multi = tmp_path / "single", tmp_path / "ddp"
    opts = ["--ext", "npz", "--mode", "frame"]
    assert main(["fit", str(folder), "--out", str(single), *opts]) == 1  # broken.npy fails
    capsys.readouterr()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-m", "kinepose_torch", "fit", str(folder), "--out",
                          str(multi), *opts, "--devices", "2", "--strategy", "ddp",
                          "--accelerator", "cpu"], capture_output=True, text=True,
                         timeout=240, env=env, cwd=tmp_path)
    assert res.returncode == 1, res.stderr[-3000:]
    # the failing file is named with its path; the others were all fitted
    assert f"{folder / 'broken.npy'}" in res.stderr
    assert "fitted 5/6 files" in res.stdout
    names = sorted(p.name for p in multi.glob("*.npz"))
    assert names == sorted(p.name for p in single.glob("*.npz")) == \
        [f"clip{i}.npz" for i in range(5)]
    for name in names:
        a, b = np.load(single / name), np.load(multi / name)
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            if a[k].dtype.kind == "U" and str(a[k]).startswith("{"):  # what ran: same but times
                assert _untimed(json.loads(str(a[k]))) == _untimed(json.loads(str(b[k]))), k
                continue
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{name}: {k}")
    # every input exactly once, split over both ranks; no temporary files left
    report = json.loads((multi / "fit_report.json").read_text())
    files = [rec["input"] for rec in report["files"]]
    assert sorted(files) == sorted(str(p) for p in folder.iterdir())
    assert {rec["rank"] for rec in report["files"]} == {0, 1}
    assert report["missing_ranks"] == [] and report["not_reported"] == []
    assert not list(multi.glob(".*.tmp"))
    merged = merge_reports(multi, 2, files)
    assert merged["ok"] == 5 and [r["input"] for r in merged["failed"]] == \
        [str(folder / "broken.npy")]


def test_distributed_fit_bad_arguments(folder, tmp_path, capsys):
    one = next(folder.glob("clip*.npy"))
    assert main(["fit", str(one), "--out", str(tmp_path / "x"), "--devices", "1"]) == 1
    assert "needs a folder" in capsys.readouterr().err
    assert main(["fit", str(folder), "--out", str(tmp_path / "y"), "--devices", "0"]) == 1
    assert "--devices" in capsys.readouterr().err


def _untimed(meta):
    """The metadata of a fit without its wall-clock times (``fit_s``), which differ per run."""
    if isinstance(meta, dict):
        return {k: _untimed(v) for k, v in meta.items() if k != "fit_s"}
    return meta
