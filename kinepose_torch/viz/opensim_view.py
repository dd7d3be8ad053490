"""An OpenSim motion (``.mot`` on an ``.osim`` model) as a :class:`MotionView`, posed by
OpenSim itself.

For the viewer's "ours vs OpenSim" comparison: OpenSim (``pip install opensim``, imported
only here) reads the model, sets every coordinate of each ``.mot`` row and reports each
joint's child frame origin in ground. Shown beside our fit of the same clip, the two
skeletons agree where the export and the model agree. OpenSim's axes (Y up, X forward, Z
right) become ours (Z up, X forward, Y left): ``(x, y, z)_ours = (x, -z, y)_opensim``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .motion_data import MotionView

__all__ = ["motion_view_from_opensim", "default_model_path"]


def default_model_path(mot: str | os.PathLike) -> Path:
    """The model ``kinepose fit --out X.mot`` writes beside it: ``X.osim``."""
    return Path(mot).with_suffix(".osim")


def motion_view_from_opensim(mot: str | os.PathLike, model: str | os.PathLike | None = None,
                             name: str | None = None) -> MotionView:
    """Joint centres of ``mot`` posed on ``model`` (default: the ``.osim`` beside it) by
    OpenSim, per row of the motion.

    Returns:
        A :class:`MotionView` with ``positions`` only (one "joint" per OpenSim joint, named
        after its child body; parents from the body tree), ``fps`` from the time column.
    Raises:
        ImportError: opensim is not installed.
        ValueError: the model or motion cannot be read, or they do not match.
    """
    try:
        import opensim as osim
    except ImportError:
        raise ImportError("an OpenSim motion needs the opensim package: pip install "
                          "'kinepose_torch[opensim]'") from None
    mot, model = Path(mot), Path(model) if model is not None else default_model_path(mot)
    for p in (mot, model):
        if not p.is_file():
            raise ValueError(f"{p}: no such file (the .mot needs its .osim model)")
    try:
        m = osim.Model(str(model))
        state = m.initSystem()
        table = osim.TimeSeriesTable(str(mot))
    except Exception as e:  # OpenSim raises its own exception types
        raise ValueError(f"{mot} / {model}: OpenSim could not read them ({e})") from None
    labels = list(table.getColumnLabels())
    in_degrees = str(table.getTableMetaDataAsString("inDegrees")).strip().lower() == "yes" \
        if table.hasTableMetaDataKey("inDegrees") else False
    coords = m.getCoordinateSet()
    columns = []
    for i in range(coords.getSize()):
        c = coords.get(i)
        if c.getName() in labels:
            rotational = c.getMotionType() == osim.Coordinate.Rotational
            columns.append((c, labels.index(c.getName()),
                            np.pi / 180.0 if (rotational and in_degrees) else 1.0))
    if not columns:
        raise ValueError(f"{mot}: no column names a coordinate of {model.name}")
    joints = m.getJointSet()
    bodies = [joints.get(i).getChildFrame().findBaseFrame().getName()
              for i in range(joints.getSize())]
    parent_names = [joints.get(i).getParentFrame().findBaseFrame().getName()
                    for i in range(joints.getSize())]
    index = {b: k for k, b in enumerate(bodies)}
    parents = [index.get(p, -1) for p in parent_names]
    frames = [joints.get(i).getChildFrame() for i in range(joints.getSize())]
    times = np.array(table.getIndependentColumn(), dtype=np.float64)
    data = table.getMatrix().to_numpy() if hasattr(table.getMatrix(), "to_numpy") else \
        np.array([[table.getMatrix().getElt(r, c) for c in range(len(labels))]
                  for r in range(table.getNumRows())])
    pos = np.zeros((len(times), len(frames), 3))
    for t in range(len(times)):
        for c, col, scale in columns:
            c.setValue(state, float(data[t, col]) * scale, False)
        m.realizePosition(state)
        for k, f in enumerate(frames):
            v = f.getPositionInGround(state)
            pos[t, k] = (v.get(0), -v.get(2), v.get(1))
    fps = float(1.0 / np.median(np.diff(times))) if len(times) > 1 else 30.0
    return MotionView(name=name or f"{mot.stem} (OpenSim)", joint_names=bodies,
                      parents=parents, fps=fps, positions=pos,
                      info={"source": f"{mot.name} on {model.name}, posed by OpenSim "
                                      f"{osim.GetVersion()}"})
