"""Our BVH in Blender's own importer (``bpy``, Blender as a Python module): optional.

Skipped where ``bpy`` is not importable (it is not in the dev extra: ``pip install "bpy<5.1"``
on Python 3.11, ~370 MB). Checks the bone count, the frame range and bones' world positions
at several frames against our FK.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from kinepose_torch.io.bvh import read_bvh, write_bvh


def test_blender_imports_our_bvh(tmp_path, skeleton64):
    bpy = pytest.importorskip("bpy")
    g = torch.Generator().manual_seed(0)
    t_len = 24
    p = skeleton64.clamp_params(0.8 * torch.randn(t_len, skeleton64.num_params, generator=g,
                                                  dtype=torch.float64))
    p[:, :3] = torch.linspace(0, 3.0, t_len, dtype=torch.float64)[:, None] * torch.tensor(
        [0.0, 0.0, 1.0], dtype=torch.float64)
    root = torch.zeros(t_len, 3, dtype=torch.float64)
    root[:, 0] = torch.linspace(0, 1.0, t_len, dtype=torch.float64)  # walks 1 m forward
    root[:, 2] = 1.0
    f = tmp_path / "walk.bvh"
    write_bvh(f, skeleton64, fps=30, params=p, root_positions=root)  # defaults: Y up, bind pose
    ours = skeleton64(p, root_position=root).positions.numpy()  # our frame: Z up, X forward

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=str(f), update_scene_fps=True, update_scene_duration=True)
    ob = bpy.context.active_object
    scene = bpy.context.scene
    assert ob.type == "ARMATURE" and len(ob.data.bones) == skeleton64.num_joints
    assert tuple(ob.animation_data.action.frame_range) == (1.0, float(t_len))
    assert scene.render.fps == 30
    # Blender's importer turns the file's Y-up, Z-forward into Blender's Z-up, -Y-forward:
    # Blender (x, y, z) = file (x, -z, y); the file is ours by (x, y, z)_file = (y, z, x)_ours
    for t in (0, 7, t_len - 1):
        scene.frame_set(t + 1)
        for j, name in enumerate(skeleton64.joint_names):
            head = np.array(ob.matrix_world @ ob.pose.bones[name].head)
            o = ours[t, j]
            np.testing.assert_allclose(head, [o[1], -o[0], o[2]], atol=1e-4, err_msg=name)
    # the bind pose (Blender's rest pose) stands on the floor, upright
    rest = {b.name: np.array(b.head_local) for b in ob.data.bones}
    assert min(v[2] for v in rest.values()) == pytest.approx(0.0, abs=1e-6)
    assert rest["Head"][2] > rest["Pelvis"][2] > rest["KneeR"][2] > rest["AnkleR"][2]
    assert read_bvh(f).num_frames == t_len
