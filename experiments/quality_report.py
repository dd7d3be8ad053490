"""The quality report of the shared real clips, as ``kinepose fit`` computes it.

Fits ``../shared/data/videopose3d_h36m17.npy`` (900 frames of real VideoPose3D output, H36M-17,
mm, Z up; 50 fps assumed) and ``../shared/data/cmu_01_01.bvh`` (CMU mocap, 120 fps, the
format's documented 1/0.45-inch unit) through the file pipeline
(:func:`kinepose_torch.pipeline.fit_file`) and prints each report: the summary lines, the
warnings, the ROM-bound fraction per joint and the input bone-length spread per link. With
``--inject`` it also fits the VideoPose3D clip with one wrist 50 m off in frame 400 (the
outlier case), and with the default chain ``kinepose19_adult``.

Writes ``experiments/results/quality_report.json`` (the reports as in the sidecars).

    python experiments/quality_report.py [--inject] [--data ../shared/data]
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kinepose_torch.eval.quality_report import quality_dict, quality_lines  # noqa: E402
from kinepose_torch.ik.options import FitOptions  # noqa: E402
from kinepose_torch.pipeline import FileFitConfig, fit_file  # noqa: E402


def _machine() -> str:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {load:.1f}"


def report(name: str, path: Path, config: FileFitConfig) -> dict:
    t0 = time.perf_counter()
    notes: list[str] = []
    fitted = fit_file(path, config, notes)
    q = fitted.report
    print(f"\n== {name}: {path.name}, {q.frames} frames at {fitted.fps:g} fps "
          f"({fitted.summary['fps_from']}), units {fitted.units}, skeleton "
          f"{fitted.skeleton.config.name} ({time.perf_counter() - t0:.1f} s)")
    for line in quality_lines(q, warnings=False):
        print(f"  {line}")
    for n in dict.fromkeys(notes):
        print(f"  warning: {n}")
    rom = ", ".join(f"{k} {100 * v:.0f} %" for k, v in
                    sorted(q.rom_bound_fraction.items(), key=lambda kv: -kv[1]) if v > 0)
    print(f"  ROM bound per joint: {rom or 'none'}")
    cv = ", ".join(f"{k} {v:.3f}" for k, v in q.bone_length_cv.items())
    print(f"  bone-length CV per link: {cv}")
    return {"name": name, "input": str(path), "units": fitted.units, "fps": fitted.fps,
            "warnings": list(dict.fromkeys(notes)), "quality": quality_dict(q)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--inject", action="store_true",
                    help="also the 50 m wrist and the kinepose19_adult chain")
    args = ap.parse_args()
    data = Path(args.data)
    vp, cmu = data / "videopose3d_h36m17.npy", data / "cmu_01_01.bvh"
    if not vp.is_file() or not cmu.is_file():
        print(f"needs {vp} and {cmu} (the shared data)", file=sys.stderr)
        return 1
    print(f"machine: {_machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    frame = FileFitConfig(fit=FitOptions())
    runs = [report("VideoPose3D (default sequence fit)", vp, frame),
            report("CMU 01_01 (default sequence fit)", cmu, frame)]
    if args.inject:
        with tempfile.TemporaryDirectory() as tmp:
            x = np.load(vp)
            x[400, 13] += [50000.0, 0.0, 0.0]  # LWrist 50 m off in one frame
            spiked = Path(tmp) / "videopose3d_wrist50m.npy"
            np.save(spiked, x)
            runs.append(report("VideoPose3D, LWrist 50 m off in frame 400", spiked, frame))
        runs.append(report("VideoPose3D, skeleton kinepose19_adult", vp,
                           FileFitConfig(skeleton="kinepose19_adult")))
    out = ROOT / "experiments" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "quality_report.json").write_text(json.dumps(
        {"machine": _machine(), "runs": runs}, indent=1, allow_nan=False))
    print(f"\nwrote {out / 'quality_report.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
