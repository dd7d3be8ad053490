"""Progress on long work (:mod:`kinepose_torch.core.progress`), the first-run message of the
numba kernels (:mod:`kinepose_torch.kernels.first_run`) and ``--quiet`` on a folder fit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.core import progress as prog


def test_bar_counts_and_quiet(capsys):
    bar = prog.progress(range(5), desc="x", enabled=True)
    assert list(bar) == [0, 1, 2, 3, 4]
    assert "x" in capsys.readouterr().err
    with prog.quiet():
        assert prog.is_quiet()
        assert list(prog.progress(range(3), desc="y", enabled=True)) == [0, 1, 2]
        prog.message("hidden")
    assert not prog.is_quiet()
    assert capsys.readouterr().err == ""
    prog.message("shown")
    assert capsys.readouterr().err == "shown\n"


def test_quiet_from_the_environment(monkeypatch):
    monkeypatch.setenv("KINEPOSE_QUIET", "1")
    assert prog.is_quiet()
    monkeypatch.setenv("KINEPOSE_QUIET", "0")
    assert not prog.is_quiet()


def test_first_run_message(monkeypatch, capsys):
    pytest.importorskip("numba")
    from kinepose_torch.kernels import first_run
    from kinepose_torch.kernels.support import KERNEL_MODULES

    missing, total = first_run.uncached_kernels(KERNEL_MODULES)
    assert total > 0 and len(missing) <= total
    monkeypatch.setattr(first_run.os.path, "exists", lambda p: False)  # a fresh environment
    assert first_run.announce_compile(KERNEL_MODULES)
    err = capsys.readouterr().err
    assert "first run" in err and f"{total} of {total} not cached" in err
    with prog.quiet():
        first_run.announce_compile(KERNEL_MODULES)
    assert capsys.readouterr().err == ""


def test_quiet_folder_fit(tmp_path, capsys):
    import kinepose_torch as kp
    from kinepose_torch.cli.main import main
    from kinepose_torch.eval.synthetic import generate_sequences

    sk = kp.load_skeleton(dtype=torch.float64)
    data = generate_sequences(sk, speeds=("a",), per_speed=2, frames=6, extended=False)
    src = tmp_path / "in"
    src.mkdir()
    for i in range(2):
        np.save(src / f"c{i}.npy", 1000.0 * data.keypoints[i].numpy())
    assert main(["fit", str(src), "--out", str(tmp_path / "out"), "--quiet",
                 "--skeleton", "kinepose19"]) == 0  # the chain that made the clips
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "c0.bvh", "c0.quality.json", "c1.bvh", "c1.quality.json", "quality.md"]
    assert main(["fit", str(src), "--out", str(tmp_path / "out2")]) == 0
    assert "fitted 2/2 files" in capsys.readouterr().out
