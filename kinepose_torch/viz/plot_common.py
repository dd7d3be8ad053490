"""Shared helpers of the plot modules (:mod:`.plot`, :mod:`.plot3d`): input checks, lazy
matplotlib import, Agg figures, and atomic, no-clobber image writing.

matplotlib is imported only inside :func:`_mpl`, so importing this module stays light. Every
writer built on :func:`_target` and :func:`_atomic` refuses to replace an existing file unless
asked, writes to a temporary file in the target's folder and renames it into place.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..io.atomic import check_writable

_INSTALL = 'matplotlib is needed for plotting: pip install "kinepose_torch[plot]"'
_COLORS = {"L": "tab:blue", "R": "tab:red", "C": "0.15"}
_IMAGES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def _np(x: Any) -> np.ndarray:
    if torch.is_tensor(x):
        return x.detach().to("cpu", torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


def _check(x: Any, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """``x`` as float64 NumPy with ``shape`` (``None`` = any size >= 1)."""
    try:
        a = _np(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from None
    want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s
                                   for i, s in enumerate(shape)) or 0 in a.shape:
        raise ValueError(f"{name}: expected shape {want}, got {tuple(a.shape)}")
    return a


def _mpl():
    """Import matplotlib lazily; clear message when missing."""
    try:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ImportError(_INSTALL) from e
    return matplotlib, Figure, FigureCanvasAgg


def _figure(figsize: tuple[float, float], layout: str | None = "constrained"):
    _, Figure, Canvas = _mpl()
    fig = Figure(figsize=figsize, layout=layout)
    Canvas(fig)
    return fig


def _target(path: str | os.PathLike, overwrite: bool, suffixes: Sequence[str]) -> Path:
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"path: {str(p)!r} must end with one of {list(suffixes)}")
    return check_writable(p, overwrite)


@contextlib.contextmanager
def _atomic(path: Path):
    """Yield a temp path beside ``path``; rename it to ``path`` on success, delete on error."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes 0600; give the file ordinary permissions
    try:
        yield tmp
        if os.path.getsize(tmp) == 0:
            raise RuntimeError(f"writing {str(path)!r} produced an empty file")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _save(fig, path: Path, dpi: int) -> Path:
    with _atomic(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:].lower(), dpi=dpi)
    return path


def _side(name: str) -> str:
    low = name.lower()
    for s, word in (("L", "left"), ("R", "right")):
        if (name.endswith(s) or low.startswith(word) or low.endswith("_" + s.lower())
                or (len(name) > 1 and name[0] == s and name[1].isupper())):
            return s
    return "C"
