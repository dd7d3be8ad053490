"""The IK problem handed to every solver (the objective on it: :mod:`.objective`).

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

import torch

from ..core.skeleton import Skeleton
from .objective.directions import keypoint_directions

__all__ = ["IKProblem", "build_problem"]

#: Fields of :class:`IKProblem` whose first dim is the problem index ``B``.
_BATCH_FIELDS = ("target_local", "target_global", "weight_local", "weight_global", "init",
                 "temporal_weight", "previous", "previous_mask", "temporal_weights",
                 "robust_eps")
#: Fields whose second dim is the frame index ``M``.
_FRAME_FIELDS = ("target_local", "target_global", "weight_local", "weight_global", "init")


@dataclass(frozen=True)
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

    def angle_temporal_weights(self) -> torch.Tensor:
        """``(B, M-1, 3J)`` the adaptive temporal multipliers per angle (per-joint ones
        repeated over each joint's 3 angles).

        Raises:
            ValueError: ``temporal_weights`` is None (no adaptive weights).
        """
        tw = self.temporal_weights
        if tw is None:
            raise ValueError("problem.temporal_weights: needed (the adaptive weights)")
        if tw.shape[-1] == self.skeleton.num_joints:
            tw = tw.repeat_interleave(3, -1)
        return tw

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

    def windows(self, seq: torch.Tensor, start: torch.Tensor, width: int) -> IKProblem:
        """``k`` problems of ``width`` frames: frames ``start[i]:start[i] + width`` of
        problem ``seq[i]`` (``(k,)`` long each; windows inside the frames). Per-problem fields
        follow ``seq``, ``temporal_weights`` are sliced to the window's steps, ``previous`` /
        ``previous_mask`` are dropped (set them with :func:`dataclasses.replace`)."""
        if width < 1 or bool((start < 0).any()) or bool((start + width > self.frames).any()):
            raise ValueError(f"windows: {width} frames from {start.tolist()} do not fit in "
                             f"{self.frames}")
        sub = self.select(seq)
        idx = start.to(self.init.device)[:, None] + torch.arange(width, device=self.init.device)
        rows = torch.arange(seq.numel(), device=self.init.device)[:, None]
        fields: dict = {name: getattr(sub, name)[rows, idx] for name in _FRAME_FIELDS}
        if sub.temporal_weights is not None:
            fields["temporal_weights"] = sub.temporal_weights[rows, idx[:, :-1]]
        return dataclasses.replace(sub, previous=None, previous_mask=None, **fields)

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
