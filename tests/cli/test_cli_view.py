"""``kinepose report`` / ``kinepose view`` / ``--out X.glb`` / ``--quiet`` from the command
line."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import torch

from kinepose_torch.cli.main import main

pytest.importorskip("pygltflib")


@pytest.fixture(scope="module")
def fitted_npz(tmp_path_factory):
    """A short fitted motion written by `kinepose fit` (synthetic H36M keypoints, metres)."""
    import kinepose_torch as kp
    from kinepose_torch.eval.synthetic import generate_sequences

    d = tmp_path_factory.mktemp("fit")
    sk = kp.load_skeleton(dtype=torch.float64)
    data = generate_sequences(sk, speeds=("a",), per_speed=1, frames=20, extended=False, seed=3)
    kpts = 1000.0 * data.keypoints[0].numpy()  # mm, as h36m17 files are
    np.save(d / "clip.npy", kpts)
    assert main(["fit", str(d / "clip.npy"), "--out", str(d / "clip.npz"), "--out",
                 str(d / "clip.glb"), "--fps", "25", "--quiet"]) == 0
    return d


def test_fit_writes_glb_and_npz_metadata(fitted_npz):
    from kinepose_torch.io.gltf import read_gltf_motion
    from kinepose_torch.io.tables import read_npz

    z = read_npz(fitted_npz / "clip.npz")
    g = read_gltf_motion(fitted_npz / "clip.glb")
    np.testing.assert_allclose(g["positions"], z["positions"], atol=1e-5)
    assert g["fps"] == pytest.approx(25, rel=1e-5)
    meta = z["metadata"]
    assert meta["method"] == "lm" and meta["config"]["fit"]["temporal"] == "adaptive"
    assert meta["summary"]["frames"] == 20


def test_quiet_fit_prints_nothing(fitted_npz, capsys):
    assert main(["fit", str(fitted_npz / "clip.npy"), "--out", str(fitted_npz / "q.bvh"),
                 "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    assert main(["fit", str(fitted_npz / "clip.npy"), "--out", str(fitted_npz / "q.bvh"),
                 "--force"]) == 0
    assert "frames" in capsys.readouterr().out


def test_report_command(fitted_npz, capsys):
    out = fitted_npz / "report.html"
    assert main(["report", str(fitted_npz / "clip.npz"), "--out", str(out)]) == 0
    assert "MB, 20 frames" in capsys.readouterr().out
    text = out.read_text(encoding="utf-8")
    assert "kinepose report: clip" in text and "&quot;temporal&quot;: &quot;adaptive" in text
    assert main(["report", str(fitted_npz / "clip.npz"), "--out", str(out)]) == 1
    assert "--force" in capsys.readouterr().err
    assert main(["report", str(fitted_npz / "clip.npz"), "--out", str(fitted_npz / "r.pdf")]) == 1
    assert "html" in capsys.readouterr().err
    # a glTF input: positions only
    assert main(["report", str(fitted_npz / "clip.glb"), "--out", str(fitted_npz / "g.html"),
                 "--quiet"]) == 0
    assert capsys.readouterr().out == ""


def test_report_of_a_keypoint_file_fits_it(fitted_npz, capsys):
    out = fitted_npz / "kp.html"
    assert main(["report", str(fitted_npz / "clip.npy"), "--out", str(out), "--fps", "25"]) == 0
    data = re.search(r'<script id="kp-data" type="application/json">(.*?)</script>',
                     out.read_text(encoding="utf-8"), re.S).group(1)
    assert json.loads(data)["frames"] == 20


def test_fbx_needs_blender(fitted_npz, capsys, monkeypatch):
    from kinepose_torch.io import blender

    monkeypatch.delenv(blender.BLENDER_PYTHON_ENV, raising=False)
    if blender.blender_python() is not None:
        pytest.skip("bpy is importable here")
    assert main(["fit", str(fitted_npz / "clip.npy"), "--out", str(fitted_npz / "x.fbx")]) == 1
    assert "KINEPOSE_BLENDER_PYTHON" in capsys.readouterr().err
    assert not (fitted_npz / "x.fbx").exists()


@pytest.mark.slow
def test_view_command_serves_the_page(fitted_npz):
    pytest.importorskip("viser")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    proc = subprocess.Popen([sys.executable, "-m", "kinepose_torch", "view",
                             str(fitted_npz / "clip.npz"), str(fitted_npz / "clip.glb"),
                             "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    try:
        deadline = time.monotonic() + 120
        url = None
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            m = re.search(r"kinepose view: (http://127\.0\.0\.1:\d+)\s+\(2 motion", line)
            url = m.group(1) if m else None
        assert url is not None, "no URL line"
        with urllib.request.urlopen(url, timeout=30) as r:
            page = r.read()
        assert r.status == 200 and b"<html" in page.lower()
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_opensim_motion_posed_by_opensim_matches_ours(fitted_npz):
    pytest.importorskip("opensim")
    from kinepose_torch.viz.motion_data import motion_view_from_npz
    from kinepose_torch.viz.opensim_view import motion_view_from_opensim

    mot = fitted_npz / "clip.mot"
    assert main(["fit", str(fitted_npz / "clip.npy"), "--out", str(mot), "--fps", "25",
                 "--quiet"]) == 0
    theirs = motion_view_from_opensim(mot)
    ours = motion_view_from_npz(fitted_npz / "clip.npz")
    assert theirs.fps == pytest.approx(25)
    common = [n for n in ours.joint_names if n in theirs.joint_names]
    assert len(common) == len(ours.joint_names)
    a = ours.positions[:, [ours.joint_names.index(n) for n in common]]
    b = theirs.positions[:, [theirs.joint_names.index(n) for n in common]]
    assert np.abs(a - b).max() < 1e-5  # metres: OpenSim poses our .mot as our FK does
    assert main(["report", str(mot), "--out", str(fitted_npz / "mot.html"), "--quiet"]) == 0
