"""The ``kinepose`` command line: demo, fit (file and folder), formats, plot."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.cli.main import main
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.io import read_bvh, read_mot, read_npz


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    sk = kp.load_skeleton(dtype=torch.float64)
    ds = paper_sequences(sk, seed=1, frames=10)
    folder = tmp_path_factory.mktemp("clip")
    path = folder / "clip.npy"
    np.save(path, (ds.keypoints[0] * 1000.0).numpy())  # mm, Z up: h36m17's defaults
    return path


def test_help_and_no_command(capsys):
    assert main([]) == 0
    assert "COMMAND" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    assert "--up-axis" in capsys.readouterr().out


def test_demo_runs(capsys):
    assert main(["demo", "--frames", "6", "--mode", "frame"]) == 0
    out = capsys.readouterr().out
    assert "MPJAS" in out and "frames/s" in out and "extended & bent" in out


@pytest.mark.parametrize("ext", ["bvh", "mot", "npz", "csv"])
def test_fit_writes_each_format(clip, tmp_path, ext, capsys):
    out = tmp_path / f"motion.{ext}"
    assert main(["fit", str(clip), "--out", str(out), "--fps", "30"]) == 0
    assert out.is_file() and out.stat().st_size > 0
    text = capsys.readouterr().out
    assert "link-direction error" in text
    if ext == "bvh":
        assert read_bvh(out).num_frames == 10
    elif ext == "mot":
        header, columns, values = read_mot(out)
        assert columns[0] == "time" and values.shape[0] == 10
        assert out.with_suffix(".osim").is_file()  # the matching OpenSim model
    elif ext == "npz":
        data = read_npz(out)
        assert data["global_rotations"].shape == (10, 19, 3, 3) and data["fps"] == 30.0


def test_fit_refuses_to_overwrite(clip, tmp_path, capsys):
    out = tmp_path / "m.npz"
    out.write_bytes(b"mine")
    assert main(["fit", str(clip), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_bytes() == b"mine"
    assert main(["fit", str(clip), "--out", str(out), "--force"]) == 0
    assert read_npz(out)["positions"].shape == (10, 19, 3)


def test_fit_folder_batch_mode(clip, tmp_path, capsys):
    src = tmp_path / "in"
    src.mkdir()
    for i in range(2):
        (src / f"c{i}.npy").write_bytes(clip.read_bytes())
    out = tmp_path / "out"
    assert main(["fit", str(src), "--out", str(out), "--ext", "mot", "--mode", "frame"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["c0.mot", "c0.osim", "c1.mot", "c1.osim"]


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((4, 5)))
    assert main(["fit", str(bad), "--out", str(tmp_path / "x.bvh")]) == 2
    assert "error" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "missing.npy"), "--out", str(tmp_path / "y.bvh")]) == 2
    assert main(["fit", str(bad), "--out", str(tmp_path / "x.xyz")]) == 2


def test_formats_lists_builtins(capsys):
    assert main(["formats"]) == 0
    out = capsys.readouterr().out
    for name in ("h36m17", "coco17", "mediapipe33", "smpl24"):
        assert name in out
    assert main(["formats", "coco17"]) == 0
    assert "left_hip" in capsys.readouterr().out.lower()


def test_plot_from_npz(clip, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    npz = tmp_path / "m.npz"
    assert main(["fit", str(clip), "--out", str(npz), "--mode", "frame"]) == 0
    assert main(["plot", str(npz), "--out", str(tmp_path / "plots")]) == 0
    printed = capsys.readouterr().out.split()
    pngs = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert pngs == ["angles.png", "loss.png", "pose3d.png"]  # frame_loss is in the npz
    for name in pngs:
        path = tmp_path / "plots" / name
        assert str(path) in printed
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
