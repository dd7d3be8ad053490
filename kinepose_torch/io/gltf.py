"""glTF 2.0 / GLB export of a motion: an animated joint hierarchy, optionally skinned.

What engines, three.js, Blender and the web take. Written with ``pygltflib`` (optional:
``pip install "kinepose_torch[gltf]"``, imported only when called).

The file holds:

* one node per joint, named as the skeleton's joints, nested as the chain; the nodes' own
  transforms are the skeleton's rest pose (translation = the rest offset in the parent's rest
  frame, rotation = the rest rotation relative to the parent), so an importer's rest/bind
  pose is the skeleton's rest;
* one animation, ``"motion"``: a rotation channel per joint (``L_j R_j`` in the parent node's
  frame, unit quaternions, hemisphere-continuous) and the root's translation, sampled at
  ``frame / fps`` seconds, linear interpolation;
* optionally (``mesh=True``, the default) a simple skinned mesh: one slim four-sided spindle
  per link, bound rigidly to the link's parent joint, so the skeleton shows in any viewer
  and importers build an armature from the skin.

Axes and units: glTF is Y up, +Z forward (the asset faces +Z), metres. Our frame (Z up,
X forward, Y left) maps as ``(x, y, z)_gltf = (y, z, x)_ours`` (a proper rotation, baked
into the root node) and lengths are scaled to metres from the skeleton's ``units``.
"""

from __future__ import annotations

import base64
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..core.motion import check_fps
from ..core.skeleton import Skeleton
from ..core.units import UNIT_M
from .atomic import atomic_write, check_writable
from .tables import MotionArray, float64_skeleton, motion_arrays

__all__ = ["write_gltf", "read_gltf_motion", "GLTF_FROM_OURS", "GLTF_SUFFIXES"]

GLTF_SUFFIXES = (".glb", ".gltf")

GLTF_FROM_OURS = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""``(3, 3)`` rotation taking our axes (Z up, X forward) to glTF's (Y up, Z forward)."""

_FLOAT, _UINT16 = 5126, 5123  # glTF componentType codes
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def _import_pygltflib() -> Any:
    try:
        import pygltflib
    except ImportError:
        raise ImportError("glTF export needs pygltflib: pip install 'kinepose_torch[gltf]' "
                          "(or pip install pygltflib)") from None
    return pygltflib


def _quaternions_xyzw(rot: np.ndarray) -> np.ndarray:
    """``(T, J, 3, 3)`` rotations -> ``(T, J, 4)`` unit quaternions, x y z w, with the sign of
    each chosen continuous along T (and w >= 0 at the first frame)."""
    import roma

    q = roma.rotmat_to_unitquat(torch.as_tensor(rot, dtype=torch.float64)).numpy()
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q[0] *= np.where(q[0, :, 3:] < 0, -1.0, 1.0)
    if q.shape[0] > 1:
        flips = np.sum(q[1:] * q[:-1], axis=-1) < 0  # sign change between frames t-1, t
        sign = np.concatenate([np.ones((1,) + flips.shape[1:]),
                               np.cumprod(np.where(flips, -1.0, 1.0), axis=0)])
        q = q * sign[..., None]
    return q


