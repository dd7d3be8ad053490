"""BVH (Biovision hierarchy): the reader; :func:`write_bvh` (:mod:`.bvh_write`) is
re-exported here, :func:`~.bvh_skeleton.skeleton_from_bvh` (a skeleton from a BVH hierarchy,
which reads files with this module) lives in :mod:`.bvh_skeleton`.

BVH conventions used throughout: every joint's rest frame is the file's world frame; a joint's
``OFFSET`` is its position relative to its parent in the parent's frame; rotation channels
are *intrinsic* in file order (``Zrotation Xrotation Yrotation`` = ``Rz @ Rx @ Ry``, scipy
``"ZXY"``), in degrees; position channels *are* the joint's translation in the parent's
frame, replacing its ``OFFSET`` component by component (as Blender's importer and
MotionBuilder read them; an axis without a position channel keeps its ``OFFSET`` value). FK:
``G_j = G_parent @ R_j``, ``p_j = p_parent + G_parent @ t_j`` with ``t_j`` the joint's
translation (``OFFSET`` overridden by its position channels), the root's
``p_root = t_root``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..core.fk import forward_kinematics, tree_levels
from ..core.rotations import rotmat_to_rotvec
from ..core.units import unit_scale
from .bvh_write import write_bvh

__all__ = ["BvhMotion", "read_bvh", "write_bvh", "unit_scale"]

_CHANNELS = {c.lower(): c for c in ("Xposition", "Yposition", "Zposition",
                                    "Xrotation", "Yrotation", "Zrotation")}
def _axis_rot(angle: np.ndarray, axis: str) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    rows = {"X": (o, z, z, z, c, -s, z, s, c), "Y": (c, z, s, z, o, z, -s, z, c),
            "Z": (c, -s, z, s, c, z, z, z, o)}[axis]
    return np.stack(rows, axis=-1).reshape(angle.shape + (3, 3))


@dataclass
class BvhMotion:
    """A parsed BVH file. End sites are included as joints without channels.

    Attributes:
        joint_names: ``J`` names (end sites: ``"<parent>_End"``), depth-first file order.
        parents: Parent index per joint (-1 for the root).
        offsets: ``(J, 3)`` OFFSETs, file units.
        channels: Channel names per joint, file order (empty for end sites).
        frame_time: Seconds per frame.
        motion: ``(T, C)`` channel values in file order (degrees, file units).
        end_site: Per joint, True for an End Site.
        source: File name (for messages).
    """

    joint_names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    frame_time: float
    motion: np.ndarray
    end_site: list[bool]
    source: str = "<bvh>"
    channel_start: list[int] = field(init=False)

    def __post_init__(self) -> None:
        starts, c = [], 0
        for ch in self.channels:
            starts.append(c)
            c += len(ch)
        self.channel_start = starts
        if self.motion.ndim != 2 or self.motion.shape[1] != c:
            raise ValueError(f"{self.source}: motion must be (T, {c}), got {self.motion.shape}")

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.motion.shape[0])

    @property
    def num_joints(self) -> int:
        """Number of joints J (end sites included)."""
        return len(self.joint_names)

    @property
    def fps(self) -> float:
        """Frames per second."""
        return 1.0 / self.frame_time

    @property
    def rotation_orders(self) -> list[str]:
        """Per joint, the rotation channel letters in file order (``"ZXY"``; ``""`` if none)."""
        return ["".join(c[0] for c in ch if c.endswith("rotation")) for ch in self.channels]

    def select_frames(self, frames: slice | np.ndarray | list[int]) -> BvhMotion:
        """The same hierarchy with ``motion[frames]`` (e.g. ``slice(0, 100)``)."""
        return BvhMotion(self.joint_names, self.parents, self.offsets, self.channels,
                         self.frame_time, self.motion[frames], self.end_site, self.source)

    def _columns(self, j: int, kind: str) -> list[tuple[str, int]]:
        return [(c[0], self.channel_start[j] + k) for k, c in enumerate(self.channels[j])
                if c.endswith(kind)]

    def translations(self) -> np.ndarray:
        """``(T, J, 3)`` joint translations in the parent's frame, file units: the OFFSETs with
        each position channel's value in place of its axis' OFFSET component."""
        out = np.broadcast_to(self.offsets, (self.num_frames,) + self.offsets.shape).copy()
        for j in range(self.num_joints):
            for axis, col in self._columns(j, "position"):
                out[:, j, "XYZ".index(axis)] = self.motion[:, col]
        return out

    def local_rotations(self) -> np.ndarray:
        """``(T, J, 3, 3)`` joint rotations relative to the parent (intrinsic, file order)."""
        out = np.broadcast_to(np.eye(3), (self.num_frames, self.num_joints, 3, 3)).copy()
        for j in range(self.num_joints):
            for axis, col in self._columns(j, "rotation"):
                out[:, j] = out[:, j] @ _axis_rot(np.deg2rad(self.motion[:, col]), axis)
        return out

    def _fk(self) -> tuple[np.ndarray, np.ndarray]:
        """The shared batched FK (:func:`~kinepose_torch.core.fk.forward_kinematics`), float64:
        no rest rotations, per-frame translations."""
        order, slices, parent_pos = tree_levels(self.parents)
        idx = torch.tensor(order)
        g, p = forward_kinematics(
            torch.as_tensor(self.local_rotations()), torch.eye(3, dtype=torch.float64).expand(
                self.num_joints, 3, 3), torch.as_tensor(self.translations()), idx,
            torch.argsort(idx), slices, torch.tensor(parent_pos))
        return g.numpy(), p.numpy()

    def global_rotations(self) -> np.ndarray:
        """``(T, J, 3, 3)`` joint frames in the file's world frame."""
        return self._fk()[0]

    def joint_positions(self) -> np.ndarray:
        """``(T, J, 3)`` joint (and end-site) positions, file units."""
        return self._fk()[1]

    def joint_angles(self) -> np.ndarray:
        """``(T, J, 3)`` radians in the layout of :func:`skeleton_from_bvh` skeletons' angles:
        the root's rotation vector, then each joint's channel angles stored x, y, z."""
        out = np.zeros((self.num_frames, self.num_joints, 3))
        for j in range(1, self.num_joints):
            for axis, col in self._columns(j, "rotation"):
                out[:, j, "XYZ".index(axis)] = np.deg2rad(self.motion[:, col])
        root = torch.as_tensor(self.local_rotations()[:, 0])
        out[:, 0] = rotmat_to_rotvec(root).numpy()
        return out


