"""Robustness of the default fit on hold-out motion: stuck clips, clean and noisy accuracy.

Clips from :func:`kinepose_torch.eval.holdout_motion.holdout_clips` (a generator unlike the
paper-protocol one: other sinusoid mixtures, straight-limb phases alternating with bent
phases of 20-115 deg, arms and legs), seeded; whole-sequence LM fits (float32, one thread)
per temporal weighting (``adaptive``: the default; ``paper``: the uniform term) at each
length and keypoint noise (i.i.d., RMS per coordinate).

Per row: E = MPJAS over the reoriented joints (global orientations) per clip, degrees —
mean, worst, clips above 2 and 5 deg; clips the fidelity guard reports
(``FitResult.local_minimum``, stop reason ``local_minimum``) and the clips above 2 / 5 deg it
does not report ("silent"); time.

To exercise the guard: ``--plain-start`` (the frame-wise analytic start, which got stuck in
straight limbs' twist), ``--plain-reference`` (the frame fit as the guard's reference, its
stuck frames not solved again), ``--guard-margin N`` (frames around the deviating stretches;
a value above the clip length re-solves whole clips, as before the windows).
Goals: 0 clips above 2 deg and above 5 deg, the default's clean mean <= the uniform term's.

Full run (>= 1,000 clips per length; hours on a loaded 2-core machine):

    python experiments/robust_benchmark.py --clips 1000 --frames 60,300 --noise 0

Quick run (a few minutes): ``--clips 20 --frames 60 --noise 0``; noise rows:
``--noise 0,10,20``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json, write_text  # noqa: E402

from kinepose_torch import KinePose, load_skeleton  # noqa: E402
from kinepose_torch.eval.holdout_motion import holdout_clips  # noqa: E402
from kinepose_torch.eval.metrics import mpjas  # noqa: E402
from kinepose_torch.eval.noise import keypoint_noise  # noqa: E402
from kinepose_torch.ik import fidelity, fitter, segments  # noqa: E402
from kinepose_torch.ik.initialization import analytic_init  # noqa: E402
from kinepose_torch.ik.options import FitOptions  # noqa: E402


def run_rows(clips: int, frames: list[int], noise_mm: list[float], temporal: list[str],
             seed: int, chunk: int, log, init: str = "analytic") -> list[dict]:
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    model = KinePose(load_skeleton("kinepose19", dtype=torch.float32))
    rows = []
    for t_n in frames:
        data = holdout_clips(sk64, clips, t_n, torch.Generator().manual_seed(seed))
        for mm in noise_mm:
            g = torch.Generator().manual_seed(seed + 7 + int(mm * 10))
            kp = data.keypoints + (keypoint_noise(data.keypoints, mm / 1000.0, "iid", g)
                                   if mm > 0 else 0.0)
            for tw in temporal:
                t0 = time.perf_counter()
                errs, flags = [], []
                for s in range(0, clips, chunk):
                    res = model.fit(kp[s:s + chunk].to(torch.float32),
                                    options=FitOptions(temporal=tw))
                    e = mpjas(res.global_rotations.to(torch.float64),
                              data.global_rotations[s:s + chunk], skeleton=sk64, keep_dims=1)
                    errs.append(torch.rad2deg(e))
                    flags.append(res.local_minimum if res.local_minimum is not None
                                 else torch.zeros(len(e), dtype=torch.bool))
                e, flag = torch.cat(errs), torch.cat(flags)
                flagged = int(flag.sum())
                row = {"frames": t_n, "noise_mm": mm, "temporal": tw, "clips": clips,
                       "E_mean": float(e.mean()), "E_max": float(e.max()),
                       "over_2": int((e > 2).sum()), "over_5": int((e > 5).sum()),
                       "worst_clips": [int(i) for i in e.argsort(descending=True)[:3]],
                       "local_minimum": flagged,
                       "silent_over_2": int(((e > 2) & ~flag).sum()),
                       "silent_over_5": int(((e > 5) & ~flag).sum()),
                       "time_s": time.perf_counter() - t0}
                rows.append(row)
                log(f"T={t_n:4d} {mm:4.1f} mm {tw:8s} mean {row['E_mean']:.3f} max "
                    f"{row['E_max']:.2f} >2: {row['over_2']} >5: {row['over_5']} "
                    f"flagged {flagged} silent >2: {row['silent_over_2']} >5: "
                    f"{row['silent_over_5']} ({row['time_s']:.1f} s)")
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=1000, help="clips per length")
    ap.add_argument("--frames", default="60,300")
    ap.add_argument("--noise", default="0", help="i.i.d. noise RMS per coordinate, mm")
    ap.add_argument("--temporal", default="adaptive,paper")
    ap.add_argument("--chunk", type=int, default=50, help="clips per fit call")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init", default="analytic", help="FitOptions.init (rest: a poor start, "
                    "to exercise the fidelity guard)")
    ap.add_argument("--guard-margin", type=int, default=None,
                    help="frames around deviating stretches re-solved (default "
                    "segments.MARGIN; a large value re-solves whole clips)")
    ap.add_argument("--plain-start", action="store_true",
                    help="start clips from the frame-wise analytic init (no carried twist of "
                    "straight limbs: the start that got stuck), to exercise the guard")
    ap.add_argument("--plain-reference", action="store_true",
                    help="the guard's reference without its stuck frames solved again")
    ap.add_argument("--out", default="experiments/results/")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    saved = (segments.MARGIN, fidelity.ROBUST_REFERENCE, fitter.sequence_init)
    if args.guard_margin is not None:
        segments.MARGIN = args.guard_margin
    fidelity.ROBUST_REFERENCE = not args.plain_reference
    if args.plain_start:
        fitter.sequence_init = analytic_init
    info = machine_info()
    print(machine_line(info), flush=True)
    try:
        rows = run_rows(args.clips, [int(x) for x in args.frames.split(",")],
                        [float(x) for x in args.noise.split(",")], args.temporal.split(","),
                        args.seed, args.chunk, lambda m: print(m, flush=True), args.init)
    finally:  # the knobs are module attributes: restore them for the caller
        segments.MARGIN, fidelity.ROBUST_REFERENCE, fitter.sequence_init = saved
    table = md_table(["T", "noise (mm)", "temporal", "clips", "E mean (deg)", "E max (deg)",
                      "> 2 deg", "> 5 deg", "local minimum", "silent > 2", "silent > 5",
                      "time (s)"],
                     [[r["frames"], r["noise_mm"], r["temporal"], r["clips"],
                       f"{r['E_mean']:.3f}", f"{r['E_max']:.2f}", r["over_2"], r["over_5"],
                       r["local_minimum"], r["silent_over_2"], r["silent_over_5"],
                       f"{r['time_s']:.0f}"] for r in rows])
    print(table)
    out = Path(args.out)
    result = {"machine": info, "rows": rows, "args": vars(args),
              "goal_met": all(r["over_2"] == 0 for r in rows if r["noise_mm"] == 0)}
    write_json(out / "robust_benchmark.json", result)
    write_text(out / "robust_benchmark.md", f"Machine: {machine_line(info)}\n\n{table}")
    if not math.isfinite(sum(r["E_mean"] for r in rows)):
        raise SystemExit("non-finite error")
    return result


if __name__ == "__main__":
    main()
