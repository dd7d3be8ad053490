"""OpenSim motion files (``.mot``): coordinate values over time, and the model they drive.

Layout written by :func:`write_mot` (tab separated)::

    <name>
    version=1
    nRows=<T>
    nColumns=<1 + number of coordinates>
    inDegrees=yes
    endheader
    time	pelvis_tilt	pelvis_list	pelvis_rotation	pelvis_tx	...	hip_flexion_r	...
    0.00000000	...

Columns: ``time`` (s), then one per OpenSim coordinate of the skeleton
(:func:`~kinepose_torch.io.opensim_coords.opensim_coordinates`: the root's free joint in
OpenSim's ground frame, Y up, then every coordinate, named, sequenced and signed as in
OpenSim's full-body models — ``convention="opensim"`` (default: Rajagopal, LaiUhlrich 2022,
Pose2Sim; knee flexion positive) or ``"gait2392"`` (legacy; knee flexion negative)).
Angles in degrees, unwrapped across frames; translations in metres. The ``time`` column is
``start_time + frame / fps`` (``start_time`` 0 by default; the CLI passes the input's
first time stamp) or the input's own ``time`` stamps. :func:`write_opensim` writes the
``.mot`` and the matching ``.osim`` model (:mod:`.osim_model`, same stem) whose
coordinates are these columns.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..core.motion import check_fps
from ..core.skeleton import Skeleton
from ..core.units import unit_scale
from .atomic import atomic_write, check_writable
from .opensim_coords import check_convention, coordinate_values, opensim_coordinates
from .placement import root_trajectory
from .tables import MotionArray, motion_arrays

__all__ = ["write_mot", "read_mot", "mot_column_names", "write_opensim", "frame_times"]


def mot_column_names(skeleton: Skeleton, convention: str = "opensim") -> list[str]:
    """Coordinate column names of :func:`write_mot` (without ``time``), see the module doc."""
    return [c.name for c in opensim_coordinates(skeleton, convention)]


def _metres(skeleton: Skeleton) -> float:
    units = skeleton.config.units
    return 1.0 if units in ("unknown", "normalized") else unit_scale(units, "m")


def frame_times(t_len: int, fps: float, time: MotionArray = None, start_time: float = 0.0
                ) -> np.ndarray:
    """``(T,)`` time stamps of a written motion (s): ``time`` as given, else
    ``start_time + arange(T) / fps``.

    Raises:
        ValueError: ``time`` of another length, not finite or not increasing;
            ``start_time`` not finite.
    """
    if time is None:
        if not np.isfinite(start_time):
            raise ValueError(f"start_time: must be finite, got {start_time!r}")
        return float(start_time) + np.arange(t_len, dtype=np.float64) / fps
    t = np.asarray(time.detach().cpu() if torch.is_tensor(time) else time, dtype=np.float64)
    if t.shape != (t_len,):
        raise ValueError(f"time: expected ({t_len},) time stamps, got shape {t.shape}")
    if not np.isfinite(t).all() or (t_len > 1 and not (np.diff(t) > 0).all()):
        raise ValueError("time: time stamps must be finite and increasing")
    return t


def write_mot(path: str | os.PathLike, skeleton: Skeleton, *, fps: float,
              params: MotionArray = None, angles: MotionArray = None,
              local_rotations: MotionArray = None, global_rotations: MotionArray = None,
              root_positions: MotionArray = None, column_names: Sequence[str] | None = None,
              name: str | None = None, convention: str = "opensim",
              time: MotionArray = None, start_time: float = 0.0,
              overwrite: bool = False) -> None:
    """Write joint angles as an OpenSim ``.mot`` table (layout in the module doc), atomically.

    Give one of ``params (T, P)``, ``angles (T, J, 3)``, ``local_rotations`` /
    ``global_rotations (T, J, 3, 3)``. The columns are the coordinates of the model that
    :func:`~kinepose_torch.io.osim_model.write_osim` writes for ``skeleton``.

    Args:
        path: Output file.
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton`.
        fps: Frames per second.
        root_positions: optional ``(T, 3)`` root translation in world space, skeleton units,
            our frame. Default: the root above the origin, the lowest joint of the clip on the
            floor (:func:`~kinepose_torch.io.placement.root_trajectory`).
        column_names: Override the coordinate column names (length as
            :func:`mot_column_names`).
        name: First header line (default: the file stem).
        convention: ``"opensim"`` (default) or ``"gait2392"`` (see the module doc).
        time: optional ``(T,)`` time stamps (s), e.g. the input file's time column.
        start_time: Time of the first frame when ``time`` is not given (s).
        overwrite: Replace an existing file.
    Raises:
        ValueError: bad names, motion arrays or time stamps; FileExistsError: ``path`` exists and
            ``overwrite`` is False.
    """
    fps = check_fps(fps)
    check_writable(path, overwrite)
    check_convention(convention)
    coords = opensim_coordinates(skeleton, convention)
    cols = [c.name for c in coords]
    if column_names is not None:
        if len(column_names) != len(cols):
            raise ValueError(f"column_names: expected {len(cols)} names, got "
                             f"{len(column_names)}")
        cols = [str(c) for c in column_names]
    bad = [c for c in cols if not c or any(ch.isspace() for ch in c)]
    if bad:
        raise ValueError(f"column names must be non-empty without whitespace: {bad}")
    m = motion_arrays(skeleton, params, angles, local_rotations, global_rotations, root_positions)
    t_len = m["params"].shape[0]
    root = (m["positions"][:, 0] if root_positions is not None
            else root_trajectory(m["positions"])[0])
    vals = coordinate_values(skeleton, m["local_rotations"], m["params"], root, coords,
                             _metres(skeleton))
    deg = torch.tensor([c.kind != "root_translation" for c in coords])
    vals = torch.where(deg, torch.rad2deg(vals), vals)
    stamps = frame_times(t_len, fps, time, start_time)
    data = torch.cat([torch.as_tensor(stamps)[:, None], vals], dim=1).numpy()
    header = [name or Path(path).stem, "version=1", f"nRows={t_len}",
              f"nColumns={len(cols) + 1}", "inDegrees=yes", "endheader",
              "\t".join(["time"] + cols)]
    with atomic_write(path, "w", overwrite=overwrite) as fh:
        fh.write("\n".join(header) + "\n")
        np.savetxt(fh, data, fmt="%.8f", delimiter="\t")


def write_opensim(path: str | os.PathLike, skeleton: Skeleton, *, fps: float,
                  params: MotionArray = None, angles: MotionArray = None,
                  local_rotations: MotionArray = None, global_rotations: MotionArray = None,
                  root_positions: MotionArray = None, markers: dict[str, str] | None = None,
                  convention: str = "opensim", time: MotionArray = None,
                  start_time: float = 0.0, overwrite: bool = False) -> Path:
    """Write the ``.mot`` at ``path`` and the matching model ``<stem>.osim`` beside it.

    Arguments as :func:`write_mot`; ``markers`` as
    :func:`~kinepose_torch.io.osim_model.write_osim`. Both files are checked for being
    writable before either is written.

    Returns:
        The ``.osim`` path.
    """
    from .osim_model import write_osim

    path = Path(path)
    model = path.with_suffix(".osim")
    check_writable(path, overwrite)
    check_writable(model, overwrite)
    write_mot(path, skeleton, fps=fps, params=params, angles=angles,
              local_rotations=local_rotations, global_rotations=global_rotations,
              root_positions=root_positions, convention=convention, time=time,
              start_time=start_time, overwrite=overwrite)
    write_osim(model, skeleton, markers=markers, convention=convention, overwrite=overwrite)
    return model


def read_mot(path: str | os.PathLike) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Read an OpenSim ``.mot`` / ``.sto`` table.

    Returns:
        ``(header, columns, data)``: header ``key=value`` entries (plus ``"name"``, the first
        line), the column labels (``time`` first), and ``data (nRows, nColumns)``.
    Raises:
        ValueError: missing ``endheader``, counts that disagree with ``nRows``/``nColumns``,
            bad numbers; the message names the line.
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise ValueError(f"{path}: no 'endheader' line") from None
    header: dict[str, str] = {}
    for i, ln in enumerate(lines[:end]):
        if "=" in ln:
            k, v = ln.split("=", 1)
            header[k.strip()] = v.strip()
        elif i == 0:
            header["name"] = ln.strip()
    if end + 1 >= len(lines):
        raise ValueError(f"{path}, line {end + 2}: column labels missing")
    columns = lines[end + 1].split("\t") if "\t" in lines[end + 1] else lines[end + 1].split()
    rows = []
    for i, ln in enumerate(lines[end + 2:], start=end + 3):
        if not ln.strip():
            continue
        try:
            vals = [float(v) for v in ln.split()]
        except ValueError as e:
            raise ValueError(f"{path}, line {i}: bad number ({e})") from None
        if len(vals) != len(columns):
            raise ValueError(f"{path}, line {i}: {len(vals)} values, {len(columns)} columns")
        rows.append(vals)
    data = np.array(rows, dtype=float).reshape(len(rows), len(columns))
    for key, n in (("nRows", data.shape[0]), ("nColumns", data.shape[1])):
        if key in header and int(header[key]) != n:
            raise ValueError(f"{path}: header {key}={header[key]} but the table has {n}")
    return header, columns, data
