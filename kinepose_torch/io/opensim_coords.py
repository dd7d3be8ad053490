"""OpenSim coordinates of a skeleton: names, axes, signs and values of the ``.mot`` columns.

One list of :class:`Coordinate` drives both the ``.mot`` table (:mod:`.opensim`) and the
``.osim`` model (:mod:`.osim_model`), so their names and meanings cannot drift apart. The
sign/axis table of every named coordinate is in ``docs/biomechanics.md``.

Two conventions (``convention=``), both in OpenSim's ground frame (Y up, X forward, Z right):

* ``"opensim"`` (default): the modern full-body models (Rajagopal 2015, LaiUhlrich 2022 as
  used by OpenCap, Pose2Sim's models): **knee flexion positive** (``knee_angle_r`` 0 to 120
  deg in flexion).
* ``"gait2392"``: the legacy gait2392 / gait2354 models: the same, but ``knee_angle_*``
  **negative** in flexion (+ = extension).

What the columns are, for the built-in chains (joint names of ``kinepose19*``):

* **The root** is a 6-DOF joint (``ground_pelvis`` of the gait models): ``pelvis_tilt``,
  ``pelvis_list``, ``pelvis_rotation`` are body-fixed Z-X-Y angles of the pelvis in ground,
  then ``pelvis_tx``, ``_ty``, ``_tz`` its translation (metres).
* **Ball joints** (hips, shoulders, lumbar): the rotation of the child segment relative to
  its parent segment, both in anatomical axes (X anterior, Y superior, Z to the right; the
  left side mirrored so that + means the same anatomically), decomposed as the models do:
  body-fixed Z-X-Y, i.e. flexion (Z), then adduction (X), then internal rotation (Y):
  ``hip_flexion/adduction/rotation_*``, ``arm_flex/add/rot_*``,
  ``lumbar_extension/bending/rotation``. Our own joint Euler sequence does not matter: the
  rotation is re-expressed. The humerus' anatomical frame is the one in which the elbow
  flexes about Z (the chain's rest pose, elbow hinge about the anterior axis, reads
  ``arm_rot`` = 90 deg). ``lumbar_*`` is the thorax relative to the pelvis: the chain's two
  spine joints share one rotation, so each turns half of it: ``spine_low_*`` and
  ``spine_up_*`` are their coordinates, coupled 0.5:1 to ``lumbar_*``, which the ``.osim``
  gives to a massless reference body on the pelvis (``lumbar``) so that every coordinate
  stays a plain rotation (OpenSim converts only those from degrees).
* **Hinges** (knees, elbows, the foot chain's ankle and subtalar joints): the joint's own
  angle, signed: ``knee_angle_*`` (+ = flexion; gait2392: + = extension),
  ``elbow_flex_*`` (+ = flexion), ``ankle_angle_*`` (+ = dorsiflexion),
  ``subtalar_angle_*`` (+ = inversion).
* **Other DOFs** (clavicles, neck) keep our names: ``<joint>_<axis>`` in snake case (a joint
  with one DOF, ``<joint>_flexion``), sign as ours.
* **Shoulders**: ``arm_*`` is the humerus relative to the thorax, as in the models. The
  chain has a clavicle between them (the models do not), so the ``.osim`` gives ``arm_*``
  to a massless reference body on the thorax and the chain's shoulder joint its own
  coordinates ``shoulder_r_flexion/adduction/rotation`` (humerus relative to the clavicle).

A chain whose joint names are not the built-in ones gets native coordinates for every DOF:
a rotation about the joint's rest axis, value = our angle.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import torch

from ..core.motion import unwrap_euler
from ..core.rotations import rotmat_to_euler
from ..core.skeleton import Skeleton
from .placement import world_rotation

__all__ = ["Coordinate", "opensim_coordinates", "coordinate_values", "CONVENTIONS",
           "HINGE_NAMES", "BALL_JOINTS", "check_convention", "ball_rotations", "ROOT_AXES",
           "BALL_AXES", "anatomical_frames", "OWN_NAMES"]

CONVENTIONS = ("opensim", "gait2392")
"""``convention`` values (see the module doc)."""

HINGE_NAMES: dict[tuple[str, str], tuple[str, int]] = {
    ("KneeR", "y"): ("knee_angle_r", 1), ("KneeL", "y"): ("knee_angle_l", 1),
    ("ElbowR", "z"): ("elbow_flex_r", 1), ("ElbowL", "z"): ("elbow_flex_l", -1),
    ("AnkleR", "z"): ("ankle_angle_r", 1), ("AnkleL", "z"): ("ankle_angle_l", 1),
    ("SubtalarR", "z"): ("subtalar_angle_r", 1), ("SubtalarL", "z"): ("subtalar_angle_l", 1),
    ("MtpR", "z"): ("mtp_angle_r", 1), ("MtpL", "z"): ("mtp_angle_l", 1),
}
"""(joint, axis) -> (coordinate name, sign: column = sign * our angle), ``"opensim"``
convention; ``"gait2392"`` negates the knees."""

BALL_JOINTS: dict[str, tuple[tuple[str, str, str], str, float, str | None]] = {
    "HipR": (("hip_flexion_r", "hip_adduction_r", "hip_rotation_r"), "r", 1.0, None),
    "HipL": (("hip_flexion_l", "hip_adduction_l", "hip_rotation_l"), "l", 1.0, None),
    "ShoulderR": (("arm_flex_r", "arm_add_r", "arm_rot_r"), "r", 1.0, "SpineUp"),
    "ShoulderL": (("arm_flex_l", "arm_add_l", "arm_rot_l"), "l", 1.0, "SpineUp"),
    "SpineLow": (("lumbar_extension", "lumbar_bending", "lumbar_rotation"), "", 2.0, None),
}
"""Joint -> (names of its Z, X, Y coordinates, side, scale, reference joint): column = scale
* the body-fixed Z-X-Y angle of the segment's anatomical rotation relative to the reference
segment (``None``: the parent). ``scale`` 2 for the lower spine joint, which turns half of
the lumbar rotation; the shoulders are relative to the thorax (``SpineUp``), past the
clavicle. Where the coordinates are not the joint's own (scale 2, or a reference that is not
the parent) the ``.osim`` gives them to a massless reference body, and the joint gets its
own coordinates (:data:`OWN_NAMES`)."""

OWN_NAMES = ("flexion", "adduction", "rotation")
"""Suffixes of a joint's own Z-X-Y coordinates (``shoulder_r_flexion``...) where its ball
coordinates belong to a reference body."""

_ROOT_ROT = ("tilt", "list", "rotation")
ROOT_AXES = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
"""Axes (in OpenSim's ground frame) of the root's tilt, list and rotation: Z, X, Y."""
BALL_AXES = ROOT_AXES
"""Axes of a right-side (or central) ball joint's Z-X-Y coordinates in its anatomical frame;
a left joint turns about Z, -X, -Y (mirrored)."""
_MIRROR = torch.diag(torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64))
_DEP_NAMES = ("extension", "bending", "rotation")


@dataclass(frozen=True)
class Coordinate:
    """One OpenSim coordinate (and ``.mot`` column).

    Attributes:
        name: Coordinate / column name.
        joint: Joint index in the skeleton.
        kind: ``"root_rotation"``, ``"root_translation"``, ``"rotation"`` (a hinge or native
            DOF) or ``"ball"`` (a Z-X-Y anatomical angle of a ball joint).
        axis: For ``"rotation"``: the joint's local axis (0, 1, 2 = x, y, z); for
            ``"ball"``: 0, 1, 2 = its Z, X, Y angle; for the root: 0, 1, 2 in the order of the
            names (tilt/list/rotation, tx/ty/tz).
        sign: +1 or -1: ``"rotation"``: column value = ``sign`` * our angle (rotation about
            ``sign`` * axis); ``"ball"``: the axis' sign in the model (-1 for a left joint's
            X and Y).
        param: Index in ``params`` (-1 for the root's and ball coordinates).
        independent: For a dependent coordinate of a shared DOF, the name of the coordinate it
            is coupled to (``None`` otherwise).
        range: ``(lo, hi)`` in radians (metres for translations), already signed.
        coupling: Dependent value = ``coupling`` * independent value.
        scale: ``"ball"``: column = ``scale`` * the joint's angle (the model's transform
            axis turns ``1 / scale`` of the column).
        reference: ``"ball"``: the joint index of the segment the rotation is relative to
            (the parent, or e.g. the thorax for ``arm_*``); -1 otherwise.
        virtual: ``"ball"``: owned by a massless reference body in the ``.osim`` (the
            chain's joint follows through its own coordinates).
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
    scale: float = 1.0
    reference: int = -1
    virtual: bool = False


def _snake(name: str) -> str:
    s = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name)
    return re.sub(r"[^0-9a-zA-Z]+", "_", s).strip("_").lower()


