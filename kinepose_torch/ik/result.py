"""What a solve and a fit return: :class:`SolverResult`, :class:`FitResult`, :class:`StopReason`.

Both results are frozen dataclasses (build a changed copy with :func:`dataclasses.replace`).
A solver reports, per problem, its iterations, whether it converged and why it stopped (an
integer code of :class:`StopReason`, readable as strings through ``stop_reason``), and on
request (``track_cost_history=True`` in its options) the cost after every iteration —
modelled on theseus' ``NonlinearOptimizerInfo``.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
from dataclasses import dataclass, field
from typing import Any

import torch

from ..core.skeleton import Skeleton

__all__ = ["StopReason", "SolverResult", "FitResult", "stop_reasons"]


class StopReason(enum.IntEnum):
    """Why a solver stopped on a problem, ordered by severity (a fit reports the worst).

    * ``CONVERGED`` — the solver's stopping test was met.
    * ``MAX_ITER`` — the iteration limit was reached first.
    * ``MAX_DAMPING`` — LM: the damping grew past ``max_damping`` (no acceptable step).
    * ``LINE_SEARCH`` — L-BFGS: no step with sufficient decrease was found.
    * ``FAILED`` — a numerical failure (non-finite cost, SciPy error, worse than the start);
      the start is returned.
    * ``LOCAL_MINIMUM`` — a fit-level verdict, not a solver's: the temporal fit of the
      sequence ends with frame losses far above the frame-by-frame fit's (what the data
      allow) even after the fidelity guard's re-solves (:mod:`~kinepose_torch.ik.fidelity`;
      ``FitResult.local_minimum``). It replaces any code but ``FAILED``.
    """

    CONVERGED = 0
    MAX_ITER = 1
    MAX_DAMPING = 2
    LINE_SEARCH = 3
    FAILED = 4
    LOCAL_MINIMUM = 5

    @property
    def label(self) -> str:
        """The lower-case name, e.g. ``"max_iter"``."""
        return self.name.lower()

    def __str__(self) -> str:
        return self.label


def stop_reasons(codes: torch.Tensor) -> Any:
    """Labels of :class:`StopReason` codes: a nested list shaped like ``codes`` (a ``str``
    for a 0-dim tensor)."""
    labels = [r.label for r in StopReason]

    def walk(x: Any) -> Any:
        return [walk(v) for v in x] if isinstance(x, list) else labels[int(x)]

    return walk(codes.tolist())


@dataclass(frozen=True)
class SolverResult:
    """What a solver returns for ``B`` problems of ``M`` frames.

    Attributes:
        params: ``(B, M, P)`` solution, inside the ROM box (radians; root = rotation vector).
        loss: ``(B,)`` the paper's objective at the solution
            (:func:`~kinepose_torch.ik.problem.problem_loss`).
        iterations: ``(B,)`` long, iterations used per problem.
        converged: ``(B,)`` bool, whether the solver's stopping test was met.
        stop_code: ``(B,)`` long :class:`StopReason` per problem (default from
            ``converged``: ``CONVERGED`` or ``MAX_ITER``).
        cost_history: ``(B, L)`` the solver's own cost (LM: its least-squares cost; L-BFGS /
            SLSQP: their objective) at the start and after each iteration, NaN once a
            problem has stopped; ``None`` unless requested (``track_cost_history``).
    """

    params: torch.Tensor
    loss: torch.Tensor
    iterations: torch.Tensor
    converged: torch.Tensor
    stop_code: torch.Tensor = None  # type: ignore[assignment]
    cost_history: torch.Tensor | None = None

    def __post_init__(self) -> None:
        if self.stop_code is None:
            code = torch.where(self.converged, int(StopReason.CONVERGED),
                               int(StopReason.MAX_ITER)).long()
            object.__setattr__(self, "stop_code", code)

    @property
    def stop_reason(self) -> list[str]:
        """``B`` labels of :class:`StopReason` (``"converged"``, ``"max_iter"``, ...)."""
        return stop_reasons(self.stop_code)


@dataclass(frozen=True)
class FitResult:
    """The fitted motion of :meth:`~kinepose_torch.ik.fitter.KinePose.fit`.

    ``...`` are the input's leading dims: ``()`` for ``points (T, K, 3)``, ``(B,)`` for
    ``(B, T, K, 3)``, any ``(B1, B2, ...)`` for ``(B1, B2, ..., T, K, 3)``.

    Attributes:
        params: ``(..., T, P)`` solver parameters (radians; root = rotation vector).
        angles: ``(..., T, J, 3)`` per-joint angles (root row = rotation vector; others
            Cardan angles about local x, y, z), radians.
        local_rotations: ``(..., T, J, 3, 3)`` reorientations in each joint's rest frame.
        global_rotations: ``(..., T, J, 3, 3)`` joint frames in the global frame.
        positions: ``(..., T, J, 3)`` joint positions, skeleton units, root at rest position.
        frame_loss: ``(..., T)`` ``L_frame`` (Eq. 9) per frame, radians.
        loss: ``(...)`` mean ``L_frame`` plus the temporal term where one was used.
        iterations: ``(...)`` long, solver iterations summed over the solves of a sequence.
        converged: ``(...)`` bool, whether every solve of the sequence met its stopping test.
        stop_code: ``(...)`` long, the worst :class:`StopReason` over the solves of a
            sequence (``stop_reason`` gives the labels).
        time_s: Wall time of the fit, seconds.
        method: The solver method that ran (``"lm"``, ``"lbfgs"``, ``"slsqp"``).
        mode: The algorithm (``"frame"``, ``"patch"``, ``"sequence"``).
        joint_names: The skeleton's joint names.
        skeleton: The skeleton (on the result's device and dtype).
        options: The :class:`~kinepose_torch.ik.options.FitOptions` used.
        solver_options: The solver's options object used (e.g.
            :class:`~kinepose_torch.ik.options.LMOptions`).
        solves: The :class:`SolverResult` of every solver call, in order (frame pre-fit,
            patches, frames of a warm start, ...), in the solvers' flattened ``(B, M, P)``
            shapes with ``B`` the product of ``...`` (or ``B * T`` for frame problems).
        observed: ``(..., T, J)`` bool, joints the keypoints observe in each frame (the
            others were bridged by the temporal term, or filled from the nearest observed
            frames in frame mode; :mod:`~kinepose_torch.ik.gaps`).
        local_minimum: ``(...)`` bool, the temporal fit ends far above the frame-by-frame
            fit's frame losses (a wrong branch, e.g. a limb's twist, that the fidelity guard
            of :mod:`~kinepose_torch.ik.fidelity` could not leave; the stop reason is then
            ``"local_minimum"``); None where no frame pre-fit ran (frame mode, no
            ``preoptimize``).
        frame_fit_excess: ``(..., T)`` ``max(0, frame_loss - the frame fit's)`` per frame,
            radians (None as ``local_minimum``).
    """

    params: torch.Tensor
    angles: torch.Tensor
    local_rotations: torch.Tensor
    global_rotations: torch.Tensor
    positions: torch.Tensor
    frame_loss: torch.Tensor
    loss: torch.Tensor
    iterations: torch.Tensor
    converged: torch.Tensor
    stop_code: torch.Tensor
    time_s: float
    method: str
    mode: str
    joint_names: list[str]
    skeleton: Skeleton
    options: Any = None
    solver_options: Any = None
    solves: tuple[SolverResult, ...] = field(default=(), repr=False)
    observed: torch.Tensor | None = field(default=None, repr=False)
    keypoints: torch.Tensor | None = field(default=None, repr=False)
    keypoint_names: tuple[str, ...] | None = field(default=None, repr=False)
    outliers: torch.Tensor | None = field(default=None, repr=False)
    local_minimum: torch.Tensor | None = field(default=None, repr=False)
    frame_fit_excess: torch.Tensor | None = field(default=None, repr=False)

    @functools.cached_property
    def quality(self) -> Any:
        """The quality report (:class:`~kinepose_torch.eval.quality.FitQuality`, computed
        once on first access with the default thresholds and no frame rate; for a batch a
        tuple of reports, one per sequence in row-major order of ``...``). For per-second
        figures, ground truth or other thresholds call
        :func:`~kinepose_torch.eval.quality.evaluate_fit`."""
        from ..eval.quality import evaluate_fit

        if not self.batch_shape:
            return evaluate_fit(self)
        return tuple(evaluate_fit(self.sequence(i))
                     for i in range(int(torch.tensor(self.batch_shape).prod())))

    def sequence(self, index: int) -> FitResult:
        """The result of one sequence of a batch (``index`` into the flattened ``...``)."""
        lead = self.batch_shape
        if not lead:
            raise ValueError("sequence: the result holds one sequence, not a batch")
        n = int(torch.tensor(lead).prod())
        if not 0 <= index < n:
            raise ValueError(f"sequence: index must lie in [0, {n}), got {index}")
        nd = len(lead)

        def pick(x: Any) -> Any:
            return x.reshape((n,) + tuple(x.shape[nd:]))[index] if torch.is_tensor(x) else x

        changes = {f: pick(getattr(self, f)) for f in (
            "params", "angles", "local_rotations", "global_rotations", "positions",
            "frame_loss", "loss", "iterations", "converged", "stop_code", "observed",
            "keypoints", "outliers", "local_minimum", "frame_fit_excess")}
        return dataclasses.replace(self, solves=(), **changes)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The leading dims ``...`` of the input."""
        return tuple(self.params.shape[:-2])

    @property
    def num_frames(self) -> int:
        """Frames per sequence ``T``."""
        return self.params.shape[-2]

    @property
    def fps(self) -> float:
        """Frames solved per second (all sequences of the batch)."""
        return self.params[..., 0].numel() / max(self.time_s, 1e-12)

    @property
    def stop_reason(self) -> Any:
        """Labels of :attr:`stop_code`: a ``str`` for one sequence, else nested lists
        shaped like ``...``."""
        return stop_reasons(self.stop_code)
