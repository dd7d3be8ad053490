"""The fixed cost per call (issue 9, targets 2 and 4): short fits and streaming latency.

Rows (real VideoPose3D clip ``../shared/data/videopose3d_h36m17.npy``, a synthetic clip if
absent; float32 input, one torch thread, ``backend="auto"``; best of ``--repeat`` after a
warm-up; load average stated):

CPU time (``time.process_time``, the process's own) is given beside the wall time: on a
shared, loaded machine it is the closer estimate of a quiet machine's wall time.

* ``short``: a 30-frame default fit (``mode="sequence"``), the same with
  ``root_temporal="vector"`` (the fused LM path while the fused kernels lack the relative
  root term), and one frame in frame mode.
* ``stages``: where the time of those calls goes, from a cProfile run (``--profile-calls``
  calls; cumulative ms per call, inflated by the profiler): input checks and format mapping,
  problem build, analytic init, adaptive temporal weights, LM solve, the rest (result
  assembly: FK of the answer, losses, tallies).
* ``ops``: tensor operations dispatched per call (``torch.profiler`` ``aten::`` events,
  nested included) of the three fits and of one stream step: the fixed cost in a unit the
  machine's load does not change.
* ``stream``: :class:`~kinepose_torch.KinePoseStream` per-frame latency (median, p95, max
  over ``--frames`` frames after one warm-up step) per lag, default and
  ``root_temporal="vector"`` (where the stream has that option).

Run it against another tree with ``PYTHONPATH=<tree> python experiments/bench_overhead.py``
(the script only uses public names and the fit's internal stage names), e.g. the commit
before the change, back to back on the same machine.

Usage::

    python experiments/bench_overhead.py [--sections short,stages,ops,stream] [--repeat 5]
        [--frames 300] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json  # noqa: E402

import kinepose_torch as kp  # noqa: E402
from kinepose_torch.eval.synthetic import generate_sequences  # noqa: E402
from kinepose_torch.ik.options import FitOptions, StreamOptions  # noqa: E402

#: ``../shared`` of the checkout (or of a folder above it, for a git worktree)
REAL_CLIP = next((p / "shared" / "data" / "videopose3d_h36m17.npy"
                  for p in Path(__file__).resolve().parents[1:4]
                  if (p / "shared" / "data" / "videopose3d_h36m17.npy").exists()),
                 Path(__file__).resolve().parents[2] / "shared" / "data" / "videopose3d_h36m17.npy")

#: stage -> (file suffix, function name) of the fit pipeline (cumulative time per call)
STAGES = {"checks + format mapping": [("ik/inputs.py", "checked_input"),
                                      ("ik/inputs.py", "canonical_keypoints"),
                                      ("ik/inputs.py", "finish_points")],
          "problem build": [("ik/problem.py", "build_problem")],
          "analytic init": [("ik/initialization.py", "analytic_init")],
          "adaptive temporal weights": [("ik/temporal_weights.py", "temporal_angle_weights")],
          "LM solve": [("solvers/lm/solve.py", "solve_lm")]}
TOTAL = ("ik/fitter.py", "_fit")


def _clip(frames: int) -> tuple[torch.Tensor, str]:
    if REAL_CLIP.exists():
        return torch.as_tensor(np.load(REAL_CLIP)[:frames]).float(), "real VideoPose3D clip"
    sk64 = kp.load_skeleton(dtype=torch.float64)
    data = generate_sequences(sk64, ("b",), 1, frames, extended=False,
                              generator=torch.Generator().manual_seed(0))
    return data.keypoints[0].float(), "synthetic clip (real clip absent)"


def _cases(pts: torch.Tensor) -> dict:
    return {"30-frame default fit": (pts[:30], FitOptions()),
            "30-frame fit, root_temporal='vector'": (pts[:30], FitOptions(root_temporal="vector")),
            "1 frame, frame mode": (pts[:1], FitOptions(mode="frame"))}


def short(model, pts, repeat: int, log) -> list[dict]:
    rows = []
    for name, (x, kw) in _cases(pts).items():
        model.fit(x, options=kw)  # warm-up
        best = best_cpu = float("inf")
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            res = model.fit(x, options=kw)
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        rows.append({"what": name, "frames": x.shape[0], "ms": 1e3 * best,
                     "cpu_ms": 1e3 * best_cpu, "objective": float(res.loss.mean())})
        log(f"short {name:38s} {1e3 * best:9.2f} ms (CPU {1e3 * best_cpu:8.2f} ms)  "
            f"objective {rows[-1]['objective']:.6f}")
    return rows


def stages(model, pts, calls: int, log) -> list[dict]:
    rows = []
    for name, (x, kw) in _cases(pts).items():
        model.fit(x, options=kw)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(calls):
            model.fit(x, options=kw)
        prof.disable()
        stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]

        def cum(file: str, func: str, stats: dict = stats) -> float:
            return sum(v[3] for (f, _, fn), v in stats.items()
                       if fn == func and f.replace("\\", "/").endswith(file))

        total = cum(*TOTAL)
        row = {"what": name, "total_ms": 1e3 * total / calls}
        known = 0.0
        for stage, funcs in STAGES.items():
            t = sum(cum(*f) for f in funcs)
            known += t
            row[stage] = 1e3 * t / calls
        row["rest (result assembly)"] = 1e3 * (total - known) / calls
        rows.append(row)
        log(f"stages {name}: " + ", ".join(f"{k} {v:.2f}" for k, v in row.items()
                                            if k != "what") + " (ms/call, profiled)")
    return rows


def ops(model, pts, log) -> list[dict]:
    """Tensor operations dispatched per call (``aten::`` events of ``torch.profiler``, nested
    ones included): a measure of the fixed cost that the machine's load does not change."""
    from torch.profiler import ProfilerActivity, profile

    st = kp.KinePoseStream(model.skeleton)
    for t in range(10):
        st.step(pts[t])
    cases = {name: (lambda x=x, kw=kw: model.fit(x, options=kw))
             for name, (x, kw) in _cases(pts).items()}
    cases["stream step (lag 0)"] = lambda: st.step(pts[12])
    rows = []
    for name, fn in cases.items():
        fn()
        with profile(activities=[ProfilerActivity.CPU], record_shapes=False) as prof:
            fn()
        n = sum(1 for e in prof.events() if e.name.startswith("aten::"))
        rows.append({"what": name, "aten_ops": n})
        log(f"ops {name:38s} {n:7d} aten ops per call")
    return rows


