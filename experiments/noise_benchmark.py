"""Noise robustness: the paper's protocol with i.i.d. and lifter-like keypoint noise.

The 24 sequences of :func:`kinepose_torch.eval.synthetic.paper_sequences` (3 speeds x {bent,
extended & bent} x 4, 30 frames, seed 0) get keypoint noise from
:func:`kinepose_torch.eval.noise.keypoint_noise` (``iid``: white; ``lifter``: per-joint bias +
drift + jitter, same RMS per coordinate) at 0 / 5 / 10 / 20 / 40 mm (the chain is 1.7 m
tall), drawn from a seeded generator, and are fitted with the whole-sequence LM fit (the
default of ``KinePose.fit``) under each temporal weighting:

* ``adaptive`` — the default: per-frame, per-angle weights from the data-only variance,
  noise-free motion scale (clip-wide, and per step and joint where the keypoints move
  beyond their noise band), noise-aware robust floors
  (:mod:`kinepose_torch.ik.temporal_weights`);
* ``paper`` — the paper's uniform Eq. 8/10 term with lambda divided by the clip's median
  link-direction step (what ``fit`` did before).

E = MPJAS over the 14 reoriented joints (global orientations), degrees, mean per speed.
Targets (speed b, i.i.d.): E <= 2.5 deg at 10 mm, <= 4 deg at 20 mm, clean <= 0.5 deg.

    python experiments/noise_benchmark.py [--noise 0,5,10,20,40] [--kinds iid,lifter]
                                          [--temporal adaptive,paper] [--out experiments/results]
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
from kinepose_torch.eval.metrics import mpjas  # noqa: E402
from kinepose_torch.eval.noise import keypoint_noise  # noqa: E402
from kinepose_torch.eval.synthetic import paper_sequences  # noqa: E402
from kinepose_torch.ik.options import FitOptions  # noqa: E402

TARGETS = {0.0: 0.5, 10.0: 2.5, 20.0: 4.0}  # mm -> deg, speed b, i.i.d.
SPEEDS = ("a", "b", "c")


def run(noise_mm: list[float], kinds: list[str], temporal: list[str], seed: int,
        per_group: int, log) -> list[dict]:
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    model = KinePose(load_skeleton("kinepose19", dtype=torch.float32))
    data = paper_sequences(sk64, torch.Generator().manual_seed(seed))
    keep = [i for sp in SPEEDS for kd in ("bent", "extended")
            for i in data.indices(sp, kd)[:per_group]]
    data = data.subset(keep)
    rows = []
    for kind in kinds:
        for mm in noise_mm:
            g = torch.Generator().manual_seed(seed + 1000 + int(mm * 10))
            noisy = data.keypoints + keypoint_noise(data.keypoints, mm / 1000.0, kind, g)
            for tw in temporal:
                row = {"kind": kind, "noise_mm": mm, "temporal": tw}
                t0 = time.perf_counter()
                for sp in SPEEDS:
                    idx = data.indices(sp)
                    res = model.fit(noisy[idx].to(torch.float32),
                                    options=FitOptions(temporal=tw))
                    e = mpjas(res.global_rotations.to(torch.float64),
                              data.gt_global_rotations[idx], skeleton=sk64, keep_dims=1)
                    row[f"E_{sp}"] = math.degrees(float(e.mean()))
                row["time_s"] = time.perf_counter() - t0
                rows.append(row)
                log(f"{kind:6s} {mm:5.1f} mm {tw:8s} " + "  ".join(
                    f"{sp}: {row[f'E_{sp}']:.2f}" for sp in SPEEDS) + f"  ({row['time_s']:.1f} s)")
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--noise", default="0,5,10,20,40", help="noise RMS per coordinate, mm")
    ap.add_argument("--kinds", default="iid,lifter")
    ap.add_argument("--temporal", default="adaptive,paper")
    ap.add_argument("--per-group", type=int, default=4, help="sequences per speed and kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="experiments/results/")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    info = machine_info()
    print(machine_line(info), flush=True)
    rows = run([float(x) for x in args.noise.split(",")], args.kinds.split(","),
               args.temporal.split(","), args.seed, args.per_group,
               lambda m: print(m, flush=True))
    table = md_table(["noise", "mm", "temporal", "E a (deg)", "E b (deg)", "E c (deg)",
                      "time (s)"],
                     [[r["kind"], r["noise_mm"], r["temporal"], f"{r['E_a']:.2f}",
                       f"{r['E_b']:.2f}", f"{r['E_c']:.2f}", f"{r['time_s']:.1f}"]
                      for r in rows])
    checks = []
    for mm, target in TARGETS.items():
        for r in rows:
            if r["kind"] == "iid" and r["noise_mm"] == mm and r["temporal"] == "adaptive":
                checks.append({"noise_mm": mm, "target_deg": target, "E_b": r["E_b"],
                               "met": r["E_b"] <= target})
    print(table)
    for c in checks:
        print(f"target speed b, {c['noise_mm']} mm: E {c['E_b']:.2f} <= {c['target_deg']} deg: "
              f"{'met' if c['met'] else 'NOT met'}")
    out = Path(args.out)
    result = {"machine": info, "rows": rows, "targets": checks, "args": vars(args)}
    write_json(out / "noise_benchmark.json", result)
    write_text(out / "noise_benchmark.md", f"Machine: {machine_line(info)}\n\n{table}")
    return result


if __name__ == "__main__":
    main()
