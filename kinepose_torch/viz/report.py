"""``kinepose report``: one self-contained, offline HTML file that shows a fit.

The page holds a 3D playback of the fitted skeleton over its keypoints (drag to turn, play /
pause, frame slider, speed, joints coloured by side, link error or ROM use), the per-frame
link-direction error, every DOF's angle curve over its ROM band, the quality figures
(:func:`~kinepose_torch.viz.motion_data.quality_figures`) and the options that ran. The
JavaScript (``assets/report.js``, no library) and the data are inlined: nothing is fetched,
so it opens from ``file://`` without a network and can be mailed. Arrays are stored as
base64 int16 (positions to 1 mm, angles to 0.01 deg): the 900-frame VideoPose3D clip makes
a file of about 0.5 MB (see docs/viewer.md).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import string
from pathlib import Path
from typing import Any

import numpy as np

from ..io.atomic import atomic_write, check_writable
from ..keypoints.sides import body_side
from .motion_data import MotionView, quality_figures

__all__ = ["report_html", "write_report", "encode_array", "default_camera", "COLOURS"]

COLOURS = {"L": "#1f77b4", "R": "#d62728", "C": "#555555", "keypoints": "#2ca02c"}
"""Skeleton links by body side, and the keypoints (CSS colours)."""

_ASSETS = Path(__file__).with_name("assets")


def encode_array(x: np.ndarray | None, step: float) -> dict[str, Any] | None:
    """``x`` quantised to multiples of ``step`` as base64 little-endian int16 (int32 where a
    value does not fit), NaN as the type's minimum; ``None`` stays ``None``."""
    if x is None:
        return None
    a = np.asarray(x, dtype=np.float64)
    q = np.round(a / step)
    finite = np.isfinite(q)
    big = bool(finite.any() and np.abs(q[finite]).max() > 32767)
    dtype = np.dtype("<i4") if big else np.dtype("<i2")
    nan = np.iinfo(dtype).min
    out = np.where(finite, q, nan).astype(dtype)
    return {"shape": list(a.shape), "step": step, "int32": big,
            "b64": base64.b64encode(out.tobytes()).decode("ascii")}


def default_camera(view: MotionView) -> dict[str, Any]:
    """A camera that sees the whole motion from the subject's front-left, 20 deg above."""
    pos = view.positions
    finite = pos[np.isfinite(pos).all(-1)]
    lo, hi = finite.min(0), finite.max(0)
    root = pos[:, 0]
    travel = float(np.linalg.norm(np.nanmax(root[:, :2], 0) - np.nanmin(root[:, :2], 0)))
    follow = travel > 1.0
    sides = [body_side(n) for n in view.joint_names]
    left = [j for j, s in enumerate(sides) if s == "L"]
    right = [j for j, s in enumerate(sides) if s == "R"]
    azimuth = 30.0
    if left and right:
        lr = np.nanmean(pos[:, left] - pos[:, right], axis=(0, 1))
        fwd = np.cross(lr, [0.0, 0.0, 1.0])  # our frame: forward = left x up
        if np.linalg.norm(fwd[:2]) > 1e-9:
            azimuth = math.degrees(math.atan2(fwd[1], fwd[0])) + 30.0
    height = float(max(hi[2] - lo[2], 0.5))
    extent = float(max(height, (hi[:2] - lo[:2]).max() if not follow else height))
    return {"target": [float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2),
                       float((lo[2] + hi[2]) / 2)],
            "follow": follow, "distance": 1.9 * extent, "fov": 40.0, "azimuth": azimuth,
            "elevation": 20.0, "grid": float(max(1.0, round(extent)))}


def _payload(view: MotionView) -> dict[str, Any]:
    err = view.link_error_deg
    scale = 20.0
    if err is not None and np.isfinite(err).any():
        scale = float(max(5.0, np.nanpercentile(err, 99)))
    return {
        "name": view.name, "frames": view.num_frames, "fps": view.fps,
        "joint_names": view.joint_names, "parents": view.parents,
        "sides": [body_side(n) for n in view.joint_names],
        "param_names": view.param_names,
        "lower_deg": [None if not math.isfinite(v) else float(v) for v in
                      (view.lower_deg if view.lower_deg is not None else [])],
        "upper_deg": [None if not math.isfinite(v) else float(v) for v in
                      (view.upper_deg if view.upper_deg is not None else [])],
        "positions": encode_array(view.positions, 1e-3),
        "keypoints": encode_array(view.keypoints, 1e-3),
        "keypoint_links": [list(p) for p in view.keypoint_links],
        "params_deg": encode_array(view.params_deg, 0.01),
        "link_error_deg": encode_array(err, 0.01),
        "joint_error_deg": encode_array(view.joint_error_deg, 0.1),
        "rom_use": encode_array(view.rom_use, 0.001),
        "error_scale": scale, "camera": default_camera(view), "colours": COLOURS,
    }


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e4 else f"{v:,.0f}"
    return html.escape(str(v))


