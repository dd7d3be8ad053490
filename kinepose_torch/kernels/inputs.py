"""Numba kernel of :func:`~kinepose_torch.ik.inputs.normalize_points` (centre, scale, mark
coincident frames), the same float64 arithmetic per sequence as the torch version (tested
equal, ``tests/ik/test_inputs.py``), without its ~40 tensor operations per call. Importing this
module needs ``numba`` (the ``fast`` extra).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit


@jit
def normalize(x, coincident, far_spreads, scale_exp):
    """In place on ``x (N, T, K, 3)`` float64 (NaN = missing): per sequence, subtract the
    centre (lower median of the finite coordinates per axis) where it lies more than
    ``far_spreads`` spreads from the origin, divide by a power of two where the spread
    (largest deviation from the centre) is outside ``2**+-scale_exp``, and set frames whose
    observed keypoints lie within ``coincident`` (relative) of their mean to NaN. Returns
    whether every frame of every sequence was set so."""
    n_s, t_n, k_n = x.shape[0], x.shape[1], x.shape[2]
    vals = np.empty(t_n * k_n)
    centre = np.zeros(3)
    all_flat = True
    for s in range(n_s):
        for c in range(3):  # torch.nanmedian: the lower median of the non-NaN values
            cnt = 0
            for t in range(t_n):
                for k in range(k_n):
                    v = x[s, t, k, c]
                    if not math.isnan(v):
                        vals[cnt] = v
                        cnt += 1
            if cnt == 0:
                centre[c] = 0.0
            else:
                srt = np.sort(vals[:cnt])
                centre[c] = srt[(cnt - 1) // 2]
        spread = 0.0
        for t in range(t_n):
            for k in range(k_n):
                for c in range(3):
                    d = abs(x[s, t, k, c] - centre[c])
                    if not math.isnan(d) and not math.isinf(d) and d > spread:
                        spread = d
        if not spread > 0:
            spread = 1.0
        big = max(abs(centre[0]), abs(centre[1]), abs(centre[2]))
        if not big > far_spreads * spread:
            centre[:] = 0.0
        scale = 1.0
        if spread < 2.0 ** -scale_exp or spread > 2.0 ** scale_exp:
            scale = 2.0 ** math.floor(math.log2(spread))
        rel = spread / scale
        for t in range(t_n):
            within = 0.0
            for c in range(3):
                tot, cnt = 0.0, 0
                for k in range(k_n):
                    v = (x[s, t, k, c] - centre[c]) / scale
                    x[s, t, k, c] = v
                    if not math.isnan(v):
                        tot += v
                        cnt += 1
                mean = tot / cnt if cnt else np.nan
                for k in range(k_n):
                    d = abs(x[s, t, k, c] - mean)
                    if not math.isnan(d) and d > within:
                        within = d
            if within <= coincident * rel:
                x[s, t, :, :] = np.nan
            else:
                all_flat = False
    return all_flat
