"""``kinepose formats`` and ``kinepose plot``."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["formats_command", "plot_command"]


def formats_command(args: argparse.Namespace) -> int:
    """List the keypoint formats (or one format's keypoints); unset defaults print blank."""
    from ..keypoints.formats import list_formats, load_keypoint_format
    from ..keypoints.reference_frames import frame_defaults

    if args.name:
        fmt = load_keypoint_format(args.name)
        print(f"{fmt.name}: {fmt.num_keypoints} keypoints")
        for i, n in enumerate(fmt.keypoints):
            print(f"  {i:>3} {n}")
        for n, parts in fmt.derived.items():
            print(f"  derived {n} = mean({', '.join(parts)})")
        return 0
    print(f"{'format':<14}{'K':>4}  {'up':<4}{'forward':<9}{'units':<11}description")
    for name in list_formats():
        fmt = load_keypoint_format(name)
        d = {k: ("" if v is None else str(v)) for k, v in frame_defaults(fmt).items()}
        line = (f"{name:<14}{fmt.num_keypoints:>4}  {d['up_axis']:<4}{d['forward_axis']:<9}"
                f"{d['units']:<11}{getattr(fmt, 'description', '') or ''}")
        print(line.rstrip())
    return 0


def plot_command(args: argparse.Namespace) -> int:
    """Plot a motion ``.npz`` written by ``kinepose fit``; prints the written files and the
    fit's quality line (the same figure ``kinepose fit`` printed)."""
    import numpy as np
    import torch

    from ..core.config import parse_skeleton_config
    from ..core.skeleton import Skeleton, load_skeleton
    from ..eval.metrics import fit_quality, quality_line
    from ..io.tables import read_npz
    from ..viz.plot import plot_all

    src = Path(args.input)
    if src.suffix.lower() != ".npz":
        raise ValueError(f"{src}: `kinepose plot` reads the .npz that `kinepose fit --out "
                         f"X.npz` writes, not {src.suffix or 'a file without suffix'}; fit it "
                         "first")
    if not src.is_file():
        raise FileNotFoundError(f"{src}: no such file")
    frames = None
    if args.frames:
        try:
            frames = [int(f) for f in args.frames.split(",") if f.strip()]
        except ValueError:
            raise ValueError(f"--frames {args.frames}: comma-separated frame numbers, e.g. "
                             "--frames 0,10,20") from None
    data = read_npz(src)
    if "params" not in data:
        raise ValueError(f"{src}: key 'params' missing; write it with `kinepose fit`")
    cfg = data.get("skeleton")
    sk = (Skeleton(parse_skeleton_config(cfg, source=str(src)), dtype=torch.float64)
          if isinstance(cfg, dict) else load_skeleton(dtype=torch.float64))
    params = np.asarray(data["params"])
    if params.ndim != 2 or params.shape[1] != sk.num_params or params.shape[0] == 0 \
            or not np.isfinite(params).all():
        raise ValueError(f"{src}: key 'params' must be finite, shape (T, {sk.num_params}), got "
                         f"{params.shape}")
    T = params.shape[0]
    if frames is not None and any(not 0 <= f < T for f in frames):
        raise ValueError(f"--frames {args.frames}: frames must be in 0..{T - 1}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: must be a folder")
    p = torch.as_tensor(params, dtype=torch.float64)
    motion = sk(p)
    loss = data.get("frame_loss")
    kpts = data.get("keypoints")
    link_error = data.get("link_error_deg")
    if link_error is None and kpts is not None and np.shape(kpts)[:1] == (T,):
        link_error = fit_quality(motion.positions, torch.as_tensor(kpts, dtype=torch.float64),
                                 sk).numpy()
    from types import SimpleNamespace

    result = SimpleNamespace(params=p, angles=sk.params_to_angles(p),
                             positions=motion.positions, skeleton=sk,
                             frame_loss=None if loss is None else torch.as_tensor(loss))
    out.mkdir(parents=True, exist_ok=True)
    written = plot_all(out, result, keypoints=kpts, fps=float(data["fps"]), frames=frames,
                       animation="gif" if args.animate else None, overwrite=args.force,
                       link_error=link_error)
    for w in written:
        print(w)
    if link_error is not None:
        print(f"{src.name}: {T} frames; {quality_line(link_error)}")
    return 0
