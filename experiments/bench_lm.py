"""Benchmark of :func:`kinepose_torch.ik.solvers.lm.solve_lm` on synthetic H36M-17 keypoints.

Scenarios (float32 unless stated): frame-by-frame IK of 900 independent frames (B=900, M=1)
and a temporal fit of one 900-frame clip (B=1, M=900), from ground truth perturbed by up to
``--perturb`` rad per parameter. Prints one table row per scenario: wall time (best of
``--repeat``), process CPU time of that run, iterations, converged fraction, final objective
(``problem_loss``) and orientation error (geodesic angle of FK global rotations of the
reoriented joints vs ground truth, rad).

    python experiments/bench_lm.py [--threads 2] [--repeat 3] [--perturb 0.3]
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from kinepose_torch import load_skeleton
from kinepose_torch.core.rotations import geodesic_angle
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.lm import solve_lm
from kinepose_torch.keypoints.formats import load_keypoint_format


def smooth_params(sk, b: int, m: int, gen: torch.Generator, dtype) -> torch.Tensor:
    """Smooth in-ROM trajectories ``(b, m, P)``: sinusoids around the middle of each ROM."""
    lo, hi = sk.lower.to(dtype), sk.upper.to(dtype)
    lo = torch.where(torch.isfinite(lo), lo, torch.full_like(lo, -0.8))
    hi = torch.where(torch.isfinite(hi), hi, torch.full_like(hi, 0.8))
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    t = torch.arange(m, dtype=dtype)[None, :, None] / 30.0  # 30 fps
    freq = 0.2 + 0.8 * torch.rand(b, 1, sk.num_params, generator=gen, dtype=dtype)
    phase = 2 * math.pi * torch.rand(b, 1, sk.num_params, generator=gen, dtype=dtype)
    amp = 0.7 * half * torch.rand(b, 1, sk.num_params, generator=gen, dtype=dtype)
    x = mid + amp * torch.sin(2 * math.pi * freq * t + phase)
    knees_elbows = [i for i, n in enumerate(sk.param_names) if n.split(".")[0] in
                    ("KneeR", "KneeL", "ElbowL", "ElbowR")]
    x[..., knees_elbows] = torch.where(x[..., knees_elbows].abs() < 0.2,
                                       torch.sign(mid[knees_elbows]) * 0.2,
                                       x[..., knees_elbows])  # keep limbs bent
    return x


def make_problem(b: int, m: int, dtype, lam: float, perturb: float, seed: int = 0):
    sk = load_skeleton("kinepose19", dtype=dtype)
    gen = torch.Generator().manual_seed(seed)
    gt = smooth_params(sk, b, m, gen, dtype)
    targets = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
    pos = sk(gt).positions
    kp = torch.full((b, m, 17, 3), float("nan"), dtype=dtype)
    has = targets >= 0
    kp[:, :, targets[has]] = pos[:, :, has]
    init = gt + perturb * (2 * torch.rand(gt.shape, generator=gen, dtype=dtype) - 1)
    return sk, build_problem(sk, kp, targets, init=init, temporal_weight=lam), gt


def orientation_error(sk, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    idx = sk.reoriented_joints
    ga, gb = sk(a).global_rotations[..., idx, :, :], sk(b).global_rotations[..., idx, :, :]
    return geodesic_angle(ga, gb)


def run(name: str, b: int, m: int, dtype, lam: float, args, **opts) -> None:
    sk, problem, gt = make_problem(b, m, dtype, lam, args.perturb)
    solve_lm(problem, max_iter=2, **opts)  # warm-up
    best, cpu, out = float("inf"), 0.0, None
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = solve_lm(problem, **opts)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        if dt < best:
            best, cpu = dt, dc
    err = orientation_error(sk, out.params, gt)
    it = out.iterations.float()
    threads = opts.get("num_threads") or torch.get_num_threads()
    print(f"| {name} | {str(dtype)[6:]} | {threads} | {best:.3f} | {cpu:.3f} | "
          f"{it.mean():.1f} / {int(it.max())} | {out.converged.float().mean():.3f} | "
          f"{out.loss.mean():.2e} | {err.mean():.2e} | {err.mean(-1).max():.2e} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--perturb", type=float, default=0.3)
    ap.add_argument("--lam", type=float, default=0.05)
    ap.add_argument("--quick", action="store_true", help="only the two headline rows")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, torch threads {torch.get_num_threads()}, "
          f"perturbation {args.perturb} rad, lambda {args.lam}")
    print("| scenario | dtype | solver threads | wall s | cpu s | iters mean / max | converged |"
          " loss | orient err mean | worst frame err |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    run("frames B=900 M=1", 900, 1, torch.float32, 0.0, args)
    run("temporal B=1 M=900", 1, 900, torch.float32, args.lam, args)
    if args.quick:
        return
    run("frames B=900 M=1", 900, 1, torch.float32, 0.0, args, num_threads=1)
    run("temporal B=1 M=900", 1, 900, torch.float32, args.lam, args, num_threads=1)
    run("frames B=900 M=1", 900, 1, torch.float64, 0.0, args)
    run("temporal B=1 M=900", 1, 900, torch.float64, args.lam, args)
    run("temporal B=30 M=30", 30, 30, torch.float32, args.lam, args)
    run("frames B=1 M=1", 1, 1, torch.float32, 0.0, args)


if __name__ == "__main__":
    main()
