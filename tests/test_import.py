"""``import kinepose_torch`` stays light: no heavy optional dependency is loaded."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("scipy", "matplotlib", "lightning", "pytorch_lightning", "pytorch_kinematics", "optuna",
         "jsonargparse", "roma", "numba", "opensim", "viser", "bpy", "pygltflib")


def _runs_ok(code: str) -> None:
    """``code`` in a fresh interpreter (nothing imported yet) ends by printing ``ok``."""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_import_loads_no_heavy_modules():
    code = (
        "import sys, kinepose_torch\n"
        f"heavy = {HEAVY!r}\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy)\n"
        "assert not bad, bad\n"
        "assert kinepose_torch.__version__\n"
        "print('ok')\n"
    )
    _runs_ok(code)


def test_a_fit_loads_no_roma_nor_dynamo():
    """roma's import loads ``torch._dynamo`` (seconds); a default fit never needs it."""
    code = (
        "import sys, torch, kinepose_torch as kp\n"
        "from tests.conftest import h36m_keypoints\n"
        "from kinepose_torch.keypoints.formats import load_keypoint_format\n"
        "sk = kp.load_skeleton('kinepose19')\n"
        "names = load_keypoint_format('h36m17').keypoints\n"
        "x = h36m_keypoints(sk, 0.1 * torch.ones(8, sk.num_params), names)\n"
        "for mode in ('sequence', 'frame'):\n"
        "    kp.KinePose(sk).fit(x, mode=mode)\n"
        "bad = sorted(m for m in ('roma', 'torch._dynamo') if m in sys.modules)\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_public_names_exist():
    import kinepose_torch

    missing = [n for n in kinepose_torch.__all__ if not hasattr(kinepose_torch, n)]
    assert not missing
    assert len(set(kinepose_torch.__all__)) == len(kinepose_torch.__all__)
    assert len(kinepose_torch.__all__) <= 26  # what a user needs; the rest in subpackages


def test_subpackages_hold_the_rest_and_moved_names_say_where():
    import kinepose_torch as kp

    for sub in ("core", "ik", "io", "eval", "keypoints"):
        pkg = getattr(kp, sub)
        missing = [n for n in pkg.__all__ if not hasattr(pkg, n)]
        assert not missing, (sub, missing)
        assert set(pkg.__all__) <= set(dir(pkg))
    for name, sub in kp._MOVED.items():
        assert name in getattr(kp, sub).__all__, (name, sub)
        assert name not in kp.__all__
    assert kp.ik.KinePose is kp.KinePose and kp.eval.mpjas.__module__.endswith("metrics")
    with pytest.raises(AttributeError, match=r"it moved to kinepose_torch\.eval\.mpjas"):
        kp.mpjas  # noqa: B018
    with pytest.raises(AttributeError, match="has no attribute 'nope'$"):
        kp.nope  # noqa: B018


def test_version_and_help_import_no_torch():
    """``kinepose --version`` and ``kinepose --help`` answer before torch is imported."""
    code = (
        "import sys, contextlib, io\n"
        "from kinepose_torch.cli.main import main\n"
        "for argv in (['--version'], ['--help'], []):\n"
        "    out = io.StringIO()\n"
        "    with contextlib.redirect_stdout(out):\n"
        "        try:\n"
        "            main(argv)\n"
        "        except SystemExit as e:\n"
        "            assert e.code == 0, e.code\n"
        "    assert 'kinepose' in out.getvalue()\n"
        "bad = sorted(m for m in ('torch', 'numpy', 'numba', 'roma') if m in sys.modules)\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    _runs_ok(code)


def test_every_public_name_loads_without_heavy_modules():
    """The lazy top-level names all resolve, and none pulls in a heavy optional dependency."""
    code = (
        "import sys, kinepose_torch as kp\n"
        "for name in kp.__all__:\n"
        "    getattr(kp, name)\n"
        "kp.io.read_bvh, kp.ik.get_solver, kp.eval.mpjas, kp.core.SkeletonConfig\n"
        "kp.keypoints.scale_skeleton, kp.pipeline.fit_file\n"
        f"heavy = {HEAVY!r}\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy)\n"
        "assert not bad, bad\n"
        "assert 'torch._dynamo' not in sys.modules\n"
        "print('ok')\n"
    )
    _runs_ok(code)
