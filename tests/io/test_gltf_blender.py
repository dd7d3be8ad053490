"""Our glTF and FBX in Blender's own importers (``bpy`` in its own process): optional.

Skipped where no Python with ``bpy`` is found (:func:`kinepose_torch.io.blender.blender_python`:
``$KINEPOSE_BLENDER_PYTHON``, or this interpreter if it has ``bpy``). Every joint's world
position at every frame, as Blender's importer builds it, equals our FK within 1 mm.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pygltflib")

from test_gltf import walk  # noqa: E402

from kinepose_torch.io.blender import blender_import, blender_python, write_fbx  # noqa: E402
from kinepose_torch.io.gltf import write_gltf  # noqa: E402

pytestmark = pytest.mark.skipif(blender_python() is None,
                                reason="no Python with bpy (set KINEPOSE_BLENDER_PYTHON)")


def _blender_heads(path, skeleton, t_len, fps):
    r = blender_import(path, fps, list(range(t_len)))
    assert r["frame_range"] == [0.0, float(t_len - 1)]
    idx = [r["bones"].index(n) for n in skeleton.joint_names]
    return np.asarray(r["heads"])[:, idx]


def _ours_in_blender(skeleton, p, root):
    o = skeleton(p, root_position=root).positions.numpy()
    # glTF (x, y, z) = ours (y, z, x); Blender's importers turn Y up into Z up:
    # Blender (x, y, z) = glTF (x, -z, y) = ours (y, -x, z)
    return np.stack([o[..., 1], -o[..., 0], o[..., 2]], -1)


def test_blender_imports_our_glb_within_1mm(tmp_path, skeleton64):
    t_len, fps = 24, 30
    p, root = walk(skeleton64, t_len)
    f = tmp_path / "walk.glb"
    write_gltf(f, skeleton64, fps=fps, params=p, root_positions=root)
    heads = _blender_heads(f, skeleton64, t_len, fps)
    err = np.linalg.norm(heads - _ours_in_blender(skeleton64, p, root), axis=-1)
    assert err.max() < 1e-3, err.max()


def test_fbx_through_blender_within_1mm(tmp_path, skeleton64):
    t_len, fps = 12, 25
    p, root = walk(skeleton64, t_len, seed=1)
    f = tmp_path / "walk.fbx"
    report = write_fbx(f, skeleton64, fps=fps, params=p, root_positions=root)
    assert report["blender"].startswith(("4.", "5."))
    assert f.is_file() and not list(tmp_path.glob(".walk.fbx*"))
    heads = _blender_heads(f, skeleton64, t_len, fps)
    err = np.linalg.norm(heads - _ours_in_blender(skeleton64, p, root), axis=-1)
    assert err.max() < 1e-3, err.max()
