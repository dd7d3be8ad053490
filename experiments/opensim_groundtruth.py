"""Our ``.mot`` against OpenSim's own meaning of the angles, on OpenCap's model and motions.

For each shared motion (``../shared/data/opensim``: OpenCap's ``LaiUhlrich2022`` model, a
real walking and a real squat trial):

1. OpenSim drives the model with the motion; its joint centres and foot points
   (:mod:`kinepose_torch.eval.opensim_truth`) become keypoints named as OpenCap's video
   keypoints, written as a ``.trc`` in OpenSim's ground frame (clean, and with 10 mm
   Gaussian noise per coordinate);
2. we read the ``.trc`` as a user's file (format detected from its marker names, OpenSim's
   Y-up ground frame kept, time column kept), scale the chain (``kinepose19_feet``) from it,
   fit it with the defaults, and write the ``.mot`` (modern OpenSim convention);
3. each coordinate of our ``.mot`` is compared with the motion that produced the keypoints:
   RMSE (degrees) and Pearson r, and the goal per coordinate.

Derived rows (``trunk``, ``thigh``) sum coordinates the keypoints do determine when their
parts are not: the pelvis' tilt about the hip axis is not seen by joint centres (only the
trunk's lean, which a lumbar flexion gives as well), so ``pelvis_tilt + lumbar_extension``
and ``hip_flexion + pelvis_tilt`` are what the keypoints fix.

Run: ``python experiments/opensim_groundtruth.py [--noise-mm 10] [--seed 0]``; prints the
table and writes ``experiments/results/opensim_groundtruth.json``. Needs ``opensim``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kinepose_torch import KinePose, Skeleton, load_skeleton  # noqa: E402
from kinepose_torch.eval.opensim_truth import model_keypoints  # noqa: E402
from kinepose_torch.io.opensim import read_mot, write_mot  # noqa: E402
from kinepose_torch.io.opensim_markers import write_trc  # noqa: E402
from kinepose_torch.io.placement import root_trajectory  # noqa: E402
from kinepose_torch.io.readers import read_keypoints  # noqa: E402
from kinepose_torch.keypoints.formats import as_format, joint_points  # noqa: E402
from kinepose_torch.keypoints.reference_frames import to_skeleton_frame  # noqa: E402
from kinepose_torch.keypoints.scaling import scale_skeleton  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "opensim"
MOTIONS = ("walking1_videoAndMocap.mot", "squats1_videoAndMocap.mot")
GOALS = {  # degrees RMSE (issue goals); sides share a goal
    "hip_flexion": 3, "knee_angle": 3, "ankle_angle": 3, "hip_adduction": 5,
    "hip_rotation": 5, "subtalar_angle": 5, "pelvis_tilt": 3, "pelvis_list": 3,
    "pelvis_rotation": 3, "lumbar_extension": 5, "lumbar_bending": 5, "lumbar_rotation": 5,
    "arm_flex": 5, "elbow_flex": 5, "arm_add": None, "arm_rot": None,
}
DERIVED = {"trunk (pelvis_tilt + lumbar_extension)": ("pelvis_tilt", "lumbar_extension"),
           "thigh_r (hip_flexion_r + pelvis_tilt)": ("hip_flexion_r", "pelvis_tilt"),
           "thigh_l (hip_flexion_l + pelvis_tilt)": ("hip_flexion_l", "pelvis_tilt")}


def goal(col: str):
    base = col[:-2] if col.endswith(("_r", "_l")) else col
    return GOALS.get(base, "n/a")


def fit_trc(trc: Path, skeleton: str) -> tuple[dict[str, np.ndarray], dict]:
    """Read, scale, fit and export like the CLI does; return our .mot columns."""
    points, meta = read_keypoints(trc)
    fmt = as_format(meta["detected_format"])
    pts = to_skeleton_frame(points, up_axis=meta["up_axis"], forward_axis=meta["forward_axis"],
                            units="m", fmt=fmt, check=False)
    sk0 = load_skeleton(skeleton, dtype=torch.float64)
    cfg, _ = scale_skeleton(sk0, pts, fmt, units="m")
    sk = Skeleton(cfg, dtype=torch.float64)
    kpt = torch.as_tensor(pts, dtype=torch.float64)
    t0 = time.perf_counter()
    res = KinePose(sk).fit(kpt, keypoint_format=fmt)
    fit_s = time.perf_counter() - t0
    root, _ = root_trajectory(res.positions.detach(), joint_points(sk, kpt, fmt)[:, 0])
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "ours.mot"
        write_mot(out, sk, fps=meta["fps"], params=res.params, root_positions=root,
                  time=meta["time"])
        _, cols, data = read_mot(out)
    return ({c: data[:, i] for i, c in enumerate(cols)},
            {"format": fmt.name, "fit_s": fit_s, "frames": int(len(data))})


def compare(truth: dict[str, np.ndarray], ours: dict[str, np.ndarray]) -> dict[str, dict]:
    rows = {}
    for c in truth:
        if c == "time" or c not in ours or c.endswith(("_tx", "_ty", "_tz")):
            continue
        rows[c] = stats(truth[c], ours[c])
    for name, (a, b) in DERIVED.items():
        rows[name] = stats(truth[a] + truth[b], ours[a] + ours[b])
    return rows


def stats(t: np.ndarray, o: np.ndarray) -> dict:
    err = o - t
    r = float(np.corrcoef(t, o)[0, 1]) if t.std() > 1e-9 and o.std() > 1e-9 else float("nan")
    return {"rmse": float(np.sqrt(np.mean(err ** 2))), "r": r, "bias": float(err.mean()),
            "range_truth": float(np.ptp(t))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise-mm", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skeleton", default="kinepose19_feet")
    ap.add_argument("--data", default=str(DATA), help="folder of the shared OpenSim data")
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results"
                                         / "opensim_groundtruth.json"))
    args = ap.parse_args()
    data_dir = Path(args.data)
    model = data_dir / "LaiUhlrich2022.osim"
    if not model.is_file():
        print(f"{data_dir}: the shared OpenSim data is absent (--data)", file=sys.stderr)
        return 1
    rng = np.random.default_rng(args.seed)
    results: dict = {"machine": platform.processor() or platform.machine(),
                     "load": os.getloadavg()[0], "skeleton": args.skeleton,
                     "noise_mm": args.noise_mm, "motions": {}}
    for motion in MOTIONS:
        tm, pts, names = model_keypoints(model, data_dir / motion, "opencap")
        _, cols, data = read_mot(data_dir / motion)
        truth = {c: data[:, i] for i, c in enumerate(cols)}
        fps = 1.0 / float(np.median(np.diff(tm)))
        per = {}
        for label, noise in (("clean", 0.0), (f"{args.noise_mm:g}mm", args.noise_mm)):
            p = pts + rng.normal(scale=noise / 1000.0, size=pts.shape) if noise else pts
            with tempfile.TemporaryDirectory() as d:
                trc = Path(d) / "keypoints.trc"
                write_trc(trc, p, names, fps=fps, frame="z", time=tm + 1.0 / fps)
                ours, info = fit_trc(trc, args.skeleton)
            per[label] = {"info": info, "rows": compare(truth, ours),
                          "time_first": float(ours["time"][0])}
        results["motions"][motion] = per
        print(f"\n{motion} ({len(tm)} frames, format {per['clean']['info']['format']}, "
              f"fit {per['clean']['info']['fit_s']:.2f} s clean; .mot time starts at "
              f"{per['clean']['time_first']:.4f} s as the .trc)")
        labels = list(per)
        print(f"{'coordinate':40s} {'goal':>5s} {'range':>6s} " + " ".join(
            f"{lab + ' RMSE':>11s} {'r':>6s} {'bias':>6s}" for lab in labels))
        for c in per["clean"]["rows"]:
            g = goal(c) if c in truth else ""
            gs = "" if g in (None, "n/a", "") else f"{g:g}"
            rng_t = per["clean"]["rows"][c]["range_truth"]
            line = f"{c:40s} {gs:>5s} {rng_t:6.1f} "
            for lab in labels:
                s = per[lab]["rows"][c]
                ok = "" if not gs else (" " if s["rmse"] <= float(gs) else "*")
                line += f"{s['rmse']:10.2f}{ok} {s['r']:6.3f} {s['bias']:6.1f} "
            print(line)
    print("\n* = above the goal. Machine:", results["machine"], f"load {results['load']:.1f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
