"""Keypoints and confidences as :meth:`KinePose.fit` needs them, or a clear ``ValueError``.

:func:`prepare_points` accepts numpy arrays and torch tensors of real numbers (any float or
integer dtype, any strides, any scale and offset) and refuses what cannot be fitted, naming
the argument: complex, bool, object, sparse, half-precision tensors (the solvers' linear
algebra needs float32 or float64), wrong shapes, nothing finite, every frame's keypoints
coincident (e.g. all zeros), confidences that are negative, infinite or zero everywhere.

The fit compares link directions only, so it is invariant to translation and scale. Badly
conditioned points are therefore centred (per sequence, at the median of their finite
coordinates) and scaled (by a power of two) **in float64 before** the cast to the working
dtype: a float64 clip 10 km from the origin or at 1e±30 scale loses nothing in float32, and
a float32 tensor of 1e30 does not overflow when squared (:func:`normalize_points`). A
coordinate that is NaN or ±inf makes its keypoint missing (NaN); a keypoint with zero (or
NaN) confidence is missing too;
a frame whose observed keypoints all coincide has nothing to fit and becomes missing.
:meth:`KinePose.fit` checks (:func:`prepare_points`), maps the keypoints to the skeleton's
layout in float64, then centres, scales and casts (:func:`normalize_points`), so the same
points in two layouts give bit-identical fits.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core.errors import InputError
from ..core.skeleton import Skeleton
from ..keypoints.formats import (
    KeypointFormat,
    as_format,
    canonical_confidence,
    canonical_names_for,
    missing_for,
    to_canonical,
)
from .fast_eval import numba_applies

__all__ = ["prepare_points", "normalize_points", "prepare_confidence", "checked_input",
           "canonical_keypoints", "reject_outliers", "finish_points"]

_COINCIDENT = 1e-12  # relative spread below which a frame's keypoints count as one point
_FAR = 16.0  # a centre this many spreads from the origin is subtracted
_SCALE_EXP = 20  # spreads outside 2**+-20 are rescaled by a power of two
_ALL_FLAT = ("points: in every frame all keypoints coincide (e.g. all zeros): no link "
             "direction to fit")


def _as_tensor(x, name: str, default_dtype: torch.dtype) -> torch.Tensor:
    """``x`` as a float64 tensor (numpy input) or as is (float tensors), checked."""
    if isinstance(x, np.ndarray):
        if x.dtype == bool or np.iscomplexobj(x) or not np.issubdtype(x.dtype, np.number):
            raise InputError(f"{name}: expected a real numeric array, got dtype {x.dtype}")
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float64))
    if not torch.is_tensor(x):
        raise InputError(f"{name}: expected a tensor or array, got {type(x).__name__}")
    if x.layout != torch.strided:
        raise InputError(f"{name}: sparse tensors ({x.layout}) are not supported; pass "
                         f"{name}.to_dense() (missing keypoints as NaN, not as zeros)")
    if x.is_complex() or x.dtype == torch.bool:
        raise InputError(f"{name}: expected real numbers, got dtype {x.dtype}")
    if x.dtype in (torch.float16, torch.bfloat16):
        raise InputError(f"{name}: dtype {x.dtype} is not supported (the solvers need float32 "
                         f"or float64); pass {name}.float()")
    if not x.is_floating_point():
        return x.to(default_dtype)
    return x


def prepare_points(points, dtype: torch.dtype
                   ) -> tuple[torch.Tensor, torch.dtype, tuple[int, ...]]:
    """Checked keypoints in float64 (not yet centred and scaled: :func:`normalize_points`).

    Args:
        points: ``(..., T, K, 3)`` array or tensor, e.g. ``(T, K, 3)`` or ``(B, T, K, 3)``
            (NaN = missing).
        dtype: Working dtype for numpy and integer inputs (float tensors keep theirs).

    Returns:
        ``(points (N, T, K, 3) float64, working dtype, lead)``: on the input's device, NaN
        where a coordinate is not finite; ``lead`` are the input's leading dims (``()`` for
        ``(T, K, 3)``; ``N`` is their product).

    Raises:
        ValueError: see module doc.
    """
    x = _as_tensor(points, "points", dtype)
    out_dtype = dtype if isinstance(points, np.ndarray) else x.dtype
    if x.dim() < 3 or x.shape[-1] != 3:
        hint = ""
        if x.dim() >= 2 and x.shape[-1] == 2:
            from ..keypoints.layout import describe_shape

            hint = f": {describe_shape(tuple(x.shape[-3:]))}"
        raise InputError(f"points: expected shape (..., T, K, 3), e.g. (T, K, 3) or "
                         f"(B, T, K, 3), got {tuple(x.shape)}{hint}")
    if x.numel() == 0:
        raise InputError(f"points: empty input of shape {tuple(x.shape)}")
    lead = tuple(x.shape[:-3])
    x = x.reshape((-1,) + tuple(x.shape[-3:])).to(torch.float64)
    finite = torch.isfinite(x).all(-1, keepdim=True)
    if not bool(finite.any()):
        raise InputError("points: no finite keypoint (all NaN or inf)")
    return torch.where(finite, x, torch.full_like(x, float("nan"))), out_dtype, lead


def normalize_points(x: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Centre and scale ``(N, T, K, 3)`` float64 points per sequence where needed, mark
    frames whose keypoints coincide as missing, then cast to ``dtype`` (see module doc).

    Only badly conditioned sequences are changed, so ordinary data are fitted bit for bit as
    given: the centre (median of the finite coordinates) is subtracted when it lies more
    than 16 spreads from the origin, and the points are divided by a power of two (exact)
    when their spread (largest deviation from the centre) is outside ``2**+-20``.

    Without autograd on CPU (numba installed) the kernel of :mod:`kinepose_torch.kernels.inputs`
    does the same float64 arithmetic.

    Raises:
        ValueError: all keypoints coincide in every frame.
    """
    if x.dtype == torch.float64 and x.dim() == 4 and numba_applies(x):
        from ..kernels.inputs import normalize

        arr = np.array(x.detach().numpy(), dtype=np.float64, order="C")  # a copy
        if normalize(arr, _COINCIDENT, _FAR, _SCALE_EXP):
            raise InputError(_ALL_FLAT)
        return torch.from_numpy(arr).to(dtype)
    n = x.shape[0]
    flat = x.reshape(n, -1, 3)
    centre = flat.nanmedian(dim=1).values.nan_to_num(nan=0.0)  # (N, 3)
    dev = (flat - centre[:, None]).abs().nan_to_num(nan=0.0, posinf=0.0)
    spread = dev.amax(dim=(1, 2))  # (N,)
    spread = torch.where(spread > 0, spread, torch.ones_like(spread))
    far = centre.abs().amax(-1) > _FAR * spread
    centre = torch.where(far[:, None], centre, torch.zeros_like(centre))
    odd = (spread < 2.0 ** -_SCALE_EXP) | (spread > 2.0 ** _SCALE_EXP)
    scale = torch.where(odd, torch.exp2(torch.floor(torch.log2(spread))), torch.ones_like(spread))
    x = (x - centre[:, None, None]) / scale[:, None, None, None]
    # frames whose observed keypoints coincide carry no direction: missing
    rel = (spread / scale)[:, None]
    within = (x - x.nanmean(dim=2, keepdim=True)).abs().nan_to_num(nan=0.0).amax(dim=(2, 3))
    flat_frame = within <= _COINCIDENT * rel  # (N, T)
    if bool(flat_frame.all()):
        raise InputError(_ALL_FLAT)
    x = torch.where(flat_frame[..., None, None], torch.full_like(x, float("nan")), x)
    return x.to(dtype)


