"""Losses of a 2D-to-3D lifter: MPJPE, bone length and symmetry, and the KinePose terms.

Keypoints are the canonical H36M-17 layout, root (``Hip``) first. The bone tree
:data:`PARENTS` hangs both ``Nose`` and ``Head`` from the thorax (the standard tree's
``Nose -> Head`` bone has zero length in data whose nose is the head point, e.g. Bandai).

* :func:`mpjpe` — mean per-joint position error (metres in, metres out).
* :func:`bone_lengths`, :func:`symmetry_loss` and the library's
  :func:`~kinepose_torch.ik.objective.bone_length_loss` — the common bone baseline.
* :class:`KinePoseTerms` — the KinePose losses through the differentiable
  :class:`~kinepose_torch.ik.layer.KinePoseLayer`: the chain (its DOFs and ROMs) is fitted to
  the lifter's 3D; *IK consistency* is the distance between the lifter's 3D and the fit re-posed
  by FK with the lifter's own (window-mean) lengths along :data:`REBUILD_EDGES`
  (:func:`rebuild`), metres;
  *plausibility* is the fit's residual ``L_frame``, radians. The ROMs act through the fit's
  bounds: both terms are zero exactly when the lifter's pose is one the chain reaches within
  its ROMs with constant bones.
"""

from __future__ import annotations

import torch
from torch import nn

from ..core.rotations import safe_norm
from ..core.skeleton import Skeleton
from ..ik.layer import KinePoseLayer
from ..ik.options import LayerOptions
from ..keypoints.formats import CANONICAL_NAMES

__all__ = ["PARENTS", "BONES", "SYMMETRIC_BONES", "REBUILD_PARENTS", "REBUILD_EDGES", "mpjpe",
           "pa_mpjpe", "bone_lengths", "symmetry_loss", "edge_lengths", "rebuild",
           "chain_keypoint_joints", "fit_directions", "KinePoseTerms"]

PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 8, 8, 11, 12, 8, 14, 15)
"""Parent keypoint of each canonical keypoint (-1: the root), parents before children."""

BONES = tuple((p, c) for c, p in enumerate(PARENTS) if p >= 0)
"""The 16 bones ``(parent, child)``, ordered by child."""

REBUILD_PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 8, 0, 11, 12, 0, 14, 15)
"""The tree the chain's fit re-poses keypoints along (:func:`rebuild`): :data:`PARENTS` with
the shoulders hung from the hip, as the chain's loss vectors run (its global vectors
``Pelvis -> Shoulder``; the thorax-to-shoulder direction is the clavicles', which no loss
vector constrains)."""

REBUILD_EDGES = tuple((p, c) for c, p in enumerate(REBUILD_PARENTS) if p >= 0)
"""The 16 edges ``(parent, child)`` of :data:`REBUILD_PARENTS`, ordered by child."""

_CHILD = {c: b for b, (_, c) in enumerate(BONES)}
_SIDES = ((1, 4), (2, 5), (3, 6), (14, 11), (15, 12), (16, 13))  # right / left child
SYMMETRIC_BONES = tuple((_CHILD[r], _CHILD[lft]) for r, lft in _SIDES)
"""Index pairs into :data:`BONES` of right / left bones (hip, thigh, shin, shoulder, upper
arm, forearm)."""


