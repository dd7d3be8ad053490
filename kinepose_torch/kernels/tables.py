"""The chain's constant tables as the kernels read them (numpy), built once per skeleton.

Every kernel group (FK and ``L_frame``, the analytic init, the fused LM) starts from the same
description of the chain: :func:`chain_tables`, cached on the skeleton
(:meth:`~kinepose_torch.core.skeleton.Skeleton.cached`). Each group adds its own tables on
top (:func:`fk_tables` here; the init's plan in :mod:`kinepose_torch.ik.initialization`, the
LM's Jacobian pairs in :mod:`kinepose_torch.ik.solvers.lm.fused`). No numba needed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from ..core.skeleton import Skeleton

__all__ = ["ChainTables", "chain_tables", "fk_tables"]


class ChainTables(NamedTuple):
    """The chain, per joint ``j`` of ``J`` (float64 / int64 / bool arrays).

    Attributes:
        parents: ``(J,)`` parent index (-1 for the root); parents are listed first.
        rest_local: ``(J, 3, 3)`` rest local rotations.
        offsets: ``(J, 3)`` rest offsets from the parent.
        param_index: ``(J, 3)`` the parameter of each joint angle (``P`` = not a DOF).
        fixed: ``(J, 3)`` the values of non-DOF angles.
        euler_axes: ``(J, 3)`` the axis (0, 1, 2 = x, y, z) of each Euler letter.
        intrinsic: ``(J,)`` whether the Euler order is intrinsic (upper case).
        rotvec_root: whether joint 0 is a rotation-vector root.
    """

    parents: np.ndarray
    rest_local: np.ndarray
    offsets: np.ndarray
    param_index: np.ndarray
    fixed: np.ndarray
    euler_axes: np.ndarray
    intrinsic: np.ndarray
    rotvec_root: bool


def _array(t: torch.Tensor, dtype: type) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy().astype(dtype))


def _build(sk: Skeleton) -> ChainTables:
    eax = np.array([["xyz".index(c) for c in o.lower()] for o in sk.euler_orders],
                   dtype=np.int64).reshape(-1, 3)
    intr = np.array([o.isupper() for o in sk.euler_orders], dtype=np.bool_)
    return ChainTables(parents=np.array(sk.parents, dtype=np.int64),
                       rest_local=_array(sk.rest_local_rotations, np.float64),
                       offsets=_array(sk.rest_offsets, np.float64),
                       param_index=_array(sk.param_index, np.int64),
                       fixed=_array(sk.fixed_values, np.float64), euler_axes=eax,
                       intrinsic=intr, rotvec_root=bool(sk.rotvec_root))


def chain_tables(sk: Skeleton) -> ChainTables:
    """The :class:`ChainTables` of ``sk`` (cached on it)."""
    return sk.cached("kernel_chain_tables", lambda: _build(sk))


def fk_tables(sk: Skeleton) -> tuple:
    """The FK kernel's tables (:mod:`.frames`): the :class:`ChainTables` as a plain tuple."""
    return sk.cached("kernel_fk_tables", lambda: tuple(chain_tables(sk)))
