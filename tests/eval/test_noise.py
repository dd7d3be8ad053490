"""Keypoint noise models (kinepose_torch.eval.noise)."""

from __future__ import annotations

import pytest
import torch

from kinepose_torch.eval.noise import keypoint_noise, smooth_noise


def _lag1(x: torch.Tensor) -> float:
    a, b = x[:, 1:].reshape(-1), x[:, :-1].reshape(-1)
    return float(torch.corrcoef(torch.stack([a, b]))[0, 1])


@pytest.mark.parametrize("kind", ["iid", "lifter"])
def test_rms_per_coordinate_is_std(kind):
    x = torch.zeros(40, 200, 17, 3)
    n = keypoint_noise(x, 0.01, kind, torch.Generator().manual_seed(0))
    assert n.shape == x.shape and n.dtype == x.dtype
    assert abs(float(n.pow(2).mean().sqrt()) - 0.01) < 0.0006


def test_lifter_noise_is_correlated_in_time_iid_is_not():
    x = torch.zeros(40, 200, 17, 3, dtype=torch.float64)
    g = torch.Generator().manual_seed(1)
    iid = keypoint_noise(x, 1.0, "iid", g)
    lif = keypoint_noise(x, 1.0, "lifter", g)
    assert abs(_lag1(iid)) < 0.02
    # bias (1/3) + drift (~1/3 at lag 1) correlate; jitter (1/3) does not
    assert 0.55 < _lag1(lif) < 0.72
    # the bias part is constant over time: the per-keypoint mean over frames stays
    assert float(lif.mean(1).std()) > 3 * float(iid.mean(1).std())


def test_seeded_and_follows_input_dtype():
    x = torch.zeros(2, 10, 5, 3, dtype=torch.float64)
    a = keypoint_noise(x, 0.02, "lifter", torch.Generator().manual_seed(3))
    b = keypoint_noise(x, 0.02, "lifter", torch.Generator().manual_seed(3))
    assert torch.equal(a, b) and a.dtype == torch.float64
    assert torch.equal(keypoint_noise(x, 0.0, "iid"), torch.zeros_like(x))


def test_smooth_noise_unit_variance_and_correlation_length():
    g = torch.Generator().manual_seed(2)
    n = smooth_noise((64, 300), 1, 5.0, g)
    assert abs(float(n.var()) - 1.0) < 0.08
    # Gaussian kernel of sigma s: autocorrelation at lag k is exp(-k^2 / (4 s^2))
    assert abs(_lag1(n) - torch.exp(torch.tensor(-1 / 100.0)).item()) < 0.02


@pytest.mark.parametrize("bad", [dict(kind="pink"), dict(std=-1.0)])
def test_bad_arguments(bad):
    kw = dict(std=0.01, kind="iid") | bad
    with pytest.raises(ValueError, match=next(iter(bad))):
        keypoint_noise(torch.zeros(3, 4, 3), **kw)
    with pytest.raises(ValueError, match="keypoints"):
        keypoint_noise(torch.zeros(3, 4), 0.01)
    with pytest.raises(ValueError, match="sigma_frames"):
        smooth_noise((3, 4), 1, 0.0, torch.Generator())
