"""Tests for kinepose_torch.viz.plot: files written are valid images, never clobbered, bad input."""

from __future__ import annotations

import ast
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from kinepose_torch.core.skeleton import load_skeleton
from kinepose_torch.viz import plot

pytest.importorskip("matplotlib")
Image = pytest.importorskip("PIL.Image")

PNG = b"\x89PNG\r\n\x1a\n"
T = 6


@pytest.fixture(scope="module")
def sk():
    return load_skeleton("kinepose19")


@pytest.fixture(scope="module")
def motion(sk):
    """Params (T, P) of a smooth motion inside the ROMs and its positions (T, J, 3)."""
    g = torch.Generator().manual_seed(0)
    phase = torch.rand(sk.num_params, generator=g) * 6
    t = torch.linspace(0, 1, T)[:, None]
    params = sk.clamp_params(sk.rest_params((T,)) + 0.4 * torch.sin(4 * t + phase))
    return params, sk(params).positions


@pytest.fixture
def keypoints(sk, motion, make_keypoints):
    """H36M-17 keypoints of the motion in mm, shifted: (T, 17, 3)."""
    return make_keypoints(sk, motion[0].double(), scale=1000.0) + torch.tensor([300.0, -50, 900])


def _png(path):
    data = path.read_bytes()
    assert data[:8] == PNG
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        return im.size


def _no_temp_files(folder):
    assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []


def test_joint_angles_png(tmp_path, sk, motion):
    params, _ = motion
    out = plot.plot_joint_angles(tmp_path / "angles.png", sk, params, fps=50,
                                 gt_params=params + 0.02)
    w, h = _png(out)
    assert w > 1000 and h > 1000  # 28 panels, 4 columns
    _no_temp_files(tmp_path)


def test_joint_angles_subset_numpy(tmp_path, sk, motion):
    params = motion[0].numpy()
    out = plot.plot_joint_angles(tmp_path / "a.png", sk, params, joints=["KneeR", 7], ncols=2)
    w, h = _png(out)
    assert 400 < h < 600  # KneeR.y + spine.x/y/z: 2 rows of 2 panels (all 28: 7 rows)


def test_joint_angles_bad_input(tmp_path, sk, motion):
    params = motion[0]
    with pytest.raises(ValueError, match="params"):
        plot.plot_joint_angles(tmp_path / "a.png", sk, params[:, :-1])
    with pytest.raises(ValueError, match="gt_params"):
        plot.plot_joint_angles(tmp_path / "a.png", sk, params, gt_params=params[:-1])
    with pytest.raises(ValueError, match="unknown joint"):
        plot.plot_joint_angles(tmp_path / "a.png", sk, params, joints=["Tail"])
    with pytest.raises(ValueError, match="no DOF"):
        plot.plot_joint_angles(tmp_path / "a.png", sk, params, joints=["WristL"])
    with pytest.raises(ValueError, match="fps"):
        plot.plot_joint_angles(tmp_path / "a.png", sk, params, fps=0)
    with pytest.raises(ValueError, match="must end with"):
        plot.plot_joint_angles(tmp_path / "a.txt", sk, params)
    with pytest.raises(ValueError, match="does not exist"):
        plot.plot_joint_angles(tmp_path / "nope" / "a.png", sk, params)
    assert list(tmp_path.iterdir()) == []


def test_frame_loss_png_with_nan(tmp_path):
    loss = torch.tensor([0.01, 0.02, float("nan"), 0.015, 0.03])
    _png(plot.plot_frame_loss(tmp_path / "loss.png", loss, fps=25, logy=True))
    with pytest.raises(ValueError, match="frame_loss"):
        plot.plot_frame_loss(tmp_path / "l2.png", torch.zeros(3, 2))
    with pytest.raises(ValueError, match="frame_loss"):
        plot.plot_frame_loss(tmp_path / "l3.png", torch.zeros(0))


