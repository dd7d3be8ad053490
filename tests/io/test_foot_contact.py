"""kinepose_torch.io.foot_contact: a planted stance foot gives the root its path, the foot
stops sliding, heights stay >= 0; and ``kinepose fit --ground`` carries the path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.io.foot_contact import foot_groups, foot_sliding, ground_root_path


def _treadmill(sk, frames=40, speed=1.2, fps=50.0):
    """Root-relative positions: the right foot on the floor sliding backward at ``speed``
    (the pelvis walking forward over it), the left foot lifted."""
    p = sk.rest_params((frames,))
    p[:, sk.param_names.index("KneeL.y")] = 0.8
    p[:, sk.param_names.index("HipL.x")] = -0.4
    pos = sk(p).positions.clone()
    right = [j for j, n in enumerate(sk.joint_names) if n.endswith("R") and any(
        n.startswith(k) for k in ("Ankle", "Subtalar", "Heel", "BigToe", "SmallToe"))]
    t = torch.arange(frames, dtype=pos.dtype)
    pos[:, right, 0] -= speed * t[:, None] / fps
    return pos - pos[:, :1], fps, speed


@pytest.mark.parametrize("chain", ["kinepose19_feet", "kinepose19"])
def test_planted_foot_gives_the_root_its_path(chain):
    sk = load_skeleton(chain, dtype=torch.float64)
    rel, fps, speed = _treadmill(sk)
    c = ground_root_path(rel, sk, fps)
    assert c.stance[:, 0].all() and not c.stance[:, 1].any()  # right in stance, left not
    t = np.arange(rel.shape[0])
    np.testing.assert_allclose(c.root[:, 0].numpy(), speed * t / fps, atol=1e-9)
    np.testing.assert_allclose(c.root[:, 1].numpy(), 0.0, atol=1e-9)
    world = rel + c.root[:, None]
    assert float(world[..., 2].min()) == pytest.approx(0.0, abs=1e-9)  # on the floor
    assert c.sliding_before == pytest.approx(speed / fps, rel=1e-6)
    assert c.sliding_after < 1e-9
    assert foot_sliding(world, foot_groups(sk), c.stance) < 1e-9


def test_errors():
    sk = load_skeleton("kinepose19_feet", dtype=torch.float64)
    with pytest.raises(ValueError, match="positions"):
        ground_root_path(torch.zeros(3, 4), sk, 30.0)
    with pytest.raises(ValueError, match="fps"):
        ground_root_path(torch.zeros(3, sk.num_joints, 3), sk, 0.0)


def test_cli_ground_carries_the_path(tmp_path, capsys):
    from kinepose_torch.cli.main import main
    from kinepose_torch.io.opensim import read_mot
    from kinepose_torch.keypoints.formats import EXTENDED_NAMES

    sk = load_skeleton("kinepose19_feet", dtype=torch.float64)
    rel, fps, speed = _treadmill(sk)
    idx = sk.target_indices(list(EXTENDED_NAMES))
    kp = np.full((rel.shape[0], len(EXTENDED_NAMES), 3), np.nan)
    for j, k in enumerate(idx.tolist()):
        if k >= 0:
            kp[:, k] = rel[:, j].numpy()
    kp[:, EXTENDED_NAMES.index("Spine")] = 0.5 * (kp[:, 0] + kp[:, EXTENDED_NAMES.index(
        "Thorax")])
    kp[:, EXTENDED_NAMES.index("Nose")] = kp[:, EXTENDED_NAMES.index("Head")] + [0.1, 0, -0.1]
    import yaml

    from kinepose_torch.keypoints.formats import KeypointFormat

    fmt = tmp_path / "feet23.yaml"
    fmt.write_text(yaml.safe_dump({"name": "feet23", "keypoints": list(EXTENDED_NAMES),
                                   "default_up_axis": "z", "default_forward_axis": "x"}))
    KeypointFormat(name="feet23", keypoints=tuple(EXTENDED_NAMES))  # valid as a format
    src = tmp_path / "rel.npy"
    np.save(src, kp)
    for name, extra in (("fixed", []), ("ground", ["--ground"])):
        assert main(["fit", str(src), "--format", str(fmt), "--fps", str(fps), "--out",
                     str(tmp_path / f"{name}.mot"), "--out", str(tmp_path / f"{name}.bvh"),
                     *extra]) == 0
    _, cols, fixed = read_mot(tmp_path / "fixed.mot")
    _, _, ground = read_mot(tmp_path / "ground.mot")
    tx = cols.index("pelvis_tx")
    assert np.abs(fixed[:, tx]).max() < 1e-9  # pelvis fixed by default
    walked = ground[-1, tx] - ground[0, tx]
    # the fitted leg cannot stretch with the sliding keypoint foot, so it walks less far
    # than the keypoints; its own stance foot is what is held still
    assert walked > 0.4 * speed * (rel.shape[0] - 1) / fps
    out = capsys.readouterr().out.splitlines()
    assert any("(pelvis fixed:" in line for line in out)  # the --ground fit's summary line
    bvh = (tmp_path / "ground.bvh").read_text().split("MOTION")[1].splitlines()
    first, last = (np.array(r.split()[:3], float) for r in (bvh[3], bvh[-1]))
    assert np.linalg.norm(last - first) > 0.5 * walked  # the BVH root travels too
