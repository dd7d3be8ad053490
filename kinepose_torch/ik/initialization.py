"""Analytic swing(-and-twist) initialisation from link directions.

Direction-only IK is non-convex: where the solver starts decides which minimum it reaches.
This module computes a good start for every frame at once, top-down through the tree (a
Python loop over joints, batched over frames):

* each joint's rotation is the weighted Wahba / Kabsch fit of its rest link vectors to the
  target directions of the loss vectors that start at it (the root uses the local and global
  vectors from the pelvis), regularised towards "no rotation" so that a single vector gives
  the minimal (swing) rotation;
* a joint followed by a 1-DOF hinge whose ROM is one-signed (knee, elbow) also aligns the
  hinge axis with the normal of the two target links' plane — this fixes the twist of a
  bent limb analytically; for a nearly straight limb (twist ambiguous) the weight fades out;
* the rotation is projected onto the joint's DOFs (exact optimal angle for 1-DOF joints,
  Cardan angles with non-DOF axes zeroed otherwise) and clamped into its ROM.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..core.rotations import euler_to_rotmat, euler_twin, rotmat_to_euler, rotmat_to_rotvec
from ..core.skeleton import Skeleton
from ..kernels.convert import from_np, to_np64
from ..kernels.support import use_numba
from ..kernels.tables import chain_tables

__all__ = ["analytic_init", "hinge_links", "HINGE_SIN_STRAIGHT", "HINGE_SIN_BENT"]

_REG = 1e-3  # weight of the "no rotation" regulariser
_GLOBAL_W = 0.5  # weight of global (root-stemming) vectors in the root's fit
_GLOBAL_PATH_ROM = 0.5  # rad: global vectors whose path can bend more than this are skipped
# hinge-plane weight ramps with the bend, |a x b| = sin(angle) of the two unit target links:
#: Hinge-plane weight 0 up to this sine of the bend (~1.7 deg: a straight limb, twist ambiguous)
HINGE_SIN_STRAIGHT = 0.03
#: Full hinge-plane weight from this sine of the bend (~8.6 deg)
HINGE_SIN_BENT = 0.15


def _plan(sk: Skeleton) -> list[dict]:
    """Per joint: which loss vectors constrain it (pure Python, from the skeleton)."""
    rest_pos = sk.rest_positions.double()
    rest_rot = sk.rest_rotations.double()
    local = [tuple(map(int, p)) for p in sk.local_pairs.tolist()]
    glob = [tuple(map(int, p)) for p in sk.global_pairs.tolist()]
    plans: list[dict] = []
    for j in range(sk.num_joints):
        if not bool(sk.dof_mask[j].any()):
            plans.append({})
            continue
        frame = rest_rot[j]
        cons = []  # (kind, index, rest vector in j's rest frame, weight)
        for li, (a, b) in enumerate(local):
            if a == j:
                cons.append(("local", li, frame.T @ (rest_pos[b] - rest_pos[a]), 1.0))
        if sk.parents[j] < 0:
            for gi, (a, b) in enumerate(glob):
                if a == j and _path_rom(sk, a, b) <= _GLOBAL_PATH_ROM:
                    cons.append(("global", gi, frame.T @ (rest_pos[b] - rest_pos[a]), _GLOBAL_W))
        hinge = None
        own = [c for c in cons if c[0] == "local"]
        if len(own) == 1 and int(sk.dof_mask[j].sum()) >= 2:
            c = local[own[0][1]][1]
            dofs = sk.dof_mask[c].nonzero().flatten().tolist()
            nxt = [li for li, (a, _) in enumerate(local) if a == c]
            if sk.parents[c] == j and len(dofs) == 1 and nxt:
                k = sk.param_index[c, dofs[0]]
                lo, hi = float(sk.lower[k]), float(sk.upper[k])
                sign = 1.0 if lo >= 0 < hi else (-1.0 if hi <= 0 > lo else 0.0)
                if sign != 0.0:
                    axis = (frame.T @ rest_rot[c])[:, dofs[0]]
                    hinge = (own[0][1], nxt[0], axis, sign)
        plans.append({"cons": cons, "hinge": hinge})
    return plans


def hinge_links(sk: Skeleton) -> list[tuple[int, int, int]]:
    """Limbs whose twist the init takes from the plane of two links (hip + knee, shoulder +
    elbow): ``(parent joint of the limb, upper local vector, lower local vector)`` each."""
    plans = sk.cached("analytic_init_plan", lambda: _plan(sk))
    return [(int(sk.parents[j]), int(p["hinge"][0]), int(p["hinge"][1]))
            for j, p in enumerate(plans) if p and p["hinge"] is not None]


def _path_rom(sk: Skeleton, a: int, b: int) -> float:
    """Largest total rotation the joints strictly between ``a`` and ``b`` can add (rad)."""
    total, j = 0.0, sk.parents[b]
    while j >= 0 and j != a:
        for k in sk.param_index[j][sk.dof_mask[j]].tolist():
            total += max(abs(float(sk.lower[k])), abs(float(sk.upper[k])))
        j = sk.parents[j]
    return total


def _kabsch(v: torch.Tensor, t: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Rotation ``(..., 3, 3)`` minimising ``sum w |R v - t|^2 + reg |R - I|^2``.

    Args:
        v: ``(C, 3)`` rest vectors; t: ``(..., C, 3)`` targets (same frame); w: ``(..., C)``.
    """
    import roma  # on first use (it loads torch._dynamo)

    m = torch.einsum("...c,cj,...ci->...ij", w, v, t)  # sum_c w_c t_c v_c^T
    return roma.special_procrustes(m + _REG * torch.eye(3, dtype=m.dtype, device=m.device))


