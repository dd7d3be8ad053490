"""Pose2Sim and OpenCap files as they are: marker sets detected from a .trc's names, OpenSim's
Y-up ground frame and the time column kept, the feet chain chosen for formats with feet,
scaling from a static trial, the fitted joint centres as a .trc, and ``--temporal``."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.cli.main import main
from kinepose_torch.io.opensim import read_mot
from kinepose_torch.io.opensim_markers import write_trc
from kinepose_torch.io.placement import world_rotation
from kinepose_torch.io.readers import read_keypoints
from kinepose_torch.keypoints.formats import load_keypoint_format

# marker -> (chain joint, offset in metres in our frame added to the joint's position)
JOINT_OF = {"Hip": "Pelvis", "CHip": "Pelvis", "midHip": "Pelvis", "Neck": "Neck",
            "Head": "Head", "Nose": ("Head", (0.09, 0.0, -0.08))}
for s, side in (("R", "R"), ("L", "L")):
    for part in ("Hip", "Knee", "Ankle", "Shoulder", "Elbow", "Wrist"):
        JOINT_OF[f"{s}{part}"] = f"{part}{side}"
    JOINT_OF[f"{s}Heel"], JOINT_OF[f"{s}BigToe"] = f"Heel{side}", f"BigToe{side}"
    JOINT_OF[f"{s}SmallToe"] = f"SmallToe{side}"
MP = {"hip": "Hip", "knee": "Knee", "ankle": "Ankle", "heel": "Heel", "foot_index": "BigToe",
      "shoulder": "Shoulder", "elbow": "Elbow", "wrist": "Wrist"}
FPS = 60.0


def _motion(frames: int = 12, seed: int = 0, leg_scale: float = 1.0):
    """Walking-like motion of the feet chain: (positions (T, J, 3) ours, params, skeleton)."""
    sk = load_skeleton("kinepose19_feet", dtype=torch.float64)
    if leg_scale != 1.0:
        from kinepose_torch import Skeleton
        cfg = sk.config
        legs = {"KneeR", "KneeL", "AnkleR", "AnkleL"}
        import dataclasses
        joints = [dataclasses.replace(j, position=tuple(
            v * (leg_scale if j.name in legs and k == 2 else 1.0)
            for k, v in enumerate(j.position))) for j in cfg.joints]
        sk = Skeleton(dataclasses.replace(cfg, joints=tuple(joints)), dtype=torch.float64)
    t = torch.linspace(0, 1, frames, dtype=torch.float64)
    p = sk.rest_params((frames,))
    for name, amp in (("HipR.x", -0.5), ("HipL.x", 0.3), ("KneeR.y", 0.9), ("KneeL.y", 0.4),
                      ("AnkleR.z", 0.2), ("ShoulderR.y", -1.5), ("ShoulderL.y", 1.5),
                      ("ElbowR.z", 0.6), ("ElbowL.z", -0.6)):
        p[:, sk.param_names.index(name)] = amp * torch.sin(np.pi * t) + (
            amp if "Shoulder" in name else 0.0)
    root = torch.zeros(frames, 3, dtype=torch.float64)
    root[:, 0] = 1.2 * t  # walks 1.2 m along our X (OpenSim X)
    root[:, 2] = 0.95
    return sk(p, root_position=root).positions, p, sk


def _named(pos, sk, names):
    cols = []
    for n in names:
        key = n
        if n.startswith(("right_", "left_")):
            side, part = n.split("_", 1)
            key = ("R" if side == "right" else "L") + MP.get(part, part)
        j = JOINT_OF.get(key)
        if isinstance(j, tuple):
            cols.append(pos[:, sk.index(j[0])] + torch.tensor(j[1], dtype=pos.dtype))
        elif j is not None:
            cols.append(pos[:, sk.index(j)])
        else:  # eyes and hands: near the head / wrist
            near = "Head" if "eye" in n else ("WristR" if n.startswith(("R", "right")) else
                                              "WristL")
            cols.append(pos[:, sk.index(near)] + 0.01)
    return torch.stack(cols, 1)


def _trc(path, fmt_name, frames=12, seed=0, leg_scale=1.0, start=1.0 / FPS):
    pos, p, sk = _motion(frames, seed, leg_scale)
    names = list(load_keypoint_format(fmt_name).keypoints)
    pts = _named(pos, sk, names)
    time = start + np.arange(frames) / FPS
    write_trc(path, pts, names, fps=FPS, time=time)  # ours -> OpenSim ground (Y up)
    return pts @ world_rotation("opensim").T, p, sk, time


@pytest.mark.parametrize("fmt", ["pose2sim_body25b", "pose2sim_halpe26", "pose2sim_coco133",
                                 "pose2sim_blazepose", "pose2sim_body25", "opencap"])
def test_marker_set_detected_from_trc_names(tmp_path, fmt):
    f = tmp_path / "m.trc"
    _trc(f, fmt, frames=3)
    points, meta = read_keypoints(f)
    assert meta["detected_format"] == fmt
    assert meta["up_axis"] == "y" and meta["forward_axis"] == "x"


@pytest.mark.parametrize("fmt", ["pose2sim_body25b", "opencap"])
def test_fit_trc_with_no_flags_keeps_time_and_ground(tmp_path, fmt, capsys):
    src = tmp_path / "walk.trc"
    pts_os, p, sk, time = _trc(src, fmt)
    mot, bvh = tmp_path / "walk.mot", tmp_path / "walk.bvh"
    assert main(["fit", str(src), "--out", str(mot), "--out", str(bvh)]) == 0
    assert bvh.is_file() and mot.with_suffix(".osim").is_file()
    header, cols, data = read_mot(mot)
    np.testing.assert_allclose(data[:, 0], time, atol=1e-6)  # starts at 1/60 s, as the .trc
    assert data[0, 0] == pytest.approx(1.0 / FPS, abs=1e-6)
    # the input's ground frame: the pelvis follows the hips' midpoint along X, Y up
    names = list(load_keypoint_format(fmt).keypoints)
    mid = 0.5 * (pts_os[:, names.index("RHip")] + pts_os[:, names.index("LHip")]).numpy()
    for k, axis in enumerate(("pelvis_tx", "pelvis_ty", "pelvis_tz")):
        np.testing.assert_allclose(data[:, cols.index(axis)], mid[:, k], atol=0.02)
    # knees flex positive (the modern models' sign), feet chain chosen from the format
    knee = data[:, cols.index("knee_angle_r")]
    truth = np.rad2deg(p[:, sk.param_names.index("KneeR.y")].numpy())
    assert np.abs(knee - truth).max() < 4.0 and knee.max() > 40
    assert "ankle_angle_r" in cols and "subtalar_angle_r" in cols


def test_static_trial_scales_the_skeleton(tmp_path, capsys):
    motion, static = tmp_path / "walk.trc", tmp_path / "static.trc"
    _trc(motion, "pose2sim_body25b")
    _trc(static, "pose2sim_body25b", frames=6, leg_scale=1.2)
    for name, extra in (("a", []), ("b", ["--static", str(static)])):
        assert main(["fit", str(motion), "--out", str(tmp_path / f"{name}.mot"),
                     "--save-skeleton", str(tmp_path / f"{name}.yaml"), *extra]) == 0
    from kinepose_torch.core.config import load_skeleton_config

    def shank(path):
        c = load_skeleton_config(path)
        j = {x.name: np.array(x.position) for x in c.joints}
        return float(np.linalg.norm(j["AnkleR"] - j["KneeR"]))

    assert shank(tmp_path / "b.yaml") == pytest.approx(1.2 * shank(tmp_path / "a.yaml"), rel=0.03)
    assert main(["fit", str(motion), "--out", str(tmp_path / "c.mot"), "--static",
                 str(static), "--no-scale"]) == 1
    assert "--static" in capsys.readouterr().err


def test_out_trc_holds_the_joint_centres(tmp_path):
    src = tmp_path / "walk.trc"
    pts_os, _, _, time = _trc(src, "opencap")
    out = tmp_path / "joints.trc"
    assert main(["fit", str(src), "--out", str(out), "--out", str(tmp_path / "j.mot")]) == 0
    pts, meta = read_keypoints(out)
    names = meta["keypoint_names"]
    assert "KneeR" in names and "Pelvis" in names
    np.testing.assert_allclose(meta["time"], time, atol=1e-6)
    fmt = list(load_keypoint_format("opencap").keypoints)
    # the fitted knee centre where the input's knee keypoint was (same ground frame)
    err = np.linalg.norm(pts[:, names.index("KneeR")] - pts_os[:, fmt.index("RKnee")].numpy(),
                         axis=-1)
    assert err.max() < 0.03
    model = (tmp_path / "j.osim").read_text()
    assert '<Marker name="KneeR">' in model  # the model's virtual markers, same names


def test_temporal_option_means_the_api_temporal():
    from kinepose_torch.cli.main import build_parser
    from kinepose_torch.cli.options import file_fit_config

    args = build_parser().parse_args(["fit", "x.trc", "--out", "y.mot", "--temporal", "paper"])
    assert file_fit_config(args).fit.temporal == "paper"
    args = build_parser().parse_args(["fit", "x.trc", "--out", "y.mot"])
    cfg = file_fit_config(args)
    assert cfg.fit.temporal == "adaptive" and cfg.skeleton is None
    assert cfg.convention == "opensim"


def test_marker_set_detected_from_csv_names(tmp_path):
    pts, _, _, time = _trc(tmp_path / "x.trc", "pose2sim_halpe26", frames=4)
    names = list(load_keypoint_format("pose2sim_halpe26").keypoints)
    head = ["time"] + [f"{n}_{a}" for n in names for a in "xyz"]
    rows = [",".join([f"{time[t]:.6f}"] + [f"{v:.6f}" for v in pts[t].reshape(-1).tolist()])
            for t in range(len(time))]
    f = tmp_path / "m.csv"
    f.write_text(",".join(head) + "\n" + "\n".join(rows) + "\n")
    _, meta = read_keypoints(f)
    assert meta["detected_format"] == "pose2sim_halpe26"
    np.testing.assert_allclose(meta["time"], time, atol=1e-6)
