"""Iterations and time to converge vs batch size: batched BFGS / L-BFGS vs torch.optim.LBFGS
(summed loss) vs scipy SLSQP (per problem), frame mode (M = 1).

Synthetic bent poses inside the ROMs, exact H36M-17 keypoints from FK, init = GT + 0.25 rad
noise (clamped). Prints a table, writes ``experiments/results/bench_lbfgs.json``.

    python experiments/bench_lbfgs.py [--batches 1 8 64 256] [--max-iter 300] [--slsqp-max 8]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from kinepose_torch import load_skeleton
from kinepose_torch.core.rotations import geodesic_angle
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.lbfgs import solve_lbfgs
from kinepose_torch.ik.solvers.slsqp import solve_slsqp
from kinepose_torch.keypoints.formats import load_keypoint_format


def make_problem(sk, b, seed=0, noise=0.25):
    g = torch.Generator().manual_seed(seed)
    dt = sk.lower.dtype
    lo, hi = sk.lower.clone(), sk.upper.clone()
    lo[:3], hi[:3] = -1.0, 1.0
    gt = lo + (hi - lo) * (0.1 + 0.8 * torch.rand(b, 1, sk.num_params, generator=g, dtype=dt))
    t = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
    kp = torch.zeros(b, 1, 17, 3, dtype=dt)
    kp[..., t[t >= 0], :] = sk(gt).positions[..., t >= 0, :]
    init = sk.clamp_params(gt + noise * torch.randn(gt.shape, generator=g, dtype=dt))
    return build_problem(sk, kp, t, init=init), gt


def mpjas(sk, a, b):
    j = torch.tensor(sk.reoriented_joints)
    return geodesic_angle(sk(a).global_rotations[..., j, :, :],
                          sk(b).global_rotations[..., j, :, :]).mean(-1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 8, 64, 256])
    ap.add_argument("--max-iter", type=int, default=300)
    ap.add_argument("--slsqp-max", type=int, default=8, help="largest B run with SLSQP")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_lbfgs.json"))
    args = ap.parse_args()
    torch.set_num_threads(2)
    sk = load_skeleton("kinepose19", dtype=torch.float64)
    methods = {
        "bfgs-dense": lambda p: solve_lbfgs(p, max_iter=args.max_iter, stats=st),
        "bfgs-dense smooth": lambda p: solve_lbfgs(p, max_iter=args.max_iter, smooth=True,
                                                   stats=st),
        "lbfgs m=10": lambda p: solve_lbfgs(p, max_iter=args.max_iter, history=10, stats=st),
        "lbfgs m=10 margin=0": lambda p: solve_lbfgs(p, max_iter=args.max_iter, history=10,
                                                     margin=0.0, stats=st),
        "torch.optim.LBFGS sum": lambda p: solve_lbfgs(
            p, max_iter=args.max_iter, optimizer="torch.optim", history=10, stats=st),
        "slsqp": lambda p: solve_slsqp(p, max_iter=args.max_iter),
    }
    rows = []
    head = (f"{'method':24s} {'B':>4s} {'time s':>8s} {'ms/prob':>8s} {'it mean':>7s} "
            f"{'it max':>6s} {'evals':>6s} {'conv':>5s} {'loss mean':>9s} {'loss med':>9s} "
            f"{'MPJAS':>7s} {'recov':>5s}")
    print(head)
    for b in args.batches:
        pr, gt = make_problem(sk, b)
        for name, fn in methods.items():
            if name == "slsqp" and b > args.slsqp_max:
                continue
            st: dict = {}
            t0 = time.perf_counter()
            out = fn(pr)
            dt = time.perf_counter() - t0
            e = mpjas(sk, out.params, gt)[:, 0]
            row = {"method": name, "B": b, "time_s": dt, "ms_per_problem": 1e3 * dt / b,
                   "iter_mean": float(out.iterations.float().mean()),
                   "iter_max": int(out.iterations.max()),
                   "evaluations": st.get("evaluations"),
                   "converged": float(out.converged.float().mean()),
                   "loss_mean": float(out.loss.mean()), "loss_median": float(out.loss.median()),
                   "mpjas_mean": float(e.mean()), "recovered": float((e < 5e-3).float().mean())}
            rows.append(row)
            ev = "-" if row["evaluations"] is None else str(row["evaluations"])
            print(f"{name:24s} {b:4d} {dt:8.2f} {row['ms_per_problem']:8.1f} "
                  f"{row['iter_mean']:7.0f} {row['iter_max']:6d} {ev:>6s} "
                  f"{row['converged']:5.2f} {row['loss_mean']:9.2e} {row['loss_median']:9.2e} "
                  f"{row['mpjas_mean']:7.4f} {row['recovered']:5.2f}", flush=True)
    out_path = Path(args.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"torch": torch.__version__, "threads": torch.get_num_threads(),
            "max_iter": args.max_iter, "dtype": "float64", "mode": "frame (M=1)",
            "data": "exact keypoints of bent GT poses, init GT + 0.25 rad noise",
            "recovered": "fraction with MPJAS_14 < 5e-3 rad"}
    out_path.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
