"""KinePoseStream: shapes and lag, batch = separate streams, accuracy on bent motion, NaN
keypoints and frames, reset, bad arguments, ``run`` as a FitResult."""

from __future__ import annotations

import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.ik.options import StreamOptions


@pytest.fixture(scope="module")
def clip():
    sk64 = kp.load_skeleton(dtype=torch.float64)
    data = generate_sequences(sk64, ("b",), 1, 12, extended=False,
                              generator=torch.Generator().manual_seed(0))
    return sk64, data


def test_lag_shapes_flush_and_accuracy(clip):
    sk, data = clip
    pts, gt = data.keypoints[0], data.gt_global_rotations[0]
    st = kp.KinePoseStream(sk, lag=2)
    assert st.window == 3
    outs = [st.step(pts[t]) for t in range(pts.shape[0])]
    assert outs[0] is None and outs[1] is None
    got = [o for o in outs if o is not None] + st.flush()
    assert [o.frame for o in got] == list(range(pts.shape[0]))
    o = got[5]
    assert o.params.shape == (sk.num_params,) and o.global_rotations.shape == (19, 3, 3)
    assert o.positions.shape == (19, 3) and o.frame_loss.shape == ()
    assert ((o.params >= sk.lower - 1e-9) & (o.params <= sk.upper + 1e-9)).all()
    g = torch.stack([o.global_rotations for o in got])
    assert float(mpjas(g, gt, skeleton=sk)) < 0.03  # bent motion: near exact
    res = st.run(pts)  # the same through run(), as a FitResult
    assert res.mode == "online" and res.global_rotations.shape == gt.shape
    torch.testing.assert_close(res.global_rotations, g, rtol=0, atol=1e-9)


def test_batch_equals_separate_streams(clip):
    sk, data = clip
    pts = torch.stack([data.keypoints[0], data.keypoints[0].flip(0)])[:, :6]
    both = kp.KinePoseStream(sk, lag=1).run(pts)
    for b in range(2):
        one = kp.KinePoseStream(sk, lag=1).run(pts[b])
        torch.testing.assert_close(both.params[b], one.params, rtol=0, atol=1e-7)


def test_nan_keypoints_frames_and_reset(clip):
    sk, data = clip
    pts = data.keypoints[0].clone()
    pts[3, 13] = float("nan")  # one wrist missing
    pts[4] = float("nan")  # a dropped detection
    st = kp.KinePoseStream(sk)
    outs = [st.step(pts[t]) for t in range(6)]
    for o in outs:
        assert torch.isfinite(o.params).all() and torch.isfinite(o.global_rotations).all()
    assert float((outs[4].params - outs[3].params).abs().max()) < 0.2  # held
    st.reset()
    assert st.frames_seen == 0
    assert st.step(pts[:2]).params.shape == (2, sk.num_params)  # a batch after the reset
    with pytest.raises(ValueError, match="batch"):
        st.step(pts[:3])
    first = kp.KinePoseStream(sk).step(torch.full((17, 3), float("nan"), dtype=torch.float64))
    torch.testing.assert_close(first.params, sk.rest_params())


def test_bad_arguments(clip):
    sk, _ = clip
    with pytest.raises(ValueError, match="lag"):
        kp.KinePoseStream(sk, lag=-1)
    with pytest.raises(ValueError, match="window"):
        kp.KinePoseStream(sk, StreamOptions(lag=3, window=3))
    with pytest.raises(ValueError, match="points"):
        kp.KinePoseStream(sk).step(torch.zeros(17, 2))
    with pytest.raises(ValueError, match="keypoint"):
        kp.KinePoseStream(sk).step(torch.zeros(16, 3))


def test_cli_online_matches_the_stream(clip, tmp_path, capsys):
    import numpy as np

    from kinepose_torch.cli.main import main

    sk, data = clip
    path = tmp_path / "clip.npy"
    np.save(path, (data.keypoints[0, :8] * 1000.0).numpy())  # mm, Z up: h36m17's defaults
    out = tmp_path / "online.npz"
    assert main(["fit", str(path), "--out", str(out), "--online", "--lag", "1", "--no-scale",
                 "--float64", "--skeleton", "kinepose19"]) == 0
    got = np.load(out)["params"]
    want = kp.KinePoseStream(kp.load_skeleton(dtype=torch.float64), lag=1).run(
        data.keypoints[0, :8])
    np.testing.assert_allclose(got, want.params.numpy(), rtol=0, atol=1e-6)
