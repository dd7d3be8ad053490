"""``KinePoseLayer``: the constrained fit as a differentiable layer (training use).

``KinePose.fit`` is the inference use; the layer runs the same code path (``fit`` ->
``build_problem`` -> ``solve_lm``) under ``no_grad`` on a smooth objective (see
:mod:`kinepose_torch.ik.implicit`) to a tight tolerance, and attaches gradients to its
answer theta* by one of:

* ``backward="implicit"`` (default): the implicit function theorem at theta* — one
  block-tridiagonal solve with the exact Hessian of the objective over the free parameters,
  then one double backward for the mixed derivative (O(T), no iteration history kept);
* ``backward="unroll"``: autograd through ``unroll_steps`` damped Gauss-Newton steps of the
  LM taken from theta* (theseus' "truncated"; tends to the implicit gradient as the steps
  grow, memory grows with them);
* ``backward="none"``: theta* is a constant (no gradient to the inputs through the solve).
"""

from __future__ import annotations

import dataclasses
import time

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from ..core.skeleton import Skeleton
from ..keypoints.formats import KeypointFormat
from .fitter import KinePose
from .implicit import (
    SmoothObjective,
    default_ridge,
    free_mask,
    implicit_solve,
    newton_polish,
    smooth_objective,
)
from .objective import frame_losses, problem_loss
from .options import BACKWARDS, LAYER_MODES, FitOptions, LayerOptions, LMOptions
from .result import FitResult
from .threads import torch_threads

__all__ = ["KinePoseLayer", "BACKWARDS", "LAYER_MODES"]



class _Spec:
    """What the backward needs to rebuild the objective from (leaf copies of) the inputs."""

    def __init__(self, layer: KinePoseLayer, theta: torch.Tensor, has_conf: bool, fmt,
                 hess: tuple[torch.Tensor, torch.Tensor] | None):
        self.layer, self.theta, self.has_conf, self.fmt = layer, theta, has_conf, fmt
        self.hess = hess  # Hessian blocks of the forward's last Newton step (reused)

    def objective(self, points: torch.Tensor, confidence: torch.Tensor | None
                  ) -> SmoothObjective:
        return self.layer._objective(points, confidence, self.theta, self.fmt)


class _ImplicitSolution(torch.autograd.Function):
    """theta* -> theta* with the implicit-function-theorem vector-Jacobian product."""

    @staticmethod
    def forward(ctx, theta, spec: _Spec, *inputs):
        ctx.spec = spec
        ctx.save_for_backward(theta, *inputs)
        return theta.clone()

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):
        theta, *inputs = ctx.saved_tensors
        spec: _Spec = ctx.spec
        need = ctx.needs_input_grad[2:]
        layer = spec.layer
        n_data = 2 if spec.has_conf else 1
        with torch.enable_grad(), torch_threads(layer.num_threads):
            leaves = [x.detach().requires_grad_(bool(nd)) for x, nd in
                      zip(inputs[:n_data], need[:n_data], strict=True)]
            params = list(inputs[n_data:])  # the skeleton's own Parameters (leaves)
            obj = spec.objective(leaves[0], leaves[1] if spec.has_conf else None)
            th = theta.detach().requires_grad_(True)
            diag, upper = spec.hess if spec.hess is not None else obj.hessian(th, layer.hessian)
            free = free_mask(obj.skeleton, theta).reshape(obj.nb, obj.mp, -1)
            w = implicit_solve(diag, upper, grad.reshape(obj.nb, obj.mp, -1).to(diag), free,
                               layer._ridge(theta.dtype))
            g = torch.autograd.grad(obj.value(th).sum(), th, create_graph=True)[0]
            wrt = [x for x, nd in zip(leaves + params, need, strict=True) if nd]
            s = (g.reshape(w.shape) * w).sum()
            got = list(torch.autograd.grad(s, wrt, allow_unused=True)) if wrt else []
        out = []
        for nd in need:
            gx = got.pop(0) if nd else None
            out.append(None if gx is None else -gx)
        return (None, None, *out)


