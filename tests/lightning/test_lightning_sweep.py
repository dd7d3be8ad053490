"""``kinepose sweep``: Optuna on a SQLite study, resumed, killed trials, parallel workers."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import pytest
import yaml

optuna = pytest.importorskip("optuna")
pytest.importorskip("lightning")

from kinepose_torch.cli.main import main  # noqa: E402
from kinepose_torch.lightning.sweep import open_study, run_sweep  # noqa: E402
from kinepose_torch.lightning.sweep_config import load_sweep_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TINY = {"name": "tiny", "sampler": {"type": "random", "seed": 1},
        "heartbeat": {"interval": 1, "grace": 2},
        "objective": {"kind": "synthetic_mpjas",
                      "data": {"set": "ablation", "frames": 6, "seed": 0},
                      "fit": {"mode": "patch", "patch_size": 3, "max_iter": 3}},
        "space": {"temporal_weight": {"type": "float", "low": 0.0, "high": 1.0},
                  "init": {"type": "categorical", "choices": ["analytic", "rest"]}}}


def _write(tmp_path: Path, cfg: dict, name: str = "sweep.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg))
    return p


def _csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_sweep_resumes_and_fails_killed_trials(tmp_path, capsys):
    cfg = _write(tmp_path, TINY)
    out = tmp_path / "run"
    assert main(["sweep", str(cfg), "--trials", "2", "--out", str(out)]) == 0
    assert (out / "study.db").is_file()
    assert len(_csv(out / "results.csv")) == 2
    # a worker killed mid-trial: a RUNNING trial whose heartbeat stopped
    study = open_study(load_sweep_config(cfg), f"sqlite:///{out / 'study.db'}")
    ghost = study.ask()
    study._storage.record_heartbeat(ghost._trial_id)
    time.sleep(2.5)
    summary = run_sweep(cfg, 2, out, workers=2, log=lambda *_: None)
    assert summary["complete"] == 4 and summary["failed"] == 1
    trials = study.get_trials(deepcopy=False)
    assert len(trials) == 5
    assert trials[ghost.number].state == optuna.trial.TrialState.FAIL
    rows = _csv(out / "results.csv")
    assert sorted(int(r["trial"]) for r in rows) == [0, 1, 3, 4]
    assert all(0.0 <= float(r["temporal_weight"]) <= 1.0 and float(r["objective"]) > 0
               for r in rows)
    md = (out / "results.md").read_text()
    assert "4 complete, 1 failed" in md and md.count("\n| ") == 5
    assert (out / "objective_vs_params.png").stat().st_size > 0


def test_grid_sweep_runs_each_point_once_across_runs(tmp_path):
    grid = {**TINY, "sampler": {"type": "grid"},
            "space": {"temporal_weight": {"type": "categorical", "choices": [0.0, 0.5]},
                      "init": {"type": "categorical", "choices": ["analytic", "rest"]}}}
    cfg = _write(tmp_path, grid)
    out = tmp_path / "grid"
    assert run_sweep(cfg, 3, out, log=lambda *_: None)["complete"] == 3
    lines: list[str] = []
    assert run_sweep(cfg, 3, out, log=lines.append)["complete"] == 4  # 1 point was left
    assert any("1 grid point(s) left" in s for s in lines)
    rows = _csv(out / "results.csv")
    assert sorted((float(r["temporal_weight"]), r["init"]) for r in rows) == \
        [(0.0, "analytic"), (0.0, "rest"), (0.5, "analytic"), (0.5, "rest")]


@pytest.mark.parametrize("patch, needle", [
    ({"spaec": {}}, "spaec: unknown key"),
    ({"sampler": {"type": "tpe", "seed": "zero"}}, "sampler.seed: expected int"),
    ({"space": {"temporal_weight": {"type": "float", "low": 0.0}}},
     "space.temporal_weight.high: missing"),
    ({"space": {"lambda": {"type": "float", "low": 0.0, "high": 1.0}}},
     "space.lambda: not a fit option"),
    ({"objective": {"kind": "link_error", "data": {"path": "no/such/folder"}}},
     "objective.data.path: no/such/folder: no such file"),
    ({"objective": {"kind": "train", "data": {"config": "missing.yaml"}}},
     "objective.data.config: missing.yaml: no such file"),
    ({"sampler": {"type": "grid"}}, "grid sampler needs choices or a step"),
])
def test_bad_sweep_config_names_the_key(tmp_path, capsys, patch, needle):
    cfg = _write(tmp_path, {**TINY, **patch})
    out = tmp_path / "never"
    assert main(["sweep", str(cfg), "--trials", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert needle in err and str(cfg) in err
    assert not out.exists()  # nothing started


def test_missing_config_file(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.yaml"), "--trials", "1",
                 "--out", str(tmp_path / "o")]) == 1
    assert "nope.yaml" in capsys.readouterr().err


def test_shipped_sweep_configs_parse():
    for p in sorted((ROOT / "configs" / "sweeps").glob("*.yaml")):
        cfg = load_sweep_config(p)
        assert cfg.space and cfg.objective
    grid = load_sweep_config(ROOT / "configs" / "sweeps" / "lambda_ablation.yaml")
    assert grid.sampler == "grid"
    assert len(grid.space["temporal_weight"].grid_values()) == 8


def test_resumed_sweep_never_repeats_a_trial(tmp_path):
    """Before: a resumed study restarted the sampler's stream, so with a fixed seed the new
    trials repeated the first run's (trials 0, 2 and 3 identical)."""
    from kinepose_torch.lightning.sweep import sampler_seed

    cfg = _write(tmp_path, {**TINY, "space": {"temporal_weight": TINY["space"]["temporal_weight"]}})
    out = tmp_path / "resume"
    for _ in range(2):
        assert run_sweep(cfg, 1, out, log=lambda *_: None)["complete"] >= 1
    values = [float(r["temporal_weight"]) for r in _csv(out / "results.csv")]
    assert len(values) == 2 and len(set(values)) == 2
    assert sampler_seed(1, 0, 0) == 1 and sampler_seed(1, 0, 3) != sampler_seed(1, 0, 4)
