"""glTF/GLB export (:mod:`kinepose_torch.io.gltf`): joint world positions read back from the
file equal our FK at every frame, the rest pose is the skeleton's, bad input is refused, and
the Khronos validator (npm ``gltf-validator``, where installed) reports no issue."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import numpy as np
import pytest
import torch

pytest.importorskip("pygltflib")

from kinepose_torch.io.gltf import GLTF_FROM_OURS, read_gltf_motion, write_gltf  # noqa: E402


def walk(skeleton, t_len=24, seed=0):
    g = torch.Generator().manual_seed(seed)
    p = skeleton.clamp_params(0.8 * torch.randn(t_len, skeleton.num_params, generator=g,
                                                dtype=torch.float64))
    p[:, :3] = torch.linspace(0, 3.0, t_len, dtype=torch.float64)[:, None] * torch.tensor(
        [0.0, 0.0, 1.0], dtype=torch.float64)  # turns about the vertical past pi
    root = torch.zeros(t_len, 3, dtype=torch.float64)
    root[:, 0] = torch.linspace(0, 1.0, t_len, dtype=torch.float64)
    root[:, 2] = 1.0
    return p, root


@pytest.mark.parametrize("suffix", ["glb", "gltf"])
@pytest.mark.parametrize("mesh", [True, False])
def test_positions_round_trip(tmp_path, skeleton64, suffix, mesh):
    p, root = walk(skeleton64)
    f = tmp_path / f"walk.{suffix}"
    write_gltf(f, skeleton64, fps=30, params=p, root_positions=root, mesh=mesh)
    back = read_gltf_motion(f)
    ours = skeleton64(p, root_position=root).positions.numpy()
    assert back["joint_names"] == skeleton64.joint_names
    assert back["parents"] == skeleton64.parents
    assert back["fps"] == pytest.approx(30, rel=1e-5)
    np.testing.assert_allclose(back["positions"], ours, atol=1e-6)  # float32 in the file


def test_rest_pose_is_the_skeletons(tmp_path, skeleton64):
    pygltflib = pytest.importorskip("pygltflib")
    f = tmp_path / "walk.glb"
    p, root = walk(skeleton64, t_len=3)
    write_gltf(f, skeleton64, fps=30, params=p, root_positions=root)
    g = pygltflib.GLTF2().load(str(f))
    # node transforms alone (no animation): world = rest positions, in glTF axes
    world = {}
    rot = {}
    for j, parent in enumerate(skeleton64.parents):
        n = g.nodes[j]
        x, y, z, w = n.rotation
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        t = np.array(n.translation)
        if parent < 0:
            world[j], rot[j] = t, r
        else:
            world[j], rot[j] = world[parent] + rot[parent] @ t, rot[parent] @ r
    rest = skeleton64.rest_positions.numpy() @ GLTF_FROM_OURS.T
    np.testing.assert_allclose(np.stack([world[j] for j in range(len(world))]), rest, atol=1e-9)
    assert g.skins and len(g.skins[0].joints) == skeleton64.num_joints
    assert g.animations[0].name == "motion"


def test_millimetre_skeleton_is_written_in_metres(tmp_path, skeleton64):
    from kinepose_torch.core.config import parse_skeleton_config
    from kinepose_torch.core.skeleton import Skeleton

    d = skeleton64.config.to_dict()
    d["units"] = "mm"
    for j in d["joints"]:
        j["position"] = [1000.0 * v for v in j["position"]]
    sk_mm = Skeleton(parse_skeleton_config(d), dtype=torch.float64)
    p, root = walk(skeleton64, t_len=4)
    write_gltf(tmp_path / "mm.glb", sk_mm, fps=25, params=p, root_positions=1000 * root)
    back = read_gltf_motion(tmp_path / "mm.glb")
    ours = skeleton64(p, root_position=root).positions.numpy()
    np.testing.assert_allclose(back["positions"], ours, atol=1e-5)


def test_bad_input_is_refused(tmp_path, skeleton64):
    p, root = walk(skeleton64, t_len=4)
    with pytest.raises(ValueError, match="glb or .gltf"):
        write_gltf(tmp_path / "x.obj", skeleton64, fps=30, params=p)
    bad = p.clone()
    bad[2, 5] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        write_gltf(tmp_path / "x.glb", skeleton64, fps=30, params=bad)
    assert not (tmp_path / "x.glb").exists()
    with pytest.raises(ValueError, match="frame rate"):
        write_gltf(tmp_path / "x.glb", skeleton64, fps=0, params=p)
    (tmp_path / "x.glb").write_bytes(b"mine")
    with pytest.raises(FileExistsError):
        write_gltf(tmp_path / "x.glb", skeleton64, fps=30, params=p)
    assert (tmp_path / "x.glb").read_bytes() == b"mine"
    with pytest.raises(ValueError, match="not a readable glTF"):
        read_gltf_motion(tmp_path / "x.glb")


def _validator() -> tuple[str, dict[str, str]] | None:
    """node and an environment in which ``require('gltf-validator')`` resolves, or None."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None:
        return None
    paths = [p for p in os.environ.get("NODE_PATH", "").split(os.pathsep) if p]
    if npm is not None:
        try:
            paths.append(subprocess.run([npm, "root", "-g"], capture_output=True, text=True,
                                        timeout=30, check=True).stdout.strip())
        except (subprocess.SubprocessError, OSError):
            pass
    env = dict(os.environ, NODE_PATH=os.pathsep.join(paths))
    ok = subprocess.run([node, "-e", "require('gltf-validator')"], env=env,
                        capture_output=True, timeout=30, check=False).returncode == 0
    return (node, env) if ok else None


@pytest.mark.parametrize("suffix", ["glb", "gltf"])
def test_khronos_validator_finds_no_issue(tmp_path, skeleton64, suffix):
    found = _validator()
    if found is None:
        pytest.skip("Khronos glTF validator not installed (npm install -g gltf-validator)")
    node, env = found
    p, root = walk(skeleton64)
    f = tmp_path / f"walk.{suffix}"
    write_gltf(f, skeleton64, fps=30, params=p, root_positions=root)
    script = ("const v=require('gltf-validator');const fs=require('fs');"
              "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[1])))"
              ".then(r=>console.log(JSON.stringify(r.issues)))"
              ".catch(e=>{console.error(e);process.exit(1);});")
    out = subprocess.run([node, "-e", script, str(f)], env=env, capture_output=True,
                         text=True, timeout=60, check=True).stdout
    issues = json.loads(out)
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