def prepare_confidence(confidence, points: torch.Tensor, lead: tuple[int, ...]
                       ) -> torch.Tensor:
    """Checked confidences ``(N, T, K)`` in the points' dtype; NaN -> 0.

    Args:
        confidence: ``lead + (T, K)`` weights >= 0 (array, tensor or bool mask).
        points: The ``(N, T, K, 3)`` points of :func:`prepare_points`.
        lead: The input's leading dims (from :func:`prepare_points`).

    Raises:
        ValueError: wrong shape or dtype, negative or infinite values, no keypoint with a
            positive confidence.
    """
    if isinstance(confidence, np.ndarray) and confidence.dtype == bool:
        confidence = confidence.astype(np.float64)
    elif torch.is_tensor(confidence) and confidence.dtype == torch.bool:
        confidence = confidence.double()
    c = _as_tensor(confidence, "confidence", torch.float64).to(device=points.device,
                                                              dtype=torch.float64)
    want = lead + tuple(points.shape[1:-1])
    if tuple(c.shape) != want:
        raise InputError(f"confidence: expected shape {want}, got {tuple(c.shape)}")
    c = c.reshape(points.shape[:-1])
    if bool((c < 0).any()) or bool(torch.isinf(c).any()):
        raise InputError("confidence: must be finite and >= 0 (NaN = unknown = 0), got values "
                         f"in [{float(c.nan_to_num(nan=0).min()):g}, "
                         f"{float(c.nan_to_num(nan=0).max()):g}]")
    c = c.nan_to_num(nan=0.0)
    observed = torch.isfinite(points).all(-1)
    if not bool(((c > 0) & observed).any()):
        raise InputError("confidence: zero (or NaN) for every observed keypoint; nothing to fit")
    return c.to(points.dtype)


