"""Fast motion: a still stance then a fast swing of bent arms (issue 11, "fast motion").

Clips of :func:`kinepose_torch.eval.fast_motion.fast_motion_clips` (kinepose19, a 20-frame
stance, a swing whose fastest forearm step is 40 deg/frame with the elbows bent 30-80 deg,
a follow-through; seeded), optionally with i.i.d. keypoint noise (mm RMS per coordinate),
fitted by ``KinePose.fit`` in:

* ``frame`` — frame mode (each frame alone: no temporal term);
* ``sequence`` — the default whole-sequence fit (adaptive temporal weights with the local
  motion scale, :mod:`kinepose_torch.ik.temporal_weights`);
* ``sequence, no local scale`` — the same with ``temporal_weights.LOCAL_SIGMAS = inf``
  (the adaptive weighting before the local motion scale: one clip-wide motion scale);
* ``paper`` — ``temporal="paper"`` (Eq. 8/10, uniform lambda over the clip's median step).

Per phase (stance / swing): link error = angle between the fitted and the ground-truth
(noise-free) link directions, degrees, for the forearms and the upper arms (mean and max
over frames and sides) and all local links; MPJAS against the ground truth (global
orientations of the 14 reoriented joints), degrees.

    python experiments/fast_motion.py [--clips 4] [--noise 0,10,20] [--seed 0]
                                      [--out experiments/results]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json, write_text  # noqa: E402

import kinepose_torch.ik.temporal_weights as tw  # noqa: E402
from kinepose_torch import KinePose, load_skeleton  # noqa: E402
from kinepose_torch.core.rotations import angle_between, geodesic_angle  # noqa: E402
from kinepose_torch.eval.fast_motion import fast_motion_clips  # noqa: E402
from kinepose_torch.ik.options import FitOptions  # noqa: E402

CONFIGS = {"frame": FitOptions(mode="frame"), "sequence": FitOptions(),
           "sequence, no local scale": FitOptions(), "paper": FitOptions(temporal="paper")}
SEGMENTS = {"forearm": (("ElbowL", "WristL"), ("ElbowR", "WristR")),
            "upper arm": (("ShoulderL", "ElbowL"), ("ShoulderR", "ElbowR"))}


@contextmanager
def _local_scale(on: bool):
    old = tw.LOCAL_SIGMAS
    tw.LOCAL_SIGMAS = old if on else math.inf
    try:
        yield
    finally:
        tw.LOCAL_SIGMAS = old


def _link_error(sk, pos: torch.Tensor, gt: torch.Tensor, pairs) -> torch.Tensor:
    """``(S, T, len(pairs))`` degrees between fitted and GT links."""
    out = []
    for a, b in pairs:
        ia, ib = sk.index(a), sk.index(b)
        out.append(angle_between(pos[..., ib, :] - pos[..., ia, :],
                                 gt[..., ib, :] - gt[..., ia, :]))
    return torch.rad2deg(torch.stack(out, -1))


def evaluate(sk, res, clips) -> dict:
    pos = res.positions.to(torch.float64)
    gt = clips.gt_positions
    local = [(sk.joint_names[a], sk.joint_names[b]) for a, b in sk.local_pairs.tolist()]
    ang = torch.rad2deg(geodesic_angle(res.global_rotations.to(torch.float64),
                                       clips.gt_global_rotations))
    ang = ang[..., sk.reoriented_joints]  # (S, T, 14)
    row = {}
    for phase, code in (("stance", 0), ("swing", 1)):
        sel = clips.phase == code
        for seg, pairs in SEGMENTS.items():
            e = _link_error(sk, pos, gt, pairs)[sel]
            row[f"{seg} {phase} mean"] = float(e.mean())
            row[f"{seg} {phase} max"] = float(e.max())
        row[f"links {phase}"] = float(_link_error(sk, pos, gt, local)[sel].mean())
        row[f"MPJAS {phase}"] = float(ang[sel].mean())
    return row


def run(noise_mm: list[float], n_clips: int, seed: int, log) -> list[dict]:
    sk64 = load_skeleton("kinepose19", dtype=torch.float64)
    model = KinePose(load_skeleton("kinepose19", dtype=torch.float32))
    rows = []
    for mm in noise_mm:
        clips = fast_motion_clips(sk64, torch.Generator().manual_seed(seed), clips=n_clips,
                                  noise_std=mm / 1000.0)
        peak = math.degrees(float(clips.forearm_step.amax(-1).mean()))
        for name, opts in CONFIGS.items():
            with _local_scale(name != "sequence, no local scale"):
                t0 = time.perf_counter()
                res = model.fit(clips.keypoints.to(torch.float32), options=opts)
                dt = time.perf_counter() - t0
            row = {"noise_mm": mm, "config": name, "peak_forearm_step_deg": peak,
                   "time_s": dt, **evaluate(sk64, res, clips)}
            rows.append(row)
            log(f"{mm:5.1f} mm {name:24s} forearm swing {row['forearm swing mean']:6.2f} "
                f"(max {row['forearm swing max']:6.2f})  MPJAS swing {row['MPJAS swing']:5.2f}"
                f" stance {row['MPJAS stance']:5.2f}  ({dt:.1f} s)")
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=4)
    ap.add_argument("--noise", default="0,10,20", help="i.i.d. noise RMS per coordinate, mm")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="experiments/results/")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    info = machine_info()
    print(machine_line(info), flush=True)
    rows = run([float(x) for x in args.noise.split(",")], args.clips, args.seed,
               lambda m: print(m, flush=True))
    table = md_table(
        ["noise (mm)", "fit", "forearm swing mean / max (deg)", "upper arm swing mean / max",
         "links stance", "MPJAS swing", "MPJAS stance"],
        [[r["noise_mm"], r["config"],
          f"{r['forearm swing mean']:.2f} / {r['forearm swing max']:.2f}",
          f"{r['upper arm swing mean']:.2f} / {r['upper arm swing max']:.2f}",
          f"{r['links stance']:.2f}", f"{r['MPJAS swing']:.2f}", f"{r['MPJAS stance']:.2f}"]
         for r in rows])
    print(table)
    out = Path(args.out)
    result = {"machine": info, "rows": rows, "args": vars(args)}
    write_json(out / "fast_motion.json", result)
    write_text(out / "fast_motion.md", f"Machine: {machine_line(info)}\n\n{table}")
    return result


if __name__ == "__main__":
    main()
