"""Input checks of KinePose.fit (kinepose_torch.ik.inputs): fuzz-campaign regressions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.inputs import normalize_points, prepare_confidence, prepare_points
from kinepose_torch.ik.options import split_options
from kinepose_torch.kernels import numba_available
from tests.conftest import without_setup_kernels


@pytest.fixture(scope="module")
def data():
    sk = kp.load_skeleton(dtype=torch.float64)
    ds = paper_sequences(sk, seed=5, frames=4)
    i = ds.indices(kind="bent")[0]
    return sk, ds.keypoints[i], ds.gt_global_rotations[i]


def _err(sk, res, gt) -> float:
    return float(mpjas(res.global_rotations.double(), gt, skeleton=sk))


@pytest.mark.parametrize(("points", "match"), [
    (torch.zeros(2, 17, 3, dtype=torch.float16), "float16 is not supported"),
    (torch.zeros(2, 17, 3, dtype=torch.bfloat16), "bfloat16 is not supported"),
    (torch.zeros(2, 17, 3, dtype=torch.complex64), "real numbers"),
    (np.zeros((2, 17, 3), complex), "real numeric"),
    (torch.zeros(2, 17, 3, dtype=torch.bool), "real numbers"),
    (np.zeros((2, 17, 3), bool), "real numeric"),
    (np.array([[[None] * 3] * 17] * 2, dtype=object), "real numeric"),
    (torch.zeros(2, 17, 3).to_sparse(), "sparse"),
    ([[[0.0] * 3] * 17] * 2, "tensor or array"),
    (np.zeros((2, 17, 3)), "coincide"),
    (np.ones((3, 17, 3)) * 7.0, "coincide"),
    (np.full((2, 17, 3), np.nan), "no finite"),
    (np.zeros((2, 17)), "shape"),
])
def test_unfittable_points_are_refused(data, points, match):
    sk = data[0]
    with pytest.raises(ValueError, match=match):
        kp.KinePose(sk).fit(points, mode="frame")


@pytest.mark.parametrize(("conf", "match"), [
    (np.zeros((4, 17)), "zero"),
    (np.full((4, 17), np.nan), "zero"),
    (-np.ones((4, 17)), ">= 0"),
    (np.full((4, 17), np.inf), "finite"),
    (np.ones((4, 16)), "shape"),
    (np.ones((4, 17), complex), "real numeric"),
])
def test_confidence_that_leaves_nothing_is_refused(data, conf, match):
    sk, points, _ = data
    with pytest.raises(ValueError, match=match):
        kp.KinePose(sk).fit(points, mode="frame", confidence=conf)


def test_bool_and_nan_confidence_masks(data):
    sk, points, gt = data
    mask = np.ones((4, 17), bool)
    mask[:, 5] = False
    conf = np.where(mask, 1.0, np.nan)
    a = kp.KinePose(sk).fit(points, mode="frame", confidence=mask)
    b = kp.KinePose(sk).fit(points, mode="frame", confidence=conf)
    torch.testing.assert_close(a.params, b.params)


@pytest.mark.parametrize("scale", [1e-30, 1e-20, 1e20, 1e30])
def test_huge_and_tiny_scales_in_float32(data, scale):
    """Regression: 1e+-20..30 in float32 gave the rest pose with frame_loss 0."""
    sk, points, gt = data
    sk32 = kp.load_skeleton(dtype=torch.float32)
    ref = kp.KinePose(sk32).fit(points.float(), mode="frame")
    res = kp.KinePose(sk32).fit((points.double() * scale).float(), mode="frame")
    assert torch.isfinite(res.params).all() and res.params.dtype == torch.float32
    assert abs(_err(sk, res, gt) - _err(sk, ref, gt)) < 2e-3
    assert _err(sk, res, gt) < 0.01


def test_far_offset_is_centred_before_the_float32_cast(data):
    """Regression: a float64 clip 10 km from the origin lost ~0.27 m in the float32 cast."""
    sk, points, gt = data
    sk32 = kp.load_skeleton(dtype=torch.float32)
    far = points.numpy() + np.array([1e4, -2e4, 5e3])
    res = kp.KinePose(sk32).fit(far, mode="frame")
    ref = kp.KinePose(sk32).fit(points.numpy(), mode="frame")
    assert abs(_err(sk, res, gt) - _err(sk, ref, gt)) < 1e-3


def test_negative_strides_ints_and_opposite_infinities(data):
    sk, points, gt = data
    arr = points.numpy()
    rev = arr[::-1]
    res = kp.KinePose(sk).fit(rev, mode="frame")
    ref = kp.KinePose(sk).fit(np.ascontiguousarray(rev), mode="frame")
    torch.testing.assert_close(res.params, ref.params)
    mm = np.round(arr * 1000)
    ints = kp.KinePose(sk).fit(torch.as_tensor(mm).long(), mode="frame")
    assert ints.params.dtype == torch.float64
    torch.testing.assert_close(ints.params, kp.KinePose(sk).fit(mm, mode="frame").params)
    inf = arr.copy()
    inf[:, 2] = np.inf  # RKnee at +inf, its neighbours finite: the link is missing
    inf[:, 3] = -np.inf
    out = kp.KinePose(sk).fit(inf, mode="frame")
    assert torch.isfinite(out.params).all()


def test_prepare_points_is_scale_and_offset_free(data):
    _, points, _ = data

    def prep(x):
        kp, dtype, lead = prepare_points(x, torch.float64)
        return normalize_points(kp, dtype), lead

    a, lead = prep(points)
    b, _ = prep(points * 1e25 + 3e26)
    assert lead == () and a.shape == (1, 4, 17, 3)
    def links(v):
        d = v[0, :, 1:] - v[0, :, :1]
        return d / d.norm(dim=-1, keepdim=True)

    torch.testing.assert_close(links(a), links(b), atol=1e-9, rtol=0)  # same directions
    assert 0.5 <= float(b.abs().max()) <= 2.0  # centred, a power of two from the spread
    ordinary = torch.randn(3, 17, 3, dtype=torch.float64)  # left as is, bit for bit
    torch.testing.assert_close(prep(ordinary)[0][0], ordinary, rtol=0, atol=0)
    batched, lead = prep(points.expand(2, 3, 4, 17, 3))
    assert lead == (2, 3) and batched.shape == (6, 4, 17, 3)
    one = points.clone()
    one[1] = 5.0  # one frame all at one point: missing, the others kept
    c, _ = prep(one)
    assert torch.isnan(c[0, 1]).all() and torch.isfinite(c[0, 0]).all()
    conf = prepare_confidence(np.ones((2, 3, 4, 17)), batched, (2, 3))
    assert conf.shape == (6, 4, 17)


def test_options_the_campaign_found_accepted(data):
    sk, points, _ = data
    model = kp.KinePose(sk)
    for kw in ({"temporal_weight": float("inf")}, {"num_threads": True},
               {"max_iter": float("nan")}, {"temporal_weight": True}):
        with pytest.raises(ValueError):
            opts, solver = split_options(kw)  # the options refuse the value themselves
            model.fit(points, options=opts, solver_options=solver)


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_normalize_kernel_equals_torch(data, monkeypatch):
    """The numba kernel of normalize_points gives the torch implementation's answer: far
    offsets, huge and tiny scales, missing keypoints and frames, coincident frames."""

    _, pts, _ = data
    g = torch.Generator().manual_seed(3)
    x = torch.stack([pts, pts * 1e9 + 5e10, pts * 1e-9, pts + 1e4, pts.flip(0)])
    x = x + 1e-3 * torch.randn(x.shape, generator=g, dtype=torch.float64)
    x[0, 1, 3] = float("nan")
    x[1, 2] = float("nan")
    x[2, 0] = x[2, 0, :1]  # all keypoints of a frame coincide
    x[3, :, :, 2] = float("nan")  # one axis never observed
    for dtype in (torch.float64, torch.float32):
        got = normalize_points(x.clone(), dtype)
        with monkeypatch.context() as m:
            without_setup_kernels(m)
            ref = normalize_points(x.clone(), dtype)
        assert got.dtype == dtype
        torch.testing.assert_close(got, ref, rtol=1e-15, atol=0, equal_nan=True)
    with pytest.raises(ValueError, match="coincide"):
        normalize_points(torch.zeros(2, 3, 17, 3, dtype=torch.float64), torch.float32)