def _figures_table(q: dict[str, Any]) -> str:
    rows = [("frames", q["frames"]), ("frame rate", f"{q['fps']:g} fps"),
            ("duration", f"{q['duration_s']:.2f} s")]
    le = q.get("link_error_deg")
    if le:
        rows.append(("link-direction error", f"mean {le['mean']:.2f} deg, median "
                     f"{le['median']:.2f}, p95 {le['p95']:.2f}, max {le['max']:.2f}"))
    if q.get("worst_frames"):
        rows.append(("worst frames", ", ".join(f"{t} ({e:.1f} deg)"
                                               for t, e in q["worst_frames"])))
    if "frames_on_bound" in q:
        rows.append(("frames with a DOF on a ROM bound", q["frames_on_bound"]))
    if q.get("rom_on_bound"):
        top = sorted(q["rom_on_bound"].items(), key=lambda kv: -kv[1])[:8]
        rows.append(("on a bound (share of frames)",
                     ", ".join(f"{n} {100 * f:.0f}%" for n, f in top)))
    if q.get("joint_error_deg"):
        top = sorted(q["joint_error_deg"].items(), key=lambda kv: -kv[1])[:6]
        rows.append(("link error by joint (worst)", ", ".join(f"{n} {e:.1f} deg"
                                                              for n, e in top)))
    if "jitter_mm" in q:
        rows.append(("jitter (2nd difference of joint positions)", f"{q['jitter_mm']:.2f} mm"))
    return "\n".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in rows)


def _info_table(info: dict[str, Any]) -> str:
    rows = []
    for k, v in info.items():
        if isinstance(v, list) and all(isinstance(x, str) for x in v):
            text = "<br>".join(html.escape(x) for x in v)
        elif isinstance(v, (dict, list)):
            text = f"<pre>{html.escape(json.dumps(v, indent=1, default=str))}</pre>"
        else:
            text = _fmt(v)
        rows.append(f"<tr><th>{html.escape(str(k))}</th><td>{text}</td></tr>")
    return "\n".join(rows) or "<tr><td>(not recorded in this file)</td></tr>"


def report_html(view: MotionView, title: str | None = None) -> str:
    """The report page of one motion, as a string (see the module doc)."""
    js = (_ASSETS / "report.js").read_text(encoding="utf-8")
    css = (_ASSETS / "report.css").read_text(encoding="utf-8")
    data = json.dumps(_payload(view), separators=(",", ":"), allow_nan=False)
    data = data.replace("</", "<\\/")  # never closes the script element
    title = title or f"kinepose report: {view.name}"
    figures = _figures_table(quality_figures(view))
    kp_note = "" if view.keypoints is not None else " (no keypoints stored in the file)"
    page = string.Template((_ASSETS / "report.html").read_text(encoding="utf-8"))
    return page.substitute(title=html.escape(title), css=css, kp_note=kp_note,
                           col_L=COLOURS["L"], col_R=COLOURS["R"], col_kp=COLOURS["keypoints"],
                           figures=figures, info=_info_table(view.info), data=data, js=js)


def write_report(path: str | os.PathLike, view: MotionView, *, title: str | None = None,
                 overwrite: bool = False) -> int:
    """Write the report of ``view`` to ``path`` (``.html``), atomically; returns its size in
    bytes.

    Raises:
        ValueError: ``path`` does not end in ``.html``/``.htm``, or cannot be written.
        FileExistsError: ``path`` exists and ``overwrite`` is False.
    """
    p = Path(path)
    if p.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"--out {p}: the report is an .html file")
    check_writable(p, overwrite)
    text = report_html(view, title).encode("utf-8")
    with atomic_write(p, "wb", overwrite=overwrite) as fh:
        fh.write(text)
    return len(text)