def rotation_sequence(order: str) -> list[int]:
    """A joint's axes (0, 1, 2 = x, y, z) in OpenSim's body-fixed rotation sequence
    (``rotation1`` first): an extrinsic ``"xyz"`` is the body-fixed Z-Y-X sequence."""
    seq = order if order.isupper() else order[::-1]
    return ["xyz".index(ch) for ch in seq.lower()]


def check_convention(convention: str) -> str:
    if convention not in CONVENTIONS:
        raise ValueError(f"convention: expected one of {CONVENTIONS}, got {convention!r}")
    return convention


def _ball_groups(skeleton: Skeleton) -> dict[int, list[int]]:
    """Ball joint index -> the other joints of its shared-DOF group (same rest axes)."""
    names = skeleton.joint_names
    out: dict[int, list[int]] = {}
    rest = torch.as_tensor(skeleton.rest_rotations, dtype=torch.float64).cpu()
    for jname in BALL_JOINTS:
        if jname not in names:
            continue
        j = names.index(jname)
        params = [p for p, owners in enumerate(skeleton.param_owners) if owners[0][0] == j]
        if not params:
            continue
        others = sorted({jd for p in params for jd, _ in skeleton.param_owners[p][1:]})
        if any(not torch.allclose(rest[o], rest[j], atol=1e-9) for o in others):
            continue  # a group over differently oriented joints: keep native coordinates
        out[j] = others
    return out


