"""Units and axes checked against anatomy: is the converted subject a plausible person?

A wrong unit (a file in metres read as millimetres) or a wrong up axis still gives a fit and a
normal-looking error figure, since the fit compares link directions only. These checks look at
the data after the options are applied:

- **size**: the subject's ankle-to-head height, from the robust link lengths of
  :func:`~kinepose_torch.keypoints.scaling.scale_skeleton` measured against the built-in
  ``kinepose19`` chain (its median length ratio times the chain's 1.58 m ankle-to-head height),
  must lie in :data:`PLAUSIBLE_HEIGHT_M`; otherwise the units that would make it plausible are
  suggested (:func:`suggest_units`). ``"normalized"`` data have no absolute size: not checked.
- **up axis**: the data's own up direction (mean hip->thorax, hip->head, ankles->hip;
  :func:`~kinepose_torch.keypoints.reference_frames.estimate_up_axis`) must be within
  ``tolerance_deg`` of the ``up_axis`` option.
- **handedness**: :func:`~kinepose_torch.keypoints.reference_frames.check_handedness`.

:func:`check_frame` returns a :class:`FrameCheck` with the findings; callers word the
messages in their own spelling (the CLI writes ``--units m``, ``--up-axis -y``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.units import UNIT_SCALE
from .formats import KeypointFormat, as_format
from .reference_frames import check_handedness, up_axis_angle

__all__ = ["PLAUSIBLE_HEIGHT_M", "BodySize", "FrameCheck", "estimate_body_size",
           "suggest_units", "check_frame"]

PLAUSIBLE_HEIGHT_M = (0.5, 2.5)
"""Ankle-to-head heights (metres) accepted as a person's (children to very tall adults)."""

_TYPICAL_HEIGHT_M = 1.6  # the suggestion picks the unit whose height is nearest (log scale)


@dataclass(frozen=True)
class BodySize:
    """The subject's size after conversion.

    Attributes:
        height: Ankle-to-head height, metres (NaN when no segment could be measured).
        segments: ``"Parent->Child"`` joint names of ``kinepose19`` -> measured length,
            metres (NaN where too few frames).
        factor: Median ratio of the measured lengths to ``kinepose19``'s.
    """

    height: float
    segments: dict[str, float]
    factor: float


@dataclass(frozen=True)
class FrameCheck:
    """What the data say about the ``units`` and ``up_axis`` options.

    Attributes:
        units: The units checked.
        height: Ankle-to-head height in metres under ``units`` (NaN: unknown).
        units_plausible: ``True``/``False``; ``None`` when not checked (``"normalized"``, or
            the size could not be measured).
        suggested_units: A unit giving a plausible height when ``units`` does not (``None``
            if none does or none is needed).
        up_axis: The up axis checked.
        data_up_axis: The data's nearest up axis (``None``: undetermined).
        up_angle_deg: Angle between the data's up direction and ``up_axis`` (``None``:
            undetermined).
        up_plausible: ``up_angle_deg <= tolerance``; ``None`` when undetermined.
        handedness: Agreement in ``[-1, 1]`` of :func:`check_handedness` (``None``: unknown).
        mirrored: The data look mirrored (``handedness`` below ``-0.2``).
    """

    units: str
    height: float
    units_plausible: bool | None
    suggested_units: str | None
    up_axis: str
    data_up_axis: str | None
    up_angle_deg: float | None
    up_plausible: bool | None
    handedness: float | None
    mirrored: bool

    @property
    def ok(self) -> bool:
        """No finding (unchecked counts as fine)."""
        return self.units_plausible is not False and self.up_plausible is not False


def estimate_body_size(points: Any, fmt: str | KeypointFormat, units: str) -> BodySize:
    """Height and link lengths of the subject in ``points``.

    Args:
        points: ``(T, K, 3)`` keypoints in ``fmt`` order (numpy or torch), in ``units``;
            any frame (lengths only).
        fmt: Their format.
        units: ``"m"``, ``"cm"`` or ``"mm"``.

    Returns:
        :class:`BodySize` in metres (NaN height when nothing is measurable).

    Raises:
        ValueError: bad shapes or units (``"normalized"`` has no size).
    """
    from .scaling import scale_skeleton

    if units not in ("m", "cm", "mm"):
        raise ValueError(f"units: must be 'm', 'cm' or 'mm' to measure a size, got {units!r}")
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            _, report = scale_skeleton("kinepose19", points, fmt, units=units, keep_size=False)
    except ValueError as e:
        if "no segment" in str(e) or "too few frames" in str(e):
            return BodySize(math.nan, {}, math.nan)
        raise
    template = _template_height()
    segs = {f"{k.parent}->{k.child}": float(k.measured) for k in report.links}
    f = float(report.overall_factor)
    return BodySize(f * template if math.isfinite(f) else math.nan, segs, f)


def _template_height() -> float:
    from ..core.config import load_skeleton_config

    cfg = load_skeleton_config("kinepose19")
    z = {j.name: float(j.position[2]) for j in cfg.joints}
    return z["Head"] - min(z["AnkleL"], z["AnkleR"])


def suggest_units(height: float, units: str) -> str | None:
    """The unit among m, cm, mm under which a subject ``height`` metres tall (read as
    ``units``) would be plausible, nearest a typical height; ``None`` if none is."""
    if not (math.isfinite(height) and height > 0) or units not in ("m", "cm", "mm"):
        return None
    lo, hi = PLAUSIBLE_HEIGHT_M
    best, best_d = None, math.inf
    for u in ("m", "cm", "mm"):
        h = height / UNIT_SCALE[units] * UNIT_SCALE[u]
        d = abs(math.log(h / _TYPICAL_HEIGHT_M))
        if lo <= h <= hi and d < best_d:
            best, best_d = u, d
    return best


def check_frame(points: Any, fmt: str | KeypointFormat, up_axis: str, units: str,
                tolerance_deg: float = 60.0) -> FrameCheck:
    """Check ``units`` and ``up_axis`` against the anatomy in ``points``.

    Args:
        points: ``(T, K, 3)`` keypoints in ``fmt`` order, in the input frame and units.
        fmt: Their format.
        up_axis: The input's up axis option (``"z"``, ``"-y"``, ...).
        units: The input's units option (``"m"``, ``"cm"``, ``"mm"``, ``"normalized"``).
        tolerance_deg: Largest accepted angle between the data's up and ``up_axis``.

    Returns:
        :class:`FrameCheck`.
    """
    fmt = as_format(fmt)
    height, plausible, suggestion = math.nan, None, None
    if units in ("m", "cm", "mm"):
        height = estimate_body_size(points, fmt, units).height
        if math.isfinite(height):
            lo, hi = PLAUSIBLE_HEIGHT_M
            plausible = lo <= height <= hi
            suggestion = None if plausible else suggest_units(height, units)
        elif math.isinf(height):
            plausible = False
    est, angle = up_axis_angle(points, up_axis, fmt)
    up_ok = None if angle is None else angle <= tolerance_deg
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hand = check_handedness(points, fmt)
    return FrameCheck(units=units, height=float(height), units_plausible=plausible,
                      suggested_units=suggestion, up_axis=up_axis, data_up_axis=est,
                      up_angle_deg=angle, up_plausible=up_ok, handedness=hand,
                      mirrored=hand is not None and hand < -0.2)