def _unit(x: torch.Tensor) -> torch.Tensor:
    return x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)


@torch.no_grad()
def analytic_init(skeleton: Skeleton, target_local: torch.Tensor, weight_local: torch.Tensor,
                  target_global: torch.Tensor, weight_global: torch.Tensor,
                  backend: str = "auto") -> torch.Tensor:
    """Initial parameters from target link directions.

    Args:
        skeleton: The chain.
        target_local: ``(..., L, 3)`` unit target directions of the local loss vectors.
        weight_local: ``(..., L)`` their weights (0 = missing).
        target_global: ``(..., A, 3)`` unit target directions of the global vectors.
        weight_global: ``(..., A)`` their weights.
        backend: ``"auto"`` (the numba kernel of :mod:`kinepose_torch.kernels.analytic_init`
            for CPU tensors when numba is installed, else torch), ``"torch"`` or
            ``"numba"``; the same result (the kernel computes in float64).
    Returns:
        ``(..., P)`` parameters inside the ROM box.
    Raises:
        ValueError: unknown ``backend``, or ``"numba"`` without numba or on a CUDA tensor.
    """
    cpu = target_local.device.type == "cpu"
    if use_numba(backend, cpu, "setup", "analytic_init"):
        return _numba_init(skeleton, target_local, weight_local, target_global, weight_global)
    return _torch_init(skeleton, target_local, weight_local, target_global, weight_global)


def _numba_init(skeleton: Skeleton, target_local: torch.Tensor, weight_local: torch.Tensor,
                target_global: torch.Tensor, weight_global: torch.Tensor) -> torch.Tensor:
    from ..kernels.analytic_init import init_frames

    tabs = skeleton.cached("analytic_init_tables", lambda: _tables(skeleton))
    batch = target_local.shape[:-2]
    n = math.prod(batch)
    l_n, a_n = target_local.shape[-2], target_global.shape[-2]
    ang = np.empty((n, skeleton.num_joints, 3))
    init_frames(to_np64(target_local, (n, l_n, 3)), to_np64(weight_local, (n, l_n)),
                to_np64(target_global, (n, a_n, 3)), to_np64(weight_global, (n, a_n)), tabs, ang)
    angles = from_np(ang, target_local.dtype, batch + ang.shape[1:])
    return skeleton.clamp_params(skeleton.angles_to_params(angles))