def opensim_coordinates(skeleton: Skeleton, convention: str = "opensim") -> list[Coordinate]:
    """The coordinates of ``skeleton``'s OpenSim model in the model's order (joint by joint,
    the root first; see the module doc).

    Raises:
        ValueError: unknown ``convention``; two coordinates would get the same name.
    """
    check_convention(convention)
    root = _snake(skeleton.joint_names[0])
    big = 4.0 * math.pi
    out = [Coordinate(f"{root}_{n}", 0, "root_rotation", a, 1, -1, None, (-big, big))
           for a, n in enumerate(_ROOT_ROT)]
    out += [Coordinate(f"{root}_t{n}", 0, "root_translation", a, 1, -1, None, (-100.0, 100.0))
            for a, n in enumerate("xyz")]
    balls = _ball_groups(skeleton)
    in_ball = set(balls) | {o for v in balls.values() for o in v}
    for j, others in balls.items():
        jname = skeleton.joint_names[j]
        names, side, scale, ref_name = BALL_JOINTS[jname]
        parent = skeleton.parents[j]
        ref = skeleton.joint_names.index(ref_name) if ref_name in skeleton.joint_names \
            else parent
        virtual = scale != 1.0 or ref != parent
        for a, n in enumerate(names):
            sign = -1 if side == "l" and a > 0 else 1
            lim = math.pi * scale
            out.append(Coordinate(n, j, "ball", a, sign, -1, None, (-lim, lim), 1.0, scale,
                                  ref, virtual))
            if virtual and ref != parent:  # the joint's own rotation, from its parent
                own = f"{_snake(jname)}_{OWN_NAMES[a]}"
                out.append(Coordinate(own, j, "ball", a, sign, -1, None, (-math.pi, math.pi),
                                      1.0, 1.0, parent))
            driven = [j] + others if virtual and ref == parent else others
            for o in driven:
                dn = f"{_snake(skeleton.joint_names[o])}_{_DEP_NAMES[a]}"
                out.append(Coordinate(dn, o, "ball", a, sign, -1, n, (-math.pi, math.pi),
                                      1.0 / scale, 1.0, skeleton.parents[o]))
    per_owner: dict[str, int] = {}
    for p, n in enumerate(skeleton.param_names):
        if skeleton.param_owners[p][0][0] != 0:
            owner = n.rsplit(".", 1)[0]
            per_owner[owner] = per_owner.get(owner, 0) + 1
    lower, upper = skeleton.lower.tolist(), skeleton.upper.tolist()
    knee_sign = -1 if convention == "gait2392" else 1
    for p, owners in enumerate(skeleton.param_owners):
        j, a = owners[0]
        if j == 0 or j in in_ball:
            continue  # the root's own parameters are the free joint's rotation
        owner, axis = skeleton.param_names[p].rsplit(".", 1)
        jname = skeleton.joint_names[j]
        name, sign = HINGE_NAMES.get((jname, axis), (None, 1))
        if name is None:
            name = (f"{_snake(owner)}_flexion" if per_owner[owner] == 1
                    else f"{_snake(owner)}_{axis}")
        elif name.startswith("knee_angle"):
            sign *= knee_sign
        lo, hi = sorted((sign * lower[p], sign * upper[p]))
        out.append(Coordinate(name, j, "rotation", a, sign, p, None, (lo, hi)))
        for jd, ad in owners[1:]:
            hinge = HINGE_NAMES.get((skeleton.joint_names[jd], "xyz"[ad]))
            dn, ds = hinge if hinge else (f"{_snake(skeleton.joint_names[jd])}_{'xyz'[ad]}", 1)
            dlo, dhi = sorted((ds * lower[p], ds * upper[p]))
            out.append(Coordinate(dn, jd, "rotation", ad, ds, p, name, (dlo, dhi),
                                  float(ds * sign)))

    def model_order(c: Coordinate) -> tuple[int, int]:
        if c.kind in ("root_rotation", "root_translation"):
            return c.joint, (0 if c.kind == "root_rotation" else 3) + c.axis
        if c.kind == "ball":  # a virtual owner's coordinates before the joint's own
            return c.joint, c.axis + (0 if c.virtual else 3)
        return c.joint, rotation_sequence(skeleton.euler_orders[c.joint]).index(c.axis)

    out.sort(key=model_order)  # the model's order: joint by joint, as its transform axes
    all_names = [c.name for c in out]
    dup = sorted({n for n in all_names if all_names.count(n) > 1})
    if dup:
        raise ValueError(f"skeleton {skeleton.config.name!r}: duplicate OpenSim coordinate "
                         f"names {dup}")
    return out


