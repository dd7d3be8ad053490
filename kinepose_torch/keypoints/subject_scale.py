"""Metres per data unit of a keypoint file: stated units, a format's documented scale, or a
known subject height.

The fit compares link directions and is scale-free, but its outputs (BVH offsets, root
translation, the subject-scaled chain) are lengths. :func:`input_scale` decides how long one
unit of the data is, in this order:

1. ``subject_height`` (metres, standing height) given: the data are scaled so that the
   subject's ankle-to-head height (:func:`~.anatomy.estimate_body_size`) is
   ``(1 - ANKLE_HEIGHT_FRACTION) * subject_height``;
2. physical units (``"m"``, ``"cm"``, ``"mm"``): their length;
3. ``"normalized"`` data of a format with a documented scale (``metres_per_unit`` in its
   YAML, e.g. ``cmu_bvh``: 1/0.45 inch): that scale;
4. other ``"normalized"`` data (MotionBERT's image-width units): scaled to a subject of
   :data:`DEFAULT_SUBJECT_HEIGHT_M`, said so in the :class:`InputScale`'s description.

The description names the assumption, so that a result of implausible size can say which
units it assumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..core.units import UNIT_M
from .formats import KeypointFormat, as_format

__all__ = ["ANKLE_HEIGHT_FRACTION", "DEFAULT_SUBJECT_HEIGHT_M", "InputScale", "input_scale"]

ANKLE_HEIGHT_FRACTION = 0.039
"""Ankle-joint height over standing height (Winter, *Biomechanics and Motor Control of Human
Movement*, segment-length table): standing height = ankle-to-head / (1 - 0.039)."""
DEFAULT_SUBJECT_HEIGHT_M = 1.70
"""Standing height assumed for scale-free (``"normalized"``) data without a documented scale."""


@dataclass(frozen=True)
class InputScale:
    """How long one data unit is.

    Attributes:
        metres_per_unit: Metres per unit of the data.
        units: The units the data were taken in (``"m"``, ``"cm"``, ``"mm"``,
            ``"normalized"``).
        source: ``"subject_height"``, ``"units"``, ``"format"`` or ``"assumed"``.
        description: The assumption in words, e.g. ``"cmu_bvh's documented scale (0.0564 m
            per unit)"``.
    """

    metres_per_unit: float
    units: str
    source: str
    description: str


def _ankle_to_head(points: Any, fmt: KeypointFormat) -> float:
    from .anatomy import estimate_body_size

    return estimate_body_size(points, fmt, "m").height  # in data units


def input_scale(points: Any, fmt: str | KeypointFormat, units: str,
                subject_height: float | None = None) -> InputScale:
    """Metres per data unit of ``points`` (see the module doc for the order).

    Args:
        points: ``(T, K, 3)`` keypoints in ``fmt`` order, in the file's units.
        fmt: Their format.
        units: The units option (``"m"``, ``"cm"``, ``"mm"``, ``"normalized"``).
        subject_height: Standing height of the subject, metres (``None``: not known).
    Returns:
        :class:`InputScale`.
    Raises:
        ValueError: ``subject_height`` not a plausible positive number, or the data's height
            cannot be measured for it.
    """
    fmt = as_format(fmt)
    if subject_height is not None:
        h = subject_height
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not 0.3 <= h <= 3.0:
            raise ValueError(f"subject_height: a standing height in metres (0.3 to 3.0), got "
                             f"{subject_height!r}")
        data_h = _ankle_to_head(points, fmt)
        if not (math.isfinite(data_h) and data_h > 0):
            raise ValueError("subject_height: the subject's height cannot be measured in "
                             "these keypoints (no ankle-to-head segment)")
        mpu = (1.0 - ANKLE_HEIGHT_FRACTION) * float(h) / data_h
        return InputScale(mpu, units, "subject_height",
                          f"scaled to a {float(h):.2f} m subject (subject_height)")
    if units in UNIT_M:
        return InputScale(UNIT_M[units], units, "units", units)
    if units != "normalized":
        raise ValueError(f"units: one of m, cm, mm, normalized, got {units!r}")
    if fmt.metres_per_unit is not None:
        return InputScale(float(fmt.metres_per_unit), units, "format",
                          f"{fmt.name}'s documented scale ({fmt.metres_per_unit:.4g} m per "
                          "unit)")
    data_h = _ankle_to_head(points, fmt)
    if not (math.isfinite(data_h) and data_h > 0):
        return InputScale(1.0, units, "assumed", "normalized, kept as metres (no size "
                          "measurable)")
    mpu = (1.0 - ANKLE_HEIGHT_FRACTION) * DEFAULT_SUBJECT_HEIGHT_M / data_h
    return InputScale(mpu, units, "assumed", f"normalized, scaled to an assumed "
                      f"{DEFAULT_SUBJECT_HEIGHT_M:.2f} m subject (give subject_height)")
