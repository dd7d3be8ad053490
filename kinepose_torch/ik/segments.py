"""Re-solve stretches of a clip, stitched to the rest of it.

The fidelity guard (:mod:`.fidelity`) finds the frames where a sequence fit ends far above
the frame fit. Solving the whole clip again for a few such frames costs two sequence solves
of every frame (on a 900-frame real clip 60 % of the fit); this module solves a window
around each stretch instead:

* :func:`stretch_windows`: the flagged frames dilated by ``margin`` frames on each side,
  merged where they touch; a sequence whose windows cover more than ``whole_share`` of it
  is solved whole (one window ``[0, T)``);
* :func:`solve_windows`: the windows, grouped by width (:func:`grouped_windows`), are
  solved as batches of temporal problems (the clip's temporal weight and per-step weights,
  sliced), each one's first frame stitched to the frame before it (the problem's
  ``previous``, as the paper's patches); the answer is spliced into the clip between the
  frames of the margins where it is closest to the clip's own answer, so the splice adds no
  jump larger than the margins' smallest difference.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import torch

from .problem import IKProblem
from .result import SolverResult

__all__ = ["MARGIN", "WHOLE_SHARE", "WIDTH_STEP", "Window", "stretch_windows", "grouped_windows",
           "solve_windows"]

#: Frames added on each side of a flagged stretch (the splice is chosen inside them)
MARGIN = 10
#: Windows covering more than this share of a clip: the whole clip is solved again
WHOLE_SHARE = 0.5
#: Window widths are rounded up to a multiple of this (windows of one width: one solve)
WIDTH_STEP = 8


@dataclass(frozen=True)
class Window:
    """Frames ``start:stop`` of sequence ``seq`` (``core_start:core_stop``: the flagged
    frames inside it, which the splice always replaces)."""

    seq: int
    start: int
    stop: int
    core_start: int
    core_stop: int


def stretch_windows(mask: torch.Tensor, margin: int = MARGIN,
                    whole_share: float = WHOLE_SHARE) -> list[Window]:
    """Windows around the flagged frames ``mask (k, T)`` (bool), per sequence in order.

    Args:
        mask: ``(k, T)`` frames to re-solve.
        margin: Frames added on each side.
        whole_share: A sequence whose windows cover more than this share of its ``T``
            frames gets one window, the whole sequence.
    Returns:
        Windows (``seq`` indexes the rows of ``mask``); none for a row without a flag.
    """
    k, t_n = mask.shape
    out: list[Window] = []
    rows = mask.cpu()
    for i in range(k):  # sequences with a flagged frame (few)
        idx = rows[i].nonzero().flatten().tolist()
        if not idx:
            continue
        runs: list[list[int]] = []  # merged [core_start, core_stop)
        for t in idx:
            if runs and t - runs[-1][1] <= 2 * margin:
                runs[-1][1] = t + 1
            else:
                runs.append([t, t + 1])
        wins = [Window(i, max(0, a - margin), min(t_n, b + margin), a, b) for a, b in runs]
        if sum(w.stop - w.start for w in wins) > whole_share * t_n:
            wins = [Window(i, 0, t_n, runs[0][0], runs[-1][1])]
        out.extend(wins)
    return out


def _splice_range(sol: torch.Tensor, base: torch.Tensor, w: Window) -> tuple[int, int]:
    """Frames ``[lo, hi)`` of the clip taken from the window's answer ``sol (W, P)``: from
    the leading margin's frame closest to ``base (T, P)`` to the trailing one's (the core
    always included; the clip's ends where the window reaches them)."""
    diff = (sol - base[w.start:w.stop]).abs().amax(-1)  # (W,)
    lo, hi = w.start, w.stop
    if w.start > 0 and w.core_start > w.start:
        lo = w.start + int(diff[:w.core_start - w.start].argmin())
    if w.stop < base.shape[0] and w.stop > w.core_stop:
        hi = w.core_stop + int(diff[w.core_stop - w.start:].argmin()) + 1
    return lo, hi


def grouped_windows(windows: list[Window], t_n: int, step: int = WIDTH_STEP
                    ) -> dict[int, list[Window]]:
    """The windows widened to a multiple of ``step`` frames (inside ``[0, t_n)``, around
    their cores), those of a sequence that then overlap merged, grouped by width: one batch
    of equal problems per width for the solver."""
    wins = sorted(windows, key=lambda w: (w.seq, w.start))
    while True:
        grown = []
        for w in wins:
            width = min(t_n, -(-(w.stop - w.start) // step) * step)
            pad = width - (w.stop - w.start)
            a = min(max(0, w.start - pad // 2), t_n - width)
            grown.append(dataclasses.replace(w, start=a, stop=a + width))
        merged: list[Window] = []
        for w in grown:
            last = merged[-1] if merged else None
            if last is not None and last.seq == w.seq and w.start < last.stop:
                merged[-1] = Window(w.seq, last.start, max(last.stop, w.stop),
                                    min(last.core_start, w.core_start),
                                    max(last.core_stop, w.core_stop))
            else:
                merged.append(w)
        if len(merged) == len(grown):
            break
        wins = merged
    groups: dict[int, list[Window]] = {}
    for w in merged:
        groups.setdefault(w.stop - w.start, []).append(w)
    return groups


def solve_windows(problem: IKProblem, base: torch.Tensor, start: torch.Tensor,
                  windows: list[Window], solve: Callable[[IKProblem], SolverResult]
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Solve the windows of ``problem`` from ``start`` and splice the answers into ``base``.

    The windows are grouped by width (:func:`grouped_windows`), each group one batch;
    each but those starting at frame 0 is stitched to the frame of ``base`` before it.

    Args:
        problem: ``k`` sequences of ``T`` frames (its temporal weight set).
        base: ``(k, T, P)`` the clips' current answer (kept outside the splices).
        start: ``(k, T, P)`` the start of the window solves (sliced per window).
        windows: :func:`stretch_windows` of these ``k`` sequences.
        solve: The solver (problem -> result).
    Returns:
        ``(k, T, P)`` the spliced answers and ``(k,)`` long solver iterations.
    """
    out = base.clone()
    iters = torch.zeros(base.shape[0], dtype=torch.long, device=base.device)
    if not windows:
        return out, iters
    dev = base.device
    for width, wins in grouped_windows(windows, base.shape[1]).items():
        seq = torch.tensor([w.seq for w in wins], device=dev)
        first = torch.tensor([w.start for w in wins], device=dev)
        sub = problem.windows(seq, first, width)
        frames = first[:, None] + torch.arange(width, device=dev)
        sub = dataclasses.replace(sub, init=start[seq[:, None], frames])
        if bool((first > 0).any()):
            sub = dataclasses.replace(sub, previous=base[seq, (first - 1).clamp_min(0)],
                                      previous_mask=first > 0)
        res = solve(sub)
        iters.index_add_(0, seq, res.iterations.to(torch.long))
        for i, w in enumerate(wins):
            lo, hi = _splice_range(res.params[i], base[w.seq], w)
            out[w.seq, lo:hi] = res.params[i, lo - w.start:hi - w.start]
    return out, iters
