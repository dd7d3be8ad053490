"""Is the keypoint layout the one named? Read from the keypoints' own geometry.

A file of unnamed points (``.npy``, header-less CSV) says nothing about its order: COCO-17
read as Human3.6M-17 still has 17 points, fits, and ends at a large error. A body, though,
has limbs of constant length and a left side as long as its right, so each candidate layout
is scored on the canonical links it implies (:data:`LINKS`, H36M-17 names):

* **constancy** — the median coefficient of variation of the link lengths over frames (a
  rigid limb: ~0; lifters: 0.02-0.1; links between unrelated points vary far more);
* **symmetry** — the median relative difference between each left link and its right twin.

:func:`check_layout` scores the named format and every built-in format with the same number
of keypoints and reports the best one when it is clearly better (:class:`LayoutCheck`);
:func:`formats_with` lists formats by keypoint count (``33 -> mediapipe33``) and
:func:`describe_shape` names 2D keypoints as such.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from .formats import CANONICAL_NAMES, KeypointFormat, as_format, list_formats, to_canonical

__all__ = ["LINKS", "TWINS", "LayoutScore", "LayoutCheck", "layout_score", "check_layout",
           "formats_with", "describe_shape", "MARGIN"]

LINKS: tuple[tuple[str, str], ...] = (
    ("Hip", "RHip"), ("RHip", "RKnee"), ("RKnee", "RAnkle"), ("Hip", "LHip"),
    ("LHip", "LKnee"), ("LKnee", "LAnkle"), ("Hip", "Spine"), ("Spine", "Thorax"),
    ("Thorax", "Head"), ("Thorax", "LShoulder"), ("LShoulder", "LElbow"),
    ("LElbow", "LWrist"), ("Thorax", "RShoulder"), ("RShoulder", "RElbow"),
    ("RElbow", "RWrist"), ("LHip", "RHip"), ("LShoulder", "RShoulder"))
"""Links of the canonical layout whose lengths a body keeps (H36M-17 names)."""
TWINS: tuple[tuple[tuple[str, str], tuple[str, str]], ...] = (
    (("Hip", "LHip"), ("Hip", "RHip")), (("LHip", "LKnee"), ("RHip", "RKnee")),
    (("LKnee", "LAnkle"), ("RKnee", "RAnkle")),
    (("Thorax", "LShoulder"), ("Thorax", "RShoulder")),
    (("LShoulder", "LElbow"), ("RShoulder", "RElbow")),
    (("LElbow", "LWrist"), ("RElbow", "RWrist")))
"""Left links of :data:`LINKS` and their right twins."""

MARGIN = 2.0
"""A candidate replaces the named format when its score is this many times lower."""


@dataclass(frozen=True)
class LayoutScore:
    """How body-like a layout makes the data (lower is better).

    Attributes:
        format: The format scored.
        constancy: Median coefficient of variation of the link lengths.
        symmetry: Median relative left/right difference of twin links.
    """

    format: str
    constancy: float
    symmetry: float

    @property
    def score(self) -> float:
        """``constancy + symmetry`` (NaN parts count as 1: unmeasurable is implausible)."""
        c = self.constancy if math.isfinite(self.constancy) else 1.0
        s = self.symmetry if math.isfinite(self.symmetry) else 1.0
        return c + s


@dataclass(frozen=True)
class LayoutCheck:
    """What the geometry says about the named layout.

    Attributes:
        named: The format named by the caller.
        scores: :class:`LayoutScore` of the named format and its same-size candidates,
            best first.
        likely: The best-scoring format when it beats the named one by :data:`MARGIN`
            (``None``: the named one is plausible).
    """

    named: str
    scores: tuple[LayoutScore, ...]
    likely: str | None

    @property
    def ok(self) -> bool:
        """The named layout is the plausible one."""
        return self.likely is None


def _cv(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    if len(x) < 2 or x.mean() <= 0:
        return math.nan
    return float(x.std() / x.mean())


def layout_score(points: Any, fmt: str | KeypointFormat) -> LayoutScore:
    """Score ``points`` read in the layout ``fmt``.

    Args:
        points: ``(T, K, 3)`` keypoints in ``fmt`` order (numpy or torch), any units.
        fmt: The layout to read them in.
    """
    fmt = as_format(fmt)
    if type(points).__module__.startswith("torch"):
        points = points.detach().cpu().double().numpy()
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        c = to_canonical(np.asarray(points, dtype=float), fmt)
        idx = {n: i for i, n in enumerate(CANONICAL_NAMES)}
        length = {(a, b): np.linalg.norm(c[:, idx[b]] - c[:, idx[a]], axis=-1)
                  for a, b in LINKS}
        cvs = [_cv(v) for v in length.values()]
        cvs = [v for v in cvs if math.isfinite(v)]
        sym = []
        for left, right in TWINS:
            ml, mr = np.nanmedian(length[left]), np.nanmedian(length[right])
            if np.isfinite(ml) and np.isfinite(mr) and ml + mr > 0:
                sym.append(abs(ml - mr) / (0.5 * (ml + mr)))
    return LayoutScore(fmt.name, float(np.median(cvs)) if cvs else math.nan,
                       float(np.median(sym)) if sym else math.nan)


def formats_with(num_keypoints: int) -> list[str]:
    """Built-in formats with ``num_keypoints`` keypoints per frame."""
    return [n for n in list_formats() if as_format(n).num_keypoints == num_keypoints]


def check_layout(points: Any, fmt: str | KeypointFormat) -> LayoutCheck:
    """Score the named layout against the built-in ones of the same size.

    Args:
        points: ``(T, K, 3)`` keypoints as read (named format's order claimed).
        fmt: The named format.
    Returns:
        :class:`LayoutCheck` (``likely`` set when another layout is clearly more body-like).
    """
    fmt = as_format(fmt)
    k = int(np.shape(points)[-2])
    names = [fmt.name] + [n for n in formats_with(k) if n != fmt.name]
    scores = []
    for n in names:
        try:
            scores.append(layout_score(points, fmt if n == fmt.name else n))
        except ValueError:  # a format without the canonical targets
            continue
    scores.sort(key=lambda s: s.score)
    own = next((s for s in scores if s.format == fmt.name), None)
    best = scores[0] if scores else None
    likely = None
    if own is not None and best is not None and best.format != fmt.name \
            and own.score > MARGIN * best.score and own.score - best.score > 0.05:
        likely = best.format
    return LayoutCheck(fmt.name, tuple(scores), likely)


def describe_shape(shape: tuple[int, ...]) -> str | None:
    """A hint for an array that is not ``(T, K, 3)``: 2D keypoints, or a keypoint count that
    names a format; ``None`` when there is nothing to say."""
    if len(shape) in (2, 3) and shape[-1] == 2:
        k = shape[-2]
        like = formats_with(k)
        lay = f" ({k} keypoints as in {', '.join(like)})" if like else ""
        return (f"these are 2D keypoints, (T, {k}, 2){lay}; the fit needs 3D keypoints: "
                "lift them first with a 2D-to-3D lifter (VideoPose3D, MotionBERT)")
    return None
