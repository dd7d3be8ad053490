"""Train a small keypoint refiner through the differentiable KinePose layer.

A temporal 1-D convolution refines noisy synthetic H36M-17 keypoints (the paper's protocol,
Gaussian keypoint noise). Each variant trains for the same steps from the same init:

* ``supervised``: data term only, ``|refined - clean|^2`` (MSE to the noise-free keypoints);
* ``supervised + plausibility``: plus ``beta * plausibility_loss(refined)`` through a
  frame-mode :class:`~kinepose_torch.KinePoseLayer` (implicit backward);
* ``self-supervised``: no clean keypoints: ``|refined - noisy|^2`` + the plausibility loss
  (without it the refiner has nothing to learn but the identity).

Downstream accuracy: ``KinePose.fit`` (sequence mode, inference defaults) on held-out clips'
refined keypoints, MPJAS vs ground truth (rad per joint), beside the unrefined input.

    python experiments/train_through_layer.py [--steps 40] [--noise 0.03] [--beta 0.05]
"""

from __future__ import annotations

import time
from pathlib import Path

import torch
from torch import nn

import kinepose_torch as kp
from kinepose_torch.eval.metrics import mpjas
from kinepose_torch.eval.synthetic import generate_sequences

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


def train(variant: str, sk, layer, clean, noisy, steps: int, beta: float, lr: float,
          batch: int, seed: int):
    torch.manual_seed(seed)
    model = Refiner()
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    g = torch.Generator().manual_seed(seed)
    target = clean.keypoints if variant.startswith("supervised") else noisy
    use_layer = "plausibility" in variant or variant == "self-supervised"
    log = []
    for _ in range(steps):
        idx = torch.randperm(noisy.shape[0], generator=g)[:batch]
        out = model(noisy[idx])
        data = ((out - target[idx]) ** 2).sum(-1).mean()
        loss = data
        plaus = torch.zeros(())
        if use_layer:
            plaus = layer.plausibility_loss(out).mean()
            loss = data + beta * plaus
        opt.zero_grad()
        loss.backward()
        opt.step()
        log.append((float(data), float(plaus)))
    return model, log


def main(argv: list[str] | None = None) -> dict:
    ap = config_parser("train_through_layer", __doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--noise", type=float, default=0.03, help="keypoint noise std, m")
    ap.add_argument("--beta", type=float, default=0.05, help="weight of the plausibility loss")
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    sk = kp.load_skeleton("kinepose19", dtype=torch.float32)
    train_clean, train_noisy = make_data(sk, args.noise, args.seed, per_speed=4)   # 24 clips
    test_clean, test_noisy = make_data(sk, args.noise, args.seed + 1, per_speed=2)  # 12 clips
    layer = kp.KinePoseLayer(sk, mode="frame", max_iter=50)
    rows, out = [], {"machine": machine_line(), "args": vars(args), "variants": {}}
    base = downstream(sk, test_clean, test_noisy)
    rows.append(["unrefined noisy input", "-", "-", f"{base:.4f}", "1.00"])
    out["variants"]["unrefined"] = {"mpjas": base}
    for variant in ("supervised", "supervised + plausibility", "self-supervised"):
        t0 = time.perf_counter()
        model, log = train(variant, sk, layer, train_clean, train_noisy, args.steps,
                           args.beta, args.lr, args.batch, args.seed)
        secs = time.perf_counter() - t0
        with torch.no_grad():
            refined = model(test_noisy)
            plaus = float(kp.KinePoseLayer(sk, mode="frame", max_iter=50)
                          .plausibility_loss(refined).mean())
        err = downstream(sk, test_clean, refined)
        rows.append([variant, f"{secs:.1f}", f"{plaus:.4f}", f"{err:.4f}", f"{err / base:.2f}"])
        out["variants"][variant] = {"mpjas": err, "train_s": secs, "test_plausibility": plaus,
                                    "log": log}
        print(f"{variant}: {secs:.1f} s, test plausibility {plaus:.4f}, MPJAS {err:.4f}",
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
