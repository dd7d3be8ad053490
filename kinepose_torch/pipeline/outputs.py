"""The files of a file fit: which inputs a folder holds, which outputs may be written, and
writing a fitted clip by its suffix (atomically, through :mod:`kinepose_torch.io.atomic`)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from .config import IN_TYPES, OUT_TYPES, FileFitConfig

if TYPE_CHECKING:
    from .fit import FittedClip

__all__ = ["check_outputs", "input_files", "output_names", "export", "fit_metadata",
           "joint_markers"]


def fit_metadata(fitted: FittedClip, config: FileFitConfig) -> dict:
    """What ran, JSON-ready: the fit's method, mode, time and summary figures, and the
    config (for the ``.npz`` ``metadata``; ``kinepose report`` shows it)."""
    import dataclasses
    import json

    summary = {k: v for k, v in fitted.summary.items() if k not in ("line", "quality_report")}
    if fitted.report is not None:
        from ..eval.quality_report import quality_dict

        summary["quality_report"] = quality_dict(fitted.report)
    res = fitted.result
    info = {"method": res.method, "mode": summary.get("mode", res.mode),
            "fit_s": float(res.time_s), "stop_reason": str(res.stop_reason),
            "summary": summary, "config": dataclasses.asdict(config)}
    return json.loads(json.dumps(info, default=str))


def joint_markers(skeleton) -> dict[str, str]:
    """Marker name -> joint of the virtual markers written with a model: one per joint."""
    return {n: n for n in skeleton.joint_names}


def check_outputs(outputs: Iterable[str | Path], inputs: Iterable[str | Path] = (),
                  overwrite: bool = False) -> None:
    """Validate every output before any work: known suffix, distinct, writable folder, not an
    existing file unless ``overwrite``, never an input file (a ``.mot`` also checks its
    ``.osim`` model).

    Raises:
        ValueError: unknown suffix, an output given twice or naming an input.
        FileExistsError: an existing output without ``overwrite``.
    """
    from ..io.atomic import check_writable

    seen: dict[str, Path] = {}
    ins = {str(Path(p).resolve()) for p in inputs}
    for out in map(Path, outputs):
        if out.suffix.lower() not in OUT_TYPES:
            raise ValueError(f"--out {out}: unknown output type {out.suffix or '(none)'!r}; "
                             f"use one of {', '.join(OUT_TYPES)}")
        key = str(out.resolve())
        if key in seen:
            raise ValueError(f"--out {out}: given twice")
        if key in ins:
            raise ValueError(f"--out {out}: is the input file; choose another name")
        seen[key] = out
        _check_writer_available(out)
        companions = [out.with_suffix(".osim")] if out.suffix.lower() == ".mot" else []
        for p in [out] + companions:  # a .mot comes with its OpenSim model
            try:
                check_writable(p, overwrite)
            except FileExistsError:
                raise FileExistsError(f"{p} exists; pass --force to overwrite it") from None


def _check_writer_available(out: Path) -> None:
    """The optional packages a suffix needs, checked before any work (ImportError)."""
    import importlib.util

    suffix = out.suffix.lower()
    if suffix in (".glb", ".gltf", ".fbx") and importlib.util.find_spec("pygltflib") is None:
        raise ImportError(f"--out {out}: glTF/FBX output needs pygltflib: pip install "
                          "'kinepose_torch[gltf]'")
    if suffix == ".fbx":
        from ..io.blender import blender_python

        if blender_python() is None:
            raise ImportError(f"--out {out}: FBX is written by Blender's exporter: make a "
                              "Python 3.11 environment with `pip install \"bpy<5.1\"` and set "
                              "KINEPOSE_BLENDER_PYTHON to its python (see docs/viewer.md)")


def input_files(src: str | Path) -> list[Path]:
    """The keypoint files of a folder, sorted by name.

    Raises:
        ValueError: the folder holds none.
    """
    src = Path(src)
    files = sorted(p for p in src.iterdir() if p.is_file() and p.suffix.lower() in IN_TYPES)
    if not files:
        raise ValueError(f"{src}: no keypoint files ({', '.join(IN_TYPES)})")
    return files


def output_names(files: list[Path]) -> dict[Path, str]:
    """Base name of each input's outputs: its stem, or its whole name where stems collide
    (compared case-insensitively, as on macOS and Windows file systems)."""
    by_stem: dict[str, list[Path]] = {}
    for p in files:
        by_stem.setdefault(p.stem.lower(), []).append(p)
    names = {p: (p.stem if len(by_stem[p.stem.lower()]) == 1 else p.name) for p in files}
    taken: dict[str, Path] = {}
    for p in files:  # a whole name may still meet another file's stem (a.npy vs a.npy.csv)
        base, i = names[p], 1
        while base.lower() in taken:
            i += 1
            base = f"{names[p]}_{i}"
        names[p] = base
        taken[base.lower()] = p
    return names


def export(out: str | Path, fitted: FittedClip, config: FileFitConfig) -> None:
    """Write a fitted clip by the suffix of ``out`` (``.bvh``, ``.mot`` + ``.osim``, ``.npz``,
    ``.csv``, ``.trc``, ``.glb`` / ``.gltf``, ``.fbx`` through Blender), atomically;
    ``config`` gives ``overwrite``, ``out_units``, ``bvh_up`` and ``convention``. A ``.npz``
    also stores what ran (the config and the fit's summary) as its ``metadata``.

    The ``.mot`` and ``.trc`` keep the input's time stamps and ground frame (OpenSim's: Y
    up; a ``.trc`` input's own axes). The ``.trc`` holds the fitted joint centres, one
    marker per chain joint named after it; the ``.osim`` beside a ``.mot`` carries the same
    markers (virtual markers at its joint centres), so OpenSim's scale and IK tools can take
    the ``.trc`` with that model."""
    out = Path(out)
    sk, res, root = fitted.skeleton, fitted.result, fitted.root
    kw = dict(fps=fitted.fps, params=res.params, overwrite=config.overwrite)
    suffix = out.suffix.lower()
    if suffix == ".bvh":
        from ..io.bvh import write_bvh

        write_bvh(out, sk, root_positions=root, units=config.out_units or "m",
                  up=config.bvh_up or "y", **kw)
    elif suffix == ".mot":
        from ..io.opensim import write_opensim

        write_opensim(out, sk, root_positions=root, convention=config.convention,
                      time=fitted.time, markers=joint_markers(sk), **kw)  # and <stem>.osim
    elif suffix == ".trc":
        from ..io.opensim_markers import write_trc

        pos = res.positions.detach().to("cpu", dtype=root.dtype)
        pos = pos - pos[:, :1] + root[:, None].to(pos.device)
        write_trc(out, pos, sk.joint_names, fps=fitted.fps, time=fitted.time,
                  overwrite=config.overwrite)
    elif suffix == ".npz":
        from ..io.tables import write_npz

        write_npz(out, sk, root_positions=root,
                  extra={"frame_loss": res.frame_loss.detach().cpu().numpy(),
                         "keypoints": fitted.canonical.detach().cpu().numpy(),
                         "link_error_deg": fitted.quality.detach().cpu().double().numpy()},
                  metadata=fit_metadata(fitted, config), **kw)
    elif suffix in (".glb", ".gltf"):
        from ..io.gltf import write_gltf

        write_gltf(out, sk, root_positions=root, **kw)
    elif suffix == ".fbx":
        from ..io.blender import write_fbx

        write_fbx(out, sk, root_positions=root, **kw)
    else:
        from ..io.tables import write_motion_csv

        write_motion_csv(out, sk, root_positions=root, frame_loss=res.frame_loss, **kw)
