"""How often the chain's ROMs bind on the shared real clips, per chain.

Clips (``../shared/data``, loaded as ``experiments/real_data.py`` does): the VideoPose3D
H36M-17 output (900 frames) and the CMU walk ``cmu_01_01.bvh`` (``--cmu-frames`` frames).
Each chain is scaled to the subject and fitted with the default options. Per clip and chain:

* frames on a bound: share of frames with any DOF within 1e-4 rad of a ROM bound
  (``FitResult.quality.frames_on_bound_fraction``);
* per DOF: share of frames on its lower / upper bound
  (:func:`kinepose_torch.eval.metrics.on_bound`), the worst listed;
* link error: ``FitResult.quality.mean_link_error_deg``.

A chain is a built-in name or a YAML path (e.g. an older version of a chain, for before /
after in one run)::

    python experiments/rom_bounds.py [--chains kinepose19_adult old_adult.yaml] \
        [--cmu-frames 600] [--data ../shared/data] [--out experiments/results]
        [--shoulders-at-data]

``--shoulders-at-data`` (a diagnosis, not a fitting option): after scaling, each shoulder's
rest position is moved to the data's median shoulder keypoint in the upper trunk's frame
(origin the ``Spine`` keypoint, up towards ``Thorax``, lateral along the shoulder line; its
forward offset dropped), the clavicle base raised to the same height and the arm moved
with it: how much of the binding is the chain's shoulder geometry rather than the ROMs.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

import kinepose_torch as kp
from kinepose_torch.eval.metrics import on_bound

sys.path.insert(0, str(Path(__file__).resolve().parent))
import real_data  # noqa: E402
from common import machine_info, machine_line, md_table, write_json  # noqa: E402
from real_data import load_clips, subject  # noqa: E402


def shared_data() -> Path:
    """The first ``shared/data`` folder above this file (worktrees sit one level deeper)."""
    for up in Path(__file__).resolve().parents:
        if (up / "shared" / "data").is_dir():
            return up / "shared" / "data"
    return real_data.DATA


def shoulders_at_data(sk: kp.Skeleton, pts: np.ndarray, fmt) -> kp.Skeleton:
    """The chain with its shoulders' rest positions at the data's (module doc)."""
    from kinepose_torch.keypoints.formats import CANONICAL_NAMES, to_canonical

    c = np.asarray(to_canonical(pts, fmt), dtype=float)
    n = {k: i for i, k in enumerate(CANONICAL_NAMES)}
    sp, th, ls, rs = (c[:, n[k]] for k in ("Spine", "Thorax", "LShoulder", "RShoulder"))
    up = th - sp
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    lat = ls - rs
    lat -= (lat * up).sum(-1, keepdims=True) * up
    lat /= np.linalg.norm(lat, axis=-1, keepdims=True)
    want = {s: np.array([0.0, np.nanmedian(((q - sp) * lat).sum(-1)),
                         np.nanmedian(((q - sp) * up).sum(-1))]) for s, q in (("L", ls),
                                                                              ("R", rs))}
    pos = {j.name: np.array(j.position) for j in sk.config.joints}
    joints = []
    for j in sk.config.joints:
        side = j.name[-1]
        new = pos[j.name]
        if j.name in (f"Clavicle{side}",) and side in want:
            new = new.copy()
            new[2] = pos["SpineUp"][2] + want[side][2]
        elif side in want and j.name[:-1] in ("Shoulder", "Elbow", "Wrist"):
            new = new + (pos["SpineUp"] + want[side] - pos[f"Shoulder{side}"])
        joints.append(dataclasses.replace(j, position=tuple(float(x) for x in new)))
    return kp.Skeleton(dataclasses.replace(sk.config, joints=tuple(joints)), dtype=sk.lower.dtype)


def bound_shares(params: torch.Tensor, sk: kp.Skeleton) -> list[dict]:
    """Per bounded DOF the share of frames on its lower and on its upper bound."""
    on = on_bound(params, sk).reshape(-1, params.shape[-1])
    p = params.reshape(-1, params.shape[-1])
    lo, hi = sk.lower.to(p), sk.upper.to(p)
    low = on & ((p - lo).abs() <= (hi - p).abs())
    rows = []
    for i, name in enumerate(sk.param_names):
        n_lo, n_hi = float(low[:, i].double().mean()), float((on & ~low)[:, i].double().mean())
        if n_lo + n_hi > 0:
            rows.append({"dof": name, "lower": float(lo[i]), "upper": float(hi[i]),
                         "on_lower_pct": 100 * n_lo, "on_upper_pct": 100 * n_hi})
    return sorted(rows, key=lambda r: -(r["on_lower_pct"] + r["on_upper_pct"]))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--chains", nargs="+", default=["kinepose19", "kinepose19_adult"])
    ap.add_argument("--cmu-frames", type=int, default=600)
    ap.add_argument("--out", default="experiments/results/")
    ap.add_argument("--data", type=Path, default=None, help="the shared data folder")
    ap.add_argument("--shoulders-at-data", action="store_true",
                    help="move the shoulders' rest positions to the data's (a diagnosis)")
    args = ap.parse_args(argv)
    real_data.DATA = args.data or shared_data()
    torch.set_num_threads(1)
    info = machine_info()
    print(machine_line(info), flush=True)
    results: dict = {"machine": info, "clips": {}}
    table = []
    for clip, (pts, fmt) in load_clips(args.cmu_frames).items():
        kpt = torch.as_tensor(pts, dtype=torch.float32)
        results["clips"][clip] = {}
        for chain in args.chains:
            sk = subject(chain, pts, fmt)
            if args.shoulders_at_data:
                sk = shoulders_at_data(sk, pts, fmt)
            res = kp.KinePose(sk).fit(kpt, keypoint_format=fmt)
            q = res.quality
            dofs = bound_shares(res.params, sk)
            ev = {"frames_on_bound_pct": 100 * q.frames_on_bound_fraction,
                  "mean_link_error_deg": q.mean_link_error_deg,
                  "joint_on_bound_pct": {k: 100 * v for k, v in q.rom_bound_fraction.items()},
                  "dofs_on_bound": dofs, "stop_reason": q.stop_reason, "fit_s": res.time_s}
            results["clips"][clip][chain] = ev
            worst = ", ".join(f"{d['dof']} {d['on_lower_pct']:.0f}/{d['on_upper_pct']:.0f}"
                              for d in dofs[:4])
            print(f"{clip} {chain}: {ev['frames_on_bound_pct']:.1f} % frames on a bound, "
                  f"link {ev['mean_link_error_deg']:.2f} deg; worst DOFs (% lower/upper) "
                  f"{worst}", flush=True)
            table.append([clip, chain, f"{ev['frames_on_bound_pct']:.1f}", worst,
                          f"{ev['mean_link_error_deg']:.2f}"])
    print(md_table(["clip", "chain", "frames on a bound (%)",
                    "worst DOFs (% frames on lower / upper)", "link error (deg)"], table))
    write_json(Path(args.out) / "rom_bounds.json", results)
    return results


if __name__ == "__main__":
    main()
