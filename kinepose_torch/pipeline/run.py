"""One file end to end: check every output, fit once, write every output, then the
subject-scaled skeleton; returns the summary the command line prints."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .config import FileFitConfig
from .fit import fit_file
from .outputs import check_outputs, export

__all__ = ["fit_and_export", "sidecar_paths", "write_sidecar", "own_report"]


def _check_config_outputs(outputs: list[Path], path: Path, config: FileFitConfig) -> None:
    check_outputs(outputs, [path], config.overwrite)
    if config.save_skeleton:
        from ..io.atomic import check_writable

        try:
            check_writable(config.save_skeleton, config.overwrite)
        except FileExistsError:
            raise FileExistsError(f"--save-skeleton {config.save_skeleton} exists; pass "
                                  "--force to overwrite it") from None
    bvh_out = any(o.suffix.lower() == ".bvh" for o in outputs)
    for opt, value in (("--out-units", config.out_units), ("--bvh-up", config.bvh_up)):
        if value is not None and not bvh_out:
            raise ValueError(f"{opt} {value} applies to .bvh outputs only")


def sidecar_paths(outputs: Iterable[str | Path]) -> list[Path]:
    """``<output stem>.quality.json`` beside each output, once per stem (``walk.bvh`` and
    ``walk.npz`` share ``walk.quality.json``)."""
    return list(dict.fromkeys(Path(o).with_suffix(".quality.json") for o in outputs))


def own_report(side: Path, path: Path) -> bool:
    """Whether ``side`` is an earlier quality report of the input ``path`` (a fit of the same
    input into another output type replaces it without ``--force``)."""
    import json

    try:
        data = json.loads(side.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "quality" in data and \
        str(data.get("input")) == str(path)


def write_sidecar(path: Path, summary: dict, report: Any, overwrite: bool) -> None:
    """The quality report as JSON (:func:`~kinepose_torch.eval.quality_report.quality_dict`)
    with the file's context (input, outputs, units assumption, fps), atomically."""
    import json

    from ..eval.quality_report import quality_dict
    from ..io.atomic import atomic_write

    data = {"input": summary["input"], "outputs": summary["outputs"],
            "units": summary.get("units"), "fps": summary.get("fps"),
            "fps_from": summary.get("fps_from"), "mode": summary.get("mode"),
            "method": summary.get("method"), "quality": quality_dict(report)}
    with atomic_write(path, overwrite=overwrite) as fh:
        json.dump(data, fh, indent=1, allow_nan=False)


def fit_and_export(path: str | Path, outputs: Iterable[str | Path] | str | Path,
                   config: FileFitConfig,
                   on_warning: Callable[[str], Any] | None = None) -> dict:
    """Fit one keypoint file once and write every output; returns a summary dict.

    Every output (and ``config.save_skeleton``) is checked before the input is read; the
    skeleton YAML is written after the outputs, so a failed fit leaves nothing behind.
    Warnings (the units/axis notes, and any raised while reading or fitting) go to
    ``on_warning`` once each, also when the fit fails, and are kept in
    ``summary["warnings"]`` (the quality report's warnings among them). The quality report
    (:class:`~kinepose_torch.eval.quality.FitQuality`) is ``summary["quality_report"]``, its
    printed lines ``summary["quality_lines"]``, and with ``config.sidecar`` it is written as
    ``<output stem>.quality.json`` beside the outputs (:func:`sidecar_paths`).
    ``summary["line"]`` is the one-line report of ``kinepose fit``.

    Raises:
        ValueError, FileExistsError: bad options, input or outputs (nothing written).
    """
    path = Path(path)
    outs = ([Path(outputs)] if isinstance(outputs, (str, Path))
            else [Path(o) for o in outputs])
    _check_config_outputs(outs, path, config)
    sidecars = sidecar_paths(outs) if config.sidecar else []
    for side in sidecars:
        from ..io.atomic import check_writable

        try:
            check_writable(side, config.overwrite or own_report(side, path))
        except FileExistsError:
            raise FileExistsError(f"{side} exists and is not a quality report of {path.name} "
                                  f"(the sidecar of --out {side.name[:-13]}.*); pass --force "
                                  "to overwrite it") from None
    t0 = time.perf_counter()
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fitted = fit_file(path, config, notes)
            for out in outs:
                export(out, fitted, config)
        finally:
            notes += [str(w.message) for w in caught
                      if not issubclass(w.category, DeprecationWarning)]
            if on_warning is not None:
                for n in dict.fromkeys(notes):
                    on_warning(n)
    if config.save_skeleton and fitted.config is not None:
        from ..keypoints.scaling import write_skeleton_yaml

        write_skeleton_yaml(fitted.config, config.save_skeleton, overwrite=config.overwrite,
                            comment=f"subject-scaled {fitted.config.name} from {path.name} "
                                    "(kinepose fit --save-skeleton)")
    summary = {"input": str(path), "outputs": [str(o) for o in outs], **fitted.summary,
               "wall_s": time.perf_counter() - t0, "warnings": list(dict.fromkeys(notes)),
               "sidecars": [str(p) for p in sidecars]}
    for side in sidecars:  # an earlier report of this input is ours to replace
        write_sidecar(side, summary, fitted.report, config.overwrite or own_report(side, path))
    from ..eval.quality_report import quality_lines

    summary["quality_lines"] = quality_lines(fitted.report, warnings=False)
    res = fitted.result
    fps_from = summary["fps_from"]
    fps_note = "" if fps_from in ("--fps", "file") else f", {fitted.fps:g} fps ({fps_from})"
    summary["line"] = (f"{path.name}: {res.num_frames} frames -> "
                       f"{', '.join(str(o) for o in outs)} in {summary['wall_s']:.2f} s "
                       f"(fit {res.time_s:.2f} s, {res.fps:,.0f} frames/s, {summary['mode']}/"
                       f"{config.fit.method}{fps_note}); {summary['quality']}; "
                       f"{summary['frames_on_bound']} frames with a DOF on a ROM bound"
                       + (f"; {summary['frames_bridged']} frames bridged (no keypoint observed)"
                          if summary.get("frames_bridged") else "")
                       + _sliding_note(summary.get("foot_sliding_mm")))
    return summary


def _sliding_note(figures: dict | None) -> str:
    """``"; foot sliding 3.1 mm per stance frame (pelvis fixed: 21.0)"`` or ``""``."""
    if not figures or figures.get("output") != figures.get("output"):  # None or NaN
        return ""
    note = f"; foot sliding {figures['output']:.1f} mm per stance frame"
    if "fixed" in figures and abs(figures["fixed"] - figures["output"]) > 1e-9:
        note += f" (pelvis fixed: {figures['fixed']:.1f})"
    elif "ground" in figures and abs(figures["ground"] - figures["output"]) > 1e-9:
        note += f" (--ground: {figures['ground']:.1f})"
    return note
