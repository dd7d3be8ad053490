"""Default fit vs the fused path: the 900-frame real clip, sequence mode, one thread.

The default (adaptive temporal weights, relative-rotation root term) runs the torch LM; the
paper's weighting with the rotation-vector root term runs the fused kernels. One run, side
by side: prints a table, writes ``experiments/results/bench_root_term.json``.

    python experiments/bench_root_term.py [--clip PATH] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

import kinepose_torch as kp

CLIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "videopose3d_h36m17.npy"
CASES = {
    "default (adaptive, relative root): torch path": {},
    "temporal='paper', root_temporal='vector': fused path": dict(temporal="paper",
                                                                  root_temporal="vector"),
    "the same, backend='torch'": dict(temporal="paper", root_temporal="vector", backend="torch"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clip", type=Path, default=CLIP)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    pts = np.load(args.clip, allow_pickle=False)
    model = kp.KinePose(kp.load_skeleton("kinepose19"))
    rows = []
    for name, kw in CASES.items():
        model.fit(pts[:30], **kw)  # warm-up (kernels, caches)
        best, res = float("inf"), None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = model.fit(pts, **kw)
            best = min(best, time.perf_counter() - t0)
        assert res is not None
        rows.append(dict(case=name, seconds=best, fps=len(pts) / best,
                         mean_frame_loss=float(res.frame_loss.mean())))
    base = rows[-1]["seconds"]
    load = os.getloadavg()[0]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {load:.2f}, {len(pts)} frames")
    print(f"{'case':56s} {'time s':>8s} {'fps':>7s} {'vs torch':>8s} {'L_frame':>8s}")
    for r in rows:
        print(f"{r['case']:56s} {r['seconds']:8.2f} {r['fps']:7.0f} {base / r['seconds']:7.2f}x "
              f"{r['mean_frame_loss']:8.4f}")
    out = Path(__file__).resolve().parent / "results" / "bench_root_term.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(dict(load=load, rows=rows), indent=2))


if __name__ == "__main__":
    main()
