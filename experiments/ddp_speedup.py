"""Speed-up of ``kinepose fit DIR --devices N --strategy ddp`` (CPU, gloo) over one process.

Writes a folder of synthetic clips (``--files`` clips of ``--frames`` frames, the paper's
protocol, H36M-17 in mm), then times on it, side by side in one run: the single-process
``kinepose fit DIR`` and ``kinepose fit DIR --devices N --strategy ddp --accelerator cpu``
for each N of ``--devices``, each as a fresh command (wall time including Python start-up,
imports and process-group set-up) and, for the Lightning runs, the ``Trainer.predict``
time from ``fit_report.json``. The outputs of every run are compared with the
single-process ones (identical arrays). The load average is recorded before and after.

    python experiments/ddp_speedup.py --files 8 --frames 300 --devices 1,2
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import config_parser, machine_info, md_table, write_json  # noqa: E402

import kinepose_torch as kp  # noqa: E402
from kinepose_torch.eval.synthetic import generate_sequences  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str]) -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{res.stderr[-2000:]}")
    return wall


def _same(a: Path, b: Path) -> bool:
    for f in sorted(a.glob("*.npz")):
        x, y = np.load(f), np.load(b / f.name)
        if not all(np.array_equal(x[k], y[k]) for k in x.files):
            return False
    return True


def main(argv: list[str] | None = None) -> dict:
    ap = config_parser("ddp_speedup", __doc__.split("\n")[0])
    ap.add_argument("--files", type=int, default=8)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--devices", default="1,2")
    ap.add_argument("--mode", default="sequence")
    ap.add_argument("--out", default="experiments/results")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix="ddp_speedup_"))
    src = work / "clips"
    src.mkdir()
    data = generate_sequences(kp.load_skeleton(dtype=torch.float64), ("b",), args.files,
                              args.frames, extended=False, seed=0)
    for i in range(args.files):
        np.save(src / f"clip{i:02d}.npy", (data.keypoints[i] * 1000.0).numpy())
    base = [sys.executable, "-m", "kinepose_torch", "fit", str(src), "--ext", "npz",
            "--mode", args.mode]
    rows = []
    single = work / "single"
    wall = _run(base + ["--out", str(single)])
    rows.append({"run": "single process (no Lightning)", "processes": 1, "wall_s": wall})
    for n in [int(d) for d in args.devices.split(",")]:
        out = work / f"ddp{n}"
        wall = _run(base + ["--out", str(out), "--devices", str(n), "--strategy", "ddp",
                            "--accelerator", "cpu"])
        rep = json.loads((out / "fit_report.json").read_text())
        rows.append({"run": f"--devices {n} --strategy ddp", "processes": n, "wall_s": wall,
                     "predict_s": rep["wall_s"], "identical": _same(single, out)})
    ref = next(r for r in rows if r["run"].startswith("--devices 1"))
    for r in rows:
        r["speedup_vs_devices1"] = ref["wall_s"] / r["wall_s"]
        if "predict_s" in r:
            r["predict_speedup_vs_devices1"] = ref["predict_s"] / r["predict_s"]
    report = {"machine": machine_info(), "load_before": load0, "load_after": os.getloadavg(),
              "files": args.files, "frames": args.frames, "mode": args.mode, "rows": rows}
    print(md_table(["run", "wall s", "predict s", "speed-up (wall)", "speed-up (predict)",
                    "identical"],
                   [[r["run"], f"{r['wall_s']:.1f}", f"{r.get('predict_s', float('nan')):.1f}",
                     f"{r['speedup_vs_devices1']:.2f}",
                     f"{r.get('predict_speedup_vs_devices1', float('nan')):.2f}",
                     r.get("identical", "-")] for r in rows]))
    print(f"load average before {load0[0]:.2f}, after {report['load_after'][0]:.2f}")
    write_json(Path(args.out) / "ddp_speedup.json", report)
    return report


if __name__ == "__main__":
    main()
