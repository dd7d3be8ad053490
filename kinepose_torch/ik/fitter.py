"""``KinePose``: fit a constrained skeleton to 3D keypoint sequences (the paper's algorithms).

Algorithms, chosen by :class:`~kinepose_torch.ik.options.FitOptions` fields:

* ``mode="frame", warm_start=False`` — paper 1a: every frame on its own (all frames batched).
* ``mode="frame", warm_start=True`` — paper 1b: frame ``t`` starts from frame ``t-1``'s answer.
* ``mode="patch", patch_size=M`` — paper 2: patches of M frames with the temporal term, each
  stitched to the previous patch's last frame (Fig. 5), started from a frame-mode pre-fit.
* ``mode="sequence"`` — the whole clip as one temporal problem.

``temporal_weight`` (lambda) is scaled per clip so that one default serves slow and fast
motion and any frame rate: the weight handed to the solver is ``lambda * (pi / 200) / s``,
with ``s`` the clip's typical per-frame angular speed of the target link directions
(:func:`~kinepose_torch.ik.objective.motion_scale`, radians/frame). At the paper's speed b
(pi/200 per frame) it is lambda itself; slower clips get a larger weight and faster ones a
smaller one, as in the paper's per-speed ablation. The defaults (0.5 for ``sequence``, 0.1
for ``patch``) are the values picked per algorithm by the lambda ablation of
``experiments/paper_tables.py`` on its 12 ablation sequences.

Options: the algorithm in :class:`~kinepose_torch.ik.options.FitOptions`, the solver's in
:class:`~kinepose_torch.ik.options.LMOptions` / ``LBFGSOptions`` / ``SLSQPOptions``;
:meth:`KinePose.fit` also takes ``mode=`` and ``method=`` as keywords. The result is a frozen
:class:`~kinepose_torch.ik.result.FitResult`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any, NoReturn

import torch
from torch import nn

from ..core.skeleton import Skeleton
from ..keypoints.formats import KeypointFormat
from .algorithms import guarded_sequence_fit, stitched_patches, warm_started_frames
from .bent_limbs import release_bent_limbs
from .continuity import REPAIR_LM_SCHEDULE, REPAIR_ROUNDS, repair_far_jumps
from .fast_eval import forward_nograd
from .fidelity import GuardOutcome
from .gaps import fill_gaps, observed_joints, observed_params
from .initialization import analytic_init
from .inputs import canonical_keypoints, checked_input, finish_points, reject_outliers
from .objective import frame_losses, motion_scale, problem_loss
from .options import MODES, FitOptions, LMOptions, OptionsBase, fit_options, removed_keywords
from .problem import IKProblem, build_problem
from .result import (
    FitResult,
    SolverResult,
    StopReason,
    build_fit_result,
    split_frames,
    tally_solves,
)
from .sequence_init import sequence_init
from .solvers import get_solver
from .solvers.lm import lm_backend
from .temporal_weights import ROBUST_NOISE, temporal_angle_weights
from .threads import torch_threads

__all__ = ["KinePose", "FitResult", "FitOptions", "MODES", "REFERENCE_SPEED",
           "DEFAULT_TEMPORAL_WEIGHT"]

REFERENCE_SPEED = math.pi / 200  # rad/frame at which temporal_weight equals the paper's lambda
#: Default lambda per mode: the optima of the lambda ablation (experiments/paper_tables.py)
DEFAULT_TEMPORAL_WEIGHT = FitOptions.DEFAULT_TEMPORAL_WEIGHT


class KinePose(nn.Module):
    """Inverse kinematics of a constrained skeleton from 3D keypoints.

    Args:
        skeleton: The chain (e.g. ``load_skeleton("kinepose19")``); its buffers set the
            default dtype and device, but :meth:`fit` follows its input's.
        keypoint_format: Default keypoint layout of the inputs (default: the skeleton's
            ``keypoint_format``, ``"h36m17"`` for kinepose19).
    """

    def __init__(self, skeleton: Skeleton, keypoint_format: str | KeypointFormat | None = None):
        super().__init__()
        self.skeleton = skeleton
        self.keypoint_format = keypoint_format or skeleton.config.keypoint_format or "h36m17"
        self._cast: dict[tuple, Skeleton] = {}

    def skeleton_for(self, dtype: torch.dtype, device: torch.device) -> Skeleton:
        """The skeleton on ``device`` in ``dtype``: itself when it already is, else a cached
        copy (one per dtype/device), so a fit follows its input without moving the module."""
        sk = self.skeleton
        if sk.lower.dtype == dtype and sk.lower.device == device:
            return sk
        key = (dtype, str(device))
        if key not in self._cast:
            self._cast[key] = copy.deepcopy(sk).to(device=device, dtype=dtype)
        return self._cast[key]

    def canonical_keypoints(self, kp: torch.Tensor, conf: torch.Tensor | None, fmt) -> tuple:
        """Keypoints in a layout whose names the skeleton's targets use
        (:func:`~kinepose_torch.ik.inputs.canonical_keypoints`; ``fmt`` None: the model's
        ``keypoint_format``)."""
        return canonical_keypoints(self.skeleton, kp, conf, fmt or self.keypoint_format)

    def check_points(self, points, confidence):
        """Checked keypoints ``(B, T, K, 3)`` and confidence ``(B, T, K)`` in the working
        dtype (not centred or scaled; differentiable), and the input's leading dims."""
        kp, dtype, conf, lead = checked_input(points, confidence, self.skeleton.lower.dtype)
        return kp.to(dtype), None if conf is None else conf.to(dtype), lead

    def fit(self, points, *, keypoint_format: str | KeypointFormat | list[str] | None = None,
            confidence=None, options: FitOptions | None = None,
            solver_options: OptionsBase | Mapping[str, Any] | None = None,
            mode: str | None = None, method: str | None = None,
            **removed: NoReturn) -> FitResult:
        """Fit the skeleton to keypoint sequences.

        How to fit lives in two options objects: the algorithm in ``options``
        (:class:`~kinepose_torch.ik.options.FitOptions`), the solver's own in
        ``solver_options``. ``mode`` and ``method``, the two choices most calls make,
        are keywords too and override the same fields of ``options``. Everything is
        validated before anything runs (``OptionsError``, a ``ValueError``, naming the
        option).

        Args:
            points: ``(..., T, K, 3)`` keypoints (tensor or array): ``(T, K, 3)`` one
                sequence, ``(B, T, K, 3)`` a batch, or any leading dims (flattened into one
                batch and restored in the result). Any scale and units, skeleton's axes —
                Z up for kinepose19; NaN = missing (single keypoints, whole frames, runs of
                frames, the clip's ends: bridged, see ``FitResult.observed``).
                ``(..., T, K, 4)``: the 4th column is the confidence.
            keypoint_format: Layout of the ``K`` keypoints (name, format or list of names).
            confidence: optional ``(..., T, K)`` weights in [0, 1].
            options: :class:`~kinepose_torch.ik.options.FitOptions` (default: its defaults).
            solver_options: The method's options object
                (:class:`~kinepose_torch.ik.options.LMOptions`, ``LBFGSOptions``,
                ``SLSQPOptions``; its type sets the method when ``method`` is not given) or
                a mapping of its option names.
            mode: ``"frame"``, ``"patch"`` or ``"sequence"`` (``FitOptions.mode``).
            method: ``"lm"``, ``"lbfgs"`` or ``"slsqp"`` (``FitOptions.method``).
        Returns:
            :class:`~kinepose_torch.ik.result.FitResult` with leading dims ``...``.
        Raises:
            ValueError: bad shapes, a sequence without any finite keypoint, unknown or
                invalid option; any other keyword (the loose option keywords of earlier
                versions) raises ``OptionsError`` naming the options object that holds it.
        """
        fit_opts, solver_opts = fit_options(options, solver_options, mode=mode, method=method)
        if removed:
            raise removed_keywords(removed, fit_opts.method)
        with torch_threads(fit_opts.num_threads):
            return self._fit(points, keypoint_format, confidence, fit_opts, solver_opts)

    def _fit(self, points, keypoint_format, confidence, opts: FitOptions,
             solver_opts: OptionsBase) -> FitResult:
        t0 = time.perf_counter()
        kp, dtype, conf, lead = checked_input(points, confidence, self.skeleton.lower.dtype)
        if opts.min_confidence > 0 and conf is not None:
            low = conf < opts.min_confidence
            kp = torch.where(low[..., None], torch.full_like(kp, float("nan")), kp)
        kp, conf, names = self.canonical_keypoints(kp, conf, keypoint_format)
        kp, outliers = reject_outliers(self.skeleton, kp, names, opts.outlier_threshold)
        kp = finish_points(kp, dtype, lead)
        conf = None if conf is None else conf.to(kp.dtype)
        sk = self.skeleton_for(kp.dtype, kp.device)
        targets = sk.target_indices(names)
        solve = get_solver(opts.method)
        full = dataclasses.replace(build_problem(sk, kp, targets, conf), soft_rom=opts.soft_rom,
                                   root_temporal=opts.root_temporal)
        observed = observed_joints(full)
        obs_p = observed_params(sk, observed)
        B, T = kp.shape[:2]
        temporal = opts.mode in ("patch", "sequence")
        lam = opts.resolved_temporal_weight * REFERENCE_SPEED / motion_scale(full.target_local)
        solves: list[SolverResult] = []
        guard: GuardOutcome | None = None

        def start(prob: IKProblem) -> torch.Tensor:
            if opts.init == "rest":
                return prob.init
            return analytic_init(sk, prob.target_local, prob.weight_local, prob.target_global,
                                 prob.weight_global)

        def run(prob: IKProblem, split: int = 0, **extra) -> torch.Tensor:
            """Solve; keep the solver's result for the per-sequence tallies (``split = T``:
            a chained 1b solve of ``B * T`` frames, kept as one result per frame)."""
            out = solve(prob, solver_opts, **extra)
            solves.extend(split_frames(out, split) if split else [out])
            return out.params

        if opts.mode == "frame" and not opts.resolved_warm_start:
            prob = full.as_frames()
            params = run(dataclasses.replace(prob, init=start(prob))).reshape(B, T, -1)
            params = fill_gaps(sk, params, obs_p)
        elif opts.mode == "frame":
            chain = (isinstance(solver_opts, LMOptions) and opts.soft_rom == 0
                     and lm_backend(full, solver_opts) == "numba")
            params = fill_gaps(sk, warm_started_frames(full, start, run, chain), obs_p)
        else:
            frame_prob = full.as_frames()
            first = (sequence_init(sk, full.target_local, full.weight_local, full.target_global,
                                   full.weight_global) if opts.init == "analytic"
                     else start(frame_prob).reshape(B, T, -1))
            first = fill_gaps(sk, first, obs_p)
            frame_prob = dataclasses.replace(frame_prob, init=first.reshape(B * T, 1, -1))
            if not opts.resolved_preoptimize:
                pre = first
            else:
                pre = fill_gaps(sk, run(frame_prob).reshape(B, T, -1), obs_p)
            plain, lam_plain = full, lam

            def frame_fit(index: torch.Tensor) -> torch.Tensor:
                """The frame-by-frame fit of sequences ``index`` (the fidelity guard's
                reference where no pre-fit ran)."""
                rows = (index[:, None] * T + torch.arange(T, device=index.device)).flatten()
                got = solve(frame_prob.select(rows), solver_opts).params
                return fill_gaps(sk, got.reshape(index.numel(), T, -1), obs_p[index])
            if opts.temporal == "adaptive" and T >= 3:
                tw, scale, noise = temporal_angle_weights(full, pre)
                lam = opts.resolved_temporal_weight * REFERENCE_SPEED / scale
                full = dataclasses.replace(full, temporal_weights=tw,
                                           robust_eps=ROBUST_NOISE * noise)
            if opts.mode == "sequence":
                params = run(dataclasses.replace(full, init=pre, temporal_weight=lam))
                if full.temporal_weights is not None:  # adaptive: no isolated far jumps
                    short = REPAIR_LM_SCHEDULE if opts.method == "lm" else {}
                    full, params = release_bent_limbs(full, params, lambda p: run(
                        dataclasses.replace(p, temporal_weight=lam), **short))
                    full, params = repair_far_jumps(full, params, lambda p: run(
                        dataclasses.replace(p, temporal_weight=lam), **short), REPAIR_ROUNDS)
                if T >= 3:
                    guard = guarded_sequence_fit(full, plain, lam, lam_plain, params, pre if
                                                 opts.resolved_preoptimize else frame_fit,
                                                 lambda p: solve(p, solver_opts))
                    params = guard.params
                    if full.temporal_weights is not None and bool(guard.resolved.any()):
                        # the guard's re-solves start from the frame fit, whose unobserved
                        # twists can flip: the same far-jump repair as above on its answer
                        full, params = repair_far_jumps(full, params, lambda p: run(
                            dataclasses.replace(p, temporal_weight=lam), **short),
                            REPAIR_ROUNDS)
            else:
                params = stitched_patches(full, pre, lam, opts.patch_size, run)

        with torch.no_grad():
            out = forward_nograd(sk, params)
            fl = frame_losses(full, params, positions=out.positions)
            # one sequence solve (no far-jump re-solve, which keeps results per sequence):
            # its loss is problem_loss of the final problem at params
            if opts.mode == "sequence" and opts.method == "lm" and \
                    len(solves) == 1 + int(opts.resolved_preoptimize) and (
                        guard is None or not bool(guard.resolved.any())):
                loss = solves[-1].loss
            else:
                final = dataclasses.replace(full, init=params, temporal_weight=lam if temporal
                                            else torch.zeros_like(lam))
                loss = problem_loss(final, params, frame_loss=fl)
        iters, conv, code = tally_solves(solves, B, kp.device)
        if guard is not None:
            iters = iters + guard.iterations
            stuck = guard.local_minimum & (code != int(StopReason.FAILED))
            code = torch.where(stuck, int(StopReason.LOCAL_MINIMUM), code)
            conv = conv & ~stuck
        return build_fit_result(
            sk, params, out, fl, loss, (iters, conv, code), lead=lead, started=t0,
            method=opts.method, mode=opts.mode, options=opts, solver_options=solver_opts,
            solves=solves, observed=observed, keypoints=kp, keypoint_names=names,
            outliers=outliers, local_minimum=None if guard is None else guard.local_minimum,
            frame_fit_excess=None if guard is None else guard.excess)
