"""The warnings of a quality report: named thresholds (:class:`QualityThresholds`) and the
findings they give, each worded with advice (:class:`QualityWarning`).

Every threshold is a field with a documented default; change one with
``dataclasses.replace(QualityThresholds(), rom_bound_fraction=0.8)`` and pass it to
:func:`~kinepose_torch.eval.quality.evaluate_fit`. Command-line spellings of the advice are
given in parentheses (``--units``), API spellings without.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["QualityThresholds", "QualityWarning", "quality_warnings", "WARNING_CODES"]

WARNING_CODES = ("link_error", "worst_frame", "rom_bound", "bone_length", "jitter",
                 "outliers", "bridged", "far_jumps", "solver", "stuck", "subject_height")
"""The ``code`` of each kind of :class:`QualityWarning`."""


@dataclass(frozen=True)
class QualityThresholds:
    """Where a quality figure starts to warn.

    Attributes:
        mean_link_error_deg: Mean link-direction error over the clip (default 10 deg; clean
            real clips fit at 1.5-4 deg).
        worst_frame_deg: Link-direction error of the worst frame (default 45 deg).
        rom_bound_fraction: Fraction of frames in which one joint sits on a ROM bound
            (default 0.5).
        bone_length_cv: Coefficient of variation of an input link's length (default 0.25;
            the shared VideoPose3D clip: 0.02-0.20, its forearms the most).
        jitter_ratio: Output over input position jitter (default 1.5: the fit should
            smooth, not add jitter).
        outlier_fraction: Fraction of keypoint detections rejected as outliers above which
            it warns (default 0: any rejected detection is named).
        bridged_fraction: Fraction of joint-frames not observed (default 0.2).
        subject_height_m: Plausible standing heights of the fitted chain (default 1.0 to
            2.3 m), checked when the input's units are known.
        top_k: How many worst frames and links to list (default 5).
    """

    mean_link_error_deg: float = 10.0
    worst_frame_deg: float = 45.0
    rom_bound_fraction: float = 0.5
    bone_length_cv: float = 0.25
    jitter_ratio: float = 1.5
    outlier_fraction: float = 0.0
    bridged_fraction: float = 0.2
    subject_height_m: tuple[float, float] = (1.0, 2.3)
    top_k: int = 5

    def __post_init__(self) -> None:
        for name in ("mean_link_error_deg", "worst_frame_deg", "rom_bound_fraction",
                     "bone_length_cv", "jitter_ratio", "outlier_fraction", "bridged_fraction"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0:
                raise ValueError(f"QualityThresholds.{name}: a number >= 0, got {v!r}")
        lo, hi = self.subject_height_m
        if not 0 <= lo < hi:
            raise ValueError(f"QualityThresholds.subject_height_m: (low, high) with "
                             f"0 <= low < high, got {self.subject_height_m!r}")
        if not isinstance(self.top_k, int) or self.top_k < 1:
            raise ValueError(f"QualityThresholds.top_k: an int >= 1, got {self.top_k!r}")


@dataclass(frozen=True)
class QualityWarning:
    """One finding: ``code`` (one of :data:`WARNING_CODES`) and a message with advice."""

    code: str
    message: str

    def __str__(self) -> str:
        return self.message


def _top(d: dict[str, float], above: float) -> list[tuple[str, float]]:
    return sorted(((k, v) for k, v in d.items() if math.isfinite(v) and v > above),
                  key=lambda kv: -kv[1])


def quality_warnings(q: dict[str, Any], th: QualityThresholds, *,
                     assumed_units: str | None = None, stuck: bool | None = None,
                     excess: tuple[int, float] | None = None) -> list[QualityWarning]:
    """The warnings of the figures ``q`` (the fields of a
    :class:`~kinepose_torch.eval.quality.FitQuality`) under ``th``; ``stuck`` is the fit's
    ``local_minimum`` verdict (:mod:`kinepose_torch.ik.fidelity`), ``excess`` the count of
    frames whose loss ends > 3 deg above the frame-by-frame fit's and the largest excess."""
    out: list[QualityWarning] = []

    def warn(code: str, msg: str) -> None:
        out.append(QualityWarning(code, msg))

    mean = q["mean_link_error_deg"]
    if math.isfinite(mean) and mean > th.mean_link_error_deg:
        warn("link_error", f"mean link-direction error {mean:.1f} deg (> "
             f"{th.mean_link_error_deg:g}): the keypoints may not be in the named layout "
             "(check the format, left/right and the up axis) or the chain does not fit them")
    if q["worst_frames"] and q["worst_frames"][0][1] > th.worst_frame_deg:
        t, e = q["worst_frames"][0]
        link = q["worst_links"][0][0] if q["worst_links"] else "?"
        warn("worst_frame", f"frame {t} fits at {e:.0f} deg (> {th.worst_frame_deg:g}; worst "
             f"link {link}): look at that frame's keypoints")
    own = {k: v for k, v in q["rom_bound_fraction"].items()
           if k not in q.get("untargeted_joints", ())}
    tight = _top(own, th.rom_bound_fraction)
    if tight:
        shown = ", ".join(f"{n} {100 * v:.0f} %" for n, v in tight[:4])
        warn("rom_bound", f"joints on a ROM bound in most frames: {shown} (> "
             f"{100 * th.rom_bound_fraction:.0f} %): the subject moves past the chain's "
             "ROMs there, or the keypoints are mirrored, swapped or wrongly scaled; check the "
             "keypoints of those frames, or use a chain with wider ROMs (--skeleton)")
    spread = _top(q["bone_length_cv"], th.bone_length_cv)
    if spread:
        shown = ", ".join(f"{n} {v:.2f}" for n, v in spread[:4])
        warn("bone_length", f"input link lengths vary over the clip (coefficient of "
             f"variation {shown} > {th.bone_length_cv:g}): a keypoint is unstable or "
             "the layout is not the one named")
    inp, outp = q["input_jitter_mm"], q["output_jitter_mm"]
    if math.isfinite(inp) and math.isfinite(outp) and inp > 0 and outp > th.jitter_ratio * inp:
        warn("jitter", f"the fitted motion jitters more than its input ({outp:.1f} vs "
             f"{inp:.1f} mm/frame^2): flips or a temporal weight too low (raise lambda, "
             "--lambda)")
    if q["outliers"] and q["outliers"] > th.outlier_fraction * q["frames"] * q["num_keypoints"]:
        where = ", ".join(f"{n} in frame {t}" for t, n in q["outlier_list"][:3])
        more = f" and {q['outliers'] - 3} more" if q["outliers"] > 3 else ""
        warn("outliers", f"{q['outliers']} keypoint detection(s) rejected as outliers "
             f"({where}{more}): they leave their own trajectory and were bridged like "
             "missing keypoints; check the input there")
    if q["joints_bridged_fraction"] > th.bridged_fraction:
        warn("bridged", f"{100 * q['joints_bridged_fraction']:.0f} % of joint-frames are not "
             f"observed ({q['frames_bridged']} frames without any keypoint): those were "
             "interpolated, not measured")
    if q["far_jumps"]:
        warn("far_jumps", f"{q['far_jumps']} far jump(s) left: a joint turns > 90 deg in one "
             "frame while its links barely move (raise lambda, --lambda, or check those "
             "frames)")
    if q["stop_reason"] in ("max_damping", "line_search", "failed"):
        warn("solver", f"the solver stopped with {q['stop_reason']!r}: the result may not "
             "be a minimum (try method 'lm', more iterations, or check the keypoints)")
    if stuck or q["stop_reason"] == "local_minimum":
        where = (f" ({excess[0]} frames end > 3 deg above the frame-by-frame fit, at most "
                 f"{excess[1]:.0f} deg)" if excess else "")
        warn("stuck", f"the temporal fit looks stuck in a local minimum{where}: a limb took "
             "the wrong branch (e.g. its twist) and the re-solves could not leave it; compare "
             "a frame-by-frame fit (--mode frame) or check the keypoints there")
    h = q["subject_height_m"]
    lo, hi = th.subject_height_m
    if h is not None and assumed_units is not None and not lo <= h <= hi:
        warn("subject_height", f"the fitted subject is {h:.2f} m tall (standing), outside "
             f"{lo:g}-{hi:g} m, with the input taken as {assumed_units}: give the units "
             "(--units) or the subject's height (--subject-height)")
    return out
