"""KinePoseLayer: gradients through the fit vs finite differences of re-solved fits."""

from __future__ import annotations

import pytest
import torch

from kinepose_torch import KinePoseLayer, Skeleton, load_skeleton
from kinepose_torch.core.config import parse_skeleton_config
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.ik.implicit import free_mask
from kinepose_torch.ik.options import LayerOptions

F64 = torch.float64
NAMES = ["base", "a", "b", "tip", "side"]


def small_chain(dtype=F64) -> Skeleton:
    """Root + 2-DOF joint + hinge with a bound at 0 + fixed tip, and a side link."""
    cfg = parse_skeleton_config({
        "name": "arm5", "units": "m",
        "joints": [
            {"name": "base", "parent": None, "position": [0, 0, 0], "type": "root"},
            {"name": "a", "parent": "base", "position": [0, 0, 1],
             "rom": {"x": [-2.0, 2.0], "y": [-1.5, 1.5]}},
            {"name": "b", "parent": "a", "position": [0, 0, 2], "rom": {"y": [0.0, 2.0]}},
            {"name": "tip", "parent": "b", "position": [0, 0, 3], "type": "fixed"},
            {"name": "side", "parent": "base", "position": [0, 0.7, 0], "type": "fixed"},
        ],
        "targets": {n: n for n in NAMES},
        "loss_vectors": {"local": [["base", "a"], ["a", "b"], ["b", "tip"], ["base", "side"]],
                         "global": [["side", "tip"]]},
    })
    return Skeleton(cfg, dtype=dtype)


def small_points(sk: Skeleton, t: int, seed: int, noise: float = 0.05) -> torch.Tensor:
    """Bent poses (hinge in [0.4, 1.4]) moving smoothly, plus keypoint noise: ``(T, 5, 3)``."""
    g = torch.Generator().manual_seed(seed)
    base = torch.tensor([0.3, -0.2, 0.5, 0.4, -0.3, 0.9], dtype=F64)
    drift = 0.05 * torch.randn(t, 6, generator=g, dtype=F64).cumsum(0)
    params = sk.clamp_params(base + drift)
    pts = sk(params).positions.detach()
    return pts + noise * torch.randn(pts.shape, generator=g, dtype=F64)


def fd_check(layer: KinePoseLayer, points: torch.Tensor, seed: int, h: float = 1e-6,
             confidence: torch.Tensor | None = None, wrt_conf: bool = False) -> float:
    """Relative error of the layer's gradient of a random linear function of the outputs
    (params, global rotations) along a random input direction, vs central differences."""
    g = torch.Generator().manual_seed(seed)
    x = points.clone().requires_grad_(not wrt_conf)
    c = None if confidence is None else confidence.clone().requires_grad_(wrt_conf)
    res = layer(x, c)
    wp = torch.randn(res.params.shape, generator=g, dtype=F64)
    wr = torch.randn(res.global_rotations.shape, generator=g, dtype=F64)

    def out(r):
        return (r.params * wp).sum() + (r.global_rotations * wr).sum()

    out(res).backward()
    base = c if wrt_conf else points
    d = torch.randn(base.shape, generator=g, dtype=F64)
    grad = (c.grad if wrt_conf else x.grad)
    an = float((grad * d).sum())
    with torch.no_grad():
        if wrt_conf:
            fp, fm = layer(points, confidence + h * d), layer(points, confidence - h * d)
        else:
            fp, fm = layer(points + h * d, confidence), layer(points - h * d, confidence)
    fd = float((out(fp) - out(fm)) / (2 * h))
    return abs(fd - an) / max(abs(fd), 1e-12)


@pytest.fixture(scope="module")
def chain() -> Skeleton:
    return small_chain()


@pytest.fixture(scope="module")
def kp19_noisy():
    """kinepose19, 10 bent frames at speed b with 1 cm keypoint noise (not reachable)."""
    sk = load_skeleton("kinepose19", dtype=F64)
    data = generate_sequences(sk, ("b",), 1, frames=10, extended=False, noise_std=0.01, seed=3)
    return sk, data.keypoints[0]


