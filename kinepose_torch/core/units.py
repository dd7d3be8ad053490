"""Length units: the one table of the units skeletons, keypoints and file formats use."""

from __future__ import annotations

__all__ = ["UNIT_M", "UNIT_SCALE", "KEYPOINT_UNITS", "unit_scale"]

UNIT_M = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Metres per unit, for the physical length units."""

UNIT_SCALE = {**UNIT_M, "normalized": 1.0}
"""Metres per unit of keypoint data; ``"normalized"`` (scale-free data) is kept as is."""

KEYPOINT_UNITS = tuple(UNIT_SCALE)
"""Units keypoint data may be in: ``("m", "cm", "mm", "normalized")``."""


def unit_scale(from_units: str, to_units: str | None) -> float:
    """Factor turning lengths in ``from_units`` into ``to_units`` (m, cm, mm; None = same).

    Raises:
        ValueError: a unit that is not one of :data:`UNIT_M` (unless both are equal).
    """
    if to_units is None or to_units == from_units:
        return 1.0
    if from_units not in UNIT_M or to_units not in UNIT_M:
        raise ValueError(f"units: cannot convert {from_units!r} to {to_units!r}; known "
                         f"{sorted(UNIT_M)}")
    return UNIT_M[from_units] / UNIT_M[to_units]
