"""Whether a numba kernel module can run: the one check every optional numba path uses.

numba is optional (``pip install "kinepose_torch[fast]"``); a kernel module is usable when
numba is installed and the module imports (a broken numba install keeps the torch paths).
The answer is cached per module.
"""

from __future__ import annotations

import importlib
import importlib.util

__all__ = ["kernels_available"]

_CACHE: dict[str, bool] = {}


def kernels_available(module: str) -> bool:
    """Whether numba is installed and the kernel module ``module`` (absolute name, e.g.
    ``"kinepose_torch.ik.init_kernels"``) imports."""
    if module not in _CACHE:
        ok = importlib.util.find_spec("numba") is not None
        if ok:
            try:
                importlib.import_module(module)
            except Exception:  # a broken numba install: keep the torch path
                ok = False
        _CACHE[module] = ok
    return _CACHE[module]
