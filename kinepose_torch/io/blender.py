"""Blender (``bpy``) in its own process: FBX export through Blender's exporter, and Blender's
importers as a check of our files.

``bpy`` (Blender as a Python module, ``pip install "bpy<5.1"``, Python 3.11, ~370 MB) pins
``numpy<2``, so it usually lives in an environment of its own; the work runs there as a
subprocess (:mod:`.blender_job`), never in the caller's interpreter. Which Python:
``$KINEPOSE_BLENDER_PYTHON`` if set, else this interpreter when it can import ``bpy``.

FBX is written honestly: our glTF (:func:`~kinepose_torch.io.gltf.write_gltf`) is imported
with Blender's glTF importer and written with Blender's FBX exporter (armature, skinned mesh,
animation baked per frame); no FBX writer of our own.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from .atomic import atomic_path, check_writable

__all__ = ["blender_python", "run_blender_job", "blender_import", "write_fbx",
           "BLENDER_PYTHON_ENV"]

BLENDER_PYTHON_ENV = "KINEPOSE_BLENDER_PYTHON"
_JOB = Path(__file__).with_name("blender_job.py")


def blender_python() -> str | None:
    """The Python that runs Blender jobs, or ``None`` where there is none: the interpreter
    named by ``$KINEPOSE_BLENDER_PYTHON``, else this one when it has ``bpy``."""
    named = os.environ.get(BLENDER_PYTHON_ENV)
    if named:
        return named
    try:
        found = importlib.util.find_spec("bpy") is not None
    except (ImportError, ValueError):
        found = False
    return sys.executable if found else None


def _need_python() -> str:
    py = blender_python()
    if py is None:
        raise ImportError("this needs Blender's bpy: make an environment with Python 3.11 and "
                          "`pip install \"bpy<5.1\"`, then set KINEPOSE_BLENDER_PYTHON to its "
                          "python")
    return py


def run_blender_job(job: dict[str, Any], timeout: float = 300.0) -> dict[str, Any]:
    """Run one :mod:`.blender_job` job in a Blender Python subprocess; returns its report.

    Raises:
        ImportError: no Python with ``bpy`` (see :func:`blender_python`).
        RuntimeError: the job failed (the message ends with Blender's last output lines).
    """
    py = _need_python()
    with tempfile.TemporaryDirectory(prefix="kinepose-blender-") as tmp:
        job = dict(job, output=str(Path(tmp) / "report.json"))
        job_file = Path(tmp) / "job.json"
        job_file.write_text(json.dumps(job), encoding="utf-8")
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        try:
            proc = subprocess.run([py, str(_JOB), str(job_file)], capture_output=True,
                                  text=True, timeout=timeout, env=env, check=False)
        except FileNotFoundError:
            raise ImportError(f"{BLENDER_PYTHON_ENV}={py}: no such interpreter") from None
        out = Path(job["output"])
        if proc.returncode != 0 or not out.is_file():
            tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-8:])
            raise RuntimeError(f"Blender job on {job.get('input')} failed "
                               f"(exit {proc.returncode}):\n{tail}")
        return json.loads(out.read_text(encoding="utf-8"))


def blender_import(path: str | os.PathLike, fps: float, frames: list[int] | None = None
                   ) -> dict[str, Any]:
    """Import a .glb/.gltf/.fbx/.bvh with Blender's own importer; returns bone names, the
    animation's frame range and, for each of ``frames`` (0-based), every bone's head in
    Blender's world frame (``heads``: ``(F, B, 3)`` nested lists, metres, Z up, -Y forward)."""
    return run_blender_job({"input": str(Path(path).resolve()), "fps": float(fps),
                            "sample_frames": list(frames or [])})


def write_fbx(path: str | os.PathLike, skeleton: Any, *, fps: float, overwrite: bool = False,
              mesh: bool = True, **motion: Any) -> dict[str, Any]:
    """Write a motion as FBX through Blender: our glTF, Blender's glTF importer, Blender's FBX
    exporter (in a Blender Python subprocess), atomically.

    Args:
        path: Output ``.fbx``.
        skeleton, fps, mesh, motion: as :func:`~kinepose_torch.io.gltf.write_gltf` (one of
            ``params``, ``angles``, ``local_rotations``, ``global_rotations``, and
            ``root_positions``).
        overwrite: Replace an existing file.
    Returns:
        The Blender job's report (Blender version, bones, frame range).
    Raises:
        ValueError: not an ``.fbx`` path, or bad motion arrays.
        ImportError: no Python with ``bpy``, or no pygltflib.
    """
    from .gltf import write_gltf

    p = Path(path)
    if p.suffix.lower() != ".fbx":
        raise ValueError(f"path: FBX output must end in .fbx, got {p.name!r}")
    check_writable(p, overwrite)
    _need_python()
    with tempfile.TemporaryDirectory(prefix="kinepose-fbx-") as tmp:
        glb = Path(tmp) / f"{p.stem}.glb"
        write_gltf(glb, skeleton, fps=fps, mesh=mesh, **motion)
        with atomic_path(p, overwrite=overwrite) as target:
            return run_blender_job({"input": str(glb), "fps": float(fps),
                                    "export_fbx": str(target.resolve())})
