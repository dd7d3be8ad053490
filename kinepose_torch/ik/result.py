"""What a solve, a fit and a stream step return: :class:`SolverResult`, :class:`FitResult`,
:class:`StreamResult` (both a :class:`FittedPose`, a :class:`~kinepose_torch.core.pose.Pose`
with parameters, angles and frame losses), :class:`StopReason`; and :func:`build_fit_result`,
the one place a :class:`FitResult` is assembled (by the fitter and by the stream's ``run``).

The results are frozen dataclasses (build a changed copy with :func:`dataclasses.replace`).
A solver reports, per problem, its iterations, whether it converged and why it stopped (an
integer code of :class:`StopReason`, readable as strings through ``stop_reason``), and on
request (``track_cost_history=True`` in its options) the cost after every iteration —
modelled on theseus' ``NonlinearOptimizerInfo``.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

from ..core.pose import Pose
from ..core.skeleton import Skeleton

__all__ = ["StopReason", "SolverResult", "FittedPose", "FitResult", "StreamResult",
           "stop_reasons", "tally_solves", "split_frames", "build_fit_result"]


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
class FittedPose(Pose):
    """A :class:`~kinepose_torch.core.pose.Pose` found by a solver: with its parameters,
    angles and per-frame loss. Leading dims ``...`` as the result's.

    Attributes:
        params: ``(..., P)`` solver parameters (radians; root = rotation vector).
        angles: ``(..., J, 3)`` per-joint angles (root row = rotation vector; others Cardan
            angles about local x, y, z), radians.
        frame_loss: ``(...)`` ``L_frame`` (Eq. 9) per frame, radians.
    """

    params: torch.Tensor
    angles: torch.Tensor
    frame_loss: torch.Tensor


@dataclass(frozen=True)
class StreamResult(FittedPose):
    """One frame's answer of :meth:`~kinepose_torch.ik.stream.KinePoseStream.step`: a
    :class:`FittedPose` with leading dims ``()`` for one stream, ``(B,)`` for a batch
    (``params (..., P)``, rotations ``(..., J, 3, 3)``, ``positions (..., J, 3)`` in
    skeleton units with the root at its rest position, ``frame_loss (...)``).

    Attributes:
        frame: index of the frame (0-based, counted since the last reset).
    """

    frame: int


@dataclass(frozen=True)
class FitResult(FittedPose):
    """The fitted motion of :meth:`~kinepose_torch.ik.fitter.KinePose.fit` (and of
    :meth:`~kinepose_torch.ik.stream.KinePoseStream.run`, ``mode="online"``): a
    :class:`FittedPose` of every frame. Built by :func:`build_fit_result`.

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
        loss: ``(...)`` mean ``L_frame`` plus the temporal term where one was used (the
            stream: mean ``L_frame``).
        iterations: ``(...)`` long, solver iterations summed over the solves of a sequence
            (the stream: over the window solves of all its steps).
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


def tally_solves(solves: Sequence[SolverResult], batch: int, device: torch.device | str,
                 start: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-sequence ``(iterations, converged, stop_code)``, each ``(batch,)``: iterations
    summed, converged only where every solve converged, the worst :class:`StopReason`.

    Args:
        solves: Solver results of ``batch`` problems, or of ``batch * T`` one-frame problems
            (sequence-major; reduced per sequence first).
        batch: Sequences ``B``.
        device: Where the tallies live.
        start: Tallies to continue (e.g. a stream's, step after step); default none.
    """
    if start is None:
        iters = torch.zeros(batch, dtype=torch.long, device=device)
        conv = torch.ones(batch, dtype=torch.bool, device=device)
        code = torch.zeros(batch, dtype=torch.long, device=device)
    else:
        iters, conv, code = start
    for out in solves:
        it, ok, c = out.iterations, out.converged, out.stop_code
        if it.shape[0] != batch:  # frame problems of all sequences
            it, ok, c = (it.reshape(batch, -1).sum(1), ok.reshape(batch, -1).all(1),
                         c.reshape(batch, -1).amax(1))
        iters, conv, code = iters + it, conv & ok, torch.maximum(code, c)
    return iters, conv, code


def split_frames(out: SolverResult, t_n: int) -> list[SolverResult]:
    """A solve of ``B * T`` one-frame problems (frame-major per sequence) as ``T`` results of
    ``B`` problems, one per frame (what the paper's 1b loop returns)."""
    def part(x: torch.Tensor, t: int) -> torch.Tensor:
        return x.reshape((-1, t_n) + tuple(x.shape[1:]))[:, t]

    return [SolverResult(params=part(out.params, t), loss=part(out.loss, t),
                         iterations=part(out.iterations, t), converged=part(out.converged, t),
                         stop_code=part(out.stop_code, t)) for t in range(t_n)]


def build_fit_result(skeleton: Skeleton, params: torch.Tensor, pose: Pose,
                     frame_loss: torch.Tensor, loss: torch.Tensor,
                     tally: tuple[torch.Tensor, torch.Tensor, torch.Tensor], *,
                     lead: tuple[int, ...], started: float, method: str, mode: str,
                     options: Any = None, solver_options: Any = None,
                     solves: Sequence[SolverResult] = (),
                     observed: torch.Tensor | None = None,
                     keypoints: torch.Tensor | None = None,
                     keypoint_names: Sequence[str] | None = None,
                     outliers: torch.Tensor | None = None,
                     local_minimum: torch.Tensor | None = None,
                     frame_fit_excess: torch.Tensor | None = None) -> FitResult:
    """The :class:`FitResult` of a fit: the one place it is assembled.

    Every tensor comes batch-first over the flattened batch ``B = prod(lead)`` and is given
    the leading dims ``lead`` here; the angles come from ``params``.

    Args:
        skeleton: The skeleton fitted (on the result's device and dtype).
        params: ``(B, T, P)`` parameters.
        pose: Their :class:`~kinepose_torch.core.pose.Pose`, ``(B, T, J, ...)``.
        frame_loss: ``(B, T)``; loss: ``(B,)``.
        tally: ``(iterations, converged, stop_code)``, each ``(B,)``
            (:func:`tally_solves`).
        lead: The input's leading dims (``()`` for one sequence: ``B = 1``).
        started: :func:`time.perf_counter` at the start of the fit (``time_s`` ends here).
        method, mode, options, solver_options, solves: What ran.
        observed, keypoints, keypoint_names, outliers, local_minimum, frame_fit_excess:
            The optional fields of :class:`FitResult` (batch-first; ``None``: absent).
    """
    def shaped(x: torch.Tensor | None) -> Any:
        return None if x is None else x.reshape(lead + tuple(x.shape[1:]))

    iters, conv, code = tally
    return FitResult(params=shaped(params), angles=shaped(skeleton.params_to_angles(params)),
                     local_rotations=shaped(pose.local_rotations),
                     global_rotations=shaped(pose.global_rotations),
                     positions=shaped(pose.positions), frame_loss=shaped(frame_loss),
                     loss=shaped(loss), iterations=shaped(iters), converged=shaped(conv),
                     stop_code=shaped(code), time_s=time.perf_counter() - started,
                     method=method, mode=mode, joint_names=list(skeleton.joint_names),
                     skeleton=skeleton, options=options, solver_options=solver_options,
                     solves=tuple(solves), observed=shaped(observed),
                     keypoints=shaped(keypoints),
                     keypoint_names=None if keypoint_names is None else tuple(keypoint_names),
                     outliers=shaped(outliers), local_minimum=shaped(local_minimum),
                     frame_fit_excess=shaped(frame_fit_excess))
