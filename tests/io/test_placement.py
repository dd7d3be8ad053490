"""Tests for kinepose_torch.io.placement: the tools' world axes and the exported root."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.io.placement import root_trajectory, world_rotation


@pytest.mark.parametrize("up", ["y", "z", "opensim"])
def test_world_rotations_are_proper_and_keep_up_up(up):
    c = world_rotation(up).numpy()
    np.testing.assert_allclose(c @ c.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(c) == pytest.approx(1.0)
    up_out = c @ np.array([0.0, 0.0, 1.0])  # our up
    assert up_out[{"y": 1, "z": 2, "opensim": 1}[up]] == 1.0
    with pytest.raises(ValueError, match="up"):
        world_rotation("x")


def test_root_trajectory_world_and_root_relative():
    pos = torch.zeros(4, 3, 3, dtype=torch.float64)
    pos[:, 1, 2] = -0.9  # a foot 0.9 m under the root
    pos[2, 2, 2] = -1.0  # a lower one in one frame
    root, world = root_trajectory(pos, torch.zeros(4, 3, dtype=torch.float64))
    assert not world and torch.allclose(root, torch.tensor([[0, 0, 1.0]] * 4, dtype=root.dtype))
    still = torch.tensor([[0.0, 0.0, 0.92]] * 4, dtype=torch.float64)  # a lifter's fixed pelvis
    assert torch.allclose(root_trajectory(pos, still)[0], root)
    pel = torch.tensor([[1.0, 0, 1], [float("nan")] * 3, [2, 0, 1], [3, 0, 1]],
                       dtype=torch.float64)
    root, world = root_trajectory(pos, pel)
    assert world and torch.equal(root[[0, 2, 3]], pel[[0, 2, 3]])
    assert torch.isfinite(root).all()
    with pytest.raises(ValueError, match="pelvis"):
        root_trajectory(pos, torch.zeros(3, 3))
