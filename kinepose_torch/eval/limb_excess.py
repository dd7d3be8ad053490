"""Does a temporal fit hold a bent limb back? Per limb and frame, against a frame-by-frame fit.

Where a limb is clearly bent (its keypoints' upper and lower links more than ~30 degrees
apart), the keypoints fix its direction, twist included, in every frame: a frame-by-frame
fit follows them and a temporal fit should not end much further from them. This module
measures, per frame and limb (arm: shoulder-elbow-wrist, leg: hip-knee-ankle):

* :func:`limb_bend`: the bend of the keypoints, the angle between the limb's upper and lower
  link (0 = straight);
* :func:`limb_link_error`: the angle between each of the limb's two chain links and the
  keypoints' link;
* :func:`bent_limb_excess`: how much further from the keypoints a fit ends than a reference
  fit (the frame fit), the larger over the two links, and where the limb is bent.

The rule measured by ``experiments/bandai_fast.py`` and ``tests/eval/test_limb_excess.py``:
no bent (> 30 deg) limb-frame more than 10 deg beyond the frame fit
(:data:`BENT_DEG`, :data:`EXCESS_DEG`). Angles in radians unless a name says degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..core.rotations import angle_between
from ..core.skeleton import Skeleton
from ..ik.bent_limbs import BENT_DEG, RELEASE_DEG

__all__ = ["LIMBS", "BENT_DEG", "EXCESS_DEG", "LimbExcess", "limb_joints", "limb_bend",
           "limb_link_error", "bent_limb_excess"]

#: Limbs of the ``kinepose19`` chains: name -> (upper joint, middle joint, end joint).
LIMBS: dict[str, tuple[str, str, str]] = {
    "arm L": ("ShoulderL", "ElbowL", "WristL"),
    "arm R": ("ShoulderR", "ElbowR", "WristR"),
    "leg L": ("HipL", "KneeL", "AnkleL"),
    "leg R": ("HipR", "KneeR", "AnkleR"),
}
# BENT_DEG (a limb counts as clearly bent above this bend of its keypoints, degrees) is the
# release's own, :data:`kinepose_torch.ik.bent_limbs.BENT_DEG`.
#: The most a fit may end beyond the frame fit on a bent limb, degrees: the release's
#: threshold (:data:`~kinepose_torch.ik.bent_limbs.RELEASE_DEG`).
EXCESS_DEG = RELEASE_DEG


def limb_joints(skeleton: Skeleton, limbs: dict[str, tuple[str, str, str]] | None = None
                ) -> torch.Tensor:
    """``(L, 3)`` joint indices of the limbs (default :data:`LIMBS`).

    Raises:
        ValueError: a limb joint the chain does not have (named).
    """
    limbs = LIMBS if limbs is None else limbs
    names = list(skeleton.joint_names)
    missing = [j for trio in limbs.values() for j in trio if j not in names]
    if missing:
        raise ValueError(f"limbs: the chain {skeleton.config.name!r} has no joints {missing}")
    return torch.tensor([[names.index(j) for j in trio] for trio in limbs.values()],
                        dtype=torch.long)


def _links(points: torch.Tensor, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Upper and lower link vectors ``(..., L, 3)`` of points ``(..., N, 3)``."""
    a, b, c = (points[..., idx[:, k], :] for k in range(3))
    return b - a, c - b


def limb_bend(keypoints: torch.Tensor, skeleton: Skeleton, targets: torch.Tensor,
              limbs: dict[str, tuple[str, str, str]] | None = None) -> torch.Tensor:
    """Bend of each limb in the keypoints, ``(..., L)`` radians (0 = straight).

    Args:
        keypoints: ``(..., K, 3)`` keypoints.
        skeleton: The chain.
        targets: ``(J,)`` keypoint index per joint (:meth:`Skeleton.target_indices`).
        limbs: Default :data:`LIMBS`.
    Returns:
        ``(..., L)``; NaN where a keypoint is missing.
    """
    idx = targets.to(keypoints.device)[limb_joints(skeleton, limbs).to(keypoints.device)]
    up, low = _links(keypoints, idx)
    return angle_between(up, low)


