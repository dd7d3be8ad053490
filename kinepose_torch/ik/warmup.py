"""Compile the numba kernels ahead of the first real fit: :func:`warm_up`.

numba compiles each kernel on its first call, for the types of that call, and keeps the
machine code in its on-disk cache (:mod:`kinepose_torch.kernels.jit`): the first fit after an
install compiles (about a minute on a 2-core machine), every later process loads them (about
a second). ``kinepose warmup`` runs this once after ``pip install``, so that no real fit waits.
"""

from __future__ import annotations

import time

import torch

from ..core.skeleton import load_skeleton
from ..eval.synthetic import paper_sequences
from ..kernels.support import kernels_cached, numba_available
from .fitter import KinePose
from .options import FitOptions
from .stream import KinePoseStream

__all__ = ["warm_up"]


def warm_up() -> dict[str, float | bool]:
    """Run every kernel a fit uses once, on two short synthetic clips: the sequence, patch and
    frame modes (also warm-started), float32 and float64 inputs, and a stream step.

    Returns:
        ``{"numba": installed, "cached_before": the cache was already complete, "seconds":
        wall time, "cached_after": it is complete now}``.
    """
    t0 = time.perf_counter()
    before = kernels_cached()
    if numba_available():
        sk = load_skeleton("kinepose19")
        clip = paper_sequences(sk, frames=8, seed=0, dtype=torch.float32).keypoints[:2]
        model = KinePose(sk)
        for points in (clip, clip.double()):
            model.fit(points)
            model.fit(points, mode="patch")
            model.fit(points, mode="frame")
            model.fit(points, options=FitOptions(mode="frame", warm_start=True))
        stream = KinePoseStream(sk)
        for frame in clip[0, :3]:
            stream.step(frame)
    return {"numba": numba_available(), "cached_before": before,
            "seconds": time.perf_counter() - t0, "cached_after": kernels_cached()}
