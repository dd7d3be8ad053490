"""Gaps in the keypoints: which joints the data observe, and filling what they do not.

A keypoint that is NaN (a missed detection) or of zero confidence gives its loss vectors
weight 0; a whole NaN frame has no data at all. :func:`observed_joints` says, per frame and
joint, whether any loss vector that the joint turns (:func:`~.temporal_weights.crossing_vectors`)
or ends (a joint without DOFs) is observed. In the temporal modes the temporal term bridges
the rest; :func:`fill_gaps` gives those frames a start (and is the answer in frame mode):
per parameter, linear interpolation between the nearest observed frames (the root's rotation
along the geodesic), held constant before the first and after the last.
"""

from __future__ import annotations

import torch

from ..core.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from ..core.skeleton import Skeleton
from .problem import IKProblem
from .temporal_weights import crossing_vectors

__all__ = ["observed_joints", "observed_params", "nearest_frames", "fill_gaps", "bridged_frames"]


def observed_joints(problem: IKProblem) -> torch.Tensor:
    """``(B, M, J)`` bool: joint ``j`` is observed in frame ``m``.

    A joint is observed where some loss vector it turns has weight > 0 (joints that turn
    none, e.g. the wrists: a loss vector that ends at them).
    """
    sk = problem.skeleton
    pairs = torch.cat([problem.local_pairs, problem.global_pairs])
    w = torch.cat([problem.weight_local, problem.weight_global], 2)
    seen = torch.nan_to_num(w, nan=0.0) > 0  # (B, M, V)
    key = ("observed_joints", tuple(map(tuple, pairs.tolist())), str(seen.device))
    use = sk.cached(key, lambda: _joint_vectors(sk, pairs).to(seen.device))  # (J, V)
    return (seen[..., None, :] & use).any(-1)


def _joint_vectors(sk: Skeleton, pairs: torch.Tensor) -> torch.Tensor:
    """``(J, V)`` bool: the vectors whose weight observes each joint (those it turns, else
    those that end at it)."""
    cross = crossing_vectors(sk, pairs).to(pairs.device)  # (J, V)
    ends = torch.zeros_like(cross)
    ends[pairs[:, 0], torch.arange(pairs.shape[0])] = True
    ends[pairs[:, 1], torch.arange(pairs.shape[0])] = True
    return torch.where(cross.any(-1, keepdim=True), cross, ends)


def observed_params(skeleton: Skeleton, observed: torch.Tensor) -> torch.Tensor:
    """``(B, M, P)`` bool from :func:`observed_joints`: a parameter is observed where its
    (first) owner joint is."""
    owner = skeleton.cached(("param_owner", str(observed.device)), lambda: torch.tensor(
        [own[0][0] for own in skeleton.param_owners], dtype=torch.long, device=observed.device))
    return observed.index_select(-1, owner)


def nearest_frames(ok: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(..., T)`` indices of the nearest True frame at or before / at or after each frame
    (``-1`` / ``T`` where there is none), for ``ok (..., T)`` (the last dim is time)."""
    t_n = ok.shape[-1]
    idx = torch.arange(t_n, device=ok.device).expand_as(ok)
    before = torch.where(ok, idx, torch.full_like(idx, -1)).cummax(-1).values
    after = torch.where(ok, idx, torch.full_like(idx, t_n)).flip(-1).cummin(-1).values.flip(-1)
    return before, after


def fill_gaps(skeleton: Skeleton, params: torch.Tensor, observed: torch.Tensor
              ) -> torch.Tensor:
    """Parameters ``(B, M, P)`` with the unobserved ones interpolated in time.

    Euler parameters linearly between the nearest observed frames before and after; the
    root's rotation (``observed[..., 0]``) along the geodesic ``R_a exp(s log(R_a^T R_b))``;
    before the first / after the last observed frame the nearest one is held. A parameter
    never observed keeps its value.

    Args:
        skeleton: The chain.
        params: ``(B, M, P)``.
        observed: ``(B, M, P)`` bool (:func:`observed_params`).
    Returns:
        ``(B, M, P)``; ``params`` itself when there is nothing to fill (one frame, or every
        parameter observed).
    """
    b, m, p_n = params.shape
    if m == 1 or bool(observed.all()):
        return params
    t = torch.arange(m, device=params.device).expand(b, p_n, m)
    obs = observed.transpose(1, 2)  # (B, P, M)
    prev, nxt = nearest_frames(obs)
    has_prev, has_next = prev >= 0, nxt < m
    a = torch.where(has_prev, prev, torch.where(has_next, nxt, t))
    c = torch.where(has_next, nxt, a)
    span = (c - a).clamp_min(1).to(params.dtype)
    s = torch.where(c > a, (t - a).to(params.dtype) / span, torch.zeros_like(span))
    x = params.transpose(1, 2)  # (B, P, M)
    xa, xc = x.gather(-1, a), x.gather(-1, c)
    out = torch.where(obs, x, (1 - s) * xa + s * xc).transpose(1, 2).clone()
    if skeleton.joint_types[0] == "root":
        ra = rotvec_to_rotmat(xa[:, :3].transpose(1, 2))  # (B, M, 3, 3), root params 0..2
        rc = rotvec_to_rotmat(xc[:, :3].transpose(1, 2))
        rel = rotmat_to_rotvec(ra.mT @ rc) * s[:, 0, :, None]
        root = rotmat_to_rotvec(ra @ rotvec_to_rotmat(rel))
        out[..., :3] = torch.where(observed[..., :1], params[..., :3], root)
    return out


def bridged_frames(observed: torch.Tensor | None) -> int:
    """Frames in which no joint is observed (filled by the temporal term), from an ``(..., J)``
    bool mask such as :attr:`FitResult.observed` (leading dims flattened); 0 without a mask."""
    if observed is None:
        return 0
    return int((~observed.reshape(-1, observed.shape[-1]).any(-1)).sum())
