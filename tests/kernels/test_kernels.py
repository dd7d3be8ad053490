"""The kernel package's contract: one availability check, one backend vocabulary, kernel groups
switched off for comparisons, one table builder (kinepose_torch/kernels/)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest
import torch

from kinepose_torch import load_skeleton
from kinepose_torch.ik.initialization import analytic_init
from kinepose_torch.ik.options import LBFGSOptions, LMOptions
from kinepose_torch.ik.problem import build_problem
from kinepose_torch.ik.solvers.lm import lm_backend, solve_lm
from kinepose_torch.kernels import (
    BACKENDS,
    check_backend,
    kernels_enabled,
    numba_available,
    switched_off,
    use_numba,
)
from kinepose_torch.kernels.tables import chain_tables, fk_tables
from kinepose_torch.keypoints.formats import load_keypoint_format

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba not installed")


@pytest.fixture
def sk(skeleton64):
    return skeleton64


@pytest.fixture
def problem(sk):
    targets = sk.target_indices(list(load_keypoint_format("h36m17").keypoints))
    pos = sk(sk.rest_params((2, 1))).positions
    kp = torch.full((2, 1, 17, 3), float("nan"), dtype=pos.dtype)
    kp[:, :, targets[targets >= 0]] = pos[:, :, targets >= 0]
    return build_problem(sk, kp, targets)


def test_backend_values_everywhere(sk, problem):
    """Every ``backend=`` takes exactly auto/torch/numba; the message lists them."""
    assert BACKENDS == ("auto", "torch", "numba")
    for bad in ("fused", "batched", "cuda", None, 1):
        with pytest.raises(ValueError, match="'auto', 'torch', 'numba'"):
            check_backend(bad)
        with pytest.raises(ValueError, match="backend"):
            LMOptions(backend=bad)  # type: ignore[arg-type]
    args = (problem.target_local[:, 0], problem.weight_local[:, 0],
            problem.target_global[:, 0], problem.weight_global[:, 0])
    with pytest.raises(ValueError, match="'auto', 'torch', 'numba'"):
        analytic_init(sk, *args, backend="fused")
    with pytest.raises(ValueError, match="backend"):
        solve_lm(problem, backend="fused")
    for value in BACKENDS[:2]:
        assert LMOptions(backend=value).backend == value
    # L-BFGS has no kernels: it chooses its optimizer, not a backend
    assert "backend" not in {f.name for f in dataclasses.fields(LBFGSOptions)}


def test_lm_backend_is_the_one_choice(problem):
    """lm_backend: torch when asked, for a cost history, and where numba is off; numba on CPU."""
    assert lm_backend(problem, LMOptions(backend="torch")) == "torch"
    assert lm_backend(problem, LMOptions(track_cost_history=True)) == "torch"
    with pytest.raises(ValueError, match="track_cost_history"):
        lm_backend(problem, LMOptions(backend="numba", track_cost_history=True))
    with switched_off("lm"):
        assert lm_backend(problem) == "torch"
        with pytest.raises(ValueError, match="numba"):
            lm_backend(problem, LMOptions(backend="numba"))
    assert lm_backend(problem) == ("numba" if numba_available() else "torch")


def test_switched_off_groups_and_restores():
    before = {p: kernels_enabled(p) for p in ("lm", "setup")}
    with switched_off("setup"):
        assert not kernels_enabled("setup")
        assert kernels_enabled("lm") == before["lm"]
        assert not use_numba("auto", True, "setup", "x")
        with pytest.raises(ValueError, match="x: backend='numba' needs numba"):
            use_numba("numba", True, "setup", "x")
    assert {p: kernels_enabled(p) for p in ("lm", "setup")} == before
    with pytest.raises(ValueError, match="kernel group"):
        with switched_off("init"):
            pass
    assert not use_numba("torch", True, "lm", "x")
    assert not use_numba("auto", False, "lm", "x")


def test_chain_tables_built_once_and_shared(sk):
    """One builder: the FK tables are the chain's, cached on the skeleton; float32 skeletons
    give the same float64 tables."""
    ct = chain_tables(sk)
    assert chain_tables(sk) is ct
    assert fk_tables(sk) is fk_tables(sk)
    assert all(a is b for a, b in zip(fk_tables(sk), ct, strict=True))
    j = sk.num_joints
    assert ct.parents.shape == (j,) and ct.rest_local.shape == (j, 3, 3)
    assert ct.euler_axes.shape == (j, 3) and ct.intrinsic.dtype == bool
    ct32 = chain_tables(load_skeleton("kinepose19", dtype=torch.float32))
    assert ct32.offsets.dtype == ct.offsets.dtype
    torch.testing.assert_close(torch.from_numpy(ct32.offsets), torch.from_numpy(ct.offsets),
                               rtol=1e-6, atol=1e-6)


def test_kernel_package_imports_no_numba():
    """The support, table and conversion modules (what the torch paths import) load without
    numba; one jit setting, cached on disk."""
    code = ("import sys\n"
            "import kinepose_torch.kernels, kinepose_torch.kernels.tables, "
            "kinepose_torch.kernels.convert\n"
            "assert 'numba' not in sys.modules, 'numba imported'\n"
            "print('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_one_jit_setting():
    """``njit`` appears once in the package (kernels/jit.py); no other module compiles."""
    import pathlib
    import re

    import kinepose_torch

    root = pathlib.Path(kinepose_torch.__file__).parent
    pattern = re.compile(r"^\s*(import numba\b|from numba\b)|\bnjit\(", re.M)
    users = sorted(str(p.relative_to(root)) for p in root.rglob("*.py")
                   if pattern.search(p.read_text()))
    assert users == ["kernels/jit.py"], users


@needs_numba
def test_every_kernel_cached_on_disk():
    """Each compiled function of every kernel module has numba's on-disk cache (a later process
    loads the machine code instead of compiling)."""
    import importlib

    from numba.core.registry import CPUDispatcher

    from kinepose_torch.kernels.support import KERNEL_MODULES

    count = 0
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == name:
                assert type(obj._cache).__name__ == "FunctionCache", (name, obj)
                assert obj.targetoptions["nogil"] is True
                count += 1
    assert count >= 30
