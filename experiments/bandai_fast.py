"""Real fast motion: does the temporal term hold a bent limb back? (Bandai mocap clips)

Clips: the Bandai-Namco Research Motion Dataset 1 (``../shared/data/bandai``, 169 BVH clips,
30 fps, CC BY-NC 4.0: read here, never copied into the repository). Each clip's joint
positions (position channels read as the joints' translations) become keypoints of the
default chain's layout (H36M-17 through the ``bandai`` format: Y up, cm -> the skeleton
frame, metres), then lifter-like noise is added (:func:`kinepose_torch.eval.noise.
keypoint_noise` ``"lifter"``: per keypoint a bias, a smooth drift of 10-frame correlation and
jitter, each a third of the variance; ``--noise`` mm RMS per coordinate; a generator seeded
per clip from ``--seed`` and the clip's name, so a subset sees the same noise as the full
run). The chain (``--chain``, default the file pipeline's default for H36M-17 keypoints) is
scaled to the subject from the noisy keypoints, then fitted three ways with options objects:

* ``default``: ``FitOptions()`` (whole-sequence LM, adaptive temporal weights, the guard);
* ``frame``: ``FitOptions(mode="frame")`` (each frame alone; the reference);
* ``paper``: ``FitOptions(temporal="paper")`` (the paper's uniform temporal term).

Per clip:

* the 10-degree rule (:mod:`kinepose_torch.eval.limb_excess`): limb-frames (4 limbs) where
  the noisy keypoints bend the limb > 30 deg and the fit's limb ends > 10 deg further from
  the keypoints' links than the frame fit's, for ``default`` and ``paper``, and the worst
  such excess;
* error against the truth: mean angle between the fitted and the clean (noise-free) links,
  degrees: the 8 limb links over all frames, and over the fast frames (frames where a limb
  link of the truth turns > ``--fast-deg`` per frame).

A run over all clips takes minutes (``nice -n 5``). Fast-motion subset::

    python experiments/bandai_fast.py --motions punch,slash,dance-short,dash,run

    python experiments/bandai_fast.py [--motions all] [--noise 20] [--seed 0]
        [--chain NAME] [--max-clips N] [--data ../shared/data] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import torch

import kinepose_torch as kp
from kinepose_torch.core.rotations import angle_between
from kinepose_torch.eval.limb_excess import (
    BENT_DEG,
    EXCESS_DEG,
    bent_limb_excess,
    limb_joints,
    limb_link_error,
)
from kinepose_torch.eval.noise import keypoint_noise
from kinepose_torch.ik.options import FitOptions
from kinepose_torch.io.bvh_keypoints import read_bvh_points
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, load_keypoint_format, to_canonical
from kinepose_torch.keypoints.reference_frames import to_skeleton_frame
from kinepose_torch.keypoints.scaling import scale_skeleton
from kinepose_torch.pipeline.fit import default_skeleton

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json, write_text  # noqa: E402

FITS = {"default": FitOptions(), "frame": FitOptions(mode="frame"),
        "paper": FitOptions(temporal="paper")}
FAST_MOTIONS = ("punch", "slash", "dance-short", "dash", "run")


def shared_data() -> Path:
    """The first ``shared/data`` folder above this file (worktrees sit one level deeper)."""
    for up in Path(__file__).resolve().parents:
        if (up / "shared" / "data").is_dir():
            return up / "shared" / "data"
    return Path("../shared/data")


def motion_of(path: Path) -> str:
    """``dash_angry_001.bvh`` -> ``dash``."""
    return path.stem.split("_")[0]


def load_clip(path: Path) -> tuple[np.ndarray, float]:
    """A Bandai BVH as H36M-17 keypoints ``(T, 17, 3)`` in the skeleton frame (metres), fps."""
    fmt = load_keypoint_format("bandai")
    pts, _, names, meta = read_bvh_points(path, fmt)
    pts = pts[:, [names.index(n) for n in fmt.keypoints]]
    pts = to_skeleton_frame(pts, fmt=fmt, units="cm", check=False)
    return to_canonical(pts, fmt), float(meta["fps"])


def clip_paths(data: Path, motions: str, max_clips: int | None) -> list[Path]:
    folder = data / "bandai"
    paths = sorted(folder.glob("*.bvh"))
    if motions != "all":
        want = {m.strip() for m in motions.split(",")}
        paths = [p for p in paths if motion_of(p) in want]
    return paths[:max_clips] if max_clips else paths


def fast_frames(clean: torch.Tensor, sk: kp.Skeleton, targets: torch.Tensor,
                fast_deg: float) -> torch.Tensor:
    """``(T,)`` bool: a limb link of the truth turns more than ``fast_deg`` into or out of
    the frame."""
    idx = targets[limb_joints(sk)]
    links = torch.cat([clean[:, idx[:, 1]] - clean[:, idx[:, 0]],
                       clean[:, idx[:, 2]] - clean[:, idx[:, 1]]], 1)  # (T, 2L, 3)
    step = torch.rad2deg(angle_between(links[1:], links[:-1])).amax(-1)  # (T-1,)
    fast = torch.zeros(clean.shape[0], dtype=torch.bool)
    fast[1:] |= step > fast_deg
    fast[:-1] |= step > fast_deg
    return fast


def measure_clip(path: Path, chain: str, noise_mm: float, seed: int, fast_deg: float) -> dict:
    can, fps = load_clip(path)
    clean = torch.as_tensor(can, dtype=torch.float64)
    g = torch.Generator().manual_seed(seed * 1_000_003 + zlib.crc32(path.stem.encode()))
    noisy = clean + keypoint_noise(clean, noise_mm / 1000.0, "lifter", g)
    cfg, _ = scale_skeleton(chain, noisy.numpy(), "h36m17", units="m")
    sk = kp.Skeleton(cfg, dtype=torch.float32)
    targets = sk.target_indices(list(CANONICAL_NAMES))
    model = kp.KinePose(sk)
    x = noisy.to(torch.float32)
    res, secs = {}, {}
    for name, opts in FITS.items():
        t0 = time.perf_counter()
        res[name] = model.fit(x, keypoint_format="h36m17", options=opts)
        secs[name] = time.perf_counter() - t0
    pos = {k: r.positions.to(torch.float64) for k, r in res.items()}
    fast = fast_frames(clean, sk, targets, fast_deg)
    row: dict = {"clip": path.stem, "motion": motion_of(path), "frames": int(clean.shape[0]),
                 "fps": fps, "fast_frames": int(fast.sum()), "time_s": secs}
    for name in ("default", "paper"):
        ex = bent_limb_excess(pos[name], pos["frame"], noisy, sk, targets)
        viol = ex.violations()
        # the same limb-frames against the truth: held back (further from the true links
        # too) or smoothing the noise (closer to the truth than the frame fit)
        truth_ex = (limb_link_error(pos[name], clean, sk, targets)
                    - limb_link_error(pos["frame"], clean, sk, targets)).amax(-1)
        held = viol & (truth_ex > math.radians(EXCESS_DEG))
        row[name] = {"violations": int(viol.sum()), "worst_excess_deg": ex.worst_deg(),
                     "violations_held_back": int(held.sum()),
                     "violations_closer_to_truth": int((viol & (truth_ex < 0)).sum()),
                     "violating_frames": viol.any(-1).nonzero().flatten().tolist()[:50]}
        if name == "default":
            row["bent_limb_frames"] = int(ex.bent.sum())
            row["violations_per_limb"] = dict(zip(ex.names, viol.sum(0).tolist(), strict=True))
    for name in FITS:
        err = torch.rad2deg(limb_link_error(pos[name], clean, sk, targets))  # (T, L, 2)
        row[name] = {
            **row.get(name, {}), "truth_error_deg": float(err.mean()),
            "truth_error_fast_deg": float(err[fast].mean()) if bool(fast.any()) else math.nan,
            "stop_reason": str(res[name].stop_reason) if res[name].stop_reason is not None
            else None}
    return row


def summarise(rows: list[dict]) -> list[list]:
    """Per motion: clips, frames, violations, worst, frame-weighted errors."""
    out = []
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["motion"], []).append(r)
    groups["all"] = rows
    for motion, rs in groups.items():
        n = sum(r["frames"] for r in rs)

        def werr(fit: str, key: str = "truth_error_deg", rs=rs, n=n) -> float:
            return sum(r[fit][key] * r["frames"] for r in rs) / n

        wins = sum(r["default"]["truth_error_deg"] <= r["frame"]["truth_error_deg"] for r in rs)
        out.append([motion, len(rs), n, sum(r["bent_limb_frames"] for r in rs),
                    sum(r["default"]["violations"] for r in rs),
                    f"{max(r['default']['worst_excess_deg'] for r in rs):.1f}",
                    sum(r["paper"]["violations"] for r in rs),
                    f"{werr('default'):.2f} / {werr('frame'):.2f} / {werr('paper'):.2f}",
                    f"{wins}/{len(rs)}"])
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--motions", default="all",
                    help="comma-separated motions (punch, dash, ...) or 'all'")
    ap.add_argument("--noise", type=float, default=20.0, help="mm RMS per coordinate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chain", default=None,
                    help="chain name or YAML (default: the file pipeline's for H36M-17)")
    ap.add_argument("--fast-deg", type=float, default=15.0,
                    help="a frame is fast where a true limb link turns more per frame")
    ap.add_argument("--max-clips", type=int, default=None)
    ap.add_argument("--data", type=Path, default=None, help="the shared data folder")
    ap.add_argument("--out", default="experiments/results/")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    chain = args.chain or default_skeleton("h36m17")
    paths = clip_paths(args.data or shared_data(), args.motions, args.max_clips)
    if not paths:
        raise SystemExit("no Bandai clips found (need ../shared/data/bandai)")
    info = machine_info()
    print(machine_line(info), flush=True)
    print(f"{len(paths)} clips, chain {chain}, lifter-like noise {args.noise:g} mm, seed "
          f"{args.seed}; rule: bent > {BENT_DEG:g} deg, excess > {EXCESS_DEG:g} deg", flush=True)
    rows = []
    t0 = time.perf_counter()
    for p in paths:
        r = measure_clip(p, chain, args.noise, args.seed, args.fast_deg)
        rows.append(r)
        d, f, pa = r["default"], r["frame"], r["paper"]
        print(f"{r['clip']:28s} T={r['frames']:5d} bent {r['bent_limb_frames']:5d}  "
              f"violations default {d['violations']:3d} (worst {d['worst_excess_deg']:6.1f}, "
              f"held back {d['violations_held_back']:3d}) "
              f"paper {pa['violations']:3d}  truth err default/frame/paper "
              f"{d['truth_error_deg']:5.2f} / {f['truth_error_deg']:5.2f} / "
              f"{pa['truth_error_deg']:5.2f}  fast {d['truth_error_fast_deg']:5.2f} / "
              f"{f['truth_error_fast_deg']:5.2f} / {pa['truth_error_fast_deg']:5.2f}  "
              f"({sum(r['time_s'].values()):.1f} s)", flush=True)
    wall = time.perf_counter() - t0
    table = md_table(["motion", "clips", "frames", "bent limb-frames", "violations (default)",
                      "worst excess (deg)", "violations (paper)",
                      "limb error vs truth default / frame / paper (deg)",
                      "clips default <= frame"], summarise(rows))
    print(table)
    print(f"wall {wall:.0f} s")
    out = Path(args.out)
    result = {"machine": info, "args": {k: str(v) for k, v in vars(args).items()},
              "chain": chain, "wall_s": wall, "clips": rows}
    write_json(out / "bandai_fast.json", result)
    write_text(out / "bandai_fast.md", f"Machine: {machine_line(info)}\n\n{table}")
    return result


if __name__ == "__main__":
    main()
