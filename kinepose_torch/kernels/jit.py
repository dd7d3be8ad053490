"""The one compile setting of every numba kernel of the package.

Kernels are compiled on first use for the argument types of the call (only the
specialisations a run needs) and cached on disk by numba (``cache=True``: a later process
loads them instead of compiling), without the GIL, with numpy's error model (a division by
zero gives inf/NaN, never an exception). Importing this module needs ``numba``.

numba checks a cached kernel against its own source file only: a kernel whose callee in
another module changed (an upgrade, an edit) would load stale machine code. So the cache of
these kernels lives in a folder named after a hash of every kernel module's source
(:func:`kernel_cache_dir`), under ``NUMBA_CACHE_DIR`` when the user set one, else beside the
kernels (``kernels/__pycache__``) or, where that is not writable, in the user's cache folder.
A changed kernel source gives a new folder, so nothing stale is ever loaded. Other numba
users in the process are not affected (the folder is set only while these kernels are
decorated).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import Any

from numba import config, njit

__all__ = ["jit", "jit_fastmath", "kernel_cache_dir", "source_hash"]

_KERNELS = Path(__file__).resolve().parent


@lru_cache(maxsize=1)
def source_hash() -> str:
    """A 16-hex-digit hash of the source of every module of ``kinepose_torch.kernels``."""
    digest = hashlib.sha256()
    for path in sorted(_KERNELS.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK)


@lru_cache(maxsize=1)
def kernel_cache_dir() -> str:
    """The folder numba caches these kernels in (see the module's docstring); created."""
    name = f"kinepose-kernels-{source_hash()}"
    user = os.environ.get("NUMBA_CACHE_DIR") or getattr(config, "CACHE_DIR", "")
    candidates = [Path(user) / name] if user else []
    candidates += [_KERNELS / "__pycache__" / name,
                   Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
                   / "kinepose_torch" / name]
    for folder in candidates:
        if _writable(folder):
            return str(folder)
    return str(candidates[-1])  # numba then falls back to its own locators


@contextmanager
def _kernel_cache() -> Iterator[None]:
    before = getattr(config, "CACHE_DIR", "")
    setattr(config, "CACHE_DIR", kernel_cache_dir())  # noqa: B010 (numba sets it dynamically)
    try:
        yield
    finally:
        setattr(config, "CACHE_DIR", before)  # noqa: B010


def _cached(**flags: Any) -> Callable[[Callable[..., Any]], Any]:
    compile_ = njit(cache=True, **flags)

    def decorate(function: Callable[..., Any]) -> Any:
        with _kernel_cache():  # numba picks the cache folder when it wraps the function
            return compile_(function)

    return decorate


#: Exact IEEE arithmetic.
jit = _cached(nogil=True, error_model="numpy")

#: The same with reassociation and contraction, which lets the fused LM's small dot products
#: vectorise; no ``nnan``/``ninf``: its NaN tests must keep working.
jit_fastmath = _cached(nogil=True, error_model="numpy",
                       fastmath={"reassoc", "contract", "nsz", "arcp"})
