"""The kinematic chain as an ``nn.Module``: rest pose, DOFs, ROMs, parameter map and FK.

All skeleton data live in buffers, so ``skeleton.to(device, dtype)`` moves everything.

Parameters: one flat vector ``params (..., P)`` per frame. The root contributes a rotation
vector (3 params, axis * screw angle, unbounded: a norm above pi is the same rotation as one
below). Every Euler joint contributes one param per DOF axis (an axis with a ``rom`` entry);
joints sharing a ``dof_group`` share those params. ``angles (..., J, 3)`` is the per-joint
view: the root's rotation vector, then each joint's Cardan angles about its local x, y, z
(radians; always stored x, y, z whatever the Euler order, 0 where not a DOF).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

import numpy as np
import torch
from torch import nn

from .config import SkeletonConfig, load_skeleton_config
from .fk import broadcast_shape, forward_kinematics, tree_levels
from .pose import Pose
from .rotations import euler_to_rotmat, rotvec_to_rotmat

__all__ = ["Skeleton", "FKOutput", "EulerGroup", "load_skeleton", "clamp_box"]

_T = TypeVar("_T")


def clamp_box(x: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """Project ``x (..., P)`` onto the box ``[lower, upper]`` (``(P,)``, ``+-inf`` allowed).

    The one ROM clamp of the package: bounds are cast to ``x``'s dtype and device.
    """
    return torch.maximum(torch.minimum(x, upper.to(x)), lower.to(x))


@dataclass(frozen=True)
class FKOutput(Pose):
    """Result of :meth:`Skeleton.forward`: the :class:`~kinepose_torch.core.pose.Pose`
    (``local_rotations``, ``global_rotations`` ``(..., J, 3, 3)``, ``positions``
    ``(..., J, 3)``) of the parameters."""


class EulerGroup(NamedTuple):
    """The Cardan joints that share one Euler order (see :attr:`Skeleton.euler_groups`).

    Attributes:
        order: The Euler order, scipy convention (``"xyz"`` extrinsic, upper case intrinsic).
        joints: ``(n,)`` long, the group's joint indices (a buffer of the skeleton).
        axes: ``(3,)`` long, for each letter of ``order`` its column in the x, y, z angles.
    """

    order: str
    joints: torch.Tensor
    axes: torch.Tensor


class Skeleton(nn.Module):
    """A joint tree with rest pose, Euler DOFs, ROMs and keypoint targets.

    Build with :func:`load_skeleton` or ``Skeleton(config)``.

    Args:
        config: A validated :class:`~kinepose_torch.core.config.SkeletonConfig`.
        dtype: Floating dtype of the buffers (default ``torch.get_default_dtype()``).
        learnable_offsets: make :attr:`rest_offsets` an ``nn.Parameter`` (see
            :meth:`set_learnable_offsets`).
    """

    # buffers (registered in ``__init__``; declared here for type checkers)
    rest_positions: torch.Tensor
    rest_rotations: torch.Tensor
    rest_local_rotations: torch.Tensor
    rest_offsets: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor
    fixed_values: torch.Tensor
    param_index: torch.Tensor
    dof_mask: torch.Tensor
    bfs_order: torch.Tensor
    bfs_inverse: torch.Tensor
    bfs_parent: torch.Tensor
    local_pairs: torch.Tensor
    global_pairs: torch.Tensor
    euler_inverse: torch.Tensor
    param_first_joint: torch.Tensor
    param_first_axis: torch.Tensor

    def __init__(self, config: SkeletonConfig, dtype: torch.dtype | None = None,
                 learnable_offsets: bool = False):
        super().__init__()
        dtype = dtype or torch.get_default_dtype()
        self.config = config
        joints = config.joints
        self.joint_names: list[str] = [j.name for j in joints]
        index = {n: i for i, n in enumerate(self.joint_names)}
        self.parents: list[int] = [-1 if j.parent is None else index[j.parent] for j in joints]
        self.euler_orders: list[str] = [j.euler for j in joints]
        self.joint_types: list[str] = [j.type for j in joints]
        # not ``children``: that would shadow nn.Module.children() and break .to()/.cuda()
        self.joint_children: list[list[int]] = [[] for _ in joints]
        for j, p in enumerate(self.parents):
            if p >= 0:
                self.joint_children[p].append(j)

        pos = np.array([j.position for j in joints], dtype=float)
        rest_rot = np.stack([np.array(j.axes, dtype=float).T for j in joints])  # columns = axes
        local_rot = rest_rot.copy()
        offsets = pos.copy()
        for j, p in enumerate(self.parents):
            if p >= 0:
                local_rot[j] = rest_rot[p].T @ rest_rot[j]
                offsets[j] = rest_rot[p].T @ (pos[j] - pos[p])

        # parameter layout
        param_index = np.full((len(joints), 3), -1, dtype=np.int64)
        fixed_values = np.zeros((len(joints), 3))
        lower: list[float] = []
        upper: list[float] = []
        names: list[str] = []
        owners: list[list[tuple[int, int]]] = []
        group_first: dict[str, int] = {}
        for j, jc in enumerate(joints):
            if jc.type == "root":
                for a in range(3):
                    param_index[j, a] = len(lower)
                    lower.append(-np.inf)
                    upper.append(np.inf)
                    names.append(f"{jc.name}.r{'xyz'[a]}")
                    owners.append([(j, a)])
                continue
            if jc.type == "fixed":
                continue
            if jc.dof_group is not None and jc.dof_group in group_first:
                src = group_first[jc.dof_group]
                param_index[j] = param_index[src]
                fixed_values[j] = fixed_values[src]
                for a in range(3):
                    if param_index[j, a] >= 0:
                        owners[param_index[j, a]].append((j, a))
                continue
            if jc.dof_group is not None:
                group_first[jc.dof_group] = j
            for a, r in enumerate(jc.rom):
                if r is None:
                    continue
                if r[0] == r[1]:
                    fixed_values[j, a] = r[0]
                    continue
                param_index[j, a] = len(lower)
                lower.append(r[0])
                upper.append(r[1])
                names.append(f"{jc.dof_group or jc.name}.{'xyz'[a]}")
                owners.append([(j, a)])
        self.param_names: list[str] = names
        self.param_owners: list[list[tuple[int, int]]] = owners
        self.num_params = len(names)

        order, slices, parent_pos = tree_levels(self.parents)
        self._slices = slices
        self.register_buffer("rest_positions", torch.tensor(pos, dtype=dtype))
        self.register_buffer("rest_rotations", torch.tensor(rest_rot, dtype=dtype))
        self.register_buffer("rest_local_rotations", torch.tensor(local_rot, dtype=dtype))
        self.register_buffer("rest_offsets", torch.tensor(offsets, dtype=dtype))
        self.register_buffer("lower", torch.tensor(lower, dtype=dtype))
        self.register_buffer("upper", torch.tensor(upper, dtype=dtype))
        self.register_buffer("fixed_values", torch.tensor(fixed_values, dtype=dtype))
        pi = np.where(param_index < 0, len(names), param_index)
        self.register_buffer("param_index", torch.tensor(pi, dtype=torch.long))
        self.register_buffer("dof_mask", torch.tensor(param_index >= 0))
        self.register_buffer("bfs_order", torch.tensor(order, dtype=torch.long))
        self.register_buffer("bfs_inverse", torch.tensor(np.argsort(order), dtype=torch.long))
        self.register_buffer("bfs_parent", torch.tensor(parent_pos, dtype=torch.long))
        lp = [[index[a], index[b]] for a, b in config.local_vectors]
        gp = [[index[a], index[b]] for a, b in config.global_vectors]
        self.register_buffer("local_pairs", torch.tensor(lp, dtype=torch.long).reshape(-1, 2))
        self.register_buffer("global_pairs", torch.tensor(gp, dtype=torch.long).reshape(-1, 2))
        # a first joint of type "euler"/"fixed" (not "root") is Cardan, not a rotation vector
        self._rotvec_root = self.joint_types[0] == "root"
        cardan = list(range(1 if self._rotvec_root else 0, len(joints)))
        self._euler_orders = sorted({self.euler_orders[j] for j in cardan})
        perm = [0] * self._rotvec_root
        for i, o in enumerate(self._euler_orders):
            idx = [j for j in cardan if self.euler_orders[j] == o]
            perm += idx
            # index buffers: derived from the config, so not part of the state dict
            self.register_buffer(f"_euler_joints_{i}", torch.tensor(idx, dtype=torch.long),
                                 persistent=False)
            self.register_buffer(f"_euler_axes_{i}", torch.tensor(
                ["xyz".index(c) for c in o.lower()], dtype=torch.long), persistent=False)
        self.register_buffer("euler_inverse", torch.tensor(np.argsort(perm), dtype=torch.long),
                             persistent=False)
        # angles -> params: each param read from its first owner (joint, axis)
        self.register_buffer("param_first_joint", torch.tensor(
            [own[0][0] for own in owners], dtype=torch.long), persistent=False)
        self.register_buffer("param_first_axis", torch.tensor(
            [own[0][1] for own in owners], dtype=torch.long), persistent=False)
        self._derived: dict[Hashable, Any] = {}
        if learnable_offsets:
            self.set_learnable_offsets(True)

    def set_learnable_offsets(self, learnable: bool = True) -> Skeleton:
        """Make the rest offsets ``(J, 3)`` (each joint's offset in its parent's rest frame,
        skeleton units: the link lengths and rest directions) an ``nn.Parameter`` — or a
        buffer again with ``learnable=False``.

        FK, the losses and :class:`~kinepose_torch.ik.layer.KinePoseLayer` (through its
        implicit backward) then give them gradients, so subject scaling can be learned; the
        solvers read them as constants. Returns ``self``.
        """
        value = self.rest_offsets.detach().clone()
        del self.rest_offsets  # whichever it is (buffer or parameter)
        if learnable:
            self.rest_offsets = nn.Parameter(value)
        else:
            self.register_buffer("rest_offsets", value)
        return self

    # ------------------------------------------------------------------ properties
    @property
    def rotvec_root(self) -> bool:
        """Whether the first joint is a free ``"root"`` (a rotation vector, 3 params)."""
        return self._rotvec_root

    @property
    def euler_groups(self) -> list[EulerGroup]:
        """The Cardan joints grouped by Euler order (sorted by order), for batched
        rotations per order: concatenating the root (if :attr:`rotvec_root`) and each
        group's joints, then indexing with the buffer ``euler_inverse`` ``(J,)``, gives
        joint order back."""
        return [EulerGroup(o, getattr(self, f"_euler_joints_{i}"),
                           getattr(self, f"_euler_axes_{i}"))
                for i, o in enumerate(self._euler_orders)]

    def cached(self, key: Hashable, build: Callable[[], _T]) -> _T:
        """A structure derived from this skeleton's (constant) data, built once per ``key``.

        For per-skeleton constants other modules need on every call (the analytic init's
        per-joint plan, the LM's Jacobian layout). The cache is emptied when the module's
        tensors are moved or cast (``.to()``, ``.cuda()``, ``.double()``), so a key need not
        name the device or dtype unless the structure holds tensors of the caller's.

        Args:
            key: Any hashable name of the structure (include what else it depends on).
            build: Called without arguments the first time.
        """
        if key not in self._derived:
            self._derived[key] = build()
        return self._derived[key]

    def _apply(self, fn, *args, **kwargs):  # .to() / .cuda() / .double(): drop derived data
        self._derived.clear()
        return super()._apply(fn, *args, **kwargs)

    @property
    def num_joints(self) -> int:
        """Number of joints J."""
        return len(self.joint_names)

    @property
    def reoriented_joints(self) -> list[int]:
        """Indices of joints that can rotate (root and joints with at least one DOF)."""
        return [j for j in range(self.num_joints) if bool(self.dof_mask[j].any())]

    def index(self, name: str) -> int:
        """Joint index by name (``ValueError`` if unknown)."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(f"unknown joint {name!r}; joints: {self.joint_names}") from None

    def target_indices(self, keypoint_names: list[str]) -> torch.Tensor:
        """Keypoint index ``(J,)`` of each joint's target in a keypoint list (``-1``: none).

        Raises:
            ValueError: a joint used by a loss vector has no target in ``keypoint_names``.
        """
        pos = {n: i for i, n in enumerate(keypoint_names)}
        out = [pos.get(self.config.targets.get(n, ""), -1) for n in self.joint_names]
        need = self.cached("loss_vector_joints", lambda: sorted(
            {int(j) for j in torch.cat([self.local_pairs, self.global_pairs]).flatten()}))
        targets = self.config.targets
        missing = [f"{self.joint_names[j]} (keypoint {targets.get(self.joint_names[j])!r})"
                   for j in need if out[j] < 0]
        if missing:
            raise ValueError(f"keypoints lack targets needed by the loss vectors: {missing}")
        return torch.tensor(out, dtype=torch.long, device=self.lower.device)

    # ------------------------------------------------------------------ parameter map
    def params_to_angles(self, params: torch.Tensor) -> torch.Tensor:
        """Flat parameters ``(..., P)`` to per-joint angles ``(..., J, 3)`` (radians)."""
        if params.shape[-1] != self.num_params:
            raise ValueError(f"params: last dim must be {self.num_params}, got "
                             f"{tuple(params.shape)}")
        padded = torch.cat([params, params.new_zeros(params.shape[:-1] + (1,))], dim=-1)
        angles = padded[..., self.param_index.reshape(-1)]
        return angles.reshape(params.shape[:-1] + (self.num_joints, 3)) + self.fixed_values.to(
            params)

    def angles_to_params(self, angles: torch.Tensor) -> torch.Tensor:
        """Per-joint angles ``(..., J, 3)`` to flat parameters ``(..., P)`` (first owner wins)."""
        self.check_joint_tensor(angles, "angles", (3,))
        dev = angles.device  # .to(): a no-op on the skeleton's device
        return angles[..., self.param_first_joint.to(dev), self.param_first_axis.to(dev)]

    def angles_to_local_rotations(self, angles: torch.Tensor) -> torch.Tensor:
        """Per-joint angles ``(..., J, 3)`` to local reorientations ``(..., J, 3, 3)``.

        The root's entry is a rotation vector (when its type is ``"root"``); every other
        joint's entry holds its Cardan angles about local x, y, z, composed in that joint's
        Euler order.
        """
        self.check_joint_tensor(angles, "angles", (3,))
        parts = [rotvec_to_rotmat(angles[..., 0:1, :])] if self._rotvec_root else []
        dev = angles.device  # .to(): a no-op on the skeleton's device
        for order, joints, axes in self.euler_groups:
            sel = angles.index_select(-2, joints.to(dev)).index_select(-1, axes.to(dev))
            parts.append(euler_to_rotmat(sel, order))
        rot = torch.cat(parts, dim=-3)
        return rot.index_select(-3, self.euler_inverse.to(dev))

    def params_to_local_rotations(self, params: torch.Tensor) -> torch.Tensor:
        """Flat parameters ``(..., P)`` to local reorientations ``(..., J, 3, 3)``."""
        return self.angles_to_local_rotations(self.params_to_angles(params))

    def clamp_params(self, params: torch.Tensor) -> torch.Tensor:
        """Project parameters ``(..., P)`` onto the ROM box (:func:`clamp_box`)."""
        return clamp_box(params, self.lower, self.upper)

    def rest_params(self, batch_shape: tuple[int, ...] = (), dtype: torch.dtype | None = None,
                    device: torch.device | str | None = None) -> torch.Tensor:
        """Parameters of the rest pose (0 clamped into the ROMs), shape ``batch_shape + (P,)``."""
        z = torch.zeros(batch_shape + (self.num_params,), dtype=dtype or self.lower.dtype,
                        device=device or self.lower.device)
        return self.clamp_params(z)

    # ------------------------------------------------------------------ FK
    def forward_kinematics(self, local_rotations: torch.Tensor,
                           root_position: torch.Tensor | None = None
                           ) -> tuple[torch.Tensor, torch.Tensor]:
        """Global rotations ``(..., J, 3, 3)`` and positions ``(..., J, 3)``.

        Args:
            local_rotations: ``(..., J, 3, 3)`` reorientations, each in its joint's rest frame.
            root_position: optional ``(..., 3)`` root translation (default: rest position).
        """
        self.check_joint_tensor(local_rotations, "local_rotations", (3, 3))
        if root_position is not None:
            batch = tuple(local_rotations.shape[:-3])
            ok = torch.is_tensor(root_position) and root_position.shape[-1:] == (3,)
            try:
                ok = ok and broadcast_shape(root_position.shape[:-1], batch) == batch
            except ValueError:
                ok = False
            if not ok:
                got = tuple(getattr(root_position, "shape", ()))
                raise ValueError(f"root_position: expected shape {batch + (3,)} (or one that "
                                 f"broadcasts to it), got {got}")
        dev = local_rotations.device
        return forward_kinematics(local_rotations, self.rest_local_rotations.to(dev),
                                  self.rest_offsets.to(dev), self.bfs_order.to(dev),
                                  self.bfs_inverse.to(dev), self._slices,
                                  self.bfs_parent.to(dev), root_position)

    def forward(self, params: torch.Tensor, root_position: torch.Tensor | None = None) -> FKOutput:
        """FK from flat parameters ``(..., P)``; returns :class:`FKOutput`."""
        local = self.params_to_local_rotations(params)
        g, p = self.forward_kinematics(local, root_position)
        return FKOutput(local_rotations=local, global_rotations=g, positions=p)

    def check_joint_tensor(self, x: torch.Tensor, name: str, tail: tuple[int, ...]) -> None:
        """Validate a per-joint tensor: ``x`` must be a tensor of shape ``(..., J) + tail``.

        Args:
            x: The tensor to check.
            name: The argument's name, used in the error message.
            tail: The per-joint trailing shape, e.g. ``(3,)`` for angles, ``(3, 3)`` for
                rotations.
        Raises:
            ValueError: ``x`` is not a tensor or has another shape (the message names
                ``name``, the expected and the actual shape).
        """
        if not torch.is_tensor(x):
            raise ValueError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
        want = (self.num_joints,) + tail
        if x.dim() < len(want) or tuple(x.shape[-len(want):]) != want:
            raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, want))}), got "
                             f"{tuple(x.shape)}")

    def extra_repr(self) -> str:
        return f"name={self.config.name!r}, joints={self.num_joints}, params={self.num_params}"


def load_skeleton(name_or_path: str | Path = "kinepose19", dtype: torch.dtype | None = None
                  ) -> Skeleton:
    """Load a built-in skeleton by name (``"kinepose19"``) or a skeleton YAML by path."""
    return Skeleton(load_skeleton_config(name_or_path), dtype=dtype)
