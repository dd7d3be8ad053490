"""Reproduce the paper's assessment: Table 1, Table 2, Fig. 6 and the lambda ablation.

The 24 sequences of :func:`kinepose_torch.eval.synthetic.paper_sequences` (3 speeds x {bent,
extended & bent} x 4, 30 frames) are fitted from their keypoints only, by each method and
algorithm:

    1a   mode="frame", warm_start=False       2_3  mode="patch", patch_size=3
    1b   mode="frame", warm_start=True        2_5  mode="patch", patch_size=5
    seq  mode="sequence" (whole clip as one temporal problem; not in the paper)

E = MPJAS over the 14 reoriented joints (global orientations, rad/joint, Eq. 12); fps =
frames fitted per second, the 8 sequences of one speed fitted as one batch (so fps includes
batching, unlike the paper's one-frame-at-a-time SLSQP on an i7-9700).

Lambda: the paper tuned lambda per speed (0.7 / 0.5 / 0.3 for a / b / c); ``KinePose`` divides
one lambda by the clip's motion scale instead. The ablation (12 further sequences, other seed
stream) scans a lambda grid with algorithms 2_5 and seq and picks the value with the lowest
mean E; the tables then use it (or ``--lambda``).

Usage::

    python experiments/paper_tables.py --methods lm,lbfgs,slsqp --out experiments/results/
    python experiments/paper_tables.py --quick          # smoke run: 1 sequence per group
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (  # noqa: E402
    config_parser,
    machine_info,
    machine_line,
    md_table,
    sci,
    write_json,
    write_text,
)

from kinepose_torch import KinePose, load_skeleton  # noqa: E402
from kinepose_torch.eval.metrics import link_twist_axes, mpjas, swing_twist_error  # noqa: E402
from kinepose_torch.eval.synthetic import (  # noqa: E402
    PAPER_ALGORITHMS,
    ablation_sequences,
    paper_sequences,
)
from kinepose_torch.ik.options import split_options  # noqa: E402

ALGORITHMS = PAPER_ALGORITHMS
SPEED_LABELS = ("a", "b", "c")

# Paper numbers (../shared/reference/kinepose19.md): (fps, E) per speed a, b, c, and the mean.
PAPER_TABLE1 = {
    "1a": [(7.44e-2, 9.45e-2), (6.96e-2, 9.13e-2), (7.48e-2, 8.12e-2), (7.29e-2, 8.90e-2)],
    "1b": [(9.63e-2, 7.65e-2), (9.28e-2, 7.45e-2), (8.61e-2, 5.68e-2), (9.15e-2, 6.93e-2)],
    "2_3": [(2.03e-2, 8.28e-2), (2.33e-2, 7.69e-2), (5.74e-2, 5.07e-2), (2.74e-2, 7.01e-2)],
    "2_5": [(8.94e-3, 7.07e-2), (1.32e-2, 7.40e-2), (3.90e-2, 5.13e-2), (1.41e-2, 6.53e-2)],
}
PAPER_TABLE2 = {"1a": (5.84e-2, 1.20e-1), "1b": (6.05e-2, 7.80e-2), "2_3": (5.39e-2, 8.64e-2),
                "2_5": (5.64e-2, 7.43e-2)}
PAPER_LAMBDA = {"a": 0.7, "b": 0.5, "c": 0.3}
# Fig. 6 (extended & bent sequences), read off the figure's labels by us: joint order of
# FIG6_JOINTS. In the figure the subject faces the viewer (its right side is drawn on the left).
FIG6_JOINTS = ("Pelvis", "HipR", "KneeR", "HipL", "KneeL", "SpineLow", "SpineUp", "Neck",
               "ClavicleL", "ShoulderL", "ElbowL", "ClavicleR", "ShoulderR", "ElbowR")
PAPER_FIG6 = {
    "1a": (2.93e-2, 7.04e-2, 7.04e-2, 7.04e-2, 9.93e-2, 4.22e-2, 7.55e-2, 7.42e-2, 1.03e-1,
           2.05e-1, 2.04e-1, 9.25e-2, 2.20e-1, 2.20e-1),
    "1b": (3.03e-2, 2.60e-2, 2.60e-2, 2.60e-2, 3.03e-2, 5.71e-2, 1.07e-1, 1.06e-1, 1.00e-2,
           1.15e-1, 1.15e-1, 8.94e-2, 1.24e-1, 1.24e-1),
    "2_3": (2.86e-2, 5.37e-2, 5.37e-2, 5.37e-2, 5.48e-2, 3.75e-2, 6.59e-2, 6.46e-2, 9.92e-2,
            1.61e-1, 1.61e-1, 8.38e-2, 1.29e-1, 1.29e-1),
    "2_5": (2.92e-2, 2.57e-2, 2.57e-2, 2.57e-2, 3.15e-2, 4.22e-2, 7.57e-2, 7.47e-2, 9.87e-2,
            1.26e-1, 1.26e-1, 8.51e-2, 1.27e-1, 1.27e-1),
}
LAMBDA_GRID = (0.0, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0)


def evaluate(model: KinePose, data, idx: list[int], method: str, algorithm: str,
             temporal_weight: float, dtype: torch.dtype, options: dict) -> dict:
    """Fit sequences ``idx`` as one batch; E per sequence, per joint, timing."""
    sk = model.skeleton
    kp = data.keypoints[idx].to(dtype)
    flat = {**ALGORITHMS[algorithm], **options, "method": method}
    if ALGORITHMS[algorithm].get("mode") != "frame":  # frame mode: no temporal term to weigh
        flat["temporal_weight"] = temporal_weight
    fit_opts, solver_opts = split_options(flat)
    t0 = time.perf_counter()
    res = model.fit(kp, options=fit_opts, solver_options=solver_opts)
    wall = time.perf_counter() - t0
    gt_g = data.gt_global_rotations[idx].to(torch.float64)
    pred_g = res.global_rotations.to(torch.float64)
    e_seq = mpjas(pred_g, gt_g, skeleton=sk, keep_dims=1)
    per_joint = mpjas(pred_g, gt_g, skeleton=sk, keep_dims=1, per_joint=True)
    sel = sk.reoriented_joints
    axes = link_twist_axes(sk).to(torch.float64)[sel]
    swing, twist = swing_twist_error(res.local_rotations.to(torch.float64)[..., sel, :, :],
                                     data.gt_local_rotations[idx][..., sel, :, :], axes)
    frames = kp.shape[0] * kp.shape[1]
    return {"E_seq": e_seq, "per_joint": per_joint, "fps": frames / wall, "time_s": wall,
            "frames": frames, "swing": swing.mean(dim=(0, 1)), "twist": twist.mean(dim=(0, 1)),
            "frame_loss": float(res.frame_loss.mean()),
            "iterations": res.iterations.to(torch.float64).mean().item(),
            "converged": float(res.converged.to(torch.float64).mean())}


def lambda_ablation(model, data, methods, algorithms, grid, dtype, options, log) -> dict:
    """Mean E per lambda (per algorithm, method, speed) on the ablation set; pick the best."""
    rows, scores = [], {}
    for method in methods:
        for alg in algorithms:
            for lam in grid:
                per_speed = {}
                for sp in SPEED_LABELS:
                    r = evaluate(model, data, data.indices(sp), method, alg, lam, dtype, options)
                    per_speed[sp] = float(r["E_seq"].mean())
                mean = sum(per_speed.values()) / len(per_speed)
                scores.setdefault(lam, []).append(mean)
                rows.append({"method": method, "algorithm": alg, "lambda": lam,
                             "E_mean": mean, **{f"E_{k}": v for k, v in per_speed.items()}})
                log(f"  ablation {method} {alg} lambda={lam}: E={mean:.4e} "
                    f"({', '.join(f'{k} {v:.3e}' for k, v in per_speed.items())})")
    best = min(scores, key=lambda k: sum(scores[k]) / len(scores[k]))
    best_per_speed = {}
    for sp in SPEED_LABELS:
        by_lam: dict[float, list[float]] = {}
        for r in rows:
            by_lam.setdefault(r["lambda"], []).append(r[f"E_{sp}"])
        best_per_speed[sp] = min(by_lam, key=lambda k: sum(by_lam[k]) / len(by_lam[k]))
    best_per_alg = {}
    for alg in algorithms:
        by_lam = {r["lambda"]: r["E_mean"] for r in rows if r["algorithm"] == alg}
        best_per_alg[alg] = min(by_lam, key=by_lam.get)
    return {"rows": rows, "best_lambda": best, "best_lambda_per_speed": best_per_speed,
            "best_lambda_per_algorithm": best_per_alg,
            "grid": list(grid), "methods": list(methods), "algorithms": list(algorithms)}


def fig6_plot(path: Path, per_joint: dict, joint_names: list[str]) -> Path:
    """Grouped bars of per-joint MPJAS: one panel per method plus the paper's values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = list(per_joint.items()) + [("paper (SLSQP, read from Fig. 6)", {
        alg: [PAPER_FIG6[alg][FIG6_JOINTS.index(n)] for n in joint_names] for alg in PAPER_FIG6})]
    fig, axes = plt.subplots(len(panels), 1, figsize=(14, 3.2 * len(panels)), squeeze=False)
    x = torch.arange(len(joint_names), dtype=torch.float64).numpy()
    for ax, (title, algs) in zip(axes[:, 0], panels, strict=True):
        width = 0.8 / max(len(algs), 1)
        for k, (alg, vals) in enumerate(algs.items()):
            ax.bar(x + (k - (len(algs) - 1) / 2) * width, list(vals), width, label=alg)
        ax.set_title(f"MPJAS per joint, extended & bent sequences: {title}")
        ax.set_ylabel("rad")
        ax.set_xticks(x, joint_names, rotation=30, ha="right")
        ax.legend(ncol=len(algs), fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict:
    ap = config_parser("paper_tables", __doc__.split("\n")[0])
    ap.add_argument("--methods", default="lm,lbfgs,slsqp")
    ap.add_argument("--algorithms", default=",".join(ALGORITHMS))
    ap.add_argument("--out", default="experiments/results/")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true",
                    help="1 sequence per speed and kind, lambda grid (0, 0.5, 2), lm ablation")
    ap.add_argument("--lambda", dest="lam", type=float, default=None,
                    help="use this lambda and skip the ablation")
    ap.add_argument("--per-group", type=int, default=4, help="sequences per speed and kind")
    ap.add_argument("--slsqp-per-group", type=int, default=None,
                    help="fewer sequences for slsqp (default: --per-group)")
    ap.add_argument("--slsqp-seq", action="store_true", help="also run slsqp in mode=sequence")
    ap.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-iter", type=int, default=None)
    ap.add_argument("--fit", default="{}",
                    help='extra KinePose.fit keywords as JSON, e.g. \'{"temporal": "paper"}\'')
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    methods = [m for m in args.methods.split(",") if m]
    algorithms = [a for a in args.algorithms.split(",") if a]
    bad = [a for a in algorithms if a not in ALGORITHMS]
    if bad:
        raise SystemExit(f"--algorithms: unknown {bad}; choose from {list(ALGORITHMS)}")
    per_group = 1 if args.quick else args.per_group
    out = Path(args.out)
    options = {} if args.max_iter is None else {"max_iter": args.max_iter}
    try:
        extra = json.loads(args.fit)
    except json.JSONDecodeError as err:
        raise SystemExit(f"--fit: not JSON ({err})") from None
    if not isinstance(extra, dict):
        raise SystemExit("--fit: expected a JSON object of FitOptions / solver option names")
    options.update(extra)

    def log(msg: str) -> None:
        print(msg, flush=True)

    sk = load_skeleton("kinepose19", dtype=dtype)
    model = KinePose(sk)
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    data = paper_sequences(sk64, torch.Generator().manual_seed(args.seed))
    keep = [i for sp in SPEED_LABELS for kind in ("bent", "extended")
            for i in data.indices(sp, kind)[:per_group]]
    data = data.subset(keep)
    info = machine_info()
    log(f"machine: {machine_line(info)}")
    # warm-up (lazy imports, first-call overheads) outside the timings
    for m in methods:
        model.fit(data.keypoints[:1, :5].to(dtype), method=m, mode="frame")

    report: dict = {"machine": info, "seed": args.seed, "dtype": args.dtype,
                    "methods": methods, "algorithms": algorithms, "sequences": len(data),
                    "per_group": per_group, "paper": {"table1": PAPER_TABLE1,
                                                      "table2": PAPER_TABLE2,
                                                      "fig6": PAPER_FIG6,
                                                      "lambda": PAPER_LAMBDA}}
    if args.lam is None:
        abl = ablation_sequences(sk64, torch.Generator().manual_seed(args.seed))
        if args.quick:
            abl = abl.subset([i for sp in SPEED_LABELS for i in abl.indices(sp)[:2]])
        abl_methods = [m for m in methods if m != "slsqp"][:1] or methods[:1]
        abl_algs = [a for a in ("2_5", "seq") if a in algorithms] or ["2_5"]
        grid = (0.0, 0.5, 2.0) if args.quick else LAMBDA_GRID
        log(f"lambda ablation: {abl_methods} x {abl_algs} on {len(abl)} sequences, grid {grid}")
        report["ablation"] = lambda_ablation(model, abl, abl_methods, abl_algs, grid, dtype,
                                             options, log)
        lam = report["ablation"]["best_lambda"]
        per_alg = dict(report["ablation"]["best_lambda_per_algorithm"])
        per_alg.setdefault("2_3", per_alg.get("2_5", lam))
        log(f"  -> lambda = {lam} (best per speed: "
            f"{report['ablation']['best_lambda_per_speed']}, per algorithm: {per_alg})")
    else:
        lam, per_alg = args.lam, {}
    report["lambda"] = lam
    report["lambda_per_algorithm"] = per_alg

    results: dict = {}
    for method in methods:
        n_grp = args.slsqp_per_group if method == "slsqp" and args.slsqp_per_group else per_group
        for alg in algorithms:
            if method == "slsqp" and alg == "seq" and not args.slsqp_seq:
                continue
            cell = {}
            for sp in SPEED_LABELS:
                idx = [i for kind in ("bent", "extended")
                       for i in data.indices(sp, kind)[:n_grp]]
                r = evaluate(model, data, idx, method, alg, per_alg.get(alg, lam), dtype,
                             options)
                r["kind"] = [data.kind[i] for i in idx]
                cell[sp] = r
                log(f"{method:6s} {alg:4s} speed {sp}: fps {r['fps']:.3g}  "
                    f"E {float(r['E_seq'].mean()):.4e}  ({r['time_s']:.1f} s, "
                    f"iters {r['iterations']:.0f}, converged {r['converged']:.0%})")
            results[(method, alg)] = cell
    report.update(summarise(results, sk, lam))
    out.mkdir(parents=True, exist_ok=True)
    names = [sk.joint_names[j] for j in sk.reoriented_joints]
    per_joint = {m: {a: report["per_joint_extended"][m][a] for a in report["per_joint_extended"][m]}
                 for m in report["per_joint_extended"]}
    fig = fig6_plot(out / "fig6_mpjas_by_joint.png", per_joint, names)
    report["figure"] = str(fig)
    write_json(out / "paper_tables.json", report)
    md = markdown(report, names)
    write_text(out / "paper_tables.md", md)
    log(md)
    return report