class _Tokens:
    def __init__(self, lines: list[str], source: str):
        self.items = [(tok, i + 1) for i, ln in enumerate(lines) for tok in ln.split()]
        self.pos, self.source = 0, source

    def error(self, msg: str, line: int | None = None) -> ValueError:
        if line is None:
            line = self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 1
        return ValueError(f"{self.source}, line {line}: {msg}")

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.error(f"unexpected end of HIERARCHY, expected {what}")
        self.pos += 1
        return self.items[self.pos - 1]

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok.lower() != word.lower():
            raise self.error(f"expected {word!r}, got {tok!r}", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            v = float(tok)
        except ValueError:
            raise self.error(f"expected a number for {what}, got {tok!r}", line) from None
        if not math.isfinite(v):
            raise self.error(f"{what} is not finite ({tok})", line)
        return v

    def rest_of_line(self, line: int) -> list[str]:
        out = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line \
                and self.items[self.pos][0] != "{":
            out.append(self.items[self.pos][0])
            self.pos += 1
        return out


def _parse_hierarchy(tk: _Tokens):
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    ends: list[bool] = []

    def block(name: str, parent: int, is_end: bool) -> None:
        idx = len(names)
        names.append(name)
        parents.append(parent)
        ends.append(is_end)
        tk.expect("{")
        tk.expect("OFFSET")
        offsets.append([tk.number(f"OFFSET of {name!r}") for _ in range(3)])
        chans: list[str] = []
        tok, line = tk.next("CHANNELS, JOINT, End Site or '}'")
        if tok.upper() == "CHANNELS" and not is_end:
            n = tk.number(f"CHANNELS count of {name!r}")
            if n != int(n) or not 0 <= n <= 6:
                raise tk.error(f"CHANNELS count must be 0..6, got {n:g}", line)
            for _ in range(int(n)):
                c, cl = tk.next("a channel name")
                if c.lower() not in _CHANNELS:
                    raise tk.error(f"unknown channel {c!r} (joint {name!r})", cl)
                if _CHANNELS[c.lower()] in chans:
                    raise tk.error(f"channel {c!r} repeated (joint {name!r})", cl)
                chans.append(_CHANNELS[c.lower()])
            tok, line = tk.next("JOINT, End Site or '}'")
        channels.append(tuple(chans))
        while tok != "}":
            if is_end:
                raise tk.error(f"expected '}}' closing an End Site, got {tok!r}", line)
            if tok.upper() == "JOINT":
                words = tk.rest_of_line(line)
                if not words:
                    raise tk.error("JOINT without a name", line)
                block(" ".join(words), idx, False)
            elif tok.lower() == "end":
                tk.expect("Site")
                base = f"{name}_End"
                nm, k = base, 1
                while nm in names:
                    k += 1
                    nm = f"{base}{k}"
                block(nm, idx, True)
            else:
                raise tk.error(f"expected JOINT, End Site or '}}', got {tok!r}", line)
            tok, line = tk.next("JOINT, End Site or '}'")

    tk.expect("HIERARCHY")
    tok, line = tk.next("ROOT")
    if tok.upper() != "ROOT":
        raise tk.error(f"expected ROOT, got {tok!r}", line)
    words = tk.rest_of_line(line)
    if not words:
        raise tk.error("ROOT without a name", line)
    block(" ".join(words), -1, False)
    if tk.pos != len(tk.items):
        raise tk.error(f"unexpected {tk.items[tk.pos][0]!r} after the ROOT block "
                       "(one root per file)")
    return names, parents, np.array(offsets, dtype=float), channels, ends


def read_bvh(path: str | os.PathLike) -> BvhMotion:
    """Read a BVH file.

    Args:
        path: The ``.bvh`` file.
    Returns:
        :class:`BvhMotion`.
    Raises:
        ValueError: malformed file; the message names the file and line.
    """
    src = str(path)
    try:
        lines = Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise ValueError(f"{src}: cannot read ({e})") from e
    m_idx = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    if m_idx is None:
        raise ValueError(f"{src}, line {len(lines)}: no MOTION section")
    names, parents, offsets, channels, ends = _parse_hierarchy(_Tokens(lines[:m_idx], src))
    body = [(i + 1, ln.strip()) for i, ln in enumerate(lines) if i > m_idx and ln.strip()]
    if len(body) < 2:
        raise ValueError(f"{src}, line {m_idx + 1}: MOTION needs 'Frames:' and 'Frame Time:'")
    (l1, s1), (l2, s2) = body[0], body[1]
    try:
        if not s1.lower().startswith("frames:"):
            raise ValueError
        n = int(s1.split(":", 1)[1])
    except ValueError:
        raise ValueError(f"{src}, line {l1}: expected 'Frames: <count>', got {s1!r}") from None
    try:
        if not s2.lower().startswith("frame time:"):
            raise ValueError
        dt = float(s2.split(":", 1)[1])
    except ValueError:
        raise ValueError(f"{src}, line {l2}: expected 'Frame Time: <seconds>', got {s2!r}"
                         ) from None
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"{src}, line {l2}: frame time must be positive, got {dt}")
    rows = body[2:]
    if len(rows) != n:
        where = rows[-1][0] if rows else l2
        raise ValueError(f"{src}, line {where}: 'Frames: {n}' (line {l1}) but {len(rows)} "
                         "frame lines")
    n_ch = sum(len(c) for c in channels)
    split = [r.split() for _, r in rows]
    for (ln, _), vals in zip(rows, split, strict=True):
        if len(vals) != n_ch:
            raise ValueError(f"{src}, line {ln}: {len(vals)} values, the hierarchy has "
                             f"{n_ch} channels")
    try:
        motion = np.array(split, dtype=float).reshape(n, n_ch)
    except ValueError:
        for (ln, _), vals in zip(rows, split, strict=True):
            try:
                [float(v) for v in vals]
            except ValueError as e:
                raise ValueError(f"{src}, line {ln}: bad number ({e})") from None
        raise
    if not np.all(np.isfinite(motion)):
        bad = int(np.nonzero(~np.isfinite(motion).all(1))[0][0])
        raise ValueError(f"{src}, line {rows[bad][0]}: non-finite channel value")
    return BvhMotion(names, parents, offsets, list(channels), dt, motion, ends, src)