def mpjpe(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean per-joint position error over all leading dims and joints.

    Args:
        pred, target: ``(..., K, 3)``.
    Returns:
        Scalar, the unit of the inputs.
    """
    return (pred - target).norm(dim=-1).mean()


def pa_mpjpe(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """MPJPE after a per-pose similarity (Procrustes: rotation, scale, translation).

    Args:
        pred, target: ``(..., K, 3)``.
    Returns:
        ``(...)`` per-pose errors, the unit of the inputs.
    """
    p = pred - pred.mean(-2, keepdim=True)
    t = target - target.mean(-2, keepdim=True)
    u, s, vh = torch.linalg.svd(p.transpose(-1, -2) @ t)
    d = torch.sign(torch.linalg.det(u @ vh))
    flip = torch.ones_like(s)
    flip[..., -1] = d
    rot = u @ torch.diag_embed(flip) @ vh
    scale = (s * flip).sum(-1) / (p * p).sum((-1, -2)).clamp_min(1e-12)
    aligned = scale[..., None, None] * p @ rot
    return (aligned - t).norm(dim=-1).mean(-1)


def bone_lengths(points: torch.Tensor) -> torch.Tensor:
    """``(..., K, 3)`` keypoints -> ``(..., 16)`` lengths of :data:`BONES`."""
    idx = torch.tensor(BONES, device=points.device)
    return safe_norm(points[..., idx[:, 1], :] - points[..., idx[:, 0], :])


def symmetry_loss(points: torch.Tensor) -> torch.Tensor:
    """Mean squared relative difference of right and left bone lengths.

    Args:
        points: ``(..., K, 3)``.
    Returns:
        Scalar, dimensionless: ``mean ((l_R - l_L) / ((l_R + l_L) / 2))^2``.
    """
    length = bone_lengths(points)
    pairs = torch.tensor(SYMMETRIC_BONES, device=points.device)
    r, lft = length[..., pairs[:, 0]], length[..., pairs[:, 1]]
    return ((r - lft) / (0.5 * (r + lft)).clamp_min(1e-6)).pow(2).mean()


def edge_lengths(points: torch.Tensor) -> torch.Tensor:
    """``(..., K, 3)`` keypoints -> ``(..., 16)`` lengths of :data:`REBUILD_EDGES`."""
    idx = torch.tensor(REBUILD_EDGES, device=points.device)
    return safe_norm(points[..., idx[:, 1], :] - points[..., idx[:, 0], :])


def rebuild(directions: torch.Tensor, lengths: torch.Tensor, root: torch.Tensor
            ) -> torch.Tensor:
    """Keypoints from edge directions and lengths, walking :data:`REBUILD_EDGES` from the
    root.

    Args:
        directions: ``(..., 16, 3)`` unit vectors, parent to child.
        lengths: ``(..., 16)`` (broadcastable) edge lengths, metres (:func:`edge_lengths`).
        root: ``(..., 3)`` position of keypoint 0.
    Returns:
        ``(..., 17, 3)``.
    """
    pts: list[torch.Tensor] = [root] + [root] * len(REBUILD_EDGES)
    for b, (p, c) in enumerate(REBUILD_EDGES):
        pts[c] = pts[p] + lengths[..., b, None] * directions[..., b, :]
    return torch.stack(pts, -2)


def chain_keypoint_joints(skeleton: Skeleton) -> torch.Tensor:
    """``(17,)`` the chain joint standing for each canonical keypoint (``Nose``: the joint of
    ``Head``).

    Raises:
        ValueError: the chain lacks a joint for a keypoint other than ``Nose``.
    """
    targets = skeleton.target_indices(list(CANONICAL_NAMES)).tolist()
    joint = {k: j for j, k in enumerate(targets) if k >= 0}
    nose, head = CANONICAL_NAMES.index("Nose"), CANONICAL_NAMES.index("Head")
    joint.setdefault(nose, joint.get(head, -1))
    missing = [CANONICAL_NAMES[k] for k in range(len(CANONICAL_NAMES)) if joint.get(k, -1) < 0]
    if missing:
        raise ValueError(f"skeleton {skeleton.config.name!r}: no joint targets {missing}")
    return torch.tensor([joint[k] for k in range(len(CANONICAL_NAMES))])


def fit_directions(chain_positions: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """Unit edge directions of a fitted chain.

    Args:
        chain_positions: ``(..., J, 3)`` FK positions of the chain.
        joints: ``(17,)`` from :func:`chain_keypoint_joints`.
    Returns:
        ``(..., 16, 3)`` for :data:`REBUILD_EDGES`.
    """
    kp = chain_positions[..., joints.to(chain_positions.device), :]
    idx = torch.tensor(REBUILD_EDGES, device=kp.device)
    v = kp[..., idx[:, 1], :] - kp[..., idx[:, 0], :]
    return v / safe_norm(v)[..., None].clamp_min(1e-9)


class KinePoseTerms(nn.Module):
    """IK consistency and plausibility of lifted 3D through the differentiable layer.

    Args:
        skeleton: The chain (its DOFs and ROMs).
        options: The layer's options (default: frame mode, implicit backward, 30 LM
            iterations).
    """

    def __init__(self, skeleton: Skeleton, options: LayerOptions | None = None):
        super().__init__()
        opts = options or LayerOptions(mode="frame", backward="implicit", max_iter=30)
        self.layer = KinePoseLayer(skeleton, opts, keypoint_format="h36m17")
        self.joints: torch.Tensor
        self.register_buffer("joints", chain_keypoint_joints(skeleton), persistent=False)

    def forward(self, points: torch.Tensor, lengths: torch.Tensor | None = None
                ) -> dict[str, torch.Tensor]:
        """Fit the chain to ``points`` and measure how far they are from the fit.

        Args:
            points: ``(B, T, 17, 3)`` root-relative 3D in a Z-up frame, metres (``T`` frames
                of one sequence in ``"sequence"`` mode; any frames in ``"frame"`` mode).
            lengths: ``(B, T, 16)`` (or broadcastable) edge lengths of the rebuilt pose
                (:func:`edge_lengths`; default: the mean over ``T`` of the points' own).
        Returns:
            ``consistency`` (scalar, m: mean distance to the rebuilt fit), ``plausibility``
            (scalar, rad: the fit's mean ``L_frame``), ``rebuilt (B, T, 17, 3)``.
        """
        res = self.layer(points)
        if lengths is None:
            lengths = edge_lengths(points).mean(-2, keepdim=True)
        rebuilt = rebuild(fit_directions(res.positions, self.joints), lengths,
                          points[..., 0, :])
        return {"consistency": mpjpe(points, rebuilt), "plausibility": res.frame_loss.mean(),
                "rebuilt": rebuilt}
