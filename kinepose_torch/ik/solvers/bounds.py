"""Box bounds by sigmoid reparameterisation, with a margin so bounds stay reachable.

``x = lo' + w' * sigmoid(4 u / w')`` (``w' = hi' - lo'``; unit slope at the centre) maps
an unconstrained ``u`` into the ROM box widened by ``margin`` (a fraction of each range, on
both sides): ``lo' = lo - margin * (hi - lo)``. The
plain map (``margin = 0``) has a vanishing gradient factor ``sigmoid'(u)`` at the bounds, and
straight knees and elbows (angle 0) ARE a bound, so a plain sigmoid stalls there. With a
margin the true bound sits at ``sigmoid = margin / (1 + 2 margin)`` where the factor is still
healthy. The optimised objective then evaluates the loss at the point clamped back into the
true box plus a quadratic penalty on the excess (:func:`box_penalty`): the function is
continuous, flat-plus-penalty outside the box, so its minimisers lie in the true box and the
loss reported at the clamped point is the loss the solver saw.

Unbounded parameters (the root's rotation vector, ``+-inf`` bounds) map by the identity.
All functions are pure and batched over leading dims; shapes ``(..., P)``.
"""

from __future__ import annotations

import torch

from ...core.skeleton import clamp_box

__all__ = ["widen_box", "sigmoid_to_box", "box_to_sigmoid", "box_penalty"]


def widen_box(lower: torch.Tensor, upper: torch.Tensor, margin: float = 0.0
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """The box widened by ``margin * (hi - lo)`` on each side (infinite bounds unchanged).

    Args:
        lower, upper: ``(P,)`` bounds (radians), ``+-inf`` where unbounded.
        margin: Non-negative fraction of each range.
    Returns:
        ``(lower', upper')``, each ``(P,)``.
    """
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    finite = torch.isfinite(lower) & torch.isfinite(upper)
    width = torch.where(finite, upper - lower, torch.zeros_like(lower))
    return lower - margin * width, upper + margin * width


def sigmoid_to_box(u: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """``x = lo + w * sigmoid(4 u / w)``, ``w = hi - lo``, where both bounds are finite, else ``u``.

    The ``4 / w`` scale gives ``dx/du = 1`` at the centre of every range, as for the
    unbounded root: without it a narrow range (the spine's 0.1 rad) is a ``1 / w**2`` steeper
    direction of the objective in ``u`` and quasi-Newton methods crawl along it. A
    zero-width range (``lo == hi``) gives ``x = lo`` with a zero gradient.

    Args:
        u: ``(..., P)`` unconstrained values.
        lower, upper: ``(P,)`` bounds, ``+-inf`` where unbounded.
    Returns:
        ``(..., P)`` values inside ``[lower, upper]``.
    """
    finite = torch.isfinite(lower) & torch.isfinite(upper)
    lo = torch.where(finite, lower, torch.zeros_like(lower)).to(u)
    width = torch.where(finite, upper - lower, torch.zeros_like(lower)).to(u)
    # unit slope at the centre: a narrow range (spine: 0.1 rad) is not a steep valley in u
    z = 4.0 * u / torch.where(width > 0, width, torch.ones_like(width))
    # where(): the unbounded branch never sees inf, so no NaN reaches either gradient
    return torch.where(finite.to(u.device), lo + width * torch.sigmoid(z), u)


def box_to_sigmoid(x: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor,
                   clip: float = 1e-4) -> torch.Tensor:
    """Inverse of :func:`sigmoid_to_box`, with ``sigmoid(u)`` clipped to ``[clip, 1 - clip]``.

    Args:
        x: ``(..., P)`` values (outside points are clipped, not rejected).
        lower, upper: ``(P,)`` bounds, ``+-inf`` where unbounded.
        clip: Keeps ``u`` finite (``|u| <= logit(1 - clip)``) for points on a bound.
    Returns:
        ``(..., P)`` unconstrained values.
    """
    finite = (torch.isfinite(lower) & torch.isfinite(upper)).to(x.device)
    lo = torch.where(finite, lower.to(x), torch.zeros_like(x))
    width = torch.where(finite, (upper - lower).to(x), torch.ones_like(x))
    width = torch.where(width > 0, width, torch.ones_like(width))
    s = ((x - lo) / width).clamp(clip, 1.0 - clip)
    return torch.where(finite, 0.25 * width * torch.logit(s), x)


def box_penalty(x: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Clamp into ``[lower, upper]`` and the summed squared excess.

    Args:
        x: ``(..., P)``.
        lower, upper: ``(P,)`` true bounds (``+-inf`` allowed).
    Returns:
        ``(clamped (..., P), excess (...))`` with ``excess = sum((x - clamped) ** 2)`` in
        radians squared.
    """
    clamped = clamp_box(x, lower, upper)
    d = x - clamped
    return clamped, (d * d).sum(-1)
