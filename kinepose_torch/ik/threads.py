"""Scoped torch thread settings: fitting never changes process-wide state for good."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

__all__ = ["torch_threads"]


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads, restoring the caller's afterwards.

    The previous ``torch.get_num_threads()`` is restored on every path out of the block,
    exceptions included.

    Args:
        n: Threads (>= 1), or ``None`` to leave torch's setting alone.
    Raises:
        ValueError: ``n`` is not ``None`` nor a positive int.
    """
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"num_threads: expected a positive int or None, got {n!r}")
    old = torch.get_num_threads()
    if n is None or n == old:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)