def summarise(results: dict, sk, lam: float) -> dict:
    """Table 1, Table 2 and per-joint (Fig. 6) aggregates from the raw cells."""
    t1, t2, pj, lower, sw = {}, {}, {}, {}, {}
    sel = sk.reoriented_joints
    legs = [sel.index(sk.index(n)) for n in ("HipR", "KneeR", "HipL", "KneeL")]
    for (method, alg), cell in results.items():
        row = []
        for sp in SPEED_LABELS:
            r = cell[sp]
            row.append({"fps": r["fps"], "E": float(r["E_seq"].mean()), "time_s": r["time_s"],
                        "frames": r["frames"], "iterations": r["iterations"],
                        "converged": r["converged"], "frame_loss": r["frame_loss"]})
        row.append({"fps": sum(x["fps"] for x in row) / 3, "E": sum(x["E"] for x in row) / 3})
        t1.setdefault(method, {})[alg] = row
        by_kind: dict[str, list] = {"bent": [], "extended": []}
        joints_ext: list = []
        for sp in SPEED_LABELS:
            r = cell[sp]
            for k, e, j in zip(r["kind"], r["E_seq"].tolist(), r["per_joint"],
                                 strict=True):
                by_kind[k].append(e)
                if k == "extended":
                    joints_ext.append(j)
        t2.setdefault(method, {})[alg] = {k: sum(v) / len(v) if v else None
                                           for k, v in by_kind.items()}
        ext = torch.stack(joints_ext).mean(0) if joints_ext else None
        pj.setdefault(method, {})[alg] = ext.tolist() if ext is not None else []
        bent_j = [j for sp in SPEED_LABELS
                  for k, j in zip(cell[sp]["kind"], cell[sp]["per_joint"], strict=True)
                  if k == "bent"]
        lower.setdefault(method, {})[alg] = {
            "extended": float(ext[legs].mean()) if ext is not None else None,
            "bent": float(torch.stack(bent_j).mean(0)[legs].mean()) if bent_j else None}
        sw.setdefault(method, {})[alg] = {
            "swing": torch.stack([cell[sp]["swing"] for sp in SPEED_LABELS]).mean(0).tolist(),
            "twist": torch.stack([cell[sp]["twist"] for sp in SPEED_LABELS]).mean(0).tolist()}
    return {"table1": t1, "table2": t2, "per_joint_extended": pj, "lower_limbs": lower,
            "swing_twist_local": sw, "lambda_used": lam}


