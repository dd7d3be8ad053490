"""Smoke tests of the robustness experiments (tiny runs; the knobs they set are restored)."""

from __future__ import annotations

import json

import pytest

from kinepose_torch.ik import fidelity, fitter, segments


@pytest.mark.slow
def test_robust_benchmark_runs_and_restores_its_knobs(tmp_path, load_experiment):
    saved = (segments.MARGIN, fidelity.ROBUST_REFERENCE, fitter.sequence_init)
    out = load_experiment("robust_benchmark").main(
        ["--clips", "2", "--frames", "12", "--temporal", "adaptive", "--plain-start",
         "--plain-reference", "--guard-margin", "4", "--out", str(tmp_path)])
    assert (segments.MARGIN, fidelity.ROBUST_REFERENCE, fitter.sequence_init) == saved
    (row,) = out["rows"]
    assert row["clips"] == 2 and row["silent_over_5"] <= row["over_5"] <= row["over_2"] <= 2
    assert json.loads((tmp_path / "robust_benchmark.json").read_text())["rows"][0]["frames"] == 12


@pytest.mark.slow
def test_robust_decompose_runs(tmp_path, load_experiment):
    out = load_experiment("robust_decompose").main(
        ["--clips", "3", "--frames", "12", "--out", str(tmp_path)])
    assert sum(out["kinds"].values()) == len(out["rows"]) <= 3
    assert out["E_mean"] >= 0 and (tmp_path / "robust_decompose.json").exists()
