"""Atomic file writes: write to a temporary file in the target folder, then rename.

A reader never sees a half-written file, an exception mid-write leaves no file behind, and an
existing output is never replaced unless the caller asks (``overwrite=True``; the CLI's
``--force``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_path", "atomic_write", "check_writable"]


def check_writable(path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Validate an output path before any work is done.

    Args:
        path: Output file.
        overwrite: Allow replacing an existing file.
    Returns:
        The path as a :class:`~pathlib.Path`.
    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is False.
        ValueError: ``path`` is a folder, or its folder does not exist or is not writable.
    """
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"output path {p} is a folder, not a file")
    if not p.parent.is_dir():
        raise ValueError(f"output folder {p.parent} does not exist (for {p})")
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    if not os.access(p.parent, os.W_OK | os.X_OK):
        raise ValueError(f"output folder {p.parent} is not writable (for {p})")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Context manager yielding a temporary path whose file appears at ``path`` on success.

    For writers that want a file name rather than a file object (matplotlib, ffmpeg). The
    temporary file is hidden, in the same folder (same file system, so the final rename is
    atomic) and keeps ``path``'s suffix (writers pick the format from it). On a clean exit it
    is renamed onto ``path``; if the block raises, it is removed and ``path`` is untouched.

    Args:
        path: Final output file.
        overwrite: Replace an existing ``path``. Without it the rename refuses to clobber a file
            even one created by someone else while we were writing.
    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is False.
        ValueError: see :func:`check_writable`.
    """
    p = check_writable(path, overwrite)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=f".tmp{p.suffix}",
                                    dir=p.parent)
    except OSError as e:  # the temporary file is ours: name the user's path, not it
        raise PermissionError(f"{p}: cannot write in {p.parent} ({e.strerror or e})") from None
    os.close(fd)
    tmp = Path(name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
    try:
        yield tmp
        if overwrite:
            try:
                os.replace(tmp, p)
            except OSError as e:
                raise PermissionError(f"{p}: cannot replace it ({e.strerror or e})") from None
        else:
            try:
                os.link(tmp, p)  # fails if p appeared meanwhile: never clobber
            except FileExistsError:
                raise FileExistsError(f"{p} exists; pass overwrite=True to replace "
                                      "it") from None
            except OSError:  # file systems without hard links
                if p.exists():
                    raise FileExistsError(f"{p} exists; pass overwrite=True to "
                                          "replace it") from None
                os.replace(tmp, p)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", overwrite: bool = False,
                 newline: str | None = None) -> Iterator[IO]:
    """Context manager yielding a file object whose content appears at ``path`` on success.

    Built on :func:`atomic_path`: the data go to a hidden temporary file in the same folder; on
    a clean exit the file is flushed, synced and renamed onto ``path``; if the block raises,
    the temporary file is removed and ``path`` is untouched.

    Args:
        path: Final output file.
        mode: ``"w"`` (text, UTF-8) or ``"wb"`` (binary).
        overwrite: Replace an existing ``path``. Without it the rename refuses to clobber a file
            even one created by someone else while we were writing.
        newline: Passed to :func:`open` in text mode.
    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is False.
        ValueError: bad ``mode``, or see :func:`check_writable`.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path, overwrite) as tmp:
        fh: IO = (open(tmp, "w", encoding="utf-8", newline=newline) if mode == "w"
                  else open(tmp, "wb"))
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
