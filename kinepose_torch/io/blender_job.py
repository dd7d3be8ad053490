"""The script :mod:`.blender` runs in a Python that has ``bpy`` (Blender as a module), in its
own process: ``python blender_job.py JOB.json``. It imports nothing of kinepose_torch.

The job (JSON) names ``input`` (a .glb/.gltf, .fbx or .bvh to import with Blender's own
importer), ``fps``, and optionally ``export_fbx`` (a path: Blender's FBX exporter writes the
imported armature, mesh and animation there, baked per frame), ``sample_frames`` (frames,
0-based, whose bone head positions to report) and ``output`` (where the report JSON goes:
Blender's version, bone names, the animation's frame range and, per sampled frame, every
bone's head in Blender's world frame, metres, Z up).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _set_fps(scene, fps: float) -> None:
    whole = max(1, round(fps))
    scene.render.fps = whole
    scene.render.fps_base = whole / fps  # Blender's frame rate is fps / fps_base


def _import(bpy, path: Path) -> None:
    suffix = path.suffix.lower()
    if suffix in (".glb", ".gltf"):
        bpy.ops.import_scene.gltf(filepath=str(path))
    elif suffix == ".fbx":
        bpy.ops.import_scene.fbx(filepath=str(path), anim_offset=0.0)
    elif suffix == ".bvh":
        bpy.ops.import_anim.bvh(filepath=str(path), update_scene_fps=False)
    else:
        raise ValueError(f"{path}: Blender job imports .glb, .gltf, .fbx or .bvh")


def run(job: dict) -> dict:
    """Do one job (see the module doc); returns the report."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    _set_fps(scene, float(job["fps"]))
    _import(bpy, Path(job["input"]))
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    if len(arms) != 1:
        raise ValueError(f"{job['input']}: expected one armature after import, got {len(arms)}")
    arm = arms[0]
    action = arm.animation_data.action if arm.animation_data else None
    first, last = (action.frame_range if action else (0.0, 0.0))
    report: dict = {"blender": bpy.app.version_string, "bones": [b.name for b in arm.data.bones],
                    "frame_range": [float(first), float(last)],
                    "fps": scene.render.fps / scene.render.fps_base}
    if job.get("export_fbx"):
        scene.frame_start, scene.frame_end = int(round(first)), int(round(last))
        bpy.ops.export_scene.fbx(filepath=str(job["export_fbx"]), object_types={"ARMATURE", "MESH"},
                                 add_leaf_bones=False, bake_anim=True,
                                 bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False,
                                 bake_anim_force_startend_keying=True,
                                 bake_anim_simplify_factor=0.0, use_armature_deform_only=False)
    heads = []
    for f in job.get("sample_frames") or []:
        scene.frame_set(int(f))
        heads.append([list(arm.matrix_world @ pb.head) for pb in
                      (arm.pose.bones[n] for n in report["bones"])])
    report["heads"] = heads
    return report


def main(argv: list[str]) -> int:
    job = json.loads(Path(argv[1]).read_text(encoding="utf-8"))
    report = run(job)
    Path(job["output"]).write_text(json.dumps(report), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
