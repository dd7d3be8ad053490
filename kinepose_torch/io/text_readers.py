"""Line-oriented text keypoint parsers used by :func:`.readers.read_keypoints`.

The KinePose ``.txt`` format (``x y z`` lines, frames optionally separated by blank lines),
``.csv`` in its tidy (one row per frame and keypoint) and wide (one row per frame, with or
without header) layouts, and OpenSim ``.trc`` marker files; the layouts are described in
:mod:`.readers`. Each parser takes ``(path, fmt, **options)`` and returns ``(points (T, K, 3),
confidence (T, K) | None, names | None, meta)``; empty fields are NaN and malformed input
raises ``ValueError`` naming the file and line.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import FormatError
from ..core.motion import check_fps
from ..keypoints.formats import KeypointFormat

__all__ = ["CONF_KEYS", "read_text_keypoints", "read_csv_keypoints", "read_trc_keypoints",
           "read_text", "fps_from_time"]

CONF_KEYS = ("confidence", "scores", "score", "visibility", "conf")
"""Column / key names read as per-keypoint confidence."""
_MAX_CELLS = 50_000_000  # a tidy CSV naming more (frame, keypoint) pairs is refused


def read_text(path: Path) -> str:
    """The file's text, UTF-8 (a byte-order mark is dropped); ``ValueError`` otherwise."""
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise FormatError(f"{path}: not UTF-8 text (byte {e.start}: "
                         f"{e.object[e.start:e.start + 1]!r}); is it a binary file?") from None


def fps_from_time(time: np.ndarray) -> float | None:
    """Frame rate from a time column ``(T,)`` in seconds; ``None`` when the times are not
    finite and increasing (or for one frame).

    Times are written rounded (``0.03333`` for 1/30 s), so neither one step nor the median
    step is the frame rate. The estimate is ``(T - 1) / (t[-1] - t[0])``; when a round rate
    near it (an integer, or the NTSC ``N * 1000 / 1001``) reproduces every time to the
    precision the column was written in, that rate is returned exactly (a 30 fps column of
    5 decimals gives 30, not 30.003).
    """
    t = np.asarray(time, dtype=float)
    if t.size < 2 or not np.isfinite(t).all():
        return None
    dt = np.diff(t)
    if not (dt > 0).all():
        return None
    span = float(t[-1] - t[0])
    fps = (t.size - 1) / span
    if not (math.isfinite(fps) and fps > 0):
        return None
    decimals = next((d for d in range(13) if np.allclose(t * 10.0 ** d, np.round(t * 10.0 ** d),
                                                         rtol=0, atol=1e-6)), None)
    if decimals is not None:
        half = 0.5 * 10.0 ** -decimals * (1 + 1e-6)
        k = np.arange(t.size)
        for cand in (round(fps), round(fps * 1.001) * 1000 / 1001):
            if cand > 0 and np.abs(t - (t[0] + k / cand)).max() <= 2 * half:
                return float(cand)
    return fps


def _float(text: str, where: str) -> float:
    if text.strip() == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        shown = text if len(text) <= 40 else text[:37] + "..."
        raise FormatError(f"{where}: not a number: {shown!r}") from None


