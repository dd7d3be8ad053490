"""The error hierarchy (kinepose_torch.core.errors): one KinePoseError base, a ValueError, and
the kind each part of the package raises."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import kinepose_torch as kp
from kinepose_torch.core.errors import (
    ConfigError,
    FormatError,
    InputError,
    KinePoseError,
    OptionsError,
)


def test_every_kind_is_a_kinepose_error_and_a_value_error():
    for cls in (InputError, FormatError, ConfigError, OptionsError):
        assert issubclass(cls, KinePoseError) and issubclass(cls, ValueError)
    assert {kp.KinePoseError, kp.InputError, kp.FormatError, kp.ConfigError,
            kp.OptionsError} == {KinePoseError, InputError, FormatError, ConfigError,
                                 OptionsError}


def test_options_raise_options_error():
    with pytest.raises(OptionsError, match="FitOptions.mode"):
        kp.FitOptions(mode="sideways")
    with pytest.raises(OptionsError, match="unknown option"):
        kp.LMOptions.from_kwargs(max_iters=3)
    from kinepose_torch.pipeline import FileFitConfig

    with pytest.raises(OptionsError, match="FileFitConfig.units"):
        FileFitConfig(units="feet")


def test_bad_points_raise_input_error():
    model = kp.KinePose(kp.load_skeleton())
    with pytest.raises(InputError):
        model.fit(torch.zeros(4, 17, 2))


def test_bad_files_raise_format_error(tmp_path):
    p = tmp_path / "pose.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(FormatError, match="pose.csv"):
        kp.read_keypoints(p, "h36m17")
    with pytest.raises(ConfigError, match="unknown keypoint format 'nope'"):
        kp.load_keypoint_format("nope")  # a built-in config looked up by name


def test_bad_skeleton_config_raises_config_error():
    with pytest.raises(ConfigError, match="unknown key"):
        kp.core.parse_skeleton_config({"name": "x", "joints": [], "colour": 1})


def test_a_caller_catching_value_error_keeps_working():
    try:
        kp.FitOptions(patch_size=0)
    except ValueError as e:
        assert isinstance(e, KinePoseError)
    arr = np.zeros((3, 5))
    with pytest.raises(ValueError):
        kp.KinePose(kp.load_skeleton()).fit(arr)
