"""Whether the numba kernels can run, and which backend a call uses.

numba is optional (``pip install "kinepose_torch[fast]"``). :func:`numba_available` is the
one check every numba path makes: numba is installed and the kernel modules import (a broken
numba install keeps the torch paths); the answer is cached. Every ``backend=`` option of the
package takes one of :data:`BACKENDS` (:func:`check_backend`), and :func:`use_numba` turns
it into a decision for one call.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
from collections.abc import Iterator

from ..core.errors import OptionsError

__all__ = ["BACKENDS", "KERNEL_PARTS", "KERNEL_MODULES", "ENTRY_KERNELS", "check_backend",
           "numba_available", "kernels_enabled", "kernels_cached", "use_numba", "switched_off"]

#: The values of every ``backend=`` option: ``"auto"`` (numba where it applies, else torch),
#: ``"torch"`` (the reference implementation) or ``"numba"`` (the kernels, or an error).
BACKENDS: tuple[str, ...] = ("auto", "torch", "numba")

#: The kernel groups: ``"lm"`` (the fused LM solver) and ``"setup"`` (the analytic init, FK,
#: ``L_frame``, input normalisation and temporal energy around it).
KERNEL_PARTS: tuple[str, ...] = ("lm", "setup")

#: Every numba module of the package (what :func:`numba_available` imports).
KERNEL_MODULES: tuple[str, ...] = tuple(
    f"kinepose_torch.kernels.{m}" for m in ("jit", "rotations", "frames", "inputs",
                                            "analytic_init", "lm_frame", "lm_temporal",
                                            "lm_loop"))

#: The kernels called from Python (module, function): each compiles, with what it calls, into
#: one entry of numba's on-disk cache.
ENTRY_KERNELS: tuple[tuple[str, str], ...] = (
    ("frames", "fk_frames"), ("frames", "frame_losses"), ("frames", "temporal_energy"),
    ("frames", "keypoint_directions"), ("inputs", "normalize"), ("analytic_init", "init_frames"),
    ("lm_loop", "solve_all"))

_STATE: dict[str, bool] = {}
_OFF: set[str] = set()


def numba_available() -> bool:
    """Whether numba is installed and the kernel modules import (cached)."""
    if "numba" not in _STATE:
        ok = importlib.util.find_spec("numba") is not None
        if ok:
            try:
                for module in KERNEL_MODULES:
                    importlib.import_module(module)
            except Exception:  # a broken numba install: keep the torch paths
                ok = False
        _STATE["numba"] = ok
    return _STATE["numba"]


def kernels_cached() -> bool:
    """Whether numba's on-disk cache holds every entry kernel for this source (a fit then
    loads them in about a second; else the first fit compiles them, about a minute). True
    without numba (nothing to compile)."""
    if not numba_available():
        return True
    for module, name in ENTRY_KERNELS:
        dispatcher = getattr(importlib.import_module(f"kinepose_torch.kernels.{module}"), name)
        try:  # numba's cache index: empty when missing or stale (the source changed)
            if not dispatcher._cache._cache_file._load_index():
                return False
        except Exception:  # another numba layout: assume cached, say nothing
            continue
    return True


def kernels_enabled(part: str) -> bool:
    """Whether the kernel group ``part`` (:data:`KERNEL_PARTS`) runs: numba available and
    the group not :func:`switched_off`."""
    return part not in _OFF and numba_available()


@contextlib.contextmanager
def switched_off(*parts: str) -> Iterator[None]:
    """Within the block, the kernel groups ``parts`` report unavailable, as without numba
    (the torch paths run; for comparisons and tests)."""
    bad = [p for p in parts if p not in KERNEL_PARTS]
    if bad:
        raise OptionsError(f"parts: unknown kernel group(s) {bad}; choose from {KERNEL_PARTS}")
    added = set(parts) - _OFF
    _OFF.update(added)
    try:
        yield
    finally:
        _OFF.difference_update(added)


def check_backend(backend: object, where: str = "backend") -> str:
    """``backend`` if it is one of :data:`BACKENDS`.

    Raises:
        ValueError: any other value (naming ``where`` and listing the valid values).
    """
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise OptionsError(f"{where}: expected one of {', '.join(map(repr, BACKENDS))}, "
                         f"got {backend!r}")
    return backend


def use_numba(backend: str, applies: bool, part: str, where: str) -> bool:
    """Whether a call with ``backend`` runs the kernels of group ``part``.

    Args:
        backend: One of :data:`BACKENDS`.
        applies: whether the kernels can take this call (CPU tensors, supported problem...),
            numba aside.
        part: The kernel group (:data:`KERNEL_PARTS`).
        where: The caller's name for messages.
    Raises:
        ValueError: an unknown ``backend``, or ``"numba"`` where the kernels cannot run.
    """
    check_backend(backend, f"{where}: backend")
    if backend == "torch":
        return False
    ok = applies and kernels_enabled(part)
    if backend == "numba" and not ok:
        raise OptionsError(f"{where}: backend='numba' needs numba (pip install "
                         f"'kinepose_torch[fast]') and an input the kernels take (CPU "
                         f"tensors); use backend='auto' or 'torch'")
    return ok