def checked_input(points, confidence, default_dtype: torch.dtype
                  ) -> tuple[torch.Tensor, torch.dtype, torch.Tensor | None, tuple[int, ...]]:
    """What :meth:`KinePose.fit` was given, checked: keypoints ``(B, T, K, 3)`` float64
    (:func:`prepare_points`), the working dtype, confidence ``(B, T, K)`` or None, and the
    input's leading dims (``()`` for ``(T, K, 3)``). ``points (..., T, K, 4)``: the 4th
    column is the confidence (NaN: 0)."""
    shape: tuple[int, ...] = tuple(getattr(points, "shape", ()))
    if len(shape) >= 3 and shape[-1] == 4:  # (..., T, K, 4): the 4th column is confidence
        if confidence is not None:
            raise InputError("confidence: given twice (points has a 4th column and "
                             "confidence= was passed); pass one of them")
        col = points[..., 3]
        confidence = (np.nan_to_num(col, nan=0.0) if isinstance(col, np.ndarray)
                      else torch.nan_to_num(col, nan=0.0))
        points = points[..., :3]
    kp, dtype, lead = prepare_points(points, default_dtype)
    conf = None if confidence is None else prepare_confidence(confidence, kp, lead)
    return kp, dtype, conf, lead


def canonical_keypoints(skeleton: Skeleton, kp: torch.Tensor, conf: torch.Tensor | None,
                        fmt: str | KeypointFormat | list[str] | tuple[str, ...]
                        ) -> tuple[torch.Tensor, torch.Tensor | None, list[str]]:
    """Keypoints ``(..., K, 3)`` (and confidence) in a layout whose names the skeleton's
    targets use, with those names.

    A format other than the skeleton's own is mapped onto the canonical H36M-17 layout
    (derived points included) with :func:`~kinepose_torch.keypoints.formats.to_canonical`;
    a list of names is taken as it is.

    Raises:
        InputError: ``K`` not the format's count (naming a format that has ``K``).
        FormatError: a format that lacks what the skeleton's targets need.
    """
    if isinstance(fmt, (list, tuple)):
        names = [str(n) for n in fmt]
    else:
        fmt = as_format(fmt)
        names = list(fmt.keypoints)
    if kp.shape[-2] != len(names):
        from ..keypoints.layout import formats_with

        like = formats_with(int(kp.shape[-2]))
        hint = (f"; {kp.shape[-2]} keypoints look like {like[0]!r}: pass "
                f"keypoint_format={like[0]!r}" if like else "")
        raise InputError(f"points: {kp.shape[-2]} keypoints per frame but the keypoint "
                         f"format has {len(names)} ({', '.join(names[:4])}, ...){hint}")
    needed = set(skeleton.config.targets.values())
    if isinstance(fmt, KeypointFormat) and not needed <= set(names):
        missing_for(skeleton, fmt)  # raises, naming what the format lacks
        layout = canonical_names_for(skeleton)  # with the foot points if targeted
        kp = to_canonical(kp, fmt, layout)
        conf = None if conf is None else canonical_confidence(conf, fmt, layout)
        names = list(layout)
    return kp, conf, names


def reject_outliers(skeleton: Skeleton, kp: torch.Tensor, names: list[str], threshold: float
                    ) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Keypoints ``(B, T, K, 3)`` with the outliers of
    :func:`~kinepose_torch.keypoints.outliers.detect_outliers` set missing, and their
    ``(B, T, K)`` mask (``None`` when ``threshold`` is 0)."""
    if threshold <= 0:
        return kp, None
    from ..keypoints.outliers import OutlierOptions, detect_outliers

    opts = OutlierOptions(threshold=threshold)
    if kp.shape[1] < opts.min_frames:  # no window can judge: nothing to test
        return kp, torch.zeros(kp.shape[:-1], dtype=torch.bool, device=kp.device)
    try:
        pairs = skeleton.target_indices(names).to(kp.device)[skeleton.local_pairs.to(kp.device)]
    except ValueError:
        pairs = None  # canonical_keypoints checked the layout; a loss vector without a
        # target is reported by the fit itself
    with torch.no_grad():
        mask = detect_outliers(kp, pairs, opts)
    if bool(mask.any()):
        kp = torch.where(mask[..., None], torch.full_like(kp, float("nan")), kp)
    return kp, mask


def finish_points(kp: torch.Tensor, dtype: torch.dtype, lead: tuple[int, ...]) -> torch.Tensor:
    """Centred, scaled, cast (:func:`normalize_points`); ``InputError`` naming a sequence
    with nothing to fit (single empty frames are bridged)."""
    kp = normalize_points(kp, dtype)
    empty = ~torch.isfinite(kp).all(-1).flatten(1).any(-1)
    if bool(empty.any()):
        b = int(empty.nonzero()[0, 0])
        where = "the sequence" if not lead else "sequence " + ", ".join(
            str(int(i)) for i in np.unravel_index(b, lead))
        raise InputError(f"points: {where} has no finite keypoint in any frame (or all "
                         "its keypoints coincide)")
    return kp
