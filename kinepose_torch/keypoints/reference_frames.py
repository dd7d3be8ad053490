"""Frames of reference: bring keypoints into the skeleton frame, and check the choice.

The skeleton frame (``configs/skeletons/kinepose19.yaml``) is right-handed: Z up, X forward
(anterior), Y to the subject's left, metres. Inputs arrive otherwise:

- world frames, Z up (VideoPose3D's sample, AMASS) or Y up (HumanML3D, BVH, most engines);
- camera frames, x right, y DOWN, z away from the camera (OpenCV; MotionBERT, MediaPipe
  world landmarks, most lifters): ``up_axis="-y"``, and the subject facing the camera is
  ``forward_axis="-z"``;
- units of m, cm, mm, or ``"normalized"`` (MotionBERT: image width mapped to [-1, 1]).

``to_skeleton_frame`` applies a *proper* rotation built from ``up_axis`` and
``forward_axis`` (never a reflection, unless ``handedness="left"`` says the input axes are
left-handed, e.g. Unity), then the unit scale. ``"normalized"`` keeps the scale: the fit
compares link directions only, so it is scale-free (lengths in such data are relative).
When ``forward_axis`` is ``None`` a fixed completion is used (:func:`default_forward`); the
fit's root rotation is free, so the heading only changes how exports and plots face.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..core.units import KEYPOINT_UNITS, UNIT_SCALE
from .formats import (
    AXES,
    CANONICAL_NAMES,
    KeypointFormat,
    as_format,
    named_points,
    to_canonical,
)

__all__ = ["UNIT_SCALE", "axis_vector", "default_forward", "frame_rotation", "frame_defaults",
           "to_skeleton_frame", "estimate_up_axis", "up_axis_angle", "check_up_axis",
           "check_handedness"]

"""Metres per unit; ``"normalized"`` is kept as is (the fit is scale-free)."""

_CANON = {n: k for k, n in enumerate(CANONICAL_NAMES)}
_DEFAULT_FORWARD = {"z": "x", "-z": "x", "y": "z", "-y": "-z", "x": "y", "-x": "y"}


def _axis_name(axis: str, what: str) -> str:
    if not isinstance(axis, str) or axis.lower() not in AXES:
        raise ValueError(f"{what}: must be one of {AXES[:6]}, got {axis!r}")
    return axis.lower().lstrip("+")


def axis_vector(axis: str, what: str = "axis") -> np.ndarray:
    """Unit vector ``(3,)`` of an axis name (``"x"``, ``"-y"``, ``"+z"``...)."""
    a = _axis_name(axis, what)
    v = np.zeros(3)
    v["xyz".index(a[-1])] = -1.0 if a.startswith("-") else 1.0
    return v


def default_forward(up_axis: str) -> str:
    """Forward axis used when none is given: z-up -> x; y-up -> z (BVH, HumanML3D);
    y-down (camera) -> -z (subject facing the camera); x-up -> y."""
    return _DEFAULT_FORWARD[_axis_name(up_axis, "up_axis")]


def frame_rotation(up_axis: str, forward_axis: str | None = None,
                   handedness: str = "right") -> np.ndarray:
    """Matrix ``M (3, 3)`` with ``p_skeleton = M @ p_input`` (rows: forward, left, up).

    Args:
        up_axis: Input axis pointing up (``x, y, z, -x, -y, -z``).
        forward_axis: Input axis the subject faces; ``None``: :func:`default_forward`.
        handedness: ``"right"`` (proper rotation, det +1) or ``"left"`` when the input axes
            are left-handed (the only case that gives a reflection, det -1).

    Raises:
        ValueError: unknown axis names, forward parallel to up, unknown handedness.
    """
    up = axis_vector(up_axis, "up_axis")
    fwd = axis_vector(default_forward(up_axis) if forward_axis is None else forward_axis,
                      "forward_axis")
    if abs(float(up @ fwd)) > 0.5:
        raise ValueError(f"forward_axis {forward_axis!r} must be perpendicular to up_axis "
                         f"{up_axis!r}")
    if handedness not in ("right", "left"):
        raise ValueError(f"handedness: must be 'right' or 'left', got {handedness!r}")
    left = np.cross(up, fwd)
    if handedness == "left":
        left = -left
    return np.stack([fwd, left, up])


def frame_defaults(fmt: str | KeypointFormat) -> dict[str, Any]:
    """``{"up_axis", "forward_axis", "units"}`` documented for a format (its YAML defaults)."""
    fmt = as_format(fmt)
    return {"up_axis": fmt.default_up_axis, "forward_axis": fmt.default_forward_axis,
            "units": fmt.default_units}


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def _numpy(points: Any) -> np.ndarray:
    if _is_torch(points):
        return points.detach().cpu().double().numpy()
    return np.asarray(points, dtype=float)


def to_skeleton_frame(points: Any, up_axis: str | None = None, forward_axis: str | None = None,
                      units: str | None = None, *, handedness: str = "right",
                      fmt: str | KeypointFormat | None = None, check: bool = True) -> Any:
    """Rotate and scale points into the skeleton frame (Z up, X forward, Y left, metres).

    Args:
        points: ``(..., 3)`` numpy array or torch tensor (usually ``(T, K, 3)``).
        up_axis: Input up axis; ``None``: the format's default (``fmt`` required then).
        forward_axis: Input forward axis; ``None``: the format's default, else
            :func:`default_forward`.
        units: ``"m"``, ``"cm"``, ``"mm"`` or ``"normalized"`` (kept as is); ``None``: the
            format's default, else ``"m"``.
        handedness: ``"left"`` mirrors left-handed input axes; default ``"right"``.
        fmt: Keypoint format of ``points`` (``(..., K, 3)``), for defaults and checks.
        check: With ``fmt``, warn (:func:`check_up_axis`, :func:`check_handedness`) when
            the data disagree with the options.

    Returns:
        Points of the same kind, shape, dtype and device, in the skeleton frame.
    """
    if tuple(points.shape)[-1:] != (3,):
        raise ValueError(f"points: expected shape (..., 3), got {tuple(points.shape)}")
    f = None if fmt is None else as_format(fmt)
    if up_axis is None:
        if f is None:
            raise ValueError("up_axis: required when no keypoint format is given")
        up_axis = f.default_up_axis
        if forward_axis is None:
            forward_axis = f.default_forward_axis
    if units is None:
        units = f.default_units if f is not None else "m"
    if units not in UNIT_SCALE:
        raise ValueError(f"units: must be one of {KEYPOINT_UNITS}, got {units!r}")
    m = frame_rotation(up_axis, forward_axis, handedness) * UNIT_SCALE[units]
    if f is not None and check:
        check_up_axis(points, up_axis, f)
        if handedness == "right":
            check_handedness(points, f)
    if _is_torch(points):
        import torch
        return points @ torch.as_tensor(m.T, dtype=points.dtype, device=points.device)
    arr = np.asarray(points)
    dtype = arr.dtype if np.issubdtype(arr.dtype, np.floating) else np.float64
    return (arr @ m.T).astype(dtype, copy=False)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / np.where(n > 0, n, 1.0), np.nan)


def _mean_direction(vectors: list[np.ndarray]) -> np.ndarray | None:
    """Mean of per-frame unit vectors ``(..., 3)`` over all frames, as a unit vector."""
    units = [_unit(v).reshape(-1, 3) for v in vectors]
    if not units:
        return None
    allv = np.concatenate(units)
    allv = allv[np.isfinite(allv).all(-1)]
    if len(allv) == 0:
        return None
    m = allv.mean(0)
    n = np.linalg.norm(m)
    return m / n if n > 1e-9 else None


def _data_up(points: Any, fmt: KeypointFormat) -> np.ndarray | None:
    c = to_canonical(_numpy(points), fmt)
    i = _CANON
    hip = c[..., i["Hip"], :]
    vecs = [c[..., i[n], :] - hip for n in ("Thorax", "Head")]
    ankles = 0.5 * (c[..., i["RAnkle"], :] + c[..., i["LAnkle"], :])
    vecs.append(hip - ankles)
    return _mean_direction(vecs)


def estimate_up_axis(points: Any, fmt: str | KeypointFormat) -> tuple[str | None, np.ndarray]:
    """The data's own up direction: mean of hip->thorax, hip->head and ankles->hip.

    Args:
        points: ``(..., K, 3)`` in ``fmt`` order, in the input frame.
        fmt: The format.

    Returns:
        (nearest axis name such as ``"-y"`` or ``None`` if undetermined, unit vector
        ``(3,)`` (NaN if undetermined)).
    """
    d = _data_up(points, as_format(fmt))
    if d is None:
        return None, np.full(3, np.nan)
    k = int(np.argmax(np.abs(d)))
    return ("-" if d[k] < 0 else "") + "xyz"[k], d


def up_axis_angle(points: Any, up_axis: str, fmt: str | KeypointFormat
                  ) -> tuple[str | None, float | None]:
    """The data's nearest up axis and its angle (degrees) from ``up_axis``.

    Args:
        points: ``(..., K, 3)`` in ``fmt`` order, in the input frame.
        up_axis: The option to compare with.
        fmt: The format.

    Returns:
        ``(axis name, angle)``; ``(None, None)`` when the data do not determine it.
    """
    u = axis_vector(up_axis, "up_axis")
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        est, d = estimate_up_axis(points, fmt)
    if est is None:
        return None, None
    return est, float(np.degrees(np.arctan2(np.linalg.norm(np.cross(d, u)), d @ u)))


def check_up_axis(points: Any, up_axis: str, fmt: str | KeypointFormat,
                  tolerance_deg: float = 60.0) -> str | None:
    """Warn (``UserWarning``) when the data's up direction disagrees with ``up_axis``.

    Args:
        points: ``(..., K, 3)`` in ``fmt`` order, in the input frame.
        up_axis: The option to check.
        fmt: The format.
        tolerance_deg: Largest accepted angle between data up and ``up_axis``.

    Returns:
        The estimated up axis (``None`` when the data do not determine it).
    """
    est, ang = up_axis_angle(points, up_axis, fmt)
    if est is None or ang is None:
        return None
    if ang > tolerance_deg:
        warnings.warn(f"up_axis={up_axis!r} disagrees with the data: the mean hip->thorax/head "
                      f"direction is {ang:.0f} deg away from it and closest to {est!r}; pass "
                      f"up_axis={est!r} if that is the data's up axis", UserWarning, stacklevel=2)
    return est


def check_handedness(points: Any, fmt: str | KeypointFormat, threshold: float = 0.2
                     ) -> float | None:
    """Warn when the data look mirrored (left-handed axes or left/right labels swapped).

    In right-handed data, forward = left x up, with left = (LHip - RHip) + (LShoulder -
    RShoulder), up = the data's own up (:func:`estimate_up_axis`) and forward from the
    format's ``anterior`` pairs (e.g. ears -> nose, heel -> toe). Independent of options.

    Returns:
        The agreement in ``[-1, 1]`` (``None`` if the format or data cannot tell); a warning
        is issued below ``-threshold``.
    """
    fmt = as_format(fmt)
    if not fmt.anterior:
        return None
    up = _data_up(points, fmt)
    pts = _numpy(points)
    c = to_canonical(pts, fmt)
    names = _CANON
    left = _mean_direction([c[..., names["LHip"], :] - c[..., names["RHip"], :],
                            c[..., names["LShoulder"], :] - c[..., names["RShoulder"], :]])
    named = named_points(pts, fmt)
    fwd = _mean_direction([named[b] - named[a] for a, b in fmt.anterior])
    if up is None or left is None or fwd is None:
        return None
    expected = _unit(np.cross(left, up))
    fwd_h = _unit(fwd - (fwd @ up) * up)
    if not np.isfinite(expected).all() or not np.isfinite(fwd_h).all():
        return None
    score = float(expected @ fwd_h)
    if score < -threshold:
        warnings.warn(f"keypoints look mirrored (format {fmt.name!r}): the body faces away "
                      f"from left x up (agreement {score:.2f}); the axes are left-handed or "
                      "left/right labels are swapped. Pass handedness='left' if the input "
                      "axes are left-handed", UserWarning, stacklevel=2)
    return score
