"""Whole-sequence fit time and accuracy of ``method="lbfgs"`` on one long synthetic clip.

One sequence of the paper's protocol (speed b, bent, seed 0) of ``--frames`` frames (300 by
default), fitted with ``mode="sequence"`` by each configuration of ``--configs`` (JSON
``{name: {solver option: value}}``; ``{}`` = the defaults) and by ``lm`` for reference.
Reports time, MPJAS against the ground truth (rad and degrees) and the paper's objective;
prints a Markdown table with the machine line and writes JSON.

    python experiments/bench_lbfgs_sequence.py [--frames 300] [--dtype float64]
        [--configs '{"default": {}}'] [--out experiments/results/bench_lbfgs_sequence.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json  # noqa: E402

from kinepose_torch import KinePose, load_skeleton  # noqa: E402
from kinepose_torch.eval.metrics import mpjas  # noqa: E402
from kinepose_torch.eval.synthetic import generate_sequences  # noqa: E402
from kinepose_torch.ik.options import solver_options  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--speed", default="b", choices=("a", "b", "c"))
    ap.add_argument("--dtype", default="float64", choices=("float32", "float64"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--configs", default='{"default": {}}',
                    help="JSON {name: {LBFGSOptions field: value}}")
    ap.add_argument("--no-lm", action="store_true", help="skip the lm reference row")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" /
                                         "bench_lbfgs_sequence.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    sk = load_skeleton("kinepose19", dtype=dtype)
    data = generate_sequences(load_skeleton("kinepose19", dtype=torch.float64), (args.speed,),
                              per_speed=1, frames=args.frames, extended=False, seed=0)
    pts, gt = data.keypoints.to(dtype), data.gt_global_rotations
    model = KinePose(sk)
    model.fit(pts[:, :5], method="lbfgs", mode="sequence",
              solver_options={"max_iter": 2})  # warm-up
    runs = [(name, "lbfgs", kw) for name, kw in json.loads(args.configs).items()]
    if not args.no_lm:
        runs.append(("lm (reference)", "lm", {}))
    rows = []
    for name, method, kw in runs:
        solver = solver_options(method, kw)
        t0 = time.perf_counter()
        res = model.fit(pts, method=method, mode="sequence", solver_options=solver)
        wall = time.perf_counter() - t0
        e = float(mpjas(res.global_rotations.to(torch.float64), gt, skeleton=sk))
        rows.append({"config": name, "method": method, "options": kw, "time_s": wall,
                     "fps": args.frames / wall, "E_rad": e, "E_deg": math.degrees(e),
                     "objective": float(res.loss.mean()),
                     "iterations": int(res.iterations.sum())})
        print(f"  {name}: {wall:.1f} s, E {e:.4f} rad ({math.degrees(e):.2f} deg)", flush=True)
    info = machine_info()
    print(f"\n{args.frames} frames, speed {args.speed}, {args.dtype}; {machine_line(info)}\n")
    print(md_table(["config", "method", "time (s)", "frames/s", "MPJAS (rad)", "MPJAS (deg)",
                    "objective", "iterations"],
                   [[r["config"], r["method"], f"{r['time_s']:.2f}", f"{r['fps']:.1f}",
                     f"{r['E_rad']:.4f}", f"{r['E_deg']:.2f}", f"{r['objective']:.4e}",
                     r["iterations"]] for r in rows]))
    write_json(args.out, {"machine": info, "frames": args.frames, "speed": args.speed,
                          "dtype": args.dtype, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
