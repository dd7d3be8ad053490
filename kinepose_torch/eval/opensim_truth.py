"""Ground truth from OpenSim itself: a model driven by a motion, its joint centres and foot
points as keypoints (named as OpenCap's or Pose2Sim's markers), in OpenSim's ground frame.

For OpenCap's ``LaiUhlrich2022`` model (and Rajagopal-style models with the same body names:
``pelvis``, ``femur_r``, ``tibia_r``, ``talus_r``, ``calcn_r``, ``toes_r``, ``torso``,
``humerus_r``, ``ulna_r``, ``hand_r`` and ``_l``). Each keypoint is a point fixed on one
body (:data:`MODEL_POINTS`, metres, in the body's frame; the left side mirrors ``z``):

* joint centres: body origins (``femur`` = hip, ``tibia`` = knee, ``talus`` = ankle,
  ``humerus`` = shoulder, ``ulna`` = elbow, ``hand`` = wrist); the neck is the torso point
  midway between the shoulders, ``midHip`` the hips' midpoint;
* foot points: the heel 2 cm behind the calcaneus origin, the big-toe tip 5.5 cm distal and
  2.5 cm medial of the metatarsophalangeal joint (``toes`` origin), the small-toe tip 2 cm
  distal and 3.5 cm lateral of it;
* head: a head top and a nose on the torso (the model's head is rigid on the torso).

Needs the ``opensim`` package (conda / pip ``opensim``), imported when called.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

__all__ = ["MODEL_POINTS", "MARKER_NAMES", "model_keypoints", "coordinate_table"]

MODEL_POINTS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "RHip": ("femur_r", (0.0, 0.0, 0.0)),
    "RKnee": ("tibia_r", (0.0, 0.0, 0.0)),
    "RAnkle": ("talus_r", (0.0, 0.0, 0.0)),
    "RHeel": ("calcn_r", (-0.02, -0.005, 0.0)),
    "RBigToe": ("toes_r", (0.055, 0.0, -0.025)),
    "RSmallToe": ("toes_r", (0.02, 0.0, 0.035)),
    "RShoulder": ("humerus_r", (0.0, 0.0, 0.0)),
    "RElbow": ("ulna_r", (0.0, 0.0, 0.0)),
    "RWrist": ("hand_r", (0.0, 0.0, 0.0)),
    "Neck": ("torso", (0.003155, 0.3715, 0.0)),
    "Head": ("torso", (0.02, 0.70, 0.0)),
    "Nose": ("torso", (0.10, 0.58, 0.0)),
}
"""Keypoint -> (body, point in the body frame, m) for the right side and the midline."""

MARKER_NAMES: dict[str, tuple[str, ...]] = {
    "opencap": ("Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist",
                "midHip", "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "LBigToe",
                "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel"),
    "pose2sim_body25b": ("RHip", "RKnee", "RAnkle", "RBigToe", "RSmallToe", "RHeel", "LHip",
                         "LKnee", "LAnkle", "LBigToe", "LSmallToe", "LHeel", "Neck", "Head",
                         "Nose", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow",
                         "LWrist"),
}
"""Marker sets :func:`model_keypoints` can name (the formats of the same names)."""


def _point(name: str) -> tuple[str, np.ndarray]:
    if name in MODEL_POINTS:
        body, loc = MODEL_POINTS[name]
        return body, np.array(loc)
    if name[0] == "L" and "R" + name[1:] in MODEL_POINTS:
        body, loc = MODEL_POINTS["R" + name[1:]]
        return body[:-1] + "l", np.array(loc) * (1.0, 1.0, -1.0)
    raise ValueError(f"no model point for keypoint {name!r}; known: {sorted(MODEL_POINTS)}")


def coordinate_table(mot_path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """``(columns, data (T, N))`` of a ``.mot`` / ``.sto`` (``time`` first, degrees as in
    the file)."""
    from ..io.opensim import read_mot

    _, cols, data = read_mot(mot_path)
    return cols, data


def model_keypoints(model_path: str | os.PathLike, mot_path: str | os.PathLike,
                    names: tuple[str, ...] | str = "opencap") -> tuple[np.ndarray, np.ndarray,
                                                                        list[str]]:
    """Drive an OpenSim model with a motion and read its keypoints (OpenSim's own FK).

    Args:
        model_path: The ``.osim`` (e.g. ``LaiUhlrich2022.osim``).
        mot_path: A ``.mot`` of its coordinates (``inDegrees=yes`` or no).
        names: Keypoint names or a key of :data:`MARKER_NAMES`; ``midHip`` is the mean of
            the hips.

    Returns:
        ``(time (T,), points (T, K, 3) in OpenSim's ground frame, metres, names)``.
    Raises:
        ValueError: a keypoint without a model point, a column that is not a coordinate.
    """
    import opensim as osim

    from ..io.opensim import read_mot

    kp = list(MARKER_NAMES[names] if isinstance(names, str) else names)
    header, cols, data = read_mot(mot_path)
    degrees = header.get("inDegrees", "no").lower() == "yes"
    osim.Logger.setLevelString("error")  # not one line per missing mesh file
    model = osim.Model(os.fspath(model_path))
    state = model.initSystem()
    cs = model.getCoordinateSet()
    coords: list[Any] = []
    for c in cols[1:]:
        if not cs.contains(c):
            raise ValueError(f"{mot_path}: column {c!r} is not a coordinate of {model_path}")
        coords.append(cs.get(c))
    rot = np.array([c.getMotionType() == 1 for c in coords])  # 1 = rotational
    vals = data[:, 1:].copy()
    if degrees:
        vals[:, rot] = np.deg2rad(vals[:, rot])
    points = {n: _point(n) for n in kp if n != "midHip"}
    bodies = model.getBodySet()
    out = np.zeros((len(data), len(kp), 3))
    for t in range(len(data)):
        for c, v in zip(coords, vals[t], strict=True):
            c.setValue(state, float(v), False)
        model.realizePosition(state)
        for k, n in enumerate(kp):
            if n == "midHip":
                continue
            body, loc = points[n]
            p = bodies.get(body).findStationLocationInGround(state, osim.Vec3(*loc))
            out[t, k] = p.to_numpy()
    if "midHip" in kp:
        out[:, kp.index("midHip")] = 0.5 * (out[:, kp.index("RHip")] + out[:, kp.index("LHip")])
    return data[:, 0].copy(), out, kp