def anatomical_frames(skeleton: Skeleton) -> torch.Tensor:
    """Each joint's anatomical frame at rest in OpenSim's ground axes, ``(J, 3, 3)`` float64.

    Identity (the rest pose's axes: X anterior, Y up, Z right), except a humerus whose child
    elbow is a hinge: turned about the vertical so that the elbow flexes about its Z axis
    (the anatomical neutral of the arm).
    """
    c = world_rotation("opensim")
    rest = torch.as_tensor(skeleton.rest_rotations, dtype=torch.float64).cpu()
    q = torch.eye(3, dtype=torch.float64).repeat(skeleton.num_joints, 1, 1)
    names = skeleton.joint_names
    for shoulder, elbow in (("ShoulderR", "ElbowR"), ("ShoulderL", "ElbowL")):
        if shoulder not in names or elbow not in names:
            continue
        e = names.index(elbow)
        axis = HINGE_NAMES[(elbow, "z")][1] * (c @ rest[e][:, 2])  # flexion axis, ground
        if shoulder.endswith("L"):
            axis = -(_MIRROR @ axis)
        phi = math.atan2(float(axis[0]), float(axis[2]))
        rot = torch.tensor([[math.cos(phi), 0.0, math.sin(phi)], [0.0, 1.0, 0.0],
                            [-math.sin(phi), 0.0, math.cos(phi)]], dtype=torch.float64)
        q[names.index(shoulder)] = _MIRROR @ rot @ _MIRROR if shoulder.endswith("L") else rot
    return q


