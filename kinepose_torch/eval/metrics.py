"""Evaluation metrics of the paper's assessment (Eq. 12) and diagnostics, radians unless named.

* :func:`mpjas`: Mean Per Joint Angular Separation, the screw angle of the relative rotation
  between predicted and GT joint orientations, averaged over frames and joints.
* :func:`swing_twist_error`: the same relative rotation split into swing (of a limb axis)
  and twist (about it), the ambiguity that extended limbs create.
* :func:`link_direction_error`: degrees between chain links and keypoint links (for real data,
  where no GT orientation exists); :func:`fit_quality` / :func:`quality_line`: the one quality
  figure the command line reports (its mean over frames).
* :func:`rom_violations`, :func:`frames_on_bound`, :func:`rom_report`: ROM
  box checks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from ..core.rotations import angle_between, geodesic_angle, rotmat_to_unitquat, safe_norm
from ..core.skeleton import Skeleton
from ..ik.objective import link_vectors, rom_excess

__all__ = [
    "mpjas",
    "parent_relative",
    "swing_twist_error",
    "link_twist_axes",
    "link_direction_error",
    "fit_quality",
    "quality_line",
    "QUALITY_NAME",
    "rom_violations",
    "frames_on_bound",
    "on_bound",
    "rom_report",
    "far_jumps",
]


def _joint_index(joints: Sequence[int] | torch.Tensor | None, skeleton: Skeleton | None,
                 num_joints: int, device) -> torch.Tensor:
    if joints is None:
        joints = skeleton.reoriented_joints if skeleton is not None else range(num_joints)
    idx = torch.as_tensor(list(joints) if not torch.is_tensor(joints) else joints,
                          dtype=torch.long, device=device).reshape(-1)
    if idx.numel() == 0 or int(idx.min()) < 0 or int(idx.max()) >= num_joints:
        raise ValueError(f"joints: indices must lie in [0, {num_joints}), got {idx.tolist()}")
    return idx


def _check_rot(x: torch.Tensor, name: str, joints: bool = True) -> None:
    if not torch.is_tensor(x) or x.dim() < 2 + joints or tuple(x.shape[-2:]) != (3, 3):
        shape = tuple(x.shape) if torch.is_tensor(x) else type(x).__name__
        want = "(..., J, 3, 3)" if joints else "(..., 3, 3)"
        raise ValueError(f"{name}: expected shape {want}, got {shape}")


def parent_relative(global_rotations: torch.Tensor, parents: Sequence[int]) -> torch.Tensor:
    """Each joint's frame relative to its parent's, ``G_parent^T G_j`` (root: ``G_root``).

    Args:
        global_rotations: ``(..., J, 3, 3)``.
        parents: ``J`` parent indices (-1: root).
    Returns:
        ``(..., J, 3, 3)``. The geodesic angle between two such (for the same chain) equals
        the angle between the joints' local reorientations, as the rest rotation cancels.
    """
    _check_rot(global_rotations, "global_rotations")
    if len(parents) != global_rotations.shape[-3]:
        raise ValueError(f"parents: {len(parents)} entries for "
                         f"{global_rotations.shape[-3]} joints")
    par = torch.tensor([max(p, 0) for p in parents], device=global_rotations.device)
    gp = global_rotations.index_select(-3, par)
    rel = gp.transpose(-1, -2) @ global_rotations
    is_root = torch.tensor([p < 0 for p in parents], device=global_rotations.device)
    return torch.where(is_root[:, None, None], global_rotations, rel)


def mpjas(pred_rot: torch.Tensor, gt_rot: torch.Tensor,
          joints: Sequence[int] | torch.Tensor | None = None, frame: str = "global",
          per_joint: bool = False, skeleton: Skeleton | None = None, keep_dims: int = 0
          ) -> torch.Tensor:
    """Mean Per Joint Angular Separation (paper Eq. 12), radians per joint.

    ``MPJAS_N = mean_f mean_j angle(R_pred[f, j]^T R_gt[f, j])`` over the selected joints.

    Args:
        pred_rot: ``(..., J, 3, 3)`` predicted global joint rotations (leading dims: frames,
            sequences, ...).
        gt_rot: ``(..., J, 3, 3)`` ground truth, same shape.
        joints: Joint indices to average over; default ``skeleton.reoriented_joints`` (the
            paper's N = 14 for kinepose19) when a skeleton is given, else all joints.
        frame: ``"global"``: compare the given orientations; ``"local"``: compare each
            joint's orientation relative to its parent (needs ``skeleton``), which equals
            the angle between local reorientations.
        per_joint: Return one value per selected joint (mean over frames only).
        skeleton: The chain (default joints, parents for ``frame="local"``).
        keep_dims: Number of leading dims not averaged (e.g. 1 for per-sequence values of
            ``(S, T, J, 3, 3)`` inputs).
    Returns:
        ``lead[:keep_dims]`` (scalar by default), or ``lead[:keep_dims] + (J_sel,)`` with
        ``per_joint``.
    Raises:
        ValueError: shapes differ or are not rotations, bad ``frame`` / ``joints``.
    """
    _check_rot(pred_rot, "pred_rot")
    _check_rot(gt_rot, "gt_rot")
    if pred_rot.shape != gt_rot.shape:
        raise ValueError(f"pred_rot {tuple(pred_rot.shape)} and gt_rot {tuple(gt_rot.shape)} "
                         "differ in shape")
    if frame not in ("global", "local"):
        raise ValueError(f"frame: 'global' or 'local', got {frame!r}")
    lead = pred_rot.dim() - 3
    if not 0 <= keep_dims <= lead:
        raise ValueError(f"keep_dims: must be in [0, {lead}], got {keep_dims}")
    if frame == "local":
        if skeleton is None:
            raise ValueError("skeleton: needed for frame='local' (joint parents)")
        pred_rot = parent_relative(pred_rot, skeleton.parents)
        gt_rot = parent_relative(gt_rot.to(pred_rot), skeleton.parents)
    idx = _joint_index(joints, skeleton, pred_rot.shape[-3], pred_rot.device)
    ang = geodesic_angle(pred_rot.index_select(-3, idx), gt_rot.to(pred_rot).index_select(-3, idx))
    ang = ang.reshape(ang.shape[:keep_dims] + (-1, ang.shape[-1]))  # (..., F, J_sel)
    return ang.mean(-2) if per_joint else ang.mean(dim=(-2, -1))


def _quat_parts(rel: torch.Tensor, axis: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    q = rotmat_to_unitquat(rel)  # XYZW
    v, w = q[..., :3], q[..., 3]
    a = axis / safe_norm(axis, keepdim=True).clamp_min(torch.finfo(axis.dtype).tiny)
    va = (v * a).sum(-1)
    return torch.stack([w, va], -1), v - va[..., None] * a


def swing_twist_error(pred_local: torch.Tensor, gt_local: torch.Tensor,
                      twist_axis: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Swing and twist angles of the error rotation ``E = gt^T pred``, radians.

    ``E = S @ Tw`` with ``Tw`` a rotation about ``twist_axis`` (twist) and ``S`` about an axis
    perpendicular to it (swing). With the quaternion ``(w, v)`` of ``E`` and ``a`` the unit
    axis: ``twist = 2 atan2(|v.a|, |w|)``, ``swing = 2 atan2(|v - (v.a) a|, |(w, v.a)|)``,
    both in ``[0, pi]``; ``twist + swing >= geodesic angle``, with equality when one is 0.

    Args:
        pred_local: ``(..., 3, 3)`` predicted joint rotations (e.g. local reorientations).
        gt_local: ``(..., 3, 3)`` ground truth.
        twist_axis: ``(..., 3)`` (broadcastable) twist axis in the frame of ``E`` (the joint's
            frame), e.g. its limb direction from :func:`link_twist_axes`; need not be unit.
    Returns:
        ``(swing, twist)``, each ``(...)``.
    """
    _check_rot(pred_local, "pred_local", joints=False)
    _check_rot(gt_local, "gt_local", joints=False)
    if twist_axis.shape[-1] != 3:
        raise ValueError(f"twist_axis: expected shape (..., 3), got {tuple(twist_axis.shape)}")
    rel = gt_local.to(pred_local).transpose(-1, -2) @ pred_local
    cos_part, sin_perp = _quat_parts(rel, twist_axis.to(pred_local))
    twist = 2 * torch.atan2(cos_part[..., 1].abs(), cos_part[..., 0].abs())
    swing = 2 * torch.atan2(safe_norm(sin_perp), safe_norm(cos_part))
    return swing, twist


def link_twist_axes(skeleton: Skeleton) -> torch.Tensor:
    """``(J, 3)`` unit limb axis of each joint in its rest frame: the direction to its only
    child, or to the child with a keypoint target; zero where none or ambiguous (the root).
    """
    out = torch.zeros(skeleton.num_joints, 3, dtype=skeleton.rest_offsets.dtype)
    targets = skeleton.config.targets
    kids_of: list[list[int]] = [[] for _ in range(skeleton.num_joints)]
    for c, par in enumerate(skeleton.parents):
        if par >= 0:
            kids_of[par].append(c)
    for j, kids in enumerate(kids_of):
        with_kp = [c for c in kids if skeleton.joint_names[c] in targets]
        pick = kids if len(kids) == 1 else with_kp if len(with_kp) == 1 else []
        if j > 0 and pick:
            o = skeleton.rest_offsets[pick[0]].cpu()
            out[j] = o / o.norm().clamp_min(1e-12)
    return out


def link_direction_error(positions: torch.Tensor, keypoints: torch.Tensor, skeleton: Skeleton,
                         targets: torch.Tensor, include_global: bool = False,
                         empty: float = 0.0) -> torch.Tensor:
    """Mean angle between chain links and keypoint links per frame, degrees.

    Over the skeleton's local loss vectors (and its global ones with ``include_global``);
    links with a missing (NaN) keypoint are left out.

    Args:
        positions: ``(..., J, 3)`` fitted joint positions.
        keypoints: ``(..., K, 3)`` keypoints, any scale.
        skeleton: The chain.
        targets: ``(J,)`` keypoint index per joint (:meth:`Skeleton.target_indices`).
        include_global: Also average over the global vectors.
        empty: Value of frames without any observed link (e.g. ``nan``).
    Returns:
        ``(...)`` degrees.
    """
    pairs = skeleton.local_pairs
    if include_global and skeleton.global_pairs.shape[0]:
        pairs = torch.cat([pairs, skeleton.global_pairs])
    pairs = pairs.to(positions.device)
    kp_pairs = targets.to(positions.device)[pairs]
    if bool((kp_pairs < 0).any()):
        raise ValueError("targets: every loss-vector joint needs a keypoint (-1 found)")
    tv = link_vectors(keypoints.to(positions), kp_pairs)
    ok = torch.isfinite(tv).all(-1)
    ang = angle_between(link_vectors(positions, pairs), torch.nan_to_num(tv))
    ang = torch.where(ok, ang, torch.zeros_like(ang))
    n = ok.sum(-1)
    err = torch.rad2deg(ang.sum(-1) / n.clamp_min(1))
    return torch.where(n > 0, err, torch.full_like(err, empty))


QUALITY_NAME = "mean link-direction error"
"""The name of the one fit-quality figure that ``kinepose fit`` and ``kinepose plot`` report."""


def fit_quality(positions: torch.Tensor, keypoints: torch.Tensor, skeleton: Skeleton,
                keypoint_names: Sequence[str] | None = None) -> torch.Tensor:
    """The fit-quality figure per frame: :func:`link_direction_error` over the skeleton's
    local loss vectors, degrees, NaN in frames without an observed link.

    Its mean over the observed frames (:func:`quality_line`) is what ``kinepose fit`` prints
    and stores (``link_error_deg`` in the NPZ) and what ``kinepose plot`` reports.

    Args:
        positions: ``(..., T, J, 3)`` fitted joint positions.
        keypoints: ``(..., T, K, 3)`` keypoints the fit consumed.
        skeleton: The chain.
        keypoint_names: The ``K`` names (default the canonical layout the skeleton's targets
            need: H36M-17, with the foot points for a chain with feet).
    Returns:
        ``(..., T)`` degrees.
    """
    if keypoint_names is None:
        from ..keypoints.formats import canonical_names_for

        keypoint_names = canonical_names_for(skeleton)
    targets = skeleton.target_indices(list(keypoint_names))
    return link_direction_error(positions, keypoints, skeleton, targets, empty=float("nan"))


def quality_line(per_frame) -> str:
    """``"mean link-direction error 3.75 deg"`` from :func:`fit_quality`'s ``(T,)`` output
    (the mean over frames with an observed link)."""
    x = torch.as_tensor(per_frame, dtype=torch.float64).reshape(-1)
    x = x[torch.isfinite(x)]
    value = f"{float(x.mean()):.2f} deg" if x.numel() else "n/a (no observed link)"
    return f"{QUALITY_NAME} {value}"


def rom_violations(params: torch.Tensor, skeleton: Skeleton, tol: float = 1e-6) -> torch.Tensor:
    """How far each parameter lies outside its ROM box, beyond ``tol``, radians.

    Args:
        params: ``(..., P)``.
    Returns:
        ``(..., P)``, 0 where inside ``[lower - tol, upper + tol]``.
    """
    if params.shape[-1] != skeleton.num_params:
        raise ValueError(f"params: last dim must be {skeleton.num_params}, "
                         f"got {tuple(params.shape)}")
    lo, hi = skeleton.lower.to(params), skeleton.upper.to(params)
    return torch.clamp_min(torch.maximum(lo - params, params - hi) - tol, 0.0)


def rom_report(params: torch.Tensor, skeleton: Skeleton, tol: float = 1e-4) -> list[dict]:
    """Per DOF, how far outside its ROM a motion goes (for soft-ROM fits, how far the data
    wanted to go past the walls).

    Args:
        params: ``(..., P)`` (all leading dims are frames).
        skeleton: The chain whose ROMs are the reference.
        tol: excesses up to this count as inside, radians.
    Returns:
        One dict per bounded DOF that leaves its ROM in some frame, largest excess first:
        ``name``, ``lower``, ``upper`` (radians), ``frames_outside`` (fraction),
        ``max_below`` / ``max_above`` (radians past the lower / upper bound, >= 0).
    """
    if params.shape[-1] != skeleton.num_params:
        raise ValueError(f"params: last dim must be {skeleton.num_params}, "
                         f"got {tuple(params.shape)}")
    ex = rom_excess(params, skeleton).reshape(-1, params.shape[-1])
    out = ex.abs() > tol
    rows = []
    for p, name in enumerate(skeleton.param_names):
        if not bool(out[:, p].any()):
            continue
        rows.append({"name": name, "lower": float(skeleton.lower[p]),
                     "upper": float(skeleton.upper[p]),
                     "frames_outside": float(out[:, p].to(torch.float64).mean()),
                     "max_below": float((-ex[:, p]).clamp_min(0).max()),
                     "max_above": float(ex[:, p].clamp_min(0).max())})
    return sorted(rows, key=lambda r: -max(r["max_below"], r["max_above"]))


def frames_on_bound(params: torch.Tensor, skeleton: Skeleton, tol: float = 1e-4
                    ) -> torch.Tensor:
    """Fraction of frames in which each parameter sits within ``tol`` of a finite bound.

    Args:
        params: ``(..., P)`` (all leading dims are frames).
    Returns:
        ``(P,)`` fractions in [0, 1] (0 for the unbounded root).
    """
    if params.shape[-1] != skeleton.num_params:
        raise ValueError(f"params: last dim must be {skeleton.num_params}, "
                         f"got {tuple(params.shape)}")
    on = on_bound(params, skeleton, tol)
    return on.reshape(-1, params.shape[-1]).to(params.dtype).mean(0)


def on_bound(params: torch.Tensor, skeleton: Skeleton, tol: float = 1e-4) -> torch.Tensor:
    """Whether each parameter sits within ``tol`` (radians) of a finite ROM bound.

    Args:
        params: ``(..., P)``.
    Returns:
        ``(..., P)`` bool.
    """
    if params.shape[-1] != skeleton.num_params:
        raise ValueError(f"params: last dim must be {skeleton.num_params}, "
                         f"got {tuple(params.shape)}")
    lo, hi = skeleton.lower.to(params), skeleton.upper.to(params)
    return ((params - lo).abs() <= tol) | ((hi - params).abs() <= tol)


def far_jumps(global_rotations: torch.Tensor, keypoints: torch.Tensor, skeleton: Skeleton,
              targets: torch.Tensor, rotation_deg: float = 90.0, link_deg: float = 45.0
              ) -> torch.Tensor:
    """Flips: steps where a joint's global rotation turns far while its links barely move.

    A joint's links are the local loss vectors that start at it. A step ``t -> t+1`` of
    joint ``j`` is a far jump when ``angle(G_j(t)^T G_j(t+1)) > rotation_deg`` while each of
    its keypoint links is observed in both frames and turns by less than ``link_deg``.

    Args:
        global_rotations: ``(..., T, J, 3, 3)`` fitted joint frames.
        keypoints: ``(..., T, K, 3)`` the keypoints (NaN = missing).
        skeleton: The chain.
        targets: ``(J,)`` keypoint index per joint (:meth:`Skeleton.target_indices`).
        rotation_deg, link_deg: the two thresholds, degrees.
    Returns:
        ``(..., T-1, J)`` bool (False for joints without a link).
    """
    pairs = skeleton.local_pairs.to(keypoints.device)
    kp_pairs = targets.to(keypoints.device)[pairs]
    tv = link_vectors(keypoints, kp_pairs)
    ok = torch.isfinite(tv).all(-1)
    tv = torch.nan_to_num(tv)
    move = angle_between(tv[..., 1:, :, :], tv[..., :-1, :, :])  # (..., T-1, L)
    calm_link = ok[..., 1:, :] & ok[..., :-1, :] & (move < math.radians(link_deg))
    owner = pairs[:, 0][None, :] == torch.arange(skeleton.num_joints,
                                                 device=pairs.device)[:, None]  # (J, L)
    calm = ~((~calm_link)[..., None, :] & owner).any(-1) & owner.any(-1)  # (..., T-1, J)
    turn = geodesic_angle(global_rotations[..., 1:, :, :, :],
                          global_rotations[..., :-1, :, :, :].to(global_rotations))
    return calm & (turn > math.radians(rotation_deg))
