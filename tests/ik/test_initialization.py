"""Analytic swing/twist initialisation."""

from __future__ import annotations

import pytest
import torch

from kinepose_torch.core.rotations import geodesic_angle
from kinepose_torch.ik.initialization import analytic_init
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.kernels import numba_available
from tests.conftest import random_params


def _bent(skeleton, shape, gen):
    p = random_params(skeleton, shape, gen, margin=0.05)
    names = skeleton.param_names
    for n in ("KneeR.y", "KneeL.y", "ElbowR.z"):
        p[..., names.index(n)] = p[..., names.index(n)].clamp(min=0.5)
    p[..., names.index("ElbowL.z")] = p[..., names.index("ElbowL.z")].clamp(max=-0.5)
    return p


def _problem(skeleton, params, make_keypoints, scale=1.0):
    kp = make_keypoints(skeleton, params, scale)
    t = skeleton.target_indices(list(__import__("kinepose_torch").load_keypoint_format(
        "h36m17").keypoints))
    return build_problem(skeleton, kp.reshape((-1, 1) + kp.shape[-2:]), t)


def test_legs_recovered_on_bent_poses(skeleton, make_keypoints, gen):
    gt = _bent(skeleton, (64,), gen)
    prob = _problem(skeleton, gt, make_keypoints, scale=731.0)  # scale-free
    init = analytic_init(skeleton, prob.target_local, prob.weight_local, prob.target_global,
                         prob.weight_global)[:, 0]
    err = geodesic_angle(skeleton(init).global_rotations, skeleton(gt).global_rotations)
    legs = [skeleton.index(n) for n in ("HipR", "KneeR", "HipL", "KneeL")]
    # the root is fitted from hips + spine + shoulders: its error comes from the small spine
    # and clavicle DOFs that the init leaves at rest; bent legs are then nearly exact
    assert err[:, 0].mean() < 0.05
    assert err[:, legs].mean() < 0.02
    arms = [skeleton.index(n) for n in ("ShoulderL", "ElbowL", "ShoulderR", "ElbowR")]
    assert err[:, arms].mean() < 0.15


def test_inside_rom_and_batch_shapes(skeleton, make_keypoints, gen):
    gt = _bent(skeleton, (2, 3), gen)
    prob = _problem(skeleton, gt, make_keypoints)
    tl = prob.target_local.reshape(2, 3, -1, 3)
    tg = prob.target_global.reshape(2, 3, -1, 3)
    init = analytic_init(skeleton, tl, prob.weight_local.reshape(2, 3, -1), tg,
                         prob.weight_global.reshape(2, 3, -1))
    assert init.shape == (2, 3, skeleton.num_params)
    assert torch.all(init >= skeleton.lower - 1e-12) and torch.all(init <= skeleton.upper + 1e-12)
    flat = analytic_init(skeleton, prob.target_local[:, 0], prob.weight_local[:, 0],
                         prob.target_global[:, 0], prob.weight_global[:, 0])
    torch.testing.assert_close(flat.reshape(2, 3, -1), init)


def _init(skeleton, kp):
    t = skeleton.target_indices(list(__import__("kinepose_torch").load_keypoint_format(
        "h36m17").keypoints))
    prob = build_problem(skeleton, kp[:, None], t)
    return analytic_init(skeleton, prob.target_local, prob.weight_local, prob.target_global,
                         prob.weight_global)[:, 0]


def test_missing_keypoints_only_change_their_chain(skeleton, make_keypoints, gen):
    """A missing keypoint changes only the joints whose loss vectors use it; a joint left
    without any vector starts at rest, every other joint's start is unchanged."""
    gt = _bent(skeleton, (8,), gen)
    kp = make_keypoints(skeleton, gt)
    full = _init(skeleton, kp)
    kp[:4, 13] = float("nan")  # left wrist missing
    kp[4:, 2] = float("nan")  # right knee missing
    init = _init(skeleton, kp)
    names = skeleton.param_names

    def cols(*joints):
        return [i for i, n in enumerate(names) if n.split(".")[0] in joints]

    left_arm, right_leg = cols("ShoulderL", "ElbowL"), cols("HipR", "KneeR")
    rest = skeleton.rest_params()
    keep = [i for i in range(len(names)) if i not in left_arm]
    torch.testing.assert_close(init[:4, keep], full[:4, keep], rtol=0, atol=0)
    keep = [i for i in range(len(names)) if i not in right_leg]
    torch.testing.assert_close(init[4:, keep], full[4:, keep], rtol=0, atol=0)
    elbow = cols("ElbowL")
    torch.testing.assert_close(init[:4, elbow], rest[elbow].expand(4, -1), rtol=0, atol=0)
    torch.testing.assert_close(init[4:, right_leg], rest[right_leg].expand(4, -1), rtol=0,
                               atol=0)
    # the left shoulder still has its upper-arm vector: its swing follows the data
    up = skeleton.index("ElbowL")
    fk_init, fk_gt = skeleton(init[:4]).positions, skeleton(gt[:4]).positions
    sh = skeleton.parents[up]
    d_init = torch.nn.functional.normalize(fk_init[:, up] - fk_init[:, sh], dim=-1)
    d_gt = torch.nn.functional.normalize(fk_gt[:, up] - fk_gt[:, sh], dim=-1)
    assert float((d_init * d_gt).sum(-1).min()) > 0.99


