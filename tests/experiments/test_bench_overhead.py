"""experiments/bench_overhead.py (the fixed-cost benchmark), run tiny."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: experiment smoke tests: a few seconds each (still run by default and in CI)
pytestmark = pytest.mark.slow


def test_bench_overhead_runs(tmp_path):
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        spec = importlib.util.spec_from_file_location("_exp_bench_overhead",
                                                      ROOT / "experiments" / "bench_overhead.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        report = mod.main(["--sections", "short,stages,ops,stream", "--repeat", "1",
                           "--profile-calls", "1", "--frames", "3", "--out", str(tmp_path)])
    finally:
        sys.path.remove(str(ROOT / "experiments"))
    assert [r["frames"] for r in report["short"]] == [30, 30, 1]
    assert all(r["ms"] > 0 and r["cpu_ms"] >= 0 for r in report["short"])
    assert all(r["total_ms"] > 0 and r["LM solve"] > 0 for r in report["stages"])
    assert len(report["ops"]) == 4 and all(r["aten_ops"] > 0 for r in report["ops"])
    assert [(r["root_temporal"], r["lag"]) for r in report["stream"]] == [
        (rt, lag) for rt in ("relative", "vector") for lag in (0, 2, 5)]
    assert (tmp_path / "bench_overhead.json").exists()
