"""Tests for kinepose_torch.io.opensim (.mot writer and reader)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.core.rotations import euler_to_rotmat
from kinepose_torch.io.opensim import mot_column_names, read_mot, write_mot
from kinepose_torch.io.placement import world_rotation


@pytest.fixture()
def params(skeleton64):
    g = torch.Generator().manual_seed(0)
    p = skeleton64.clamp_params(torch.randn(8, skeleton64.num_params, generator=g,
                                            dtype=torch.float64))
    p[:, :3] = torch.linspace(0, 5.0, 8, dtype=torch.float64)[:, None] * torch.tensor(
        [0.0, 0.0, 1.0], dtype=torch.float64)  # root spins about z past +-180 deg
    return p


def test_mot_header_and_columns_parse(tmp_path, skeleton64, params):
    f = tmp_path / "walk.mot"
    root = torch.arange(24, dtype=torch.float64).reshape(8, 3)
    write_mot(f, skeleton64, fps=50, params=params, root_positions=root)
    header, cols, data = read_mot(f)
    assert header["inDegrees"] == "yes" and header["name"] == "walk"
    assert int(header["nRows"]) == 8 and int(header["nColumns"]) == len(cols) == data.shape[1]
    assert cols[0] == "time" and cols[1:] == mot_column_names(skeleton64)
    for c in ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty",
              "pelvis_tz", "hip_flexion_r", "hip_adduction_l", "knee_angle_r", "knee_angle_l",
              "elbow_flex_l", "arm_rot_r", "lumbar_extension", "spine_low_extension",
              "spine_up_extension", "neck_y"):
        assert c in cols
    np.testing.assert_allclose(data[:, 0], np.arange(8) / 50)
    # translations in OpenSim's ground frame (Y up, X forward, Z right), metres
    np.testing.assert_allclose(data[:, cols.index("pelvis_ty")], root[:, 2].numpy())
    np.testing.assert_allclose(data[:, cols.index("pelvis_tz")], -root[:, 1].numpy())
    # knee flexion is positive, as in the modern full-body models and our own angle
    knee = skeleton64.param_names.index("KneeR.y")
    np.testing.assert_allclose(data[:, cols.index("knee_angle_r")],
                               np.rad2deg(params[:, knee].numpy()), atol=1e-6)
    # the shared spine DOFs: each spine joint turns half of the lumbar rotation
    for joint in ("spine_low", "spine_up"):
        np.testing.assert_allclose(data[:, cols.index(f"{joint}_extension")],
                                   0.5 * data[:, cols.index("lumbar_extension")])
    # the root as unwrapped body-fixed Z-X-Y angles in the ground frame reproduces its rotation
    rot = np.deg2rad(data[:, 1:4])
    assert np.abs(np.diff(rot, axis=0)).max() < 1.0
    c = world_rotation("opensim")
    want = c @ skeleton64.params_to_local_rotations(params)[:, 0] @ c.T
    np.testing.assert_allclose(euler_to_rotmat(torch.tensor(rot), "ZXY").numpy(), want.numpy(),
                               atol=1e-7)


@pytest.mark.parametrize("param,sign,column,moves,direction", [
    ("HipR.x", -1, "hip_flexion_r", "KneeR", (1, 0, 0)),       # flexion: knee forward
    ("HipL.x", -1, "hip_flexion_l", "KneeL", (1, 0, 0)),
    ("HipR.z", 1, "hip_adduction_r", "KneeR", (0, 1, 0)),      # adduction: knee medial
    ("HipL.z", -1, "hip_adduction_l", "KneeL", (0, -1, 0)),
    ("KneeR.y", 1, "knee_angle_r", "AnkleR", (-1, 0, 0)),      # flexion: ankle backward
    ("ShoulderR.x", -1, "arm_flex_r", "ElbowR", (1, 0, 0)),    # flexion: elbow forward
    ("ShoulderL.z", -1, "arm_add_l", "ElbowL", (0, -1, 0)),     # adduction: elbow medial
])
def test_gait_model_signs(tmp_path, skeleton64, param, sign, column, moves, direction):
    """A small anatomical motion (flexion, adduction) gives the gait models' sign."""
    p = skeleton64.rest_params((2,))
    k = skeleton64.param_names.index(param)
    p[1, k] = p[0, k] + sign * 0.1  # our angle moved so that the joint moves as named
    pos = skeleton64(p).positions
    step = pos[1, skeleton64.index(moves)] - pos[0, skeleton64.index(moves)]
    assert float(step @ torch.tensor(direction, dtype=step.dtype)) > 0.5 * float(step.norm())
    f = tmp_path / "s.mot"
    write_mot(f, skeleton64, fps=10, params=p)
    _, cols, data = read_mot(f)
    change = data[1, cols.index(column)] - data[0, cols.index(column)]
    # + = flexion / adduction (knee flexion too: the modern models' convention)
    assert np.sign(change) == 1
    assert abs(change) == pytest.approx(np.rad2deg(0.1), rel=1e-3)
    write_mot(tmp_path / "g.mot", skeleton64, fps=10, params=p, convention="gait2392")
    _, cols, data = read_mot(tmp_path / "g.mot")
    legacy = data[1, cols.index(column)] - data[0, cols.index(column)]
    # gait2392: knee flexion is negative (knee_angle: + = extension), the rest the same
    assert legacy == pytest.approx(-change if column.startswith("knee") else change)


def test_mot_default_root_stands_on_the_floor(tmp_path, skeleton64, params):
    f = tmp_path / "r.mot"
    write_mot(f, skeleton64, fps=10, params=params)
    _, cols, data = read_mot(f)
    rel = skeleton64(params).positions
    rel = rel - rel[:, :1]
    np.testing.assert_allclose(data[:, cols.index("pelvis_ty")], -float(rel[..., 2].min()))
    np.testing.assert_allclose(data[:, [cols.index("pelvis_tx"), cols.index("pelvis_tz")]], 0.0)


def test_mot_options_and_errors(tmp_path, skeleton64, params):
    f = tmp_path / "a.mot"
    cols = [f"c{i}" for i in range(len(mot_column_names(skeleton64)))]
    write_mot(f, skeleton64, fps=10, params=params, column_names=cols)
    assert read_mot(f)[1][1:] == cols
    with pytest.raises(FileExistsError):
        write_mot(f, skeleton64, fps=10, params=params)
    with pytest.raises(ValueError, match="column_names"):
        write_mot(tmp_path / "b.mot", skeleton64, fps=10, params=params, column_names=["a"])
    bad = tmp_path / "bad.mot"
    bad.write_text("x\nnRows=2\nendheader\ntime\ta\n0\t1\n")
    with pytest.raises(ValueError, match="nRows"):
        read_mot(bad)
    bad.write_text("x\nendheader\ntime\ta\n0\tq\n")
    with pytest.raises(ValueError, match="line 4"):
        read_mot(bad)