def test_float32(skeleton, make_keypoints, gen):
    sk32 = __import__("kinepose_torch").load_skeleton(dtype=torch.float32)
    gt = _bent(skeleton, (16,), gen)
    prob = _problem(sk32, gt.float(), make_keypoints)
    init = analytic_init(sk32, prob.target_local, prob.weight_local, prob.target_global,
                         prob.weight_global)
    ref = _init(skeleton, make_keypoints(skeleton, gt))
    assert init.dtype == torch.float32
    torch.testing.assert_close(init[:, 0].double(), ref, rtol=0, atol=1e-4)


def _orders_chain(orders: dict[str, str]):
    """kinepose19 with other Euler orders on some joints (the kernel's general paths)."""
    from kinepose_torch.core.config import load_skeleton_config, parse_skeleton_config
    from kinepose_torch.core.skeleton import Skeleton

    d = load_skeleton_config("kinepose19").to_dict()
    for j in d["joints"]:
        j["euler"] = orders.get(j["name"], j["euler"])
    return Skeleton(parse_skeleton_config(d), dtype=torch.float64)


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
@pytest.mark.parametrize("orders", [{}, {"SpineLow": "ZXY", "SpineUp": "ZXY", "ShoulderL": "yzx",
                                         "HipR": "XZY", "Neck": "zyx", "ShoulderR": "YXZ"}],
                         ids=["kinepose19", "other_orders"])
def test_numba_kernel_equals_torch(orders, make_keypoints, gen):
    """The numba kernel gives the torch implementation's answer (float64, to 1e-9): random
    and bent poses, missing keypoints and confidences, a frame without any data."""
    sk = _orders_chain(orders)
    gt = torch.cat([random_params(sk, (48,), gen), _bent(sk, (48,), gen)])
    kp = make_keypoints(sk, gt)
    kp[::7, 13] = float("nan")
    kp[3::11, :4] = float("nan")
    kp[5] = float("nan")
    conf = torch.rand(kp.shape[:-1], generator=gen, dtype=torch.float64)
    t = sk.target_indices(list(__import__("kinepose_torch").load_keypoint_format(
        "h36m17").keypoints))
    for c in (None, conf):
        prob = build_problem(sk, kp[:, None], t, None if c is None else c[:, None])
        args = (prob.target_local, prob.weight_local, prob.target_global, prob.weight_global)
        ref = analytic_init(sk, *args, backend="torch")
        got = analytic_init(sk, *args, backend="numba")
        assert got.shape == ref.shape and got.dtype == ref.dtype
        torch.testing.assert_close(got, ref, rtol=0, atol=1e-9)
    sk32 = __import__("kinepose_torch").load_skeleton(dtype=torch.float32)
    prob = build_problem(sk32, kp[:, None].float(), t.to(torch.long))
    args = (prob.target_local, prob.weight_local, prob.target_global, prob.weight_global)
    if not orders:
        torch.testing.assert_close(analytic_init(sk32, *args, backend="numba"),
                                   analytic_init(sk32, *args, backend="torch"),
                                   rtol=0, atol=1e-4)


def test_backend_checked(skeleton):
    z = torch.zeros(1, skeleton.local_pairs.shape[0], 3, dtype=torch.float64)
    w = torch.zeros(1, skeleton.local_pairs.shape[0], dtype=torch.float64)
    zg = torch.zeros(1, skeleton.global_pairs.shape[0], 3, dtype=torch.float64)
    wg = torch.zeros(1, skeleton.global_pairs.shape[0], dtype=torch.float64)
    with pytest.raises(ValueError, match="backend"):
        analytic_init(skeleton, z, w, zg, wg, backend="fast")
    # no data at all: the rest pose (clamped) on both paths
    rest = skeleton.rest_params((1,))
    torch.testing.assert_close(analytic_init(skeleton, z, w, zg, wg, backend="torch"), rest)
    if numba_available():
        torch.testing.assert_close(analytic_init(skeleton, z, w, zg, wg, backend="numba"),
                                   rest)