def limb_link_error(positions: torch.Tensor, keypoints: torch.Tensor, skeleton: Skeleton,
                    targets: torch.Tensor,
                    limbs: dict[str, tuple[str, str, str]] | None = None) -> torch.Tensor:
    """Angle between the chain's and the keypoints' upper and lower link of each limb.

    Args:
        positions: ``(..., J, 3)`` fitted joint positions.
        keypoints: ``(..., K, 3)`` keypoints (any scale).
        skeleton, targets, limbs: As :func:`limb_bend`.
    Returns:
        ``(..., L, 2)`` radians (upper, lower); NaN where a keypoint is missing.
    """
    lj = limb_joints(skeleton, limbs).to(positions.device)
    idx = targets.to(positions.device)[lj]
    kp = keypoints.to(positions)
    c_up, c_low = _links(positions, lj)
    k_up, k_low = _links(kp, idx)
    return torch.stack([angle_between(c_up, k_up), angle_between(c_low, k_low)], -1)


@dataclass(frozen=True)
class LimbExcess:
    """Per frame and limb, a fit against a reference fit (:func:`bent_limb_excess`).

    Attributes:
        excess: ``(..., L)`` radians: the fit's angle to the keypoints' link minus the
            reference's, the larger over the limb's two links (positive: further away).
        bent: ``(..., L)`` bool: the keypoints bend the limb by more than the threshold.
        names: The ``L`` limb names.
    """

    excess: torch.Tensor
    bent: torch.Tensor
    names: tuple[str, ...]

    def violations(self, limit_deg: float = EXCESS_DEG) -> torch.Tensor:
        """``(..., L)`` bool: bent limb-frames more than ``limit_deg`` beyond the reference."""
        return self.bent & (self.excess > math.radians(limit_deg))

    def worst_deg(self) -> float:
        """The largest excess on a bent limb-frame, degrees (``-inf`` when none is bent)."""
        e = self.excess[self.bent]
        return math.degrees(float(e.max())) if e.numel() else -math.inf


def bent_limb_excess(positions: torch.Tensor, reference: torch.Tensor,
                     keypoints: torch.Tensor, skeleton: Skeleton, targets: torch.Tensor,
                     bent_deg: float = BENT_DEG,
                     limbs: dict[str, tuple[str, str, str]] | None = None) -> LimbExcess:
    """How much further than a reference fit a fit ends from the keypoints, per bent limb.

    Args:
        positions: ``(..., T, J, 3)`` the fit's joint positions.
        reference: ``(..., T, J, 3)`` the reference's (the frame-by-frame fit).
        keypoints: ``(..., T, K, 3)`` the keypoints both were fitted to.
        skeleton, targets, limbs: As :func:`limb_bend`.
        bent_deg: A limb is bent where its keypoints bend it by more than this, degrees.
    Returns:
        :class:`LimbExcess` (a limb-frame with a missing keypoint is not bent, excess 0).
    """
    if positions.shape != reference.shape:
        raise ValueError(f"reference: expected the shape of positions {tuple(positions.shape)},"
                         f" got {tuple(reference.shape)}")
    err = limb_link_error(positions, keypoints, skeleton, targets, limbs)
    ref = limb_link_error(reference.to(positions), keypoints, skeleton, targets, limbs)
    excess = torch.nan_to_num((err - ref).amax(-1), nan=0.0)
    bend = limb_bend(keypoints.to(positions), skeleton, targets, limbs)
    bent = torch.nan_to_num(bend, nan=0.0) > math.radians(bent_deg)
    return LimbExcess(excess=excess, bent=bent,
                      names=tuple(LIMBS if limbs is None else limbs))
