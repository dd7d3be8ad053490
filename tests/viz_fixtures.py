"""Motions for the viewer and report tests: a synthetic one (keypoints = FK, so the link
error is 0) and the shared VideoPose3D clip's first frames, fitted (skipped without it)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from kinepose_torch.viz.motion_data import MotionView, motion_view_from_arrays

SHARED = Path(os.environ.get("KINEPOSE_SHARED") or Path(__file__).resolve().parents[2] / "shared")
SHARED_CLIP = SHARED / "data" / "videopose3d_h36m17.npy"
DOC_IMAGES = Path(__file__).resolve().parents[1] / "docs" / "images"


def synthetic_view(skeleton, t_len: int = 40, seed: int = 0) -> MotionView:
    """A turning, walking motion whose keypoints are its own joints (H36M-17 targets)."""
    from kinepose_torch.keypoints.formats import CANONICAL_NAMES

    g = torch.Generator().manual_seed(seed)
    base = 0.3 * torch.randn(skeleton.num_params, generator=g, dtype=torch.float64)
    wave = torch.sin(torch.linspace(0, 2 * np.pi, t_len, dtype=torch.float64))[:, None]
    p = skeleton.clamp_params(base + 0.6 * wave * torch.randn(skeleton.num_params, generator=g,
                                                                dtype=torch.float64))
    p[:, :3] = torch.linspace(0, 1.5, t_len, dtype=torch.float64)[:, None] * torch.tensor(
        [0.0, 0.0, 1.0], dtype=torch.float64)
    root = torch.zeros(t_len, 3, dtype=torch.float64)
    root[:, 0] = torch.linspace(0, 0.6, t_len, dtype=torch.float64)
    root[:, 2] = 1.0
    pos = skeleton(p, root_position=root).positions
    targets = skeleton.target_indices(list(CANONICAL_NAMES))
    kp = torch.full((t_len, len(CANONICAL_NAMES), 3), float("nan"), dtype=torch.float64)
    for j, k in enumerate(targets.tolist()):
        if k >= 0:
            kp[:, k] = pos[:, j]
    return motion_view_from_arrays(skeleton, p, fps=30, root_positions=root, keypoints=kp,
                                   name="synthetic", info={"method": "lm", "mode": "sequence"})


def shared_clip_view(frames: int = 150, options: Any = None) -> MotionView:
    """The first ``frames`` of the shared VideoPose3D clip (mm, Z up), fitted."""
    if not SHARED_CLIP.is_file():
        pytest.skip("shared data (../shared/data/videopose3d_h36m17.npy) not present")
    import kinepose_torch as kp
    from kinepose_torch.keypoints.reference_frames import to_skeleton_frame
    from kinepose_torch.viz.motion_data import motion_view_from_result

    pts = to_skeleton_frame(np.load(SHARED_CLIP)[:frames], up_axis="z", units="mm",
                            fmt="h36m17")
    x = torch.as_tensor(pts, dtype=torch.float64)
    sk = kp.load_skeleton(dtype=torch.float64)
    res = kp.KinePose(sk).fit(x, options=options)
    return motion_view_from_result(res, x, fps=50.0, name="videopose3d_h36m17")


def doc_image(tmp_path: Path, name: str) -> Path:
    """Where a test writes a screenshot: docs/images/NAME with $KINEPOSE_DOC_IMAGES=1, else
    the test's tmp folder."""
    if os.environ.get("KINEPOSE_DOC_IMAGES") == "1":
        DOC_IMAGES.mkdir(parents=True, exist_ok=True)
        return DOC_IMAGES / name
    return tmp_path / name