def _spindles(rest_world: np.ndarray, parents: list[int], radius_frac: float = 0.08
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A four-sided spindle per link (parent -> child) in rest pose.

    Returns ``(vertices (V, 3), joints (V,) int, triangles (F, 3) int)``: every vertex of a
    link is bound to the link's parent joint.
    """
    verts: list[np.ndarray] = []
    owner: list[int] = []
    tris: list[list[int]] = []
    for j, p in enumerate(parents):
        if p < 0:
            continue
        a, b = rest_world[p], rest_world[j]
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-9:
            continue
        axis = d / length
        helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(axis, helper)
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        r = radius_frac * length
        mid = a + 0.2 * d
        base = len(verts)
        ring = [mid + r * u, mid + r * v, mid - r * u, mid - r * v]
        verts += [a, b] + ring
        owner += [p] * 6
        for k in range(4):
            r0, r1 = base + 2 + k, base + 2 + (k + 1) % 4
            tris += [[base, r1, r0], [base + 1, r0, r1]]
    return (np.asarray(verts, dtype=np.float64).reshape(-1, 3), np.asarray(owner, dtype=int),
            np.asarray(tris, dtype=int).reshape(-1, 3))


class _Blob:
    """The binary buffer, its views and accessors, built as the file is assembled."""

    def __init__(self, g: Any, lib: Any):
        self.g, self.lib, self.data = g, lib, bytearray()

    def add(self, array: np.ndarray, type_: str, component: int = _FLOAT,
            target: int | None = None, minmax: bool = False) -> int:
        while len(self.data) % 4:
            self.data.append(0)
        raw = np.ascontiguousarray(array, dtype=np.uint16 if component == _UINT16
                                   else np.float32)
        view = self.lib.BufferView(buffer=0, byteOffset=len(self.data), byteLength=raw.nbytes,
                                   target=target)
        self.data += raw.tobytes()
        self.g.bufferViews.append(view)
        flat = raw.reshape(raw.shape[0], -1)
        acc = self.lib.Accessor(bufferView=len(self.g.bufferViews) - 1, componentType=component,
                                count=int(raw.shape[0]), type=type_)
        if minmax:
            acc.min = [float(x) for x in flat.min(0)]
            acc.max = [float(x) for x in flat.max(0)]
        self.g.accessors.append(acc)
        return len(self.g.accessors) - 1


def write_gltf(path: str | os.PathLike, skeleton: Skeleton, *, fps: float,
               params: MotionArray = None, angles: MotionArray = None,
               local_rotations: MotionArray = None, global_rotations: MotionArray = None,
               root_positions: MotionArray = None, mesh: bool = True,
               overwrite: bool = False) -> None:
    """Write a motion as glTF 2.0: ``.glb`` (binary) or ``.gltf`` (JSON, buffer embedded as
    a data URI, one self-contained file), atomically.

    Give one of ``params (T, P)``, ``angles (T, J, 3)``, ``local_rotations`` or
    ``global_rotations (T, J, 3, 3)``; the others are derived through ``skeleton``.

    Args:
        path: Output file, ``.glb`` or ``.gltf``.
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton` of the motion.
        fps: Frames per second (keyframe ``t`` at ``t / fps`` s).
        root_positions: optional ``(T, 3)`` root translation, skeleton units.
        mesh: Add the skinned link mesh (see the module doc).
        overwrite: Replace an existing file.
    Raises:
        ValueError: unknown suffix, non-finite motion, a skeleton in ``normalized`` units, or
            bad motion arrays (see :func:`~kinepose_torch.io.tables.motion_arrays`).
        ImportError: pygltflib is not installed.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in GLTF_SUFFIXES:
        raise ValueError(f"path: glTF output must end in .glb or .gltf, got {p.name!r}")
    fps = check_fps(fps)
    check_writable(p, overwrite)
    units = skeleton.config.units
    if units not in UNIT_M:
        raise ValueError(f"skeleton: glTF lengths are metres; units {units!r} cannot be "
                         f"converted (one of {', '.join(UNIT_M)})")
    lib = _import_pygltflib()
    sk = float64_skeleton(skeleton)
    m = motion_arrays(sk, params, angles, local_rotations, global_rotations, root_positions)
    for k in ("local_rotations", "positions"):
        if not bool(torch.isfinite(m[k]).all()):
            raise ValueError(f"{k}: the motion has non-finite values; nothing written")
    scale = UNIT_M[units]
    c = GLTF_FROM_OURS
    rest_local = sk.rest_local_rotations.numpy()
    offsets = sk.rest_offsets.numpy() * scale
    local = rest_local[None] @ m["local_rotations"].numpy()  # (T, J, 3, 3): L_j R_j
    local[:, 0] = c @ local[:, 0]
    root_t = (m["positions"][:, 0].numpy() * scale) @ c.T  # (T, 3)
    n_frames, n_joints = local.shape[:2]

    g = lib.GLTF2(asset=lib.Asset(generator="kinepose_torch", version="2.0"))
    g.scenes = [lib.Scene(name="kinepose", nodes=[0])]
    g.scene = 0
    blob = _Blob(g, lib)
    rest_q = _quaternions_xyzw(np.concatenate([(c @ rest_local[0])[None], rest_local[1:]])[None])
    for j, name in enumerate(sk.joint_names):
        t = (c @ offsets[0]) if j == 0 else offsets[j]
        g.nodes.append(lib.Node(name=name, translation=[float(x) for x in t],
                                rotation=[float(x) for x in rest_q[0, j]],
                                children=list(sk.joint_children[j])))

    times = blob.add(np.arange(n_frames, dtype=np.float64)[:, None] / fps, "SCALAR",
                     minmax=True)
    anim = lib.Animation(name="motion")
    quats = _quaternions_xyzw(local)
    for j in range(n_joints):
        out = blob.add(quats[:, j], "VEC4")
        anim.samplers.append(lib.AnimationSampler(input=times, output=out,
                                                  interpolation="LINEAR"))
        anim.channels.append(lib.AnimationChannel(
            sampler=len(anim.samplers) - 1, target=lib.AnimationChannelTarget(node=j,
                                                                               path="rotation")))
    out = blob.add(root_t, "VEC3")
    anim.samplers.append(lib.AnimationSampler(input=times, output=out, interpolation="LINEAR"))
    anim.channels.append(lib.AnimationChannel(
        sampler=len(anim.samplers) - 1, target=lib.AnimationChannelTarget(node=0,
                                                                           path="translation")))
    g.animations = [anim]

    if mesh:
        rest_world = (sk.rest_positions.numpy() * scale) @ c.T
        rest_rot = c[None] @ sk.rest_rotations.numpy()  # (J, 3, 3) joint frames, glTF world
        verts, owner, tris = _spindles(rest_world, sk.parents)
        if len(tris):
            ibm = np.zeros((n_joints, 4, 4))
            ibm[:, :3, :3] = np.swapaxes(rest_rot, -1, -2)
            ibm[:, :3, 3] = -np.einsum("jba,jb->ja", rest_rot, rest_world)
            ibm[:, 3, 3] = 1.0
            # column-major 4x4 per joint
            ibm_acc = blob.add(np.swapaxes(ibm, -1, -2).reshape(n_joints, 16), "MAT4")
            pos_acc = blob.add(verts, "VEC3", target=_ARRAY_BUFFER, minmax=True)
            jnt = np.zeros((len(verts), 4), dtype=np.uint16)
            jnt[:, 0] = owner
            wgt = np.zeros((len(verts), 4))
            wgt[:, 0] = 1.0
            j_acc = blob.add(jnt, "VEC4", component=_UINT16, target=_ARRAY_BUFFER)
            w_acc = blob.add(wgt, "VEC4", target=_ARRAY_BUFFER)
            i_acc = blob.add(tris.reshape(-1, 1), "SCALAR", component=_UINT16,
                             target=_ELEMENT_ARRAY_BUFFER)
            g.materials = [lib.Material(name="bone", pbrMetallicRoughness=lib.PbrMetallicRoughness(
                baseColorFactor=[0.85, 0.45, 0.1, 1.0], metallicFactor=0.0,
                roughnessFactor=0.8))]
            g.meshes = [lib.Mesh(name="links", primitives=[lib.Primitive(
                attributes=lib.Attributes(POSITION=pos_acc, JOINTS_0=j_acc, WEIGHTS_0=w_acc),
                indices=i_acc, material=0)])]
            g.skins = [lib.Skin(name="skeleton", joints=list(range(n_joints)), skeleton=0,
                                inverseBindMatrices=ibm_acc)]
            g.nodes.append(lib.Node(name="links", mesh=0, skin=0))
            g.scenes[0].nodes.append(len(g.nodes) - 1)

    while len(blob.data) % 4:
        blob.data.append(0)
    data = bytes(blob.data)
    if suffix == ".glb":
        g.buffers = [lib.Buffer(byteLength=len(data))]
        g.set_binary_blob(data)
        content = b"".join(g.save_to_bytes())
    else:
        uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
        g.buffers = [lib.Buffer(byteLength=len(data), uri=uri)]
        content = g.to_json().encode("utf-8")
    with atomic_write(p, "wb", overwrite=overwrite) as fh:
        fh.write(content)


def read_gltf_motion(path: str | os.PathLike) -> dict[str, Any]:
    """Joint world positions of a glTF/GLB motion as :func:`write_gltf` writes it.

    Samples the first animation at its keyframe times of the root's translation channel
    (linear interpolation; quaternions normalised lerp, which at keyframes is exact) and
    maps glTF's axes back to ours (:data:`GLTF_FROM_OURS`), metres.

    Returns:
        dict with ``joint_names`` (J,), ``parents`` (J,) (-1 = root), ``positions``
        ``(T, J, 3)`` metres in our frame, ``time`` ``(T,)`` seconds, ``fps`` (from the time
        step; ``None`` for one frame).
    Raises:
        ValueError: not a glTF file, or without an animated node hierarchy.
    """
    lib = _import_pygltflib()
    try:
        g = lib.GLTF2().load(str(path))
    except Exception as e:  # pygltflib raises many kinds on corrupt files
        raise ValueError(f"{path}: not a readable glTF/GLB file ({e})") from None
    if g is None or not g.nodes or not g.animations:
        raise ValueError(f"{path}: no animated nodes; not a motion written by kinepose")
    blob = g.binary_blob()
    if blob is None and g.buffers and (g.buffers[0].uri or "").startswith("data:"):
        blob = base64.b64decode(g.buffers[0].uri.split(",", 1)[1])

    def read(acc_index: int) -> np.ndarray:
        acc = g.accessors[acc_index]
        view = g.bufferViews[acc.bufferView]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
        dtype = np.float32 if acc.componentType == _FLOAT else np.uint16
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        n = acc.count * width
        return np.frombuffer(blob, dtype=dtype, count=n, offset=start).reshape(acc.count, width)

    skin_joints = set(g.skins[0].joints) if g.skins else None
    joints = [i for i, n in enumerate(g.nodes) if n.mesh is None
              and (skin_joints is None or i in skin_joints)]
    index = {n: k for k, n in enumerate(joints)}
    parents = [-1] * len(joints)
    for k, n in enumerate(joints):
        for ch in g.nodes[n].children or []:
            if ch in index:
                parents[index[ch]] = k
    anim = g.animations[0]
    times = read(anim.samplers[anim.channels[0].sampler].input)[:, 0].astype(np.float64)
    n_frames = len(times)
    rot = np.zeros((n_frames, len(joints), 3, 3))
    trans = np.zeros((n_frames, len(joints), 3))
    for k, n in enumerate(joints):
        node = g.nodes[n]
        q = np.array(node.rotation or [0.0, 0.0, 0.0, 1.0])
        rot[:, k] = _rotmat_xyzw(q[None])[0]
        trans[:, k] = np.array(node.translation or [0.0, 0.0, 0.0])
    for ch in anim.channels:
        if ch.target.node not in index:
            continue
        values = read(anim.samplers[ch.sampler].output).astype(np.float64)
        if len(values) != n_frames:
            raise ValueError(f"{path}: animation channels with different keyframe counts")
        k = index[ch.target.node]
        if ch.target.path == "rotation":
            rot[:, k] = _rotmat_xyzw(values)
        elif ch.target.path == "translation":
            trans[:, k] = values
    world_r = np.zeros_like(rot)
    world_p = np.zeros_like(trans)
    for k in range(len(joints)):  # parents precede children in write_gltf's node order
        p = parents[k]
        if p < 0:
            world_r[:, k], world_p[:, k] = rot[:, k], trans[:, k]
        else:
            world_r[:, k] = world_r[:, p] @ rot[:, k]
            world_p[:, k] = world_p[:, p] + np.einsum("tab,tb->ta", world_r[:, p], trans[:, k])
    fps = None if n_frames < 2 else float(1.0 / np.median(np.diff(times)))
    return {"joint_names": [g.nodes[n].name for n in joints], "parents": parents,
            "positions": world_p @ GLTF_FROM_OURS, "time": times, "fps": fps}


def _rotmat_xyzw(q: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = (q[..., i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
