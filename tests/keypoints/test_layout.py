"""Layout checks from geometry: COCO vs H36M order, 2D data, keypoint counts, misspelled names."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch import KinePose, load_skeleton
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.io.readers import read_keypoints
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, as_format
from kinepose_torch.keypoints.layout import check_layout, describe_shape, formats_with, layout_score

I = {n: i for i, n in enumerate(CANONICAL_NAMES)}


@pytest.fixture(scope="module")
def h36m():
    sk = load_skeleton("kinepose19", dtype=torch.float64)
    data = generate_sequences(sk, ("b",), 1, 30, False, seed=2, noise_std=0.003)
    return data.keypoints[0].numpy()


def as_coco(h: np.ndarray) -> np.ndarray:
    """The same body in COCO-17 order (eyes and ears placed around nose and head)."""
    nose, head = h[:, I["Nose"]], h[:, I["Head"]]
    lat = 0.15 * (h[:, I["LShoulder"]] - h[:, I["RShoulder"]])
    limbs = [h[:, I[n]] for n in ("LShoulder", "RShoulder", "LElbow", "RElbow", "LWrist",
                                  "RWrist", "LHip", "RHip", "LKnee", "RKnee", "LAnkle",
                                  "RAnkle")]
    return np.stack([nose, nose + 0.4 * lat, nose - 0.4 * lat, head + lat, head - lat, *limbs],
                    1)


def test_named_layout_plausible(h36m):
    chk = check_layout(h36m, "h36m17")
    assert chk.ok and chk.likely is None
    s = layout_score(h36m, "h36m17")
    assert s.constancy < 0.05 and s.symmetry < 0.05


def test_coco_read_as_h36m_is_named(h36m):
    coco = as_coco(h36m)
    chk = check_layout(coco, "h36m17")
    assert chk.likely == "coco17" and not chk.ok
    assert chk.scores[0].format == "coco17"
    assert check_layout(coco, "coco17").ok


def test_2d_and_keypoint_count_hints(tmp_path):
    assert "2D keypoints" in describe_shape((100, 17, 2))
    assert "coco17" in describe_shape((100, 17, 2))
    assert describe_shape((100, 17, 3)) is None
    assert formats_with(33) == ["mediapipe33"]
    p = tmp_path / "pose2d.npy"
    np.save(p, np.zeros((4, 17, 2)))
    with pytest.raises(ValueError, match=r"2D keypoints, \(T, 17, 2\).*lift them"):
        read_keypoints(p)
    p33 = tmp_path / "mp.npy"
    np.save(p33, np.random.default_rng(0).normal(size=(4, 33, 3)))
    with pytest.raises(ValueError, match="looks like 'mediapipe33': pass format='mediapipe33'"):
        read_keypoints(p33, "h36m17")
    model = KinePose(load_skeleton())
    with pytest.raises(ValueError, match="2D keypoints"):
        model.fit(np.zeros((4, 17, 2)))
    with pytest.raises(ValueError, match="look like 'mediapipe33'"):
        model.fit(np.random.default_rng(0).normal(size=(4, 33, 3)))


def test_misspelled_format_and_skeleton_names():
    with pytest.raises(ValueError, match="unknown keypoint format 'coco_17'; did you mean "
                                         "'coco17'"):
        as_format("coco_17")
    with pytest.raises(ValueError, match="did you mean 'mediapipe33'"):
        as_format("MediaPipe33")
    with pytest.raises(ValueError, match="did you mean 'kinepose19'"):
        load_skeleton("kinepose_19")
