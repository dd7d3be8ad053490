"""The chain with feet (configs/skeletons/kinepose19_feet.yaml): kinepose19_adult above the
ankles, ankle and subtalar driven by foot keypoints, and formats without feet still fitting
(the foot neutral and unobserved)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch import KinePose, load_skeleton
from kinepose_torch.core.config import load_skeleton_config
from kinepose_torch.keypoints.formats import EXTENDED_NAMES, has_feet, load_keypoint_format

FOOT = {"SubtalarR", "SubtalarL", "HeelR", "HeelL", "BigToeR", "BigToeL", "SmallToeR",
        "SmallToeL", "AnkleR", "AnkleL"}


def test_feet_chain_is_the_adult_chain_above_the_ankles():
    adult, feet = load_skeleton_config("kinepose19_adult"), load_skeleton_config("kinepose19_feet")
    a = {j.name: j for j in adult.joints}
    f = {j.name: j for j in feet.joints}
    assert set(a) - FOOT <= set(f)
    for name in set(a) - FOOT:
        if name.startswith("Knee"):  # the models' femur: the knee 4.7 mm posterior at rest
            assert f[name].rom == a[name].rom and f[name].axes == a[name].axes
            assert np.allclose(np.subtract(f[name].position, a[name].position),
                               (-0.0047, 0, 0))
            continue
        assert f[name] == a[name], name  # same position, axes, ROM, type
    assert {k: v for k, v in feet.targets.items() if k not in FOOT} == \
        {k: v for k, v in adult.targets.items() if k not in FOOT}
    assert set(adult.local_vectors) <= set(feet.local_vectors)
    assert adult.global_vectors == feet.global_vectors


def _keypoints(sk, p, names):
    pos = sk(p).positions
    idx = sk.target_indices(list(names))
    kp = torch.full((p.shape[0], len(names), 3), float("nan"), dtype=p.dtype)
    for j, k in enumerate(idx.tolist()):
        if k >= 0:
            kp[:, k] = pos[:, j]
    return kp


def test_foot_angles_recovered_from_foot_keypoints():
    sk = load_skeleton("kinepose19_feet", dtype=torch.float64)
    t = torch.linspace(0, 1, 10, dtype=torch.float64)
    p = sk.rest_params((10,))
    for name, amp in (("AnkleR.z", 0.4), ("AnkleL.z", -0.5), ("SubtalarR.z", 0.3),
                      ("SubtalarL.z", -0.2), ("KneeR.y", 0.8), ("HipR.x", -0.4)):
        p[:, sk.param_names.index(name)] = amp * torch.sin(np.pi * t)
    kp = _keypoints(sk, p, EXTENDED_NAMES)
    res = KinePose(sk).fit(kp, keypoint_format=list(EXTENDED_NAMES))
    for name in ("AnkleR.z", "AnkleL.z", "SubtalarR.z", "SubtalarL.z"):
        k = sk.param_names.index(name)
        assert (res.params[:, k] - p[:, k]).abs().max() < 0.02, name


def test_format_without_feet_keeps_the_foot_neutral():
    sk = load_skeleton("kinepose19_feet", dtype=torch.float64)
    assert not has_feet(load_keypoint_format("h36m17"))
    g = torch.Generator().manual_seed(0)
    p = sk.clamp_params(0.2 * torch.randn(6, sk.num_params, generator=g, dtype=torch.float64))
    fmt = load_keypoint_format("h36m17")
    kp = _keypoints(sk, p, EXTENDED_NAMES)[:, :17]
    res = KinePose(sk).fit(kp, keypoint_format=fmt)
    assert torch.isfinite(res.params).all()
    for name in ("AnkleR.z", "SubtalarL.z"):
        assert res.params[:, sk.param_names.index(name)].abs().max() < 1e-6
    observed = res.observed.reshape(-1, sk.num_joints)
    assert not observed[:, sk.index("AnkleR")].any()  # marked unobserved
    assert observed[:, sk.index("KneeR")].all()


@pytest.mark.parametrize("fmt", ["openpose25", "halpe26", "mediapipe33", "pose2sim_body25b",
                                 "pose2sim_coco133", "pose2sim_blazepose", "opencap"])
def test_formats_with_feet(fmt):
    assert has_feet(load_keypoint_format(fmt))