def _tables(sk: Skeleton) -> tuple:
    """The kernel's tables (:mod:`kinepose_torch.kernels.analytic_init`): the chain's
    (:func:`~kinepose_torch.kernels.tables.chain_tables`) and the per-joint plan."""
    plans = sk.cached("analytic_init_plan", lambda: _plan(sk))
    chain = chain_tables(sk)
    j_n = sk.num_joints
    kind = np.zeros(j_n, dtype=np.int64)
    src = np.zeros(j_n, dtype=np.int64)
    cs = np.zeros(j_n + 1, dtype=np.int64)
    c_src: list[int] = []
    c_idx: list[int] = []
    c_vec: list[list[float]] = []
    c_w: list[float] = []
    h_on = np.zeros(j_n, dtype=np.bool_)
    h_i1 = np.zeros(j_n, dtype=np.int64)
    h_i2 = np.zeros(j_n, dtype=np.int64)
    h_axis = np.zeros((j_n, 3))
    h_sign = np.zeros(j_n)
    dof = sk.dof_mask.cpu().numpy().astype(np.bool_)
    lo, hi = np.zeros((j_n, 3)), np.zeros((j_n, 3))
    lower, upper = sk.lower.double().cpu().numpy(), sk.upper.double().cpu().numpy()
    pidx = chain.param_index
    eq = np.zeros((j_n, 6), dtype=np.int64)
    one_axis = np.zeros(j_n, dtype=np.int64)
    done: dict[str, int] = {}
    for j in range(j_n):
        eq[j] = _euler_constants(sk.euler_orders[j])
        for a in range(3):
            if dof[j, a]:
                lo[j, a], hi[j, a] = lower[pidx[j, a]], upper[pidx[j, a]]
        plan, group = plans[j], sk.config.joints[j].dof_group
        if plan and group in done:
            kind[j], src[j] = 4, done[group]
        elif plan and plan["cons"]:
            dofs = np.flatnonzero(dof[j])
            kind[j] = 1 if sk.parents[j] < 0 and sk.joint_types[0] == "root" else (
                2 if len(dofs) == 1 else 3)
            one_axis[j] = dofs[0] if len(dofs) == 1 else 0
            for kd, idx, v, w in plan["cons"]:
                c_src.append(0 if kd == "local" else 1)
                c_idx.append(idx)
                c_vec.append([float(x) for x in v])
                c_w.append(float(w))
            if plan["hinge"] is not None:
                i1, i2, axis, sign = plan["hinge"]
                h_on[j], h_i1[j], h_i2[j], h_sign[j] = True, i1, i2, sign
                h_axis[j] = axis.double().numpy()
            if group is not None:
                done[group] = j
        cs[j + 1] = len(c_src)
    return (kind, chain.parents, src, chain.rest_local, cs,
            np.array(c_src, dtype=np.int64), np.array(c_idx, dtype=np.int64),
            np.array(c_vec, dtype=np.float64).reshape(-1, 3), np.array(c_w, dtype=np.float64),
            h_on, h_i1, h_i2, h_axis, h_sign, dof, lo, hi,
            chain.fixed, chain.euler_axes, chain.intrinsic, eq, one_axis)


def _euler_constants(order: str) -> list[int]:
    """roma's quaternion-to-Euler constants of an order: i, j, k, symmetric, sign,
    extrinsic."""
    extrinsic = order.islower()
    conv = order if extrinsic else order.lower()[::-1]
    i, j, k = ("xyz".index(c) for c in conv)
    symmetric = i == k
    if symmetric:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2
    return [i, j, k, int(symmetric), sign, int(extrinsic)]


