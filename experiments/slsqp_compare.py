"""``lm`` and ``lbfgs`` against the ``slsqp`` reference on the same (small) sequences.

SciPy SLSQP is the paper's algorithm and runs at about 0.2 frames/s here, so the comparison
uses the first ``--frames`` frames of one bent and one extended & bent sequence per speed of
the paper protocol (seed 0). For each algorithm (1a, 1b, 2 with M=5, whole sequence) and
method it reports MPJAS against GT, the paper's objective (``FitResult.loss``) and time,
with the ratios to SLSQP. Prints a Markdown table and writes JSON.

    python experiments/slsqp_compare.py [--frames 12] [--out experiments/results]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.options import FitOptions

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import config_parser, machine_info  # noqa: E402

ALGORITHMS = {"1a": FitOptions(mode="frame"), "1b": FitOptions(mode="frame", warm_start=True),
              "2_5": FitOptions(mode="patch", patch_size=5), "seq": FitOptions(mode="sequence")}


def main(argv: list[str] | None = None) -> int:
    ap = config_parser("slsqp_compare", __doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--methods", default="lm,lbfgs,slsqp")
    ap.add_argument("--algorithms", default=",".join(ALGORITHMS))
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    sk = kp.load_skeleton(dtype=torch.float64)
    data = paper_sequences(sk, seed=0, dtype=torch.float64)
    idx = [data.indices(sp, kind)[0] for sp in "abc" for kind in ("bent", "extended")]
    data = data.subset(idx)
    pts, gt = data.keypoints[:, :args.frames], data.gt_global_rotations[:, :args.frames]
    model = kp.KinePose(sk)
    methods = args.methods.split(",")
    for method in methods:  # warm-up outside the timings (lazy imports, numba kernels' load)
        for alg in args.algorithms.split(","):
            model.fit(pts[:1, :2], method=method, options=ALGORITHMS[alg])
    rows = []
    for alg in args.algorithms.split(","):
        for method in methods:
            res = model.fit(pts, method=method, options=ALGORITHMS[alg])
            rows.append({"algorithm": alg, "method": method, "time_s": res.time_s,
                         "fps": res.fps, "E": float(mpjas(res.global_rotations, gt, skeleton=sk)),
                         "objective": float(res.loss.mean())})
            print(f"  {alg} {method}: E {rows[-1]['E']:.4e}, objective "
                  f"{rows[-1]['objective']:.4e}, {res.time_s:.1f} s", flush=True)
    ref = {r["algorithm"]: r for r in rows if r["method"] == "slsqp"}
    print(f"\n{len(idx)} sequences x {args.frames} frames (paper protocol, seed 0), float64\n")
    print("| algorithm | method | MPJAS (rad) | objective | time (s) | E / E_slsqp | "
          "objective / slsqp | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        s = ref.get(r["algorithm"])
        if s:
            r["E_ratio"] = r["E"] / max(s["E"], 1e-12)
            r["objective_ratio"] = r["objective"] / max(s["objective"], 1e-12)
            r["speedup"] = s["time_s"] / r["time_s"]
        ratio = (f"{r['E_ratio']:.2f} | {r['objective_ratio']:.2f} | {r['speedup']:.0f}x"
                 if s else "- | - | -")
        print(f"| {r['algorithm']} | {r['method']} | {r['E']:.4f} | {r['objective']:.4f} | "
              f"{r['time_s']:.2f} | {ratio} |")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "slsqp_compare.json").write_text(json.dumps(
        {"machine": machine_info(), "frames": args.frames, "sequences": idx, "rows": rows},
        indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
