"""Tests for kinepose_torch.io.tables (NPZ, CSV) and io.atomic (no clobber, no partial file)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.io.atomic import atomic_write
from kinepose_torch.io.tables import read_csv, read_npz, write_csv, write_motion_csv, write_npz


@pytest.fixture()
def motion(skeleton64):
    g = torch.Generator().manual_seed(0)
    p = skeleton64.clamp_params(torch.randn(5, skeleton64.num_params, generator=g,
                                            dtype=torch.float64))
    root = torch.randn(5, 3, generator=g, dtype=torch.float64)
    return p, root, skeleton64(p, root_position=root)


def test_npz_round_trip(tmp_path, skeleton64, motion):
    p, root, out = motion
    f = tmp_path / "m.npz"
    write_npz(f, skeleton64, fps=25, params=p, root_positions=root, metadata={"src": "test"},
              extra={"keypoints": np.zeros((5, 17, 3))})
    d = read_npz(f)
    for k in ("global_rotations", "local_rotations", "positions", "angles", "joint_names",
              "fps", "params", "angular_velocity", "time", "parents", "param_names"):
        assert k in d
    np.testing.assert_allclose(d["global_rotations"], out.global_rotations.numpy(), atol=1e-12)
    np.testing.assert_allclose(d["positions"], out.positions.numpy(), atol=1e-12)
    np.testing.assert_allclose(d["params"], p.numpy(), atol=1e-12)
    assert d["joint_names"] == skeleton64.joint_names and d["fps"] == 25.0
    assert d["metadata"] == {"src": "test"} and d["skeleton"]["name"] == "kinepose19"
    assert d["keypoints"].shape == (5, 17, 3)
    np.load(f, allow_pickle=False).close()  # no pickled objects inside


def test_npz_from_float32_rotations_does_not_touch_the_callers_skeleton(tmp_path):
    from kinepose_torch import load_skeleton
    sk = load_skeleton()
    out = sk(sk.rest_params((3,)))
    write_npz(tmp_path / "a.npz", sk, fps=10, global_rotations=out.global_rotations)
    assert sk.rest_positions.dtype == torch.float32
    d = read_npz(tmp_path / "a.npz")
    np.testing.assert_allclose(d["positions"], out.positions.numpy(), atol=1e-6)


def test_csv_round_trip(tmp_path, skeleton64, motion):
    p, root, out = motion
    f = tmp_path / "m.csv"
    loss = torch.rand(5, dtype=torch.float64)
    write_motion_csv(f, skeleton64, fps=50, params=p, root_positions=root, frame_loss=loss)
    header = f.read_text().splitlines()[0]
    assert header == "frame,time_s,joint,quantity,unit,x,y,z,value"
    joints, time, q, units = read_csv(f, with_units=True)
    assert units == {"position": "m", "angle": "rad", "global_rotvec": "rad",
                     "angular_velocity": "rad/s", "frame_loss": "rad"}
    assert joints == skeleton64.joint_names
    np.testing.assert_allclose(time, np.arange(5) / 50)
    np.testing.assert_allclose(q["position"], out.positions.numpy(), atol=1e-12)
    np.testing.assert_allclose(q["angle"], skeleton64.params_to_angles(p).numpy(), atol=1e-12)
    np.testing.assert_allclose(q["frame_loss"], loss.numpy())
    assert set(q) == {"position", "angle", "global_rotvec", "angular_velocity", "frame_loss"}


def test_csv_scalar_per_joint_and_errors(tmp_path):
    f = tmp_path / "s.csv"
    write_csv(f, ["a", "b"], 10, {"speed": np.ones((3, 2))})
    _, _, q = read_csv(f)
    np.testing.assert_array_equal(q["speed"], np.ones((3, 2)))
    with pytest.raises(ValueError, match="quantities"):
        write_csv(tmp_path / "t.csv", ["a", "b"], 10, {"bad": np.ones((3, 4))})
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,time_s,joint,quantity,unit,x,y,z,value\n0,0.0,a,pos,m,1,x,3,\n")
    with pytest.raises(ValueError, match="line 2"):
        read_csv(bad)
    old = tmp_path / "old.csv"  # the header before the unit column still reads
    old.write_text("frame,time,joint,quantity,x,y,z,value\n0,0.0,a,pos,1,2,3,\n")
    np.testing.assert_array_equal(read_csv(old)[2]["pos"], [[[1.0, 2.0, 3.0]]])
    bad.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="not a readable CSV"):
        read_csv(bad)


def test_read_npz_refuses_what_is_not_a_motion_archive(tmp_path):
    """A BVH, an empty file, a pickled object or a bare array: one clear ValueError."""
    (tmp_path / "m.bvh").write_text("HIERARCHY\nROOT Hips\n")
    (tmp_path / "e.npz").write_bytes(b"")
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    np.save(tmp_path / "a.npy", np.zeros(3))
    for name in ("m.bvh", "e.npz", "o.npy", "a.npy"):
        with pytest.raises(ValueError, match="not a readable .npz motion file") as e:
            read_npz(tmp_path / name)
        assert "allow_pickle" not in str(e.value)


@pytest.mark.parametrize("writer", ["npz", "csv"])
def test_existing_output_is_not_overwritten_unless_asked(tmp_path, skeleton64, motion, writer):
    p = motion[0]
    f = tmp_path / f"m.{writer}"
    f.write_text("keep me")
    fn = write_npz if writer == "npz" else write_motion_csv
    with pytest.raises(FileExistsError, match="overwrite"):
        fn(f, skeleton64, fps=25, params=p)
    assert f.read_text() == "keep me"
    fn(f, skeleton64, fps=25, params=p, overwrite=True)
    assert f.read_bytes() != b"keep me"


def test_no_partial_file_when_writing_fails(tmp_path):
    f = tmp_path / "out.txt"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_write(f) as fh:
            fh.write("half of the data")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []  # neither the output nor a temporary file
    f.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(f, overwrite=True) as fh:
            fh.write("new")
            raise RuntimeError("boom")
    assert f.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


def test_atomic_write_errors(tmp_path):
    with pytest.raises(ValueError, match="folder"):
        with atomic_write(tmp_path / "missing" / "x.txt"):
            pass
    with pytest.raises(ValueError, match="mode"):
        with atomic_write(tmp_path / "x.txt", mode="a"):
            pass
    with atomic_write(tmp_path / "b.bin", "wb") as fh:
        fh.write(b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"


@pytest.mark.parametrize("writer", ["bvh", "npz", "csv"])
def test_writers_refuse_non_finite_motion(tmp_path, writer):
    """A writer never writes a file that its reader would reject (NaN parameters)."""
    from kinepose_torch import load_skeleton
    from kinepose_torch.io.bvh import write_bvh

    sk = load_skeleton("kinepose19", dtype=torch.float64)
    params = torch.zeros(5, sk.num_params, dtype=torch.float64)
    params[3, 7] = float("nan")
    write = {"bvh": write_bvh, "npz": write_npz, "csv": write_motion_csv}[writer]
    out = tmp_path / f"m.{writer}"
    with pytest.raises(ValueError, match=r"params: non-finite values .* frame 3.*nothing written"):
        write(out, sk, fps=30.0, params=params)
    root = torch.zeros(5, 3, dtype=torch.float64)
    root[0, 1] = float("inf")
    with pytest.raises(ValueError, match="root_positions: non-finite"):
        write(out, sk, fps=30.0, params=torch.zeros_like(params), root_positions=root)
    assert list(tmp_path.iterdir()) == []
