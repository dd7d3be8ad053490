"""Keypoint readers: ``read_keypoints(path) -> (points (T, K, 3), meta)``, by file suffix.

Supported (points are returned in the file's own frame and units; ``meta["units"]`` says
the units when the file does, for
:func:`kinepose_torch.keypoints.reference_frames.to_skeleton_frame`):

- ``.npy``: ``(T, K, 3)``, ``(K, 3)`` (one frame) or ``(T, K, 4)`` (4th = confidence).
- ``.npz``: the array under ``key``; else the only ``(T, K, 3)`` array, else the first of
  ``keypoints, points, positions, positions_3d, poses_3d, joints, kp3d``. A ``(T, K)`` array
  named ``confidence``, ``scores`` or ``visibility`` becomes ``meta["confidence"]``.
- ``.txt`` (KinePose text format): ``K`` lines ``x y z`` per frame (``K`` = the format's,
  default 17), frames optionally separated by blank lines; ``#`` starts a comment.
- ``.csv``: *tidy*, a header with ``frame``, ``keypoint`` (or ``joint``/``name``/``marker``),
  ``x``, ``y``, ``z`` and optionally ``confidence``/``visibility``/``score``, one row per
  frame and keypoint; or *wide*, one row per frame with columns ``<name>_x``, ``<name>_y``,
  ``<name>_z`` (optional ``<name>_confidence``/``_visibility``/``_score``, and ``frame``/
  ``time`` columns); or wide without a header, ``3 K`` numbers per row.
- ``.json`` (MediaPipe style): a list of frames (or ``{"frames": [...]}``); a frame is a
  list of landmarks or a mapping holding one under ``pose_world_landmarks``,
  ``world_landmarks``, ``landmarks``, ``landmark`` or ``keypoints``; a landmark is
  ``{"x", "y", "z"[, "visibility"][, "name"]}`` or ``[x, y, z(, c)]``. An empty frame
  (no detection) becomes NaN.
- ``.trc`` (OpenSim markers): header ``DataRate ... Units``, marker names, ``Frame# Time``
  then ``3 N`` values per row; empty fields are NaN. ``meta["fps"]``, ``meta["time"]``;
  ``meta["up_axis"]`` ``"y"`` and ``meta["forward_axis"]`` ``"x"``: OpenSim's ground frame,
  which the fit keeps (the outputs are in the file's own axes).
- Named points (``.trc``, ``.csv``, ``.c3d``, ``.bvh``) without ``format``:
  ``meta["detected_format"]`` is the built-in format whose keypoints the file has (the one
  with the most keypoints when several fit: Pose2Sim's BODY_25B, HALPE_26, COCO_133,
  BLAZEPOSE, OpenCap's video keypoints, ...), or ``None``.
- ``.bvh``: every joint's and End Site's world position
  (:func:`~kinepose_torch.io.bvh_keypoints.read_bvh_points`), named as in the file (namespace
  prefixes dropped); ``meta["detected_format"]`` names the built-in format of its joints.
- ``.c3d`` through the ``c3d`` package (``pip install c3d``); points with a negative
  residual are NaN, the residual is in ``meta["residual"]``.

With ``format`` given, points that the file names are reordered into the format's order (a
``ValueError`` lists the format's keypoints the file lacks); unnamed points, or points whose
names share none with the format's, must have the format's ``K`` and are taken in its order
(the file's names are kept in ``meta["file_keypoint_names"]``). Malformed files raise
``ValueError`` naming the file and line (or key).

The line-oriented text parsers (``.txt``, ``.csv``, ``.trc``) live in :mod:`.text_readers`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import FormatError
from ..core.motion import check_fps
from ..keypoints.formats import KeypointFormat, as_format
from .bvh_keypoints import read_bvh_points
from .text_readers import (
    CONF_KEYS,
    read_csv_keypoints,
    read_text,
    read_text_keypoints,
    read_trc_keypoints,
)

__all__ = ["read_keypoints", "READERS"]

_NPZ_KEYS = ("keypoints", "points", "positions", "positions_3d", "poses_3d", "joints", "kp3d")
_JSON_KEYS = ("pose_world_landmarks", "world_landmarks", "landmarks", "landmark", "keypoints")


def _load_error(path: Path, e: BaseException) -> ValueError:
    """A one-line ValueError for a ``.npy`` / ``.npz`` that numpy cannot load."""
    msg = str(e)
    if "allow_pickle" in msg or "Object arrays" in msg:
        return ValueError(f"{path}: holds Python objects (a pickled array); only numeric "
                          "arrays are read (files are never unpickled)")
    if isinstance(e, EOFError) or not msg:
        msg = "empty or truncated file"
    msg = _short_text(msg.splitlines()[0] if msg.strip() else type(e).__name__)
    return ValueError(f"{path}: not a readable {path.suffix or 'numpy'} file ({msg})")


# numpy parses .npy headers with ast/tokenize and .npz members with zipfile/zlib: on a
# corrupt file any of their exceptions may come out (TokenError, SyntaxError, BadZipFile...)
_LOAD_ERRORS = (Exception,)


def _read_npy(path: Path, fmt: KeypointFormat | None, **_: Any) -> tuple[Any, ...]:
    try:
        arr = np.load(path, allow_pickle=False)
    except _LOAD_ERRORS as e:
        raise _load_error(path, e) from None
    if isinstance(arr, np.lib.npyio.NpzFile):  # an .npz saved under a .npy name
        arr.close()
        raise FormatError(f"{path}: is an .npz archive, not an .npy array; rename it to .npz")
    return _split_array(arr, f"{path}") + (None, {})


def _split_array(arr: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    if arr.ndim == 2 and arr.shape[-1] in (3, 4):
        arr = arr[None]
    if np.iscomplexobj(arr):
        raise FormatError(f"{where}: complex array (dtype {arr.dtype}); keypoints are real "
                         "(x, y, z) coordinates")
    if arr.ndim in (2, 3) and arr.shape[-1] == 2 and np.issubdtype(arr.dtype, np.number):
        from ..keypoints.layout import describe_shape

        raise FormatError(f"{where}: shape {arr.shape}: {describe_shape(arr.shape)}")
    if (arr.ndim != 3 or arr.shape[-1] not in (3, 4) or arr.dtype == bool
            or not np.issubdtype(arr.dtype, np.number)):
        raise FormatError(f"{where}: expected a numeric (T, K, 3) array, got shape "
                         f"{arr.shape} dtype {arr.dtype}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise FormatError(f"{where}: empty array of shape {arr.shape} (no frames or keypoints)")
    with np.errstate(over="ignore", invalid="ignore"):
        arr = arr.astype(np.float64)
    conf = arr[..., 3] if arr.shape[-1] == 4 else None
    return arr[..., :3], conf


def _read_npz(path: Path, fmt: KeypointFormat | None, key: str | None = None,
              **_: Any) -> tuple[Any, ...]:
    try:
        z = np.load(path, allow_pickle=False)
    except _LOAD_ERRORS as e:
        raise _load_error(path, e) from None
    if not isinstance(z, np.lib.npyio.NpzFile):  # an .npy under an .npz name
        raise FormatError(f"{path}: is an .npy array, not an .npz archive; rename it to .npy")
    try:
        with z:
            return _npz_contents(path, z, key)
    except _LOAD_ERRORS as e:
        if isinstance(e, ValueError) and str(e).startswith(str(path)):
            raise  # ours, already clear
        raise _load_error(path, e) from None


def _npz_contents(path: Path, z: Any, key: str | None) -> tuple[Any, ...]:
    keys = list(z.keys())
    if key is not None:
        if key not in keys:
            raise FormatError(f"{path}: key {key!r} not found; keys: {keys}")
    else:
        shapes = {k: z[k].shape for k in keys}
        cands = [k for k in keys if len(shapes[k]) == 3 and shapes[k][-1] == 3]
        named = [k for k in _NPZ_KEYS if k in keys]
        if len(cands) == 1:
            key = cands[0]
        elif named:
            key = named[0]
        else:
            raise FormatError(f"{path}: cannot tell which array holds the keypoints; "
                             f"pass key=... (CLI: --key NAME; keys: {keys})")
    pts, conf = _split_array(z[key], f"{path}: key {key!r}")
    for ck in CONF_KEYS:
        if conf is None and ck in keys and z[ck].shape == pts.shape[:2]:
            c = z[ck]
            if not np.issubdtype(c.dtype, np.number) or np.iscomplexobj(c):
                raise FormatError(f"{path}: key {ck!r}: confidence must be numeric, got "
                                 f"dtype {c.dtype}")
            conf = c.astype(float)
    names = None
    if "keypoint_names" in keys:
        names = [str(n) for n in np.atleast_1d(z["keypoint_names"])]
        if len(names) != pts.shape[1]:
            raise FormatError(f"{path}: key 'keypoint_names' has {len(names)} names for "
                             f"{pts.shape[1]} keypoints")
    meta: dict[str, Any] = {"key": key}
    if "fps" in keys:
        f = z["fps"]
        if f.size != 1 or not np.issubdtype(f.dtype, np.number) or f.dtype == bool:
            raise FormatError(f"{path}: key 'fps' must be one number, got shape {f.shape} "
                             f"dtype {f.dtype}")
        meta["fps"] = check_fps(f.item(), f"{path}: key 'fps'")
    return pts, conf, names, meta


def _short(x: Any, n: int = 80) -> str:
    """``repr`` cut to ``n`` characters (error messages stay one readable line)."""
    return _short_text(repr(x), n)


def _short_text(r: str, n: int = 200) -> str:
    return r if len(r) <= n else r[:n - 3] + "..."


def _landmarks(frame: Any, where: str) -> tuple[list | None, str]:
    """The landmark list of one JSON frame and its key path (for error messages)."""
    if frame is None:
        return None, where
    if isinstance(frame, dict):
        for k in _JSON_KEYS:
            if k in frame:
                return _landmarks(frame[k], f"{where}.{k}")
        if not frame:
            return None, where
        raise FormatError(f"{where}: no key among {list(_JSON_KEYS)}")
    if not isinstance(frame, list):
        raise FormatError(f"{where}: expected a list of landmarks, got {type(frame).__name__}")
    return frame, where


def _read_json(path: Path, fmt: KeypointFormat | None, **_: Any) -> tuple[Any, ...]:
    try:
        return _parse_json(path, json.loads(read_text(path)))
    except json.JSONDecodeError as e:
        raise FormatError(f"{path}:{e.lineno}: not valid JSON: {e.msg}") from None
    except RecursionError:
        raise FormatError(f"{path}: JSON nested too deeply") from None
    except ValueError as e:
        if str(e).startswith(str(path)):
            raise
        raise FormatError(f"{path}: not valid JSON: {e}") from None  # e.g. a 5000-digit integer


def _parse_json(path: Path, data: Any) -> tuple[Any, ...]:
    meta: dict[str, Any] = {}
    if isinstance(data, dict):
        if "fps" in data:
            if data["fps"] is None:
                raise FormatError(f"{path}: key 'fps' is null; give the frame rate as a number "
                                 "or leave the key out")
            meta["fps"] = check_fps(data["fps"], f"{path}: key 'fps'")
        if "frames" not in data:
            raise FormatError(f"{path}: key 'frames' missing (or give a list of frames)")
        data, root = data["frames"], "frames"
    else:
        root = ""
    if not isinstance(data, list):
        raise FormatError(f"{path}: key {root or '<root>'!r} must be a list of frames")
    found = [_landmarks(f, f"{path}: {root}[{t}]") for t, f in enumerate(data)]
    frames = [f for f, _ in found]
    k = next((len(f) for f in frames if f), 0)
    if k == 0:
        raise FormatError(f"{path}: no frame has landmarks")
    pts = np.full((len(frames), k, 3), np.nan)
    conf = np.full((len(frames), k), np.nan)
    names: list[str] | None = None
    for t, lms in enumerate(frames):
        if not lms:
            continue
        where = found[t][1]
        if len(lms) != k:
            raise FormatError(f"{where}: {len(lms)} landmarks, earlier frames have {k}")
        for i, lm in enumerate(lms):
            w = f"{where}[{i}]"
            if isinstance(lm, dict):
                miss = [a for a in "xyz" if a not in lm]
                if miss:
                    raise FormatError(f"{w}: key(s) {miss} missing")
                vals, c = [lm[a] for a in "xyz"], lm.get("visibility", lm.get("score"))
                if "name" in lm and t == next(j for j, f in enumerate(frames) if f):
                    names = (names or []) + [str(lm["name"])]
            elif isinstance(lm, list) and len(lm) in (3, 4):
                vals, c = lm[:3], (lm[3] if len(lm) == 4 else None)
            else:
                raise FormatError(f"{w}: a landmark is {{x, y, z}} or [x, y, z(, c)], got "
                                 f"{_short(lm)}")
            try:
                if any(isinstance(v, (bool, str)) for v in vals + [c]):
                    raise TypeError
                pts[t, i] = [float(v) for v in vals]
                conf[t, i] = math.nan if c is None else float(c)
            except (TypeError, ValueError, OverflowError):
                raise FormatError(f"{w}: non-numeric value in {_short(lm)}") from None
    has_conf = bool(np.isfinite(conf).any())
    return pts, conf if has_conf else None, names, meta


def _read_c3d(path: Path, fmt: KeypointFormat | None, **_: Any) -> tuple[Any, ...]:
    try:
        import c3d
    except ImportError:
        raise ImportError("reading .c3d needs the 'c3d' package: pip install c3d "
                          "(or pip install 'kinepose_torch[c3d]')") from None
    import warnings
    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            reader = c3d.Reader(fh)
            frames = [p.copy() for _, p, _ in reader.read_frames()]
            names = [str(s).strip() for s in reader.point_labels]
            param = reader.get("POINT:UNITS")
            units = None if param is None else param.string_value.strip().lower() or None
            rate = float(reader.point_rate)
        except Exception as e:  # the c3d package raises assorted errors on bad files
            raise FormatError(f"{path}: not a readable C3D file: {e}") from e
    if not frames:
        raise FormatError(f"{path}: no frames")
    arr = np.stack(frames).astype(float)
    if arr.ndim != 3 or arr.shape[1] == 0:
        raise FormatError(f"{path}: no 3D points (analog-only C3D?)")
    pts, residual = arr[..., :3], arr[..., 3]
    pts[residual < 0] = np.nan
    meta: dict[str, Any] = {"residual": residual, "fps": check_fps(rate, f"{path}: POINT:RATE")}
    if units is not None:
        meta["units"] = units
    return pts, None, names if len(names) == pts.shape[1] else None, meta


READERS = {".npy": _read_npy, ".npz": _read_npz, ".txt": read_text_keypoints,
           ".csv": read_csv_keypoints, ".json": _read_json, ".trc": read_trc_keypoints,
           ".c3d": _read_c3d, ".bvh": read_bvh_points}
"""Suffix -> reader; each returns (points, confidence | None, names | None, meta)."""


def read_keypoints(path: str | Path, format: str | KeypointFormat | None = None, *,
                   key: str | None = None, kind: str | None = None,
                   num_keypoints: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """Read keypoints from a file (see the module doc for the layouts).

    Args:
        path: The file; its suffix picks the reader unless ``kind`` is given.
        format: Keypoint format of the data (name, path or object): named points are put in
            its order, unnamed ones must have its ``K``.
        key: ``.npz`` array name.
        kind: Reader override: ``"npy"``, ``"npz"``, ``"txt"``, ``"csv"``, ``"json"``,
            ``"trc"``, ``"c3d"``.
        num_keypoints: ``K`` for text / header-less CSV without ``format`` (default 17).

    Returns:
        ``points (T, K, 3)`` float64 (NaN = missing) and ``meta``: ``path``, ``reader``,
        ``keypoint_names`` (list or ``None``), ``format`` (name or ``None``),
        ``named_by_file`` (the file named its points, so their order is known), and when known
        ``confidence (T, K)``, ``fps``, ``units``, ``time (T,)``, ``key``, ``layout``.

    Raises:
        ValueError: unknown suffix, malformed file (file and line or key named), keypoint
            count or names not matching ``format``.
    """
    path = Path(path)
    suffix = "." + kind.lstrip(".").lower() if kind else path.suffix.lower()
    if suffix not in READERS:
        raise FormatError(f"{path}: unknown keypoint file type {suffix!r}; known: "
                         f"{sorted(READERS)} (or pass kind=...)")
    if not path.is_file():
        raise FormatError(f"{path}: file not found")
    fmt = None if format is None else as_format(format)
    if num_keypoints is not None and not (isinstance(num_keypoints, int)
                                          and not isinstance(num_keypoints, bool)
                                          and num_keypoints >= 1):
        raise FormatError(f"num_keypoints: a positive int, got {num_keypoints!r}")
    try:
        pts, conf, names, extra = READERS[suffix](path, fmt, key=key,
                                                  num_keypoints=num_keypoints)
    except MemoryError:
        raise FormatError(f"{path}: too large to read into memory") from None
    except OSError as e:
        raise FormatError(f"{path}: cannot read: {e.strerror or e}") from None
    if pts.ndim != 3 or 0 in pts.shape:
        raise FormatError(f"{path}: no keypoints (shape {pts.shape})")
    named_by_file = names is not None
    if fmt is not None:
        if names is not None and set(fmt.keypoints) <= set(names):
            idx = [names.index(n) for n in fmt.keypoints]
            pts, names = pts[:, idx], list(fmt.keypoints)
            conf = None if conf is None else conf[:, idx]
        elif names is not None and (pts.shape[1] != fmt.num_keypoints
                                    or set(names) & set(fmt.keypoints)):
            lack = [n for n in fmt.keypoints if n not in names]
            hint = ""
            if suffix in (".trc", ".c3d"):
                hint = ("; motion-capture markers are not joint centres: map them with a "
                        "keypoint format YAML whose derived points are marker midpoints "
                        "(--format my.yaml; see the README, Command line)")
            raise FormatError(f"{path}: lacks keypoints of format {fmt.name!r}: "
                             f"{_short(lack, 200)}{hint}")
        if pts.shape[1] != fmt.num_keypoints:
            from ..keypoints.layout import formats_with

            like = formats_with(int(pts.shape[1]))
            hint = (f"; looks like {like[0]!r}: pass format={like[0]!r}" if len(like) == 1
                    else f"; formats with {pts.shape[1]}: {like}" if like else "")
            raise FormatError(f"{path}: {pts.shape[1]} keypoints per frame, format {fmt.name!r} "
                             f"has {fmt.num_keypoints}{hint}")
        if names is not None and names != list(fmt.keypoints):
            extra["file_keypoint_names"] = names  # same count: taken as the format's order
            named_by_file = False  # names the format does not know: order unknown
        names = list(fmt.keypoints)
    if fmt is None and names is not None and "detected_format" not in extra:
        from .bvh_keypoints import detect_format

        extra["detected_format"] = detect_format(names)
    meta: dict[str, Any] = {"path": str(path), "reader": suffix[1:], "keypoint_names": names,
                            "format": None if fmt is None else fmt.name,
                            "named_by_file": named_by_file, **extra}
    if conf is not None:
        meta["confidence"] = conf
    return np.ascontiguousarray(pts, dtype=np.float64), meta
