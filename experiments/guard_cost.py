"""What the fidelity guard costs on the real 900-frame VideoPose3D clip, side by side.

The default fit (whole-sequence LM, numba kernels, float32, one thread) of
``../shared/data/videopose3d_h36m17.npy`` three ways in one run, best of ``--repeat``:

* ``no guard``: the fit without the fidelity guard (the comparison with the frame fit
  skipped);
* ``whole clip``: the guard re-solving a deviating clip whole (``segments.MARGIN`` above
  the clip length), with the plain frame fit as its reference;
* ``windows`` (the default): only windows around the deviating stretches, and the robust
  reference (:func:`kinepose_torch.ik.fidelity.robust_reference`).

Per row: time, frames/s, the guard's share of it, link-direction error (deg), mean and
largest excess over the frame fit (deg), frames above 3 deg, ``local_minimum``.

    python experiments/guard_cost.py [--repeat 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json  # noqa: E402

import kinepose_torch as kp  # noqa: E402
from kinepose_torch.eval.metrics import link_direction_error  # noqa: E402
from kinepose_torch.ik import fidelity, fitter, segments  # noqa: E402

CLIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "videopose3d_h36m17.npy"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--clip", default=str(CLIP))
    ap.add_argument("--out", default="experiments/results/")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    if not Path(args.clip).exists():
        raise SystemExit(f"{args.clip}: not found (the shared real clip)")
    pts = torch.as_tensor(np.load(args.clip)).float()
    model = kp.KinePose(kp.load_skeleton())
    targets = model.skeleton.target_indices(list(kp.load_keypoint_format("h36m17").keypoints))
    real_guard, margin = fitter.guard_sequence_fit, segments.MARGIN
    spent: dict[str, float] = {}

    def timed_guard(*a, **k):
        t0 = time.perf_counter()
        out = real_guard(*a, **k)
        spent["guard"] = time.perf_counter() - t0
        return out

    def no_guard(problem, params, frame_fit, restarts, solve, **k):
        z = torch.zeros(params.shape[0], dtype=torch.bool, device=params.device)
        return fidelity.GuardOutcome(params, fidelity.frame_losses(problem, params), z, z,
                                     torch.zeros(params.shape[0], dtype=torch.long))

    variants = {"no guard": (no_guard, margin, False),
                "whole clip": (timed_guard, 10 ** 9, False),
                "windows": (timed_guard, margin, True)}
    info = machine_info()
    print(machine_line(info), flush=True)
    model.fit(pts[:60])  # compile / warm
    rows = []
    try:
        for name, (guard, m, robust) in variants.items():
            fitter.guard_sequence_fit, segments.MARGIN = guard, m
            fidelity.ROBUST_REFERENCE = robust
            best, res, g = float("inf"), None, 0.0
            for _ in range(args.repeat):
                spent.clear()
                t0 = time.perf_counter()
                res = model.fit(pts)
                wall = time.perf_counter() - t0
                if wall < best:
                    best, g = wall, spent.get("guard", 0.0)
            assert res is not None
            link = float(link_direction_error(res.positions, pts, res.skeleton, targets).mean())
            ex = torch.rad2deg(res.frame_fit_excess) if name != "no guard" else None
            row = {"variant": name, "time_s": best, "fps": pts.shape[0] / best,
                   "guard_s": g, "link_error_deg": link,
                   "excess_mean_deg": None if ex is None else float(ex.mean()),
                   "excess_max_deg": None if ex is None else float(ex.max()),
                   "frames_over_3deg": None if ex is None else int((ex > 3).sum()),
                   "local_minimum": bool(res.local_minimum) if name != "no guard" else None}
            rows.append(row)
            print(row, flush=True)
    finally:
        fitter.guard_sequence_fit, segments.MARGIN = real_guard, margin
        fidelity.ROBUST_REFERENCE = True
    info_after = machine_info()

    def f(x, fmt):
        return "—" if x is None else format(x, fmt)

    print(md_table(["variant", "time (s)", "frames/s", "guard (s)", "link error (deg)",
                    "excess mean / max (deg)", "frames > 3 deg", "local_minimum"],
                   [[r["variant"], f"{r['time_s']:.2f}", f"{r['fps']:.0f}",
                     f"{r['guard_s']:.2f}", f"{r['link_error_deg']:.3f}",
                     f"{f(r['excess_mean_deg'], '.3f')} / {f(r['excess_max_deg'], '.2f')}",
                     f(r["frames_over_3deg"], "d"), f(r["local_minimum"], "")]
                    for r in rows]))
    print(f"load average after: {info_after.get('load_average', '?')}")
    out = {"machine": info, "machine_after": info_after, "rows": rows, "args": vars(args)}
    write_json(Path(args.out) / "guard_cost.json", out)
    return out


if __name__ == "__main__":
    main()
