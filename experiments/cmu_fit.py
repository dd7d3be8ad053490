"""CMU motion capture (``../shared/data/cmu_01_01.bvh``) through kinepose_torch.

1. Retargeting: the file's joint positions as keypoints (``configs/keypoints/cmu_bvh.yaml``
   maps them onto H36M-17), fitted with the KinePose chain (subject-scaled), exported to BVH
   and re-parsed.
2. Self-fit: the CMU skeleton itself (``skeleton_from_bvh``, full ROMs) fitted to its own
   joint positions; the fitted local rotations against the file's, split into swing (the
   link direction) and twist (about the link), per joint.

Prints a table, writes JSON (and the BVH) to ``--out``.

    python experiments/cmu_fit.py [--frames 2752] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import link_direction_error, link_twist_axes, swing_twist_error
from kinepose_torch.io import read_bvh, skeleton_from_bvh, write_bvh
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, joint_points, to_canonical
from kinepose_torch.keypoints.reference_frames import to_skeleton_frame
from kinepose_torch.keypoints.scaling import scale_skeleton

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu_01_01.bvh"
CMU_UNIT_M = 0.056444  # metres per CMU BVH unit (1/0.45 inch)


def retarget(motion, frames: int, out: Path, method: str) -> dict:
    """Fit the KinePose chain to the CMU joint positions and export BVH."""
    fmt = kp.load_keypoint_format("cmu_bvh")
    pos = motion.joint_positions()[:frames] * CMU_UNIT_M
    pts = to_skeleton_frame(pos, fmt=fmt, units="m")
    sk = kp.load_skeleton("kinepose19", dtype=torch.float32)
    cfg, report = scale_skeleton(sk, pts, fmt, units="m")
    sk = kp.Skeleton(cfg, dtype=torch.float32)
    kpt = torch.as_tensor(pts, dtype=torch.float32)
    res = {}
    for mode in ("frame", "sequence"):
        fit = kp.KinePose(sk).fit(kpt, keypoint_format=fmt, mode=mode, method=method)
        canon = to_canonical(kpt, fmt)
        err = link_direction_error(fit.positions, canon, sk,
                                   sk.target_indices(list(CANONICAL_NAMES)))
        res[mode] = {"fit_s": fit.time_s, "fps": fit.fps,
                     "link_error_deg_mean": float(err.mean()),
                     "link_error_deg_median": float(err.median()),
                     "frame_loss_deg_mean": math.degrees(float(fit.frame_loss.mean()))}
    root = joint_points(sk, kpt, fmt)[:, 0]
    path = out / "cmu_01_01_kinepose19.bvh"
    write_bvh(path, sk, fps=motion.fps, params=fit.params, root_positions=root, overwrite=True)
    back = read_bvh(path)
    res["bvh"] = {"path": str(path), "frames": back.num_frames, "joints": back.num_joints}
    res["scaling"] = report.as_dict() if hasattr(report, "as_dict") else str(report)
    return res


def self_fit(motion, frames: int, method: str) -> dict:
    """Fit the CMU skeleton to its own joint positions; swing / twist error per joint."""
    cfg = skeleton_from_bvh(motion)
    sk = kp.Skeleton(cfg, dtype=torch.float64)
    pos = torch.as_tensor(motion.joint_positions()[:frames], dtype=torch.float64)
    t0 = time.perf_counter()
    fit = kp.KinePose(sk, keypoint_format=list(motion.joint_names)).fit(
        pos, keypoint_format=list(motion.joint_names), mode="frame", method=method)
    wall = time.perf_counter() - t0
    gt_local = torch.as_tensor(motion.local_rotations()[:frames], dtype=torch.float64)
    # our local rotation = rest-relative reorientation; the file's = L_j @ R_j
    pred_local = sk.rest_local_rotations @ fit.local_rotations
    axes = link_twist_axes(sk)
    swing, twist = swing_twist_error(pred_local, gt_local, axes)
    moving = [j for j in sk.reoriented_joints if sk.joint_children[j]
              and torch.linalg.norm(sk.rest_offsets[sk.joint_children[j][0]]) > 0]
    per_joint = {sk.joint_names[j]: {"swing_deg": math.degrees(float(swing[:, j].mean())),
                                     "twist_deg": math.degrees(float(twist[:, j].mean()))}
                 for j in moving}
    return {"joints": len(moving), "fit_s": wall, "fps": frames / wall,
            "frame_loss_deg_mean": math.degrees(float(fit.frame_loss.mean())),
            "swing_deg_mean": float(np.mean([v["swing_deg"] for v in per_joint.values()])),
            "twist_deg_mean": float(np.mean([v["twist_deg"] for v in per_joint.values()])),
            "per_joint": per_joint}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=None, help="first N frames (default all)")
    ap.add_argument("--method", default="lm")
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    if not DATA.is_file():
        print(f"skipped: {DATA} not found")
        return 0
    torch.set_num_threads(2)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    motion = read_bvh(DATA)
    frames = min(args.frames or motion.num_frames, motion.num_frames)
    result = {"machine": machine_info(), "frames": frames,
              "retarget": retarget(motion, frames, out, args.method),
              "self_fit": self_fit(motion, frames, args.method)}
    r, s = result["retarget"], result["self_fit"]
    print(f"CMU 01_01, {frames} frames ({motion.fps:.0f} Hz)")
    print("| fit | mode | fit s | frames/s | link-direction error (deg) |")
    print("|---|---|---|---|---|")
    for mode in ("frame", "sequence"):
        print(f"| kinepose19 (scaled) | {mode} | {r[mode]['fit_s']:.2f} | {r[mode]['fps']:.0f} | "
              f"{r[mode]['link_error_deg_mean']:.2f} |")
    print(f"| CMU skeleton self-fit | frame | {s['fit_s']:.2f} | {s['fps']:.0f} | "
          f"{s['frame_loss_deg_mean']:.3f} (L_frame) |")
    print(f"self-fit rotation error vs the file over {s['joints']} joints: swing "
          f"{s['swing_deg_mean']:.3f} deg, twist {s['twist_deg_mean']:.3f} deg")
    for name, v in s["per_joint"].items():
        print(f"  {name:<16} swing {v['swing_deg']:7.3f}  twist {v['twist_deg']:7.3f}")
    (out / "cmu_fit.json").write_text(json.dumps(result, indent=1, default=str))
    print(f"wrote {out / 'cmu_fit.json'} and {r['bvh']['path']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
