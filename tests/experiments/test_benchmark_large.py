"""experiments/benchmark.py's large-batch section (the GPU benchmark path), run tiny on CPU."""

from __future__ import annotations

import pytest

pytest.importorskip("jsonargparse")

#: experiment smoke tests: a few seconds each (still run by default and in CI)
pytestmark = pytest.mark.slow


def test_large_section_runs_on_cpu(tmp_path, load_experiment):
    mod = load_experiment("benchmark")
    report = mod.main(["--sections", "large", "--device", "cpu", "--large-frames", "60",
                       "--dtypes", "float32", "--methods", "lm", "--threads", "1",
                       "--out", str(tmp_path)])
    rows = report["large"]
    assert [(r["mode"], r["batch"], r["frames"]) for r in rows] == [("frame", 2, 30),
                                                                    ("sequence", 1, 60)]
    assert all(r["device"] == "cpu" and r["fps"] > 0 for r in rows)
    assert (tmp_path / "benchmark.json").exists()
