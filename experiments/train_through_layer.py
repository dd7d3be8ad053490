"""Train a small keypoint refiner through the differentiable KinePose layer.

A temporal 1-D convolution refines noisy synthetic H36M-17 keypoints (the paper's protocol,
Gaussian keypoint noise; 96 training and 12 held-out 30-frame clips). It is first trained
with the data term alone (``|refined - clean|^2``, cheap, ``--pretrain`` steps); then two
copies are fine-tuned for ``--steps`` steps from there, with the data term alone and with
the data term plus ``beta * plausibility_loss(refined)`` through a frame-mode
:class:`~kinepose_torch.KinePoseLayer` (implicit backward).

Downstream accuracy: ``KinePose.fit`` (sequence mode, inference defaults) on held-out clips'
refined keypoints, MPJAS vs ground truth (rad per joint), beside the unrefined input.

    python experiments/train_through_layer.py [--steps 15] [--pretrain 300] [--beta 0.05]
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import torch
from torch import nn

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.synthetic import generate_sequences
from kinepose_torch.ik.options import LayerOptions

try:
    from common import config_parser, machine_line, md_table, write_json, write_text
except ImportError:  # run from the repository root
    from experiments.common import (
        config_parser,
        machine_line,
        md_table,
        write_json,
        write_text,
    )

OUT = Path(__file__).resolve().parent / "results"


class Refiner(nn.Module):
    """Residual temporal conv net: ``(B, T, 17, 3) -> (B, T, 17, 3)``, root-relative."""

    def __init__(self, k: int = 17, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(nn.Conv1d(3 * k, hidden, 5, padding=2), nn.ReLU(),
                                 nn.Conv1d(hidden, 3 * k, 5, padding=2))
        nn.init.zeros_(self.net[2].weight)
        nn.init.zeros_(self.net[2].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, k, _ = x.shape
        rel = x - x[:, :, :1]
        dx = self.net(rel.reshape(b, t, 3 * k).transpose(1, 2)).transpose(1, 2)
        return x + 0.1 * dx.reshape(b, t, k, 3)


def make_data(sk, noise: float, seed: int, per_speed: int):
    clean = generate_sequences(sk, ("a", "b", "c"), per_speed, frames=30, seed=seed,
                               dtype=torch.float32)
    g = torch.Generator().manual_seed(seed + 100)
    noisy = clean.keypoints + noise * torch.randn(clean.keypoints.shape, generator=g)
    return clean, noisy


def downstream(sk, clean, pts: torch.Tensor) -> float:
    with torch.no_grad():
        res = kp.KinePose(sk).fit(pts)
    return float(mpjas(res.global_rotations, clean.gt_global_rotations, skeleton=sk))


def train(model: Refiner, layer, clean, noisy, steps: int, beta: float, lr: float,
          batch: int, seed: int) -> tuple[Refiner, list, float]:
    """``steps`` Adam steps of ``|refined - clean|^2 (+ beta * plausibility)`` on a copy."""
    model = copy.deepcopy(model)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    g = torch.Generator().manual_seed(seed)
    log = []
    t0 = time.perf_counter()
    for _ in range(steps):
        idx = torch.randperm(noisy.shape[0], generator=g)[:batch]
        out = model(noisy[idx])
        data = ((out - clean.keypoints[idx]) ** 2).sum(-1).mean()
        loss, plaus = data, torch.zeros(())
        if beta > 0:
            plaus = layer.plausibility_loss(out).mean()
            loss = data + beta * plaus
        opt.zero_grad()
        loss.backward()
        opt.step()
        log.append((float(data.detach()), float(plaus.detach())))
    return model, log, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> dict:
    ap = config_parser("train_through_layer", __doc__.split("\n")[0])
    ap.add_argument("--pretrain", type=int, default=300)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--noise", type=float, default=0.03, help="keypoint noise std, m")
    ap.add_argument("--beta", type=float, default=0.05, help="weight of the plausibility loss")
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--train-per-speed", type=int, default=16,
                    help="bent clips per speed of the training set (x 3 speeds x 2 twins)")
    args = ap.parse_args(argv)
    opts = {k: v if isinstance(v, (int, float, str, bool, type(None))) else str(v)
            for k, v in vars(args).items()}
    torch.set_num_threads(args.threads)
    sk = kp.load_skeleton("kinepose19", dtype=torch.float32)
    train_clean, train_noisy = make_data(sk, args.noise, args.seed, args.train_per_speed)
    test_clean, test_noisy = make_data(sk, args.noise, args.seed + 1, per_speed=2)  # 12 clips
    layer = kp.KinePoseLayer(sk, LayerOptions(mode="frame", max_iter=50))

    def evaluate(model: Refiner | None) -> tuple[float, float]:
        with torch.no_grad():
            pts = test_noisy if model is None else model(test_noisy)
            return (float(layer.plausibility_loss(pts).mean()),
                    downstream(sk, test_clean, pts))

    torch.manual_seed(args.seed)
    pre, _, pre_s = train(Refiner(), layer, train_clean, train_noisy, args.pretrain, 0.0,
                          args.lr, args.batch, args.seed)
    rows, out = [], {"machine": machine_line(), "args": opts, "variants": {}}
    plaus0, base = evaluate(None)
    rows.append(["unrefined noisy input", "-", f"{plaus0:.4f}", f"{base:.4f}", "1.00"])
    plaus1, err1 = evaluate(pre)
    rows.append([f"data term, {args.pretrain} steps", f"{pre_s:.1f}", f"{plaus1:.4f}",
                 f"{err1:.4f}", f"{err1 / base:.2f}"])
    out["variants"]["unrefined"] = {"mpjas": base, "plausibility": plaus0}
    out["variants"]["pretrained"] = {"mpjas": err1, "plausibility": plaus1, "train_s": pre_s}
    for name, beta in (("+ data term", 0.0), ("+ data term + plausibility", args.beta)):
        model, log, secs = train(pre, layer, train_clean, train_noisy, args.steps, beta,
                                 args.lr, args.batch, args.seed + 1)
        plaus, err = evaluate(model)
        label = f"{name}, {args.steps} more steps"
        rows.append([label, f"{secs:.1f}", f"{plaus:.4f}", f"{err:.4f}", f"{err / base:.2f}"])
        out["variants"][label] = {"mpjas": err, "plausibility": plaus, "train_s": secs,
                                  "log": log}
        print(f"{label}: {secs:.1f} s, test plausibility {plaus:.4f}, MPJAS {err:.4f}",
              flush=True)
    table = md_table(["variant", "train s", "test plausibility (rad)", "MPJAS (rad)",
                      "vs unrefined"], rows)
    print(machine_line())
    print(table)
    write_json(OUT / "train_through_layer.json", out)
    write_text(OUT / "train_through_layer.md", f"{machine_line()}\n\n{table}\n")
    return out


if __name__ == "__main__":
    main()
