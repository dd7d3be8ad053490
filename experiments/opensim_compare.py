"""Our fit against OpenSim's own inverse kinematics, on the same keypoints and the same model.

The keypoints (a real VideoPose3D clip by default) are fitted twice on the subject-scaled
kinepose19 chain:

1. ours: ``KinePose.fit`` (``--mode``, default ``sequence``, ``lm``), directions only;
2. OpenSim: the chain written as an ``.osim`` (:func:`kinepose_torch.io.osim_model.write_osim`,
   one marker per keypoint at its joint's centre), the keypoints as a ``.trc``
   (:func:`kinepose_torch.io.opensim_markers.write_trc`), ``opensim.InverseKinematicsTool``
   (weighted marker least squares, all markers weight 1, the model's ROMs clamped).

Reported side by side, one run: per coordinate the mean / 95th-percentile absolute difference
of the two solutions (degrees), each fit's mean link-direction error to the keypoints (deg,
our metric) and marker distance (mm, OpenSim's), and the wall times with their ratio. JSON
and a Markdown table go to ``--out``.

    python experiments/opensim_compare.py [--frames 300] [--mode sequence]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import kinepose_torch as kp
from kinepose_torch.core.rotations import euler_to_rotmat, rotmat_to_rotvec
from kinepose_torch.eval.metrics import link_direction_error
from kinepose_torch.io.opensim import read_mot, write_mot
from kinepose_torch.io.opensim_coords import opensim_coordinates
from kinepose_torch.io.opensim_markers import write_trc
from kinepose_torch.io.osim_model import write_osim
from kinepose_torch.io.placement import world_rotation
from kinepose_torch.io.readers import read_keypoints
from kinepose_torch.keypoints.formats import CANONICAL_NAMES, joint_points, to_canonical
from kinepose_torch.keypoints.reference_frames import to_skeleton_frame
from kinepose_torch.keypoints.scaling import scale_skeleton

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json, write_text  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "videopose3d_h36m17.npy"


def params_from_opensim(sk, coords, cols: list[str], data: np.ndarray) -> tuple[torch.Tensor,
                                                                                 torch.Tensor]:
    """Our ``params (T, P)`` and root translation ``(T, 3)`` (our frame, m) from an OpenSim
    coordinate table (degrees for rotations)."""
    idx = {c: i for i, c in enumerate(cols)}
    t_len = data.shape[0]
    params = torch.zeros(t_len, sk.num_params, dtype=torch.float64)
    for c in coords:
        if c.param >= 0 and c.independent is None:
            params[:, c.param] = torch.tensor(np.deg2rad(data[:, idx[c.name]])) / c.sign
    root = sk.joint_names[0].lower()
    rot = np.deg2rad(data[:, [idx[f"{root}_{n}"] for n in ("tilt", "list", "rotation")]])
    c_os = world_rotation("opensim")
    rest0 = sk.rest_rotations[0].to(torch.float64)
    r_o = euler_to_rotmat(torch.tensor(rot), "ZXY")
    params[:, :3] = rotmat_to_rotvec(rest0.T @ c_os.T @ r_o @ c_os @ rest0)
    trans = torch.tensor(data[:, [idx[f"{root}_t{a}"] for a in "xyz"]]) @ c_os
    return params, trans


def run_opensim_ik(model_path: Path, trc: Path, markers: list[str], t_end: float,
                   out_mot: Path) -> float:
    """OpenSim's InverseKinematicsTool; returns its wall time (s)."""
    import opensim as osim

    model = osim.Model(str(model_path))
    tool = osim.InverseKinematicsTool()
    tool.setModel(model)
    tool.setMarkerDataFileName(str(trc))
    tool.setStartTime(0.0)
    tool.setEndTime(t_end)
    tool.setOutputMotionFileName(str(out_mot))
    tool.set_report_errors(False)
    tasks = tool.getIKTaskSet()
    for m in markers:
        task = osim.IKMarkerTask()
        task.setName(m)
        task.setWeight(1.0)
        task.setApply(True)
        tasks.cloneAndAppend(task)
    t0 = time.perf_counter()
    tool.run()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--input", default=str(DATA), help="keypoint file (default VideoPose3D)")
    ap.add_argument("--format", default="h36m17")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--fps", type=float, default=50.0)
    ap.add_argument("--mode", default="sequence", choices=["frame", "patch", "sequence"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        import opensim  # noqa: F401
    except ImportError:
        print("opensim is not installed: pip install 'kinepose_torch[opensim]'", file=sys.stderr)
        return 1
    fmt = kp.load_keypoint_format(args.format)
    raw, meta = read_keypoints(args.input, fmt)
    pts = to_skeleton_frame(raw[: args.frames], fmt=fmt, units=meta.get("units"))
    t_len = pts.shape[0]
    sk64 = kp.load_skeleton(dtype=torch.float64)
    cfg, _ = scale_skeleton(sk64, pts, fmt, units="m")
    sk = kp.Skeleton(cfg, dtype=torch.float64)
    kpt = torch.as_tensor(pts, dtype=torch.float64)
    canon = to_canonical(kpt, fmt)
    targets = sk.target_indices(list(CANONICAL_NAMES))
    pelvis = joint_points(sk, kpt, fmt)[:, 0]

    # 1. ours (float32 as the CLI; timed by the fitter, and wall clock around it)
    sk32 = kp.Skeleton(cfg, dtype=torch.float32)
    t0 = time.perf_counter()
    res = kp.KinePose(sk32).fit(kpt.float(), keypoint_format=fmt, mode=args.mode)
    ours_s = time.perf_counter() - t0
    ours_params = res.params.double()

    # 2. OpenSim IK on the same keypoints as markers, on the same model
    markers = {cfg.targets[j]: j for j in sk.joint_names if j in cfg.targets}
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        model = tmp_path / "subject.osim"
        write_osim(model, sk, markers=markers)
        names = list(markers)
        cols_kp = [list(CANONICAL_NAMES).index(n) for n in names]
        trc = tmp_path / "keypoints.trc"
        write_trc(trc, canon[:, cols_kp], names, fps=args.fps)
        osim_mot = tmp_path / "opensim_ik.mot"
        cwd = os.getcwd()
        os.chdir(tmp)  # the tool writes its set-up and log files into the working directory
        try:
            osim_s = run_opensim_ik(model, trc, names, (t_len - 1) / args.fps, osim_mot)
        finally:
            os.chdir(cwd)
        _, osim_cols, osim_data = read_mot(osim_mot)
        ours_mot = tmp_path / "ours.mot"
        write_mot(ours_mot, sk, fps=args.fps, params=ours_params, root_positions=pelvis)
        _, our_cols, our_data = read_mot(ours_mot)
    coords = opensim_coordinates(sk)
    osim_params, osim_root = params_from_opensim(sk, coords, osim_cols, osim_data)

    # per-coordinate differences (degrees), independent rotational coordinates
    rows, per = [], {}
    for c in coords:
        if c.kind == "root_translation" or c.independent is not None:
            continue
        a = our_data[:, our_cols.index(c.name)]
        b = osim_data[:, osim_cols.index(c.name)]
        d = np.abs((a - b + 180.0) % 360.0 - 180.0)
        per[c.name] = {"mean_abs_deg": float(d.mean()), "p95_abs_deg": float(np.percentile(d, 95)),
                       "ours_mean_deg": float(a.mean()), "opensim_mean_deg": float(b.mean())}
        rows.append([c.name, f"{d.mean():.2f}", f"{np.percentile(d, 95):.2f}",
                     f"{a.mean():.1f}", f"{b.mean():.1f}"])

    def quality(params: torch.Tensor, root: torch.Tensor) -> tuple[float, float]:
        pos = sk(params, root_position=root).positions
        link = float(link_direction_error(pos, canon, sk, targets).mean())
        js = [sk.index(j) for j in markers.values()]
        kp_idx = [list(CANONICAL_NAMES).index(n) for n in markers]
        dist = (pos[:, js] - canon[:, kp_idx]).norm(dim=-1)
        return link, float(dist.mean()) * 1000.0

    # ours is direction-only: its positions are placed at the keypoints' pelvis
    ours_q = quality(ours_params, pelvis)
    osim_q = quality(osim_params, osim_root)
    info = machine_info()
    result = {"input": str(args.input), "frames": t_len, "mode": args.mode,
              "ours": {"wall_s": ours_s, "fit_s": res.time_s, "frames_per_s": t_len / ours_s,
                       "link_error_deg": ours_q[0], "marker_error_mm": ours_q[1]},
              "opensim": {"wall_s": osim_s, "frames_per_s": t_len / osim_s,
                          "link_error_deg": osim_q[0], "marker_error_mm": osim_q[1]},
              "speed_ratio_opensim_over_ours": osim_s / ours_s,
              "per_coordinate": per, "machine": info}
    table = md_table(["coordinate", "mean abs diff (deg)", "p95 abs diff (deg)",
                      "ours mean (deg)", "OpenSim mean (deg)"], rows)
    summary = md_table(["fit", "wall time (s)", "frames/s", "link-direction error (deg)",
                        "marker distance (mm)"],
                       [[f"ours ({args.mode}/lm)", f"{ours_s:.2f}", f"{t_len / ours_s:.0f}",
                         f"{ours_q[0]:.2f}", f"{ours_q[1]:.1f}"],
                        ["OpenSim InverseKinematicsTool", f"{osim_s:.2f}",
                         f"{t_len / osim_s:.0f}", f"{osim_q[0]:.2f}", f"{osim_q[1]:.1f}"]])
    text = (f"# Ours vs OpenSim IK ({t_len} frames of {Path(args.input).name})\n\n"
            f"{machine_line(info)}\n\n{summary}\n\nOpenSim / ours wall time: "
            f"{osim_s / ours_s:.1f}x\n\n{table}\n")
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "opensim_compare.json", result)
    write_text(out / "opensim_compare.md", text)
    return 0 if math.isfinite(osim_s) else 1


if __name__ == "__main__":
    raise SystemExit(main())
