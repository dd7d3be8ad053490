"""Does training a 2D-to-3D lifter through the KinePose layer pay? Four ways, several seeds.

Trains ``configs/experiments/lifter_<way>.yaml`` with ``kinepose-lightning fit`` for each way
and seed (one worker process per seed, ``--jobs`` at a time, each with 1 torch thread), then
evaluates every run on the held-out clips (motions and styles unseen in training; one fixed
random camera per clip): the lifter's own 3D, and after ``KinePose.fit`` (way (d) is way (a)
followed by this IK). Writes ``OUT/runs/<way>_seed<s>.json`` per run (a finished run is not
redone), ``OUT/lifter_study.json`` (all runs, mean +- spread per way, the truth's floors, the
cost table), ``OUT/lifter_study.md`` and the plot ``--plot``.

    python experiments/lifter_study.py          # the study (configs/experiments/lifter_study.yaml)
    python experiments/lifter_study.py --seeds 0 --epochs 2 --jobs 1 --plot null   # a smoke run
    python experiments/lifter_study.py --aggregate_only true   # table and plot from OUT/runs
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import config_parser, machine_info, md_table, write_json  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LABELS = {"mpjpe": "(a) MPJPE", "bones": "(b) + bones, symmetry",
          "kinepose": "(c) + KinePose layer (implicit, every 3rd step)",
          "kinepose_danskin": "(c') + KinePose layer (Danskin, every step)"}
RAW = ("mpjpe", "pa_mpjpe", "bone_cv", "rom_frames", "accel")
IK = ("mpjas", "link_error", "mpjpe", "pa_mpjpe", "accel")


def parser():
    ap = config_parser("lifter_study", __doc__.split("\n")[0])
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    ap.add_argument("--ways", default="mpjpe,bones,kinepose,kinepose_danskin")
    ap.add_argument("--epochs", type=int | None, default=None, help="override max_epochs")
    ap.add_argument("--jobs", type=int, default=3, help="seed workers at a time")
    ap.add_argument("--out", default="experiments/results/lifter_study")
    ap.add_argument("--plot", type=str | None, default="docs/images/lifter_study.png")
    ap.add_argument("--eval_chunk", type=int, default=64)
    ap.add_argument("--eval_max_chunks", type=int | None, default=1)
    ap.add_argument("--cost", type=bool, default=True, help="measure the layer's step cost")
    ap.add_argument("--cost_steps", type=int, default=9)
    ap.add_argument("--aggregate_only", type=bool, default=False)
    ap.add_argument("--worker", type=int | None, default=None, help="internal: one seed")
    return ap


def _heldout(args):
    from kinepose_torch.core.skeleton import load_skeleton
    from kinepose_torch.lightning.lifter_data import LifterDataModule
    from kinepose_torch.lightning.lifter_eval import IKEvaluator

    dm = LifterDataModule(seed=0)  # held-out cameras and 2D noise: the same for every run
    items = dm.heldout_clips("test", cameras=1, chunk=args.eval_chunk,
                             max_chunks=args.eval_max_chunks)
    sk = load_skeleton("kinepose19_adult", dtype=torch.float64)
    ev = IKEvaluator(sk, [it["world"].double() for it in items], args.eval_chunk,
                     args.eval_max_chunks, truth_cache=Path(args.out) / "truth_fit.pt")
    return items, ev


def _epoch_times(metrics: Path) -> tuple[float, float]:
    import csv

    rows = [r for r in csv.DictReader(metrics.open()) if r.get("epoch_time_s")]
    ep = [float(r["epoch_time_s"]) for r in rows]
    lay = [float(r["layer_time_s"]) for r in rows]
    return sum(ep) / max(len(ep), 1), sum(lay) / max(len(lay), 1)


def run_worker(args, seed: int) -> None:
    """Train and evaluate every way for one seed (resumable: finished runs are kept)."""
    from kinepose_torch.lightning.cli import main as cli_main
    from kinepose_torch.lightning.lifter_eval import lift_heldout
    from kinepose_torch.lightning.lifter_module import LifterModule

    torch.set_num_threads(1)
    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    held = None
    for way in args.ways.split(","):
        done = out / "runs" / f"{way}_seed{seed}.json"
        if done.is_file():
            continue
        version = f"{way}_seed{seed}"
        cmd = ["fit", "--config", str(ROOT / f"configs/experiments/lifter_{way}.yaml"),
               "--seed_everything", str(seed), "--model.init_args.seed", str(seed),
               "--data.init_args.seed", str(seed),
               "--trainer.logger.init_args.save_dir", str(out / "logs"),
               "--trainer.logger.init_args.name", "lifter",
               "--trainer.logger.init_args.version", version]
        if args.epochs is not None:
            cmd += ["--trainer.max_epochs", str(args.epochs)]
        run = out / "logs" / "lifter" / version
        timing = run / "train_time.json"
        if not (timing.is_file() and (run / "checkpoints" / "last.ckpt").is_file()):
            t0, c0 = time.perf_counter(), time.process_time()
            if cli_main(cmd) != 0:
                raise SystemExit(f"lifter_study: training {version} failed")
            write_json(timing, {"wall_s": time.perf_counter() - t0,
                                "cpu_s": time.process_time() - c0})
        train = json.loads(timing.read_text())
        module = LifterModule.load_from_checkpoint(run / "checkpoints" / "last.ckpt",
                                                   map_location="cpu")
        epoch_s, layer_s = _epoch_times(run / "metrics.csv")
        if held is None:
            held = _heldout(args)
        items, ev = held
        c1 = time.process_time()
        preds = [p.double() for p in lift_heldout(module.net, items)]
        metrics = ev.evaluate(preds, with_rebuilt_rom=False)
        write_json(done, {"way": way, "seed": seed, **metrics, "epoch_time_s": epoch_s,
                          "layer_time_s": layer_s, "train_wall_s": train["wall_s"],
                          "train_cpu_s": train["cpu_s"], "eval_cpu_s": time.process_time() - c1,
                          "epochs": module.current_epoch})
        print(f"lifter_study: {version}: {json.dumps(metrics)}", flush=True)


def step_cost(args) -> list[dict]:
    """CPU seconds per training step of each way, side by side on the same batches (from
    seed 0's trained way-(a) lifter, so the layer fits realistic poses)."""
    from kinepose_torch.lightning.lifter_data import LifterDataModule
    from kinepose_torch.lightning.lifter_module import LifterModule

    torch.set_num_threads(1)
    dm = LifterDataModule(extra_train=str(ROOT / "../shared/data/cmu_01_01.bvh"))
    batches = [b for _, b in zip(range(args.cost_steps + 1), dm.train_dataloader(),
                                 strict=False)]
    ckpt = Path(args.out) / "logs/lifter/mpjpe_seed0/checkpoints/last.ckpt"
    state = torch.load(ckpt, weights_only=False)["state_dict"] if ckpt.is_file() else None
    kp = dict(bone_weight=0.1, symmetry_weight=0.1, consistency_weight=0.5,
              plausibility_weight=0.1, layer_frames=32, layer_max_iter=10)
    variants = [("(a) MPJPE", {}, 1),
                ("(b) + bones", dict(bone_weight=0.1, symmetry_weight=0.1), 1),
                ("(c) layer implicit, every step", dict(kp, layer_backward="implicit"), 1),
                ("(c) layer implicit, every 3rd step", dict(kp, layer_backward="implicit"), 3),
                ("(c') layer Danskin (none, no Newton), every step",
                 dict(kp, layer_backward="none", layer_newton_steps=0), 1),
                ("(c) layer implicit, 64 frames, every 3rd step",
                 dict(kp, layer_backward="implicit", layer_frames=64), 3)]
    import yaml

    net = yaml.safe_load((ROOT / "configs/experiments/lifter_mpjpe.yaml").read_text())
    net = {k: net["model"]["init_args"][k] for k in ("channels", "filter_widths", "dropout")}
    rows = []
    for name, kw, every in variants:
        m = LifterModule(**net, **kw, layer_every=every)
        if state is not None:
            m.load_state_dict(state, strict=False)
        opt = torch.optim.Adam(m.parameters(), lr=1e-5)
        times = []
        for i, b in enumerate(batches):
            c0 = time.process_time()
            out = m.losses(b, with_layer=m.uses_layer and i % every == 0)
            out["loss"].backward()
            opt.step()
            opt.zero_grad()
            times.append(time.process_time() - c0)
        rows.append({"variant": name, "step_cpu_s": sum(times[1:]) / len(times[1:])})
    base = rows[0]["step_cpu_s"]
    for r in rows:
        r["ratio_to_a"] = r["step_cpu_s"] / base
    return rows


def _fmt(ms: tuple[float, float], digits: int = 1) -> str:
    return f"{ms[0]:.{digits}f} ± {ms[1]:.{digits}f}"


def aggregate(args, floor: dict | None, cost: list[dict] | None) -> dict:
    from kinepose_torch.lightning.lifter_eval import mean_spread

    out = Path(args.out)
    runs = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]
    ways = [w for w in args.ways.split(",") if any(r["way"] == w for r in runs)]
    summary: dict = {}
    for w in ways:
        rs = [r for r in runs if r["way"] == w]
        s = {"seeds": [r["seed"] for r in rs]}
        for part, keys in (("raw", RAW), ("ik", IK)):
            s[part] = {k: mean_spread([r[part][k] for r in rs]) for k in keys}
        s["epoch_time_s"] = mean_spread([r["epoch_time_s"] for r in rs])
        s["train_cpu_s"] = mean_spread([r["train_cpu_s"] for r in rs
                                        if r.get("train_cpu_s") is not None])
        summary[w] = s
    raw_rows = [[LABELS.get(w, w), len(summary[w]["seeds"]),
                 *[_fmt(summary[w]["raw"][k], 2 if k == "bone_cv" else 1) for k in RAW],
                 _fmt(summary[w]["epoch_time_s"], 2)] for w in ways]
    ik_rows = [[("(d) = (a) + IK" if w == "mpjpe" else LABELS.get(w, w).split(" ")[0] + " + IK"),
                *[_fmt(summary[w]["ik"][k], 2 if k in ("mpjas", "link_error") else 1)
                  for k in IK]] for w in ways]
    md = ["## Lifter output (held-out clips)", "",
          md_table(["way", "seeds", "MPJPE mm", "PA-MPJPE mm", "bone CV %", "ROM frames %",
                    "Accel mm/f²", "s / epoch"], raw_rows), "",
          "## After KinePose IK (KinePose.fit, sequence mode; hard ROMs: no ROM violation)", "",
          md_table(["way", "MPJAS deg", "link error deg", "MPJPE mm (re-posed)",
                    "PA-MPJPE mm (re-posed)", "Accel mm/f² (re-posed)"], ik_rows)]
    if floor:
        md += ["", "Truth: " + ", ".join(f"{k} {v:.2f}" for k, v in floor.items())]
    if cost:
        md += ["", "## Step cost (CPU s per step, side by side)", "",
               md_table(["variant", "CPU s / step", "x (a)"],
                        [[c["variant"], f"{c['step_cpu_s']:.3f}", f"{c['ratio_to_a']:.2f}"]
                         for c in cost])]
    result = {"machine": machine_info(), "runs": runs, "summary": summary, "truth": floor,
              "cost": cost, "ways": ways}
    write_json(out / "lifter_study.json", result)
    (out / "lifter_study.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    if args.plot and summary:
        plot(summary, ways, floor, Path(args.plot))
    return result


def plot(summary: dict, ways: list[str], floor: dict | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinepose_torch.io.atomic import atomic_path

    panels = [("raw", "mpjpe", "MPJPE (mm)"), ("raw", "bone_cv", "bone-length CV (%)"),
              ("raw", "rom_frames", "frames with a ROM violation (%)"),
              ("raw", "accel", "Accel error (mm/frame²)"), ("ik", "mpjas", "MPJAS after IK (deg)"),
              ("ik", "link_error", "link error after IK (deg)")]
    fig, axes = plt.subplots(1, len(panels), figsize=(2.1 * len(panels), 2.6))
    names = [w.replace("kinepose_danskin", "c'").replace("kinepose", "c").replace(
        "bones", "b").replace("mpjpe", "a") for w in ways]
    for ax, (part, key, title) in zip(axes, panels, strict=True):
        m = [summary[w][part][key][0] for w in ways]
        e = [summary[w][part][key][1] for w in ways]
        ax.bar(range(len(ways)), m, yerr=e, color=["0.6", "0.45", "tab:blue", "tab:cyan"][
            :len(ways)], capsize=3)
        ax.set_xticks(range(len(ways)), [n + (" (d)" if n == "a" and part == "ik" else "")
                                         for n in names], fontsize=7)
        ax.set_title(title, fontsize=7)
        ax.tick_params(axis="y", labelsize=6)
        if floor and part == "raw" and key == "rom_frames":
            ax.axhline(floor["rom_frames"], color="k", ls="--", lw=0.8)
    fig.suptitle("lifter trained four ways (mean ± half-range over seeds; IK panels: "
                 "each way + KinePose.fit, a + IK = (d))", fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, overwrite=True) as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict | None:
    args = parser().parse_args(argv)
    if args.worker is not None:
        run_worker(args, args.worker)
        return None
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    procs: list[subprocess.Popen] = []
    if not args.aggregate_only:
        seeds = [int(s) for s in args.seeds.split(",")]
        base = [sys.executable, str(Path(__file__).resolve()), "--seeds", args.seeds,
                "--ways", args.ways, "--out", str(out), "--eval_chunk", str(args.eval_chunk),
                "--eval_max_chunks", str(args.eval_max_chunks)]
        if args.epochs is not None:
            base += ["--epochs", str(args.epochs)]
        pending, truth_done = list(seeds), False
        while pending or procs:
            while pending and len(procs) < args.jobs:
                s = pending.pop(0)
                log = (out / f"worker_seed{s}.log").open("w")
                procs.append(subprocess.Popen(base + ["--worker", str(s)], stdout=log,
                                              stderr=subprocess.STDOUT))
            if not truth_done:  # the truth's fit, once, while the workers train
                _heldout(args)
                truth_done = True
            for p in list(procs):
                if p.poll() is not None:
                    procs.remove(p)
                    if p.returncode != 0:
                        raise SystemExit(f"lifter_study: a worker failed (see {out}/worker_*.log)")
            time.sleep(5)
    from kinepose_torch.lightning.lifter_eval import truth_floor

    _, ev = _heldout(args)
    cost = step_cost(args) if args.cost else None
    return aggregate(args, truth_floor(ev), cost)


if __name__ == "__main__":
    main()