@pytest.mark.slow
def test_small_chain_gradcheck_sequence(chain):
    layer = KinePoseLayer(chain, keypoint_format=NAMES, mode="sequence")
    pts = small_points(chain, 2, seed=0).requires_grad_()
    assert torch.autograd.gradcheck(lambda p: layer(p).params, (pts,), eps=1e-6, atol=1e-6,
                                    rtol=1e-4)


@pytest.mark.parametrize("mode", ["frame", "sequence"])
def test_small_chain_active_bound(chain, mode):
    """A frame whose targets bend the hinge backwards: it sits on its bound (0), gets zero
    gradient, and the other parameters' gradient still matches finite differences."""
    pts = small_points(chain, 4, seed=1, noise=0.02)
    flip = chain(torch.tensor([0.3, -0.2, 0.5, 0.4, -0.3, -0.6], dtype=F64)).positions
    pts[2] = flip + 0.02
    layer = KinePoseLayer(chain, keypoint_format=NAMES, mode=mode)
    x = pts.clone().requires_grad_()
    res = layer(x)
    on_bound = ~free_mask(chain, res.params)
    assert bool(on_bound[2, 5]) and float(res.params[2, 5].detach()) == 0.0
    g_bound = torch.autograd.grad(res.params[2, 5], x, retain_graph=True)[0]
    assert float(g_bound.abs().max()) == 0.0
    assert fd_check(layer, pts, seed=2) < 1e-6


@pytest.mark.parametrize("mode", ["sequence", "frame"])
def test_kinepose19_noisy_matches_finite_differences(kp19_noisy, mode):
    sk, pts = kp19_noisy
    layer = KinePoseLayer(sk, mode=mode)
    res = layer(pts)
    assert float(res.frame_loss.mean()) > 0.02  # noisy: not exactly reachable
    assert bool((~free_mask(sk, res.params)).any())  # some DOF on a bound (clavicles, spine)
    assert fd_check(layer, pts, seed=0) < 1e-6


def test_kinepose19_confidence_gradient(kp19_noisy):
    sk, pts = kp19_noisy
    g = torch.Generator().manual_seed(4)
    conf = 0.5 + 0.5 * torch.rand(pts.shape[:-1], generator=g, dtype=F64)
    layer = KinePoseLayer(sk, mode="sequence")
    assert fd_check(layer, pts, seed=5, confidence=conf, wrt_conf=True) < 1e-6


def test_gauss_newton_hessian_is_not_enough_on_noisy_input(kp19_noisy):
    """The measurement behind hessian="exact": Gauss-Newton drops sum r Hess(r), which is
    not small when the residual is not (1 cm noise: ~5 degrees per link)."""
    sk, pts = kp19_noisy
    exact = fd_check(KinePoseLayer(sk, LayerOptions(hessian="exact")), pts, seed=0)
    gn = fd_check(KinePoseLayer(sk, LayerOptions(hessian="gauss-newton")), pts, seed=0)
    assert exact < 1e-6 and gn > 1e-3


def test_unroll_tends_to_implicit_and_none_detaches(chain):
    pts = small_points(chain, 3, seed=6)
    grads = {}
    for name, kw in [("implicit", {}), ("unroll1", dict(backward="unroll", unroll_steps=1)),
                     ("unroll20", dict(backward="unroll", unroll_steps=20))]:
        x = pts.clone().requires_grad_()
        res = KinePoseLayer(chain, LayerOptions(**kw), keypoint_format=NAMES)(x)
        res.params.sum().backward()
        grads[name] = x.grad
    err = {k: float((grads[k] - grads["implicit"]).norm() / grads["implicit"].norm())
           for k in ("unroll1", "unroll20")}
    assert err["unroll20"] < 1e-6 < err["unroll1"]
    res = KinePoseLayer(chain, keypoint_format=NAMES, backward="none")(pts.requires_grad_())
    assert not res.params.requires_grad
    assert res.frame_loss.requires_grad  # through the targets only


