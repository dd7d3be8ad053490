"""Tests for kinepose_torch.io.osim_model: the .osim loads in OpenSim itself, and OpenSim's own
FK of our .mot reproduces our joint positions (skipped where ``opensim`` is not importable)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch

from kinepose_torch.io.opensim import read_mot, write_opensim
from kinepose_torch.io.opensim_coords import opensim_coordinates
from kinepose_torch.io.osim_model import osim_joint_names, write_osim
from kinepose_torch.io.placement import world_rotation
from kinepose_torch.keypoints.scaling import scale_skeleton


@pytest.fixture()
def motion(skeleton64):
    g = torch.Generator().manual_seed(1)
    p = skeleton64.clamp_params(2 * torch.randn(7, skeleton64.num_params, generator=g,
                                                dtype=torch.float64))
    p[:, :3] = torch.linspace(0, 5.0, 7, dtype=torch.float64)[:, None] * torch.tensor(
        [0.3, -0.2, 0.9], dtype=torch.float64)  # the root turns past 180 deg
    root = torch.randn(7, 3, generator=g, dtype=torch.float64)
    return p, root


def _scaled(skeleton64):
    """A subject-scaled chain (longer legs, shorter arms), as the CLI writes it."""
    from kinepose_torch import Skeleton
    from kinepose_torch.keypoints.formats import load_keypoint_format

    fmt = load_keypoint_format("h36m17")
    g = torch.Generator().manual_seed(2)
    p = skeleton64.clamp_params(0.3 * torch.randn(20, skeleton64.num_params, generator=g,
                                                  dtype=torch.float64))
    pos = skeleton64(p).positions.clone()
    legs = [skeleton64.index(n) for n in ("KneeR", "AnkleR", "KneeL", "AnkleL")]
    pos[:, legs, 2] *= 1.15
    idx = skeleton64.target_indices(list(fmt.keypoints))
    kp = torch.zeros(20, fmt.num_keypoints, 3, dtype=torch.float64)
    for j, k in enumerate(idx.tolist()):
        if k >= 0:
            kp[:, k] = pos[:, j]
    cfg, _ = scale_skeleton(skeleton64, kp.numpy(), fmt, units="m")
    return Skeleton(cfg, dtype=torch.float64)


def test_model_structure_without_opensim(tmp_path, skeleton64):
    f = tmp_path / "m.osim"
    write_osim(f, skeleton64, markers={"RKnee": "KneeR"})
    root = ET.parse(f).getroot()
    model = root.find("Model")
    assert root.get("Version") == "40000" and model is not None
    bodies = [b.get("name") for b in model.iter("Body")]
    # one body per chain joint, named after it, and the reference bodies of the lumbar
    # (thorax to pelvis) and arm (humerus to thorax) coordinates
    assert sorted(bodies) == sorted([*skeleton64.joint_names, "lumbar", "arm_r", "arm_l"])
    names = [c.get("name") for c in model.iter("Coordinate")]
    assert names == [c.name for c in opensim_coordinates(skeleton64)]
    ranges = {c.get("name"): [float(v) for v in c.find("range").text.split()]
              for c in model.iter("Coordinate")}
    np.testing.assert_allclose(ranges["knee_angle_r"], [0.0, 2.4])  # ROM, flexion positive
    joints = {j.get("name"): j.tag for j in model.find("JointSet").find("objects")}
    assert joints["ground_Pelvis"] == "CustomJoint" and joints["KneeR_AnkleR"] == "WeldJoint"
    virtual = {"Pelvis_lumbar", "SpineUp_arm_r", "SpineUp_arm_l"}
    assert set(joints) - set(osim_joint_names(skeleton64)) == virtual
    assert [j for j in joints if j not in virtual] == osim_joint_names(skeleton64)
    coupled = {cc.find("dependent_coordinate_name").text:
               cc.find("independent_coordinate_names").text
               for cc in model.iter("CoordinateCouplerConstraint")}
    assert coupled == {f"spine_{s}_{a}": f"lumbar_{a}" for s in ("low", "up")
                       for a in ("extension", "bending", "rotation")}
    with pytest.raises(FileExistsError):
        write_osim(f, skeleton64)
    with pytest.raises(ValueError, match="unknown joint"):
        write_osim(tmp_path / "x.osim", skeleton64, markers={"a": "Nope"})
    assert not (tmp_path / "x.osim").exists()


def _opensim_positions(osim, model_path, mot_path, body_names):
    """Joint (body origin) positions (T, J, 3) from OpenSim's own FK of the .mot."""
    model = osim.Model(str(model_path))
    state = model.initSystem()
    table = osim.TimeSeriesTable(str(mot_path))  # the motion loads in OpenSim
    labels = list(table.getColumnLabels())
    coords = model.getCoordinateSet()
    assert sorted(labels) == sorted(coords.get(i).getName() for i in range(coords.getSize()))
    out = np.zeros((table.getNumRows(), len(body_names), 3))
    for t in range(table.getNumRows()):
        row = table.getRowAtIndex(t)
        for k, lab in enumerate(labels):
            c = coords.get(lab)
            v = row[k]
            c.setValue(state, np.deg2rad(v) if c.getMotionType() == 1 else v, False)
        model.realizePosition(state)
        for j, n in enumerate(body_names):
            out[t, j] = model.getBodySet().get(n).getPositionInGround(state).to_numpy()
    return model, state, out


@pytest.mark.parametrize("scaled", [False, True])
def test_opensim_fk_of_the_mot_reproduces_our_positions(tmp_path, skeleton64, motion, scaled):
    """Also for the chain with feet (ankle, subtalar) in either convention."""
    osim = pytest.importorskip("opensim")
    sk = _scaled(skeleton64) if scaled else skeleton64
    p, root = motion
    mot = tmp_path / "fit.mot"
    model_path = write_opensim(mot, sk, fps=30, params=p, root_positions=root)
    assert model_path == tmp_path / "fit.osim"
    ours = sk(p, root_position=root).positions.numpy() @ world_rotation("opensim").numpy().T
    _, _, theirs = _opensim_positions(osim, model_path, mot, sk.joint_names)
    err = np.abs(theirs - ours).max()
    assert err < 1e-3  # within 1 mm (in practice ~1e-8 m)
    assert err < 1e-6


def test_opensim_coupler_and_ranges(tmp_path, skeleton64, motion):
    osim = pytest.importorskip("opensim")
    p, root = motion
    mot = tmp_path / "fit.mot"
    model_path = write_opensim(mot, skeleton64, fps=30, params=p, root_positions=root)
    model = osim.Model(str(model_path))
    state = model.initSystem()
    cs = model.getCoordinateSet()
    knee = cs.get("knee_angle_r")
    assert knee.getRangeMin() == pytest.approx(0) and knee.getRangeMax() == pytest.approx(2.4)
    assert knee.get_clamped() and not cs.get("pelvis_tx").get_clamped()
    cs.get("lumbar_extension").setValue(state, 0.06, False)
    model.assemble(state)  # the coupler drives the dependent coordinate (half the lumbar)
    assert cs.get("spine_up_extension").getValue(state) == pytest.approx(0.03, abs=1e-6)
    header, cols, data = read_mot(mot)
    assert cols[1:] == [cs.get(i).getName() for i in range(cs.getSize())]
