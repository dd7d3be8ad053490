"""Body side and mirror twin from joint / keypoint names."""

from __future__ import annotations

import pytest

from kinepose_torch.core.config import load_skeleton_config
from kinepose_torch.keypoints.formats import list_formats, load_keypoint_format
from kinepose_torch.keypoints.sides import body_side, mirror_name


@pytest.mark.parametrize("name, side, twin", [
    ("LHip", "L", "RHip"), ("RShoulder", "R", "LShoulder"),
    ("left_hip", "L", "right_hip"), ("right_wrist", "R", "left_wrist"),
    ("LeftUpLeg", "L", "RightUpLeg"), ("RightArm", "R", "LeftArm"),
    ("LEFT_KNEE", "L", "RIGHT_KNEE"), ("KneeL", "L", "KneeR"), ("ElbowR", "R", "ElbowL"),
    ("hip_l", "L", "hip_r"), ("ankle_r", "R", "ankle_l"),
    ("Pelvis", "C", "Pelvis"), ("Neck", "C", "Neck"), ("Spine1", "C", "Spine1"),
    ("Lumbar", "C", "Lumbar"), ("HIP", "C", "HIP"),
])
def test_body_side_and_mirror(name, side, twin):
    assert body_side(name) == side
    assert mirror_name(name) == twin
    assert mirror_name(twin) == name


@pytest.mark.parametrize("fmt", list_formats() + ["skeleton:kinepose19"])
def test_builtin_names_pair_up(fmt):
    names = ([j.name for j in load_skeleton_config(fmt.split(":")[1]).joints]
             if fmt.startswith("skeleton:") else load_keypoint_format(fmt).keypoints)
    sided = [n for n in names if body_side(n) != "C"]
    assert sided, fmt
    assert all(mirror_name(n) in names and body_side(mirror_name(n)) != body_side(n)
               for n in sided)
    assert sum(body_side(n) == "L" for n in names) == sum(body_side(n) == "R" for n in names)
