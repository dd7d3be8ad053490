"""The (subject-scaled) chain as an OpenSim model (``.osim``, OpenSim 4 XML), written as text.

:func:`write_osim` needs no OpenSim install; the model loads in OpenSim 4.x (tested with the
``opensim`` 4.6 Python package, whose own FK of our ``.mot`` reproduces our joint positions).

* **Frames.** Ground is OpenSim's (Y up, X forward, Z right). One body per chain joint, named
  after it, its origin at that joint and its axes the joint's rest axes (our global frame
  turned into OpenSim's): body-fixed coordinates of a body are the joint's rest-frame
  coordinates.
* **Joints.** The root: a 6-DOF ``CustomJoint`` (a free joint, ``ground_<root>``) with
  body-fixed Z-X-Y rotations ``<root>_tilt/list/rotation`` and translations ``<root>_tx/ty/tz``
  in the ground frame (gait2392's pelvis). Every other joint: a ``CustomJoint``
  ``<parent>_<child>`` whose parent frame sits on the parent body at the rest offset with the
  rest orientation, turning in the joint's Euler sequence about its rest axes (axes signed
  as the coordinates, :mod:`.opensim_coords`); an axis that is not a DOF is a constant (its
  fixed value); a ``fixed`` joint is a ``WeldJoint``. Coordinate ranges are the ROMs
  (clamped), names the ``.mot`` columns. A ball joint of :mod:`.opensim_coords` (hips,
  shoulders, lumbar) turns instead in body-fixed Z-X-Y about its anatomical axes (parent
  and child frames oriented as the anatomical frames at rest), as the gait models'
  ``hip_r`` / ``acromial_r`` / ``back`` joints; its ranges are not clamped.
* **Shared DOFs** become ``CoordinateCouplerConstraint``\\ s.
* **Mass.** The model is kinematic: every body has a nominal 1 kg and 0.01 kg m^2 (OpenSim
  needs mass to build it); do not use it for dynamics.
* **Markers** (optional): one per keypoint target, at the joint centre of its body, for
  OpenSim's ``InverseKinematicsTool`` on the same keypoints (``experiments/opensim_compare.py``).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import torch

from ..core.skeleton import Skeleton
from ..core.units import unit_scale
from .atomic import atomic_write, check_writable
from .opensim_coords import (
    BALL_AXES,
    ROOT_AXES,
    Coordinate,
    anatomical_frames,
    opensim_coordinates,
    rotation_sequence,
)
from .placement import world_rotation

__all__ = ["write_osim", "osim_joint_names"]

_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _vec(x) -> str:
    return " ".join(f"{float(v):.10g}" for v in x)


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    el = ET.SubElement(parent, tag, attrib)
    if text is not None:
        el.text = text
    return el


def osim_joint_names(skeleton: Skeleton) -> list[str]:
    """OpenSim joint name per chain joint: ``ground_<root>``, then ``<parent>_<child>``."""
    names = skeleton.joint_names
    return [f"ground_{names[0]}" if p < 0 else f"{names[p]}_{names[j]}"
            for j, p in enumerate(skeleton.parents)]


def _axis_element(st: ET.Element, slot: str, axis, coord: str | None, scale: float = 1.0,
                  value: float = 0.0) -> None:
    ta = _sub(st, "TransformAxis", name=slot)
    _sub(ta, "coordinates", coord or "")
    _sub(ta, "axis", _vec(axis))
    if coord is not None:
        f = _sub(ta, "LinearFunction", name="function")
        _sub(f, "coefficients", f"{scale:.10g} 0")
    else:
        f = _sub(ta, "Constant", name="function")
        _sub(f, "value", f"{value:.10g}")


def _coordinate(coords_el: ET.Element, c: Coordinate, clamped: bool) -> None:
    el = _sub(coords_el, "Coordinate", name=c.name)
    _sub(el, "default_value", "0")
    _sub(el, "default_speed_value", "0")
    _sub(el, "range", _vec(c.range))
    _sub(el, "clamped", "true" if clamped else "false")
    _sub(el, "locked", "false")


def _offset_frame(frames: ET.Element, name: str, parent: str, translation, orientation) -> None:
    fr = _sub(frames, "PhysicalOffsetFrame", name=name)
    _sub(fr, "socket_parent", parent)
    _sub(fr, "translation", _vec(translation))
    _sub(fr, "orientation", _vec(orientation))


def _xyz_body_fixed(rot: torch.Tensor) -> list[float]:
    """OpenSim's ``orientation`` (body-fixed X-Y-Z angles, radians) of a rotation matrix,
    exact also at gimbal lock (the middle angle at +-90 deg, e.g. a frame turned by 90 deg
    about two axes: there the first and last angles are one, taken as the first)."""
    r = rot.to(torch.float64)
    sb = float(r[0, 2].clamp(-1.0, 1.0))
    b = math.atan2(sb, math.hypot(float(r[0, 0]), float(r[0, 1])))
    if abs(sb) < 1.0 - 1e-9:
        return [math.atan2(-float(r[1, 2]), float(r[2, 2])), b,
                math.atan2(-float(r[0, 1]), float(r[0, 0]))]
    return [math.atan2(float(r[2, 1]), float(r[1, 1])), b, 0.0]


def _virtual_joint(jointset: ET.Element, bodyset: ET.Element, coords: list[Coordinate],
                   parent_body: str, orientation: torch.Tensor, offset) -> None:
    """A massless reference body on ``parent_body`` turned by ``coords`` (Z-X-Y, each a
    plain rotation): the owner of coordinates that the chain's joints follow in part."""
    name = "_".join(coords[0].name.split("_")[:1] + coords[0].name.split("_")[2:])
    body = _sub(bodyset, "Body", name=name)
    _sub(body, "mass", "0")
    _sub(body, "mass_center", "0 0 0")
    _sub(body, "inertia", "0 0 0 0 0 0")
    jt = _sub(jointset, "CustomJoint", name=f"{parent_body}_{name}")
    _sub(jt, "socket_parent_frame", f"{name}_in_{parent_body}")
    _sub(jt, "socket_child_frame", f"{name}_offset")
    ce = _sub(jt, "coordinates")
    for c in coords:
        _coordinate(ce, c, clamped=False)
    frames = _sub(jt, "frames")
    _offset_frame(frames, f"{name}_in_{parent_body}", f"/bodyset/{parent_body}", offset,
                  _xyz_body_fixed(orientation))
    _offset_frame(frames, f"{name}_offset", f"/bodyset/{name}", (0, 0, 0), (0, 0, 0))
    st = _sub(jt, "SpatialTransform")
    for c in sorted(coords, key=lambda c: c.axis):
        _axis_element(st, f"rotation{c.axis + 1}", [c.sign * v for v in BALL_AXES[c.axis]],
                      c.name)
    for k in range(3):
        _axis_element(st, f"translation{k + 1}", _AXES[k], None)


