"""Smoke test of experiments/bandai_fast.py on the shortest Bandai clip (skips without
../shared: the clips are not part of the repository)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


@pytest.mark.slow
@pytest.mark.skipif(not (DATA / "bandai" / "respond_normal_001.bvh").exists(),
                    reason="needs ../shared/data/bandai")
def test_one_clip_reports_the_rule_and_the_errors(load_experiment, tmp_path):
    mod = load_experiment("bandai_fast")
    out = mod.main(["--motions", "respond", "--noise", "20", "--data", str(DATA),
                    "--out", str(tmp_path)])
    (row,) = out["clips"]
    assert row["clip"] == "respond_normal_001" and row["frames"] == 106
    for fit in ("default", "frame", "paper"):
        assert 0 < row[fit]["truth_error_deg"] < 30
    assert row["default"]["violations"] <= row["bent_limb_frames"]
    saved = json.loads((tmp_path / "bandai_fast.json").read_text())
    assert saved["clips"][0]["clip"] == "respond_normal_001"
