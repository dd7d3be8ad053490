"""experiments/bench_overhead.py (the fixed-cost benchmark), run tiny."""

from __future__ import annotations

import pytest

#: experiment smoke tests: a few seconds each (still run by default and in CI)
pytestmark = pytest.mark.slow


def test_bench_overhead_runs(tmp_path, load_experiment):
    mod = load_experiment("bench_overhead")
    report = mod.main(["--sections", "short,stages,ops,stream", "--repeat", "1",
                       "--profile-calls", "1", "--frames", "3", "--out", str(tmp_path)])
    assert [r["frames"] for r in report["short"]] == [30, 30, 1]
    assert all(r["ms"] > 0 and r["cpu_ms"] >= 0 for r in report["short"])
    assert all(r["total_ms"] > 0 and r["LM solve"] > 0 for r in report["stages"])
    assert len(report["ops"]) == 4 and all(r["aten_ops"] > 0 for r in report["ops"])
    assert [(r["root_temporal"], r["lag"]) for r in report["stream"]] == [
        (rt, lag) for rt in ("relative", "vector") for lag in (0, 2, 5)]
    assert (tmp_path / "bench_overhead.json").exists()