def write_osim(path: str | os.PathLike, skeleton: Skeleton, *,
               markers: dict[str, str] | None = None, name: str | None = None,
               convention: str = "opensim", overwrite: bool = False) -> None:
    """Write ``skeleton`` as an OpenSim model (layout in the module doc), atomically.

    Args:
        path: Output ``.osim``.
        skeleton: The :class:`~kinepose_torch.core.skeleton.Skeleton` (its rest pose and link
            lengths: pass the subject-scaled one).
        markers: optional marker name -> joint name; a marker at each such joint's centre.
        name: Model name (default: the skeleton's).
        convention: ``"opensim"`` or ``"gait2392"`` (:mod:`.opensim_coords`), as the
            ``.mot``'s.
        overwrite: Replace an existing file.
    Raises:
        ValueError: an unknown joint in ``markers``; FileExistsError: ``path`` exists and
            ``overwrite`` is False.
    """
    check_writable(path, overwrite)
    markers = dict(markers or {})
    unknown = sorted(j for j in markers.values() if j not in skeleton.joint_names)
    if unknown:
        raise ValueError(f"markers: unknown joint(s) {unknown}; joints: {skeleton.joint_names}")
    units = skeleton.config.units
    m_per = 1.0 if units in ("unknown", "normalized") else unit_scale(units, "m")
    coords = opensim_coordinates(skeleton, convention)
    by_joint: dict[int, list[Coordinate]] = {}
    for c in coords:
        by_joint.setdefault(c.joint, []).append(c)
    f64 = torch.float64
    rest = torch.as_tensor(skeleton.rest_rotations, dtype=f64).cpu()
    local_rest = torch.as_tensor(skeleton.rest_local_rotations, dtype=f64).cpu()
    offsets = torch.as_tensor(skeleton.rest_offsets, dtype=f64).cpu() * m_per
    fixed = torch.as_tensor(skeleton.fixed_values, dtype=f64).cpu()
    c_os = world_rotation("opensim")
    anat = anatomical_frames(skeleton)
    rest_pos = skeleton.forward_kinematics(torch.eye(3, dtype=f64).repeat(
        skeleton.num_joints, 1, 1).to(skeleton.lower.device, skeleton.lower.dtype)
    )[1].to(f64).cpu()
    bodies = skeleton.joint_names
    jnames = osim_joint_names(skeleton)

    doc = ET.Element("OpenSimDocument", Version="40000")
    model = _sub(doc, "Model", name=name or skeleton.config.name)
    _sub(model, "credits", "kinepose_torch: the fitted chain as a kinematic OpenSim model")
    _sub(model, "length_units", "meters")
    _sub(model, "force_units", "N")
    _sub(model, "gravity", "0 -9.80665 0")
    _sub(model, "Ground", name="ground")
    bodyset = _sub(_sub(model, "BodySet", name="bodyset"), "objects")
    for b in bodies:
        body = _sub(bodyset, "Body", name=b)
        geom = _sub(body, "attached_geometry")
        sph = _sub(geom, "Sphere", name=f"{b}_geom")
        _sub(sph, "socket_frame", "..")
        _sub(sph, "radius", "0.025")
        _sub(body, "mass", "1")
        _sub(body, "mass_center", "0 0 0")
        _sub(body, "inertia", "0.01 0.01 0.01 0 0 0")
    jointset = _sub(_sub(model, "JointSet", name="jointset"), "objects")
    for j, par in enumerate(skeleton.parents):
        own = by_joint.get(j, [])
        if par < 0:
            jt = _sub(jointset, "CustomJoint", name=jnames[j])
            _sub(jt, "socket_parent_frame", "ground_offset")
            _sub(jt, "socket_child_frame", f"{bodies[j]}_offset")
            ce = _sub(jt, "coordinates")
            for c in own:
                _coordinate(ce, c, clamped=False)
            frames = _sub(jt, "frames")
            _offset_frame(frames, "ground_offset", "/ground", (0, 0, 0), (0, 0, 0))
            # child frame on the root body: ground-aligned at rest (orientation Rrest^T C^T)
            _offset_frame(frames, f"{bodies[j]}_offset", f"/bodyset/{bodies[j]}", (0, 0, 0),
                          _xyz_body_fixed(rest[0].T @ c_os.T))
            st = _sub(jt, "SpatialTransform")
            rot = [c for c in own if c.kind == "root_rotation"]
            tr = [c for c in own if c.kind == "root_translation"]
            for k, c in enumerate(rot):
                _axis_element(st, f"rotation{k + 1}", ROOT_AXES[k], c.name)
            for k, c in enumerate(tr):
                _axis_element(st, f"translation{k + 1}", _AXES[k], c.name)
            continue
        virtual = [c for c in own if c.kind == "ball" and c.virtual]
        if virtual:
            ref = virtual[0].reference
            at = rest[ref].T @ (rest_pos[j] - rest_pos[ref]) * m_per  # in the reference body
            _virtual_joint(jointset, bodyset, virtual, bodies[ref],
                           rest[ref].T @ c_os.T @ anat[ref], at.tolist())
        pname = f"{bodies[j]}_in_{bodies[par]}"
        kind = "WeldJoint" if skeleton.joint_types[j] == "fixed" else "CustomJoint"
        jt = _sub(jointset, kind, name=jnames[j])
        _sub(jt, "socket_parent_frame", pname)
        _sub(jt, "socket_child_frame", f"{bodies[j]}_offset")
        if kind == "CustomJoint":
            ce = _sub(jt, "coordinates")
            for c in (c for c in own if c not in virtual):
                _coordinate(ce, c, clamped=c.kind != "ball")
        frames = _sub(jt, "frames")
        ball = [c for c in own if c.kind == "ball" and not c.virtual]
        if ball:  # parent and child frames: the anatomical frames at rest
            _offset_frame(frames, pname, f"/bodyset/{bodies[par]}", offsets[j].tolist(),
                          _xyz_body_fixed(rest[par].T @ c_os.T @ anat[par]))
            _offset_frame(frames, f"{bodies[j]}_offset", f"/bodyset/{bodies[j]}", (0, 0, 0),
                          _xyz_body_fixed(rest[j].T @ c_os.T @ anat[j]))
            st = _sub(jt, "SpatialTransform")
            for c in sorted(ball, key=lambda c: c.axis):
                axis = [c.sign * v for v in BALL_AXES[c.axis]]
                _axis_element(st, f"rotation{c.axis + 1}", axis, c.name, scale=1.0 / c.scale)
            for k in range(3):
                _axis_element(st, f"translation{k + 1}", _AXES[k], None)
            continue
        _offset_frame(frames, pname, f"/bodyset/{bodies[par]}", offsets[j].tolist(),
                      _xyz_body_fixed(local_rest[j]))
        _offset_frame(frames, f"{bodies[j]}_offset", f"/bodyset/{bodies[j]}", (0, 0, 0),
                      (0, 0, 0))
        if kind == "WeldJoint":
            continue
        st = _sub(jt, "SpatialTransform")
        axis_coord = {c.axis: c for c in own}
        for k, a in enumerate(rotation_sequence(skeleton.euler_orders[j])):
            dof = axis_coord.get(a)
            if dof is None:
                _axis_element(st, f"rotation{k + 1}", _AXES[a], None, value=float(fixed[j, a]))
            else:
                axis = [dof.sign * v for v in _AXES[a]]
                _axis_element(st, f"rotation{k + 1}", axis, dof.name)
        for k in range(3):
            _axis_element(st, f"translation{k + 1}", _AXES[k], None)
    dependent = [c for c in coords if c.independent is not None]
    if dependent:
        cset = _sub(_sub(model, "ConstraintSet", name="constraintset"), "objects")
        for c in dependent:
            cc = _sub(cset, "CoordinateCouplerConstraint", name=f"{c.name}_coupler")
            _sub(cc, "isEnforced", "true")
            fn = _sub(cc, "coupled_coordinates_function")
            lf = _sub(fn, "LinearFunction", name="function")
            _sub(lf, "coefficients", f"{c.coupling:.10g} 0")
            _sub(cc, "independent_coordinate_names", c.independent)
            _sub(cc, "dependent_coordinate_name", c.name)
    if markers:
        mset = _sub(_sub(model, "MarkerSet", name="markerset"), "objects")
        for mk, jn in markers.items():
            el = _sub(mset, "Marker", name=mk)
            _sub(el, "socket_parent_frame", f"/bodyset/{jn}")
            _sub(el, "location", "0 0 0")
            _sub(el, "fixed", "false")
    ET.indent(doc, space="  ")
    text = '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(doc, encoding="unicode")
    with atomic_write(Path(path), "w", overwrite=overwrite) as fh:
        fh.write(text + "\n")
