"""Subject scaling: link lengths from posed keypoints, robust trimming, YAML round trip."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from kinepose_torch import Skeleton, load_skeleton
from kinepose_torch.core.config import load_skeleton_config
from kinepose_torch.keypoints.formats import CANONICAL_NAMES
from kinepose_torch.keypoints.scaling import robust_length, scale_skeleton, write_skeleton_yaml

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


def scaled_config(factor_of):
    """kinepose19 with every offset multiplied by ``factor_of(joint name)``."""
    cfg = load_skeleton_config("kinepose19")
    names = [j.name for j in cfg.joints]
    rest = np.array([j.position for j in cfg.joints])
    new = rest.copy()
    for i, j in enumerate(cfg.joints[1:], 1):
        p = names.index(j.parent)
        new[i] = new[p] + factor_of(j.name) * (rest[i] - rest[p])
    joints = tuple(dataclasses.replace(j, position=tuple(new[i])) for i, j in enumerate(cfg.joints))
    return dataclasses.replace(cfg, joints=joints)


def posed_keypoints(cfg, frames=40, seed=0, rigid=True):
    """H36M-17 keypoints ``(T, 17, 3)`` of random in-ROM poses of a chain (Nose NaN), metres.

    ``rigid``: keep the joints without keypoints (spine, clavicles) at rest, so every
    measured segment is rigid.
    """
    skel = Skeleton(cfg, dtype=torch.float64)
    g = torch.Generator().manual_seed(seed)
    lo = torch.where(torch.isfinite(skel.lower), skel.lower, torch.full_like(skel.lower, -3.0))
    hi = torch.where(torch.isfinite(skel.upper), skel.upper, torch.full_like(skel.upper, 3.0))
    params = lo + (hi - lo) * torch.rand(frames, skel.num_params, generator=g, dtype=torch.float64)
    if rigid:
        keep = [not n.startswith(("spine.", "Clavicle")) for n in skel.param_names]
        params = params * torch.tensor(keep, dtype=params.dtype)
    pos = skel(params).positions.numpy()
    out = np.full((frames, 17, 3), np.nan)
    for j, name in enumerate(skel.joint_names):
        kp = cfg.targets.get(name)
        if kp is not None:
            out[:, CANONICAL_NAMES.index(kp)] = pos[:, j]
    return out


def lengths(cfg):
    return {(k.parent, k.child): k.length for k in scale_skeleton(cfg, posed_keypoints(cfg),
                                                                  units="m")[1].links}


def test_recovers_lengths_of_a_scaled_chain():
    truth = scaled_config(lambda n: 1.2 if n.endswith("R") else 0.9)
    pts = posed_keypoints(truth) * 1000.0  # millimetres, the h36m17 default
    out, rep = scale_skeleton("kinepose19", pts, "h36m17")
    np.testing.assert_allclose(np.array([j.position for j in out.joints]),
                               np.array([j.position for j in truth.joints]), atol=1e-9)
    assert out.name == "kinepose19_scaled" and rep.units == "m"
    for k in rep.links:
        assert k.frames_used == k.frames_total == 40 and k.iqr < 1e-9
    src = load_skeleton_config("kinepose19")
    assert [j.axes for j in out.joints] == [j.axes for j in src.joints]
    assert [j.rom for j in out.joints] == [j.rom for j in src.joints]
    assert out.targets == src.targets


def test_joints_without_keypoints_scale_with_their_segment():
    truth = scaled_config(lambda n: 1.5 if n in ("ClavicleL", "ShoulderL") else 1.0)
    out, _ = scale_skeleton("kinepose19", posed_keypoints(truth), units="m")
    pos = {j.name: np.array(j.position) for j in out.joints}
    src = {j.name: np.array(j.position) for j in load_skeleton_config("kinepose19").joints}
    np.testing.assert_allclose(pos["ClavicleL"] - pos["SpineUp"],
                               1.5 * (src["ClavicleL"] - src["SpineUp"]), atol=1e-9)
    np.testing.assert_allclose(pos["SpineLow"], src["SpineLow"], atol=1e-9)


def test_bent_clavicles_shorten_segments_slightly():
    truth = scaled_config(lambda n: 1.0)
    _, rep = scale_skeleton("kinepose19", posed_keypoints(truth, rigid=False), units="m")
    for k in rep.links:  # segments through SpineLow / clavicles bend within their ROMs
        assert k.length == pytest.approx(k.template, rel=0.01)


def test_outliers_and_foreshortened_frames_are_trimmed():
    truth = scaled_config(lambda n: 1.1)
    pts = posed_keypoints(truth, frames=60)
    rng = np.random.default_rng(1)
    ir, ie = CANONICAL_NAMES.index("RWrist"), CANONICAL_NAMES.index("RElbow")
    bad = rng.choice(60, 8, replace=False)
    pts[bad[:4], ir] += rng.normal(scale=0.5, size=(4, 3))  # wild outliers
    pts[bad[4:], ir] = pts[bad[4:], ie] + 0.6 * (pts[bad[4:], ir] - pts[bad[4:], ie])  # short
    pts[bad[4], CANONICAL_NAMES.index("LKnee")] = np.nan
    _, rep = scale_skeleton("kinepose19", pts, units="m")
    link = {(k.parent, k.child): k for k in rep.links}
    fore = link[("ElbowR", "WristR")]
    assert fore.length == pytest.approx(1.1 * 0.26, abs=1e-9)
    assert fore.frames_used <= 52 and fore.frames_total == 60
    assert link[("HipL", "KneeL")].frames_total == 59


def test_robust_length():
    x = np.r_[np.full(20, 2.0), 5.0, 0.1, np.nan, 1.2, 1.3]
    length, iqr, mad, n = robust_length(x)
    assert length == 2.0 and iqr == 0.0 and mad == 0.0 and n == 20
    assert np.isnan(robust_length(np.array([1.0, np.nan]))[0])


def test_symmetric_and_keep_size():
    truth = scaled_config(lambda n: 1.2 if n.endswith("R") else 1.0)
    pts = posed_keypoints(truth)
    _, rep = scale_skeleton("kinepose19", pts, units="m", symmetric=True)
    link = {(k.parent, k.child): k for k in rep.links}
    assert link[("HipR", "KneeR")].length == pytest.approx(1.1 * 0.432, abs=1e-9)
    assert link[("HipL", "KneeL")].length == pytest.approx(1.1 * 0.432, abs=1e-9)
    assert link[("HipL", "KneeL")].measured == pytest.approx(0.432, abs=1e-9)
    _, rep = scale_skeleton("kinepose19", pts * 7.0, units="normalized")
    assert rep.keep_size and np.median([k.factor for k in rep.links]) == pytest.approx(1.0)


def test_report_table_and_dict():
    _, rep = scale_skeleton("kinepose19", posed_keypoints(scaled_config(lambda n: 1.0)),
                            units="m")
    assert "HipR->KneeR" in rep.table() and "IQR" in rep.table()
    d = json.loads(json.dumps(rep.as_dict()))
    assert len(d["links"]) == 15 and d["overall_factor"] == pytest.approx(1.0)


def test_bad_inputs():
    with pytest.raises(ValueError, match=r"points: expected shape \(T, 17, 3\)"):
        scale_skeleton("kinepose19", np.zeros((5, 16, 3)))
    with pytest.raises(ValueError, match="units"):
        scale_skeleton("kinepose19", np.zeros((5, 17, 3)), units="furlong")
    with pytest.raises(ValueError, match="no segment .* has finite keypoints"):
        scale_skeleton("kinepose19", np.full((5, 17, 3), np.nan))
    with pytest.raises(ValueError, match="too few frames"):
        scale_skeleton("kinepose19", posed_keypoints(load_skeleton_config("kinepose19"), 2))


def test_write_skeleton_yaml_round_trip(tmp_path):
    truth = scaled_config(lambda n: 0.95)
    out, _ = scale_skeleton(load_skeleton("kinepose19"), posed_keypoints(truth), units="m",
                            name="subject01")
    path = write_skeleton_yaml(out, tmp_path / "subject01.yaml", comment="scaled\nfrom test")
    assert path.read_text().startswith("# scaled\n# from test\n")
    skel = load_skeleton(path, dtype=torch.float64)
    assert skel.config.name == "subject01" and skel.num_params == 28
    np.testing.assert_allclose(skel.rest_positions.numpy(),
                               np.array([j.position for j in truth.joints]), atol=1e-9)
    assert skel.config == out
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_skeleton_yaml(out, path)
    write_skeleton_yaml(dataclasses.replace(out, name="other"), path, overwrite=True)
    assert load_skeleton_config(path).name == "other"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["subject01.yaml"]  # no temp left
    with pytest.raises(ValueError, match=r"\.yaml"):
        write_skeleton_yaml(out, tmp_path / "x.txt")


def test_real_videopose3d_lengths_are_plausible():
    path = DATA / "videopose3d_h36m17.npy"
    if not path.is_file():
        pytest.skip(f"{path} absent")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out, rep = scale_skeleton("kinepose19", np.load(path, allow_pickle=False), "h36m17")
    link = {(k.parent, k.child): k for k in rep.links}
    for seg in [("HipR", "KneeR"), ("HipL", "KneeL"), ("KneeR", "AnkleR")]:
        assert 0.35 < link[seg].length < 0.55 and link[seg].iqr < 0.05
    assert 0.2 < link[("ShoulderL", "ElbowL")].length < 0.35
