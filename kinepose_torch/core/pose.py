"""The pose fields every result shares: :class:`Pose`.

Forward kinematics (:class:`~kinepose_torch.core.skeleton.FKOutput`), a fit
(:class:`~kinepose_torch.ik.result.FitResult`) and a stream step
(:class:`~kinepose_torch.ik.result.StreamResult`) all describe a skeleton's pose the same
way; the fitted ones add the parameters, angles and frame loss
(:class:`~kinepose_torch.ik.result.FittedPose`). Code that only needs the pose (a writer,
a viewer, a metric) takes a ``Pose`` and accepts any of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["Pose"]


@dataclass(frozen=True)
class Pose:
    """A skeleton's pose, per frame. Leading dims ``...``: any (e.g. ``(B, T)``).

    Attributes:
        local_rotations: ``(..., J, 3, 3)`` reorientations in each joint's rest frame.
        global_rotations: ``(..., J, 3, 3)`` joint frames in the global frame.
        positions: ``(..., J, 3)`` joint positions (skeleton units).
    """

    local_rotations: torch.Tensor
    global_rotations: torch.Tensor
    positions: torch.Tensor

    @property
    def num_joints(self) -> int:
        """Joints ``J``."""
        return int(self.positions.shape[-2])
