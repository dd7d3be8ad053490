"""Progress on long work: tqdm bars and one-line messages, silenced by one quiet switch.

Bars go to stderr and show where stderr is a terminal (tqdm's own rule: logs of unattended
runs get no bar characters); :func:`message` lines always show unless quiet. Quiet is set by
``kinepose ... --quiet`` (:func:`set_quiet`), the :func:`quiet` context, or the environment
variable ``KINEPOSE_QUIET=1``.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterable, Iterator
from typing import Any

__all__ = ["progress", "message", "set_quiet", "is_quiet", "quiet"]

_STATE = {"quiet": False}


def set_quiet(flag: bool = True) -> None:
    """Silence (or restore) every bar and message of the package in this process."""
    _STATE["quiet"] = bool(flag)


def is_quiet() -> bool:
    """Whether bars and messages are silenced (:func:`set_quiet` or ``KINEPOSE_QUIET=1``)."""
    return _STATE["quiet"] or os.environ.get("KINEPOSE_QUIET", "") not in ("", "0")


@contextlib.contextmanager
def quiet(flag: bool = True) -> Iterator[None]:
    """Within the block, bars and messages are silenced (``flag=True``)."""
    before = _STATE["quiet"]
    _STATE["quiet"] = bool(flag) or before
    try:
        yield
    finally:
        _STATE["quiet"] = before


def progress(iterable: Iterable[Any] | None = None, *, total: int | None = None,
             desc: str | None = None, unit: str = "it", leave: bool = False,
             enabled: bool | None = None) -> Any:
    """A tqdm bar over ``iterable`` (or a manual one with ``total``; call ``update``).

    Args:
        enabled: ``True`` shows the bar even where stderr is no terminal, ``False`` never;
            ``None`` (default): on a terminal. Quiet always wins.
    """
    from tqdm.auto import tqdm

    disable: bool | None = None if enabled is None else not enabled
    if is_quiet():
        disable = True
    return tqdm(iterable, total=total, desc=desc, unit=unit, leave=leave, disable=disable,
                file=sys.stderr, dynamic_ncols=True)


def message(text: str) -> None:
    """One line on stderr (``kinepose: ...`` style), unless quiet."""
    if not is_quiet():
        print(text, file=sys.stderr, flush=True)
