"""Skeleton config schema: validation errors, user chains, round trip, loading."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
import yaml

from kinepose_torch.core.config import (
    SkeletonConfig,
    load_skeleton_config,
    parse_skeleton_config,
)
from kinepose_torch.core.skeleton import Skeleton, load_skeleton

ROT_AXES = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]  # a proper rotation (cyclic permutation)


def base() -> dict:
    """A small valid chain: root -> a -> b, root -> c."""
    return {
        "name": "tiny",
        "units": "m",
        "joints": [
            {"name": "root", "parent": None, "position": [0, 0, 0], "type": "root"},
            {"name": "a", "parent": "root", "position": [0, 0, 1], "axes": ROT_AXES,
             "rom": {"x": [-1, 1], "z": [-0.5, 0.5]}},
            {"name": "b", "parent": "a", "position": [0, 0, 2], "type": "fixed"},
            {"name": "c", "parent": "root", "position": [1, 0, 0], "rom": {"y": [0, 2]}},
        ],
        "targets": {"root": "R", "a": "A", "b": "B", "c": "C"},
        "loss_vectors": {"local": [["root", "a"], ["a", "b"]], "global": [["root", "b"]]},
    }


def with_joint(i: int, **changes) -> dict:
    d = base()
    d["joints"][i].update(changes)
    return d


def raises(data, *words):
    """Parsing ``data`` raises a ValueError whose message contains every word."""
    with pytest.raises(ValueError) as e:
        parse_skeleton_config(data)
    msg = str(e.value)
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"
    return msg


def test_base_is_valid():
    cfg = parse_skeleton_config(base())
    assert [j.name for j in cfg.joints] == ["root", "a", "b", "c"]
    assert cfg.joints[1].rom == ((-1.0, 1.0), None, (-0.5, 0.5))
    assert cfg.joints[2].type == "fixed" and cfg.joints[3].type == "euler"


def test_unknown_top_level_key():
    d = base()
    d["jionts"] = []
    raises(d, "jionts")


def test_unknown_joint_key():
    raises(with_joint(1, romm={"x": [0, 1]}), "romm", "'a'")


def test_joint_not_a_mapping():
    d = base()
    d["joints"][2] = ["b", "a"]
    raises(d, "joints[2]")


@pytest.mark.parametrize("key", ["name", "parent", "position"])
def test_missing_joint_key(key):
    d = base()
    del d["joints"][2][key]
    msg = raises(d, key)
    # with a name, the joint is named; without one, its index is
    assert ("'b'" in msg) if key != "name" else ("joints[2]" in msg)


def test_missing_joints():
    d = base()
    del d["joints"]
    raises(d, "joints")


def test_duplicate_joint():
    d = base()
    d["joints"][3]["name"] = "a"
    raises(d, "'a'", "twice")


def test_self_parent():
    raises(with_joint(2, parent="b"), "'b'", "parent", "itself")


def test_cycle_or_parent_listed_later():
    # a -> b and b -> a: whichever comes first names a parent listed after it
    d = with_joint(1, parent="b")
    raises(d, "'a'", "parent", "'b'", "listed after")


def test_nonexistent_parent():
    raises(with_joint(2, parent="nope"), "'b'", "parent", "'nope'", "does not exist")


def test_root_not_first():
    d = base()
    d["joints"][0], d["joints"][1] = d["joints"][1], d["joints"][0]
    raises(d, "'a'", "parent", "'root'")


def test_two_roots():
    raises(with_joint(3, parent=None, rom=None), "'c'", "no parent", "first")


def test_root_type_on_non_root():
    raises(with_joint(3, type="root", rom=None), "'c'", "type", "root")


def test_bad_type():
    raises(with_joint(3, type="ball"), "'c'", "type", "ball")


def test_rom_lo_gt_hi():
    raises(with_joint(1, rom={"x": [1, -1]}), "'a'", "rom.x", "lo > hi")


@pytest.mark.parametrize("rom", [{"w": [0, 1]}, {"x": [0]}, {"x": "ab"}, {"x": [0, np.inf]}],
                         ids=["axis", "short", "string", "inf"])
def test_bad_rom(rom):
    raises(with_joint(1, rom=rom), "'a'", "rom")


def test_non_orthonormal_axes():
    raises(with_joint(1, axes=[[1, 0, 0], [0, 2, 0], [0, 0, 1]]), "'a'", "axes", "orthonormal")


def test_left_handed_axes():
    raises(with_joint(1, axes=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]), "'a'", "axes", "right-handed")


@pytest.mark.parametrize("axes", [[[1, 0, 0], [0, 1, 0]], [["a", 0, 0], [0, 1, 0], [0, 0, 1]],
                                  [[1, 0, 0], [0, 1], [0, 0, 1]]], ids=["short", "str", "ragged"])
def test_axes_wrong_shape(axes):
    raises(with_joint(1, axes=axes), "'a'", "axes")


@pytest.mark.parametrize("pos", [[0, 0], [0, 0, "x"], [0, 0, float("nan")]])
def test_bad_position(pos):
    raises(with_joint(1, position=pos), "'a'", "position")


@pytest.mark.parametrize("order", ["xyx", "xYz", "ab", "xy", 3])
def test_bad_euler_order(order):
    raises(with_joint(1, euler=order), "'a'", "euler")


def test_bad_default_euler_order():
    d = base()
    d["euler"] = "xxy"
    raises(d, "euler")


def test_rom_on_fixed_joint():
    raises(with_joint(2, rom={"x": [0, 1]}), "'b'", "rom", "fixed")


def test_rom_on_root():
    raises(with_joint(0, rom={"x": [0, 1]}), "'root'", "rom", "root")


def test_dof_group_inconsistent_axes():
    d = base()
    d["joints"][1]["dof_group"] = "g"
    d["joints"][3]["dof_group"] = "g"  # c has only y, a has x and z
    raises(d, "'c'", "dof_group", "'g'", "'a'")


def test_dof_group_inconsistent_rom():
    d = base()
    d["joints"][3].update(rom={"x": [-0.5, 0.5], "z": [-0.5, 0.5]})
    d["joints"][1]["dof_group"] = "g"
    d["joints"][3]["dof_group"] = "g"
    raises(d, "'c'", "dof_group", "rom")


def test_dof_group_inconsistent_euler():
    d = base()
    d["joints"][3].update(rom={"x": [-1, 1], "z": [-0.5, 0.5]}, euler="zyx")
    d["joints"][1]["dof_group"] = "g"
    d["joints"][3]["dof_group"] = "g"
    raises(d, "'c'", "dof_group", "euler")


def test_dof_group_on_fixed_joint():
    raises(with_joint(2, dof_group="g"), "'b'", "dof_group")


def test_unknown_joint_in_targets():
    d = base()
    d["targets"]["zz"] = "Z"
    raises(d, "targets", "'zz'")


@pytest.mark.parametrize("kind", ["local", "global"])
def test_unknown_joint_in_loss_vectors(kind):
    d = base()
    d["loss_vectors"][kind].append(["a", "zz"])
    raises(d, f"loss_vectors.{kind}", "'zz'")


def test_loss_vector_joint_without_target():
    d = base()
    del d["targets"]["b"]
    raises(d, "loss_vectors.local", "'b'", "targets")


def test_loss_vector_bad_pair_and_key():
    d = base()
    d["loss_vectors"]["local"].append(["a"])
    raises(d, "loss_vectors.local[2]")
    d = base()
    d["loss_vectors"]["other"] = []
    raises(d, "loss_vectors")
    d = base()
    d["loss_vectors"]["local"].append(["a", "a"])
    raises(d, "loss_vectors.local[2]", "'a'")


# --------------------------------------------------------------------------- user chains
def user_chain() -> dict:
    """A branching chain with per-joint orders, fixed joints and a lo == hi axis."""
    return {
        "name": "arm2",
        "euler": "XYZ",
        "joints": [
            {"name": "base", "parent": None, "position": [0, 0, 0]},
            {"name": "s1", "parent": "base", "position": [0, 0, 1], "euler": "zyx",
             "rom": {"x": [-1, 1], "y": [-1, 1], "z": [-1, 1]}},
            {"name": "e1", "parent": "s1", "position": [0, 0, 2], "axes": ROT_AXES,
             "rom": {"y": [0, 2], "x": [0.3, 0.3]}},  # x fixed at 0.3
            {"name": "t1", "parent": "e1", "position": [0, 0, 3], "type": "fixed"},
            {"name": "s2", "parent": "base", "position": [0, 1, 0],
             "rom": {"x": [-1, 1], "z": [-1, 1]}},  # default order XYZ
            {"name": "t2", "parent": "s2", "position": [0, 2, 0], "type": "fixed",
             "axes": [[0, 0, 1], [1, 0, 0], [0, 1, 0]]},
        ],
    }


def test_user_chain_parses_and_builds():
    cfg = parse_skeleton_config(user_chain())
    assert [j.euler for j in cfg.joints] == ["XYZ", "zyx", "XYZ", "XYZ", "XYZ", "XYZ"]
    assert cfg.joints[2].rom == ((0.3, 0.3), (0.0, 2.0), None)
    sk = Skeleton(cfg, dtype=torch.float64)
    assert sk.parents == [-1, 0, 1, 2, 0, 4]
    assert sk.joint_children[0] == [1, 4]
    # root 3 + s1 3 + e1 1 (x is fixed) + s2 2
    assert sk.num_params == 9
    assert sk.param_names == ["base.rx", "base.ry", "base.rz", "s1.x", "s1.y", "s1.z", "e1.y",
                              "s2.x", "s2.z"]
    angles = sk.params_to_angles(sk.rest_params())
    assert angles[2, 0].item() == pytest.approx(0.3)  # the lo == hi axis is held there
    assert not bool(sk.dof_mask[2, 0]) and bool(sk.dof_mask[2, 1])
    assert sk.dof_mask[3].sum() == 0 and sk.dof_mask[5].sum() == 0


def test_user_chain_fk_matches_scipy():
    from scipy.spatial.transform import Rotation

    sk = Skeleton(parse_skeleton_config(user_chain()), dtype=torch.float64)
    g = torch.Generator().manual_seed(3)
    params = torch.rand(sk.num_params, generator=g, dtype=torch.float64) - 0.5
    out = sk(params)
    angles = sk.params_to_angles(params).numpy()
    # s1: order zyx (extrinsic), angles stored x, y, z
    r_s1 = Rotation.from_euler("zyx", angles[1][[2, 1, 0]]).as_matrix()
    np.testing.assert_allclose(out.local_rotations[1].numpy(), r_s1, atol=1e-12)
    # e1: intrinsic XYZ with x fixed at 0.3
    r_e1 = Rotation.from_euler("XYZ", [0.3, angles[2][1], 0.0]).as_matrix()
    np.testing.assert_allclose(out.local_rotations[2].numpy(), r_e1, atol=1e-12)


def test_euler_root_type_is_cardan():
    """A first joint of type euler is Cardan-parameterised (not a rotation vector)."""
    from scipy.spatial.transform import Rotation

    d = {"joints": [
        {"name": "a", "parent": None, "position": [0, 0, 0], "type": "euler", "euler": "zyx",
         "rom": {"x": [-1, 1], "y": [-1, 1], "z": [-1, 1]}},
        {"name": "b", "parent": "a", "position": [1, 0, 0]}]}
    sk = Skeleton(parse_skeleton_config(d), dtype=torch.float64)
    assert sk.num_params == 3 and sk.lower.tolist() == [-1, -1, -1]
    p = torch.tensor([0.3, 0.5, 0.7], dtype=torch.float64)
    want = Rotation.from_euler("zyx", [0.7, 0.5, 0.3]).as_matrix()
    np.testing.assert_allclose(sk(p).global_rotations[0].numpy(), want, atol=1e-12)


def test_fixed_root():
    d = {"joints": [
        {"name": "a", "parent": None, "position": [0, 0, 1], "type": "fixed"},
        {"name": "b", "parent": "a", "position": [1, 0, 1], "rom": {"z": [-1, 1]}},
        {"name": "c", "parent": "b", "position": [2, 0, 1], "type": "fixed"}]}
    sk = Skeleton(parse_skeleton_config(d), dtype=torch.float64)
    assert sk.num_params == 1
    pos = sk(torch.tensor([np.pi / 2], dtype=torch.float64)).positions
    np.testing.assert_allclose(pos.numpy(), [[0, 0, 1], [1, 0, 1], [1, 1, 1]], atol=1e-12)


# --------------------------------------------------------------------------- round trip / load
@pytest.mark.parametrize("which", ["base", "user", "kinepose19"])
def test_to_dict_round_trip(which):
    cfg = {"base": lambda: parse_skeleton_config(base()),
           "user": lambda: parse_skeleton_config(user_chain()),
           "kinepose19": lambda: load_skeleton_config("kinepose19")}[which]()
    d = cfg.to_dict()
    again = parse_skeleton_config(copy.deepcopy(d))
    assert again == cfg
    # and through YAML text
    assert parse_skeleton_config(yaml.safe_load(yaml.safe_dump(d))) == cfg


def test_load_builtin_by_name():
    cfg = load_skeleton_config("kinepose19")
    assert isinstance(cfg, SkeletonConfig)
    assert cfg.name == "kinepose19" and len(cfg.joints) == 19
    assert cfg.keypoint_format == "h36m17"
    assert len(cfg.local_vectors) == 13 and len(cfg.global_vectors) == 6
    sk = load_skeleton("kinepose19")
    assert sk.num_params == 28 and sk.num_joints == 19


def test_load_by_path(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(user_chain()))
    cfg = load_skeleton_config(path)
    assert cfg == parse_skeleton_config(user_chain())
    assert load_skeleton(str(path), dtype=torch.float64).num_params == 9


def test_load_bad_path_and_yaml(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_skeleton_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: [unclosed\n")
    with pytest.raises(ValueError, match="YAML"):
        load_skeleton_config(bad)
    invalid = tmp_path / "invalid.yaml"
    d = base()
    d["joints"][1]["rom"] = {"x": [2, 1]}
    invalid.write_text(yaml.safe_dump(d))
    with pytest.raises(ValueError, match="invalid.yaml") as e:
        load_skeleton_config(invalid)
    assert "'a'" in str(e.value)


def test_unknown_builtin_name():
    with pytest.raises(ValueError, match="kinepose19") as e:
        load_skeleton_config("no_such_skeleton")
    assert "no_such_skeleton" in str(e.value)


def test_read_yaml_reads_every_bundled_config_as_safe_load():
    """The libyaml loader (when built in) gives the same documents as yaml.safe_load."""
    import yaml

    from kinepose_torch.core.config import config_dir, read_yaml

    files = sorted(config_dir().rglob("*.yaml"))
    assert len(files) > 10
    for f in files:
        text = f.read_text()
        assert read_yaml(text) == yaml.safe_load(text), f
    with pytest.raises(yaml.YAMLError):
        read_yaml("a: [1, 2")