def read_text_keypoints(path: Path, fmt: KeypointFormat | None,
                        num_keypoints: int | None = None, **_: Any) -> tuple[Any, ...]:
    """KinePose ``.txt``: ``x y z`` lines, frames separated by blank lines (or ``K`` lines)."""
    k = fmt.num_keypoints if fmt is not None else (num_keypoints or 17)
    blocks: list[tuple[int, list[list[float]]]] = []  # (first line, rows)
    current: list[list[float]] = []
    start = 1
    for lineno, line in enumerate(read_text(path).splitlines() + [""], 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            if current:
                blocks.append((start, current))
                current = []
            continue
        fields = text.replace(",", " ").split()
        if len(fields) != 3:
            raise FormatError(f"{path}:{lineno}: expected 3 numbers 'x y z', got "
                             f"{len(fields)} fields")
        if not current:
            start = lineno
        current.append([_float(f, f"{path}:{lineno}") for f in fields])
    if not blocks:
        raise FormatError(f"{path}: no keypoints found")
    if len(blocks) == 1:
        rows = blocks[0][1]
        if len(rows) % k:
            raise FormatError(f"{path}: {len(rows)} lines is not a multiple of {k} keypoints "
                             "per frame")
        return np.asarray(rows).reshape(-1, k, 3), None, None, {}
    for start, rows in blocks:
        if len(rows) != k:
            raise FormatError(f"{path}:{start}: the frame starting here has {len(rows)} lines, "
                             f"expected {k}")
    return np.asarray([b for _, b in blocks], dtype=float), None, None, {}


def _find(header: list[str], names: tuple[str, ...]) -> int | None:
    low = [h.strip().lower() for h in header]
    for n in names:
        if n in low:
            return low.index(n)
    return None


def read_csv_keypoints(path: Path, fmt: KeypointFormat | None,
                       num_keypoints: int | None = None, **_: Any) -> tuple[Any, ...]:
    """CSV keypoints, tidy or wide layout, with or without a header (see :mod:`.readers`)."""
    try:
        rows = list(csv.reader(io.StringIO(read_text(path), newline="")))
    except csv.Error as e:
        raise FormatError(f"{path}: not a readable CSV file ({e})") from None
    numbered = [(i, r) for i, r in enumerate(rows, 1) if any(c.strip() for c in r)]
    if not numbered:
        raise FormatError(f"{path}: empty CSV")
    first_line, header = numbered[0]
    try:
        [float(c) for c in header]
        has_header = False
    except ValueError:
        has_header = True
    if not has_header:
        width = len(header)
        k = fmt.num_keypoints if fmt is not None else (num_keypoints or width // 3)
        if width != 3 * k:
            raise FormatError(f"{path}:{first_line}: {width} columns, expected 3 * {k} (x, y, z "
                             "per keypoint) in a CSV without header")
        pts, conf, _, meta = _wide(path, numbered, [(f"kp{i}", 3 * i, 3 * i + 1, 3 * i + 2, None)
                                                    for i in range(k)], None)
        return pts, conf, None, {**meta, "layout": "wide"}
    body = numbered[1:]
    ix, iy, iz = (_find(header, (a,)) for a in ("x", "y", "z"))
    if None not in (ix, iy, iz):
        pts, conf, names, meta = _tidy(path, header, body, (ix, iy, iz), fmt)
        return pts, conf, names, {**meta, "layout": "tidy"}
    cols: dict[str, dict[str, int]] = {}
    for c, h in enumerate(header):
        h = h.strip()
        for sep in ("_", ".", ":"):
            base, q = h.rpartition(sep)[::2]
            ql = q.lower()
            if base and ql in ("x", "y", "z", "confidence", "visibility", "score", "c"):
                cols.setdefault(base, {})[ql if ql in "xyz" else "c"] = c
                break
    spec = []
    for name, d in cols.items():
        if set("xyz") - set(d):
            if set(d) - {"c"}:
                raise FormatError(f"{path}:{first_line}: keypoint {name!r} lacks column(s) "
                                 f"{sorted(set('xyz') - set(d))}")
            continue
        spec.append((name, d["x"], d["y"], d["z"], d.get("c")))
    if not spec:
        raise FormatError(f"{path}:{first_line}: header has neither tidy columns (frame, "
                         "keypoint, x, y, z) nor wide columns (<name>_x, <name>_y, <name>_z)")
    pts, conf, names, meta = _wide(path, body, spec, _find(header, ("time", "t")))
    return pts, conf, names, {**meta, "layout": "wide"}


def _wide(path: Path, body: list, spec: list, time_col: int | None) -> tuple[Any, ...]:
    pts = np.full((len(body), len(spec), 3), np.nan)
    has_conf = any(s[4] is not None for s in spec)
    conf = np.full((len(body), len(spec)), np.nan) if has_conf else None
    times = []
    for t, (lineno, row) in enumerate(body):
        where = f"{path}:{lineno}"
        need = max(max(c for c in s[1:] if c is not None) for s in spec)
        if len(row) <= need:
            raise FormatError(f"{where}: {len(row)} columns, expected at least {need + 1}")
        for k, (_, cx, cy, cz, cc) in enumerate(spec):
            pts[t, k] = [_float(row[c], where) for c in (cx, cy, cz)]
            if cc is not None and conf is not None:
                conf[t, k] = _float(row[cc], where)
        if time_col is not None:
            times.append(_float(row[time_col], where))
    return pts, conf, [s[0] for s in spec], ({"time": np.asarray(times)} if times else {})


def _tidy(path: Path, header: list[str], body: list, ixyz: tuple, fmt: KeypointFormat | None
          ) -> tuple[Any, ...]:
    fi = _find(header, ("frame", "frame_index", "frame_id", "frame#"))
    ki = _find(header, ("keypoint", "joint", "name", "landmark", "marker"))
    ci = _find(header, CONF_KEYS)
    if fi is None or ki is None:
        raise FormatError(f"{path}: tidy CSV needs columns 'frame' and 'keypoint' (or 'joint'); "
                         f"header: {header}")
    ti = _find(header, ("time", "t"))
    records: list[tuple[int, str, list[float], float | None]] = []
    frames: dict[int, int] = {}
    names: dict[str, int] = {}
    seen: dict[tuple[int, str], int] = {}
    times: dict[int, float] = {}
    for lineno, row in body:
        where = f"{path}:{lineno}"
        if len(row) < len(header):
            raise FormatError(f"{where}: {len(row)} columns, header has {len(header)}")
        f = _float(row[fi], where)
        if not math.isfinite(f) or f != int(f):
            raise FormatError(f"{where}: column 'frame' must be an integer, got {row[fi]!r}")
        name = row[ki].strip()
        if (int(f), name) in seen:
            raise FormatError(f"{where}: frame {int(f)} keypoint {name!r} repeats line "
                             f"{seen[(int(f), name)]}")
        seen[(int(f), name)] = lineno
        frames.setdefault(int(f), len(frames))
        names.setdefault(name, len(names))
        vals = [_float(row[c], where) for c in ixyz]
        if ti is not None:
            times.setdefault(int(f), _float(row[ti], where))
        records.append((int(f), name, vals, _float(row[ci], where) if ci is not None else None))
    if len(frames) * len(names) > _MAX_CELLS:
        raise FormatError(f"{path}: {len(frames)} frames x {len(names)} keypoints is too many "
                         f"for {len(records)} rows")
    order = sorted(frames)
    fpos = {f: i for i, f in enumerate(order)}
    pts = np.full((len(order), len(names), 3), np.nan)
    conf = np.full(pts.shape[:2], np.nan) if ci is not None else None
    for f, name, vals, c in records:
        pts[fpos[f], names[name]] = vals
        if conf is not None:
            conf[fpos[f], names[name]] = c
    meta = {"time": np.asarray([times[f] for f in order])} if ti is not None else {}
    return pts, conf, list(names), meta


def read_trc_keypoints(path: Path, fmt: KeypointFormat | None, **_: Any) -> tuple[Any, ...]:
    """OpenSim ``.trc`` marker file (header rows, then ``Frame# Time x y z ...`` rows)."""
    lines = read_text(path).splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise FormatError(f"{path}:1: not a TRC file (expected 'PathFileType' on line 1)")
    split = (lambda s: s.split("\t")) if "\t" in lines[3] else (lambda s: s.split())
    keys, vals = lines[1].split(), lines[2].split()
    if len(keys) != len(vals):
        raise FormatError(f"{path}:3: {len(vals)} header values for {len(keys)} names on line 2")
    head = dict(zip(keys, vals, strict=True))
    for k in ("DataRate", "NumMarkers"):
        if k not in head:
            raise FormatError(f"{path}:2: key {k!r} missing from the header")
    nm = _float(head["NumMarkers"], f"{path}:3")
    if not (math.isfinite(nm) and nm == int(nm) and 1 <= nm <= 100_000):
        raise FormatError(f"{path}:3: NumMarkers must be a positive integer, got "
                         f"{head['NumMarkers']!r}")
    n = int(nm)
    names = [s.strip() for s in split(lines[3])[2:] if s.strip()]
    if len(names) != n:
        raise FormatError(f"{path}:4: {len(names)} marker names, NumMarkers says {n}")
    rows, times = [], []
    for lineno, line in enumerate(lines[5:], 6):
        if not line.strip():
            continue
        f = split(line)
        f = f + [""] * (2 + 3 * n - len(f))  # trailing missing markers may be cut off
        if len(f) > 2 + 3 * n and any(x.strip() for x in f[2 + 3 * n:]):
            raise FormatError(f"{path}:{lineno}: {len(f)} fields, expected {2 + 3 * n}")
        times.append(_float(f[1], f"{path}:{lineno}"))
        rows.append([_float(x, f"{path}:{lineno}") for x in f[2:2 + 3 * n]])
    if not rows:
        raise FormatError(f"{path}: no data rows")
    meta = {"fps": check_fps(_float(head["DataRate"], f"{path}:3"), f"{path}:3: DataRate"),
            "time": np.asarray(times), "up_axis": "y", "forward_axis": "x"}
    if "Units" in head:
        meta["units"] = head["Units"].strip().lower()
    return np.asarray(rows).reshape(len(rows), n, 3), None, names, meta
