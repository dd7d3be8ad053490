"""Text, JSON and table forms of a :class:`~kinepose_torch.eval.quality.FitQuality`.

* :func:`quality_lines`: the few lines ``kinepose fit`` prints (figures, then warnings);
* :func:`quality_dict`: plain data for the ``X.quality.json`` sidecar (per-frame error and
  per-link means included, the ``(T, L)`` matrix left out);
* :func:`quality_table`: one row per file for a folder run (Markdown / plain text).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from .quality import FitQuality

__all__ = ["quality_lines", "quality_dict", "quality_row", "quality_table", "TABLE_COLUMNS"]


def _f(x: float | None, spec: str = ".2f") -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, spec)


def _jitter(q: FitQuality, mm: float) -> str:
    s = f"{_f(mm, '.1f')} mm/frame^2"
    ps = q.per_second(mm)
    return s + (f" ({_f(ps / 1000, '.2f')} m/s^2 at {q.fps:g} fps)" if ps is not None else "")


def quality_lines(q: FitQuality, warnings: bool = True) -> list[str]:
    """The printed summary: 3-4 lines of figures, then one line per warning."""
    wf = ", ".join(f"{t} ({e:.0f} deg)" for t, e in q.worst_frames[:3]) or "n/a"
    wl = ", ".join(f"{n} {m:.1f}" for n, m, _, _ in q.worst_links[:3]) or "n/a"
    top = sorted(q.rom_bound_fraction.items(), key=lambda kv: -kv[1])[:3]
    rom = ", ".join(f"{n} {100 * v:.0f} %" for n, v in top if v > 0) or "none"
    lines = [
        f"link-direction error: mean {_f(q.mean_link_error_deg)} deg; worst frames {wf}; "
        f"worst links (mean deg) {wl}",
        f"on a ROM bound: {100 * q.frames_on_bound_fraction:.0f} % of frames; most {rom}",
        f"jitter: input {_jitter(q, q.input_jitter_mm)}, output {_jitter(q, q.output_jitter_mm)}"
        f", angles {_f(q.output_jitter_deg, '.2f')} deg/frame^2"
        + (f"; Accel error {_f(q.accel_error_mm, '.2f')} mm/frame^2"
           if q.accel_error_mm is not None else ""),
        f"repairs: {q.outliers} outlier keypoints rejected, {q.frames_bridged} frames bridged, "
        f"{q.far_jumps} far jumps left; solver {q.stop_reason}"
        + (f"; subject {q.subject_height_m:.2f} m" if q.subject_height_m is not None else ""),
    ]
    if warnings:
        lines += [f"warning: {w.message}" for w in q.warnings]
    return lines


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def quality_dict(q: FitQuality) -> dict[str, Any]:
    """JSON-ready data of a report (NaN as ``null``)."""
    frame = [_num(float(v)) for v in q.frame_error_deg.tolist()]
    link_mean = {}
    for i, n in enumerate(q.link_names):
        col = q.link_error_deg[:, i]
        col = col[col == col]
        link_mean[n] = _num(float(col.mean())) if col.numel() else None
    return {
        "frames": q.frames, "fps": q.fps, "mean_link_error_deg": _num(q.mean_link_error_deg),
        "worst_frames": [{"frame": t, "deg": _num(e)} for t, e in q.worst_frames],
        "worst_links": [{"link": n, "mean_deg": _num(m), "worst_frame": t, "worst_deg": _num(e)}
                        for n, m, t, e in q.worst_links],
        "link_mean_error_deg": link_mean,
        "frame_error_deg": frame,
        "rom_bound_fraction": {k: _num(v) for k, v in q.rom_bound_fraction.items()},
        "frames_on_bound_fraction": _num(q.frames_on_bound_fraction),
        "bone_length_cv": {k: _num(v) for k, v in q.bone_length_cv.items()},
        "jitter": {"input_mm_per_frame2": _num(q.input_jitter_mm),
                   "output_mm_per_frame2": _num(q.output_jitter_mm),
                   "output_deg_per_frame2": _num(q.output_jitter_deg),
                   "accel_error_mm_per_frame2": _num(q.accel_error_mm), "fps": q.fps},
        "outliers": q.outliers, "outlier_keypoints": q.outlier_keypoints,
        "frames_bridged": q.frames_bridged,
        "joints_bridged_fraction": _num(q.joints_bridged_fraction),
        "far_jumps": q.far_jumps, "stop_reason": q.stop_reason,
        "subject_height_m": _num(q.subject_height_m),
        "warnings": [{"code": w.code, "message": w.message} for w in q.warnings],
        "thresholds": {k: getattr(q.thresholds, k) for k in q.thresholds.__dataclass_fields__},
    }


TABLE_COLUMNS = ("file", "frames", "link err (deg)", "worst frame (deg)", "on bound (%)",
                 "max bone CV", "jitter in/out (mm/f^2)", "outliers", "bridged", "far jumps",
                 "warnings")


def quality_row(name: str, q: FitQuality) -> list[str]:
    """One table row (:data:`TABLE_COLUMNS`)."""
    cvs = [v for v in q.bone_length_cv.values() if math.isfinite(v)]
    worst = q.worst_frames[0] if q.worst_frames else None
    return [name, str(q.frames), _f(q.mean_link_error_deg),
            "n/a" if worst is None else f"{worst[1]:.0f} (frame {worst[0]})",
            f"{100 * q.frames_on_bound_fraction:.0f}", _f(max(cvs) if cvs else None, ".3f"),
            f"{_f(q.input_jitter_mm, '.1f')} / {_f(q.output_jitter_mm, '.1f')}",
            str(q.outliers), str(q.frames_bridged), str(q.far_jumps),
            ", ".join(w.code for w in q.warnings) or "-"]


def quality_table(rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table of :func:`quality_row` rows (a failed file may give its own row)."""
    head = "| " + " | ".join(TABLE_COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in TABLE_COLUMNS) + "|"
    body = ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join([head, sep, *body]) + "\n"
