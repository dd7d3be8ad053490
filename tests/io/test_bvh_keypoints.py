"""Tests for kinepose_torch.io.bvh_keypoints: a BVH's joints as keypoints, the format chosen
from its joint names (CMU, Mixamo, Bandai-Namco), and ``kinepose fit motion.bvh``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kinepose_torch.cli.main import main
from kinepose_torch.io.bvh import read_bvh
from kinepose_torch.io.bvh_keypoints import default_format, detect_format
from kinepose_torch.io.readers import read_keypoints
from kinepose_torch.io.tables import read_npz
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, load_keypoint_format, to_canonical

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"

# a standing body, Y up, facing +Z, X to its left, centimetres: (name, parent, position)
_BODY = [("Hips", None, (0, 95, 0)), ("Spine", "Hips", (0, 105, 0)),
         ("Spine1", "Spine", (0, 118, 0)), ("Spine2", "Spine1", (0, 130, 0)),
         ("Neck", "Spine2", (0, 150, 0)), ("Head", "Neck", (0, 160, 1)),
         ("LeftShoulder", "Spine2", (5, 145, 0)), ("LeftArm", "LeftShoulder", (18, 145, 0)),
         ("LeftForeArm", "LeftArm", (18, 118, 0)), ("LeftHand", "LeftForeArm", (18, 92, 0)),
         ("RightShoulder", "Spine2", (-5, 145, 0)), ("RightArm", "RightShoulder", (-18, 145, 0)),
         ("RightForeArm", "RightArm", (-18, 118, 0)), ("RightHand", "RightForeArm", (-18, 92, 0)),
         ("LeftUpLeg", "Hips", (9, 92, 0)), ("LeftLeg", "LeftUpLeg", (9, 50, 1)),
         ("LeftFoot", "LeftLeg", (9, 8, 0)), ("LeftToeBase", "LeftFoot", (9, 1, 12)),
         ("RightUpLeg", "Hips", (-9, 92, 0)), ("RightLeg", "RightUpLeg", (-9, 50, 1)),
         ("RightFoot", "RightLeg", (-9, 8, 0)), ("RightToeBase", "RightFoot", (-9, 1, 12))]
_BANDAI = {"Spine1": "Chest", "Spine2": "Chest2", "LeftShoulder": "Shoulder_L",
           "LeftArm": "UpperArm_L", "LeftForeArm": "LowerArm_L", "LeftHand": "Hand_L",
           "LeftUpLeg": "UpperLeg_L", "LeftLeg": "LowerLeg_L", "LeftFoot": "Foot_L",
           "LeftToeBase": "Toes_L"}
_BANDAI.update({k.replace("Left", "Right"): v.replace("_L", "_R") for k, v in
                list(_BANDAI.items()) if k.startswith("Left")})


def _write(path: Path, body, rng: np.random.Generator, frames: int = 12, prefix: str = "",
           positions_everywhere: bool = False, root_joint: str | None = None) -> None:
    """A BVH of ``body`` with random joint rotations (+-15 deg), a walking root."""
    pos = {n: np.array(p, float) for n, _, p in body}
    parent = {n: q for n, q, _ in body}
    if root_joint:
        pos[root_joint], parent["Hips"], parent[root_joint] = np.zeros(3), root_joint, None
    kids = {n: [k for k in parent if parent[k] == n] for n in parent}
    order: list[str] = []
    lines = ["HIERARCHY"]

    def emit(n: str, depth: int) -> None:
        order.append(n)
        ind = "  " * depth
        off = pos[n] - (pos[parent[n]] if parent[n] else 0)
        lines.append(f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {prefix}{n}")
        lines.extend([f"{ind}{{", f"{ind}  OFFSET {off[0]:.4f} {off[1]:.4f} {off[2]:.4f}"])
        six = depth == 0 or positions_everywhere
        lines.append(f"{ind}  CHANNELS {6 if six else 3} "
                     + ("Xposition Yposition Zposition " if six else "")
                     + "Zrotation Xrotation Yrotation")
        for k in kids[n]:
            emit(k, depth + 1)
        if not kids[n]:
            lines.extend([f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET 0 5 0",
                          f"{ind}  }}"])
        lines.append(f"{ind}}}")

    emit(next(n for n in parent if parent[n] is None), 0)
    rows = []
    for t in range(frames):
        row = []
        for i, n in enumerate(order):
            off = pos[n] - (pos[parent[n]] if parent[n] else 0)
            if i == 0 or positions_everywhere:
                row += list(off + (np.array([0, 0, 3.0 * t]) if i == 0 else 0))
            row += list(rng.uniform(-15, 15, 3))
        rows.append(" ".join(f"{v:.5f}" for v in row))
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.033333"] + rows
    path.write_text("\n".join(lines) + "\n")


def _bandai_body():
    return [(_BANDAI.get(n, n), _BANDAI.get(p, p) if p else None, q) for n, p, q in _BODY]


@pytest.mark.parametrize("kind", ["mixamo", "mixamorig", "bandai"])
def test_format_is_detected_from_joint_names(tmp_path, kind):
    f = tmp_path / f"{kind}.bvh"
    rng = np.random.default_rng(0)
    if kind == "bandai":
        _write(f, _bandai_body(), rng, positions_everywhere=True, root_joint="joint_Root")
    else:
        _write(f, _BODY, rng, prefix="mixamorig:" if kind == "mixamorig" else "")
    want = "bandai" if kind == "bandai" else "mixamo"
    assert default_format(f) == want
    pts, meta = read_keypoints(f)
    assert meta["detected_format"] == want and meta["fps"] == pytest.approx(30.0, rel=1e-4)
    fmt = load_keypoint_format(want)
    pts, meta = read_keypoints(f, fmt)
    assert pts.shape == (12, fmt.num_keypoints, 3)
    # the canonical keypoints are the joints' world positions from the BVH
    mot = read_bvh(f)
    names = [n.split(":")[-1] for n in mot.joint_names]
    world = mot.joint_positions()
    canon = to_canonical(pts, fmt)
    knee = "LowerLeg_R" if kind == "bandai" else "RightLeg"
    np.testing.assert_allclose(canon[:, list(CANONICAL_NAMES).index("RKnee")],
                               world[:, names.index(knee)], atol=1e-9)


def test_cmu_is_detected_and_wins_over_mixamo():
    f = DATA / "cmu_01_01.bvh"
    if not f.is_file():
        pytest.skip(f"{f} not available")
    assert default_format(f) == "cmu_bvh"
    names = read_bvh(f).joint_names
    assert detect_format(names, ("mixamo",)) is None  # CMU has no Spine2
    assert detect_format([n for n in names] + ["Spine2"]) == "cmu_bvh"  # the larger one wins


def test_unknown_bvh_joints_say_pass_format(tmp_path):
    f = tmp_path / "odd.bvh"
    _write(f, [("a" + n, ("a" + p) if p else None, q) for n, p, q in _BODY],
           np.random.default_rng(1))
    with pytest.raises(ValueError, match="--format"):
        default_format(f)
    assert default_format(tmp_path / "x.npy") == "h36m17"


@pytest.mark.parametrize("kind", ["mixamo", "bandai"])
def test_cli_fits_a_bvh(tmp_path, kind, capsys):
    f = tmp_path / f"{kind}.bvh"
    rng = np.random.default_rng(2)
    if kind == "bandai":
        _write(f, _bandai_body(), rng, frames=10, positions_everywhere=True,
               root_joint="joint_Root")
    else:
        _write(f, _BODY, rng, frames=10)
    out = tmp_path / "fit.npz"
    assert main(["fit", str(f), "--out", str(out), "--mode", "frame"]) == 0
    text = capsys.readouterr().out
    err = float(text.split("link-direction error")[1].split("deg")[0])
    assert err < 8.0  # a plausible fit of a different rig (not the chain's own joints)
    data = read_npz(out)
    assert data["positions"].shape == (10, 19, 3) and data["fps"] == pytest.approx(30.0, 1e-4)
    # bones not doubled (Bandai position channels = the translation): a ~1.6 m subject
    height = data["positions"][..., 2].max(-1) - data["positions"][..., 2].min(-1)
    assert 1.2 < float(np.median(height)) < 2.0
