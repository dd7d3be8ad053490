"""Tests for kinepose_torch.io.opensim (.mot writer and reader)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.core.rotations import euler_to_rotmat
from kinepose_torch.io.opensim import mot_column_names, read_mot, write_mot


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
    assert cols[0] == "time" and cols[1:] == mot_column_names(skeleton64, True)
    for c in ("hip_r_x", "hip_r_y", "hip_r_z", "knee_r_flexion", "elbow_l_flexion", "spine_x",
              "pelvis_rot_z", "pelvis_tx"):
        assert c in cols
    np.testing.assert_allclose(data[:, 0], np.arange(8) / 50)
    np.testing.assert_allclose(data[:, cols.index("pelvis_ty")], root[:, 1].numpy())
    for i, name in enumerate(skeleton64.param_names[3:]):
        np.testing.assert_allclose(data[:, 7 + i], np.rad2deg(params[:, 3 + i].numpy()),
                                   atol=1e-6, err_msg=name)
    # the root as unwrapped extrinsic xyz angles reproduces the root rotation
    rot = np.deg2rad(data[:, 1:4])
    assert np.abs(np.diff(rot, axis=0)).max() < 1.0
    want = skeleton64.params_to_local_rotations(params)[:, 0]
    np.testing.assert_allclose(euler_to_rotmat(torch.tensor(rot), "xyz").numpy(), want.numpy(),
                               atol=1e-7)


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
