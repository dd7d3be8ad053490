"""The IK problem handed to every solver, and the paper's objective on it.

A batch of ``B`` independent problems, each a patch of ``M`` consecutive frames (``M = 1``:
frame-by-frame IK). Solvers take an :class:`IKProblem` and return a
:class:`~kinepose_torch.ik.result.SolverResult`; :mod:`kinepose_torch.ik.fitter` builds
problems from keypoints and stitches the answers. Sub-batches of a problem (some of its
problems, a window of its frames, its frames as independent problems) come from its methods
:meth:`IKProblem.select`, :meth:`IKProblem.window` and :meth:`IKProblem.as_frames`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch

from ..core.rotations import rotmat_to_rotvec, rotvec_to_rotmat, safe_norm
from ..core.skeleton import Skeleton
from .fast_eval import (
    fast_eval_applies,
    forward_nograd,
    frame_losses_nograd,
    positions_nograd,
    temporal_energy_nograd,
)
from .losses import keypoint_directions, link_direction_loss, temporal_delta
from .result import SolverOutput, SolverResult

__all__ = ["IKProblem", "SolverResult", "SolverOutput", "problem_loss", "frame_losses",
           "build_problem", "keypoint_directions", "link_direction_loss", "rom_excess",
           "root_delta"]

#: Fields of :class:`IKProblem` whose first dim is the problem index ``B``.
_BATCH_FIELDS = ("target_local", "target_global", "weight_local", "weight_global", "init",
                 "temporal_weight", "previous", "previous_mask", "temporal_weights",
                 "robust_eps")
#: Fields whose second dim is the frame index ``M``.
_FRAME_FIELDS = ("target_local", "target_global", "weight_local", "weight_global", "init")


@dataclass
class IKProblem:
    """``B`` problems of ``M`` frames each.

    Attributes:
        skeleton: The chain (buffers on the problem's device and dtype).
        local_pairs: ``(L, 2)`` joint index pairs (from, to) of the local vectors (Eq. 6).
        global_pairs: ``(A, 2)`` joint index pairs of the global vectors (Eq. 7).
        target_local: ``(B, M, L, 3)`` unit target directions from the keypoints.
        target_global: ``(B, M, A, 3)`` unit target directions.
        weight_local: ``(B, M, L)`` confidence weights (0 = missing).
        weight_global: ``(B, M, A)`` confidence weights.
        init: ``(B, M, P)`` initial parameters, inside the ROM box.
        temporal_weight: ``(B,)`` lambda already divided by the motion scale (0 = frames
            independent).
        previous: optional ``(B, P)`` fixed parameters of the frame before the patch (patch
            stitching, paper Fig. 5).
        previous_mask: optional ``(B,)`` bool, which problems have a ``previous`` frame.
        temporal_weights: optional ``(B, M-1, J)`` or ``(B, M-1, 3J)`` non-negative
            multipliers of the temporal term per frame step and joint (or per-joint angle,
            :mod:`~kinepose_torch.ik.temporal_weights`);
            None = 1 everywhere (the paper's uniform term).
        robust_eps: optional ``(B, V)`` per-vector floor of the chord in the LM's robust
            rounds (local then global vectors; e.g. the vector's noise), radians.
        soft_rom: weight of the soft-ROM penalty, per rad^2 of excess per frame (0 = hard
            walls). With ``soft_rom > 0`` the box the solver enforces is the ROM widened by
            ``soft_rom_margin`` on each side, and ``soft_rom * mean_m sum_p excess^2`` is
            added to the objective (only ``lm`` supports it).
        soft_rom_margin: how far past the ROM the soft mode may go at most, radians.
        root_temporal: the root's frame-to-frame change in the temporal term: ``"relative"``
            (``log(L_{t+1} L_t^T)``, no jump where a rotation vector wraps) or ``"vector"``
            (the rotation-vector difference, quadratic in the parameters: the smooth
            objective of :mod:`~kinepose_torch.ik.implicit`).
    """

    skeleton: Skeleton
    local_pairs: torch.Tensor
    global_pairs: torch.Tensor
    target_local: torch.Tensor
    target_global: torch.Tensor
    weight_local: torch.Tensor
    weight_global: torch.Tensor
    init: torch.Tensor
    temporal_weight: torch.Tensor
    previous: torch.Tensor | None = None
    previous_mask: torch.Tensor | None = None
    temporal_weights: torch.Tensor | None = None
    robust_eps: torch.Tensor | None = None
    soft_rom: float = 0.0
    soft_rom_margin: float = math.pi / 4
    root_temporal: str = "relative"

    def check_init(self) -> None:
        """``ValueError`` unless ``init`` is a float ``(B, M, P)`` tensor (every solver's entry
        check)."""
        x0, p = self.init, self.skeleton.num_params
        if not x0.is_floating_point() or x0.dim() != 3 or x0.shape[-1] != p:
            raise ValueError(f"problem.init: expected a float (B, M, {p}) tensor, got "
                             f"{tuple(x0.shape)} {x0.dtype}")

    @property
    def batch(self) -> int:
        return self.init.shape[0]

    @property
    def frames(self) -> int:
        return self.init.shape[1]

    @property
    def lower(self) -> torch.Tensor:
        """``(P,)`` the box the solver enforces (the ROM, widened in the soft mode)."""
        lo = self.skeleton.lower.to(self.init)
        return lo - self.soft_rom_margin if self.soft_rom > 0 else lo

    @property
    def upper(self) -> torch.Tensor:
        """``(P,)`` see :attr:`lower`."""
        hi = self.skeleton.upper.to(self.init)
        return hi + self.soft_rom_margin if self.soft_rom > 0 else hi

    def select(self, index: torch.Tensor) -> IKProblem:
        """The sub-batch of problems ``index`` (``(k,)`` long), sharing the skeleton."""
        if index.numel() == self.batch and bool(
                (index == torch.arange(self.batch, device=index.device)).all()):
            return self
        fields = {}
        for name in _BATCH_FIELDS:
            v = getattr(self, name)
            if v is not None:
                fields[name] = v.index_select(0, index.to(v.device))
        return dataclasses.replace(self, **fields)

    def window(self, start: int, stop: int) -> IKProblem:
        """Frames ``start:stop`` of every problem (``B`` problems of ``stop - start`` frames).

        The temporal weight and ``robust_eps`` are kept, ``temporal_weights`` sliced to the
        window's steps; ``previous`` / ``previous_mask`` only for ``start == 0`` (they
        describe the frame before frame 0). Change fields with :func:`dataclasses.replace`
        (e.g. a new ``init`` or ``previous``).
        """
        if not 0 <= start < stop:
            raise ValueError(f"window: need 0 <= start < stop, got {start}, {stop}")
        fields: dict = {name: getattr(self, name)[:, start:stop] for name in _FRAME_FIELDS}
        if self.temporal_weights is not None:
            fields["temporal_weights"] = self.temporal_weights[:, start:stop - 1]
        if start > 0:
            fields.update(previous=None, previous_mask=None)
        return dataclasses.replace(self, **fields)

    def as_frames(self) -> IKProblem:
        """All ``B * M`` frames as independent one-frame problems (no temporal term;
        ``robust_eps`` repeated per frame)."""
        n = self.batch * self.frames
        fields = {name: getattr(self, name).reshape((n, 1) + getattr(self, name).shape[2:])
                  for name in _FRAME_FIELDS}
        if self.robust_eps is not None:
            fields["robust_eps"] = self.robust_eps.repeat_interleave(self.frames, 0)
        return dataclasses.replace(self, temporal_weight=self.init.new_zeros(n), previous=None,
                                   previous_mask=None, temporal_weights=None, **fields)


def frame_losses(problem: IKProblem, params: torch.Tensor, squared: bool = False,
                 positions: torch.Tensor | None = None) -> torch.Tensor:
    """``L_frame`` (Eq. 9) per frame, ``(B, M)``, for parameters ``(B, M, P)``.

    ``positions`` ``(B, M, J, 3)``: the FK of ``params`` when the caller already has it.
    Without autograd on CPU (and numba installed) both run the kernels of
    :mod:`.fast_eval` (the same values).
    """
    sk = problem.skeleton
    if fast_eval_applies(sk, params, positions, problem.target_local, problem.target_global,
                         problem.weight_local, problem.weight_global):
        pos: torch.Tensor | np.ndarray
        if positions is not None:
            pos = positions
        elif params.shape[:-1] == problem.target_local.shape[:-2]:
            pos = positions_nograd(sk, params)  # float64 (N, J, 3), no tensor round trip
        else:  # broadcasting leading dims: as a tensor
            pos = forward_nograd(sk, params).positions
        return frame_losses_nograd(pos, problem.local_pairs, problem.global_pairs,
                                   problem.target_local, problem.target_global,
                                   problem.weight_local, problem.weight_global, squared)
    pos = sk(params).positions if positions is None else positions
    return link_direction_loss(pos, problem.local_pairs, problem.global_pairs,
                               problem.target_local, problem.target_global, problem.weight_local,
                               problem.weight_global, squared)


def problem_loss(problem: IKProblem, params: torch.Tensor, squared: bool = False,
                 frame_loss: torch.Tensor | None = None) -> torch.Tensor:
    """The paper's objective per problem, ``(B,)``.

    ``L_frame`` for ``M = 1`` without a previous frame (Eq. 9), else ``L_temporal`` (Eq. 10):
    mean over frames of ``L_frame`` plus ``temporal_weight * E_dTheta`` (Eq. 8, per-joint
    angle changes, stitched to ``previous`` where given).

    Args:
        problem: The problems.
        params: ``(B, M, P)``.
        squared: squared angles in the frame term (a smooth variant).
        frame_loss: ``(B, M)`` :func:`frame_losses` of ``params`` when already computed.
    """
    fl = (frame_losses(problem, params, squared) if frame_loss is None else frame_loss).mean(-1)
    if problem.soft_rom > 0:
        fl = fl + problem.soft_rom * rom_excess(params, problem.skeleton).pow(2).sum(-1).mean(-1)
    lam = problem.temporal_weight.to(params)
    if not bool((lam > 0).any()):
        return fl
    sk = problem.skeleton
    if fast_eval_applies(sk, params, problem.previous, problem.temporal_weights):
        relative = sk.joint_types[0] == "root" and problem.root_temporal == "relative"
        return fl + lam * temporal_energy_nograd(sk, params, problem.previous,
                                                 problem.previous_mask,
                                                 problem.temporal_weights, relative)
    energy = _energy(problem, params, None)
    if problem.previous is not None:
        stitched = _energy(problem, params, problem.previous.to(params))
        mask = problem.previous_mask if problem.previous_mask is not None else torch.ones(
            params.shape[0], dtype=torch.bool, device=params.device)
        energy = torch.where(mask, stitched, energy)
    return fl + lam * energy


def _energy(problem: IKProblem, params: torch.Tensor, previous: torch.Tensor | None
            ) -> torch.Tensor:
    """``E_dTheta`` (Eq. 8) per problem, ``(B,)``: the root's change is its relative rotation
    (:func:`root_delta`), each step's changes weighted by ``problem.temporal_weights``."""
    sk = problem.skeleton
    angles = sk.params_to_angles(params)
    prev = None if previous is None else sk.params_to_angles(previous)
    d = temporal_delta(angles, prev)  # (B, M(+1), J, 3)
    if sk.joint_types[0] == "root" and problem.root_temporal == "relative":
        rot = rotvec_to_rotmat(angles[..., 0, :])
        if prev is not None:
            rot = torch.cat([rotvec_to_rotmat(prev[..., 0, :])[:, None], rot], 1)
        d = torch.cat([root_delta(rot)[..., None, :], d[..., 1:, :]], -2)
    tw = problem.temporal_weights
    if tw is not None and params.shape[1] > 1:
        tw = tw.to(params)
        tw = tw.reshape(tw.shape[:2] + (-1, 3)) if tw.shape[-1] == 3 * sk.num_joints else \
            tw[..., None].expand(tw.shape + (3,))
        w = torch.cat([tw[:, :1], 0.5 * (tw[:, 1:] + tw[:, :-1]), tw[:, -1:]], 1)  # per frame
        if prev is not None:
            w = torch.cat([torch.ones_like(w[:, :1]), w], 1)
        d = d * w.sqrt()
    return safe_norm(d).sum(-1).mean(-1)


def root_delta(rotations: torch.Tensor) -> torch.Tensor:
    """Per-frame change of a rotation sequence as in :func:`~.losses.temporal_delta`, on
    SO(3): ``log(R[m+1] R[m]^T)`` at the first frame, ``log(R[m+1] R[m-1]^T) / 2`` inside,
    ``log(R[m] R[m-1]^T)`` at the last (never a rotation-vector difference, which jumps by
    about 2 pi where the vector wraps).

    Args:
        rotations: ``(..., M, 3, 3)``.
    Returns:
        ``(..., M, 3)`` radians (zeros for ``M < 2``).
    """
    m = rotations.shape[-3]
    if m < 2:
        return rotations.new_zeros(rotations.shape[:-1])
    # one batched log over the M relative rotations (frame m+1 vs m-1, clipped at the ends)
    dev = rotations.device
    hi = torch.arange(1, m + 1, device=dev).clamp_max(m - 1)
    lo = torch.arange(-1, m - 1, device=dev).clamp_min(0)
    rel = rotations.index_select(-3, hi) @ rotations.index_select(-3, lo).mT
    half = torch.full((m, 1), 0.5, dtype=rotations.dtype, device=dev)
    half[0], half[-1] = 1.0, 1.0
    return rotmat_to_rotvec(rel) * half


def rom_excess(params: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Signed distance of each parameter past its ROM, ``(..., P)`` radians: positive above
    the upper bound, negative below the lower, 0 inside (and for the unbounded root)."""
    lo, hi = skeleton.lower.to(params), skeleton.upper.to(params)
    return (params - hi).clamp_min(0) - (lo - params).clamp_min(0)


def build_problem(skeleton: Skeleton, keypoints: torch.Tensor, targets: torch.Tensor,
                  confidence: torch.Tensor | None = None, init: torch.Tensor | None = None,
                  temporal_weight: float | torch.Tensor = 0.0,
                  previous: torch.Tensor | None = None,
                  previous_mask: torch.Tensor | None = None) -> IKProblem:
    """An :class:`IKProblem` from keypoint patches.

    Args:
        skeleton: The chain.
        keypoints: ``(B, M, K, 3)`` keypoints (any scale; NaN = missing).
        targets: ``(J,)`` keypoint index per joint (:meth:`Skeleton.target_indices`).
        confidence: optional ``(B, M, K)`` weights in [0, 1].
        init: optional ``(B, M, P)`` start (default: rest pose); clamped into the ROMs.
        temporal_weight: lambda per problem (scalar or ``(B,)``), already motion-scaled.
        previous, previous_mask: see :class:`IKProblem`.
    """
    _check_inputs(skeleton, keypoints, targets, confidence, init, temporal_weight, previous,
                  previous_mask)
    tl, tg, wl, wg = keypoint_directions(keypoints, targets[skeleton.local_pairs],
                                         targets[skeleton.global_pairs], confidence)
    b, m = keypoints.shape[:2]
    if init is None:
        init = skeleton.rest_params((b, m), dtype=keypoints.dtype, device=keypoints.device)
    lam = torch.as_tensor(temporal_weight, dtype=keypoints.dtype, device=keypoints.device)
    return IKProblem(skeleton=skeleton, local_pairs=skeleton.local_pairs,
                     global_pairs=skeleton.global_pairs, target_local=tl, target_global=tg,
                     weight_local=wl, weight_global=wg, init=skeleton.clamp_params(init),
                     temporal_weight=lam.expand(b).clone(), previous=previous,
                     previous_mask=previous_mask)


def _check_inputs(skeleton: Skeleton, keypoints, targets, confidence, init, temporal_weight,
                  previous, previous_mask) -> None:
    """``ValueError`` naming the argument whose shape does not fit ``keypoints (B, M, K, 3)``."""
    if not torch.is_tensor(keypoints) or keypoints.dim() != 4 or keypoints.shape[-1] != 3:
        raise ValueError(f"keypoints: expected shape (B, M, K, 3), got "
                         f"{tuple(getattr(keypoints, 'shape', ()))}")
    b, m, k = keypoints.shape[:3]
    p = skeleton.num_params
    if not torch.is_tensor(targets) or tuple(targets.shape) != (skeleton.num_joints,):
        raise ValueError(f"targets: expected shape ({skeleton.num_joints},), got "
                         f"{tuple(getattr(targets, 'shape', ()))}")
    if int(targets.max()) >= k:
        raise ValueError(f"targets: keypoint index {int(targets.max())} out of range for K={k}")
    pairs = torch.cat([skeleton.local_pairs, skeleton.global_pairs]).to(targets.device)
    if bool((targets[pairs] < 0).any()):  # -1 would silently index the last keypoint
        raise ValueError("targets: every joint of a loss vector needs a keypoint (not -1)")
    want = {"confidence": (confidence, (b, m, k)), "init": (init, (b, m, p)),
            "previous": (previous, (b, p)), "previous_mask": (previous_mask, (b,))}
    for name, (x, shape) in want.items():
        if x is not None and tuple(x.shape) != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {tuple(x.shape)}")
    lam = torch.as_tensor(temporal_weight)
    if lam.dim() > 1 or (lam.dim() == 1 and lam.shape[0] not in (1, b)):
        raise ValueError(f"temporal_weight: expected a scalar or shape ({b},), got "
                         f"{tuple(lam.shape)}")
