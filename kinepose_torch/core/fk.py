"""Batched forward kinematics over a joint tree, one batched matmul per depth level.

Convention (paper Eq. 4): a joint's reorientation ``R_j`` is a rotation in its own rest frame,
applied after its rest transform, ``T_j' = T_j_rest @ [R_j 0; 0 1]``. It turns every
descendant, not the joint's own position:

    G_j = G_parent(j) @ L_j @ R_j
    p_j = p_parent(j) + G_parent(j) @ o_j

with ``L_j`` the rest rotation of j relative to its parent and ``o_j`` the rest offset of j in
its parent's rest frame. For the root, ``G_parent = I`` and ``p_parent = 0``.
"""

from __future__ import annotations

import torch

__all__ = ["forward_kinematics", "tree_levels", "broadcast_shape"]


def broadcast_shape(*shapes: tuple[int, ...] | torch.Size) -> torch.Size:
    """The broadcast of ``shapes`` (numpy rules), in pure Python: ``torch.broadcast_shapes``
    imports ``torch._refs`` and sympy on its first call (about a second of start-up).

    Raises:
        ValueError: shapes that do not broadcast.
    """
    out: list[int] = []
    for dims in zip(*(tuple(reversed(tuple(s))) + (1,) * (max(map(len, shapes)) - len(s))
                      for s in shapes), strict=True):
        sizes = {d for d in dims if d != 1}
        if len(sizes) > 1:
            raise ValueError(f"shapes {[tuple(s) for s in shapes]} do not broadcast")
        out.append(sizes.pop() if sizes else 1)
    return torch.Size(reversed(out))


def tree_levels(parents: list[int]) -> tuple[list[int], list[tuple[int, int]], list[int]]:
    """Breadth-first layout of a tree.

    Args:
        parents: Parent index per joint, ``-1`` for the root; parents precede children.
    Returns:
        ``order`` (joint indices in breadth-first order), ``slices`` (``(start, end)`` of each
        depth level in that order) and ``parent_pos`` (position of each breadth-first joint's
        parent in ``order``, ``-1`` for the root).
    """
    depth = [0] * len(parents)
    for j, p in enumerate(parents):
        depth[j] = 0 if p < 0 else depth[p] + 1
    order = sorted(range(len(parents)), key=lambda j: (depth[j], j))
    pos = {j: i for i, j in enumerate(order)}
    slices, start = [], 0
    for d in range(max(depth) + 1):
        n = sum(1 for x in depth if x == d)
        slices.append((start, start + n))
        start += n
    parent_pos = [pos[parents[j]] if parents[j] >= 0 else -1 for j in order]
    return order, slices, parent_pos


def forward_kinematics(
    local_rotations: torch.Tensor,
    rest_local_rotations: torch.Tensor,
    rest_offsets: torch.Tensor,
    order: torch.Tensor,
    inverse_order: torch.Tensor,
    slices: list[tuple[int, int]],
    parent_pos: torch.Tensor,
    root_position: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Global joint rotations and positions from local reorientations.

    Args:
        local_rotations: ``(..., J, 3, 3)`` reorientations ``R_j`` (each in its rest frame).
        rest_local_rotations: ``(J, 3, 3)`` rest rotation of each joint relative to its parent
            (the root's is its global rest rotation).
        rest_offsets: ``(J, 3)`` rest offset of each joint in its parent's rest frame (the
            root's is its rest position), or ``(..., J, 3)`` offsets that change per batch
            element (e.g. BVH position channels), broadcast against ``local_rotations``.
        order, inverse_order, slices, parent_pos: breadth-first layout from
            :func:`tree_levels` (``order``/``inverse_order``/``parent_pos`` as long tensors).
        root_position: optional ``(..., 3)`` root translation replacing the rest position.
    Returns:
        ``(global_rotations (..., J, 3, 3), positions (..., J, 3))`` in the input's dtype,
        device and units.
    """
    rot = local_rotations.index_select(-3, order)
    a = rest_local_rotations.index_select(0, order).to(rot) @ rot  # L_j @ R_j
    off = rest_offsets.index_select(-2, order).to(rot)
    batch = broadcast_shape(rot.shape[:-3], off.shape[:-2])
    g = a[..., 0:1, :, :].expand(batch + (1, 3, 3))
    if root_position is None:
        p = off[..., 0:1, :].expand(batch + (1, 3))
    else:
        p = root_position.to(rot)[..., None, :].expand(batch + (1, 3))
    for start, end in slices[1:]:
        pp = parent_pos[start:end]
        g_par = g.index_select(-3, pp)
        g_new = g_par @ a[..., start:end, :, :]
        p_new = p.index_select(-2, pp) + (g_par @ off[..., start:end, :, None])[..., 0]
        g = torch.cat([g, g_new], dim=-3)
        p = torch.cat([p, p_new], dim=-2)
    return g.index_select(-3, inverse_order), p.index_select(-2, inverse_order)
