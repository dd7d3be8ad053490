"""Streaming accuracy and latency: :class:`~kinepose_torch.KinePoseStream` against the offline fit.

Clean clips from :func:`kinepose_torch.eval.holdout_motion.holdout_clips` (straight-limb
phases alternating with bent phases, arms and legs; seeded), float32 chain, one torch
thread. Rows:

* ``offline``: the default whole-sequence fit (``FitOptions()``);
* ``offline paper``: the same with the uniform temporal term (``temporal="paper"``);
* ``frame``: every frame alone (``mode="frame"``);
* ``1b``: the paper's warm-started frame loop (``mode="frame", warm_start=True``);
* ``stream lag L``: :class:`~kinepose_torch.KinePoseStream` stepped frame by frame (and its
  ``flush`` at the end), for each lag, default options;
* ``stream held lag L``: the same with the frozen past held instead of extrapolated, one
  lambda at any noise level and the former window ``max(4, lag + 2)`` (:func:`held`: the
  stream's settings before the twist carrying), interleaved clip by clip with the default
  so that their latencies compare under the same load.

Per row: E = MPJAS over the reoriented joints (global orientations), degrees, mean over the
clips, the worst clip, and E over the frames in which some elbow or knee is straight
(``E straight``: where a limb's twist is not given by the keypoints); for the stream rows
the per-step latency (median, p95, max over all steps of all clips, ms; wall clock, and
the CPU time of the stepping thread, which a loaded machine inflates less: one torch
thread, single-threaded kernels) and the ratio of E to the offline default's. Goals: lag 0
within 3x the offline fit, lag 5 within 1.5x, p95 <= 5 ms per frame.

    python experiments/stream_benchmark.py [--clips 6] [--frames 300] [--lags 0,2,5]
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

from kinepose_torch import KinePose, KinePoseStream, load_skeleton  # noqa: E402
from kinepose_torch.eval.holdout_motion import holdout_clips  # noqa: E402
from kinepose_torch.eval.metrics import mpjas  # noqa: E402
from kinepose_torch.eval.noise import keypoint_noise  # noqa: E402
from kinepose_torch.ik.options import FitOptions, StreamOptions  # noqa: E402

OFFLINE = {"offline": FitOptions(), "offline paper": FitOptions(temporal="paper"),
           "frame": FitOptions(mode="frame"), "1b": FitOptions(mode="frame", warm_start=True)}


def _errors(glob: torch.Tensor, data, sk64) -> dict[str, torch.Tensor]:
    """Per-clip E, E over straight frames and E after the warm-up, degrees, of
    ``glob (N, T, J, 3, 3)``."""
    e = mpjas(glob.to(torch.float64), data.global_rotations, skeleton=sk64, keep_dims=2)

    def masked(mask: torch.Tensor) -> torch.Tensor:
        return torch.stack([e[c][mask[c]].mean() if bool(mask[c].any())
                            else e.new_tensor(float("nan")) for c in range(e.shape[0])])

    warm = warmed_up(data.straight)
    return {"E": torch.rad2deg(e.mean(1)), "E_straight": torch.rad2deg(masked(
        data.straight.any(-1))), "E_warm": torch.rad2deg(masked(warm))}


def warmed_up(straight: torch.Tensor) -> torch.Tensor:
    """``(N, T)`` bool: frames after every hinge of ``straight (N, T, H)`` has been bent once
    (before that a straight limb's twist is not in the data seen so far: no causal fit
    can know it)."""
    bent_once = (~straight).to(torch.int64).cummax(1).values.bool()  # (N, T, H)
    return bent_once.all(-1)


def stream_clip(sk, pts: torch.Tensor, options: StreamOptions) -> tuple[torch.Tensor, list]:
    """Step one clip ``(T, 17, 3)`` through a fresh stream; its rotations and the (wall, CPU
    of this thread) seconds of each step."""
    st = KinePoseStream(sk, options)
    st.step(pts[0])  # warm-up (first-call costs), then a fresh start
    st.reset()
    outs, times = [], []
    for t in range(pts.shape[0]):
        t0, c0 = time.perf_counter(), time.thread_time()
        o = st.step(pts[t])
        times.append((time.perf_counter() - t0, time.thread_time() - c0))
        if o is not None:
            outs.append(o)
    outs += st.flush()
    return torch.stack([o.global_rotations for o in outs]), times


def _summary(err: dict[str, torch.Tensor]) -> dict:
    e = err["E"]
    return {"E_mean": float(e.mean()), "E_max": float(e.max()),
            "E_straight": float(err["E_straight"].nanmean()),
            "E_warm": float(err["E_warm"].nanmean()), "per_clip": e.tolist()}


def _line(r: dict) -> str:
    s = (f"{r['row']:18s} E {r['E_mean']:.3f} deg (max {r['E_max']:.2f}, straight "
         f"{r['E_straight']:.3f}, after warm-up {r['E_warm']:.3f})")
    if "median_ms" in r:
        s += (f" median {r['median_ms']:.2f} ms p95 {r['p95_ms']:.2f} ms (CPU "
              f"{r['cpu_median_ms']:.2f} / {r['cpu_p95_ms']:.2f})")
    if "ratio" in r:
        s += f" ratio {r['ratio']:.2f} ({r['ratio_warm']:.2f} after warm-up)"
    return s


def run_rows(clips: int, frames: int, lags: list[int], seed: int, streams: dict, log,
             offline: bool = True, noise_mm: float = 0.0) -> list[dict]:
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    sk = load_skeleton("kinepose19", dtype=torch.float32)
    model = KinePose(sk)
    data = holdout_clips(sk64, clips, frames, torch.Generator().manual_seed(seed))
    pts = data.keypoints
    if noise_mm > 0:
        pts = pts + keypoint_noise(pts, noise_mm / 1000.0, "iid",
                                   torch.Generator().manual_seed(seed + 1))
    pts = pts.to(torch.float32)
    rows: list[dict] = []
    ref = None
    for name, opts in (OFFLINE.items() if offline else ()):
        t0 = time.perf_counter()
        res = model.fit(pts, options=opts)
        rows.append({"row": name, **_summary(_errors(res.global_rotations, data, sk64)),
                     "time_s": time.perf_counter() - t0})
        ref = rows[0]
        log(_line(rows[-1]))
    # the stream variants interleaved clip by clip, so that a change of the machine's load
    # falls on all of them alike
    runs = [(f"{sname} lag {lag}", lag, make(lag)) for sname, make in streams.items()
            for lag in lags]
    glob: dict[str, list] = {name: [] for name, _, _ in runs}
    times: dict[str, list] = {name: [] for name, _, _ in runs}
    for c in range(clips):
        for name, _, opts in runs:
            g, ts = stream_clip(sk, pts[c], opts)
            glob[name].append(g)
            times[name] += ts
    for name, lag, opts in runs:
        ms, cpu = (1e3 * np.asarray(times[name])).T
        row = {"row": name, "lag": lag, **_summary(_errors(torch.stack(glob[name]), data, sk64)),
               "median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
               "max_ms": float(ms.max()), "cpu_median_ms": float(np.median(cpu)),
               "cpu_p95_ms": float(np.percentile(cpu, 95)), "options": repr(opts)}
        if ref is not None:
            row["ratio"] = row["E_mean"] / ref["E_mean"]
            row["ratio_warm"] = row["E_warm"] / ref["E_warm"]
        rows.append(row)
        log(_line(row))
    return rows


def held(lag: int) -> StreamOptions:
    """The stream as before the twist carrying: one lambda at any noise, the frozen past held
    (no extrapolation, no polished re-start), a window of ``max(4, lag + 2)``."""
    return StreamOptions(lag=lag, window=max(4, lag + 2), clean_temporal_weight=None,
                         noise_level=None, extrapolate=0.0)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=6)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--lags", default="0,2,5")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=0.0, help="i.i.d. keypoint noise, mm RMS")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"
                                         / "stream_benchmark.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    info = machine_info()
    print(machine_line(info))
    lags = [int(x) for x in args.lags.split(",")]
    streams = {"stream": lambda lag: StreamOptions(lag=lag), "stream held": held}
    rows = run_rows(args.clips, args.frames, lags, args.seed, streams, print,
                    noise_mm=args.noise)
    cols = ["row", "E_mean", "E_max", "E_straight", "E_warm", "ratio", "ratio_warm",
            "median_ms", "p95_ms", "cpu_median_ms", "cpu_p95_ms"]
    fmt = {"E_mean": 3, "E_max": 2, "E_straight": 3, "E_warm": 3, "ratio": 2, "ratio_warm": 2,
           "median_ms": 2, "p95_ms": 2, "cpu_median_ms": 2, "cpu_p95_ms": 2}
    print(md_table(cols, [[r["row"]] + [f"{r[k]:.{fmt[k]}f}" if k in r else "" for k in cols[1:]]
                          for r in rows]))
    out = {"machine": info, "args": vars(args), "rows": rows}
    write_json(args.out, out)
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
