"""Shared helpers of the plot modules (:mod:`.plot`, :mod:`.plot3d`): input checks, lazy
matplotlib import, Agg figures, and atomic, no-clobber image writing.

matplotlib is imported only inside :func:`import_matplotlib`, so importing this module stays
light. Every writer built on :func:`check_target` and :func:`save_figure` (or
:func:`~kinepose_torch.io.atomic.atomic_path`) refuses to replace an existing file unless asked,
writes to a temporary file in the target's folder and renames it into place.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..io.atomic import atomic_path, check_writable

INSTALL_HINT = 'matplotlib is needed for plotting: pip install "kinepose_torch[plot]"'
SIDE_COLORS = {"L": "tab:blue", "R": "tab:red", "C": "0.15"}
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")

__all__ = ["INSTALL_HINT", "SIDE_COLORS", "IMAGE_SUFFIXES", "to_numpy", "check_array",
           "import_matplotlib", "new_figure", "check_target", "check_nonempty", "save_figure"]


def to_numpy(x: Any) -> np.ndarray:
    """A tensor or array-like as float64 NumPy (tensors detached, moved to the CPU)."""
    if torch.is_tensor(x):
        return x.detach().to("cpu", torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


def check_array(x: Any, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """``x`` as float64 NumPy with ``shape`` (``None`` = any size >= 1)."""
    try:
        a = to_numpy(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from None
    want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s
                                   for i, s in enumerate(shape)) or 0 in a.shape:
        raise ValueError(f"{name}: expected shape {want}, got {tuple(a.shape)}")
    return a


def import_matplotlib() -> tuple[Any, Any, Any]:
    """``(matplotlib, Figure, FigureCanvasAgg)``, imported lazily; a clear ImportError when
    matplotlib is missing."""
    try:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ImportError(INSTALL_HINT) from e
    return matplotlib, Figure, FigureCanvasAgg


def new_figure(figsize: tuple[float, float], layout: str | None = "constrained") -> Any:
    """A matplotlib ``Figure`` on an Agg canvas (no GUI backend, no global pyplot state)."""
    _, Figure, Canvas = import_matplotlib()
    fig = Figure(figsize=figsize, layout=layout)
    Canvas(fig)
    return fig


def check_target(path: str | os.PathLike, overwrite: bool, suffixes: Sequence[str]) -> Path:
    """``path`` as a Path, after checking its suffix and :func:`check_writable`."""
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"path: {str(p)!r} must end with one of {list(suffixes)}")
    return check_writable(p, overwrite)


def check_nonempty(tmp: Path, path: Path) -> None:
    """RuntimeError if the writer left ``tmp`` (the temporary file of ``path``) empty."""
    if tmp.stat().st_size == 0:
        raise RuntimeError(f"writing {str(path)!r} produced an empty file")


def save_figure(fig: Any, path: Path, dpi: int, overwrite: bool) -> Path:
    """Save ``fig`` atomically to ``path`` (format from its suffix); returns ``path``."""
    with atomic_path(path, overwrite) as tmp:
        fig.savefig(tmp, format=path.suffix[1:].lower(), dpi=dpi)
        check_nonempty(tmp, path)
    return path