def stream(skeleton, pts, frames: int, log) -> list[dict]:
    rows = []
    for root in ("relative", "vector"):
        for lag in (0, 2, 5):
            st = kp.KinePoseStream(skeleton, StreamOptions(lag=lag, root_temporal=root))
            st.step(pts[0])  # warm-up
            st.reset()
            times, cpu = [], []
            for t in range(min(frames, pts.shape[0])):
                t0, c0 = time.perf_counter(), time.process_time()
                st.step(pts[t])
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            ms, cms = 1e3 * np.array(times), 1e3 * np.array(cpu)
            rows.append({"root_temporal": root, "lag": lag, "window": st.window,
                         "median_ms": float(np.median(ms)),
                         "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max()),
                         "cpu_median_ms": float(np.median(cms)),
                         "cpu_p95_ms": float(np.percentile(cms, 95))})
            r = rows[-1]
            log(f"stream {root:8s} lag={lag} window={st.window}: median {r['median_ms']:.2f} "
                f"ms, p95 {r['p95_ms']:.2f} ms, max {r['max_ms']:.2f} ms (CPU median "
                f"{r['cpu_median_ms']:.2f}, p95 {r['cpu_p95_ms']:.2f} ms)")
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sections", default="short,stages,ops,stream")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--profile-calls", type=int, default=10)
    ap.add_argument("--frames", type=int, default=300, help="stream frames")
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    model = kp.KinePose(kp.load_skeleton())
    pts, what = _clip(max(args.frames, 30))

    def log(msg: str) -> None:
        print(msg, flush=True)

    report: dict = {"machine": machine_info(), "clip": what, "tree": kp.__file__,
                    "load_before": os.getloadavg()}
    log(f"machine: {machine_line(report['machine'])}; {what}; package {kp.__file__}")
    sections = args.sections.split(",")
    if "short" in sections:
        report["short"] = short(model, pts, args.repeat, log)
    if "stages" in sections:
        report["stages"] = stages(model, pts, args.profile_calls, log)
    if "ops" in sections:
        report["ops"] = ops(model, pts, log)
    if "stream" in sections:
        report["stream"] = stream(model.skeleton, pts, args.frames, log)
    report["load_after"] = os.getloadavg()
    log(f"load average before {report['load_before'][0]:.1f}, after "
        f"{report['load_after'][0]:.1f} ({os.cpu_count()} cores)")
    if "short" in report:
        log(md_table(["what", "frames", "ms", "CPU ms"],
                     [[r["what"], r["frames"], f"{r['ms']:.2f}", f"{r['cpu_ms']:.2f}"]
                      for r in report["short"]]))
    if "stream" in report:
        log(md_table(["root_temporal", "lag", "window", "median ms", "p95 ms", "max ms",
                      "CPU median ms", "CPU p95 ms"],
                     [[r["root_temporal"], r["lag"], r["window"], f"{r['median_ms']:.2f}",
                       f"{r['p95_ms']:.2f}", f"{r['max_ms']:.2f}", f"{r['cpu_median_ms']:.2f}",
                       f"{r['cpu_p95_ms']:.2f}"] for r in report["stream"]]))
    write_json(Path(args.out) / "bench_overhead.json", report)
    return report


if __name__ == "__main__":
    main()
