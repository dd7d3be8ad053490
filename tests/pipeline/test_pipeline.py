"""The file pipeline (kinepose_torch.pipeline): FileFitConfig, fit_file, export, check_outputs,
called directly, and the CLI mapping its arguments onto the same config."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.cli.main import build_parser, main
from kinepose_torch.cli.options import file_fit_config
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.options import FitOptions
from kinepose_torch.pipeline import (
    FileFitConfig,
    check_outputs,
    export,
    fit_and_export,
    fit_file,
)


@pytest.fixture(scope="module")
def mm_clip():
    sk = kp.load_skeleton(dtype=torch.float64)
    return (paper_sequences(sk, seed=3, frames=6).keypoints[0] * 1000.0).numpy()


def test_config_is_frozen_validated_and_picklable():
    c = FileFitConfig(fit=FitOptions(mode="frame"), units="mm", fps=30)
    assert c.fps == 30.0 and isinstance(c.fps, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.units = "m"  # type: ignore[misc]
    assert pickle.loads(pickle.dumps(c)) == c  # Lightning ranks receive it
    for bad, name in [({"units": "feet"}, "FileFitConfig.units"),
                      ({"fps": 0}, "FileFitConfig.fps"),
                      ({"lag": -1}, "FileFitConfig.lag"),
                      ({"up_axis": "w"}, "FileFitConfig.up_axis"),
                      ({"dtype": "float16"}, "FileFitConfig.dtype"),
                      ({"overwrite": "yes"}, "FileFitConfig.overwrite"),
                      ({"fit": {"mode": "frame"}}, "FileFitConfig.fit")]:
        with pytest.raises(ValueError, match=name):
            FileFitConfig(**bad)


def test_from_mapping_takes_flat_names_and_names_the_unknown():
    c = FileFitConfig.from_mapping({"mode": "patch", "patch_size": 3, "temporal_weight": 0.2,
                                    "units": "mm", "format": "h36m17"})
    assert c.fit == FitOptions(mode="patch", patch_size=3, temporal_weight=0.2)
    assert c.units == "mm" and c.format == "h36m17"
    with pytest.raises(ValueError, match=r"sweep.yaml: unknown option\(s\) \['lam'\]"):
        FileFitConfig.from_mapping({"lam": 0.1}, where="sweep.yaml")
    assert "temporal_weight" in FileFitConfig.flat_names()
    assert "fit" not in FileFitConfig.flat_names()


def test_cli_arguments_map_to_one_config():
    args = build_parser().parse_args(
        ["fit", "in.npy", "--out", "o.bvh", "--patch", "3", "--lambda", "0.2", "--units",
         "mm", "--fps", "25", "--float64", "--force", "--no-scale", "--up-axis=-y",
         "--min-confidence", "0.3", "--method", "lbfgs"])
    c = file_fit_config(args)
    assert c == FileFitConfig(
        fit=FitOptions(mode="patch", patch_size=3, temporal_weight=0.2, method="lbfgs",
                       min_confidence=0.3),
        units="mm", fps=25.0, dtype="float64", overwrite=True, scale=False, up_axis="-y")


def test_pipeline_called_directly_writes_what_the_cli_writes(mm_clip, tmp_path):
    src = tmp_path / "clip.npy"
    np.save(src, mm_clip)
    assert main(["fit", str(src), "--out", str(tmp_path / "cli.bvh"), "--mode", "frame",
                 "--fps", "30", "--units", "mm"]) == 0
    config = FileFitConfig(fit=FitOptions(mode="frame"), fps=30, units="mm")
    fitted = fit_file(src, config)
    assert fitted.summary["mode"] == "frame" and fitted.fps == 30.0
    assert fitted.result.params.shape[0] == len(mm_clip)
    export(tmp_path / "api.bvh", fitted, config)
    cli_text = (tmp_path / "cli.bvh").read_text()
    api_text = (tmp_path / "api.bvh").read_text()
    assert api_text.splitlines()[:-len(mm_clip)] == cli_text.splitlines()[:-len(mm_clip)]
    a = np.loadtxt(api_text.splitlines()[-len(mm_clip):])
    b = np.loadtxt(cli_text.splitlines()[-len(mm_clip):])
    np.testing.assert_allclose(a, b, atol=1e-3)  # same fit; float32 on this CPU


def test_fit_and_export_checks_every_output_first(mm_clip, tmp_path):
    src = tmp_path / "clip.npy"
    np.save(src, mm_clip)
    (tmp_path / "b.npz").write_bytes(b"mine")
    config = FileFitConfig(fit=FitOptions(mode="frame"), units="mm")
    with pytest.raises(FileExistsError, match="pass --force"):
        fit_and_export(src, [tmp_path / "a.bvh", tmp_path / "b.npz"], config)
    assert not (tmp_path / "a.bvh").exists()
    assert (tmp_path / "b.npz").read_bytes() == b"mine"
    with pytest.raises(ValueError, match="is the input file"):
        check_outputs([tmp_path / "in.csv"], [tmp_path / "in.csv"])
    with pytest.raises(ValueError, match="unknown output type '.txt'"):
        check_outputs([tmp_path / "x.txt"])
    with pytest.raises(ValueError, match="--out-units cm applies to .bvh outputs only"):
        fit_and_export(src, tmp_path / "a.npz", dataclasses.replace(config, out_units="cm"))
    notes: list[str] = []
    s = fit_and_export(src, tmp_path / "a.csv", config, on_warning=notes.append)
    assert (tmp_path / "a.csv").is_file() and s["warnings"] == notes
    assert s["line"].startswith("clip.npy: 6 frames -> ")


@pytest.mark.parametrize("online", [False, True])
def test_summary_figures_are_the_quality_reports(mm_clip, tmp_path, online):
    """The summary's link error and ROM counts are the quality report's, which agrees with
    the fit's own FitResult.quality and with the metric functions they replace."""
    from kinepose_torch.eval.metrics import fit_quality, on_bound

    src = tmp_path / "clip.npy"
    x = mm_clip.copy()
    x[2, 5] = np.nan  # a missing keypoint: its link is left out of the frame's mean
    np.save(src, x)
    fitted = fit_file(src, FileFitConfig(fps=30, units="mm", online=online))
    s, q, res = fitted.summary, fitted.report, fitted.result
    assert s["link_error_deg"] == q.mean_link_error_deg
    assert s["frames_on_bound"] == q.frames_on_bound
    assert s["frames_on_bound_per_dof"] == q.frames_on_bound_per_dof
    assert s["frames_bridged"] == q.frames_bridged
    assert fitted.quality is q.frame_error_deg
    if not online:  # the stream's result holds no keypoints of its own
        assert res.quality.mean_link_error_deg == pytest.approx(q.mean_link_error_deg)
        assert res.quality.frames_on_bound_per_dof == q.frames_on_bound_per_dof
    sk = fitted.skeleton
    old = fit_quality(res.positions, fitted.canonical, sk)
    torch.testing.assert_close(q.frame_error_deg, old.double(), rtol=1e-5, atol=1e-5)
    at = on_bound(res.params, sk, 1e-4)
    assert q.frames_on_bound == int(at.any(-1).sum())
    assert q.frames_on_bound_fraction == q.frames_on_bound / len(x)
