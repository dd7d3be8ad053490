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
    """Paper-chain keypoints: poses beyond the adult ROMs of the CLI's default chain."""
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
    assert main(["fit", str(clip), "--out", str(out)]) == 1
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
    assert sorted(p.name for p in out.iterdir()) == ["c0.mot", "c0.osim", "c0.quality.json",
                                                     "c1.mot", "c1.osim", "c1.quality.json",
                                                     "quality.md"]


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((4, 5)))
    assert main(["fit", str(bad), "--out", str(tmp_path / "x.bvh")]) == 1
    assert "error" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "missing.npy"), "--out", str(tmp_path / "y.bvh")]) == 1
    assert main(["fit", str(bad), "--out", str(tmp_path / "x.xyz")]) == 1


def test_formats_lists_builtins(capsys):
    assert main(["formats"]) == 0
    out = capsys.readouterr().out
    for name in ("h36m17", "coco17", "mediapipe33", "smpl24"):
        assert name in out
    assert main(["formats", "coco17"]) == 0
    assert "left_hip" in capsys.readouterr().out.lower()


@pytest.mark.slow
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


# ---------------------------------------------------------------- issue 10: CLI rough edges
def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def test_one_fit_many_outputs(clip, tmp_path, capsys):
    outs = [tmp_path / f"a.{e}" for e in ("bvh", "mot", "npz", "csv")]
    argv = ["fit", str(clip), "--mode", "frame", "--fps", "25"]
    assert main(argv + [a for o in outs for a in ("--out", str(o))]) == 0
    text = capsys.readouterr().out
    assert text.count("frames ->") == 1  # one fit
    assert all(o.is_file() for o in outs)
    npz = read_npz(outs[2])
    np.testing.assert_allclose(read_bvh(outs[0]).num_frames, npz["params"].shape[0])
    assert read_mot(outs[1])[2].shape[0] == 10 and npz["fps"] == 25.0
    # a folder as the one --out, with --ext repeated
    folder = tmp_path / "o"
    folder.mkdir()
    assert main(argv + ["--out", str(folder), "--ext", "npz", "--ext", "csv"]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["clip.csv", "clip.npz",
                                                        "clip.quality.json"]
    # the same output twice, --ext with a file, the input as output: errors, nothing written
    assert main(argv + ["--out", str(tmp_path / "b.bvh"), "--out", str(tmp_path / "b.bvh")]) == 1
    assert main(argv + ["--out", str(tmp_path / "c.bvh"), "--ext", "npz"]) == 1
    assert main(argv + ["--out", str(clip).replace(".npy", ".npz"), "--force"]) == 0
    src = tmp_path / "src.npz"
    np.savez(src, keypoints=np.load(clip, allow_pickle=False))
    assert main(["fit", str(src), "--out", str(src), "--force"]) == 1
    assert "is the input file" in _err(capsys)
    assert not (tmp_path / "b.bvh").exists() and not (tmp_path / "c.bvh").exists()


def test_negative_axis_values_as_the_docs_write_them(clip, tmp_path, capsys):
    out = tmp_path / "m.npz"
    rot = np.load(clip, allow_pickle=False)[..., [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
    src = tmp_path / "ydown.npy"
    np.save(src, rot)
    assert main(["fit", str(src), "--out", str(out), "--up-axis", "-y", "--forward-axis", "x",
                 "--mode", "frame", "--skeleton", "kinepose19"]) == 0  # the clip's own chain
    assert "warning" not in _err(capsys)


def test_unavailable_device_bad_fps_and_conflicts_are_clear_errors(clip, tmp_path, capsys):
    import torch

    out = str(tmp_path / "m.bvh")
    if not torch.cuda.is_available():
        assert main(["fit", str(clip), "--out", out, "--device", "cuda"]) == 1
        assert "--device cuda: CUDA is not available" in _err(capsys)
    assert main(["fit", str(clip), "--out", out, "--device", "gpu0"]) == 1
    assert "not a torch device" in _err(capsys)
    for bad in ("0", "-5", "nan", "inf", "fast"):
        with pytest.raises(SystemExit) as e:
            main(["fit", str(clip), "--out", out, "--fps", bad])
        assert e.value.code == 2
        assert "--fps: must be a positive number" in _err(capsys)
    conflicts = [(["--patch", "5", "--mode", "frame"], "--patch 5 applies to --mode patch"),
                 (["--warm-start", "--mode", "sequence"], "--warm-start applies"),
                 (["--temporal-fit", "--mode", "frame"], "--temporal-fit"),
                 (["--temporal", "paper", "--mode", "frame"], "--temporal"),
                 (["--lambda", "0.3", "--mode", "frame"], "--lambda 0.3"),
                 (["--no-scale", "--save-skeleton", str(tmp_path / "s.yaml")], "--no-scale"),
                 (["--out-units", "cm"], "--out-units cm applies to .bvh"),
                 (["--up-axis", "z", "--forward-axis", "-z"], "perpendicular")]
    for extra, msg in conflicts:
        o = out if "--out-units" not in extra else str(tmp_path / "m.npz")
        assert main(["fit", str(clip), "--out", o] + extra) == 1, extra
        assert msg in _err(capsys), extra
    assert not (tmp_path / "m.bvh").exists() and not (tmp_path / "m.npz").exists()


def test_version_and_formats_print_only_what_is_set(capsys):
    from kinepose_torch import __version__

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and __version__ in capsys.readouterr().out
    assert main(["formats"]) == 0
    out = capsys.readouterr().out
    assert "None" not in out and "h36m17" in out


def test_fps_from_the_time_column(clip, tmp_path, capsys):
    pts = np.load(clip, allow_pickle=False)
    rows = ["time," + ",".join(f"k{i}_{a}" for i in range(17) for a in "xyz")]
    rows += [f"{t / 30:.6f}," + ",".join(f"{v:.6f}" for v in f.reshape(-1))
             for t, f in enumerate(pts)]
    src = tmp_path / "timed.csv"
    src.write_text("\n".join(rows) + "\n")
    out = tmp_path / "m.npz"
    assert main(["fit", str(src), "--out", str(out), "--mode", "frame"]) == 0
    assert read_npz(out)["fps"] == pytest.approx(30.0, rel=1e-4)
    assert "time column" in capsys.readouterr().out


def test_one_quality_figure_in_fit_and_plot(clip, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from kinepose_torch.eval.metrics import QUALITY_NAME

    npz = tmp_path / "m.npz"
    assert main(["fit", str(clip), "--out", str(npz), "--mode", "frame"]) == 0
    fit_line = capsys.readouterr().out
    figure = fit_line.split(QUALITY_NAME)[1].split(";")[0].strip()
    assert main(["plot", str(npz), "--out", str(tmp_path / "plots")]) == 0
    plot_line = capsys.readouterr().out
    assert f"{QUALITY_NAME} {figure}" in plot_line
    data = read_npz(npz)
    assert f"{np.nanmean(data['link_error_deg']):.2f} deg" == figure


def test_plot_refuses_other_files_clearly(tmp_path, capsys):
    for name, content in (("m.bvh", b"HIERARCHY\n"), ("m.npy", b"\x93NUMPY"),
                          ("m.npz", b"not a zip")):
        (tmp_path / name).write_bytes(content)
        assert main(["plot", str(tmp_path / name), "--out", str(tmp_path / "p")]) == 1
        err = _err(capsys)
        assert "allow_pickle" not in err and "error" in err


def test_save_skeleton_only_after_a_successful_fit(clip, tmp_path, capsys):
    import kinepose_torch as kp

    yaml_path = tmp_path / "subject.yaml"
    bad = tmp_path / "flat.npy"
    np.save(bad, np.zeros((5, 17, 3)))
    assert main(["fit", str(bad), "--out", str(tmp_path / "x.bvh"), "--save-skeleton",
                 str(yaml_path)]) == 1
    _err(capsys)
    assert not yaml_path.exists() and not (tmp_path / "x.bvh").exists()
    assert main(["fit", str(clip), "--out", str(tmp_path / "y.bvh"), "--mode", "frame",
                 "--save-skeleton", str(yaml_path)]) == 0
    assert yaml_path.stat().st_mode & 0o044  # the usual permissions, not mkstemp's 0600
    assert kp.load_skeleton(str(yaml_path)).num_joints == 19
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_unwritable_output_fails_before_the_fit(clip, tmp_path, capsys):
    import os

    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        assert main(["fit", str(clip), "--out", str(locked / "m.bvh")]) == 1
        err = _err(capsys)
        assert "not writable" in err
    finally:
        locked.chmod(0o700)
    assert main(["fit", str(clip), "--out", str(tmp_path / "nodir" / "m.bvh")]) == 1
    assert "does not exist" in _err(capsys)


def test_ctrl_c_and_sigterm_leave_no_traceback_and_no_temp_file(clip, tmp_path, capsys,
                                                                 monkeypatch):
    import os
    import signal

    import kinepose_torch.io.tables as tables
    from kinepose_torch.cli.main import Terminated

    assert issubclass(Terminated, BaseException)
    calls = {"n": 0}
    real = np.savez

    def savez_then(kind):
        def f(fh, **arrays):
            real(fh, **arrays)  # the temp file now holds data
            calls["n"] += 1
            if kind == "int":
                raise KeyboardInterrupt
            os.kill(os.getpid(), signal.SIGTERM)
        return f

    for kind, code, word in (("int", 130, "interrupted"), ("term", 143, "terminated")):
        monkeypatch.setattr(tables.np, "savez", savez_then(kind))
        out = tmp_path / f"{kind}.npz"
        assert main(["fit", str(clip), "--out", str(out), "--mode", "frame"]) == code
        assert word in _err(capsys)
        assert not out.exists()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert calls["n"] == 2
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL or callable(
        signal.getsignal(signal.SIGTERM))


def test_units_checked_against_the_subject(clip, tmp_path, capsys):
    """Issue 11.5: a metres file read as mm (the default) is an error naming --units m;
    explicit --units fits with a warning; the same for the up axis."""
    metres = tmp_path / "metres.npy"
    np.save(metres, np.load(clip, allow_pickle=False) / 1000.0)
    out = tmp_path / "m.npz"
    assert main(["fit", str(metres), "--out", str(out), "--mode", "frame"]) == 1
    err = _err(capsys)
    assert "pass --units m" in err and "implausible" in err and not out.exists()
    assert main(["fit", str(metres), "--out", str(out), "--mode", "frame", "--units", "m",
                 "--skeleton", "kinepose19"]) == 0  # the paper chain made the clip
    assert "warning" not in _err(capsys)
    assert main(["fit", str(metres), "--out", str(tmp_path / "w.npz"), "--mode", "frame",
                 "--units", "cm"]) == 0
    err = _err(capsys)
    assert "metres.npy: warning:" in err and "--units m" in err
    side = tmp_path / "sideways.npy"
    np.save(side, np.load(clip, allow_pickle=False)[..., [2, 1, 0]])  # up along x
    assert main(["fit", str(side), "--out", str(out), "--mode", "frame", "--force"]) == 1
    err = _err(capsys)
    assert "pass --up-axis x" in err or "pass --up-axis -x" in err
    assert "up_axis=" not in err  # CLI spelling, not Python's


def test_min_confidence_bridges_frames_and_reports_them(clip, tmp_path, capsys):
    """Issue 11.4 in the CLI: a (T, K, 4) clip whose 4th column is a confidence; frames 3-4
    below --min-confidence count as missing, are bridged, and the summary line says so."""
    pts = np.load(clip, allow_pickle=False)
    conf = np.ones(pts.shape[:2] + (1,))
    conf[3:5] = 0.2
    src = tmp_path / "scored.npy"
    np.save(src, np.concatenate([pts, conf], -1))
    argv = ["fit", str(src), "--fps", "25", "--out"]
    assert main(argv + [str(tmp_path / "all.npz")]) == 0
    assert "frames bridged (no keypoint" not in capsys.readouterr().out  # 0.2 > 0: observed
    assert main(argv + [str(tmp_path / "cut.npz"), "--min-confidence", "0.5"]) == 0
    assert "2 frames bridged (no keypoint observed)" in capsys.readouterr().out
    cut = read_npz(tmp_path / "cut.npz")
    assert np.isfinite(cut["params"]).all() and cut["params"].shape[0] == pts.shape[0]
    with pytest.raises(SystemExit) as e:  # argparse: usage error, exit code 2
        main(argv + [str(tmp_path / "x.npz"), "--min-confidence", "-1"])
    assert e.value.code == 2
