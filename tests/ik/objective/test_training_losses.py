"""Training losses: KinePoseLoss.from_skeleton, plausibility, ROM violation, bone lengths;
and the guide's training examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.ik.objective import joint_bounds
from kinepose_torch.keypoints.formats import load_keypoint_format, to_canonical

F64 = torch.float64
GUIDE = Path(__file__).resolve().parents[3] / "docs" / "guide.md"


def _keypoints(sk, params):
    names = list(load_keypoint_format("h36m17").keypoints)
    t = sk.target_indices(names)
    pos = sk(params).positions
    out = torch.zeros(params.shape[:-1] + (17, 3), dtype=pos.dtype)
    out[..., t[t >= 0], :] = pos[..., t >= 0, :]
    return out


@pytest.fixture(scope="module")
def sk():
    return kp.load_skeleton("kinepose19", dtype=F64)


@pytest.fixture(scope="module")
def bent(sk):
    """6 bent frames strictly inside the ROMs (exactly reachable keypoints)."""
    g = torch.Generator().manual_seed(0)
    lo, hi = sk.lower.clone(), sk.upper.clone()
    lo[:3], hi[:3] = -1.0, 1.0
    u = 0.2 + 0.6 * torch.rand(6, sk.num_params, generator=g, dtype=F64)
    params = lo + (hi - lo) * u
    for name in ("KneeR.y", "KneeL.y", "ElbowL.z", "ElbowR.z"):
        i = sk.param_names.index(name)
        params[:, i] = torch.where(sk.upper[i] > 0, 0.8, -0.8)
    params = params[0] + 0.02 * (params - params[0])  # a smooth little clip
    return params, _keypoints(sk, params)


def test_kinepose_loss_from_skeleton_matches_manual(sk, bent):
    params, pts = bent
    manual = kp.KinePoseLoss(sk.local_pairs, sk.global_pairs,
                             sk.target_indices(list(load_keypoint_format("h36m17").keypoints)))
    auto = kp.KinePoseLoss.from_skeleton(sk, "h36m17")
    pred = sk(params + 0.1).positions
    torch.testing.assert_close(auto(pred, pts), manual(pred, pts))
    assert float(auto(sk(params).positions, pts).abs().max()) < 1e-6
    # a format without the skeleton's names: converted to the canonical layout inside
    assert auto.keypoint_format is None
    coco = kp.KinePoseLoss.from_skeleton(sk, "coco17")
    assert coco.keypoint_format is not None and coco.keypoint_format.name == "coco17"
    g = torch.Generator().manual_seed(1)
    raw = torch.randn(6, 17, 3, generator=g, dtype=F64, requires_grad=True)
    loss = coco(pred, raw)
    torch.testing.assert_close(loss, manual(pred, to_canonical(raw, "coco17")))
    loss.sum().backward()
    assert bool(torch.isfinite(raw.grad).all())
    with pytest.raises(ValueError, match="lacks"):
        kp.KinePoseLoss.from_skeleton(sk, kp.KeypointFormat(name="tiny", keypoints=("a", "b")))


def _readme_blocks(title: str) -> list[str]:
    text = GUIDE.read_text()
    start = text.index(title)
    nxt = re.search(r"\n##+ ", text[start + len(title):])
    section = text[start:start + len(title) + (nxt.start() if nxt else len(text))]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


@pytest.mark.parametrize("title", ["### As a training loss", "## Differentiable layer"])
def test_guide_training_examples_run_as_written(title):
    blocks = _readme_blocks(title)
    assert blocks
    for code in blocks:
        exec(compile(code, f"docs/guide.md {title}", "exec"), {})


def test_plausibility_zero_for_reachable_and_grows_outside(sk, bent):
    params, pts = bent
    layer = kp.KinePoseLayer(sk, mode="frame")
    x = pts.clone().requires_grad_()
    inside = layer.plausibility_loss(x)
    assert inside.shape == (6,) and float(inside.detach().max()) < 1e-6
    inside.sum().backward()
    assert bool(torch.isfinite(x.grad).all())  # aligned vectors: finite (zero) gradient
    # bend the knees backwards (outside their ROM): the fit cannot follow
    knee = torch.tensor([sk.param_names.index("KneeR.y"), sk.param_names.index("KneeL.y")])
    outs = []
    for amount in (0.3, 0.6):
        bad = params.clone()
        bad[:, knee] = -amount * torch.sign(sk.upper[knee])
        outs.append(float(kp.ik.plausibility_loss(_keypoints(sk, bad), layer).mean()))
    assert 1e-3 < outs[0] < outs[1]


def test_plausibility_gradient_matches_finite_differences(sk, bent):
    params, pts = bent
    g = torch.Generator().manual_seed(2)
    noisy = pts + 0.02 * torch.randn(pts.shape, generator=g, dtype=F64)
    layer = kp.KinePoseLayer(sk, mode="frame")
    x = noisy.clone().requires_grad_()
    layer.plausibility_loss(x).sum().backward()
    d = torch.randn(pts.shape, generator=g, dtype=F64)
    h = 1e-6
    with torch.no_grad():
        fd = (layer.plausibility_loss(noisy + h * d).sum()
              - layer.plausibility_loss(noisy - h * d).sum()) / (2 * h)
    an = (x.grad * d).sum()
    assert abs(float(fd - an)) < 1e-5 * abs(float(fd))
    # "none" keeps only the keypoint side of the gradient, which differs
    x2 = noisy.clone().requires_grad_()
    kp.KinePoseLayer(sk, mode="frame", backward="none").plausibility_loss(x2).sum().backward()
    assert float((x2.grad - x.grad).norm()) > 1e-3 * float(x.grad.norm())


def test_rom_violation_loss(sk):
    lo, hi = joint_bounds(sk)
    assert lo.shape == (19, 3) and bool(torch.isinf(lo[0]).all())
    rest = sk.params_to_angles(sk.rest_params((2,)))
    # identity / inside: zero with finite gradients; at the bounds: zero, finite gradients
    for angles in (rest, sk.params_to_angles(sk.lower.clamp(-1, 1).expand(2, -1)),
                   sk.params_to_angles(sk.upper.clamp(-1, 1).expand(2, -1))):
        a = angles.clone().requires_grad_()
        loss = kp.ik.rom_violation_loss(a, sk)
        assert loss.shape == (2,) and float(loss.abs().max()) == 0.0
        loss.sum().backward()
        assert bool(torch.isfinite(a.grad).all())
    knee = sk.index("KneeR")
    a = rest.clone()
    a[:, knee, 1] = -0.2 * torch.sign(hi[knee, 1])
    a[:, knee, 0] = 0.1  # a fixed axis (not a DOF): held at 0
    a[:, 0] = 5.0  # the root's rotation vector is unbounded
    a.requires_grad_()
    loss = kp.ik.rom_violation_loss(a, sk)
    torch.testing.assert_close(loss, torch.full((2,), 0.04 + 0.01, dtype=F64))
    loss.sum().backward()
    assert float(a.grad[0, knee, 0]) == pytest.approx(0.2)
    assert float(a.grad[:, 0].abs().max()) == 0.0
    lin = kp.ik.rom_violation_loss(a.detach(), sk, squared=False)
    torch.testing.assert_close(lin, torch.full((2,), 0.3, dtype=F64))
    p = sk.rest_params((4,)).requires_grad_()
    assert kp.ik.rom_violation_loss(p, sk).shape == (4,)
    with pytest.raises(ValueError, match="angles"):
        kp.ik.rom_violation_loss(torch.zeros(5, 7), sk)


def test_bone_length_loss(sk, bent):
    params, pts = bent
    pairs = kp.KinePoseLoss.from_skeleton(sk, "h36m17").local_kp
    assert float(kp.ik.bone_length_loss(pts, pairs)) < 1e-10  # FK: (nearly) rigid links
    torch.testing.assert_close(kp.ik.bone_length_loss(3.0 * pts, pairs),
                               kp.ik.bone_length_loss(pts, pairs))  # scale-free
    g = torch.Generator().manual_seed(3)
    stretched = pts * (1 + 0.1 * torch.rand(6, 17, 1, generator=g, dtype=F64))
    x = stretched.clone().requires_grad_()
    loss = kp.ik.bone_length_loss(x, pairs)
    assert loss.shape == () and float(loss) > 1e-4
    loss.backward()
    assert bool(torch.isfinite(x.grad).all())
    # a zero-length link (two keypoints on top of each other) and NaN keypoints
    z = pts.clone()
    z[:, 2] = z[:, 1]
    z[0, 5] = float("nan")
    z.requires_grad_()
    loss = kp.ik.bone_length_loss(z, pairs, confidence=torch.ones(6, 17, dtype=F64))
    loss.backward()
    assert bool(torch.isfinite(loss)) and bool(torch.isfinite(z.grad).all())
    with pytest.raises(ValueError, match="pairs"):
        kp.ik.bone_length_loss(pts, torch.tensor([[0, 40]]))
