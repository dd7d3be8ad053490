"""Shared cases for the solver tests: bent GT poses, exact keypoints, perturbed starts."""

import torch

from kinepose_torch.core.rotations import geodesic_angle
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.keypoints.formats import load_keypoint_format


def make_problem(sk, b=3, m=1, seed=5, noise=0.25, lam=0.0, prev=False, straight=False):
    """Bent GT poses inside the ROMs, exact keypoints, init = GT + noise (clamped)."""
    g = torch.Generator().manual_seed(seed)
    dt = sk.lower.dtype
    lo, hi = sk.lower.clone(), sk.upper.clone()
    lo[:3], hi[:3] = -1.0, 1.0
    gt = lo + (hi - lo) * (0.1 + 0.8 * torch.rand(b, 1, sk.num_params, generator=g, dtype=dt))
    if m > 1:
        gt = sk.clamp_params(gt + 0.03 * torch.randn(b, m, sk.num_params, generator=g,
                                                     dtype=dt).cumsum(1))
    if straight:
        for name in ("KneeR.y", "KneeL.y", "ElbowL.z", "ElbowR.z"):
            gt[..., sk.param_names.index(name)] = 0.0
    t = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
    kp = torch.zeros(b, m, 17, 3, dtype=dt)
    kp[..., t[t >= 0], :] = sk(gt).positions[..., t >= 0, :]
    init = sk.clamp_params(gt + noise * torch.randn(gt.shape, generator=g, dtype=dt))
    previous = None
    if prev:
        previous = sk.clamp_params(gt[:, 0] + 0.02 * torch.randn(b, sk.num_params, generator=g,
                                                                  dtype=dt))
    return build_problem(sk, kp, t, init=init, temporal_weight=lam, previous=previous), gt


def mpjas(sk, a, b):
    """Mean geodesic error of the reoriented joints (paper Eq. 12), ``(B, M)``."""
    j = torch.tensor(sk.reoriented_joints)
    return geodesic_angle(sk(a).global_rotations[..., j, :, :],
                          sk(b).global_rotations[..., j, :, :]).mean(-1)


def in_box(sk, params):
    return bool(((params >= sk.lower) & (params <= sk.upper)).all())
