"""URDF export and import of skeletons (through pytorch-kinematics' URDF parser).

Export (:func:`skeleton_to_urdf`): link ``<joint>`` is the frame ``G_j`` of each skeleton
joint. An Euler joint becomes three revolute joints ``<joint>_<axis>`` on dummy links
``<joint>__<axis>`` in the order its rotation composes (intrinsic ``"XYZ"``: x then y then z;
extrinsic ``"xyz"``: z, y, x), the first carrying the rest transform (offset ``o_j``,
rotation ``L_j``). DOF axes get their ROM as limits, the others a zero range at their fixed
value; every ``<limit>`` has ``effort`` and ``velocity`` (pytorch-kinematics needs them).
Joints sharing a DOF group mimic the group's first joint. The free root becomes a base link
``<root>_base`` and three continuous joints (intrinsic XYZ), or a fixed joint.

Import (:func:`skeleton_from_urdf`): the URDF's root link is the skeleton's root; chains of
consecutive revolute/continuous joints whose later joints sit at the same origin (zero
``origin``) on dummy links (one child each) with distinct cardinal axes merge into one Euler
joint (named after its last link); any other revolute joint becomes a 1-DOF joint (a
non-cardinal axis gets a rest frame whose x is that axis); fixed joints stay fixed. A
cardinal axis ``-e_k`` is a DOF about ``+e_k`` with angle ``-q``. Mimic relations are not
kept (each mimic joint is its own DOF). Prismatic and floating joints are rejected.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import torch

from ..core.config import SkeletonConfig, parse_skeleton_config
from ..core.rotations import rotmat_to_euler
from ..core.skeleton import Skeleton

__all__ = ["skeleton_to_urdf", "skeleton_from_urdf", "urdf_joint_values"]

_LETTERS = "xyz"


def _chain_axes(order: str) -> str:
    """Axis letters in the order the revolute joints apply them (first = nearest parent)."""
    return order.lower() if order.isupper() else order[::-1].lower()


def _f(v: float) -> str:
    v = float(v)
    return repr(0.0 if abs(v) < 1e-15 else v)  # shortest exact text; drop round-off dust


def _rpy(rot: np.ndarray) -> np.ndarray:
    return rotmat_to_euler(torch.as_tensor(rot, dtype=torch.float64), "xyz").numpy()


def skeleton_to_urdf(skeleton: Skeleton, name: str | None = None, root: str = "euler",
                     effort: float = 100.0, velocity: float = 10.0) -> str:
    """URDF text of a skeleton (layout in the module doc).

    Args:
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton`.
        name: Robot name (default: the skeleton's).
        root: ``"euler"`` (three continuous joints for the root's rotation) or ``"fixed"``.
        effort, velocity: Values of every ``<limit>``'s ``effort`` and ``velocity``.
    Returns:
        The URDF XML as a string (lengths in the skeleton's units, angles in radians).
    """
    if root not in ("euler", "fixed"):
        raise ValueError(f"root must be 'euler' or 'fixed', got {root!r}")
    names = skeleton.joint_names
    rest_local = skeleton.rest_local_rotations.detach().cpu().double().numpy()
    offsets = skeleton.rest_offsets.detach().cpu().double().numpy()
    fixed = skeleton.fixed_values.detach().cpu().double().numpy()
    rom = [jc.rom for jc in skeleton.config.joints]
    out = [f"<robot name={quoteattr(name or skeleton.config.name)}>"]

    def link(n: str) -> None:
        out.append(f"  <link name={quoteattr(n)}/>")

    def joint(n, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None, limit=None,
              mimic=None) -> None:
        out.append(f"  <joint name={quoteattr(n)} type={quoteattr(kind)}>")
        out.append(f"    <parent link={quoteattr(parent)}/>")
        out.append(f"    <child link={quoteattr(child)}/>")
        out.append(f"    <origin xyz=\"{' '.join(map(_f, xyz))}\" "
                   f"rpy=\"{' '.join(map(_f, rpy))}\"/>")
        if axis is not None:
            out.append(f"    <axis xyz=\"{' '.join(map(_f, axis))}\"/>")
        if limit is not None:
            out.append(f"    <limit lower=\"{_f(limit[0])}\" upper=\"{_f(limit[1])}\" "
                       f"effort=\"{_f(effort)}\" velocity=\"{_f(velocity)}\"/>")
        if mimic is not None:
            out.append(f"    <mimic joint={quoteattr(mimic)} multiplier=\"1\" offset=\"0\"/>")
        out.append("  </joint>")

    def chain(j: int, parent: str, letters: str, kind: str, mimic_of: str | None) -> None:
        prev = parent
        for k, a in enumerate(letters):
            child = names[j] if k == len(letters) - 1 else f"{names[j]}__{a}"
            link(child)
            ai = _LETTERS.index(a)
            if kind == "continuous":
                lim = None
            elif (r := rom[j][ai]) is not None and r[0] != r[1]:
                lim = r
            else:
                lim = (fixed[j, ai], fixed[j, ai])
            first = k == 0
            joint(f"{names[j]}_{a}", kind, prev, child,
                  xyz=offsets[j] if first else (0, 0, 0),
                  rpy=_rpy(rest_local[j]) if first else (0, 0, 0),
                  axis=np.eye(3)[ai], limit=lim,
                  mimic=None if mimic_of is None else f"{mimic_of}_{a}")
            prev = child

    base = f"{names[0]}_base"
    link(base)
    if root == "euler":
        chain(0, base, "xyz", "continuous", None)
    else:
        link(names[0])
        joint(f"{names[0]}_fixed", "fixed", base, names[0], xyz=offsets[0],
              rpy=_rpy(rest_local[0]))
    group_first: dict[str, str] = {}
    for j in range(1, len(names)):
        jc = skeleton.config.joints[j]
        parent = names[skeleton.parents[j]]
        if jc.type == "fixed":
            link(names[j])
            joint(f"{names[j]}_fixed", "fixed", parent, names[j], xyz=offsets[j],
                  rpy=_rpy(rest_local[j]))
            continue
        mimic = group_first.get(jc.dof_group) if jc.dof_group else None
        if jc.dof_group and mimic is None:
            group_first[jc.dof_group] = names[j]
        chain(j, parent, _chain_axes(jc.euler), "revolute", mimic)
    out.append("</robot>")
    return "\n".join(out) + "\n"


def urdf_joint_values(skeleton: Skeleton, angles: torch.Tensor) -> dict[str, torch.Tensor]:
    """Joint values of :func:`skeleton_to_urdf`'s URDF (``root="euler"``) for given angles.

    Args:
        skeleton: The skeleton.
        angles: ``(..., J, 3)`` per-joint angles (``Skeleton.params_to_angles``).
    Returns:
        URDF joint name -> ``(...)`` radians (the root's rotation as intrinsic XYZ angles).
    """
    local = skeleton.angles_to_local_rotations(angles)
    out = {}
    root = rotmat_to_euler(local[..., 0, :, :], "XYZ")
    for k, a in enumerate("xyz"):
        out[f"{skeleton.joint_names[0]}_{a}"] = root[..., k]
    for j in range(1, skeleton.num_joints):
        if skeleton.joint_types[j] == "fixed":
            continue
        for a in _chain_axes(skeleton.euler_orders[j]):
            out[f"{skeleton.joint_names[j]}_{a}"] = angles[..., j, _LETTERS.index(a)]
    return out


def _origin(o) -> np.ndarray:
    t = np.eye(4)
    if o is None:
        return t
    r, p, y = (float(v) for v in (o.rpy or (0, 0, 0)))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    t[:3, :3] = rz @ ry @ rx
    t[:3, 3] = [float(v) for v in (o.xyz or (0, 0, 0))]
    return t


def _cardinal(axis: np.ndarray) -> tuple[str, float] | None:
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) < 1e-9 and np.abs(np.delete(axis, k)).max() < 1e-9:
        return _LETTERS[k], float(np.sign(axis[k]))
    return None


def _frame_with_x(axis: np.ndarray) -> np.ndarray:
    """Rotation whose first column is ``axis`` (unit)."""
    x = axis / np.linalg.norm(axis)
    helper = np.eye(3)[int(np.argmin(np.abs(x)))]
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def skeleton_from_urdf(urdf: str | os.PathLike, name: str | None = None, units: str = "m"
                       ) -> SkeletonConfig:
    """A skeleton config from a URDF string or file (rules in the module doc).

    Requires ``pytorch-kinematics`` (extra ``kinematics``).

    Args:
        urdf: URDF XML text, or a path to a ``.urdf`` file.
        name: Skeleton name (default: the robot's).
        units: Length units of the URDF (URDF says metres).
    Raises:
        ValueError: unparsable URDF, or a joint type that the skeleton cannot express.
    """
    try:
        from pytorch_kinematics.urdf_parser_py.urdf import URDF
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("skeleton_from_urdf needs pytorch-kinematics: pip install "
                          "'kinepose_torch[kinematics]'") from e
    text = str(urdf)
    if isinstance(urdf, os.PathLike) or (not text.lstrip().startswith("<")
                                         and Path(text).is_file()):
        text = Path(urdf).read_text(encoding="utf-8")
    try:
        robot = URDF.from_xml_string(text)
    except Exception as e:  # the parser raises assorted types
        raise ValueError(f"URDF could not be parsed: {e}") from e
    kids: dict[str, list] = {}
    for jt in robot.joints:
        kids.setdefault(jt.parent, []).append(jt)
    childs = {jt.child for jt in robot.joints}
    roots = [ln.name for ln in robot.links if ln.name not in childs]
    if len(roots) != 1:
        raise ValueError(f"URDF must have exactly one root link, found {roots}")
    joints = [{"name": roots[0], "parent": None, "position": [0.0, 0.0, 0.0], "type": "root"}]
    owner = {roots[0]: roots[0]}
    glob = {roots[0]: np.eye(4)}
    stack = [roots[0]]
    while stack:
        lk = stack.pop()
        pushed = []
        for jt in kids.get(lk, []):
            if jt.type not in ("fixed", "revolute", "continuous"):
                raise ValueError(f"URDF joint {jt.name!r}: type {jt.type!r} is not supported "
                                 "(fixed, revolute, continuous only)")
            t = glob[lk] @ _origin(jt.origin)
            group = [jt]
            if jt.type != "fixed":
                while len(group) < 3:
                    nxt = kids.get(group[-1].child, [])
                    if len(nxt) != 1 or nxt[0].type not in ("revolute", "continuous"):
                        break
                    if not np.allclose(_origin(nxt[0].origin), np.eye(4), atol=1e-12):
                        break
                    cards = [_cardinal(np.asarray(g.axis or (1, 0, 0), float))
                             for g in group + nxt]
                    seen = {c[0] for c in cards if c is not None}
                    if len(seen) != len(cards):  # an axis not cardinal, or one repeated
                        break
                    group.append(nxt[0])
            last = group[-1].child
            for g in group:
                glob[g.child] = t
            d = {"name": last, "parent": owner[lk], "position": [float(v) for v in t[:3, 3]]}
            rot = t[:3, :3]
            if jt.type == "fixed":
                d["type"] = "fixed"
            else:
                d["type"] = "euler"
                letters, rom = "", {}
                for g in group:
                    ax = np.asarray(g.axis or (1, 0, 0), float)
                    card = _cardinal(ax)
                    if card is None:  # single joint with a skew axis: x along it
                        rot = rot @ _frame_with_x(ax)
                        card = ("x", 1.0)
                    a, sgn = card
                    if g.type == "continuous" or g.limit is None:
                        lo, hi = -math.pi, math.pi
                    else:
                        lo, hi = float(g.limit.lower or 0.0), float(g.limit.upper or 0.0)
                    rom[a] = [lo, hi] if sgn > 0 else [-hi, -lo]
                    letters += a.upper()
                d["euler"] = letters + "".join(c for c in "XYZ" if c not in letters)
                d["rom"] = rom
            d["axes"] = rot.T.tolist()
            joints.append(d)
            for g in group:
                owner[g.child] = last
            pushed.append(last)
        stack.extend(reversed(pushed))
    data = {"name": name or robot.name or "urdf", "units": units, "joints": joints}
    return parse_skeleton_config(data, source="<urdf>")
