"""The one compile setting of every numba kernel of the package.

Kernels are compiled on first use for the argument types of the call (only the
specialisations a run needs) and cached on disk by numba (``cache=True``: a later process
loads them instead of compiling), without the GIL, with numpy's error model (a division by
zero gives inf/NaN, never an exception). Importing this module needs ``numba``.
"""

from __future__ import annotations

from numba import njit

__all__ = ["jit", "jit_fastmath"]

#: Exact IEEE arithmetic.
jit = njit(cache=True, nogil=True, error_model="numpy")

#: The same with reassociation and contraction, which lets the fused LM's small dot products
#: vectorise; no ``nnan``/``ninf``: its NaN tests must keep working.
jit_fastmath = njit(cache=True, nogil=True, error_model="numpy",
                    fastmath={"reassoc", "contract", "nsz", "arcp"})
