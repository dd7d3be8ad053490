"""Online (streaming) IK: :class:`KinePoseStream`, one frame in, one frame out.

Each :meth:`KinePoseStream.step` appends the newest frame to a sliding window of the last
``window`` frames (default ``lag + 1``: the frames not yet returned) and solves that window
as one temporal LM problem (the offline ``mode="sequence"`` objective restricted to the
window), stitched to the frozen answer of the frame just before it (the paper's patch
stitching, Fig. 5). The temporal term is causal: only past frames and the newest one enter.
With ``lag = L > 0`` the frame returned is ``t - L``, refined by the ``L`` frames after it
(a fixed-lag smoother). New frames start from the previous frame's answer (warm start; the
analytic initialisation for the first frame and after a reset), the window's other frames
from their last estimates, so few iterations suffice.

The past carries what the keypoints do not determine, a straight limb's twist:

* the frozen frame's prior is extrapolated: the last frozen frame moved on by
  ``extrapolate`` times its last step, so a twist keeps turning through a straight phase as
  it did before it;
* lambda adapts to the keypoints' noise, estimated online as the lower quartile of the
  newest frames' fit error over the last ``history`` steps: ``clean_temporal_weight`` (small:
  at lag 0 a temporal term only lags an observed joint, while any lambda > 0 holds an
  unobserved twist) on keypoints that the chain fits exactly, towards ``temporal_weight`` on
  noisy ones; the extrapolation fades with the noise in the same way;
* a newest frame that fits worse than the recent floor of the fit error (a limb bending
  out of a straight phase with the twist of another basin) is compared with the analytic
  start, both polished as frame fits (on clean-fitting keypoints); where that basin fits
  clearly better, the window (the frames not yet returned) restarts from it, cut from the
  frozen past.

``temporal_weight`` is scaled as in :meth:`~kinepose_torch.ik.fitter.KinePose.fit`, by the
motion scale of the recent past (:func:`~kinepose_torch.ik.objective.motion_scale` over the
last ``history`` frames). Missing keypoints (NaN) get weight 0 as offline; a frame without
any finite keypoint (a dropped detection) is carried by the temporal term alone (it holds
the previous answer; the rest pose if nothing came before).

Webcam loop (any lifter producing ``(17, 3)`` H36M-17 points per frame)::

    stream = kp.KinePoseStream(kp.load_skeleton(), lag=2)
    while True:
        points = lifter(camera.read())          # (17, 3), NaN where not detected
        out = stream.step(points)               # None for the first `lag` frames
        if out is not None:
            render(out.frame, out.global_rotations)   # the frame t - lag
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque

import numpy as np
import torch

from ..core.pose import Pose
from ..core.skeleton import Skeleton
from ..keypoints.formats import KeypointFormat
from .fast_eval import forward_nograd
from .fitter import REFERENCE_SPEED, KinePose
from .initialization import analytic_init
from .objective import frame_losses, keypoint_directions
from .options import LMOptions, StreamOptions
from .problem import IKProblem
from .result import FitResult, StreamResult, build_fit_result, tally_solves
from .solvers.lm import solve_lm
from .stream_stats import RecentPast
from .threads import torch_threads

__all__ = ["KinePoseStream", "StreamResult"]


class KinePoseStream:
    """Causal, fixed-lag IK of keypoint streams, one frame per :meth:`step`.

    Args:
        skeleton: The chain (its dtype and device are used for every frame).
        options: :class:`~kinepose_torch.ik.options.StreamOptions` (lag, window, lambda, LM
            iterations and IRLS rounds per step, motion-scale history, threads, root step).
            A larger window is smoother and slower (cost ~ window x iterations).
        lag: Frames of delay ``L >= 0``: :meth:`step` at frame ``t`` returns frame ``t - L``
            (overrides ``options.lag``).
        keypoint_format: Layout of the points (default: the skeleton's, ``"h36m17"``).
        temporal_weight: lambda of Eq. 10 on noisy keypoints, motion-scaled as offline
            (overrides ``options.temporal_weight``, default 0.5, the sequence mode's); on
            keypoints that the chain fits exactly the stream moves towards
            ``options.clean_temporal_weight`` (``StreamOptions(noise_level=None)``: this
            lambda at any noise).
    Raises:
        OptionsError: ``lag < 0``, ``window < lag + 1`` or a bad option (a ``ValueError``
            naming it).
    """

    def __init__(self, skeleton: Skeleton, options: StreamOptions | None = None, *,
                 lag: int | None = None, keypoint_format: str | KeypointFormat | None = None,
                 temporal_weight: float | None = None):
        given = {k: v for k, v in (("lag", lag), ("temporal_weight", temporal_weight))
                 if v is not None}
        opts = StreamOptions.from_kwargs(options, where="KinePoseStream", **given)
        self.options = opts
        self.root_temporal = opts.root_temporal
        self.model = KinePose(skeleton, keypoint_format)
        self.skeleton = skeleton
        self.lag, self.window, self.history = opts.lag, opts.resolved_window, opts.history
        self.temporal_weight = float(opts.temporal_weight)
        self.solver_options = LMOptions(max_iter=opts.max_iter, robust=opts.robust,
                                        robust_iter=opts.robust_iter)
        self.num_threads = opts.num_threads
        self.switch = 0.02  # rad of L_frame: analytic start instead of the warm one
        self._targets: tuple[torch.Tensor, torch.Tensor] | None = None  # keypoint pairs
        self.reset()

    def reset(self) -> None:
        """Forget every frame (the next step is frame 0, any batch size)."""
        self._t = 0
        self._batch: int | None = None
        self._data: deque = deque()  # per window frame: (tl, tg, wl, wg), each (B, 1, ...)
        self._x: torch.Tensor | None = None  # (B, n, P) estimates of the window frames
        self._anchor: torch.Tensor | None = None  # (B, P) frozen frame before the window
        self._anchor_link: torch.Tensor | None = None  # (B,) temporal link anchor -> window
        self._anchor_step: torch.Tensor | None = None  # (B, P) the anchor's last step
        self._link = torch.zeros(0, 0, dtype=torch.bool)  # (B, n-1) links inside the window
        # motion scale, fit error and its floor over the last `history` steps
        self._past = RecentPast(self.history)
        # (B,) iterations, converged, worst stop code over every solve (run's result)
        self._tally: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    @property
    def frames_seen(self) -> int:
        """Frames stepped since the last reset."""
        return self._t

    @property
    def fit_error(self) -> torch.Tensor:
        """The keypoints' recent fit error, rad of ``L_frame``: the lower quartile over the
        newest frames of the last ``history`` steps (``()``, or ``(B,)`` for a batch; 0
        before the second frame). About 0 on keypoints that the chain fits exactly, ~0.005
        per mm of noise on an adult; it sets lambda (``clean_temporal_weight`` to
        ``temporal_weight``)."""
        e = self._recent_error()
        return e[0] if getattr(self, "_single", True) else e

    @property
    def temporal_weight_now(self) -> torch.Tensor:
        """lambda of the next step before the motion scale (``()`` or ``(B,)``)."""
        w = self._weight()
        return w[0] if getattr(self, "_single", True) else w

    def step(self, points, confidence=None) -> StreamResult | None:
        """Add one frame; return frame ``t - lag`` (``None`` while ``t < lag``).

        Args:
            points: ``(K, 3)`` one stream's keypoints or ``(B, K, 3)`` for ``B`` streams
                (tensor or array; NaN = missing). ``B`` is fixed until :meth:`reset`.
            confidence: optional ``(K,)`` / ``(B, K)`` weights in [0, 1].
        Returns:
            :class:`StreamResult` of frame ``t - lag`` (leading dim ``B`` for a batch).
        Raises:
            ValueError: bad shape, or a batch size other than the stream's.
        """
        with torch_threads(self.num_threads), torch.no_grad():
            return self._step(points, confidence)

    def flush(self) -> list[StreamResult]:
        """The last ``lag`` frames (not yet returned), as refined as they get; the stream
        then holds no pending frame (step on to continue)."""
        if self._x is None:
            return []
        n = self._x.shape[1]
        first = max(self._t - self.lag, 0)
        out = [self._result(first + i, n - (self._t - first) + i)
               for i in range(self._t - first)]
        return out

    def run(self, points, confidence=None) -> FitResult:
        """Stream a whole clip ``(T, K, 3)`` (or ``(B, T, K, 3)``) through :meth:`step` and
        :meth:`flush` from a reset, as an offline :class:`~kinepose_torch.ik.fitter.FitResult`
        (``mode="online"``; for files and parity tests). Resets the stream first and leaves
        it holding the clip's end."""
        t0 = time.perf_counter()
        kp = torch.as_tensor(np.asarray(points, dtype=np.float64) if isinstance(
            points, np.ndarray) else points)
        if kp.dim() not in (3, 4) or kp.shape[-1] != 3:
            raise ValueError(f"points: expected (T, K, 3) or (B, T, K, 3), got "
                             f"{tuple(kp.shape)}")
        conf = None if confidence is None else torch.as_tensor(confidence)
        self.reset()
        outs = []
        for t in range(kp.shape[-3]):
            r = self.step(kp[..., t, :, :], None if conf is None else conf[..., t, :])
            if r is not None:
                outs.append(r)
        outs += self.flush()
        single = kp.dim() == 3

        def cat(name: str) -> torch.Tensor:  # (B, T, ...), B = 1 for one stream
            x = torch.stack([getattr(o, name) for o in outs], 0 if single else 1)
            return x[None] if single else x

        fl = cat("frame_loss")
        pose = Pose(local_rotations=cat("local_rotations"),
                    global_rotations=cat("global_rotations"), positions=cat("positions"))
        tally = self._tally or tally_solves((), fl.shape[0], fl.device)
        return build_fit_result(self.skeleton, cat("params"), pose, fl, fl.mean(-1), tally,
                                lead=() if single else (fl.shape[0],), started=t0,
                                method="lm", mode="online", solver_options=self.solver_options)

    # ------------------------------------------------------------------ internals
    def _step(self, points, confidence) -> StreamResult | None:  # noqa: C901
        sk = self.skeleton
        dt, dev = sk.lower.dtype, sk.lower.device
        kp = torch.as_tensor(np.asarray(points, dtype=np.float64) if isinstance(
            points, np.ndarray) else points).to(device=dev, dtype=dt)
        single = kp.dim() == 2
        if kp.dim() not in (2, 3) or kp.shape[-1] != 3:
            raise ValueError(f"points: expected (K, 3) or (B, K, 3), got {tuple(kp.shape)}")
        kp = kp[None] if single else kp
        b = kp.shape[0]
        if self._batch is None:
            self._batch, self._single = b, single
        elif b != self._batch:
            raise ValueError(f"points: the stream has batch {self._batch}, got {b} "
                             "(call reset() to change it)")
        conf = None
        if confidence is not None:
            conf = torch.as_tensor(confidence).to(kp)
            conf = conf[None] if single else conf
            if conf.shape != kp.shape[:-1]:
                raise ValueError(f"confidence: expected {tuple(kp.shape[:-1])}, got "
                                 f"{tuple(conf.shape)}")
        kp, conf, names = self.model.canonical_keypoints(kp, conf, None)
        if self._targets is None:
            tix = sk.target_indices(names)  # ValueError where a loss vector lacks a target
            self._targets = (tix[sk.local_pairs], tix[sk.global_pairs])
        tl, tg, wl, wg = keypoint_directions(kp[:, None], *self._targets,
                                             None if conf is None else conf[:, None])
        prob = IKProblem(skeleton=sk, local_pairs=sk.local_pairs, global_pairs=sk.global_pairs,
                         target_local=tl, target_global=tg, weight_local=wl, weight_global=wg,
                         init=sk.rest_params((b, 1), dt, dev),
                         temporal_weight=kp.new_zeros(b))
        self._data.append((tl, tg, wl, wg))
        self._past.add_directions(tl[:, 0])
        has_data = (prob.weight_local.sum((1, 2)) + prob.weight_global.sum((1, 2))) > 0

        def analytic() -> torch.Tensor:
            return analytic_init(sk, prob.target_local, prob.weight_local, prob.target_global,
                                 prob.weight_global)[:, 0]

        if self._x is None:
            new = torch.where(has_data[:, None], analytic(), sk.rest_params((b,), dt, dev))
            self._x = new[:, None]
            self._link = torch.zeros(b, 0, dtype=torch.bool, device=dev)
        else:  # warm start
            self._x = torch.cat([self._x, self._x[:, -1:]], 1)
            self._link = torch.cat([self._link, torch.ones(b, 1, dtype=torch.bool, device=dev)], 1)
        if self._x.shape[1] > self.window:  # the oldest frame leaves: it becomes the anchor
            old, old_link = self._anchor, self._anchor_link
            self._anchor = self._x[:, 0]
            if old is not None and old_link is not None:  # (no step across a cut link)
                self._anchor_step = (self._anchor - old) * old_link[:, None].to(old.dtype)
            self._anchor_link = self._link[:, 0]
            self._x, self._link = self._x[:, 1:], self._link[:, 1:]
            self._data.popleft()
        x = self._solve(self._x)
        if self._x.shape[1] > 1 or self._anchor is not None:
            # the past in another basin (a straight limb's twist, now bent: the warm-started
            # answer fits clearly worse than the analytic start): restart the window from
            # the (polished) analytic start of the newest frame
            prob = dataclasses.replace(prob, init=x[:, -1:])
            fl_new = frame_losses(prob, prob.init)[:, 0]
            # a fit error above its recent floor (real data: the noise level, not 0) is
            # suspect; the floor rises slowly, so a frame stuck in another basin stays so
            suspect = self._past.above_floor(fl_new, has_data, 0.5 * self.switch)
            switch, fit_err = suspect, fl_new
            if bool(suspect.any()):  # only then the (costlier) analytic start
                new = analytic()
                prob = dataclasses.replace(prob, init=torch.stack([x[:, -1], new], 1))
                rows = torch.nonzero(suspect & (self._noisiness() < 0.5)).flatten()
                if rows.numel():
                    # those rows' two starts as frame fits, on clean-fitting keypoints:
                    # compare basins, not the temporal term's pull (which a noisy frame
                    # always fits worse)
                    polished = solve_lm(_expand(prob.select(rows), 2), self.solver_options)
                    self._count(polished, rows, b)
                    init = prob.init.clone()
                    init[rows] = polished.params
                    prob = dataclasses.replace(prob, init=init)
                    new = init[:, 1]
                fl = frame_losses(_expand(prob, 2), prob.init)
                switch = (fl[:, 0] > fl[:, 1] + self.switch) & suspect
                fit_err = torch.where(suspect, torch.minimum(fl[:, 0], fl[:, 1]), fl_new)
            if bool(switch.any()):
                # the whole window (the frames not yet returned) restarts in the new basin,
                # still linked inside, cut from the frozen past in the other one
                self._x = torch.where(switch[:, None, None], new[:, None], x)
                if self._anchor_link is not None:
                    self._anchor_link = self._anchor_link & ~switch
                x = self._solve(self._x, torch.nonzero(switch).flatten())
            self._past.add_fit_error(fit_err, has_data)
        self._x = x
        t = self._t
        self._t += 1
        if t < self.lag:
            return None
        return self._result(t - self.lag, self._x.shape[1] - 1 - self.lag)

    def _solve(self, x: torch.Tensor, rows: torch.Tensor | None = None) -> torch.Tensor:
        """Solve the window from ``x (B, n, P)``; the window's answer ``(B, n, P)`` (only the
        batch rows ``rows`` solved, if given; the others keep ``x``)."""
        sk = self.skeleton
        tl, tg, wl, wg = [torch.cat(list(parts), 1) for parts in zip(*self._data, strict=True)]
        b, n = x.shape[:2]
        lam = self._weight() * REFERENCE_SPEED / self._past.motion_scale(x)
        if n == 1 and self._anchor is None:
            lam = torch.zeros_like(lam)
        tw = None
        if n > 1 and not bool(self._link.all()):
            tw = self._link.to(tl.dtype)[..., None].expand(b, n - 1, sk.num_joints)
        prob = IKProblem(skeleton=sk, local_pairs=sk.local_pairs, global_pairs=sk.global_pairs,
                         target_local=tl, target_global=tg, weight_local=wl, weight_global=wg,
                         init=x, temporal_weight=lam, previous=self._prior(),
                         previous_mask=self._anchor_link, temporal_weights=tw,
                         root_temporal=self.root_temporal)
        out = solve_lm(prob if rows is None else prob.select(rows), self.solver_options)
        if rows is None:
            self._tally = tally_solves((out,), b, out.params.device, start=self._tally)
            return out.params
        self._count(out, rows, b)
        res = x.clone()
        res[rows] = out.params
        return res

    def _count(self, solved, rows: torch.Tensor, batch: int) -> None:
        """Add a solve of the batch rows ``rows`` to the run's tally (the other rows' is
        untouched: a stream's answer and tally do not depend on its batch-mates)."""
        dev = solved.params.device
        it, conv, code = self._tally or tally_solves((), batch, dev)
        sub = tally_solves((solved,), rows.numel(), dev)
        it, conv, code = it.clone(), conv.clone(), code.clone()
        it[rows] += sub[0]
        conv[rows] &= sub[1]
        code[rows] = torch.maximum(code[rows], sub[2])
        self._tally = (it, conv, code)

    def _prior(self) -> torch.Tensor | None:
        """The frozen past's prior for the window's first frame ``(B, P)``: the anchor, moved
        on by ``extrapolate`` x its last step (a straight limb's twist keeps turning)."""
        a = self._anchor
        if a is None or self._anchor_step is None or self.options.extrapolate == 0:
            return a
        k = self.options.extrapolate * (1.0 - self._noisiness())
        return self.skeleton.clamp_params(a + k[:, None] * self._anchor_step)

    def _noisiness(self) -> torch.Tensor:
        """``(B,)`` in [0, 1): ``e / (e + noise_level)`` of the recent fit error ``e`` (the
        median ``L_frame`` of the newest frames over the last ``history`` steps): 0 where the
        keypoints fit the chain exactly, towards 1 on noisy keypoints."""
        lvl = self.options.noise_level
        if lvl is None:
            return torch.ones_like(self._recent_error())
        e = self._recent_error()
        return e / (e + lvl)

    def _recent_error(self) -> torch.Tensor:
        """``(B,)`` :meth:`RecentPast.fit_error` (rad)."""
        return self._past.fit_error(1 if self._batch is None else self._batch,
                                    self.skeleton.lower)

    def _weight(self) -> torch.Tensor:
        """``(B,)`` lambda before the motion scale: ``clean_temporal_weight`` on exact
        keypoints, towards ``temporal_weight`` on noisy ones (:meth:`_noisiness`)."""
        lo, hi = self.options.clean_temporal_weight, self.temporal_weight
        if lo is None:
            lo = hi
        return lo + (hi - lo) * self._noisiness()

    def _result(self, frame: int, pos: int) -> StreamResult:
        sk = self.skeleton
        if self._x is None:
            raise RuntimeError("KinePoseStream: no frame stepped yet")
        x = self._x[:, pos]
        out = forward_nograd(sk, x)
        tl, tg, wl, wg = self._data[pos]
        prob = IKProblem(skeleton=sk, local_pairs=sk.local_pairs, global_pairs=sk.global_pairs,
                         target_local=tl[:, 0], target_global=tg[:, 0], weight_local=wl[:, 0],
                         weight_global=wg[:, 0], init=x, temporal_weight=x.new_zeros(x.shape[0]))
        fl = frame_losses(prob, x, positions=out.positions)

        def one(t: torch.Tensor) -> torch.Tensor:  # a single stream: no batch dim
            return t[0] if self._single else t

        return StreamResult(frame=frame, params=one(x), angles=one(sk.params_to_angles(x)),
                            local_rotations=one(out.local_rotations),
                            global_rotations=one(out.global_rotations),
                            positions=one(out.positions), frame_loss=one(fl))


def _expand(p: IKProblem, n: int) -> IKProblem:
    """A one-frame problem's targets repeated over its ``n`` candidate frames (``p.init``
    ``(B, n, P)``), as independent frames (no temporal term)."""
    def r(x: torch.Tensor) -> torch.Tensor:
        return x.expand((x.shape[0], n) + x.shape[2:])

    return IKProblem(skeleton=p.skeleton, local_pairs=p.local_pairs, global_pairs=p.global_pairs,
                     target_local=r(p.target_local), target_global=r(p.target_global),
                     weight_local=r(p.weight_local), weight_global=r(p.weight_global),
                     init=p.init, temporal_weight=p.init.new_zeros(p.init.shape[0]))
