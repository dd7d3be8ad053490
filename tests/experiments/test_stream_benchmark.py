"""experiments/stream_benchmark.py (streaming accuracy and latency), run tiny."""

from __future__ import annotations

import json

import pytest

#: experiment smoke tests: a few seconds each (still run by default and in CI)
pytestmark = pytest.mark.slow


def test_stream_benchmark_runs(tmp_path, load_experiment):
    mod = load_experiment("stream_benchmark")
    out = tmp_path / "stream.json"
    report = mod.main(["--clips", "1", "--frames", "12", "--lags", "0,2", "--out", str(out)])
    rows = {r["row"]: r for r in report["rows"]}
    assert set(rows) == {"offline", "offline paper", "frame", "1b", "stream lag 0",
                         "stream lag 2", "stream held lag 0", "stream held lag 2"}
    for name in ("stream lag 0", "stream held lag 2"):
        r = rows[name]
        assert r["E_mean"] >= 0 and r["p95_ms"] >= r["median_ms"] > 0
        assert r["ratio"] == pytest.approx(r["E_mean"] / rows["offline"]["E_mean"])
    assert json.loads(out.read_text())["machine"]["cpu_cores"] >= 1


def test_warmed_up_mask(load_experiment):
    import torch

    mod = load_experiment("stream_benchmark")
    straight = torch.tensor([[[True, False], [False, True], [True, True], [False, False]]])
    assert mod.warmed_up(straight).tolist() == [[False, True, True, True]]
