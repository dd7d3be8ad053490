"""Whole-process start-up and first-fit times, ours against OpenSim's IK on the same keypoints.

Every figure is a separate process timed from outside (``subprocess``, wall clock, best of
``--repeat``), side by side in one run, so the ratios hold on a loaded machine:

* ``python -c "import torch"``: the floor every torch program pays;
* ``python -c "import kinepose_torch"`` and the same plus the first use of the fitter
  (``kinepose_torch.KinePose``, which imports torch);
* ``import torch`` plus numba and one cached kernel (numba's own set-up on first use): the
  floor of any process that fits on the numba path;
* ``kinepose --version`` and ``kinepose --help``;
* ``kinepose fit CLIP --out x.mot`` on the first ``--frames`` frames of the real VideoPose3D
  clip (read, scale, fit, write), with numba's on-disk kernel cache warm;
* OpenSim: a process that loads the same subject-scaled chain as an ``.osim`` (one marker per
  keypoint) and runs ``InverseKinematicsTool`` on the same keypoints as a ``.trc``, writing a
  ``.mot`` (the files are prepared before the timing).

    python experiments/bench_startup.py [--frames 100] [--repeat 5]

JSON and a Markdown table go to ``--out``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, machine_line, md_table, write_json, write_text  # noqa: E402

#: the real clip: ``../shared`` of the checkout (or of a folder above, for a worktree)
DATA = next((p / "shared" / "data" / "videopose3d_h36m17.npy"
             for p in Path(__file__).resolve().parents[1:4]
             if (p / "shared" / "data" / "videopose3d_h36m17.npy").exists()),
            Path(__file__).resolve().parents[2] / "shared" / "data" / "videopose3d_h36m17.npy")

OPENSIM_RUN = """
import sys, opensim as osim
model, trc, out, t_end = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
names = sys.argv[5].split(",")
model = osim.Model(model)  # kept alive: the tool holds a reference only
tool = osim.InverseKinematicsTool()
tool.setModel(model)
tool.setMarkerDataFileName(trc)
tool.setStartTime(0.0)
tool.setEndTime(t_end)
tool.setOutputMotionFileName(out)
tool.set_report_errors(False)
tasks = tool.getIKTaskSet()
for m in names:
    task = osim.IKMarkerTask()
    task.setName(m)
    task.setWeight(1.0)
    task.setApply(True)
    tasks.cloneAndAppend(task)
tool.run()
"""


def best_of(cmd: list[str], repeat: int, cwd: str | None = None) -> float:
    """Smallest wall time (s) of ``repeat`` runs of ``cmd`` (each must exit 0)."""
    best = float("inf")
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env)
        dt = time.perf_counter() - t0
        if res.returncode != 0:
            raise RuntimeError(f"{cmd[:3]} failed (exit {res.returncode}):\n"
                               f"{res.stdout[-1500:]}\n{res.stderr[-1500:]}")
        best = min(best, dt)
    return best


def prepare_opensim(clip: Path, tmp: Path, fps: float) -> tuple[list[str], float]:
    """The subject-scaled chain as an ``.osim`` and the keypoints as a ``.trc`` in ``tmp``;
    returns the marker names and the end time."""
    import kinepose_torch as kp
    from kinepose_torch.io.opensim_markers import write_trc
    from kinepose_torch.io.osim_model import write_osim
    from kinepose_torch.io.readers import read_keypoints
    from kinepose_torch.keypoints.formats import CANONICAL_NAMES, to_canonical
    from kinepose_torch.keypoints.reference_frames import to_skeleton_frame
    from kinepose_torch.keypoints.scaling import scale_skeleton

    fmt = kp.load_keypoint_format("h36m17")
    raw, meta = read_keypoints(clip, fmt)
    pts = to_skeleton_frame(raw, fmt=fmt, units=meta.get("units"))
    sk64 = kp.load_skeleton(dtype=torch.float64)
    cfg, _ = scale_skeleton(sk64, pts, fmt, units="m")
    sk = kp.Skeleton(cfg, dtype=torch.float64)
    canon = to_canonical(torch.as_tensor(pts, dtype=torch.float64), fmt)
    markers = {cfg.targets[j]: j for j in sk.joint_names if j in cfg.targets}
    write_osim(tmp / "subject.osim", sk, markers=markers)
    names = list(markers)
    cols = [list(CANONICAL_NAMES).index(n) for n in names]
    write_trc(tmp / "keypoints.trc", canon[:, cols], names, fps=fps)
    return names, (pts.shape[0] - 1) / fps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--fps", type=float, default=50.0)
    ap.add_argument("--no-opensim", action="store_true", help="skip the OpenSim process")
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    py = sys.executable
    kinepose = [py, "-m", "kinepose_torch"]
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        clip = tmp / f"clip{args.frames}.npy"
        np.save(clip, np.load(DATA)[: args.frames])
        fit = kinepose + ["fit", str(clip), "--out", str(tmp / "ours.mot"), "--force",
                          "--fps", str(args.fps)]
        subprocess.run(fit, capture_output=True, check=True)  # warm numba's on-disk cache
        cases = [("python -c 'import torch'", [py, "-c", "import torch"]),
                 ("python -c 'import kinepose_torch'", [py, "-c", "import kinepose_torch"]),
                 ("import kinepose_torch + first use of KinePose",
                  [py, "-c", "import kinepose_torch as kp; kp.KinePose"]),
                 ("import torch + numba, one cached kernel (a numba fit's floor)",
                  [py, "-c", "import torch; from kinepose_torch.ik.inputs import "
                   "normalize_points; normalize_points(torch.rand(1, 2, 17, 3), torch.float32)"]),
                 ("kinepose --version", kinepose + ["--version"]),
                 ("kinepose --help", kinepose + ["--help"]),
                 (f"kinepose fit ({args.frames} frames -> .mot)", fit)]
        if not args.no_opensim:
            names, t_end = prepare_opensim(clip, tmp, args.fps)
            cases.append((f"OpenSim InverseKinematicsTool ({args.frames} frames -> .mot)",
                          [py, "-c", OPENSIM_RUN, str(tmp / "subject.osim"),
                           str(tmp / "keypoints.trc"), str(tmp / "opensim.mot"), str(t_end),
                           ",".join(names)]))
        for name, cmd in cases:
            t = best_of(cmd, args.repeat, cwd=tmp_s)
            rows.append({"what": name, "wall_s": t})
            print(f"{name:60s} {t:7.3f} s", flush=True)
    info = machine_info()
    base = rows[0]["wall_s"]
    by = {r["what"]: r["wall_s"] for r in rows}
    fit_s = by[f"kinepose fit ({args.frames} frames -> .mot)"]
    osim = [r["wall_s"] for r in rows if r["what"].startswith("OpenSim")]
    table = md_table(["process", f"wall s (best of {args.repeat})", "minus torch import"],
                     [[r["what"], f"{r['wall_s']:.3f}", f"{r['wall_s'] - base:+.3f}"]
                      for r in rows])
    text = (f"# Start-up, whole processes\n\n{machine_line(info)}\n\n{table}\n")
    if osim:
        text += f"\nOpenSim / ours, whole processes: {osim[0] / fit_s:.1f}x\n"
    print(text)
    out = Path(args.out)
    write_json(out / "bench_startup.json", {"rows": rows, "frames": args.frames,
                                            "repeat": args.repeat, "machine": info})
    write_text(out / "bench_startup.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