def test_pose_3d_png(tmp_path, sk, motion, keypoints):
    _, pos = motion
    _png(plot.plot_pose_3d(tmp_path / "pose.png", sk, pos, keypoints, frames=[0, T - 1], fps=50))
    _png(plot.plot_pose_3d(tmp_path / "bare.png", sk, pos.numpy()))  # no keypoints


def test_pose_3d_bad_input(tmp_path, sk, motion, keypoints):
    _, pos = motion
    with pytest.raises(ValueError, match="positions"):
        plot.plot_pose_3d(tmp_path / "p.png", sk, pos[..., :2])
    with pytest.raises(ValueError, match="keypoints"):
        plot.plot_pose_3d(tmp_path / "p.png", sk, pos, keypoints[:-1])
    with pytest.raises(ValueError, match="targets"):
        plot.plot_pose_3d(tmp_path / "p.png", sk, pos, keypoints, targets=torch.zeros(3))
    with pytest.raises(ValueError, match="targets"):
        plot.plot_pose_3d(tmp_path / "p.png", sk, pos, keypoints,
                          targets=torch.full((sk.num_joints,), 17))
    with pytest.raises(ValueError, match="frames"):
        plot.plot_pose_3d(tmp_path / "p.png", sk, pos, frames=[T])
    assert list(tmp_path.iterdir()) == []


def test_align_keypoints_recovers_positions(sk, motion, keypoints, h36m_names):
    _, pos = motion
    targets = sk.target_indices(list(h36m_names))
    kp = keypoints.clone()
    kp[2, 0] = float("nan")  # root keypoint missing in one frame: mean offset used there
    out = plot.align_keypoints(sk, pos, kp, targets)
    has = targets >= 0
    err = np.abs(out[:, targets[has]] - pos[:, has].double().numpy())
    assert np.nanmax(err) < 1e-3  # scale 1000 mm -> m and the shift undone
    assert np.isnan(out[2, 0]).all() and np.isfinite(out[2, 1:]).all()
    # default targets come from the skeleton's keypoint format (h36m17)
    np.testing.assert_allclose(plot.align_keypoints(sk, pos, keypoints),
                               plot.align_keypoints(sk, pos, keypoints, targets))


def test_align_keypoints_without_targets(sk, motion):
    _, pos = motion
    kp = torch.randn(T, 5, 3, generator=torch.Generator().manual_seed(1)) * 40
    out = plot.align_keypoints(sk, pos, kp)  # K=5 fits no format: RMS-spread fallback
    c = pos.double().numpy().mean(1)
    np.testing.assert_allclose(out.mean(1), c, atol=1e-6)
    rms = lambda x, m: np.sqrt(((x - m[:, None]) ** 2).sum(-1).mean())  # noqa: E731
    np.testing.assert_allclose(rms(out, c), rms(pos.double().numpy(), c), rtol=1e-6)


def test_animate_gif(tmp_path, sk, motion, keypoints):
    _, pos = motion
    out = plot.animate(tmp_path / "anim.gif", sk, pos, keypoints, fps=10, size=2.5, dpi=50)
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    with Image.open(out) as im:
        assert im.n_frames == T
    _no_temp_files(tmp_path)
    with pytest.raises(ValueError, match="step"):
        plot.animate(tmp_path / "b.gif", sk, pos, step=0)
    with pytest.raises(ValueError, match="must end with"):
        plot.animate(tmp_path / "b.avi", sk, pos)


def test_animate_mp4_without_ffmpeg(tmp_path, sk, motion, monkeypatch):
    from matplotlib import animation

    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    with pytest.raises(RuntimeError, match="ffmpeg"):
        plot.animate(tmp_path / "anim.mp4", sk, motion[1])
    assert list(tmp_path.iterdir()) == []


