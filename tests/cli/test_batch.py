"""Folder mode of ``kinepose fit`` (kinepose_torch.cli.batch)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.cli.main import main
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.pipeline import output_names


@pytest.fixture(scope="module")
def mm_clip():
    sk = kp.load_skeleton(dtype=torch.float64)
    return (paper_sequences(sk, seed=2, frames=6).keypoints[0] * 1000.0).numpy()


def test_output_names_never_collide(tmp_path):
    from pathlib import Path

    files = [Path(n) for n in ("pose.npy", "pose.csv", "Pose.json", "walk.npy", "pose.npy.csv")]
    names = output_names(files)
    assert names[Path("walk.npy")] == "walk"
    assert names[Path("pose.npy")] == "pose.npy" and names[Path("pose.csv")] == "pose.csv"
    assert len({n.lower() for n in names.values()}) == len(files)


def test_bad_files_do_not_stop_the_batch(mm_clip, tmp_path, capsys, monkeypatch):
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    np.save(src / "a.npy", mm_clip)
    np.save(src / "pose.npy", mm_clip)
    np.savetxt(src / "pose.csv", mm_clip.reshape(len(mm_clip), -1), delimiter=",")
    (src / "broken.npz").write_bytes(b"PK\x03\x04 truncated")
    np.save(src / "metres.npy", mm_clip / 1000.0)  # implausible as mm: an error of its own
    np.save(src / "boom.npy", mm_clip)
    (src / "notes.md").write_text("not a keypoint file")

    import kinepose_torch.io.readers as readers

    real = readers.read_keypoints

    def flaky(path, *a, **k):  # an unexpected (non-ValueError) failure in one file
        if path.name == "boom.npy":
            raise RuntimeError("something deep inside")
        return real(path, *a, **k)

    monkeypatch.setattr(readers, "read_keypoints", flaky)
    code = main(["fit", str(src), "--out", str(out), "--ext", "npz", "--ext", "bvh",
                 "--mode", "frame", "--fps", "30"])
    assert code == 1
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    written = sorted(p.name for p in out.iterdir())
    assert written == ["a.bvh", "a.npz", "a.quality.json", "pose.csv.bvh", "pose.csv.npz",
                       "pose.csv.quality.json", "pose.npy.bvh", "pose.npy.npz",
                       "pose.npy.quality.json", "quality.md"]
    table = (out / "quality.md").read_text()
    assert "| broken.npz |" in table and "error:" in table and "| a.npy | " in table
    for name in ("broken.npz", "metres.npy", "boom.npy"):
        assert f"kinepose fit: {name}: error:" in cap.err
    assert "internal error (RuntimeError: something deep inside)" in cap.err
    assert "pass --units m" in cap.err
    assert cap.out.count("mean link-direction error") == 3  # one quality line per file
    assert "fitted 3/6 files" in cap.out and "failed: boom.npy, broken.npz, metres.npy" in cap.out


def test_folder_warnings_name_the_file_and_outputs_are_not_overwritten(mm_clip, tmp_path,
                                                                         capsys):
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    out.mkdir()
    np.save(src / "cm.npy", mm_clip / 10.0)
    (out / "cm.bvh").write_text("mine")
    argv = ["fit", str(src), "--out", str(out), "--mode", "frame", "--units", "mm"]
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert "cm.npy: error:" in cap.err and "--force" in cap.err
    assert (out / "cm.bvh").read_text() == "mine"
    assert main(argv + ["--force"]) == 0
    cap = capsys.readouterr()
    assert "kinepose fit: cm.npy: warning:" in cap.err and "--units cm" in cap.err


def test_folder_mode_option_errors(mm_clip, tmp_path, capsys):
    src = tmp_path / "in"
    src.mkdir()
    assert main(["fit", str(src), "--out", str(tmp_path / "o")]) == 1  # no keypoint files
    np.save(src / "a.npy", mm_clip)
    assert main(["fit", str(src), "--out", str(tmp_path / "o"), "--out", str(tmp_path / "p")]
                ) == 1
    assert main(["fit", str(src), "--out", str(tmp_path / "x.bvh")]) == 1
    assert main(["fit", str(src), "--out", str(tmp_path / "o"), "--save-skeleton",
                 str(tmp_path / "s.yaml")]) == 1
    err = capsys.readouterr().err
    assert "no keypoint files" in err and "one output folder" in err and "--ext bvh" in err
    assert "Traceback" not in err
