"""OpenSim coordinates of a skeleton: names, axes, signs and values of the ``.mot`` columns.

One list of :class:`Coordinate` drives both the ``.mot`` table (:mod:`.opensim`) and the
``.osim`` model (:mod:`.osim_model`), so their names and meanings cannot drift apart.

* **The root** is a 6-DOF joint (a free joint, as ``ground_pelvis`` of OpenSim's gait
  models): ``<root>_tilt``, ``<root>_list``, ``<root>_rotation`` are body-fixed Z-X-Y
  angles of the root's rotation in OpenSim's ground frame (Y up, X forward, Z right;
  :func:`~kinepose_torch.io.placement.world_rotation` ``"opensim"``), then ``<root>_tx``,
  ``_ty``, ``_tz`` its translation in that frame (metres) — exactly gait2392's / Rajagopal's
  pelvis coordinates for the built-in chain (``pelvis_*``).
* **Every DOF** (a parameter axis of a joint) is a rotation about that joint's rest axis.
  For the built-in ``kinepose19`` joints the names and signs are those of OpenSim's gait
  models (gait2392, Rajagopal 2015): ``hip_flexion_r`` (+ = flexion), ``hip_adduction_r``
  (+ = adduction), ``hip_rotation_r`` (+ = internal rotation), ``knee_angle_r`` (**+ =
  extension, flexion negative**, as in those models; our own angle is flexion positive, so
  the column is its negative), ``arm_flex_r``, ``arm_add_r``, ``arm_rot_r``, ``elbow_flex_r``
  (+ = flexion), ``_l`` alike (signs mirrored so that + means the same anatomically). The
  other DOFs keep our names: ``<joint>_<axis>`` in snake case (a group shared by several
  joints, ``spine_x``; a joint with one DOF, ``<joint>_flexion``), sign as ours.
* **Differences from the gait models** (documented, not hidden): each joint turns in *our*
  Euler sequence about *our* rest axes (the hip, e.g., adduction-rotation-flexion, not
  flexion-adduction-rotation), from our rest pose (arms hanging); so the values equal a gait
  model's only for motion in one plane at a time. Use this ``.mot`` with the ``.osim``
  written beside it; on gait2392 only the pelvis and the hip/knee columns of the same name
  are read (and approximately, for the reason above).
* **Shared DOFs** (``dof_group``): the first joint of the group owns the coordinate; each
  other joint gets a dependent coordinate ``<joint>_<axis>`` coupled to it 1:1 (a
  ``CoordinateCouplerConstraint`` in the model) and its own ``.mot`` column, as OpenSim's
  IK writes dependent coordinates.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import torch

from ..core.motion import unwrap_euler
from ..core.rotations import rotmat_to_euler
from ..core.skeleton import Skeleton
from .placement import world_rotation

__all__ = ["Coordinate", "opensim_coordinates", "coordinate_values", "GAIT_NAMES", "ROOT_AXES"]

GAIT_NAMES: dict[tuple[str, str], tuple[str, int]] = {
    ("HipR", "x"): ("hip_flexion_r", -1), ("HipR", "z"): ("hip_adduction_r", 1),
    ("HipR", "y"): ("hip_rotation_r", 1),
    ("HipL", "x"): ("hip_flexion_l", -1), ("HipL", "z"): ("hip_adduction_l", -1),
    ("HipL", "y"): ("hip_rotation_l", -1),
    ("KneeR", "y"): ("knee_angle_r", -1), ("KneeL", "y"): ("knee_angle_l", -1),
    ("ShoulderR", "x"): ("arm_flex_r", -1), ("ShoulderR", "z"): ("arm_add_r", 1),
    ("ShoulderR", "y"): ("arm_rot_r", 1),
    ("ShoulderL", "x"): ("arm_flex_l", -1), ("ShoulderL", "z"): ("arm_add_l", -1),
    ("ShoulderL", "y"): ("arm_rot_l", -1),
    ("ElbowR", "z"): ("elbow_flex_r", 1), ("ElbowL", "z"): ("elbow_flex_l", -1),
}
"""(joint, axis) -> (gait-model coordinate name, sign of the column relative to our angle)."""

_ROOT_ROT = ("tilt", "list", "rotation")
ROOT_AXES = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
"""Axes (in OpenSim's ground frame) of the root's tilt, list and rotation: Z, X, Y."""


@dataclass(frozen=True)
class Coordinate:
    """One OpenSim coordinate (and ``.mot`` column).

    Attributes:
        name: Coordinate / column name.
        joint: Joint index in the skeleton.
        kind: ``"root_rotation"``, ``"root_translation"`` or ``"rotation"``.
        axis: For ``"rotation"``: the joint's local axis (0, 1, 2 = x, y, z); for the root:
            0, 1, 2 in the order of the names (tilt/list/rotation, tx/ty/tz).
        sign: +1 or -1: column value = ``sign`` * our angle (rotation about ``sign`` * axis).
        param: Index in ``params`` (-1 for the root's coordinates).
        independent: For a dependent coordinate of a shared DOF, the name of the coordinate it
            is coupled to (``None`` otherwise).
        range: ``(lo, hi)`` in radians (metres for translations), already signed.
        coupling: Dependent value = ``coupling`` * independent value.
    """

    name: str
    joint: int
    kind: str
    axis: int
    sign: int
    param: int
    independent: str | None
    range: tuple[float, float]
    coupling: float = 1.0


def _snake(name: str) -> str:
    s = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name)
    return re.sub(r"[^0-9a-zA-Z]+", "_", s).strip("_").lower()


def rotation_sequence(order: str) -> list[int]:
    """A joint's axes (0, 1, 2 = x, y, z) in OpenSim's body-fixed rotation sequence
    (``rotation1`` first): an extrinsic ``"xyz"`` is the body-fixed Z-Y-X sequence."""
    seq = order if order.isupper() else order[::-1]
    return ["xyz".index(ch) for ch in seq.lower()]


def opensim_coordinates(skeleton: Skeleton) -> list[Coordinate]:
    """The coordinates of ``skeleton``'s OpenSim model in the model's order (joint by joint,
    the root first; see the module doc).

    Raises:
        ValueError: two coordinates would get the same name.
    """
    root = _snake(skeleton.joint_names[0])
    big = 4.0 * torch.pi
    out = [Coordinate(f"{root}_{n}", 0, "root_rotation", a, 1, -1, None, (-big, big))
           for a, n in enumerate(_ROOT_ROT)]
    out += [Coordinate(f"{root}_t{n}", 0, "root_translation", a, 1, -1, None, (-100.0, 100.0))
            for a, n in enumerate("xyz")]
    per_owner: dict[str, int] = {}
    for p, n in enumerate(skeleton.param_names):
        if skeleton.param_owners[p][0][0] != 0:
            owner = n.rsplit(".", 1)[0]
            per_owner[owner] = per_owner.get(owner, 0) + 1
    lower, upper = skeleton.lower.tolist(), skeleton.upper.tolist()
    for p, owners in enumerate(skeleton.param_owners):
        j, a = owners[0]
        if j == 0:
            continue  # the root's own parameters are the free joint's rotation
        owner, axis = skeleton.param_names[p].rsplit(".", 1)
        jname = skeleton.joint_names[j]
        name, sign = GAIT_NAMES.get((jname, axis), (None, 1))
        if name is None:
            name = (f"{_snake(owner)}_flexion" if per_owner[owner] == 1
                    else f"{_snake(owner)}_{axis}")
        lo, hi = sorted((sign * lower[p], sign * upper[p]))
        out.append(Coordinate(name, j, "rotation", a, sign, p, None, (lo, hi)))
        for jd, ad in owners[1:]:
            dn, ds = GAIT_NAMES.get((skeleton.joint_names[jd], "xyz"[ad]), (None, 1))
            dn = dn or f"{_snake(skeleton.joint_names[jd])}_{'xyz'[ad]}"
            dlo, dhi = sorted((ds * lower[p], ds * upper[p]))
            out.append(Coordinate(dn, jd, "rotation", ad, ds, p, name, (dlo, dhi),
                                  float(ds * sign)))
    def model_order(c: Coordinate) -> tuple[int, int]:
        if c.kind != "rotation":
            return c.joint, (0 if c.kind == "root_rotation" else 3) + c.axis
        return c.joint, rotation_sequence(skeleton.euler_orders[c.joint]).index(c.axis)

    out.sort(key=model_order)  # the model's order: joint by joint, as its transform axes
    names = [c.name for c in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"skeleton {skeleton.config.name!r}: duplicate OpenSim coordinate "
                         f"names {dup}")
    return out


def coordinate_values(skeleton: Skeleton, local_rotations: torch.Tensor, params: torch.Tensor,
                      root_positions: torch.Tensor, coords: list[Coordinate] | None = None,
                      metres_per_unit: float = 1.0) -> torch.Tensor:
    """Coordinate values per frame, ``(T, N)``: radians for rotations, metres for the root.

    Args:
        skeleton: The skeleton.
        local_rotations: ``(T, J, 3, 3)`` float64.
        params: ``(T, P)`` float64.
        root_positions: ``(T, 3)`` root translation in our frame, skeleton units.
        coords: From :func:`opensim_coordinates` (default: computed).
        metres_per_unit: Skeleton units to metres.
    Returns:
        ``(T, N)`` in the order of ``coords``; root angles unwrapped across frames.
    """
    coords = coords if coords is not None else opensim_coordinates(skeleton)
    c = world_rotation("opensim", local_rotations.dtype)
    rest0 = torch.as_tensor(skeleton.rest_rotations[0], dtype=local_rotations.dtype).cpu()
    r_o = c @ rest0 @ local_rotations[:, 0] @ rest0.T @ c.T
    root_rot = unwrap_euler(rotmat_to_euler(r_o, "ZXY"), "ZXY")
    root_tr = root_positions @ c.T * metres_per_unit
    cols = []
    for co in coords:
        if co.kind == "root_rotation":
            cols.append(root_rot[:, co.axis])
        elif co.kind == "root_translation":
            cols.append(root_tr[:, co.axis])
        else:
            cols.append(co.sign * params[:, co.param])
    return torch.stack(cols, dim=-1)