class KinePoseLayer(nn.Module):
    """The KinePose fit as a differentiable layer: keypoints in, constrained joint rotations out.

    Args:
        skeleton: The chain (a submodule: its learnable offsets, if any, are this layer's
            parameters and get gradients through the fit).
        options: :class:`~kinepose_torch.ik.options.LayerOptions` (mode, backward, lambda,
            Hessian, LM tolerance and cap, ridge, Newton steps, start, threads).
        keypoint_format: Layout of the input keypoints (default: the skeleton's).
        mode, backward, temporal_weight: Override the fields of ``options``.
    Raises:
        OptionsError: an invalid option (a ``ValueError`` naming it).
    """

    def __init__(self, skeleton: Skeleton, options: LayerOptions | None = None, *,
                 keypoint_format: str | KeypointFormat | None = None, mode: str | None = None,
                 backward: str | None = None, temporal_weight: float | None = None):
        super().__init__()
        given = {k: v for k, v in (("mode", mode), ("backward", backward),
                                   ("temporal_weight", temporal_weight)) if v is not None}
        opts = LayerOptions.from_kwargs(options, where="KinePoseLayer", **given)
        self.options = opts
        self.skeleton = skeleton
        self.keypoint_format = keypoint_format or skeleton.config.keypoint_format or "h36m17"
        # one fitter for every call (a tuple: not a second registration of the skeleton)
        self._fitters = (KinePose(skeleton, self.keypoint_format),)
        self.mode, self.backward, self.hessian = opts.mode, opts.backward, opts.hessian
        self.temporal_weight = opts.resolved_temporal_weight
        self.unroll_steps, self.tol, self.max_iter = opts.unroll_steps, opts.tol, opts.max_iter
        self.ridge, self.init, self.num_threads = opts.ridge, opts.init, opts.num_threads
        self.newton_steps = opts.newton_steps

    def _ridge(self, dtype: torch.dtype) -> float:
        return default_ridge(dtype) if self.ridge is None else float(self.ridge)

    def _fitter(self) -> KinePose:
        return self._fitters[0]

    def _objective(self, points: torch.Tensor, confidence: torch.Tensor | None,
                   theta: torch.Tensor, fmt) -> SmoothObjective:
        """The smooth objective from ``(B, T, K, 3)`` points (differentiable in them)."""
        kp, conf, names = self._fitter().canonical_keypoints(points, confidence, fmt)
        targets = self.skeleton.target_indices(names).to(kp.device)
        return smooth_objective(self.skeleton, kp, targets, conf, theta, self.temporal_weight)

    def forward(self, points: torch.Tensor, confidence: torch.Tensor | None = None,
                keypoint_format: str | KeypointFormat | list[str] | None = None) -> FitResult:
        """Fit, keeping the autograd graph from the result to ``points`` / ``confidence``.

        Args:
            points: ``(T, K, 3)`` or ``(B, T, K, 3)`` keypoints (skeleton axes, any scale;
                NaN = missing, with zero gradient).
            confidence: optional ``(T, K)`` / ``(B, T, K)`` weights in [0, 1].
            keypoint_format: overrides the layer's.
        Returns:
            :class:`~kinepose_torch.ik.fitter.FitResult` (``params``, ``angles``,
            ``local_rotations``, ``global_rotations``, ``positions``, ``frame_loss``,
            ``loss``) whose tensors are differentiable w.r.t. the inputs (and the skeleton's
            learnable offsets), except with ``backward="none"``.
        Raises:
            ValueError: bad shapes or options (as ``KinePose.fit``).
        """
        if not torch.is_tensor(points):
            raise ValueError(f"points: expected a torch.Tensor, got {type(points).__name__}")
        with torch_threads(self.num_threads):
            return self._forward(points, confidence, keypoint_format)

    def _forward(self, points, confidence, keypoint_format) -> FitResult:
        t0 = time.perf_counter()
        fitter = self._fitter()
        kp4, conf4, lead = fitter.check_points(points, confidence)
        fmt = keypoint_format or self.keypoint_format
        eps = torch.finfo(kp4.dtype).eps
        tol = self.tol if self.tol is not None else 1e-10
        steps = self.newton_steps if self.newton_steps is not None else (2 if eps < 1e-10 else 1)
        with torch.no_grad():
            seq = self.mode == "sequence"
            fit = FitOptions(mode=self.mode, method="lm",
                             temporal_weight=self.temporal_weight if seq else None,
                             init=self.init, num_threads=self.num_threads,
                             preoptimize=False if seq else None,
                             temporal="paper", root_temporal="vector")  # the smooth terms
            res = fitter.fit(kp4.detach(), keypoint_format=fmt, options=fit,
                             solver_options=LMOptions(max_iter=self.max_iter, robust=0, tol=tol),
                             confidence=None if conf4 is None else conf4.detach())
        theta_star = res.params.detach()
        with torch.no_grad():
            plain = self._objective(kp4.detach(), None if conf4 is None else conf4.detach(),
                                    theta_star, fmt)
            theta_star, hess = newton_polish(plain, theta_star, steps, self.hessian,
                                             self._ridge(kp4.dtype))
        obj = self._objective(kp4, conf4, theta_star, fmt)
        params = [p for p in self.skeleton.parameters() if p.requires_grad]
        needs = kp4.requires_grad or (conf4 is not None and conf4.requires_grad) or bool(params)
        if self.backward == "none" or not (needs and torch.is_grad_enabled()):
            theta = theta_star
        elif self.backward == "implicit":
            spec = _Spec(self, theta_star, conf4 is not None, fmt, hess)
            inputs = [kp4] + ([conf4] if conf4 is not None else []) + params
            theta = _ImplicitSolution.apply(theta_star, spec, *inputs)
        else:
            free = free_mask(self.skeleton, theta_star)
            theta = theta_star
            for _ in range(self.unroll_steps):
                theta = obj.gauss_newton_step(theta, free, self._ridge(kp4.dtype))
        sk = self.skeleton
        out = sk(theta)
        prob = obj.problem
        fl = frame_losses(prob, theta, positions=out.positions)
        loss = problem_loss(prob, theta, frame_loss=fl)

        def shaped(x: torch.Tensor, tail: int) -> torch.Tensor:
            return x.reshape(lead + tuple(x.shape[x.dim() - tail:]) if tail else lead)

        return dataclasses.replace(
            res, params=shaped(theta, 2), angles=shaped(sk.params_to_angles(theta), 3),
            local_rotations=shaped(out.local_rotations, 4),
            global_rotations=shaped(out.global_rotations, 4), positions=shaped(out.positions, 3),
            frame_loss=shaped(fl, 1), loss=shaped(loss, 0), time_s=time.perf_counter() - t0,
            skeleton=sk)

    def plausibility_loss(self, points: torch.Tensor, confidence: torch.Tensor | None = None
                          ) -> torch.Tensor:
        """:func:`~kinepose_torch.ik.objective.plausibility_loss` with this layer:
        ``(T,)`` / ``(B, T)`` radians, differentiable through the fit."""
        from .objective import plausibility_loss

        return plausibility_loss(points, self, confidence)

    def extra_repr(self) -> str:
        return (f"mode={self.mode!r}, backward={self.backward!r}, hessian={self.hessian!r}, "
                f"temporal_weight={self.temporal_weight}")