def test_overwrite_protection(tmp_path, sk, motion):
    params, pos = motion
    loss = torch.rand(T)
    calls = [
        lambda p, **k: plot.plot_joint_angles(p, sk, params, joints=["KneeL"], **k),
        lambda p, **k: plot.plot_frame_loss(p, loss, **k),
        lambda p, **k: plot.plot_pose_3d(p, sk, pos, frames=[0], **k),
    ]
    for i, call in enumerate(calls):
        p = tmp_path / f"x{i}.png"
        p.write_bytes(b"keep me")
        with pytest.raises(FileExistsError, match=f"x{i}.png"):
            call(p)
        assert p.read_bytes() == b"keep me"
        call(p, overwrite=True)
        _png(p)
    g = tmp_path / "x.gif"
    g.write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="x.gif"):
        plot.animate(g, sk, pos)
    assert g.read_bytes() == b"keep me"
    _no_temp_files(tmp_path)


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    def broken(self, fname, **kw):
        with open(fname, "wb") as f:
            f.write(PNG + b"half")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    target = tmp_path / "loss.png"
    with pytest.raises(OSError, match="disk full"):
        plot.plot_frame_loss(target, torch.rand(T))
    assert list(tmp_path.iterdir()) == []
    target.write_bytes(b"old")  # an existing file survives a failed overwrite
    with pytest.raises(OSError, match="disk full"):
        plot.plot_frame_loss(target, torch.rand(T), overwrite=True)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["loss.png"]


def test_from_result_and_plot_all(tmp_path, sk, motion, keypoints):
    params, pos = motion
    res = SimpleNamespace(params=params[None].repeat(2, 1, 1), positions=pos[None].repeat(2, 1,
                          1, 1), angles=sk.params_to_angles(params)[None].repeat(2, 1, 1, 1),
                          frame_loss=torch.rand(2, T), skeleton=sk)
    with pytest.raises(ValueError, match="index"):
        plot.from_result(res)
    with pytest.raises(ValueError, match="positions"):
        plot.from_result(SimpleNamespace(params=params, skeleton=sk))
    d = plot.from_result(res, index=1)
    assert d.params.shape == (T, sk.num_params) and d.positions.shape == (T, sk.num_joints, 3)
    assert d.angles.shape == (T, sk.num_joints, 3) and d.frame_loss.shape == (T,)
    batch_kp = keypoints[None].repeat(2, 1, 1, 1)  # batched keypoints indexed like the result
    out = plot.plot_all(tmp_path, res, batch_kp, index=1, fps=50, prefix="s_", joints=["KneeR"],
                        max_frames=2)
    assert [p.name for p in out] == ["s_angles.png", "s_loss.png", "s_pose3d.png",
                                     "s_animation.gif"]
    for p in out[:3]:
        _png(p)
    with Image.open(out[3]) as im:
        assert im.n_frames == 2  # every 3rd of the 6 frames
    (tmp_path / "t_pose3d.png").write_bytes(b"old")
    with pytest.raises(FileExistsError, match="t_pose3d"):  # checked before anything is written
        plot.plot_all(tmp_path, res, index=0, prefix="t_")
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("t_")) == [
        "t_pose3d.png"]
    with pytest.raises(ValueError, match="max_frames"):
        plot.plot_all(tmp_path, res, index=0, max_frames=0, prefix="u_")
    with pytest.raises(ValueError, match="animation"):
        plot.plot_all(tmp_path, res, index=0, animation="avi", prefix="u_")


def test_missing_matplotlib_message(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r"kinepose_torch\[plot\]"):
        plot.plot_frame_loss(tmp_path / "l.png", torch.rand(T))
    assert list(tmp_path.iterdir()) == []


def test_module_imports_no_matplotlib_at_top_level():
    """``import kinepose_torch.viz.plot`` itself stays light (tests/test_import.py covers the
    package): matplotlib appears only in imports inside functions."""
    tree = ast.parse(Path(plot.__file__).read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in top if isinstance(n, ast.ImportFrom)]
    assert "numpy" in names and not [m for m in names if m.split(".")[0] == "matplotlib"]
    inner = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
             and n.module.startswith("matplotlib")]
    assert inner  # the lazy imports exist
