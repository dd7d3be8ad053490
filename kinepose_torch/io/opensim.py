"""OpenSim motion files (``.mot``): joint angles per DOF over time, in degrees.

Layout written by :func:`write_mot` (tab separated)::

    <name>
    version=1
    nRows=<T>
    nColumns=<1 + number of DOF columns>
    inDegrees=yes
    endheader
    time	pelvis_rot_x	...	hip_r_x	hip_r_y	hip_r_z	knee_r_flexion	...
    0.00000000	...

Columns: ``time`` (s); a free (``root``-type) root's rotation as extrinsic ``xyz`` Cardan
angles about its rest axes (``<root>_rot_x/y/z``, unwrapped across frames), then, with
``root_positions``, its translation ``<root>_tx/ty/tz`` in metres; then one column per
skeleton parameter, named from ``param_names`` in snake case (``HipR.x`` -> ``hip_r_x``,
shared group ``spine.y`` -> ``spine_y``), a joint with a single DOF as ``<joint>_flexion``.
Angles in degrees.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..core.motion import check_fps, unwrap_euler
from ..core.rotations import rotmat_to_euler
from ..core.units import unit_scale
from .atomic import atomic_write, check_writable
from .tables import motion_arrays

__all__ = ["write_mot", "read_mot", "mot_column_names"]


def _snake(name: str) -> str:
    s = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name)
    return re.sub(r"[^0-9a-zA-Z]+", "_", s).strip("_").lower()


def _rotvec_root(skeleton) -> bool:
    return skeleton.joint_types[0] == "root"


def _dof_params(skeleton) -> list[int]:
    """Parameters written as they are (all but a rotation-vector root's)."""
    return [i for i, own in enumerate(skeleton.param_owners)
            if not (_rotvec_root(skeleton) and own[0][0] == 0)]


def mot_column_names(skeleton, with_translation: bool = False) -> list[str]:
    """DOF column names of :func:`write_mot` (without ``time``), see the module doc."""
    root = _snake(skeleton.joint_names[0])
    cols = [f"{root}_rot_{a}" for a in "xyz"] if _rotvec_root(skeleton) else []
    if with_translation:
        cols += [f"{root}_t{a}" for a in "xyz"]
    per_owner: dict[str, int] = {}
    names = [skeleton.param_names[i] for i in _dof_params(skeleton)]
    for n in names:
        owner = n.rsplit(".", 1)[0]
        per_owner[owner] = per_owner.get(owner, 0) + 1
    for n in names:
        owner, axis = n.rsplit(".", 1)
        cols.append(f"{_snake(owner)}_flexion" if per_owner[owner] == 1
                    else f"{_snake(owner)}_{axis}")
    if len(set(cols)) != len(cols):
        dup = sorted({c for c in cols if cols.count(c) > 1})
        raise ValueError(f"skeleton parameter names give duplicate .mot columns {dup}; pass "
                         "column_names")
    return cols


def write_mot(path: str | os.PathLike, skeleton, *, fps: float, params=None, angles=None,
              local_rotations=None, global_rotations=None, root_positions=None,
              column_names: Sequence[str] | None = None, name: str | None = None,
              overwrite: bool = False) -> None:
    """Write joint angles as an OpenSim ``.mot`` table (layout in the module doc), atomically.

    Give one of ``params (T, P)``, ``angles (T, J, 3)``, ``local_rotations`` /
    ``global_rotations (T, J, 3, 3)``. The columns follow the skeleton's own DOFs; mapping
    them onto an OpenSim model's coordinates (which have their own axes and signs) is the
    model's business.

    Args:
        path: Output file.
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton`.
        fps: Frames per second.
        root_positions: optional ``(T, 3)`` root translation, skeleton units (written in m).
        column_names: Override the DOF column names (length as :func:`mot_column_names`).
        name: First header line (default: the file stem).
        overwrite: Replace an existing file.
    """
    fps = check_fps(fps)
    check_writable(path, overwrite)
    cols = mot_column_names(skeleton, root_positions is not None)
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
    parts = []
    if _rotvec_root(skeleton):
        root = unwrap_euler(rotmat_to_euler(m["local_rotations"][:, 0], "xyz"), "xyz")
        parts.append(torch.rad2deg(root))
    if root_positions is not None:
        parts.append(m["positions"][:, 0] * unit_scale(skeleton.config.units, "m"))
    parts.append(torch.rad2deg(m["params"][:, _dof_params(skeleton)]))
    time = torch.arange(t_len, dtype=torch.float64)[:, None] / fps
    data = torch.cat([time] + parts, dim=1).numpy()
    header = [name or Path(path).stem, "version=1", f"nRows={t_len}",
              f"nColumns={len(cols) + 1}", "inDegrees=yes", "endheader",
              "\t".join(["time"] + cols)]
    with atomic_write(path, "w", overwrite=overwrite) as fh:
        fh.write("\n".join(header) + "\n")
        np.savetxt(fh, data, fmt="%.8f", delimiter="\t")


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
