"""What :class:`~kinepose_torch.ik.stream.KinePoseStream` keeps of the recent past: the motion
scale, the keypoints' fit error (their noise level) and the floor of that error.

All three are per stream (``B`` rows), over the last ``history`` steps, kept as rings (the
median and the quartile do not depend on the order of their entries).
"""

from __future__ import annotations

import torch

from ..core.rotations import angle_between

__all__ = ["RecentPast"]


class RecentPast:
    """Running statistics of one batch of streams.

    Args:
        history: Steps kept (>= 2).
        floor_rise: Rad of ``L_frame`` per step by which the error floor may rise: it
            follows a lower fit error at once and a higher one slowly, so a frame stuck in
            another basin stays above it for a while.
    """

    def __init__(self, history: int, floor_rise: float = 5e-4):
        self.history = history
        self.floor_rise = floor_rise
        self._last_dir: torch.Tensor | None = None  # (B, L, 3) newest target directions
        self._steps: torch.Tensor | None = None  # (B, history - 1) per-frame steps, rad
        self._n_steps = 0
        self._err: torch.Tensor | None = None  # (B, history) newest frames' L_frame, rad
        self._n_err = 0
        self._floor: torch.Tensor | None = None  # (B,) floor of the newest frames' L_frame

    def add_directions(self, directions: torch.Tensor) -> None:
        """Record the newest frame's target directions ``(B, L, 3)`` (their mean angular
        step from the previous frame's feeds :meth:`motion_scale`)."""
        if self._last_dir is not None and self.history > 1:
            if self._steps is None:
                self._steps = directions.new_zeros(directions.shape[0], self.history - 1)
            step = torch.nan_to_num(angle_between(directions, self._last_dir), nan=0.0)
            self._steps[:, self._n_steps % (self.history - 1)] = step.mean(-1)
            self._n_steps += 1
        self._last_dir = directions

    def motion_scale(self, like: torch.Tensor, floor: float = 2e-3) -> torch.Tensor:
        """:func:`~kinepose_torch.ik.objective.motion_scale` of the last ``history`` frames,
        ``(B,)`` (``like``'s rows, dtype and device): the median per-frame step, floored."""
        n = min(self._n_steps, self.history - 1)
        if n == 0 or self._steps is None:
            return like.new_full(like.shape[:1], floor)
        return self._steps[:, :n].median(dim=-1).values.clamp_min(floor)

    def above_floor(self, err: torch.Tensor, has_data: torch.Tensor, margin: float
                    ) -> torch.Tensor:
        """``(B,)`` bool: the newest frame's fit error ``err (B,)`` exceeds the floor by
        ``margin`` (rad); updates the floor (rows without data keep theirs)."""
        if self._floor is None or self._floor.shape != err.shape:
            self._floor = err
        floor = torch.minimum(err, self._floor + self.floor_rise)
        self._floor = torch.where(has_data, floor, self._floor)
        return (err > floor + margin) & has_data

    def add_fit_error(self, err: torch.Tensor, has_data: torch.Tensor) -> None:
        """Record the newest frame's fit error ``(B,)`` (rows without data repeat their last
        one)."""
        if self._err is None:
            self._err = err.new_zeros(err.shape[0], self.history)
        i = self._n_err % self.history
        prev = self._err[:, (i - 1) % self.history] if self._n_err else err
        self._err[:, i] = torch.where(has_data, err, prev)
        self._n_err += 1

    def fit_error(self, batch: int, like: torch.Tensor) -> torch.Tensor:
        """``(batch,)`` lower quartile of the recorded fit errors (rad; 0 before any; dtype and
        device of ``like``): the keypoints' noise level, not raised by a run of frames in
        another basin."""
        n = min(self._n_err, self.history)
        if self._err is None or n == 0:
            return like.new_zeros(batch)
        return self._err[:, :n].kthvalue(max(1, n // 4), dim=-1).values
