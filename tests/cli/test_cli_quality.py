"""The mistakes users make, through ``kinepose fit``: each ends in a clear error or in a result
with a warning naming the cause; the quality summary, sidecar, folder table and --strict."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.cli.errors import cli_terms
from kinepose_torch.cli.main import main
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.io import read_bvh
from kinepose_torch.keypoints.formats import CANONICAL_NAMES

DATA = Path(os.environ.get("KINEPOSE_SHARED_DATA") or
            Path(__file__).resolve().parents[3] / "shared" / "data")
I = {n: i for i, n in enumerate(CANONICAL_NAMES)}


@pytest.fixture(scope="module")
def mm(tmp_path_factory):
    """A 40-frame clip in mm, Z up (h36m17's defaults)."""
    sk = kp.load_skeleton(dtype=torch.float64)
    data = generate_sequences(sk, ("b",), 1, 40, False, seed=4, noise_std=0.003)
    folder = tmp_path_factory.mktemp("q")
    path = folder / "walk.npy"
    np.save(path, data.keypoints[0].numpy() * 1000.0)
    return path


def _err(capsys) -> str:
    return capsys.readouterr().err


def test_summary_sidecar_and_strict(mm, tmp_path, capsys):
    out = tmp_path / "w.bvh"
    assert main(["fit", str(mm), "--out", str(out), "--out", str(tmp_path / "w.npz"),
                 "--fps", "30"]) == 0
    text = capsys.readouterr().out
    assert "link-direction error: mean" in text and "on a ROM bound:" in text
    assert "jitter: input" in text and "at 30 fps" in text and "repairs:" in text
    side = json.loads((tmp_path / "w.quality.json").read_text())
    assert side["units"] == "mm (format h36m17's default units)" and side["fps"] == 30.0
    assert len(side["quality"]["frame_error_deg"]) == 40
    assert 1.0 < side["quality"]["subject_height_m"] < 2.3
    # another output of the same input replaces its report; another input's is kept
    assert main(["fit", str(mm), "--out", str(tmp_path / "w.csv")]) == 0
    assert json.loads((tmp_path / "w.quality.json").read_text())["outputs"] == \
        [str(tmp_path / "w.csv")]
    other = tmp_path / "other.npy"
    other.write_bytes(mm.read_bytes())
    assert main(["fit", str(other), "--out", str(tmp_path / "w.mot")]) == 1
    assert "is not a quality report of other.npy" in _err(capsys)
    assert not (tmp_path / "w.mot").exists()


def test_outlier_is_rejected_named_and_strict_fails(mm, tmp_path, capsys):
    x = np.load(mm)
    x[20, I["LWrist"]] += [50000.0, 0, 0]  # 50 m off for one frame
    src = tmp_path / "spike.npy"
    np.save(src, x)
    assert main(["fit", str(src), "--out", str(tmp_path / "s.bvh")]) == 0
    cap = capsys.readouterr()
    assert "1 keypoint detection(s) rejected as outliers (LWrist in frame 20)" in cap.err
    assert "1 outlier keypoints rejected" in cap.out
    assert main(["fit", str(src), "--out", str(tmp_path / "s2.bvh"), "--strict"]) == 3
    assert "--strict: " in _err(capsys)
    clean = main(["fit", str(mm), "--out", str(tmp_path / "c.bvh"), "--strict"])
    assert clean in (0, 3)  # a synthetic clip may still sit on a bound; then it says why
    if clean == 3:
        assert "warning:" in _err(capsys)


def test_wrong_layout_is_named(mm, tmp_path, capsys):
    h = np.load(mm)
    nose, head = h[:, I["Nose"]], h[:, I["Head"]]
    lat = 0.15 * (h[:, I["LShoulder"]] - h[:, I["RShoulder"]])
    limbs = [h[:, I[n]] for n in ("LShoulder", "RShoulder", "LElbow", "RElbow", "LWrist",
                                  "RWrist", "LHip", "RHip", "LKnee", "RKnee", "LAnkle",
                                  "RAnkle")]
    src = tmp_path / "coco.npy"
    np.save(src, np.stack([nose, nose + 0.4 * lat, nose - 0.4 * lat, head + lat, head - lat,
                           *limbs], 1))
    assert main(["fit", str(src), "--out", str(tmp_path / "c.bvh")]) == 1
    err = _err(capsys)
    assert "look like 'coco17', not 'h36m17'" in err and "pass --format coco17" in err
    assert not (tmp_path / "c.bvh").exists()
    assert main(["fit", str(src), "--format", "coco17", "--units", "mm", "--up-axis", "z",
                 "--out", str(tmp_path / "c.bvh")]) == 0
    assert main(["fit", str(src), "--format", "coco_17", "--out", str(tmp_path / "d.bvh")]) == 1
    assert "did you mean 'coco17'" in _err(capsys)


def test_units_subject_height_and_normalized(mm, tmp_path, capsys):
    src = tmp_path / "norm.npy"
    np.save(src, np.load(mm) / 1000.0 * 0.37)  # scale-free lifter output
    out = tmp_path / "n.bvh"
    assert main(["fit", str(src), "--units", "normalized", "--out", str(out)]) == 0
    side = json.loads((tmp_path / "n.quality.json").read_text())
    assert "assumed 1.70 m subject" in side["units"]
    assert side["quality"]["subject_height_m"] == pytest.approx(1.70, rel=0.03)
    assert main(["fit", str(src), "--subject-height", "1.9", "--out", str(tmp_path / "h.bvh")]) \
        == 0
    side = json.loads((tmp_path / "h.quality.json").read_text())
    assert side["units"] == "scaled to --subject-height 1.9 m"
    assert side["quality"]["subject_height_m"] == pytest.approx(1.9, rel=0.03)
    # metres read as mm, forced: fitted, with a warning naming the units assumed
    assert main(["fit", str(src), "--units", "mm", "--out", str(tmp_path / "t.bvh")]) == 0
    err = _err(capsys)
    assert "fitted subject is" in err and "taken as mm (--units)" in err


@pytest.mark.skipif(not (DATA / "cmu_01_01.bvh").is_file(), reason="needs ../shared/data")
def test_cmu_bvh_comes_out_in_metres(tmp_path, capsys):
    """Before: the CMU example wrote a 20-25 m subject labelled metres (root offset 14.9)."""
    lines = (DATA / "cmu_01_01.bvh").read_text().splitlines()
    m = next(i for i, s in enumerate(lines) if s.startswith("Frames:"))
    short = tmp_path / "cmu.bvh"
    short.write_text("\n".join(lines[:m] + ["Frames: 60"] + lines[m + 1:m + 62]) + "\n")
    out = tmp_path / "walk.bvh"
    assert main(["fit", str(short), "--out", str(out)]) == 0
    side = json.loads((tmp_path / "walk.quality.json").read_text())
    assert "cmu_bvh's documented scale" in side["units"]
    assert 1.4 < side["quality"]["subject_height_m"] < 2.0
    bvh = read_bvh(out)
    assert 0.6 < float(bvh.offsets[0][1]) < 1.1  # the pelvis stands ~0.85 m above the floor


def test_contradictions_and_cli_terms(mm, tmp_path, capsys):
    o = str(tmp_path / "x.bvh")
    assert main(["fit", str(mm), "--out", o, "--online", "--mode", "patch"]) == 1
    assert "--online" in _err(capsys)
    assert main(["fit", str(mm), "--out", o, "--lag", "2"]) == 1
    assert "--lag 2 applies to --online" in _err(capsys)
    (tmp_path / "d.bvh").mkdir()
    assert main(["fit", str(mm), "--out", str(tmp_path / "d.bvh")]) == 1
    assert "is a folder, not a .bvh file" in _err(capsys)
    assert list((tmp_path / "d.bvh").iterdir()) == []
    assert cli_terms("a.bvh exists; pass overwrite=True to replace it") == \
        "a.bvh exists; pass --force to replace it"
    assert cli_terms("looks like 'mediapipe33': pass keypoint_format='mediapipe33'") == \
        "looks like 'mediapipe33': pass --format mediapipe33"
    p2 = tmp_path / "p2.npy"
    np.save(p2, np.zeros((5, 17, 2)))
    assert main(["fit", str(p2), "--out", o]) == 1
    assert "these are 2D keypoints" in _err(capsys)
    p33 = tmp_path / "p33.npy"
    np.save(p33, np.random.default_rng(0).normal(size=(5, 33, 3)))
    assert main(["fit", str(p33), "--out", o]) == 1
    assert "pass --format mediapipe33" in _err(capsys)


def test_folder_table_and_strict(mm, tmp_path, capsys):
    src = tmp_path / "in"
    src.mkdir()
    np.save(src / "a.npy", np.load(mm))
    x = np.load(mm)
    x[10, I["RWrist"]] += [0, 60000.0, 0]
    np.save(src / "b.npy", x)
    out = tmp_path / "out"
    assert main(["fit", str(src), "--out", str(out), "--strict"]) == 3
    table = (out / "quality.md").read_text()
    assert "| a.npy |" in table and "| b.npy |" in table and "outliers" in table
    assert "quality table" in capsys.readouterr().out


def test_lightning_folder_names_keep_stems_apart(tmp_path):
    pytest.importorskip("lightning")
    from kinepose_torch.lightning.predict import FitFilesModule
    from kinepose_torch.pipeline import FileFitConfig

    files = [str(tmp_path / "pose.csv"), str(tmp_path / "pose.npy"), str(tmp_path / "a.npy")]
    m = FitFilesModule(files, str(tmp_path / "o"), FileFitConfig())
    names = [m.output_for(f).name for f in files]
    assert names == ["pose.csv.bvh", "pose.npy.bvh", "a.bvh"]


def test_left_right_swapped_is_an_error(mm, tmp_path, capsys):
    x = np.load(mm)
    left = [I[n] for n in ("LHip", "LKnee", "LAnkle", "LShoulder", "LElbow", "LWrist")]
    right = [I[n] for n in ("RHip", "RKnee", "RAnkle", "RShoulder", "RElbow", "RWrist")]
    x[:, left + right] = x[:, right + left]
    src = tmp_path / "swapped.npy"
    np.save(src, x)
    assert main(["fit", str(src), "--out", str(tmp_path / "s.bvh")]) == 1
    err = _err(capsys)
    assert "look mirrored (agreement -1.00)" in err and "swapped" in err
    assert main(["fit", str(src), "--out", str(tmp_path / "s.bvh"), "--handedness", "right"]) \
        == 0