def _torch_init(skeleton: Skeleton, target_local: torch.Tensor, weight_local: torch.Tensor,
                target_global: torch.Tensor, weight_global: torch.Tensor) -> torch.Tensor:
    """The torch implementation (the reference; CUDA)."""
    plans = skeleton.cached("analytic_init_plan", lambda: _plan(skeleton))
    dt, dev = target_local.dtype, target_local.device
    batch = target_local.shape[:-2]
    J = skeleton.num_joints
    eye = torch.eye(3, dtype=dt, device=dev)
    g: list[torch.Tensor] = []  # global frames after rotation, per joint
    angles = torch.zeros(batch + (J, 3), dtype=dt, device=dev)
    rest_local = skeleton.rest_local_rotations.to(dt)
    done_groups: dict[str, torch.Tensor] = {}
    for j in range(J):
        p = skeleton.parents[j]
        frame = rest_local[j] if p < 0 else g[p] @ rest_local[j]  # frame before R_j
        plan = plans[j]
        rot = eye.expand(batch + (3, 3))
        group = skeleton.config.joints[j].dof_group
        if plan and group in done_groups:
            angles[..., j, :] = done_groups[group]
            rot = _local_rotation(skeleton, j, angles[..., j, :])
        elif plan and plan["cons"]:
            vs, ts, ws = [], [], []
            for kind, idx, v, w in plan["cons"]:
                tgt = target_local if kind == "local" else target_global
                wt = weight_local if kind == "local" else weight_global
                vs.append(v.to(dt).to(dev))
                ts.append(tgt[..., idx, :])
                ws.append(wt[..., idx] * w)
            if plan["hinge"] is not None:
                i1, i2, axis, sign = plan["hinge"]
                n = torch.linalg.cross(target_local[..., i1, :], target_local[..., i2, :])
                s = n.norm(dim=-1)
                bend = (s - HINGE_SIN_STRAIGHT) / (HINGE_SIN_BENT - HINGE_SIN_STRAIGHT)
                ramp = bend.clamp(0, 1) * weight_local[..., i1] * weight_local[..., i2]
                vs.append(axis.to(dt).to(dev))
                ts.append(sign * _unit(n))
                ws.append(ramp)
            v = torch.stack(vs)  # (C, 3)
            t = torch.stack(ts, dim=-2)  # (..., C, 3) global
            t = (frame.transpose(-1, -2) @ t.transpose(-1, -2)).transpose(-1, -2)
            w = torch.stack(ws, dim=-1)
            rot = _kabsch(v, t, w)
            if p < 0 and skeleton.joint_types[0] == "root":
                angles[..., j, :] = rotmat_to_rotvec(rot)
            else:
                angles[..., j, :] = _project(skeleton, j, rot, v, t, w)
                rot = _local_rotation(skeleton, j, angles[..., j, :])
            if group is not None:
                done_groups[group] = angles[..., j, :].clone()
        g.append(frame @ rot)
    return skeleton.clamp_params(skeleton.angles_to_params(angles))


def _local_rotation(sk: Skeleton, j: int, xyz: torch.Tensor) -> torch.Tensor:
    """Local rotation ``(..., 3, 3)`` of Euler joint ``j`` from its x, y, z angles ``(..., 3)``
    (one joint only: the init must not rebuild every joint's rotation for each joint)."""
    order = sk.euler_orders[j]
    sel = torch.tensor(["xyz".index(c) for c in order.lower()], device=xyz.device)
    return euler_to_rotmat(xyz.index_select(-1, sel), order)


def _project(sk: Skeleton, j: int, rot: torch.Tensor, v: torch.Tensor, t: torch.Tensor,
             w: torch.Tensor) -> torch.Tensor:
    """Joint ``j``'s angles ``(..., 3)`` (x, y, z) for a desired local rotation, in ROM."""
    dofs = sk.dof_mask[j].nonzero().flatten().tolist()
    lo = torch.zeros(3, dtype=rot.dtype, device=rot.device)
    hi = torch.zeros(3, dtype=rot.dtype, device=rot.device)
    for a in dofs:
        k = sk.param_index[j, a]
        lo[a], hi[a] = sk.lower[k], sk.upper[k]
    fixed = sk.fixed_values[j].to(rot)
    if len(dofs) == 1:
        a = dofs[0]
        e = torch.zeros(3, dtype=rot.dtype, device=rot.device)
        e[a] = 1.0
        vp = v - (v @ e)[:, None] * e  # (C, 3) components perpendicular to the axis
        tp = t - (t @ e)[..., None] * e
        num = (w * (torch.linalg.cross(vp.expand_as(tp), tp) @ e)).sum(-1)
        den = (w * (vp * tp).sum(-1)).sum(-1)
        ang = fixed.expand(rot.shape[:-2] + (3,)).clone()
        ang[..., a] = torch.atan2(num, den)
        return _clamp_axes(ang, lo, hi, dofs, fixed)
    order = sk.euler_orders[j]
    eul = rotmat_to_euler(rot, order)  # in order's letters
    cands = []
    for cand in (eul, euler_twin(eul)):
        xyz = torch.zeros_like(cand)
        for i, c in enumerate(order.lower()):
            xyz[..., "xyz".index(c)] = cand[..., i]
        xyz = _clamp_axes(xyz, lo, hi, dofs, fixed)
        r = _local_rotation(sk, j, xyz)
        cands.append((xyz, ((r - rot) ** 2).sum((-1, -2))))
    (first, first_err), (twin, twin_err) = cands
    return torch.where((twin_err < first_err)[..., None], twin, first)


def _clamp_axes(ang: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor, dofs: list[int],
                fixed: torch.Tensor) -> torch.Tensor:
    out = fixed.expand(ang.shape).clone()
    for a in dofs:
        out[..., a] = ang[..., a].clamp(float(lo[a]), float(hi[a]))
    return out
