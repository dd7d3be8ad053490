"""Kinematics and analytic Jacobian of the LM solver (:mod:`.lm`): one FK pass per iteration.

:class:`LMLayout` holds the constant sparsity structure of a chain and its loss vectors (which
``(loss vector, Jacobian column)`` pairs are nonzero, gathers into a dense ``J^T``, the angle
selection of the temporal residuals), built once per skeleton, device and dtype
(:meth:`LMLayout.of`); :func:`evaluate_frames` evaluates FK, the weighted chordal residuals
``(N, V, 3)``, the geometric Jacobian (columns: global-frame root increment, then the Euler
parameters) and the per-frame normal equations ``J^T J``, ``J^T r`` for ``N`` frames at once,
without autograd, into a :class:`FrameEvaluation`. Re-exported by :mod:`.lm`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ....core.rotations import euler_axis_frames, rotvec_to_rotmat
from ...problem import IKProblem

__all__ = ["LMLayout", "FrameEvaluation", "evaluate_frames", "lm_state", "root_jinv"]


class LMLayout:
    """Constant Jacobian structure of a problem's chain and loss vectors.

    Jacobian columns: the 3 root axes (global frame), then one per owner ``(joint, axis)`` of
    every Euler parameter (shared DOF groups have several). Only the ``K`` pairs (loss
    vector, column) whose joint moves the vector are computed: pair ``k`` differentiates
    vector ``pair_vector[k]`` by the angular axis ``pair_axis[k]`` (row ``3 * joint +
    axis``), whose lever is ``positions[pair_to[k]] - positions[pair_from[k]]``.

    Attributes:
        pairs: ``(V, 2)`` joint pairs of the loss vectors (local, then global).
        num_local, num_vectors, num_pairs: ``L``, ``V`` and ``K``.
        pair_vector, pair_axis, pair_from, pair_to: ``(K,)`` long, see above.
        column_gather: ``(P * V,)`` long, pair (or ``K`` = a zero row) of each entry of the
            dense ``J^T``; ``shared_column_gather`` the second owner's (shared DOF groups),
            or None.
        is_local: ``(V,)`` bool, local (Eq. 6) or global (Eq. 7) vector.
        angle_select: ``(3J, P)`` 0/1, per-joint angle rows to parameters (root rows zero:
            the root's temporal Jacobian is :attr:`FrameEvaluation.root_angle_jacobian`).
        root_rest: ``(3, 3)`` the root's rest rotation; ``root_identity`` whether it is I.
        euler_groups: per Euler order ``(order, joints, axes, back)``, ``back`` the inverse
            of ``axes`` (see :attr:`~kinepose_torch.core.skeleton.Skeleton.euler_groups`).
        all_xyz: every Euler joint uses ``"xyz"`` (the fast rotation path).
        euler_inverse: ``(J,)`` grouped order back to joint order.

    Args:
        problem: Any :class:`IKProblem` of the chain (only its skeleton, pairs, device and
            dtype are used).
    """

    @classmethod
    def of(cls, problem: IKProblem) -> LMLayout:
        """The layout of ``problem``, built once per skeleton, pairs, device and dtype
        (cached with :meth:`~kinepose_torch.core.skeleton.Skeleton.cached`)."""
        pairs = torch.cat([problem.local_pairs, problem.global_pairs]).tolist()
        key = ("lm_layout", str(problem.init.device), problem.init.dtype,
               int(problem.local_pairs.shape[0]), tuple(map(tuple, pairs)))
        return problem.skeleton.cached(key, lambda: cls(problem))

    def __init__(self, problem: IKProblem):
        sk = problem.skeleton
        if sk.joint_types[0] != "root":
            raise ValueError(f"solve_lm: the first joint {sk.joint_names[0]!r} must be of type "
                             f"'root' (a free rotation), got {sk.joint_types[0]!r}; use "
                             "method='lbfgs' or 'slsqp' for chains with a constrained root")
        dev = problem.init.device
        pairs = torch.cat([problem.local_pairs, problem.global_pairs]).long().cpu()
        self.num_local = int(problem.local_pairs.shape[0])
        self.num_vectors = v_n = int(pairs.shape[0])
        j_n, p_n = sk.num_joints, sk.num_params
        anc: list[set[int]] = [set() for _ in range(j_n)]  # strict ancestors
        for j in range(j_n):
            k = sk.parents[j]
            while k >= 0:
                anc[j].add(k)
                k = sk.parents[k]
        cols = [(0, a, a) for a in range(3)] + [
            (j, a, p) for p, own in enumerate(sk.param_owners) if p >= 3 for j, a in own]
        vec: list[int] = []
        axis: list[int] = []
        frm: list[int] = []
        to: list[int] = []
        slot_of: dict[int, list[int]] = {}
        for v in range(v_n):
            a, b = int(pairs[v, 0]), int(pairs[v, 1])
            for j, ax, p in cols:
                sa, sb = j in anc[a], j in anc[b]
                if not (sa or sb):
                    continue
                # lever = p_b - p_a (both move or j == a), p_b - p_j, or p_j - p_a
                slot_of.setdefault(p * v_n + v, []).append(len(vec))
                vec.append(v)
                axis.append(3 * j + ax)
                to.append(b if sb else j)
                frm.append(a if sa or j == a else j)
        self.num_pairs = k_n = len(vec)
        # dense J^T (N, P, V, 3) = gather of du padded with a zero row (index k_n); shared
        # DOF groups: a second gather for their second owner
        g1, g2 = [k_n] * (p_n * v_n), [k_n] * (p_n * v_n)
        for slot, ks in slot_of.items():
            g1[slot] = ks[0]
            if len(ks) > 1:
                g2[slot] = ks[1]
            if len(ks) > 2:
                raise ValueError("dof groups of more than two joints are not supported by solve_lm")

        def long(x: list[int]) -> torch.Tensor:
            return torch.tensor(x, dtype=torch.long, device=dev)

        self.pairs = pairs.to(dev)
        self.pair_vector, self.pair_axis = long(vec), long(axis)
        self.pair_from, self.pair_to = long(frm), long(to)
        self.column_gather = long(g1)
        self.shared_column_gather = long(g2) if any(i < k_n for i in g2) else None
        self.is_local = (torch.arange(v_n, device=dev) < self.num_local)
        # angle rows -> params (temporal residuals); root rows handled by the root Jacobian
        pidx = sk.param_index.reshape(-1).clone().cpu()
        pidx[:3] = p_n
        sel = torch.zeros(3 * j_n, p_n + 1, dtype=torch.float64)
        sel[torch.arange(3 * j_n), pidx] = 1.0
        dt = problem.init.dtype
        self.angle_select = sel[:, :p_n].to(device=dev, dtype=dt)
        self.root_rest = sk.rest_local_rotations[0].to(device=dev, dtype=dt)
        self.root_identity = bool(torch.equal(self.root_rest, torch.eye(3, dtype=dt, device=dev)))
        self.euler_groups = [
            (g.order, g.joints.to(dev), g.axes.to(dev),
             long([g.order.lower().index(c) for c in "xyz"])) for g in sk.euler_groups]
        self.all_xyz = [g[0] for g in self.euler_groups] == ["xyz"]
        self.euler_inverse = sk.euler_inverse.to(dev)


@dataclass
class FrameEvaluation:
    """FK, residuals and per-frame normal equations at ``N`` frames' parameters
    (:func:`evaluate_frames`). Jacobian columns are increment coordinates: the global-frame
    root rotation, then the Euler params.

    Attributes:
        params: ``(N, P)`` the parameters evaluated.
        root_rotation: ``(N, 3, 3)`` the root's local rotation.
        cost: ``(N,)`` frame part of the cost, ``sum(residuals ** 2)``.
        jtj: ``(N, P, P)`` Gauss-Newton matrix ``J^T J``.
        jtr: ``(N, P)`` gradient ``J^T r``.
        residuals: ``(N, V, 3)`` weighted chordal residuals.
        jacobian_t: ``(N, P, 3V)`` ``J^T``.
        angles: ``(N, 3J)`` per-joint angles (temporal problems only, else None).
        root_angle_jacobian: ``(N, 3, 3)`` derivative of the root's rotation vector by the
            root increment (temporal problems only, else None).
    """

    params: torch.Tensor
    root_rotation: torch.Tensor
    cost: torch.Tensor
    jtj: torch.Tensor
    jtr: torch.Tensor
    residuals: torch.Tensor
    jacobian_t: torch.Tensor
    angles: torch.Tensor | None = None
    root_angle_jacobian: torch.Tensor | None = None


def root_jinv(phi: torch.Tensor) -> torch.Tensor:
    """Inverse left Jacobian of SO(3) at rotation vectors ``phi (..., 3)``: ``(..., 3, 3)``."""
    th2 = (phi * phi).sum(-1)
    th = th2.clamp_min(1e-12).sqrt()
    small = th < 0.3
    ths = torch.where(small, torch.ones_like(th), th)
    beta = torch.where(small, 1.0 / 12 + th2 / 720 + th2 * th2 / 30240,
                       1.0 / (ths * ths) - 0.5 / (ths * torch.tan(0.5 * ths)))
    z = torch.zeros_like(th)
    k = torch.stack([z, -phi[..., 2], phi[..., 1], phi[..., 2], z, -phi[..., 0],
                     -phi[..., 1], phi[..., 0], z], -1).reshape(phi.shape + (3,))
    eye = torch.eye(3, dtype=phi.dtype, device=phi.device)
    return eye - 0.5 * k + beta[..., None, None] * (k @ k)


def _xyz_rotations_and_axes(lay: LMLayout, x: torch.Tensor, angles: torch.Tensor):
    """Fast path when every Euler joint uses extrinsic ``"xyz"`` (``R = Rz Ry Rx``): local
    rotations ``(N, J, 3, 3)`` and Euler axes ``(N, J, 3, 3)`` (rows: axis of x, y, z, as
    :func:`~kinepose_torch.core.rotations.euler_axis_frames`) from one cos/sin evaluation."""
    a = angles[:, 1:]
    c, s = torch.cos(a), torch.sin(a)
    cx, cy, cz = c.unbind(-1)
    sx, sy, sz = s.unbind(-1)
    czsy, szsy = cz * sy, sz * sy
    cycz, cysz = cy * cz, cy * sz
    rot = torch.stack([cycz, czsy * sx - sz * cx, czsy * cx + sz * sx,
                       cysz, szsy * sx + cz * cx, szsy * cx - cz * sx,
                       -sy, cy * sx, cy * cx], -1).reshape(a.shape + (3,))
    o, z = torch.ones_like(cx), torch.zeros_like(cx)
    axes = torch.stack([cycz, cysz, -sy, -sz, cz, z, z, z, o], -1).reshape(a.shape + (3,))
    n = x.shape[0]
    rot = torch.cat([rotvec_to_rotmat(x[:, :3])[:, None], rot], 1)
    axes = torch.cat([lay.root_rest.expand(n, 1, 3, 3), axes], 1)
    return rot, axes


def _cross(a: torch.Tensor, b: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """``a x b`` along ``dim`` (size 3), from the components (no broadcasting or dtype
    checks, unlike ``torch.linalg.cross``)."""
    a0, a1, a2 = a.unbind(dim)
    b0, b1, b2 = b.unbind(dim)
    return torch.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], dim)


def evaluate_frames(problem: IKProblem, layout: LMLayout, params: torch.Tensor,
                    targets: torch.Tensor, residual_weights: torch.Tensor, temporal: bool
                    ) -> FrameEvaluation:
    """FK, residuals and per-frame normal equations at parameters ``params (N, P)``.

    Args:
        problem: The problem (for its skeleton).
        layout: :class:`LMLayout`.
        params: ``(N, P)`` parameters of ``N`` frames.
        targets: ``(N, V, 3)`` unit targets (local then global vectors).
        residual_weights: ``(N, V)`` residual weights ``sqrt(w / (M_f sum w))``.
        temporal: also return the per-joint angles and the root's angle Jacobian.
    Returns:
        :class:`FrameEvaluation`.
    """
    sk, lay, x = problem.skeleton, layout, params
    n, j_n = x.shape[0], sk.num_joints
    angles = sk.params_to_angles(x)
    if lay.all_xyz:
        rot, axes = _xyz_rotations_and_axes(lay, x, angles)
    else:
        rot = sk.angles_to_local_rotations(angles)
        parts = [lay.root_rest.expand(n, 1, 3, 3)]
        for order, idx, cols, back in lay.euler_groups:
            sel = angles.index_select(1, idx).index_select(-1, cols)
            parts.append(euler_axis_frames(sel, order).index_select(-2, back))
        axes = torch.cat(parts, 1).index_select(1, lay.euler_inverse)
    glob, pos = sk.forward_kinematics(rot)
    frame = glob @ rot.mT  # G_parent @ L_j: the frame the joint's Euler axes live in
    omega = (axes @ frame.mT).reshape(n, 3 * j_n, 3)  # world angular axis per (joint, axis)
    d = pos.index_select(1, lay.pairs[:, 1]) - pos.index_select(1, lay.pairs[:, 0])
    dn = d.norm(dim=-1).clamp_min(torch.finfo(x.dtype).tiny ** 0.25)
    u = d / dn[..., None]
    sw = residual_weights
    r = sw[..., None] * (u - targets)
    # dd/dtheta = omega x lever, then du = (I - u u^T) dd / |d|.
    # Frames-last layout (K, 3, N): every gather below copies whole rows of N frames.
    pos_t = pos.permute(1, 2, 0).contiguous()
    lever = pos_t.index_select(0, lay.pair_to) - pos_t.index_select(0, lay.pair_from)
    dd = _cross(omega.permute(1, 2, 0).contiguous().index_select(0, lay.pair_axis), lever, 1)
    uk = u.permute(1, 2, 0).contiguous().index_select(0, lay.pair_vector)
    coef = (sw / dn).T.contiguous().index_select(0, lay.pair_vector)
    du = (dd - uk * (uk * dd).sum(1, keepdim=True)) * coef[:, None]
    du = torch.cat([du, du.new_zeros(1, 3, n)], 0)
    jac = du.index_select(0, lay.column_gather)
    if lay.shared_column_gather is not None:
        jac = jac + du.index_select(0, lay.shared_column_gather)
    jac = jac.view(x.shape[1], 3 * lay.num_vectors, n).permute(2, 0, 1).contiguous()
    rf = r.reshape(n, -1, 1)
    out = FrameEvaluation(params=x, root_rotation=rot[:, 0], cost=(r * r).sum((-1, -2)),
                          jtj=jac @ jac.mT, jtr=(jac @ rf)[..., 0], residuals=r, jacobian_t=jac)
    if temporal:
        out.angles = angles.reshape(n, -1)
        jr = root_jinv(x[:, :3])
        out.root_angle_jacobian = jr if lay.root_identity else jr @ lay.root_rest.mT
    return out


#: Former name of :func:`evaluate_frames`.
lm_state = evaluate_frames
