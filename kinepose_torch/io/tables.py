"""Motion tables: NPZ (every array + metadata) and tidy CSV.

NPZ keys written by :func:`write_npz` (float64 unless noted):

==================== ================== ===================================================
key                  shape              meaning
==================== ================== ===================================================
``global_rotations`` ``(T, J, 3, 3)``   joint frames in the global frame
``local_rotations``  ``(T, J, 3, 3)``   reorientations in each joint's rest frame
``positions``        ``(T, J, 3)``      joint positions, skeleton units (``units``)
``angles``           ``(T, J, 3)``      radians: root rotation vector, then Cardan x, y, z
``params``           ``(T, P)``         flat solver parameters (radians)
``angular_velocity`` ``(T, J, 3)``      global joint angular velocity, rad/s, world frame
``time``             ``(T,)``           seconds, ``frame / fps``
``joint_names``      ``(J,)`` str       ; ``parents`` ``(J,)`` int64 (-1 = root)
``param_names``      ``(P,)`` str       ; ``fps``, ``units`` scalars
``skeleton``         str                skeleton config as JSON (``SkeletonConfig.to_dict``)
``metadata``         str                caller's metadata as JSON
==================== ================== ===================================================

plus any ``extra`` arrays. Everything loads with ``np.load(path, allow_pickle=False)``.

CSV (tidy, one row per frame x joint x quantity), header
``frame,time_s,joint,quantity,unit,x,y,z,value``: ``time_s`` is in seconds, ``unit`` names
the unit of the row's numbers; vector quantities fill ``x, y, z`` and leave ``value`` empty;
per-joint scalars fill ``value``; per-frame scalars (e.g. a loss) have an empty ``joint``.
Quantities written by :func:`write_motion_csv`: ``position`` (skeleton units, e.g. ``m``),
``angle`` (``rad``; root = rotation vector), ``global_rotvec`` (``rad``, global frame as a
rotation vector), ``angular_velocity`` (``rad/s``, world frame) and ``frame_loss``
(``rad``). Loads directly with ``pandas.read_csv``.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from ..core.motion import angular_velocity, check_fps, complete_motion
from ..core.rotations import rotmat_to_rotvec
from ..core.skeleton import Skeleton
from .atomic import atomic_write, check_writable

__all__ = ["write_npz", "read_npz", "write_csv", "read_csv", "write_motion_csv", "motion_arrays",
           "float64_skeleton", "MotionArray"]

MotionArray = torch.Tensor | np.ndarray | None
"""A motion input of the writers: a tensor or array (converted to float64), or None."""

_CSV_HEADER = ["frame", "time_s", "joint", "quantity", "unit", "x", "y", "z", "value"]
_OLD_CSV_HEADER = ["frame", "time", "joint", "quantity", "x", "y", "z", "value"]  # read only


def _tensor(x: Any, name: str) -> torch.Tensor | None:
    if x is None:
        return None
    try:
        return torch.as_tensor(np.asarray(x.detach().cpu() if torch.is_tensor(x) else x),
                               dtype=torch.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from e


def float64_skeleton(skeleton: Skeleton) -> Skeleton:
    """A float64 CPU copy of ``skeleton`` (``nn.Module.to`` would change the caller's)."""
    ref = skeleton.rest_positions
    if ref.dtype == torch.float64 and ref.device.type == "cpu":
        return skeleton
    return copy.deepcopy(skeleton).to(device="cpu", dtype=torch.float64)


def motion_arrays(skeleton: Skeleton, params: MotionArray, angles: MotionArray,
                  local_rotations: MotionArray, global_rotations: MotionArray,
                  root_positions: MotionArray) -> dict[str, torch.Tensor]:
    """The writers' common input step: float64 CPU motion arrays from whichever is given.

    :func:`~kinepose_torch.core.motion.complete_motion` on a float64 CPU copy of ``skeleton``,
    for one sequence (``(T, J, 3, 3)`` rotations; any array-like or tensor in).

    Raises:
        ValueError: an input is not numeric or not finite (NaN / inf), none is given, or
            there is not exactly one time axis.
    """
    sk = float64_skeleton(skeleton)
    given = {"params": _tensor(params, "params"), "angles": _tensor(angles, "angles"),
             "local_rotations": _tensor(local_rotations, "local_rotations"),
             "global_rotations": _tensor(global_rotations, "global_rotations"),
             "root_positions": _tensor(root_positions, "root_positions")}
    for name, x in given.items():  # a writer never writes a file its reader rejects
        if x is not None and not bool(torch.isfinite(x).all()):
            bad = ~torch.isfinite(x.reshape(x.shape[0], -1) if x.dim() > 1 else x[:, None])
            frame = int(bad.any(-1).nonzero()[0, 0]) if x.dim() > 0 else 0
            raise ValueError(f"{name}: non-finite values (NaN or inf), first in frame {frame} "
                             f"({int(bad.any(-1).sum())} frame(s)); nothing written")
    arrays = complete_motion(sk, **given)
    if arrays["local_rotations"].dim() != 4:
        raise ValueError("motion arrays must have one time axis: (T, J, 3, 3) rotations, "
                         f"got {tuple(arrays['local_rotations'].shape)}")
    return arrays


def write_npz(path: str | os.PathLike, skeleton: Skeleton, *, fps: float,
              params: MotionArray = None, angles: MotionArray = None,
              local_rotations: MotionArray = None, global_rotations: MotionArray = None,
              root_positions: MotionArray = None, extra: Mapping[str, Any] | None = None,
              metadata: Mapping[str, Any] | None = None, overwrite: bool = False) -> None:
    """Write a motion to ``.npz`` (keys in the module doc), atomically.

    Give one of ``params (T, P)``, ``angles (T, J, 3)``, ``local_rotations`` or
    ``global_rotations (T, J, 3, 3)``; the others are derived through ``skeleton``.

    Args:
        path: Output file (``.npz``).
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton` the motion belongs to.
        fps: Frames per second.
        root_positions: optional ``(T, 3)`` root translation, skeleton units.
        extra: More arrays to store (names must not clash with the standard keys).
        metadata: JSON-serialisable mapping stored under ``metadata``.
        overwrite: Replace an existing file.
    """
    fps = check_fps(fps)
    check_writable(path, overwrite)
    m = motion_arrays(skeleton, params, angles, local_rotations, global_rotations, root_positions)
    t = m["positions"].shape[0]
    out: dict[str, Any] = {k: v.numpy() for k, v in m.items()}
    out["angular_velocity"] = angular_velocity(m["global_rotations"], fps).numpy()
    out["time"] = np.arange(t, dtype=np.float64) / fps
    out["joint_names"] = np.array(skeleton.joint_names, dtype=str)
    out["parents"] = np.array(skeleton.parents, dtype=np.int64)
    out["param_names"] = np.array(skeleton.param_names, dtype=str)
    out["fps"] = np.array(fps)
    out["units"] = np.array(skeleton.config.units)
    out["skeleton"] = np.array(json.dumps(skeleton.config.to_dict()))
    try:
        out["metadata"] = np.array(json.dumps(dict(metadata or {})))
    except TypeError as e:
        raise ValueError(f"metadata: not JSON-serialisable ({e})") from e
    for k, v in (extra or {}).items():
        if k in out:
            raise ValueError(f"extra: key {k!r} clashes with a standard key")
        out[k] = np.asarray(v.detach().cpu() if torch.is_tensor(v) else v)
    with atomic_write(path, "wb", overwrite=overwrite) as fh:
        np.savez(fh, **out)


def read_npz(path: str | os.PathLike) -> dict[str, Any]:
    """Read a file written by :func:`write_npz`.

    Returns:
        dict of arrays; ``joint_names`` and ``param_names`` as lists of str, ``fps`` float,
        ``units`` str, ``skeleton`` and ``metadata`` as dicts.
    """
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("a single array, not an archive")
        with z:
            data: dict[str, Any] = {k: z[k] for k in z.files}
    except Exception as e:  # numpy/zipfile/zlib/ast raise many kinds on corrupt files
        msg = str(e)
        if "pickle" in msg:
            msg = "not a numpy archive (numpy would have to unpickle it, which is never done)"
        raise ValueError(f"{path}: not a readable .npz motion file written by `kinepose fit` "
                         f"({msg or type(e).__name__})") from None
    for k in ("global_rotations", "joint_names", "fps"):
        if k not in data:
            raise ValueError(f"{path}: key {k!r} missing; not a kinepose motion file")
    for k in ("joint_names", "param_names"):
        if k in data:
            data[k] = [str(s) for s in data[k]]
    f = data["fps"]
    try:
        data["fps"] = check_fps(f.item() if f.size == 1 else math.nan)
    except ValueError:
        raise ValueError(f"{path}: key 'fps' must be a positive number, got {f!r}") from None
    for k in ("units",):
        if k in data:
            data[k] = str(data[k])
    for k in ("skeleton", "metadata"):
        if k in data:
            try:
                data[k] = json.loads(str(data[k]))
            except (ValueError, RecursionError) as e:
                raise ValueError(f"{path}: key {k!r} is not valid JSON ({e})") from None
    return data


def write_csv(path: str | os.PathLike, joint_names: Sequence[str], fps: float,
              quantities: Mapping[str, Any], overwrite: bool = False,
              units: Mapping[str, str] | None = None) -> None:
    """Write quantities to a tidy CSV (layout in the module doc), atomically.

    Args:
        path: Output file.
        joint_names: ``J`` names.
        fps: Frames per second (``time_s = frame / fps``).
        quantities: name -> array ``(T, J, 3)`` (vector), ``(T, J)`` (per-joint scalar) or
            ``(T,)`` (per-frame scalar); all with the same ``T``.
        overwrite: Replace an existing file.
        units: name -> unit written in the ``unit`` column (empty for quantities not named).
    """
    fps = check_fps(fps)
    check_writable(path, overwrite)
    units = dict(units or {})
    names = list(joint_names)
    arrays, t_len = {}, None
    for q, v in quantities.items():
        a = np.asarray(v.detach().cpu() if torch.is_tensor(v) else v, dtype=np.float64)
        ok = (a.ndim == 1 or (a.ndim == 2 and a.shape[1] == len(names))
              or (a.ndim == 3 and a.shape[1:] == (len(names), 3)))
        if not ok:
            raise ValueError(f"quantities[{q!r}]: expected (T, {len(names)}, 3), "
                             f"(T, {len(names)}) or (T,), got {a.shape}")
        if t_len is not None and a.shape[0] != t_len:
            raise ValueError(f"quantities[{q!r}]: {a.shape[0]} frames, others have {t_len}")
        t_len = a.shape[0]
        arrays[q] = a
    with atomic_write(path, "w", overwrite=overwrite, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(_CSV_HEADER)
        for f in range(t_len or 0):
            time = repr(f / fps)
            for q, a in arrays.items():
                u = units.get(q, "")
                if a.ndim == 1:
                    w.writerow([f, time, "", q, u, "", "", "", repr(float(a[f]))])
                    continue
                for j, jn in enumerate(names):
                    if a.ndim == 2:
                        w.writerow([f, time, jn, q, u, "", "", "", repr(float(a[f, j]))])
                    else:
                        x, y, z = (repr(float(c)) for c in a[f, j])
                        w.writerow([f, time, jn, q, u, x, y, z, ""])


def read_csv(path: str | os.PathLike, with_units: bool = False) -> tuple[Any, ...]:
    """Read a tidy CSV written by :func:`write_csv` (also the older header without ``unit``).

    Args:
        path: The file.
        with_units: Also return the ``unit`` of each quantity.
    Returns:
        ``(joint_names, time (T,), quantities)`` with the same array shapes as written, and
        ``units`` (quantity -> unit) with ``with_units``.
    Raises:
        ValueError: wrong header or a malformed row (the message names the line).
    """
    rows: dict[str, dict[tuple[int, str], list[float]]] = {}
    kinds: dict[str, str] = {}
    units: dict[str, str] = {}
    joints: list[str] = []
    times: dict[int, float] = {}
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            r = csv.reader(fh)
            header = next(r, None)
            if header not in (_CSV_HEADER, _OLD_CSV_HEADER):
                raise ValueError(f"{path}, line 1: header must be {','.join(_CSV_HEADER)}, "
                                 f"got {header}")
            old = header == _OLD_CSV_HEADER
            for line, row in enumerate(r, start=2):
                if old:
                    row = row[:4] + [""] + row[4:]
                if len(row) != len(_CSV_HEADER):
                    raise ValueError(f"{path}, line {line}: {len(row) - old} fields, "
                                     f"expected {len(header)}")
                try:
                    frame, time = int(row[0]), float(row[1])
                    kind = "vector" if row[5] != "" else ("frame" if row[2] == "" else "joint")
                    vals = [float(v) for v in row[5:8]] if kind == "vector" else [float(row[8])]
                except ValueError as e:
                    raise ValueError(f"{path}, line {line}: bad number ({e})") from None
                q, jn = row[3], row[2]
                if kinds.setdefault(q, kind) != kind:
                    raise ValueError(f"{path}, line {line}: quantity {q!r} mixes row kinds")
                units.setdefault(q, row[4])
                if kind != "frame" and jn not in joints:
                    joints.append(jn)
                times[frame] = time
                rows.setdefault(q, {})[(frame, jn)] = vals
    except (UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"{path}: not a readable CSV file ({e})") from None
    n = len(times)
    if sorted(times) != list(range(n)):
        raise ValueError(f"{path}: frames must be 0..T-1 without gaps")
    out = {}
    for q, d in rows.items():
        kind = kinds[q]
        shape = (n,) if kind == "frame" else (n, len(joints)) + ((3,) if kind == "vector" else ())
        a = np.full(shape, np.nan)
        for (f, jn), vals in d.items():
            idx = (f,) if kind == "frame" else (f, joints.index(jn))
            a[idx] = vals if kind == "vector" else vals[0]
        out[q] = a
    time_arr = np.array([times[f] for f in range(n)])
    return (joints, time_arr, out, units) if with_units else (joints, time_arr, out)


def write_motion_csv(path: str | os.PathLike, skeleton: Skeleton, *, fps: float,
                     params: MotionArray = None, angles: MotionArray = None,
                     local_rotations: MotionArray = None, global_rotations: MotionArray = None,
                     root_positions: MotionArray = None, frame_loss: MotionArray = None,
                     overwrite: bool = False) -> None:
    """Tidy CSV of a motion: positions, angles, global rotation vectors, angular velocity.

    Inputs as in :func:`write_npz`; ``frame_loss`` ``(T,)`` is added as a per-frame scalar.
    """
    fps = check_fps(fps)
    check_writable(path, overwrite)
    m = motion_arrays(skeleton, params, angles, local_rotations, global_rotations, root_positions)
    q: dict[str, torch.Tensor | None] = {"position": m["positions"], "angle": m["angles"],
         "global_rotvec": rotmat_to_rotvec(m["global_rotations"]),
         "angular_velocity": angular_velocity(m["global_rotations"], fps)}
    units = {"position": skeleton.config.units, "angle": "rad", "global_rotvec": "rad",
             "angular_velocity": "rad/s", "frame_loss": "rad"}
    if frame_loss is not None:
        q["frame_loss"] = _tensor(frame_loss, "frame_loss")
    write_csv(path, skeleton.joint_names, fps, q, overwrite=overwrite, units=units)
