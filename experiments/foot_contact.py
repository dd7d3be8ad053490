"""Feet on the ground for root-relative input: foot sliding before/after ``--ground``, and the
derived pelvis path against the truth.

Clips:

* ``opencap_walking``: OpenCap's real walking trial on its LaiUhlrich2022 model, keypoints
  from OpenSim's own FK (:mod:`kinepose_torch.eval.opensim_truth`, OpenCap names, feet
  included), made root-relative (the hips' midpoint subtracted in every frame, as a lifter
  gives them); clean and with 10 mm noise. The truth is the world-space midHip path.
* ``videopose3d``: the real VideoPose3D output (``../shared/data/videopose3d_h36m17.npy``,
  H36M-17, root-relative, no foot keypoints: the ankles are the foot points); no truth path,
  sliding only.

Each clip is fitted through the file pipeline (:func:`kinepose_torch.pipeline.fit_file`)
with the pelvis fixed (default) and with ``ground=True``. Figures: foot sliding of the
stance feet (mm per stance frame), stance fraction, and for OpenCap the path error (RMSE of
the horizontal pelvis path after aligning the first frame, m) and the mean walking speed.

Run: ``python experiments/foot_contact.py [--data ../shared/data]``; prints the table, writes
``experiments/results/foot_contact.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kinepose_torch.io.opensim_markers import write_trc  # noqa: E402
from kinepose_torch.pipeline import FileFitConfig, fit_file  # noqa: E402


def run(path: Path, ground: bool, **kw) -> tuple[dict, np.ndarray, float]:
    fitted = fit_file(path, FileFitConfig(ground=ground, **kw))
    return fitted.summary, fitted.root.detach().cpu().numpy(), fitted.fps


def path_figures(root: np.ndarray, truth: np.ndarray, fps: float) -> dict:
    """Horizontal path error (m, start aligned) and speeds (m/s); ours in our frame (X, Y
    horizontal), truth in OpenSim's ground (X, Z horizontal)."""
    ours = root[:, [0, 1]] - root[0, [0, 1]]
    gt = np.stack([truth[:, 0], -truth[:, 2]], 1)
    gt = gt - gt[0]
    dur = (len(root) - 1) / fps
    return {"path_rmse_m": float(np.sqrt(((ours - gt) ** 2).sum(1).mean())),
            "speed_ours": float(np.linalg.norm(ours[-1]) / dur),
            "speed_truth": float(np.linalg.norm(gt[-1]) / dur)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "foot_contact.json"))
    args = ap.parse_args()
    data = Path(args.data)
    rng = np.random.default_rng(args.seed)
    rows: dict = {}
    with tempfile.TemporaryDirectory() as d:
        model, walk = data / "opensim" / "LaiUhlrich2022.osim", data / "opensim" / \
            "walking1_videoAndMocap.mot"
        if model.is_file():
            from kinepose_torch.eval.opensim_truth import model_keypoints

            tm, pts, names = model_keypoints(model, walk, "opencap")
            mid = pts[:, names.index("midHip")].copy()
            fps = 1.0 / float(np.median(np.diff(tm)))
            for label, noise in (("opencap_walking clean", 0.0), ("opencap_walking 10mm", 10.0)):
                p = pts + (rng.normal(scale=noise / 1000, size=pts.shape) if noise else 0.0)
                rel = p - p[:, names.index("midHip")][:, None]
                f = Path(d) / "rel.trc"
                write_trc(f, rel, names, fps=fps, frame="z", time=tm, overwrite=True)
                for ground in (False, True):
                    summary, root, fps_ = run(f, ground)
                    row = {**summary["foot_sliding_mm"], **path_figures(root, mid, fps_)}
                    rows[f"{label} {'ground' if ground else 'fixed'}"] = row
        vp = data / "videopose3d_h36m17.npy"
        if vp.is_file():
            for ground in (False, True):
                summary, root, _ = run(vp, ground, fps=50.0)
                rows[f"videopose3d {'ground' if ground else 'fixed'}"] = {
                    **summary["foot_sliding_mm"], "path_m": float(np.linalg.norm(
                        root[-1, :2] - root[0, :2]))}
    print(f"{'clip / root':34s} {'sliding mm/frame':>17s} {'stance':>7s} {'path RMSE m':>12s} "
          f"{'speed m/s (truth)':>18s}")
    for name, r in rows.items():
        speed = (f"{r['speed_ours']:.2f} ({r['speed_truth']:.2f})" if "speed_ours" in r
                 else f"path {r.get('path_m', float('nan')):.2f} m")
        print(f"{name:34s} {r['output']:17.2f} {r['stance_fraction']:7.2f} "
              f"{r.get('path_rmse_m', float('nan')):12.3f} {speed:>18s}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": platform.machine(), "load": os.getloadavg()[0],
                               "rows": rows}, indent=1))
    print(f"machine {platform.machine()}, load {os.getloadavg()[0]:.1f}; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
