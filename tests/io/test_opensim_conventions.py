"""The .mot in the modern OpenSim conventions: our own .osim reproduces our FK (feet chain,
both conventions), the sign of each named coordinate, and, on OpenCap's LaiUhlrich2022 model
through OpenSim's own FK, knees that bend the right way (skipped without ``opensim`` or the
shared data)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.io.opensim import read_mot, write_mot, write_opensim
from kinepose_torch.io.opensim_coords import opensim_coordinates
from kinepose_torch.io.placement import world_rotation

SHARED = Path(os.environ.get("KINEPOSE_SHARED", Path(__file__).resolve().parents[3] / "shared"))
LAI = SHARED / "data" / "opensim" / "LaiUhlrich2022.osim"


@pytest.fixture(scope="module")
def feet():
    return load_skeleton("kinepose19_feet", dtype=torch.float64)


def _pose(sk, **angles):
    p = sk.rest_params((2,))
    for name, value in angles.items():
        p[1, sk.param_names.index(name)] = value
    return p


def _columns(tmp_path, sk, p, convention="opensim"):
    f = tmp_path / f"{convention}.mot"
    write_mot(f, sk, fps=10, params=p, convention=convention, overwrite=True)
    _, cols, data = read_mot(f)
    return {c: data[:, i] for i, c in enumerate(cols)}


@pytest.mark.parametrize("param,value,column,sign", [
    ("AnkleR.z", 0.3, "ankle_angle_r", 1),      # toes up: dorsiflexion positive
    ("AnkleL.z", 0.3, "ankle_angle_l", 1),
    ("SubtalarR.z", 0.3, "subtalar_angle_r", 1),  # sole medial: inversion positive
    ("KneeR.y", 0.5, "knee_angle_r", 1),          # flexion positive
    ("ElbowL.z", -0.5, "elbow_flex_l", 1),
])
def test_hinge_columns_signed_as_the_models(tmp_path, feet, param, value, column, sign):
    cols = _columns(tmp_path, feet, _pose(feet, **{param: value}))
    assert cols[column][1] - cols[column][0] == pytest.approx(sign * np.rad2deg(abs(value)))
    legacy = _columns(tmp_path, feet, _pose(feet, **{param: value}), "gait2392")[column]
    flip = -1 if column.startswith("knee") else 1
    assert legacy[1] == pytest.approx(flip * cols[column][1])


def test_foot_moves_as_its_coordinates_say(feet):
    """Dorsiflexion lifts the toes; inversion lifts the big toe against the small toe."""
    for side in "RL":
        pos = feet(_pose(feet, **{f"Ankle{side}.z": 0.3})).positions
        assert float(pos[1, feet.index(f"BigToe{side}"), 2] - pos[0, feet.index(f"BigToe{side}"),
                                                                  2]) > 0.03
        pos = feet(_pose(feet, **{f"Subtalar{side}.z": 0.3})).positions
        big, small = feet.index(f"BigToe{side}"), feet.index(f"SmallToe{side}")
        assert float((pos[1, big, 2] - pos[1, small, 2]) - (pos[0, big, 2] - pos[0, small, 2])) > 0


def test_arm_rot_reads_the_rest_pose_as_rotated(tmp_path, feet):
    """The chain's rest arm (elbow hinge about the anterior axis) is a humerus turned 90 deg
    about its long axis from the anatomical neutral; 0 at the neutral, elbow forward."""
    cols = _columns(tmp_path, feet, feet.rest_params((2,)))
    assert abs(cols["arm_rot_r"][0]) == pytest.approx(90.0, abs=1e-6)
    assert cols["arm_rot_r"][0] == pytest.approx(cols["arm_rot_l"][0])
    assert cols["arm_flex_r"][0] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("convention", ["opensim", "gait2392"])
def test_feet_chain_osim_fk_reproduces_ours(tmp_path, feet, convention):
    osim = pytest.importorskip("opensim")
    g = torch.Generator().manual_seed(3)
    p = feet.clamp_params(torch.randn(5, feet.num_params, generator=g, dtype=torch.float64))
    root = torch.randn(5, 3, generator=g, dtype=torch.float64)
    mot = tmp_path / "f.mot"
    model_path = write_opensim(mot, feet, fps=30, params=p, root_positions=root,
                               convention=convention)
    ours = feet(p, root_position=root).positions.numpy() @ world_rotation("opensim").numpy().T
    model = osim.Model(str(model_path))
    state = model.initSystem()
    _, cols, data = read_mot(mot)
    cs = model.getCoordinateSet()
    assert sorted(cols[1:]) == sorted(c.name for c in opensim_coordinates(feet, convention))
    for t in range(len(data)):
        for k, lab in enumerate(cols[1:], 1):
            c = cs.get(lab)
            c.setValue(state, np.deg2rad(data[t, k]) if c.getMotionType() == 1 else data[t, k],
                       False)
        model.realizePosition(state)
        for j, n in enumerate(feet.joint_names):
            got = model.getBodySet().get(n).getPositionInGround(state).to_numpy()
            np.testing.assert_allclose(got, ours[t, j], atol=1e-6)


@pytest.mark.skipif(not LAI.is_file(), reason="shared OpenSim data absent")
def test_knees_bend_the_right_way_on_laiuhlrich(tmp_path, feet):
    """Our .mot played on OpenCap's model (OpenSim's FK): the knee flexes by our angle."""
    osim = pytest.importorskip("opensim")
    osim.Logger.setLevelString("error")
    p = _pose(feet, **{"KneeR.y": 1.0, "KneeL.y": 0.5, "HipR.x": -0.6})
    mot = tmp_path / "k.mot"
    write_mot(mot, feet, fps=10, params=p)
    _, cols, data = read_mot(mot)
    model = osim.Model(str(LAI))
    state = model.initSystem()
    cs = model.getCoordinateSet()
    shared = [c for c in cols[1:] if cs.contains(c)]
    assert {"knee_angle_r", "hip_flexion_r", "ankle_angle_r", "pelvis_tilt"} <= set(shared)

    def knee_flexion(row, side):
        for c in shared:
            co = cs.get(c)
            v = data[row, cols.index(c)]
            co.setValue(state, np.deg2rad(v) if co.getMotionType() == 1 else v, False)
        model.realizePosition(state)
        b = model.getBodySet()
        hip, knee, ankle = (b.get(f"{n}_{side}").getPositionInGround(state).to_numpy()
                            for n in ("femur", "tibia", "talus"))
        thigh, shank = knee - hip, ankle - knee
        cross = np.cross(thigh, shank)[2]  # about ground Z (to the right)
        return np.degrees(np.arctan2(-cross, thigh @ shank)), knee, ankle

    straight, _, _ = knee_flexion(0, "r")
    bent, knee, ankle = knee_flexion(1, "r")
    assert bent - straight == pytest.approx(np.degrees(1.0), abs=4.0)  # flexion, not hyper-ext.
    assert ankle[0] < knee[0]  # the foot swings backward
    bent_l, _, _ = knee_flexion(1, "l")
    assert bent_l - knee_flexion(0, "l")[0] == pytest.approx(np.degrees(0.5), abs=4.0)


def test_opensim_ik_takes_our_trc_with_our_osim(tmp_path, monkeypatch):
    """``--out joints.trc`` + the ``.osim`` beside the ``.mot``: OpenSim's own IK tool runs
    on them and lands on our coordinates."""
    osim = pytest.importorskip("opensim")
    monkeypatch.chdir(tmp_path)  # the tool writes _ik_marker_errors.sto into the cwd
    osim.Logger.setLevelString("error")
    from kinepose_torch.io.opensim_markers import write_trc

    sk = load_skeleton("kinepose19_feet", dtype=torch.float64)
    p = _pose(sk, **{"KneeR.y": 0.9, "HipR.x": -0.5, "AnkleR.z": 0.2})
    root = torch.tensor([[0.0, 0.0, 0.95], [0.1, 0.0, 0.95]], dtype=torch.float64)
    mot = tmp_path / "m.mot"
    model_path = write_opensim(mot, sk, fps=10, params=p, root_positions=root,
                               markers={n: n for n in sk.joint_names})
    trc = tmp_path / "m.trc"
    write_trc(trc, sk(p, root_position=root).positions, sk.joint_names, fps=10)
    model = osim.Model(str(model_path))  # kept alive while the tool runs
    model.initSystem()
    ik = osim.InverseKinematicsTool()
    ik.setModel(model)
    ik.setMarkerDataFileName(str(trc))
    ik.setStartTime(0.0)
    ik.setEndTime(0.1)
    ik.setOutputMotionFileName(str(tmp_path / "ik.mot"))
    assert ik.run()
    _, cols, ours = read_mot(mot)
    _, ik_cols, theirs = read_mot(tmp_path / "ik.mot")
    for c, tol in (("knee_angle_r", 3.0), ("hip_flexion_r", 3.0), ("ankle_angle_r", 3.0),
                   ("pelvis_tx", 0.01)):  # degrees; metres (IK's own accuracy, not ours)
        assert theirs[:, ik_cols.index(c)] == pytest.approx(ours[:, cols.index(c)], abs=tol)
