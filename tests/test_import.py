"""``import kinepose_torch`` stays light: no heavy optional dependency is loaded."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("scipy", "matplotlib", "lightning", "pytorch_lightning", "pytorch_kinematics", "optuna",
         "jsonargparse")


def test_import_loads_no_heavy_modules():
    code = (
        "import sys, kinepose_torch\n"
        f"heavy = {HEAVY!r}\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy)\n"
        "assert not bad, bad\n"
        "assert kinepose_torch.__version__\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_public_names_exist():
    import kinepose_torch

    missing = [n for n in kinepose_torch.__all__ if not hasattr(kinepose_torch, n)]
    assert not missing
    assert len(set(kinepose_torch.__all__)) == len(kinepose_torch.__all__)
