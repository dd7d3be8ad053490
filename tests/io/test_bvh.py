"""Tests for kinepose_torch.io.bvh: writer vs an independent parser (PyPI ``bvh``), reader,
skeleton from a BVH hierarchy, malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinepose_torch import Skeleton
from kinepose_torch.io.bvh import read_bvh, write_bvh
from kinepose_torch.io.bvh_skeleton import skeleton_from_bvh

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
# our frame (Z up, X forward, Y left) -> the file's: "y" = Y up, Z forward, X left
_C = {"z": np.eye(3), "y": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])}


@pytest.fixture()
def motion(skeleton64):
    g = torch.Generator().manual_seed(0)
    # large random angles (clamped into the ROMs), a spinning root: Euler angles wrap
    p = skeleton64.clamp_params(2 * torch.randn(12, skeleton64.num_params, generator=g,
                                                dtype=torch.float64))
    p[:, :3] = torch.linspace(0, 6.0, 12, dtype=torch.float64)[:, None] * torch.tensor(
        [0.2, 0.3, 0.93], dtype=torch.float64)
    root = torch.randn(12, 3, generator=g, dtype=torch.float64)
    return p, root, skeleton64(p, root_position=root)


def _data(name: str) -> Path:
    f = DATA / name
    if not f.is_file():
        pytest.skip(f"{f} not available")
    return f


@pytest.mark.parametrize("up", ["y", "z"])
@pytest.mark.parametrize("rest_frames", ["baked", "world"])
@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XYZ"])
def test_written_bvh_reads_back_through_independent_parser(tmp_path, skeleton64, motion, order,
                                                           rest_frames, up):
    pybvh = pytest.importorskip("bvh")
    p, root, out = motion
    f = tmp_path / "m.bvh"
    write_bvh(f, skeleton64, fps=30, params=p, root_positions=root, units="cm",
              channel_order=order, rest_frames=rest_frames, up=up)
    doc = pybvh.Bvh(f.read_text())
    assert doc.nframes == 12 and abs(doc.frame_time - 1 / 30) < 1e-7
    rest = skeleton64.rest_rotations.numpy()
    c = _C[up]
    glob = {}
    for name in doc.get_joints_names():  # BVH FK from the other parser's channel values
        chans = [c for c in doc.joint_channels(name) if c.endswith("rotation")]
        assert "".join(c[0] for c in chans) == order  # stated channel order
        vals = np.array(doc.frames_joint_channels(name, chans))
        local = Rotation.from_euler(order, vals, degrees=True).as_matrix()
        parent = doc.joint_parent(name)
        glob[name] = local if parent is None else glob[parent.name] @ local
        j = skeleton64.joint_names.index(name)
        want = c @ out.global_rotations[:, j].numpy()
        if rest_frames == "world":
            want = want @ rest[j].T @ c.T
        np.testing.assert_allclose(glob[name], want, atol=1e-6)
        if rest_frames == "world" and parent is not None:  # zero channels = our rest pose
            off = np.array(doc.joint_offset(name)) / 100
            pj = skeleton64.parents[j]
            np.testing.assert_allclose(off, c @ (skeleton64.rest_positions[j]
                                                 - skeleton64.rest_positions[pj]).numpy(),
                                       atol=1e-6)
    assert set(glob) == set(skeleton64.joint_names)
    pos = np.array(doc.frames_joint_channels(skeleton64.joint_names[0],
                                             ["Xposition", "Yposition", "Zposition"]))
    np.testing.assert_allclose(pos / 100, root.numpy() @ c.T, atol=1e-6)


@pytest.mark.parametrize("units,scale", [("m", 1.0), ("cm", 100.0), ("mm", 1000.0)])
def test_written_bvh_reproduces_fk_positions(tmp_path, skeleton64, motion, units, scale):
    p, root, out = motion
    f = tmp_path / "m.bvh"
    write_bvh(f, skeleton64, fps=30, params=p, root_positions=root, units=units,
              rest_frames="baked", up="z")
    m = read_bvh(f)
    idx = [m.joint_names.index(n) for n in skeleton64.joint_names]
    np.testing.assert_allclose(m.joint_positions()[:, idx] / scale, out.positions.numpy(),
                               atol=2e-6)
    np.testing.assert_allclose(m.global_rotations()[:, idx], out.global_rotations.numpy(),
                               atol=1e-6)
    assert sum(m.end_site) == sum(1 for c in skeleton64.joint_children if not c)


def test_written_euler_angles_are_unwrapped(tmp_path, skeleton64, motion):
    p = motion[0]
    f = tmp_path / "m.bvh"
    write_bvh(f, skeleton64, fps=30, params=p)
    m = read_bvh(f)
    rot_cols = [c for j, ch in enumerate(m.channels) for k, c in enumerate(ch)
                if c.endswith("rotation") and j == 0]
    assert len(rot_cols) == 3
    jumps = np.abs(np.diff(m.motion[:, 3:6], axis=0))
    assert jumps.max() < 90.0  # the root turns ~30 deg per frame; a wrap would be ~360


def test_write_bvh_refuses_to_overwrite_and_validates(tmp_path, skeleton64, motion):
    p = motion[0]
    f = tmp_path / "m.bvh"
    f.write_text("old")
    with pytest.raises(FileExistsError):
        write_bvh(f, skeleton64, fps=30, params=p)
    assert f.read_text() == "old"
    with pytest.raises(ValueError, match="channel_order"):
        write_bvh(tmp_path / "x.bvh", skeleton64, fps=30, params=p, channel_order="ZZX")
    with pytest.raises(ValueError, match="units"):
        write_bvh(tmp_path / "x.bvh", skeleton64, fps=30, params=p, units="inch")
    assert not (tmp_path / "x.bvh").exists()


def test_read_sinusoidal():
    m = read_bvh(_data("sinusoidal.bvh"))
    assert m.joint_names[:4] == ["base", "child1", "child2", "child3"]
    assert m.num_frames == 120 and abs(m.fps - 60.0) < 1e-9
    pos = m.joint_positions()
    np.testing.assert_allclose(pos[0, :4], [[-3, 6, 5], [-3, 11, 5], [-8, 11, 5], [-8, 11, 2]],
                               atol=1e-9)
    # child2 rotates about X (-90 deg in frame 0): child3's offset (0, 3, 0) -> (0, 0, -3)
    rot = Rotation.from_euler("XYZ", m.motion[:, 9:12], degrees=True).as_matrix()
    np.testing.assert_allclose(m.local_rotations()[:, 2], rot, atol=1e-12)
    np.testing.assert_allclose(pos[:, 3] - pos[:, 2], rot @ np.array([0.0, 3.0, 0.0]),
                               atol=1e-9)


def test_cmu_skeleton_from_bvh_reproduces_the_file():
    full = read_bvh(_data("cmu_01_01.bvh"))
    assert full.num_frames == 2752 and abs(full.fps - 120) < 1e-3
    m = full.select_frames(slice(0, 2752, 14))  # 197 frames across the whole clip
    assert m.rotation_orders[0] == "ZYX" and m.num_joints == 38 and sum(m.end_site) == 7
    cfg = skeleton_from_bvh(m, units="inch")
    sk = Skeleton(cfg, dtype=torch.float64)
    n = m.num_frames
    angles = torch.tensor(m.joint_angles()[:n])
    local = sk.angles_to_local_rotations(angles)
    np.testing.assert_allclose(local.numpy(), m.local_rotations()[:n], atol=1e-12)
    g, pos = sk.forward_kinematics(local, torch.tensor(m.translations()[:n, 0]))
    np.testing.assert_allclose(pos.numpy(), m.joint_positions()[:n], atol=1e-9)
    np.testing.assert_allclose(g.numpy(), m.global_rotations()[:n], atol=1e-12)
    # channel order -> intrinsic Euler order; end sites fixed; full ROMs; link loss vectors
    j = cfg.joints[m.joint_names.index("LeftUpLeg")]
    assert j.type == "euler" and j.euler == "ZYX" and j.rom[0] == (-np.pi, np.pi)
    assert cfg.joints[m.joint_names.index("LeftToeBase_End")].type == "fixed"
    assert ("LeftToeBase", "LeftToeBase_End") in cfg.local_vectors
    assert ("Hips", "LHipJoint") not in cfg.local_vectors  # zero-length link


def test_skeleton_from_bvh_channel_orders_and_rom(tmp_path):
    f = tmp_path / "t.bvh"
    f.write_text("HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition "
                 "Zposition Yrotation Xrotation Zrotation\n JOINT a\n {\n  OFFSET 1 0 0\n"
                 "  CHANNELS 2 Zrotation Xrotation\n  JOINT b\n  {\n   OFFSET 0 2 0\n"
                 "   CHANNELS 0\n   End Site\n   {\n    OFFSET 0 0 1\n   }\n  }\n }\n}\n"
                 "MOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0 10 20 30 40 50\n1 2 3 0 0 0 90 0\n")
    m = read_bvh(f)
    assert m.joint_names == ["r", "a", "b", "b_End"] and m.rotation_orders == ["YXZ", "ZX", "", ""]
    want = Rotation.from_euler("ZX", [40, 50], degrees=True).as_matrix()
    np.testing.assert_allclose(m.local_rotations()[0, 1], want, atol=1e-12)
    np.testing.assert_allclose(m.joint_positions()[1, 3], [1 + 1, 2, 3 + 0] + np.array(
        [0.0, 0.0, 0.0]) + Rotation.from_euler("Z", 90, degrees=True).apply([0, 2, 1]),
        atol=1e-12)
    cfg = skeleton_from_bvh(m, rom={"a": {"z": (-1.0, 1.0)}})
    a = cfg.joints[1]
    assert a.euler == "ZXY" and a.rom == ((-np.pi, np.pi), None, (-1.0, 1.0))
    assert cfg.joints[2].type == "fixed" and cfg.joints[0].type == "root"
    sk = Skeleton(cfg, dtype=torch.float64)
    local = sk.angles_to_local_rotations(torch.tensor(m.joint_angles()))
    np.testing.assert_allclose(local.numpy(), m.local_rotations(), atol=1e-12)
    with pytest.raises(ValueError, match="unknown joint"):
        skeleton_from_bvh(m, rom={"nope": {"x": (0, 1)}})


_GOOD = ("HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n"
         " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n")


@pytest.mark.parametrize("broken,line", [
    (_GOOD.replace("OFFSET 0 0 0", "OFFSET 0 zero 0"), 4),
    (_GOOD.replace("Xrotation", "Qrotation"), 5),
    (_GOOD.replace("CHANNELS 3", "CHANNELS 9"), 5),
    (_GOOD.replace("1 2 3\n", "1 2\n"), 14),
    (_GOOD.replace("1 2 3\n", "1 2 x\n"), 14),
    (_GOOD.replace("Frames: 1", "Frames: 2"), 14),
    (_GOOD.replace("Frame Time: 0.1", "Frame Time: -1"), 13),
    (_GOOD.replace(" End Site\n", " Foo Site\n"), 6),
    (_GOOD.replace("}\nMOTION", "MOTION"), 9),
])
def test_malformed_bvh_names_the_line(tmp_path, broken, line):
    read_bvh_ok = tmp_path / "ok.bvh"
    read_bvh_ok.write_text(_GOOD)
    assert read_bvh(read_bvh_ok).num_frames == 1
    f = tmp_path / "bad.bvh"
    f.write_text(broken)
    with pytest.raises(ValueError, match=rf"bad\.bvh, line {line}\b"):
        read_bvh(f)


def test_missing_motion_section(tmp_path):
    f = tmp_path / "bad.bvh"
    f.write_text(_GOOD.split("MOTION")[0])
    with pytest.raises(ValueError, match="no MOTION"):
        read_bvh(f)


def test_cmu_round_trip_through_our_writer(tmp_path):
    m = read_bvh(_data("cmu_01_01.bvh")).select_frames(slice(0, 60))
    sk = Skeleton(skeleton_from_bvh(m, units="cm"), dtype=torch.float64)
    n = 60
    f = tmp_path / "cmu.bvh"
    write_bvh(f, sk, fps=m.fps, angles=torch.tensor(m.joint_angles()[:n]),
              root_positions=torch.tensor(m.translations()[:n, 0]), up="z")
    back = read_bvh(f)
    idx = [back.joint_names.index(nm) for nm in m.joint_names]
    np.testing.assert_allclose(back.joint_positions()[:, idx], m.joint_positions()[:n],
                               atol=1e-4)
    np.testing.assert_allclose(back.global_rotations()[:, idx], m.global_rotations()[:n],
                               atol=1e-6)


# --- position channels are the joint's translation (replacing its OFFSET) -----------------

def _fixture_bvh(path: Path, rng: np.random.Generator, frames: int = 5) -> None:
    """A small BVH: non-zero root OFFSET, position channels on every joint (as Bandai-Namco
    files), a joint with only some position channels, varying channel orders."""
    joints = [("root", None, [10.0, 90.0, -5.0], "Xposition Yposition Zposition "
               "Zrotation Xrotation Yrotation"),
              ("spine", "root", [0.0, 10.0, 0.0], "Xposition Yposition Zposition "
               "Zrotation Yrotation Xrotation"),
              ("arm", "spine", [15.0, 5.0, 0.0], "Yposition Xrotation Yrotation Zrotation"),
              ("hand", "arm", [20.0, 0.0, 0.0], "Xposition Yposition Zposition "
               "Yrotation Xrotation Zrotation"),
              ("leg", "root", [-8.0, -5.0, 1.0], "Xposition Yposition Zposition "
               "Xrotation Zrotation Yrotation")]
    kids = {n: [k for k, p, _, _ in joints if p == n] for n, _, _, _ in joints}
    spec = {n: (off, ch) for n, _, off, ch in joints}
    lines = ["HIERARCHY"]

    def emit(n: str, depth: int) -> None:
        ind = "  " * depth
        off, ch = spec[n]
        lines.append(f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {n}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET {off[0]} {off[1]} {off[2]}")
        lines.append(f"{ind}  CHANNELS {len(ch.split())} {ch}")
        for k in kids[n]:
            emit(k, depth + 1)
        if not kids[n]:
            lines.extend([f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET 0 4 0",
                          f"{ind}  }}"])
        lines.append(f"{ind}}}")

    emit("root", 0)
    rows = []
    for _ in range(frames):
        row = []
        for n in ["root", "spine", "arm", "hand", "leg"]:  # file (depth-first) order
            off, ch = spec[n]
            for c in ch.split():
                if c.endswith("position"):  # the joint's translation: near its OFFSET
                    row.append(off["XYZ".index(c[0])] + (rng.normal(0, 2) if n == "root"
                                                         else 0.0))
                else:
                    row.append(rng.uniform(-120, 120))
        rows.append(" ".join(f"{v:.6f}" for v in row))
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.04"] + rows
    path.write_text("\n".join(lines) + "\n")


def _independent_fk(text: str) -> dict[str, np.ndarray]:
    """World joint positions (T, 3) per joint from the PyPI ``bvh`` parser and scipy, with
    position channels replacing the OFFSET (Blender's reading)."""
    pybvh = pytest.importorskip("bvh")
    doc = pybvh.Bvh(text)
    rot, pos = {}, {}
    for name in doc.get_joints_names():
        chans = doc.joint_channels(name)
        vals = np.array(doc.frames_joint_channels(name, chans), dtype=float)
        t = np.tile(np.array(doc.joint_offset(name), dtype=float), (doc.nframes, 1))
        for k, c in enumerate(chans):
            if c.endswith("position"):
                t[:, "XYZ".index(c[0])] = vals[:, k]
        rc = [k for k, c in enumerate(chans) if c.endswith("rotation")]
        local = Rotation.from_euler("".join(chans[k][0] for k in rc), vals[:, rc],
                                    degrees=True).as_matrix()
        parent = doc.joint_parent(name)
        if parent is None:
            rot[name], pos[name] = local, t
        else:
            rot[name] = rot[parent.name] @ local
            pos[name] = pos[parent.name] + np.einsum("tij,tj->ti", rot[parent.name], t)
    return pos


def test_position_channels_replace_the_offset(tmp_path):
    f = tmp_path / "pos.bvh"
    _fixture_bvh(f, np.random.default_rng(3))
    want = _independent_fk(f.read_text())
    m = read_bvh(f)
    got = m.joint_positions()
    for name, p in want.items():
        np.testing.assert_allclose(got[:, m.joint_names.index(name)], p, atol=1e-9)
    # Bandai-style channels equal to the OFFSET: bones keep their OFFSET length (not 2x)
    i, j = m.joint_names.index("hand"), m.joint_names.index("arm")
    np.testing.assert_allclose(np.linalg.norm(got[:, i] - got[:, j], axis=-1), 20.0, atol=1e-9)
    # the root's translation is its channels (its OFFSET 10 90 -5 is replaced, not added)
    np.testing.assert_allclose(got[:, 0], m.motion[:, :3], atol=1e-12)


def test_skeleton_from_bvh_and_writer_agree_with_position_channels(tmp_path):
    f = tmp_path / "pos.bvh"
    _fixture_bvh(f, np.random.default_rng(4))
    m = read_bvh(f)
    want = m.joint_positions()
    sk = Skeleton(skeleton_from_bvh(m), dtype=torch.float64)
    angles = torch.tensor(m.joint_angles())
    root = torch.tensor(m.translations()[:, 0])
    out = sk(sk.angles_to_params(angles), root_position=root)
    np.testing.assert_allclose(out.positions.numpy(), want, atol=1e-9)
    for up in ("y", "z"):
        g = tmp_path / f"back_{up}.bvh"
        write_bvh(g, sk, fps=m.fps, angles=angles, root_positions=root, up=up)
        back = read_bvh(g)
        idx = [back.joint_names.index(n) for n in m.joint_names]
        np.testing.assert_allclose(back.joint_positions()[:, idx], want @ _C[up].T, atol=1e-5)
        ind = _independent_fk(g.read_text())
        for name in m.joint_names:
            if name in ind:
                np.testing.assert_allclose(ind[name], want[:, m.joint_names.index(name)]
                                           @ _C[up].T, atol=1e-5)


def test_varying_position_channels_warn(tmp_path):
    f = tmp_path / "pos.bvh"
    _fixture_bvh(f, np.random.default_rng(5))
    text = f.read_text().splitlines()
    vals = text[-1].split()
    vals[6] = str(float(vals[6]) + 3.0)  # the spine's Xposition moves in the last frame
    text[-1] = " ".join(vals)
    f.write_text("\n".join(text) + "\n")
    with pytest.warns(UserWarning, match="spine"):
        cfg = skeleton_from_bvh(f)
    assert cfg.joints[1].position[0] == pytest.approx(10.0)  # the median


# --- written for animators: Y up, bind pose, on the floor ------------------------------------

def test_default_bvh_is_y_up_bind_pose_on_the_floor(tmp_path, skeleton64, motion):
    p = motion[0]
    f = tmp_path / "m.bvh"
    write_bvh(f, skeleton64, fps=30, params=p)  # no root_positions: root-relative input
    text = f.read_text()
    m = read_bvh(f)
    ours = skeleton64(p).positions.numpy()
    pos = m.joint_positions()
    idx = [m.joint_names.index(n) for n in skeleton64.joint_names]
    # Y up: the file's y is our z; the lowest joint of the clip on the floor, root over 0
    assert pos[:, idx, 1].min() == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(pos[:, 0, [0, 2]], 0.0, atol=1e-9)
    rel = (ours - ours[:, :1]) @ _C["y"].T
    np.testing.assert_allclose(pos[:, idx] - pos[:, :1], rel, atol=1e-5)
    # bind pose: all-zero channels (root kept at its place) = our rest pose, standing
    zero = text.split("MOTION")[0] + "MOTION\nFrames: 1\nFrame Time: 0.04\n" + " ".join(
        ["0"] * m.motion.shape[1]) + "\n"
    rest = _independent_fk(zero)
    r0 = skeleton64.rest_positions.numpy()
    for j, name in enumerate(skeleton64.joint_names):
        np.testing.assert_allclose(rest[name][0], _C["y"] @ (r0[j] - r0[0]), atol=1e-6)
    # End Sites: feet point forward (+Z in the file), hands continue the forearm (down)
    z = tmp_path / "zero.bvh"
    z.write_text(zero)
    zm = read_bvh(z)
    zp = zm.joint_positions()[0]
    foot = zp[zm.joint_names.index("AnkleR_End")] - zp[zm.joint_names.index("AnkleR")]
    hand = zp[zm.joint_names.index("WristL_End")] - zp[zm.joint_names.index("WristL")]
    assert foot[2] > 0.1 and abs(foot[1]) < 1e-9 and hand[1] < -0.05
    assert sum(zm.end_site) == sum(1 for c in skeleton64.joint_children if not c)