def markdown(rep: dict, joint_names: list[str]) -> str:
    """The report as Markdown, our numbers beside the paper's."""
    lines = ["# KinePose paper tables, reproduced\n",
             f"Machine: {machine_line(rep['machine'])}. Seed {rep['seed']}, {rep['dtype']}, "
             f"{rep['sequences']} sequences ({rep['per_group']} per speed and kind), "
             f"lambda = {rep['lambda']} (motion-scaled; paper: 0.7 / 0.5 / 0.3 per speed).\n",
             "E: MPJAS over the 14 reoriented joints, global orientations, rad/joint. fps: "
             "frames fitted per second with all sequences of one speed batched (paper: SLSQP, "
             "one frame at a time, i7-9700).\n"]
    if "ablation" in rep:
        a = rep["ablation"]
        lines.append(f"## Lambda ablation ({', '.join(a['methods'])}; "
                     f"{', '.join(a['algorithms'])}; 12 ablation sequences)\n")
        lines.append(md_table(["method", "alg", "lambda", "E a", "E b", "E c", "E mean"], [
            [r["method"], r["algorithm"], r["lambda"], sci(r["E_a"]), sci(r["E_b"]),
             sci(r["E_c"]), sci(r["E_mean"])] for r in a["rows"]]))
        lines.append(f"\nChosen lambda: **{a['best_lambda']}**; best per speed: "
                     f"{a['best_lambda_per_speed']} (paper, unscaled: {PAPER_LAMBDA}).\n")
    lines.append("## Table 1: fps and E per speed\n")
    head = ["method", "alg"] + [f"{s} {k}" for s in ("a", "b", "c", "mean") for k in ("fps", "E")]
    rows = []
    for alg in PAPER_TABLE1:
        rows.append(["paper (SLSQP)", alg] + [sci(v) for pair in PAPER_TABLE1[alg] for v in pair])
    for method, algs in rep["table1"].items():
        for alg, row in algs.items():
            rows.append([method, alg] + [sci(c[k]) for c in row for k in ("fps", "E")])
    lines.append(md_table(head, rows))
    lines.append("\n## Table 2: E, bent limbs only / extended & bent\n")
    rows = [["paper (SLSQP)", alg, sci(b), sci(e)] for alg, (b, e) in PAPER_TABLE2.items()]
    for method, algs in rep["table2"].items():
        for alg, v in algs.items():
            rows.append([method, alg, sci(v["bent"]), sci(v["extended"])])
    lines.append(md_table(["method", "alg", "bent only", "extended & bent"], rows))
    lines.append("\nLower limbs (hips, knees), E extended & bent / bent only "
                 "(paper 2_5: 2.71e-02 / 1.63e-03):\n")
    rows = [[m, a, sci(v["extended"]), sci(v["bent"])]
            for m, algs in rep["lower_limbs"].items() for a, v in algs.items()]
    lines.append(md_table(["method", "alg", "extended & bent", "bent only"], rows))
    lines.append("\n## Fig. 6: per-joint E, extended & bent sequences\n")
    head = ["method", "alg"] + joint_names
    rows = [["paper", alg] + [sci(PAPER_FIG6[alg][FIG6_JOINTS.index(n)]) for n in joint_names]
            for alg in PAPER_FIG6]
    for m, algs in rep["per_joint_extended"].items():
        for a, vals in algs.items():
            rows.append([m, a] + [sci(v) for v in vals])
    lines.append(md_table(head, rows))
    lines.append(f"\nPlot: `{rep.get('figure', '')}`. Paper values read by us off the figure's "
                 "labels (its 1b ClavicleL label reads 1.00e-2).\n")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
