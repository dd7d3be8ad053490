"""Keypoints as OpenSim markers: a ``.trc`` file in OpenSim's ground frame.

With :func:`~kinepose_torch.io.osim_model.write_osim`'s ``markers`` (one marker per keypoint
target, at its joint's centre) this lets OpenSim's own ``InverseKinematicsTool`` fit the same
keypoints on the same model (``experiments/opensim_compare.py``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import torch

from ..core.motion import check_fps
from .atomic import atomic_write, check_writable
from .placement import world_rotation

__all__ = ["write_trc"]


def write_trc(path: str | os.PathLike, points, names: Sequence[str], *, fps: float,
              frame: str = "opensim", units: str = "m", time=None, start_time: float = 0.0,
              overwrite: bool = False) -> None:
    """Write marker trajectories as a ``.trc`` (OpenSim's marker format), atomically.

    Args:
        path: Output ``.trc``.
        points: ``(T, K, 3)`` marker positions in our frame (Z up, X forward), ``units``.
            NaN = a missing marker in that frame (written as empty fields).
        names: ``K`` marker names (no whitespace).
        fps: Frames per second.
        frame: ``"opensim"`` (default: turned into OpenSim's Y-up ground frame) or ``"z"``
            (written as given).
        units: Length units written in the header (``m``, ``mm``, ...).
        time: optional ``(T,)`` time stamps (s) for the ``Time`` column (e.g. the input's).
        start_time: Time of the first frame when ``time`` is not given (s).
        overwrite: Replace an existing file.
    Raises:
        ValueError: shapes or names that do not match; FileExistsError: ``path`` exists and
            ``overwrite`` is False.
    """
    fps = check_fps(fps)
    pts = np.asarray(points.detach().cpu() if torch.is_tensor(points) else points, dtype=float)
    if pts.ndim != 3 or pts.shape[-1] != 3:
        raise ValueError(f"points: expected (T, K, 3), got {pts.shape}")
    names = [str(n) for n in names]
    if len(names) != pts.shape[1] or any(not n or any(c.isspace() for c in n) for n in names):
        raise ValueError(f"names: expected {pts.shape[1]} names without whitespace, got {names}")
    if frame not in ("opensim", "z"):
        raise ValueError(f"frame must be 'opensim' or 'z', got {frame!r}")
    from .opensim import frame_times

    stamps = frame_times(pts.shape[0], fps, time, start_time)
    check_writable(path, overwrite)
    if frame == "opensim":
        pts = pts @ world_rotation("opensim").numpy().T
    t_len, k = pts.shape[:2]
    head = [f"PathFileType\t4\t(X/Y/Z)\t{os.path.basename(os.fspath(path))}",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames",
            f"{fps:g}\t{fps:g}\t{t_len}\t{k}\t{units}\t{fps:g}\t1\t{t_len}",
            "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in names).rstrip("\t"),
            "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(k)), ""]
    rows = []
    for t in range(t_len):
        vals = ["" if not np.isfinite(v) else f"{v:.6f}" for v in pts[t].reshape(-1)]
        rows.append(f"{t + 1}\t{stamps[t]:.6f}\t" + "\t".join(vals))
    with atomic_write(path, "w", overwrite=overwrite) as fh:
        fh.write("\n".join(head + rows) + "\n")