def test_learnable_offsets_gradient(chain):
    sk = small_chain().set_learnable_offsets()
    assert [n for n, _ in sk.named_parameters()] == ["rest_offsets"]
    layer = KinePoseLayer(sk, keypoint_format=NAMES)
    pts = small_points(sk, 3, seed=7)
    res = layer(pts)
    g = torch.Generator().manual_seed(8)
    w = torch.randn(res.params.shape, generator=g, dtype=F64)
    (res.params * w).sum().backward()
    d = torch.randn(sk.rest_offsets.shape, generator=g, dtype=F64)
    an = float((sk.rest_offsets.grad * d).sum())
    h = 1e-6
    with torch.no_grad():
        base = sk.rest_offsets.clone()
        sk.rest_offsets.copy_(base + h * d)
        fp = (layer(pts).params * w).sum()
        sk.rest_offsets.copy_(base - h * d)
        fm = (layer(pts).params * w).sum()
        sk.rest_offsets.copy_(base)
    fd = float((fp - fm) / (2 * h))
    assert abs(fd - an) < 1e-6 * abs(fd)


def test_straight_limbs_and_identity_give_finite_gradients():
    """Frame mode with straight knees and elbows (twist unobservable: H singular, the
    ridge keeps the solve defined) and the rest pose (root at the identity)."""
    sk = load_skeleton("kinepose19", dtype=F64)
    rest = sk(sk.rest_params((3,))).positions
    t = sk.target_indices(list(load_names()))
    pts = torch.zeros(3, 17, 3, dtype=F64)
    pts[:, t[t >= 0]] = rest[:, t >= 0]
    pts[1:] += 0.005 * torch.randn(2, 17, 3, generator=torch.Generator().manual_seed(9),
                                   dtype=F64)
    for mode in ("frame", "sequence"):
        x = pts.clone().requires_grad_()
        res = KinePoseLayer(sk, mode=mode)(x)
        (res.local_rotations.sum() + res.positions.sum()).backward()
        assert bool(torch.isfinite(x.grad).all())


def load_names():
    from kinepose_torch.keypoints.formats import load_keypoint_format

    return load_keypoint_format("h36m17").keypoints


def test_shapes_float32_and_batch(chain):
    sk32 = small_chain(torch.float32)
    layer = KinePoseLayer(sk32, keypoint_format=NAMES)
    pts = torch.stack([small_points(chain, 4, seed=s) for s in (10, 11)]).float()
    x = pts.clone().requires_grad_()
    res = layer(x)
    assert res.params.shape == (2, 4, 6) and res.global_rotations.shape == (2, 4, 5, 3, 3)
    assert res.params.dtype == torch.float32 and res.frame_loss.shape == (2, 4)
    res.positions.sum().backward()
    assert x.grad.shape == x.shape and bool(torch.isfinite(x.grad).all())
    one = layer(pts[0])
    assert one.params.shape == (4, 6) and one.loss.shape == ()
    torch.testing.assert_close(one.params, res.params[0], atol=1e-4, rtol=0)


def test_bad_options_and_inputs(chain):
    with pytest.raises(ValueError, match="mode"):
        KinePoseLayer(chain, mode="patch")
    with pytest.raises(ValueError, match="backward"):
        KinePoseLayer(chain, backward="adjoint")
    with pytest.raises(ValueError, match="hessian"):
        KinePoseLayer(chain, LayerOptions(hessian="bfgs"))
    with pytest.raises(ValueError, match="unknown option"):
        LayerOptions.from_kwargs(hesian="exact")
    layer = KinePoseLayer(chain, keypoint_format=NAMES)
    with pytest.raises(ValueError, match="points"):
        layer(torch.zeros(4, 5, 2, dtype=F64))
    with pytest.raises(ValueError, match="points"):
        layer(small_points(chain, 2, 0).numpy())
    with pytest.raises(ValueError, match="confidence"):
        layer(small_points(chain, 2, 0), torch.ones(3, 5, dtype=F64))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu(chain):
    dev = torch.device("cuda")
    pts = small_points(chain, 4, seed=12)
    grads = []
    for d in (torch.device("cpu"), dev):
        sk = small_chain().to(d)
        x = pts.to(d).requires_grad_()
        res = KinePoseLayer(sk, keypoint_format=NAMES)(x)
        assert res.params.device.type == d.type
        res.params.sum().backward()
        grads.append(x.grad.cpu())
    torch.testing.assert_close(grads[1], grads[0], atol=1e-6, rtol=1e-5)

