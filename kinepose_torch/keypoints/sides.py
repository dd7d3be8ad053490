"""Body side from a joint or keypoint name: ``LHip``, ``left_hip``, ``KneeL``, ``hip_l``.

One parser serves both uses: which side a name is on (:func:`body_side`, e.g. plot colours)
and the name of its mirror twin (:func:`mirror_name`, e.g. pooling left and right limb
lengths). Recognised markers, first match wins:

* the word ``left`` / ``right`` anywhere (any case: ``LeftUpLeg``, ``left_hip``, ``RIGHT_ARM``);
* a leading ``L`` / ``R`` followed by an upper-case letter (``LHip``, ``RShoulder``);
* a trailing ``L`` / ``R`` after a lower-case letter (``KneeL``), or ``_l`` / ``_r`` (``hip_l``,
  ``UpperArm_L``).
"""

from __future__ import annotations

__all__ = ["body_side", "mirror_name"]

_WORDS = {"L": "left", "R": "right"}
_OTHER = {"L": "R", "R": "L"}


def _side_marker(name: str) -> tuple[str, int, int] | None:
    """``(side, start, end)`` of the side marker in ``name`` (side ``"L"`` or ``"R"``)."""
    low = name.lower()
    for side, word in _WORDS.items():
        i = low.find(word)
        if i >= 0:
            return side, i, i + len(word)
    if len(name) > 1 and name[0] in "LR" and name[1].isupper():
        return name[0], 0, 1
    if len(name) > 1 and name[-1] in "LR" and name[-2].islower():
        return name[-1], len(name) - 1, len(name)
    if len(name) > 2 and name[-2] == "_" and name[-1] in "lrLR":
        return name[-1].upper(), len(name) - 1, len(name)
    return None


def body_side(name: str) -> str:
    """``"L"``, ``"R"`` or ``"C"`` (centre: no side marker) for a joint or keypoint name."""
    m = _side_marker(name)
    return "C" if m is None else m[0]


def mirror_name(name: str) -> str:
    """The name of the other side's twin (``RHip <-> LHip``, ``left_hip <-> right_hip``,
    ``KneeR <-> KneeL``); a centre name is returned unchanged. The marker's case is kept."""
    m = _side_marker(name)
    if m is None:
        return name
    side, i, j = m
    token, other = name[i:j], _OTHER[side]
    if len(token) == 1:
        new = other if token.isupper() else other.lower()
    else:
        word = _WORDS[other]
        new = (word.upper() if token.isupper() else word.capitalize() if token[0].isupper()
               else word)
    return name[:i] + new + name[j:]
