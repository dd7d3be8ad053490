"""Cost and accuracy of the differentiable layer's backward modes (:class:`KinePoseLayer`).

Timing (float32, ``--threads`` torch threads, sequence mode, one synthetic clip of T frames
with 1 cm keypoint noise, speed b, extended & bent): forward (LM to the layer's tolerance +
Newton polish) and backward (of a loss on the result's global rotations and positions) wall
time, best of ``--repeat``, and peak extra memory of forward + backward
(:class:`common.PeakMemory`: CPU RSS above the start, CUDA max allocated), for
``implicit`` (the Hessian of the forward's last Newton step reused), ``implicit`` with
``newton_steps=0`` (the backward computes the Hessian itself) and ``unroll`` (K steps).

Accuracy (float64, kinepose19, 10 frames, same noise): relative error of the gradient of a
random linear function of params and global rotations along random input directions against
central differences of re-solved fits, for every backward mode.

    python experiments/bench_layer.py [--frames 30,300,900] [--threads 1] [--repeat 2]
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

import kinepose_torch as kp
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.ik.options import LayerOptions

try:
    from common import PeakMemory, config_parser, machine_line, md_table, write_json, write_text
except ImportError:  # run from the repository root
    from experiments.common import (
        PeakMemory,
        config_parser,
        machine_line,
        md_table,
        write_json,
        write_text,
    )

OUT = Path(__file__).resolve().parent / "results"


def clip(sk, frames: int, dtype, device, seed: int = 1) -> torch.Tensor:
    data = generate_sequences(sk, ("b",), 1, frames=frames, extended=True, noise_std=0.01,
                              seed=seed, dtype=dtype, device=device)
    return data.keypoints[1]  # the extended & bent twin


def sync(device) -> None:
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize()


def time_layer(layer, pts: torch.Tensor, repeat: int) -> dict:
    best = {"forward_s": float("inf"), "backward_s": float("inf"), "peak_mib": 0.0}
    for _ in range(repeat):
        x = pts.clone().requires_grad_()
        with PeakMemory(pts.device) as mem:
            t0 = time.perf_counter()
            res = layer(x)
            sync(pts.device)
            t1 = time.perf_counter()
            loss = (res.global_rotations ** 2).sum() + res.positions.sum()
            loss.backward()
            sync(pts.device)
            t2 = time.perf_counter()
        assert bool(torch.isfinite(x.grad).all())
        best["forward_s"] = min(best["forward_s"], t1 - t0)
        best["backward_s"] = min(best["backward_s"], t2 - t1)
        best["peak_mib"] = max(best["peak_mib"], mem.peak_mib)
        best["iterations"] = int(res.iterations)
    best["ratio"] = best["backward_s"] / best["forward_s"]
    return best


def gradient_errors(seeds: int) -> list[dict]:
    sk = kp.load_skeleton("kinepose19", dtype=torch.float64)
    pts = clip(sk, 10, torch.float64, "cpu", seed=3)
    modes = [("implicit, exact Hessian", dict()),
             ("implicit, Gauss-Newton Hessian", dict(hessian="gauss-newton")),
             ("unroll K=1", dict(backward="unroll", unroll_steps=1)),
             ("unroll K=5", dict(backward="unroll", unroll_steps=5)),
             ("unroll K=20", dict(backward="unroll", unroll_steps=20)),
             ("none", dict(backward="none"))]
    rows = []
    for name, kw in modes:
        layer = kp.KinePoseLayer(sk, LayerOptions(**kw))
        errs = []
        for s in range(seeds):
            g = torch.Generator().manual_seed(s)
            x = pts.clone().requires_grad_()
            res = layer(x)
            wp = torch.randn(res.params.shape, generator=g, dtype=torch.float64)
            wr = torch.randn(res.global_rotations.shape, generator=g, dtype=torch.float64)

            def out(r, wp=wp, wr=wr):
                return (r.params * wp).sum() + (r.global_rotations * wr).sum()

            val = out(res)
            if val.requires_grad:
                val.backward()
            grad = x.grad if x.grad is not None else torch.zeros_like(pts)
            d = torch.randn(pts.shape, generator=g, dtype=torch.float64)
            h = 1e-6
            with torch.no_grad():
                fd = float((out(layer(pts + h * d)) - out(layer(pts - h * d))) / (2 * h))
            errs.append(abs(fd - float((grad * d).sum())) / abs(fd))
        rows.append({"mode": name, "max_rel_error": max(errs), "errors": errs})
        print(f"  {name}: max relative error {max(errs):.2e}", flush=True)
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = config_parser("bench_layer", __doc__.split("\n")[0])
    ap.add_argument("--frames", default="30,300,900")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--unroll-steps", type=int, default=5)
    ap.add_argument("--fd-seeds", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--skip-accuracy", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    dev = torch.device(args.device)
    info = machine_line()
    print(info, flush=True)
    sk = kp.load_skeleton("kinepose19", dtype=torch.float32).to(dev)
    variants = [("implicit", dict()), ("implicit, newton_steps=0", dict(newton_steps=0)),
                (f"unroll K={args.unroll_steps}",
                 dict(backward="unroll", unroll_steps=args.unroll_steps))]
    timing = []
    for frames in [int(f) for f in str(args.frames).split(",") if f]:
        pts = clip(sk, frames, torch.float32, dev)
        for name, kw in variants:
            layer = kp.KinePoseLayer(sk, LayerOptions(num_threads=args.threads, **kw))
            r = time_layer(layer, pts, args.repeat)
            r.update(frames=frames, backward=name)
            timing.append(r)
            print(f"  T={frames} {name}: forward {r['forward_s']:.3f} s, backward "
                  f"{r['backward_s']:.3f} s ({r['ratio']:.2f}x), peak {r['peak_mib']:.0f} MiB",
                  flush=True)
    head = ["T", "backward", "forward s", "backward s", "backward / forward",
            "ms / frame (fwd+bwd)", "peak MiB"]
    body = [[r["frames"], r["backward"], f"{r['forward_s']:.3f}", f"{r['backward_s']:.3f}",
             f"{r['ratio']:.2f}", f"{1e3 * (r['forward_s'] + r['backward_s']) / r['frames']:.2f}",
             f"{r['peak_mib']:.0f}"] for r in timing]
    text = f"{info}\n\n" + md_table(head, body)
    acc = []
    if not args.skip_accuracy:
        print("gradient vs central differences (float64, kinepose19, 10 frames):", flush=True)
        acc = gradient_errors(args.fd_seeds)
        text += "\n\n" + md_table(["backward", "max relative error vs FD"],
                                  [[a["mode"], f"{a['max_rel_error']:.1e}"] for a in acc])
    print(text)
    opts = {k: v if isinstance(v, (int, float, str, bool, type(None))) else str(v)
            for k, v in vars(args).items()}
    out = {"machine": info, "args": opts, "timing": timing, "accuracy": acc}
    write_json(OUT / "bench_layer.json", out)
    write_text(OUT / "bench_layer.md", text + "\n")
    return out


if __name__ == "__main__":
    main()
