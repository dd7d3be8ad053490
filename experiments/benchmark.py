"""Speed and memory of ``KinePose.fit``: frames/s, peak memory, SLSQP ratio, linear scaling.

Sections (each row: method, mode, device, dtype, batch, frames, wall s, frames/s, peak MiB,
MPJAS against the synthetic ground truth where there is one):

1. Throughput: mode="frame" (1a) and mode="sequence" on clips of 30 and 900 frames, a batch of
   24 synthetic sequences (the paper's protocol, speeds a/b/c), float32 and float64, CPU
   (``torch.set_num_threads(--threads)``) and CUDA when present. SLSQP runs the same modes on
   fewer frames (``--slsqp-frames`` of one sequence; per-problem SciPy, so its cost per frame
   does not depend on the batch) and each row states ``x slsqp``: its frames/s over SLSQP's.
2. Real clip: ``../shared/data/videopose3d_h36m17.npy`` (900 frames, H36M-17, mm, Z up;
   skipped if absent), mode="sequence", each method. SLSQP fits only the first
   ``--slsqp-frames`` frames as one temporal problem; its time per frame is extrapolated to
   900 frames (stated in the output). Quality: mean L_frame and link direction error (deg),
   fraction of parameter-frames on a ROM bound.
3. Linear scaling: mode="sequence", one sequence of 30, 300, 900, 9000 frames; time per
   frame should stay flat if the temporal solve is linear in T.
4. Large batches (``--sections large``, for a GPU: ``--device cuda``): ``lm`` in frame and
   sequence mode on ``B x T`` frames, ``--large-frames`` up to 10^6.

Usage::

    python experiments/benchmark.py --out experiments/results/
    python experiments/benchmark.py --quick
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (  # noqa: E402
    PeakMemory,
    config_parser,
    machine_info,
    machine_line,
    md_table,
    timed,
    write_json,
)

from kinepose_torch import KinePose, load_keypoint_format, load_skeleton  # noqa: E402
from kinepose_torch.eval.metrics import frames_on_bound, link_direction_error, mpjas  # noqa: E402
from kinepose_torch.eval.synthetic import generate_sequences  # noqa: E402

REAL_CLIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "videopose3d_h36m17.npy"
MODES = {"frame": {"mode": "frame"}, "sequence": {"mode": "sequence"}}
FIT_OPTIONS: dict = {}


def _models(devices, dtypes):
    out = {}
    for dev in devices:
        for dt in dtypes:
            sk = load_skeleton("kinepose19", dtype=dt)
            out[(dev, dt)] = KinePose(_to(sk, dev))
    return out


def _to(sk, device):
    return sk if str(device) == "cpu" else sk.to(device)


def run_fit(model, kp, method, mode, device, gt=None, **kw) -> dict:
    """One measured fit: wall time, frames/s, peak memory, MPJAS vs ``gt`` if given."""
    with PeakMemory(device) as mem:
        res, wall = timed(model.fit, kp, method=method, device=device, **MODES[mode],
                          **FIT_OPTIONS, **kw)
    frames = kp.shape[0] * kp.shape[1] if kp.dim() == 4 else kp.shape[0]
    row = {"method": method, "mode": mode, "device": str(device),
           "dtype": str(kp.dtype).replace("torch.", ""),
           "batch": kp.shape[0] if kp.dim() == 4 else 1,
           "frames": kp.shape[-3], "total_frames": frames, "time_s": wall, "fps": frames / wall,
           "peak_mib": mem.peak_mib, "memory_method": mem.method,
           "iterations": float(res.iterations.to(torch.float64).mean()),
           "frame_loss_deg": math.degrees(float(res.frame_loss.mean()))}
    if gt is not None:
        row["mpjas"] = float(mpjas(res.global_rotations.to(torch.float64), gt,
                                   skeleton=model.skeleton))
    return row, res


def throughput(models, methods, frames_list, batch_groups, slsqp_frames, seed, log) -> list:
    rows = []
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    for frames in frames_list:
        data = generate_sequences(sk64, ("a", "b", "c"), batch_groups, frames,
                                  generator=torch.Generator().manual_seed(seed))
        for (dev, dt), model in models.items():
            kp = data.keypoints.to(device=dev, dtype=dt)
            for mode in MODES:
                slsqp_fps = None
                if "slsqp" in methods:
                    n = min(slsqp_frames, frames)
                    r, _ = run_fit(model, kp[:1, :n], "slsqp", mode, dev,
                                   gt=data.gt_global_rotations[:1, :n])
                    r["note"] = f"slsqp on 1 x {n} frames"
                    slsqp_fps = r["fps"]
                    rows.append(r)
                    log(_fmt(r))
                for m in [m for m in methods if m != "slsqp"]:
                    r, _ = run_fit(model, kp, m, mode, dev, gt=data.gt_global_rotations)
                    if slsqp_fps:
                        r["x_slsqp"] = r["fps"] / slsqp_fps
                    rows.append(r)
                    log(_fmt(r))
    return rows


def real_clip(models, methods, slsqp_frames, log) -> dict:
    if not REAL_CLIP.exists():
        log(f"real clip {REAL_CLIP} absent: skipped")
        return {"skipped": f"{REAL_CLIP} absent"}
    clip = np.load(REAL_CLIP, allow_pickle=False)
    rows = []
    slsqp_fps = None
    for (dev, dt), model in models.items():
        kp = torch.as_tensor(clip).to(device=dev, dtype=dt)
        sk = model.skeleton
        names = list(load_keypoint_format("h36m17").keypoints)
        targets = sk.target_indices(names).to(dev)
        for m in (["slsqp"] if "slsqp" in methods else []) + [x for x in methods if x != "slsqp"]:
            sub = kp[:slsqp_frames] if m == "slsqp" else kp
            r, res = run_fit(model, sub, m, "sequence", dev)
            r["link_error_deg"] = float(link_direction_error(
                res.positions, sub.to(res.positions), res.skeleton, targets).mean())
            r["on_bound_fraction"] = float(frames_on_bound(res.params, res.skeleton).mean())
            if m == "slsqp":
                per_frame = r["time_s"] / sub.shape[0]
                r["note"] = (f"slsqp fitted frames 0-{sub.shape[0] - 1} only; 900-frame time "
                             f"extrapolated per frame: {per_frame * kp.shape[0]:.1f} s")
                r["time_900_extrapolated_s"] = per_frame * kp.shape[0]
                slsqp_fps = r["fps"]
            elif slsqp_fps:
                r["x_slsqp"] = r["fps"] / slsqp_fps
            rows.append(r)
            log(_fmt(r) + f"  link {r['link_error_deg']:.2f} deg")
    return {"path": str(REAL_CLIP), "frames": int(clip.shape[0]), "rows": rows}


def scaling(models, methods, frames_list, seed, log) -> list:
    rows = []
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    for frames in frames_list:
        data = generate_sequences(sk64, ("b",), 1, frames, extended=False,
                                  generator=torch.Generator().manual_seed(seed))
        for (dev, dt), model in models.items():
            for m in [x for x in methods if x != "slsqp"]:
                kp = data.keypoints.to(device=dev, dtype=dt)
                r, _ = run_fit(model, kp, m, "sequence", dev, gt=data.gt_global_rotations)
                r["ms_per_frame"] = 1e3 * r["time_s"] / frames
                rows.append(r)
                log(_fmt(r) + f"  {r['ms_per_frame']:.3f} ms/frame")
    return rows


def large_batches(models, sizes, seed, log) -> list:
    """Throughput of ``lm`` for ``B x T`` frames up to 10^6 (the GPU target: >= 10^5 frames/s
    on one H100): frame mode as ``(N / 30, 30)`` clips, sequence mode as ``(N / 300, 300)``
    sequences of one repeated synthetic clip (a smaller ``N`` fits one clip)."""
    rows = []
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    base = generate_sequences(sk64, ("b",), 1, 300, extended=False,
                              generator=torch.Generator().manual_seed(seed)).keypoints[0]
    for (dev, dt), model in models.items():
        for n in sizes:
            for mode, t in (("frame", 30), ("sequence", 300)):
                t = min(t, n)
                b = max(n // t, 1)
                kp = base[:t].to(device=dev, dtype=dt).expand(b, t, -1, -1).contiguous()
                r, _ = run_fit(model, kp, "lm", mode, dev)
                rows.append(r)
                log(_fmt(r))
    return rows


def _fmt(r: dict) -> str:
    s = (f"{r['method']:6s} {r['mode']:8s} {r['device']:5s} {r['dtype']:7s} "
         f"B={r['batch']:<3d} T={r['frames']:<5d} {r['time_s']:8.2f} s  {r['fps']:10.1f} fps  "
         f"{r['peak_mib']:8.1f} MiB")
    if "mpjas" in r:
        s += f"  E {r['mpjas']:.3e}"
    if "x_slsqp" in r:
        s += f"  x{r['x_slsqp']:.0f} slsqp"
    return s


def _table(rows: list) -> str:
    head = ["method", "mode", "device", "dtype", "B", "T", "time s", "frames/s", "peak MiB",
            "E (rad)", "x slsqp", "note"]
    body = [[r["method"], r["mode"], r["device"], r["dtype"], r["batch"], r["frames"],
             f"{r['time_s']:.2f}", f"{r['fps']:.1f}", f"{r['peak_mib']:.1f}",
             f"{r['mpjas']:.2e}" if "mpjas" in r else "-",
             f"{r['x_slsqp']:.0f}" if "x_slsqp" in r else "-", r.get("note", "")]
            for r in rows]
    return md_table(head, body)


def main(argv: list[str] | None = None) -> dict:
    ap = config_parser("benchmark", __doc__.split("\n")[0])
    ap.add_argument("--methods", default="lm,lbfgs,slsqp")
    ap.add_argument("--out", default="experiments/results/")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--dtypes", default="float32,float64")
    ap.add_argument("--devices", default="auto", help="auto = cpu, plus cuda when available")
    ap.add_argument("--device", default=None, help="one device (e.g. cuda): overrides --devices")
    ap.add_argument("--large-frames", default="1000,10000,100000,1000000",
                    help="section 'large': total frames B x T per row (frame and sequence mode)")
    ap.add_argument("--slsqp-frames", type=int, default=10)
    ap.add_argument("--max-iter", type=int, default=None, help="solver cap (smoke runs)")
    ap.add_argument("--sections", default="throughput,real,scaling")
    ap.add_argument("--quick", action="store_true",
                    help="30-frame clips, batch 6, float32 only, scaling at 30 and 300 frames")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    methods = [m for m in args.methods.split(",") if m]
    dtypes = [getattr(torch, d) for d in args.dtypes.split(",") if d]
    devices = (["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
               if args.devices == "auto" else args.devices.split(","))
    if args.device:
        devices = [args.device]
    sections = args.sections.split(",")
    frames_list, groups, scale_frames = [30, 900], 8, [30, 300, 900, 9000]
    slsqp_frames = args.slsqp_frames
    if args.quick:
        frames_list, groups, scale_frames, dtypes = [30], 1, [30, 300], dtypes[:1]
        slsqp_frames = min(slsqp_frames, 5)
    info = machine_info()

    def log(msg: str) -> None:
        print(msg, flush=True)

    log(f"machine: {machine_line(info)}")
    models = _models(devices, dtypes)
    warm = generate_sequences(load_skeleton("kinepose19", dtype=torch.float64), ("b",), 1, 3,
                              extended=False, generator=torch.Generator().manual_seed(1))
    for (dev, dt), model in models.items():  # warm-up outside the timings
        for m in methods:
            model.fit(warm.keypoints.to(device=dev, dtype=dt), method=m, mode="frame")
    global FIT_OPTIONS
    FIT_OPTIONS = {} if args.max_iter is None else {"max_iter": args.max_iter}
    report = {"machine": info, "methods": methods, "threads": args.threads,
              "devices": devices, "dtypes": [str(d) for d in dtypes], "quick": args.quick}
    md = [f"# kinepose_torch benchmark\n\nMachine: {machine_line(info)}\n"]
    if "throughput" in sections:
        log("== throughput (batch of 24 = 3 speeds x {bent, extended} x 4) ==")
        rows = throughput(models, methods, frames_list, groups // 2 if groups > 1 else 1,
                          slsqp_frames, args.seed, log)
        report["throughput"] = rows
        md += ["## Throughput\n", _table(rows)]
    if "real" in sections:
        log("== real clip, mode=sequence ==")
        report["real_clip"] = real_clip(models, methods, slsqp_frames, log)
        if "rows" in report["real_clip"]:
            md += ["## Real clip (VideoPose3D H36M-17, 900 frames)\n",
                   _table(report["real_clip"]["rows"])]
    if "scaling" in sections:
        log("== linear scaling, mode=sequence, one sequence ==")
        rows = scaling(models, methods, scale_frames, args.seed, log)
        report["scaling"] = rows
        md += ["## Scaling in T (ms per frame should stay flat)\n", md_table(
            ["method", "device", "dtype", "T", "time s", "ms/frame", "E (rad)"],
            [[r["method"], r["device"], r["dtype"], r["frames"], f"{r['time_s']:.2f}",
              f"{r['ms_per_frame']:.3f}", f"{r.get('mpjas', float('nan')):.2e}"]
             for r in rows])]
    if "large" in sections:
        log("== large batches: frame mode (B x 30) and sequence mode (B x 300) ==")
        sizes = [int(n) for n in args.large_frames.split(",") if n]
        rows = large_batches(models, sizes, args.seed, log)
        report["large"] = rows
        md += ["## Large batches (B x T frames)\n", _table(rows)]
    out = Path(args.out)
    write_json(out / ("benchmark_quick.json" if args.quick else "benchmark.json"), report)
    text = "\n".join(md)
    (out / ("benchmark_quick.md" if args.quick else "benchmark.md")).write_text(text)
    log(text)
    return report


if __name__ == "__main__":
    main()
