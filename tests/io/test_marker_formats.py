"""The example marker-to-keypoint mapping (configs/keypoints/markers_lab.yaml): joint centres
as midpoints of marker pairs, a .trc of markers fitted from the CLI; and
kinepose_torch.io.opensim_markers.write_trc read back by our .trc reader."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.cli.main import main
from kinepose_torch.io.opensim_markers import write_trc
from kinepose_torch.io.readers import read_keypoints
from kinepose_torch.io.tables import read_npz
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, load_keypoint_format, to_canonical


def _markers(sk, frames: int = 8, seed: int = 0):
    """Skin markers placed around the chain's joints: pairs symmetric about each joint
    centre (lateral/medial), pelvis and head markers around theirs; metres, our frame."""
    g = torch.Generator().manual_seed(seed)
    p = sk.clamp_params(0.4 * torch.randn(frames, sk.num_params, generator=g,
                                          dtype=torch.float64))
    root = torch.zeros(frames, 3, dtype=torch.float64)
    root[:, 0] = torch.linspace(0, 0.5, frames, dtype=torch.float64)
    root[:, 2] = 0.95
    out = sk(p, root_position=root)
    pos, rot = out.positions, out.global_rotations
    j = {n: sk.index(n) for n in sk.joint_names}
    m: dict[str, torch.Tensor] = {}

    def pair(a: str, b: str, joint: str, axis: torch.Tensor, d: float) -> None:
        m[a], m[b] = pos[:, j[joint]] + d * axis, pos[:, j[joint]] - d * axis

    pel = rot[:, j["Pelvis"]]
    fwd, left = pel[..., 0], pel[..., 1]
    c = pos[:, j["Pelvis"]]
    m["LASI"], m["RASI"] = c + 0.12 * left + 0.07 * fwd, c - 0.12 * left + 0.07 * fwd
    m["LPSI"], m["RPSI"] = c + 0.05 * left - 0.07 * fwd, c - 0.05 * left - 0.07 * fwd
    m["LGTR"] = 2 * pos[:, j["HipL"]] - m["LASI"]  # the hip centre midway ASIS-trochanter
    m["RGTR"] = 2 * pos[:, j["HipR"]] - m["RASI"]
    for s, side in (("L", "L"), ("R", "R")):
        knee_axis = rot[:, j[f"Knee{side}"]][..., 1]  # the knee's flexion axis
        pair(f"{s}KNE", f"{s}KNM", f"Knee{side}", knee_axis * (1 if s == "L" else -1), 0.05)
        pair(f"{s}ANK", f"{s}MED", f"Ankle{side}", knee_axis * (1 if s == "L" else -1), 0.035)
        elbow_axis = rot[:, j[f"Elbow{side}"]][..., 2]
        pair(f"{s}ELB", f"{s}ELM", f"Elbow{side}", elbow_axis, 0.03)
        pair(f"{s}WRA", f"{s}WRB", f"Wrist{side}", elbow_axis, 0.025)
        m[f"{s}SHO"] = pos[:, j[f"Shoulder{side}"]]
    neck_fwd = rot[:, j["Neck"]][..., 1]  # Neck's local y is forward at rest
    pair("CLAV", "C7", "Neck", neck_fwd, 0.07)
    head = rot[:, j["Head"]]
    h = pos[:, j["Head"]]
    m["LFHD"], m["RFHD"] = h + 0.07 * head[..., 0] * -1 + 0.08 * head[..., 1], \
        h + 0.07 * head[..., 0] + 0.08 * head[..., 1]
    m["LBHD"], m["RBHD"] = h - 0.07 * head[..., 0] - 0.08 * head[..., 1], \
        h + 0.07 * head[..., 0] - 0.08 * head[..., 1]
    return m, pos


def test_marker_pairs_give_the_joint_centres(tmp_path, skeleton64):
    fmt = load_keypoint_format("markers_lab")
    m, pos = _markers(skeleton64)
    names = sorted(m)  # any file order: the reader puts them in the format's
    assert set(names) == set(fmt.keypoints)
    f = tmp_path / "trial.trc"
    write_trc(f, torch.stack([m[n] for n in names], 1) * 1000.0, names, fps=100, frame="z",
              units="mm")
    pts, meta = read_keypoints(f, fmt)
    assert meta["fps"] == 100 and meta.get("units") == "mm"
    canon = to_canonical(pts / 1000.0, fmt)
    for kp, joint in (("RKnee", "KneeR"), ("LAnkle", "AnkleL"), ("LElbow", "ElbowL"),
                      ("RWrist", "WristR"), ("RHip", "HipR"), ("Hip", "Pelvis"),
                      ("Thorax", "Neck"), ("LShoulder", "ShoulderL")):
        np.testing.assert_allclose(canon[:, list(CANONICAL_NAMES).index(kp)],
                                   pos[:, skeleton64.index(joint)].numpy(), atol=1e-6,
                                   err_msg=kp)


def test_cli_fits_markers_with_the_mapping(tmp_path, skeleton64, capsys):
    m, _ = _markers(skeleton64, frames=10, seed=1)
    names = list(m)
    f = tmp_path / "trial.trc"
    write_trc(f, torch.stack([m[n] for n in names], 1) * 1000.0, names, fps=100, frame="z",
              units="mm")
    out = tmp_path / "fit.npz"
    assert main(["fit", str(f), "--format", "markers_lab", "--out", str(out),
                 "--mode", "frame"]) == 0
    text = capsys.readouterr().out
    err = float(text.split("link-direction error")[1].split("deg")[0])
    assert err < 3.0
    assert read_npz(out)["positions"].shape == (10, 19, 3)


def test_write_trc_opensim_frame_and_errors(tmp_path):
    pts = np.arange(2 * 2 * 3, dtype=float).reshape(2, 2, 3)
    pts[1, 0] = np.nan
    f = tmp_path / "m.trc"
    write_trc(f, pts, ["a", "b"], fps=50)
    back, meta = read_keypoints(f)
    # OpenSim's ground: x = our x, y = our z (up), z = -our y
    np.testing.assert_allclose(back[0], np.stack([pts[0, :, 0], pts[0, :, 2], -pts[0, :, 1]], -1))
    assert np.isnan(back[1, 0]).all() and meta["keypoint_names"] == ["a", "b"]
    with pytest.raises(ValueError, match="names"):
        write_trc(tmp_path / "x.trc", pts, ["a b", "c"], fps=50)
    with pytest.raises(FileExistsError):
        write_trc(f, pts, ["a", "b"], fps=50)
