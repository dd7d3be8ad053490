"""``KinePose``: fit a constrained skeleton to 3D keypoint sequences (the paper's algorithms).

Algorithms, chosen by keyword (names fixed: scripts and users call them):

* ``mode="frame", warm_start=False`` — paper 1a: every frame on its own (all frames batched).
* ``mode="frame", warm_start=True`` — paper 1b: frame ``t`` starts from frame ``t-1``'s answer.
* ``mode="patch", patch_size=M`` — paper 2: patches of M frames with the temporal term, each
  stitched to the previous patch's last frame (Fig. 5), started from a frame-mode pre-fit.
* ``mode="sequence"`` — the whole clip as one temporal problem.

``temporal_weight`` (lambda) is scaled per clip so that one default serves slow and fast
motion and any frame rate: the weight handed to the solver is ``lambda * (pi / 200) / s``,
with ``s`` the clip's typical per-frame angular speed of the target link directions
(:func:`~kinepose_torch.ik.losses.motion_scale`, radians/frame). At the paper's speed b
(pi/200 per frame) it is lambda itself; slower clips get a larger weight and faster ones a
smaller one, as in the paper's per-speed ablation. The defaults (0.5 for ``sequence``, 0.1
for ``patch``) are the values picked per algorithm by the lambda ablation of
``experiments/paper_tables.py`` on its 12 ablation sequences.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ..core.skeleton import Skeleton
from ..keypoints.formats import (
    CANONICAL_NAMES,
    KeypointFormat,
    as_format,
    canonical_confidence,
    missing_for,
    to_canonical,
)
from .initialization import analytic_init
from .losses import motion_scale
from .problem import IKProblem, build_problem, frame_losses, problem_loss
from .solvers import METHODS, get_solver

__all__ = ["KinePose", "FitResult", "MODES", "REFERENCE_SPEED", "DEFAULT_TEMPORAL_WEIGHT"]

MODES = ("frame", "patch", "sequence")
REFERENCE_SPEED = math.pi / 200  # rad/frame at which temporal_weight equals the paper's lambda
#: Default lambda per mode: the optima of the lambda ablation (experiments/paper_tables.py)
DEFAULT_TEMPORAL_WEIGHT = {"sequence": 0.5, "patch": 0.1}


@dataclass
class FitResult:
    """The fitted motion. Leading dims ``...`` are those of the input without ``(T, K, 3)``.

    Attributes:
        params: ``(..., T, P)`` solver parameters (radians; root = rotation vector).
        angles: ``(..., T, J, 3)`` per-joint angles (root row = rotation vector; others
            Cardan angles about local x, y, z), radians.
        local_rotations: ``(..., T, J, 3, 3)`` reorientations in each joint's rest frame.
        global_rotations: ``(..., T, J, 3, 3)`` joint frames in the global frame.
        positions: ``(..., T, J, 3)`` joint positions, skeleton units, root at rest position.
        frame_loss: ``(..., T)`` ``L_frame`` (Eq. 9) per frame, radians.
        loss: ``(...)`` mean ``L_frame`` plus the temporal term where one was used.
        iterations: ``(...)`` solver iterations summed over the solves of each sequence.
        converged: ``(...)`` whether every solve of the sequence met its stopping test.
        time_s: wall time of the fit, seconds.
        method, mode: what ran.
        joint_names: the skeleton's joint names.
        skeleton: the skeleton (on the result's device and dtype).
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
    time_s: float
    method: str
    mode: str
    joint_names: list[str]
    skeleton: Skeleton

    @property
    def num_frames(self) -> int:
        return self.params.shape[-2]

    @property
    def fps(self) -> float:
        """Frames solved per second (all sequences of the batch)."""
        return self.params[..., 0].numel() / max(self.time_s, 1e-12)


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

    def _skeleton_for(self, dtype: torch.dtype, device: torch.device) -> Skeleton:
        sk = self.skeleton
        if sk.lower.dtype == dtype and sk.lower.device == device:
            return sk
        key = (dtype, str(device))
        if key not in self._cast:
            self._cast[key] = copy.deepcopy(sk).to(device=device, dtype=dtype)
        return self._cast[key]

    def _canonical(self, kp: torch.Tensor, conf: torch.Tensor | None, fmt) -> tuple:
        """Keypoints in a layout whose names the skeleton's targets use.

        A format other than the skeleton's own is mapped onto the canonical H36M-17 layout
        (derived points included) with :func:`~kinepose_torch.keypoints.formats.to_canonical`.
        """
        fmt = fmt or self.keypoint_format
        if isinstance(fmt, (list, tuple)):
            names = [str(n) for n in fmt]
        else:
            fmt = as_format(fmt)
            names = list(fmt.keypoints)
        if kp.shape[-2] != len(names):
            raise ValueError(f"points: {kp.shape[-2]} keypoints per frame but the keypoint "
                             f"format has {len(names)} ({', '.join(names[:4])}, ...)")
        needed = set(self.skeleton.config.targets.values())
        if isinstance(fmt, KeypointFormat) and not needed <= set(names):
            missing_for(self.skeleton, fmt)  # raises, naming what the format lacks
            kp = to_canonical(kp, fmt)
            conf = None if conf is None else canonical_confidence(conf, fmt)
            names = list(CANONICAL_NAMES)
        return kp, conf, names

    def fit(self, points, keypoint_format: str | KeypointFormat | list[str] | None = None,
            mode: str = "sequence", warm_start: bool = False, patch_size: int = 5,
            temporal_weight: float | None = None, method: str = "lm", init: str = "analytic",
            confidence=None, max_iter: int | None = None, num_threads: int | None = 1,
            **solver_options) -> FitResult:
        """Fit the skeleton to keypoint sequences.

        Args:
            points: ``(T, K, 3)`` or ``(B, T, K, 3)`` keypoints (tensor or array; any scale
                and units, skeleton's axes — Z up for kinepose19; NaN = missing).
            keypoint_format: Layout of the ``K`` keypoints (name, format or list of names).
            mode: ``"frame"``, ``"patch"`` or ``"sequence"`` (see module doc).
            warm_start: Frame mode: start each frame from the previous frame's answer (1b).
            patch_size: Patch mode: frames per patch M.
            temporal_weight: lambda of Eq. 10, motion-scaled (see module doc); default
                :data:`DEFAULT_TEMPORAL_WEIGHT` of the mode (0.5 sequence, 0.1 patch).
            method: ``"lm"``, ``"lbfgs"`` or ``"slsqp"``.
            init: ``"analytic"`` (swing/twist from link directions), ``"rest"`` (the paper's
                rest-pose start) or ``"previous"`` (frame mode: as ``warm_start=True``).
            confidence: optional ``(T, K)`` / ``(B, T, K)`` weights in [0, 1].
            max_iter: solver iteration cap (solver default if None).
            num_threads: torch intra-op threads while fitting (restored afterwards). Default
                1: the solvers run thousands of small batched ops, where more threads mostly
                add synchronisation (timings: README, "Speed"). ``None`` keeps torch's
                setting (for very large batches on many cores).
            **solver_options: passed to the solver, except ``preoptimize`` (temporal modes:
                start from a frame-mode fit — the paper's Algorithm 1 before 2 — rather than
                from the analytic init; default True for ``patch``, False for ``sequence``).
        Returns:
            :class:`FitResult`.
        Raises:
            ValueError: bad shapes, no finite keypoint, unknown mode/method/init.
        """
        threads = torch.get_num_threads()
        if num_threads is not None:
            if not (isinstance(num_threads, int) and num_threads >= 1):
                raise ValueError(f"num_threads: a positive int or None, got {num_threads!r}")
            torch.set_num_threads(num_threads)
        try:
            return self._fit(points, keypoint_format, mode, warm_start, patch_size,
                             temporal_weight, method, init, confidence, max_iter,
                             solver_options)
        finally:
            torch.set_num_threads(threads)

    def _fit(self, points, keypoint_format, mode, warm_start, patch_size, temporal_weight,
             method, init, confidence, max_iter, solver_options) -> FitResult:
        t0 = time.perf_counter()
        kp, conf, squeeze = self._check_points(points, confidence)
        if mode not in MODES:
            raise ValueError(f"mode: must be one of {MODES}, got {mode!r}")
        if method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
        if init not in ("analytic", "rest", "previous"):
            raise ValueError(f"init: must be 'analytic', 'rest' or 'previous', got {init!r}")
        if mode == "patch" and (not isinstance(patch_size, int) or patch_size < 1):
            raise ValueError(f"patch_size: must be a positive int, got {patch_size!r}")
        if temporal_weight is None:
            temporal_weight = DEFAULT_TEMPORAL_WEIGHT.get(mode, 0.0)
        if not (isinstance(temporal_weight, (int, float)) and temporal_weight >= 0):
            raise ValueError(f"temporal_weight: must be a number >= 0, got {temporal_weight!r}")
        kp, conf, names = self._canonical(kp, conf, keypoint_format)
        sk = self._skeleton_for(kp.dtype, kp.device)
        targets = sk.target_indices(names)
        opts = dict(solver_options)
        preoptimize = bool(opts.pop("preoptimize", mode == "patch"))
        if max_iter is not None:
            opts["max_iter"] = max_iter
        solve = get_solver(method)
        full = build_problem(sk, kp, targets, conf)
        lam = temporal_weight * REFERENCE_SPEED / motion_scale(full.target_local)
        if init == "previous":
            warm_start = True
        B, T = kp.shape[:2]
        iters = torch.zeros(B, dtype=torch.long, device=kp.device)
        conv = torch.ones(B, dtype=torch.bool, device=kp.device)

        def start(prob: IKProblem) -> torch.Tensor:
            if init == "rest":
                return prob.init
            return analytic_init(sk, prob.target_local, prob.weight_local, prob.target_global,
                                 prob.weight_global)

        def run(prob: IKProblem, per_frame: bool = False) -> torch.Tensor:
            """Solve; add iterations / convergence to the per-sequence tallies."""
            nonlocal iters, conv
            out = solve(prob, **opts)
            it, ok = out.iterations, out.converged
            if per_frame:
                it, ok = it.reshape(B, T).sum(1), ok.reshape(B, T).all(1)
            iters = iters + it
            conv = conv & ok
            return out.params

        if mode == "frame" and not warm_start:
            prob = _reshape(full, B * T)
            prob.init = start(prob)
            params = run(prob, True).reshape(B, T, -1)
        elif mode == "frame":
            params = self._warm_frames(full, start, run, B, T)
        else:
            frame_prob = _reshape(full, B * T)
            frame_prob.init = start(frame_prob)
            if not preoptimize:
                pre = frame_prob.init.reshape(B, T, -1)
            else:
                pre = run(frame_prob, True).reshape(B, T, -1)
            if mode == "sequence":
                full.init = pre
                full.temporal_weight = lam
                params = run(full)
            else:
                params = self._patches(full, pre, lam, patch_size, run, B, T)

        with torch.no_grad():
            out = sk(params)
            fl = frame_losses(full, params, positions=out.positions)
            full.init = params
            full.temporal_weight = lam if mode in ("patch", "sequence") else torch.zeros_like(lam)
            loss = problem_loss(full, params, frame_loss=fl)
        res = FitResult(params=params, angles=sk.params_to_angles(params),
                        local_rotations=out.local_rotations,
                        global_rotations=out.global_rotations, positions=out.positions,
                        frame_loss=fl, loss=loss, iterations=iters, converged=conv,
                        time_s=time.perf_counter() - t0, method=method, mode=mode,
                        joint_names=list(sk.joint_names), skeleton=sk)
        return _squeeze(res) if squeeze else res

    # ------------------------------------------------------------------ algorithms
    def _warm_frames(self, full: IKProblem, start, run, B: int, T: int) -> torch.Tensor:
        """Paper 1b: frames in order, each from its predecessor's solution (batched over B)."""
        sols: list[torch.Tensor] = []
        for t in range(T):
            prob = _slice(full, t, t + 1)
            prob.init = start(prob) if t == 0 else sols[-1].unsqueeze(1)
            sols.append(run(prob)[:, 0])
        return torch.stack(sols, dim=1)

    def _patches(self, full: IKProblem, pre: torch.Tensor, lam: torch.Tensor, m: int, run,
                 B: int, T: int) -> torch.Tensor:
        """Paper 2: patches of ``m`` frames, each stitched to the previous patch's last frame."""
        sols: list[torch.Tensor] = []
        for s in range(0, T, m):
            prob = _slice(full, s, min(s + m, T))
            prob.init = pre[:, s:s + m]
            prob.temporal_weight = lam
            if sols:
                prob.previous = sols[-1][:, -1]
                prob.previous_mask = torch.ones(B, dtype=torch.bool, device=pre.device)
            sols.append(run(prob))
        return torch.cat(sols, dim=1)

    # ------------------------------------------------------------------ input checks
    def _check_points(self, points, confidence):
        dtype = self.skeleton.lower.dtype
        if isinstance(points, np.ndarray):
            if not np.issubdtype(points.dtype, np.number):
                raise ValueError(f"points: expected a numeric array, got dtype {points.dtype}")
            kp = torch.as_tensor(np.asarray(points, dtype=np.float64)).to(dtype)
        elif torch.is_tensor(points):
            kp = points if points.is_floating_point() else points.to(dtype)
        else:
            raise ValueError(f"points: expected a tensor or array, got {type(points).__name__}")
        if kp.dim() not in (3, 4) or kp.shape[-1] != 3:
            raise ValueError(f"points: expected shape (T, K, 3) or (B, T, K, 3), got "
                             f"{tuple(kp.shape)}")
        if kp.numel() == 0:
            raise ValueError(f"points: empty input of shape {tuple(kp.shape)}")
        squeeze = kp.dim() == 3
        if squeeze:
            kp = kp.unsqueeze(0)
        finite = torch.isfinite(kp).all(-1)
        if not bool(finite.any()):
            raise ValueError("points: no finite keypoint (all NaN or inf)")
        empty = ~finite.any(-1)
        if bool(empty.any()):
            b, t = (int(x) for x in empty.nonzero()[0])
            raise ValueError(f"points: frame {t} of sequence {b} has no finite keypoint")
        conf = None
        if confidence is not None:
            conf = torch.as_tensor(confidence).to(kp)
            if squeeze:
                conf = conf.unsqueeze(0)
            if conf.shape != kp.shape[:-1]:
                raise ValueError(f"confidence: expected shape {tuple(kp.shape[:-1])}, got "
                                 f"{tuple(conf.shape)}")
        return kp, conf, squeeze


def _slice(p: IKProblem, a: int, b: int) -> IKProblem:
    return IKProblem(skeleton=p.skeleton, local_pairs=p.local_pairs, global_pairs=p.global_pairs,
                     target_local=p.target_local[:, a:b], target_global=p.target_global[:, a:b],
                     weight_local=p.weight_local[:, a:b], weight_global=p.weight_global[:, a:b],
                     init=p.init[:, a:b], temporal_weight=torch.zeros_like(p.temporal_weight))


def _reshape(p: IKProblem, n: int) -> IKProblem:
    """All frames as ``n`` independent one-frame problems."""
    def r(x: torch.Tensor) -> torch.Tensor:
        return x.reshape((n, 1) + x.shape[2:])

    return IKProblem(skeleton=p.skeleton, local_pairs=p.local_pairs, global_pairs=p.global_pairs,
                     target_local=r(p.target_local), target_global=r(p.target_global),
                     weight_local=r(p.weight_local), weight_global=r(p.weight_global),
                     init=r(p.init), temporal_weight=p.init.new_zeros(n))


def _squeeze(res: FitResult) -> FitResult:
    for name in ("params", "angles", "local_rotations", "global_rotations", "positions",
                 "frame_loss", "loss", "iterations", "converged"):
        setattr(res, name, getattr(res, name)[0])
    return res
