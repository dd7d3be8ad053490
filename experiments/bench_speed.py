"""Speed of the LM fit, the fused numba path beside the torch reference in one run (ratios).

Rows (float32 input, one torch thread, best of ``--repeat`` wall times; load average stated):

* ``offline``: the default fit (``mode="sequence"``, ``method="lm"``) of the real 900-frame
  VideoPose3D clip (``../shared/data/videopose3d_h36m17.npy``; a synthetic clip if absent),
  ``backend="torch"`` vs ``backend="numba"``: wall s, frames/s, ratio, objective, link error.
* ``short``: the fixed cost per call — a 30-frame default fit, one frame in frame mode, and
  the paper's 1b loop (warm-started frames) over 30 frames.
* ``scaling``: fused, one synthetic sequence of 30 / 300 / 900 / 9,000 frames (ms per frame
  should stay flat).
* ``stream``: :class:`~kinepose_torch.KinePoseStream` per-frame latency (median, p95) per lag.

Usage::

    python experiments/bench_speed.py [--sections offline,short,scaling,stream] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json  # noqa: E402

import kinepose_torch as kp  # noqa: E402
from kinepose_torch.eval.metrics import link_direction_error  # noqa: E402
from kinepose_torch.eval.synthetic import generate_sequences  # noqa: E402
from kinepose_torch.ik.options import FitOptions, LMOptions  # noqa: E402

#: ``../shared`` of the checkout (or of a folder above it, for a git worktree)
REAL_CLIP = next((p / "shared" / "data" / "videopose3d_h36m17.npy"
                  for p in Path(__file__).resolve().parents[1:4]
                  if (p / "shared" / "data" / "videopose3d_h36m17.npy").exists()),
                 Path(__file__).resolve().parents[2] / "shared" / "data" / "videopose3d_h36m17.npy")


def _best(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _clip(frames: int) -> tuple[torch.Tensor, str]:
    if REAL_CLIP.exists():
        return torch.as_tensor(np.load(REAL_CLIP)[:frames]).float(), "real VideoPose3D clip"
    sk64 = kp.load_skeleton(dtype=torch.float64)
    data = generate_sequences(sk64, ("b",), 1, frames, extended=False,
                              generator=torch.Generator().manual_seed(0))
    return data.keypoints[0].float(), "synthetic clip (real clip absent)"


def offline(model, repeat: int, log) -> list[dict]:
    pts, what = _clip(900)
    sk = model.skeleton
    targets = sk.target_indices(list(kp.load_keypoint_format("h36m17").keypoints))
    rows, base = [], None
    for be in ("torch", "numba"):
        lm = LMOptions(backend=be)
        wall, res = _best(lambda lm=lm: model.fit(pts, solver_options=lm), repeat)
        link = float(link_direction_error(res.positions, pts, res.skeleton, targets).mean())
        row = {"what": f"{what}, sequence", "backend": be, "frames": pts.shape[0],
               "time_s": wall, "fps": pts.shape[0] / wall, "objective": float(res.loss),
               "link_error_deg": link, "iterations": int(res.iterations)}
        base = base or row
        row["speedup"] = base["time_s"] / wall
        rows.append(row)
        log(f"offline {be:5s} {wall:7.3f} s {row['fps']:8.0f} fps  x{row['speedup']:.2f}  "
            f"objective {row['objective']:.6f}  link {link:.3f} deg")
    return rows


def short(model, repeat: int, log) -> list[dict]:
    pts, _ = _clip(30)
    cases = {"30-frame sequence fit": FitOptions(),
             "1 frame, frame mode": FitOptions(mode="frame"),
             "1b loop, 30 frames": FitOptions(mode="frame", warm_start=True)}
    rows = []
    for name, kw in cases.items():
        x = pts[:1] if name.startswith("1 frame") else pts
        base = None
        for be in ("torch", "numba"):
            lm = LMOptions(backend=be)
            wall, res = _best(lambda x=x, lm=lm, kw=kw: model.fit(x, options=kw,
                                                                  solver_options=lm), repeat)
            row = {"what": name, "backend": be, "frames": x.shape[0], "time_s": wall,
                   "ms": 1e3 * wall, "objective": float(res.loss.mean())}
            base = base or row
            row["speedup"] = base["time_s"] / wall
            rows.append(row)
            log(f"short {name:24s} {be:5s} {1e3 * wall:9.2f} ms  x{row['speedup']:.2f}")
    return rows


def scaling(model, repeat: int, log) -> list[dict]:
    sk64 = kp.load_skeleton(dtype=torch.float64)
    rows = []
    for frames in (30, 300, 900, 9000):
        data = generate_sequences(sk64, ("b",), 1, frames, extended=False,
                                  generator=torch.Generator().manual_seed(0))
        pts = data.keypoints[0].float()
        wall, _ = _best(lambda pts=pts: model.fit(pts, solver_options=LMOptions(backend="numba")),
                        1 if frames > 900 else repeat)
        rows.append({"frames": frames, "time_s": wall, "fps": frames / wall,
                     "ms_per_frame": 1e3 * wall / frames})
        log(f"scaling T={frames:5d} {wall:8.3f} s {frames / wall:8.0f} fps "
            f"{1e3 * wall / frames:.3f} ms/frame")
    return rows


def stream(model, log, lags=(0, 2, 5)) -> list[dict]:
    pts, _ = _clip(300)
    rows = []
    for lag in lags:
        st = kp.KinePoseStream(model.skeleton, lag=lag)
        st.step(pts[0])  # warm-up
        st.reset()
        times = []
        for t in range(pts.shape[0]):
            t0 = time.perf_counter()
            st.step(pts[t])
            times.append(time.perf_counter() - t0)
        ms = 1e3 * np.array(times)
        rows.append({"lag": lag, "window": st.window, "median_ms": float(np.median(ms)),
                     "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max())})
        log(f"stream lag={lag} window={st.window}: median {rows[-1]['median_ms']:.2f} ms, "
            f"p95 {rows[-1]['p95_ms']:.2f} ms")
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sections", default="offline,short,scaling,stream")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    model = kp.KinePose(kp.load_skeleton())
    warm, _ = _clip(5)
    for be in ("torch", "numba"):  # compile / load the kernels outside the timings
        model.fit(warm, solver_options=LMOptions(backend=be))
        model.fit(warm[:1], mode="frame", solver_options=LMOptions(backend=be))

    def log(msg: str) -> None:
        print(msg, flush=True)

    report: dict = {"machine": machine_info(), "load_before": os.getloadavg()}
    log(f"machine: {machine_line(report['machine'])}")
    sections = args.sections.split(",")
    for name, fn in (("offline", lambda: offline(model, args.repeat, log)),
                     ("short", lambda: short(model, args.repeat, log)),
                     ("scaling", lambda: scaling(model, args.repeat, log)),
                     ("stream", lambda: stream(model, log))):
        if name in sections:
            report[name] = fn()
    report["load_after"] = os.getloadavg()
    log(f"load average before {report['load_before'][0]:.1f}, after "
        f"{report['load_after'][0]:.1f} (2 cores)")
    if "offline" in report:
        log(md_table(["what", "backend", "time s", "frames/s", "x torch", "link error deg"],
                     [[r["what"], r["backend"], f"{r['time_s']:.3f}", f"{r['fps']:.0f}",
                       f"{r['speedup']:.2f}", f"{r['link_error_deg']:.3f}"]
                      for r in report["offline"]]))
    write_json(Path(args.out) / "bench_speed.json", report)
    return report


if __name__ == "__main__":
    main()