def ball_rotations(skeleton: Skeleton, local_rotations: torch.Tensor, joint: int,
                   reference: int | None = None, side: str = "") -> torch.Tensor:
    """``(T, 3)`` body-fixed Z-X-Y angles of a joint's segment relative to a reference
    segment (default its parent) in anatomical axes (see the module doc), radians, unwrapped
    across frames; ``side="l"`` mirrors the rotation first."""
    c = world_rotation("opensim", local_rotations.dtype)
    rest = torch.as_tensor(skeleton.rest_rotations, dtype=local_rotations.dtype).cpu()
    q = anatomical_frames(skeleton).to(local_rotations.dtype)
    ref = skeleton.parents[joint] if reference is None else reference
    if ref == skeleton.parents[joint]:
        r = rest[joint] @ local_rotations[:, joint] @ rest[joint].T
    else:
        g, _ = skeleton.forward_kinematics(local_rotations)
        s_ref = g[:, ref] @ rest[ref].T
        r = s_ref.transpose(-1, -2) @ g[:, joint] @ rest[joint].T
    r = q[ref].T @ c @ r @ c.T @ q[joint]
    if side == "l":
        m = _MIRROR.to(r.dtype)
        r = m @ r @ m
    return unwrap_euler(rotmat_to_euler(r, "ZXY"), "ZXY")


def _side(skeleton: Skeleton, joint: int) -> str:
    name = skeleton.joint_names[joint]
    return BALL_JOINTS[name][1] if name in BALL_JOINTS else ""


def coordinate_values(skeleton: Skeleton, local_rotations: torch.Tensor, params: torch.Tensor,
                      root_positions: torch.Tensor, coords: list[Coordinate] | None = None,
                      metres_per_unit: float = 1.0) -> torch.Tensor:
    """Coordinate values per frame, ``(T, N)``: radians for rotations, metres for the root.

    Args:
        skeleton: The skeleton.
        local_rotations: ``(T, J, 3, 3)`` float64.
        params: ``(T, P)`` float64.
        root_positions: ``(T, 3)`` root translation in our frame, skeleton units.
        coords: From :func:`opensim_coordinates` (default: computed, ``"opensim"``).
        metres_per_unit: Skeleton units to metres.
    Returns:
        ``(T, N)`` in the order of ``coords``; root and ball angles unwrapped across frames.
    """
    coords = coords if coords is not None else opensim_coordinates(skeleton)
    c = world_rotation("opensim", local_rotations.dtype)
    rest0 = torch.as_tensor(skeleton.rest_rotations[0], dtype=local_rotations.dtype).cpu()
    r_o = c @ rest0 @ local_rotations[:, 0] @ rest0.T @ c.T
    root_rot = unwrap_euler(rotmat_to_euler(r_o, "ZXY"), "ZXY")
    root_tr = root_positions @ c.T * metres_per_unit
    balls: dict[tuple[int, int], torch.Tensor] = {}
    cols = []
    for co in coords:
        if co.kind == "root_rotation":
            cols.append(root_rot[:, co.axis])
        elif co.kind == "root_translation":
            cols.append(root_tr[:, co.axis])
        elif co.kind == "ball" and co.independent is not None:
            # the owner is an ancestor: its column comes first (the model's order)
            owner = next(i for i, d in enumerate(coords) if d.name == co.independent)
            cols.append(co.coupling * cols[owner])
        elif co.kind == "ball":
            key = (co.joint, co.reference)
            if key not in balls:
                balls[key] = ball_rotations(skeleton, local_rotations, co.joint, co.reference,
                                            _side(skeleton, co.joint))
            cols.append(co.scale * balls[key][:, co.axis])
        else:
            cols.append(co.sign * params[:, co.param])
    return torch.stack(cols, dim=-1)
