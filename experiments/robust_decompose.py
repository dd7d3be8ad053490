"""Why a hold-out clip ends far from the truth: a stuck solver or the objective itself.

For each clip of :func:`kinepose_torch.eval.holdout_motion.holdout_clips` the default fit is
run, the whole-sequence problem of its main solve is captured (the same objective: data
term, temporal weights and lambda), and that problem is solved again from the ground-truth
pose. Per clip with E > 2 deg:

* ``stuck``: the truth-started solve ends with a clearly lower objective (by more than
  ``--margin`` relative) and closer to the truth: the fit's own answer is a local minimum
  (a solver / start problem);
* ``objective``: the truth-started solve drifts to about the same error (or the objective
  prefers the wrong pose): the error is what the objective allows (a twist no keypoint sees).

Prints the shares and a per-clip table; writes JSON.

    python experiments/robust_decompose.py --clips 40 --frames 60
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json  # noqa: E402

import kinepose_torch.ik.fitter as fitter_mod  # noqa: E402
from kinepose_torch import KinePose, load_skeleton  # noqa: E402
from kinepose_torch.eval.holdout_motion import holdout_clips  # noqa: E402
from kinepose_torch.eval.metrics import mpjas  # noqa: E402
from kinepose_torch.ik.objective import frame_losses, problem_loss  # noqa: E402
from kinepose_torch.ik.options import FitOptions  # noqa: E402


def capture_fit(model: KinePose, kp: torch.Tensor, opts: FitOptions):
    """The fit and the (problem, solver options) of its first whole-sequence solve."""
    seen: list = []
    real = fitter_mod.get_solver

    def spy(method):
        solve = real(method)

        def wrapped(prob, sopts, **extra):
            if prob.frames > 1 and not seen:
                seen.append((prob, sopts))
            return solve(prob, sopts, **extra)
        return wrapped

    fitter_mod.get_solver = spy
    try:
        res = model.fit(kp, options=opts)
    finally:
        fitter_mod.get_solver = real
    return res, seen[0]


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=40)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--temporal", default="adaptive")
    ap.add_argument("--margin", type=float, default=0.02, help="relative objective margin")
    ap.add_argument("--out", default="experiments/results/")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    info = machine_info()
    print(machine_line(info), flush=True)
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    model = KinePose(load_skeleton("kinepose19", dtype=torch.float32))
    data = holdout_clips(sk64, args.clips, args.frames, torch.Generator().manual_seed(args.seed))
    res, (prob, sopts) = capture_fit(model, data.keypoints.to(torch.float32),
                                     FitOptions(temporal=args.temporal))
    solve = fitter_mod.get_solver("lm")
    truth = data.params.to(torch.float32)
    from_truth = solve(dataclasses.replace(prob, init=truth), sopts).params
    ours = res.params
    sk32 = model.skeleton

    def err(p):
        g = sk32(p).global_rotations.to(torch.float64)
        return torch.rad2deg(mpjas(g, data.global_rotations, skeleton=sk64, keep_dims=1))

    with torch.no_grad():
        e_ours, e_truth_fit = err(ours), err(from_truth)
        l_ours, l_tf = problem_loss(prob, ours), problem_loss(prob, from_truth)
        l_truth = problem_loss(prob, truth)
        f_ours = torch.rad2deg(frame_losses(prob, ours).mean(-1))
        f_tf = torch.rad2deg(frame_losses(prob, from_truth).mean(-1))
    rows, kinds = [], {"stuck": 0, "objective": 0}
    for i in e_ours.argsort(descending=True).tolist():
        if float(e_ours[i]) <= 2.0:
            break
        lower = float(l_tf[i]) < float(l_ours[i]) * (1 - args.margin)
        kind = "stuck" if lower and float(e_truth_fit[i]) < float(e_ours[i]) - 1.0 else "objective"
        kinds[kind] += 1
        rows.append({"clip": i, "E": float(e_ours[i]), "E_truth_start": float(e_truth_fit[i]),
                     "L": float(l_ours[i]), "L_truth_start": float(l_tf[i]),
                     "L_truth": float(l_truth[i]), "frame_deg": float(f_ours[i]),
                     "frame_deg_truth_start": float(f_tf[i]),
                     "stop": res.stop_reason[i], "kind": kind})
    n = len(rows)
    print(f"{args.clips} clips T={args.frames} {args.temporal}: mean E {float(e_ours.mean()):.3f}"
          f" (truth-started solve of the same objective: {float(e_truth_fit.mean()):.3f}); "
          f"{n} clips > 2 deg: stuck {kinds['stuck']}, objective {kinds['objective']}")
    print(md_table(["clip", "E", "E truth-start", "L", "L truth-start", "L truth",
                    "frame loss", "frame loss truth-start", "stop", "kind"],
                   [[r["clip"], f"{r['E']:.2f}", f"{r['E_truth_start']:.2f}", f"{r['L']:.5f}",
                     f"{r['L_truth_start']:.5f}", f"{r['L_truth']:.5f}",
                     f"{r['frame_deg']:.2f}", f"{r['frame_deg_truth_start']:.2f}", r["stop"],
                     r["kind"]] for r in rows]))
    out = {"machine": info, "args": vars(args), "rows": rows, "kinds": kinds,
           "E_mean": float(e_ours.mean()), "E_truth_start_mean": float(e_truth_fit.mean())}
    write_json(Path(args.out) / "robust_decompose.json", out)
    return out


if __name__ == "__main__":
    main()
