"""The numba kernels: the CPU fast path of the fit (optional, the ``fast`` extra).

Every numba function of the package lives here, compiled with one setting (:mod:`.jit`:
cached on disk, compiled on first use for the types a call needs), and is checked by one
function (:func:`numba_available`). The torch implementations elsewhere are the reference;
each kernel is tested equal to its torch counterpart.

- :mod:`.support`: availability, the ``backend="auto"|"torch"|"numba"`` values, kernel
  groups that tests switch off. Imports no numba.
- :mod:`.tables`: the chain's tables as the kernels read them, built once per skeleton.
- :mod:`.convert`: tensor <-> float64 array conversions.
- :mod:`.jit`: the compile setting.
- :mod:`.rotations`: 3 x 3 rotation primitives shared by the kernels.
- :mod:`.frames`: FK, ``L_frame``, keypoint directions and the temporal energy without
  autograd (used by :mod:`kinepose_torch.ik.fast_eval`).
- :mod:`.inputs`: input normalisation (:func:`kinepose_torch.ik.inputs.normalize_points`).
- :mod:`.analytic_init`: the analytic initialisation
  (:func:`kinepose_torch.ik.initialization.analytic_init`).
- :mod:`.lm_frame`, :mod:`.lm_temporal`, :mod:`.lm_loop`: the fused LM solver
  (:mod:`kinepose_torch.ik.solvers.lm.fused`).

Loading this package (or :mod:`.support`, :mod:`.tables`, :mod:`.convert`) does not load
numba; the kernel modules do.
"""

from __future__ import annotations

from .support import (
    BACKENDS,
    KERNEL_PARTS,
    check_backend,
    kernels_enabled,
    numba_available,
    switched_off,
    use_numba,
)

__all__ = ["BACKENDS", "KERNEL_PARTS", "check_backend", "kernels_enabled", "numba_available",
           "switched_off", "use_numba"]
