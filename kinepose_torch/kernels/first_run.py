"""The first-run message: say so before the numba kernels compile.

numba compiles each kernel on its first call and keeps it in its on-disk cache
(``cache=True``, :mod:`.jit`); in a fresh environment that first fit waits for the
compilation (about a minute on 2 cores) and would do so silently. :func:`announce_compile`
runs once per process, when the kernels are first checked
(:func:`~kinepose_torch.kernels.support.numba_available`): if kernels have no cache index
yet, it prints one line (through :func:`kinepose_torch.core.progress.message`, so
``--quiet`` silences it).
"""

from __future__ import annotations

import importlib
import os

from ..core.progress import message

__all__ = ["uncached_kernels", "announce_compile"]


def uncached_kernels(modules: tuple[str, ...]) -> tuple[list[str], int]:
    """``(names without a cache index, number of cached-kernel functions)`` over the numba
    dispatchers defined in ``modules``; ``([], 0)`` where numba's cache layout is not the
    one known here (then nothing is announced)."""
    missing: list[str] = []
    total = 0
    try:
        for name in modules:
            module = importlib.import_module(name)
            for attr, obj in vars(module).items():
                cache = getattr(obj, "_cache", None)
                index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
                if index is None or getattr(obj, "__module__", None) != name:
                    continue
                total += 1
                if not os.path.exists(index):
                    missing.append(f"{name.rsplit('.', 1)[-1]}.{attr}")
    except Exception:  # an unknown numba version: stay silent rather than wrong
        return [], 0
    return missing, total


def announce_compile(modules: tuple[str, ...]) -> bool:
    """Print the first-run line if kernels of ``modules`` are not cached; returns whether."""
    missing, total = uncached_kernels(modules)
    if not missing:
        return False
    message(f"kinepose: first run in this environment: compiling the numba kernels "
            f"({len(missing)} of {total} not cached yet); this takes about a minute, once "
            "(later runs load them from numba's cache)")
    return True
