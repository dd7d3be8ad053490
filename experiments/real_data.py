"""Real clips through ``KinePose.fit``: ROMs, flips and gaps, before / after (issue 11).

Clips (``../shared/data``): the VideoPose3D H36M-17 output (900 frames, mm, Z up) and the
CMU motion-capture walk ``cmu_01_01.bvh`` (its joint positions as keypoints, ``--cmu-frames``
frames), each converted to the skeleton frame and the chain scaled to the subject.

Per clip and configuration (chain, temporal weighting, hard / soft ROMs), whole-sequence LM:

* link error: mean angle between the chain's and the keypoints' link directions, degrees;
* on bound: share of frames with a DOF on a ROM bound (hard ROMs), per DOF the worst;
* far jumps: joint-steps whose global rotation turns > 90 deg between two frames while the
  joint's keypoint links move < 45 deg (:func:`kinepose_torch.eval.metrics.far_jumps`);
* soft ROMs: how far outside its ROM each DOF went
  (:func:`~kinepose_torch.eval.metrics.rom_report`).

Gaps (VideoPose3D): single NaN frames, a run of 10, 5 frames at each end and 10 % of the
keypoints at random removed; the fit bridges them (``observed`` mask) and is compared with the
fit of the complete clip: link error on the observed frames, the bridged frames' joint
rotations against the complete fit (MPJAS, degrees).

    python experiments/real_data.py [--cmu-frames 600] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import (
    far_jumps,
    frames_on_bound,
    link_direction_error,
    mpjas,
    rom_report,
)
from kinepose_torch.ik.options import FitOptions
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, to_canonical
from kinepose_torch.keypoints.reference_frames import to_skeleton_frame
from kinepose_torch.keypoints.scaling import scale_skeleton

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CMU_UNIT_M = 0.056444  # metres per CMU BVH unit (1/0.45 inch)
F32 = torch.float32


def load_clips(cmu_frames: int) -> dict:
    clips = {}
    vp = DATA / "videopose3d_h36m17.npy"
    if vp.exists():
        fmt = kp.load_keypoint_format("h36m17")
        clips["videopose3d"] = (to_skeleton_frame(np.load(vp), fmt=fmt, units="mm"), fmt)
    cmu = DATA / "cmu_01_01.bvh"
    if cmu.exists():
        from kinepose_torch.io import read_bvh

        fmt = kp.load_keypoint_format("cmu_bvh")
        pos = read_bvh(cmu).joint_positions()[:cmu_frames] * CMU_UNIT_M
        clips["cmu_01_01"] = (to_skeleton_frame(pos, fmt=fmt, units="m"), fmt)
    return clips


def subject(chain: str, pts, fmt):
    sk = kp.load_skeleton(chain, dtype=F32)
    cfg, _ = scale_skeleton(sk, pts, fmt, units="m")
    return kp.Skeleton(cfg, dtype=F32)


def evaluate(sk, res, kpt, fmt) -> dict:
    canon = to_canonical(kpt, fmt)
    names = list(CANONICAL_NAMES)
    err = link_direction_error(res.positions, canon, sk, sk.target_indices(names))
    on = frames_on_bound(res.params, sk)
    lo, hi = sk.lower.to(res.params), sk.upper.to(res.params)
    at = ((res.params - lo).abs() < 1e-4) | ((hi - res.params).abs() < 1e-4)
    jumps = far_jumps(res.global_rotations, canon, sk, sk.target_indices(names))
    worst = sorted(zip(sk.param_names, on.tolist(), strict=True), key=lambda t: -t[1])[:3]
    return {"link_error_deg": float(err.mean()),
            "frames_on_bound_pct": 100 * float(at.any(-1).to(torch.float64).mean()),
            "worst_on_bound": [(n, round(100 * v, 1)) for n, v in worst],
            "far_jumps": int(jumps.sum()), "fit_s": res.time_s}


def configurations() -> list[tuple[str, str, dict]]:
    return [("before: kinepose19, paper weighting", "kinepose19",
             {"temporal": "paper", "root_temporal": "vector"}),
            ("kinepose19, adaptive (default)", "kinepose19", {}),
            ("kinepose19_adult, adaptive", "kinepose19_adult", {}),
            ("kinepose19_adult, adaptive, soft ROMs", "kinepose19_adult", {"soft_rom": 0.1})]


def gap_study(pts, fmt, log) -> list[dict]:
    sk = subject("kinepose19", pts, fmt)
    full_kp = torch.as_tensor(pts, dtype=F32)
    model = kp.KinePose(sk)
    ref = model.fit(full_kp, keypoint_format=fmt)
    t_n = full_kp.shape[0]
    g = torch.Generator().manual_seed(0)
    cases = {"single frames (every 50th)": list(range(25, t_n, 50)),
             "run of 10 frames": list(range(400, 410)),
             "5 frames at each end": list(range(5)) + list(range(t_n - 5, t_n))}
    rows = []
    for name, frames in list(cases.items()) + [("10 % of keypoints", None)]:
        x = full_kp.clone()
        if frames is None:
            drop = torch.rand(x.shape[:2], generator=g) < 0.1
            x[drop] = float("nan")
        else:
            x[frames] = float("nan")
        res = model.fit(x, keypoint_format=fmt)
        obs = res.observed.all(-1) if res.observed.dim() > 1 else res.observed
        bridged = ~obs
        ev = evaluate(sk, res, full_kp, fmt)
        diff = mpjas(res.global_rotations[bridged].to(torch.float64),
                     ref.global_rotations[bridged].to(torch.float64), skeleton=sk) \
            if bool(bridged.any()) else torch.tensor(0.0)
        row = {"case": name, "frames_bridged": int(bridged.sum()),
               "link_error_deg": ev["link_error_deg"],
               "bridged_vs_complete_deg": math.degrees(float(diff)), "far_jumps": ev["far_jumps"]}
        rows.append(row)
        log(f"  gaps: {name}: {row}")
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cmu-frames", type=int, default=600)
    ap.add_argument("--out", default="experiments/results/")
    ap.add_argument("--no-gaps", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    info = machine_info()
    print(machine_line(info), flush=True)
    clips = load_clips(args.cmu_frames)
    results: dict = {"machine": info, "clips": {}}
    table = []
    for clip, (pts, fmt) in clips.items():
        kpt = torch.as_tensor(pts, dtype=F32)
        out = {}
        for label, chain, opts in configurations():
            sk = subject(chain, pts, fmt)
            res = kp.KinePose(sk).fit(kpt, keypoint_format=fmt, options=FitOptions(**opts))
            ev = evaluate(sk, res, kpt, fmt)
            if opts.get("soft_rom"):
                ev["rom_report"] = rom_report(res.params, sk)[:5]
            out[label] = ev
            print(f"{clip}: {label}: {ev}", flush=True)
            table.append([clip, label, f"{ev['link_error_deg']:.2f}",
                          f"{ev['frames_on_bound_pct']:.0f}", ev["far_jumps"],
                          f"{ev['fit_s']:.1f}"])
        results["clips"][clip] = out
    print(md_table(["clip", "configuration", "link error (deg)", "frames on a bound (%)",
                    "far jumps", "fit (s)"], table))
    if not args.no_gaps and "videopose3d" in clips:
        results["gaps"] = gap_study(*clips["videopose3d"], lambda m: print(m, flush=True))
        print(md_table(["gap case", "frames bridged", "link error (deg)",
                        "bridged vs complete fit (deg)", "far jumps"],
                       [[r["case"], r["frames_bridged"], f"{r['link_error_deg']:.2f}",
                         f"{r['bridged_vs_complete_deg']:.2f}", r["far_jumps"]]
                        for r in results["gaps"]]))
    write_json(Path(args.out) / "real_data.json", results)
    return results


if __name__ == "__main__":
    main()
