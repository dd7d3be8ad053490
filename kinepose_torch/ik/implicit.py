"""The smooth objective of :class:`~kinepose_torch.ik.layer.KinePoseLayer` and its gradients.

The layer minimises (with :func:`~kinepose_torch.ik.solvers.lm.solve_lm`, ``robust=0``) the
least-squares objective of the LM solver, summed over the ``nb`` independent problems:

    f(theta, x) = sum_frames sum_v  sw_v^2 |u_v(theta) - t_v(x)|^2
                + sum_b c2_b sum_m |angles(theta_{m+1}) - angles(theta_m)|^2

``u_v`` the unit chain vector of loss vector ``v`` (FK), ``t_v`` the unit keypoint vector,
``sw_v^2 = w_v / (M sum_group w)`` its confidence weight, ``c2 = lambda / (M - 1)`` with
lambda motion-scaled (:func:`~kinepose_torch.ik.objective.motion_scale`, differentiated: a
function of the input like the targets). It is smooth: the chordal distance ``|u - t|^2 = 2 -
2 cos`` and the quadratic temporal term (the inference fit's IRLS rounds — the L1 sum of
angles and Huber temporal weights — are non-smooth, so the layer does not run them).

At a minimiser theta*(x) with free variables F (interior of the ROM box; variables on a
bound and fixed DOFs stay put), the implicit function theorem gives, for an upstream gradient
``g = dL/dtheta*``:

    H_FF w = g_F,   w_bound = 0,   dL/dx = -d/dx [ grad_theta f(theta*, x) . w ]

``H`` is the Hessian of f in the parameters. The root's parameters are its rotation vector,
a chart of SO(3) around theta* (at a stationary point the Hessian transforms as a tensor, so
this equals the tangent-space solve mapped through the chart's Jacobian). The data term is
per frame (block diagonal, :func:`data_hessian`: ``torch.func`` Hessians of every frame at
once) and the temporal term is exactly quadratic in the parameters (``angles`` is linear in
them), so H is block-tridiagonal over frames and one :func:`~.solvers.blocktri.blocktri_solve`
gives ``w`` in O(T). The mixed derivative is one double backward through f.

A straight limb's twist leaves every loss vector unchanged: a (near) zero eigenvalue of H
(in frame mode; in sequence mode only when the limb is straight in every frame). A ridge
``ridge * mean(diag H)`` (like the LM's damping floor) keeps the solve defined and bounds the
gradient along such a direction; it is not zero there (rounding, or a limb only almost
straight, leaves a small mixed derivative that the solve amplifies), see the README.
"""

from __future__ import annotations

import dataclasses

import torch

from ..core.rotations import rotvec_to_rotmat_smooth
from ..core.skeleton import Skeleton
from .fitter import REFERENCE_SPEED
from .objective import motion_scale
from .options import HESSIANS
from .problem import IKProblem, build_problem
from .solvers.blocktri import blocktri_solve
from .solvers.lm.jacobian import root_jinv
from .solvers.lm.setup import LMSetup

__all__ = ["SmoothObjective", "smooth_objective", "free_mask", "implicit_solve",
           "newton_polish", "default_ridge", "HESSIANS"]



def default_ridge(dtype: torch.dtype) -> float:
    """Relative ridge of the backward solve: ``1e-12`` (float64), ``1e-6`` (float32).

    Its bias on the gradient is about ``ridge * mean(diag H) / lambda_min(H)``: 1e-8 gave
    2e-6 relative error against finite differences on noisy kinepose19 frames (smallest
    eigenvalue 3e-4 of a mean diagonal ~1), 1e-12 gave 2e-7 (the finite-difference floor).
    """
    return 1e-12 if dtype == torch.float64 else 1e-6


class SmoothObjective:
    """f(theta, x) of the module doc for one :class:`~kinepose_torch.ik.problem.IKProblem`.

    The weights come from :class:`~kinepose_torch.ik.solvers.lm.LMSetup` (the LM's own), so
    f is exactly the cost the forward's LM minimised; they carry the problem's autograd graph
    (to keypoints, confidences and the skeleton's learnable offsets).

    Args:
        problem: ``B`` problems of ``M`` frames; ``init`` gives the shape ``(B, M, P)``.
    """

    def __init__(self, problem: IKProblem):
        unsupported = {"soft_rom": problem.soft_rom > 0,
                       "previous": problem.previous is not None,
                       "temporal_weights": problem.temporal_weights is not None,
                       "root_temporal='relative'": problem.root_temporal == "relative"
                       and problem.skeleton.joint_types[0] == "root"
                       and bool((problem.temporal_weight > 0).any())}
        bad = [name for name, on in unsupported.items() if on]
        if bad:
            raise ValueError(f"SmoothObjective: the layer's objective has no {', '.join(bad)} "
                             "(hard ROMs, no previous frame, uniform temporal weights, "
                             "root_temporal='vector')")
        self.problem = problem
        self.setup = setup = LMSetup(problem)
        sk = problem.skeleton
        self.skeleton: Skeleton = sk
        self.pairs = setup.layout.pairs
        b, m, p_n = problem.init.shape
        self.shape = (b, m, p_n)
        self.nb, self.mp = setup.num_problems, setup.frames_per_problem
        idx = sk.param_index.reshape(-1)
        counts = torch.zeros(p_n + 1, dtype=problem.init.dtype, device=idx.device)
        counts.index_add_(0, idx, torch.ones_like(idx, dtype=counts.dtype))
        self.counts = counts[:p_n].to(problem.init.device)  # diag(S^T S): owners per param
        self.c2 = setup.step_coef if setup.temporal else None  # (nb,) or None

    # ------------------------------------------------------------------ value
    def residuals(self, theta: torch.Tensor, tl: torch.Tensor | None = None,
                  sw: torch.Tensor | None = None) -> torch.Tensor:
        """Weighted chordal residuals ``sw (u - t)``, ``(N, V, 3)``, at ``theta (N, P)``."""
        tl = self.setup.targets if tl is None else tl
        sw = self.setup.residual_weights if sw is None else sw
        sk = self.skeleton
        rot = sk.params_to_local_rotations(theta)
        if sk.joint_types[0] == "root":  # smooth at the identity to second order
            root = rotvec_to_rotmat_smooth(theta[..., :3])
            rot = torch.cat([root[..., None, :, :], rot[..., 1:, :, :]], -3)
        pos = sk.forward_kinematics(rot)[1]
        d = pos.index_select(-2, self.pairs[:, 1]) - pos.index_select(-2, self.pairs[:, 0])
        dn = d.norm(dim=-1, keepdim=True).clamp_min(torch.finfo(theta.dtype).tiny ** 0.25)
        return sw[..., None] * (d / dn - tl)

    def value(self, theta: torch.Tensor) -> torch.Tensor:
        """f per independent problem, ``(nb,)``, at ``theta (B, M, P)``."""
        r = self.residuals(theta.reshape(-1, self.shape[-1]))
        out = (r * r).sum((-1, -2)).reshape(self.nb, self.mp).sum(-1)
        if self.c2 is not None:
            th = theta.reshape(self.nb, self.mp, -1)
            e = th[:, 1:] - th[:, :-1]
            out = out + self.c2 * (e * e * self.counts).sum((-1, -2))
        return out

    # ------------------------------------------------------------------ Hessian
    def data_hessian(self, theta: torch.Tensor, kind: str = "exact") -> torch.Tensor:
        """Per-frame Hessians of the data term, ``(N, P, P)``, at ``theta (N, P)``.

        ``kind="exact"``: the frames are independent, so the Hessian of the data term summed
        over all frames is block diagonal and ``P`` Hessian-vector products with the tangent
        ``e_p`` in every frame give column ``p`` of every block: one double backward through
        the batched FK, vmapped over the ``P`` tangents (``is_grads_batched``: ``P`` batched
        products instead of one ``torch.func.hessian`` per frame, same values to 1e-8).
        ``"gauss-newton"``: ``2 J^T J`` (``torch.func.jacrev``), which
        drops ``sum r Hess(r)`` and is exact only where the residual is zero.
        """
        tl, sw = self.setup.targets.detach(), self.setup.residual_weights.detach()
        n, p_n = theta.shape
        if kind == "exact":
            with torch.enable_grad():
                th = theta.detach().requires_grad_(True)
                r = self.residuals(th, tl, sw)
                g = torch.autograd.grad((r * r).sum(), th, create_graph=True)[0]
                eye = torch.eye(p_n, dtype=th.dtype, device=th.device)
                cols = torch.autograd.grad(g, th, eye[:, None, :].expand(p_n, n, p_n),
                                           is_grads_batched=True)[0]  # (P, N, P)
            return cols.permute(1, 2, 0).detach()
        if kind == "gauss-newton":
            from torch.func import jacrev, vmap

            def frame_res(th, t, w):
                return self.residuals(th[None], t[None], w[None])[0]

            jac = vmap(jacrev(frame_res))(theta.detach(), tl, sw).flatten(1, 2)  # (N, 3V, P)
            return 2 * jac.mT @ jac
        raise ValueError(f"hessian: one of {HESSIANS}, got {kind!r}")

    def hessian(self, theta: torch.Tensor, kind: str = "exact"
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Block-tridiagonal Hessian of f: ``diag (nb, mp, P, P)``, ``upper (nb, mp-1, P, P)``.

        The temporal part is constant (f is quadratic in the parameter differences):
        ``2 c2 diag(counts)`` times the path-graph Laplacian over frames.
        """
        p_n = self.shape[-1]
        diag = self.data_hessian(theta.reshape(-1, p_n), kind).reshape(self.nb, self.mp,
                                                                        p_n, p_n)
        upper = diag.new_zeros(self.nb, self.mp - 1, p_n, p_n)
        if self.c2 is not None:
            c = 2 * self.c2.detach()[:, None, None] * self.counts  # (nb, 1, P)
            deg = torch.full((self.mp,), 2.0, dtype=diag.dtype, device=diag.device)
            deg[0] = deg[-1] = 1.0
            diag = diag + torch.diag_embed(deg[None, :, None] * c)
            upper = upper - torch.diag_embed(c.expand(self.nb, self.mp - 1, p_n))
        return diag, upper

    # ------------------------------------------------------------------ unrolled steps
    def gauss_newton_step(self, theta: torch.Tensor, free: torch.Tensor,
                          ridge: float) -> torch.Tensor:
        """One differentiable damped Gauss-Newton step of the LM (its own normal equations,
        :meth:`LMSetup.evaluate`), from ``theta (B, M, P)``; variables not ``free`` stay.

        The root moves by the first-order retraction ``phi + J_r delta`` (``J_r`` = d phi /
        d increment), so that the step is smooth at the identity.
        """
        b, m, p_n = self.shape
        st = self.setup.evaluate(theta.reshape(-1, p_n))
        fr = free.reshape(self.nb, self.mp, p_n).to(theta.dtype)
        d = st.hessian_diag * (fr[..., :, None] * fr[..., None, :])
        u = st.hessian_upper * (fr[:, :-1, :, None] * fr[:, 1:, None, :])
        dg = st.hessian_diag.diagonal(dim1=-2, dim2=-1)
        lam = ridge * dg.mean((-1, -2), keepdim=True).detach().clamp_min(1e-30)
        d = d + torch.diag_embed(lam * fr + (1 - fr))
        step = -blocktri_solve(d, u, st.gradient * fr).reshape(-1, p_n)
        x = theta.reshape(-1, p_n)
        jr = root_jinv(x[:, :3])
        if not self.setup.layout.root_identity:
            jr = jr @ self.setup.layout.root_rest.mT
        root = x[:, :3] + (jr @ step[:, :3, None])[..., 0]
        return torch.cat([root, x[:, 3:] + step[:, 3:]], -1).reshape(b, m, p_n)


def smooth_objective(skeleton: Skeleton, keypoints: torch.Tensor, targets: torch.Tensor,
                     confidence: torch.Tensor | None, params: torch.Tensor,
                     temporal_weight: float) -> SmoothObjective:
    """The layer's :class:`SmoothObjective` from keypoints, built like ``KinePose.fit`` does.

    Args:
        skeleton: The chain.
        keypoints: ``(B, T, K, 3)`` keypoints in a layout the skeleton's targets use (may
            carry autograd graphs).
        targets: ``(J,)`` keypoint index per joint.
        confidence: optional ``(B, T, K)``.
        params: ``(B, T, P)`` parameters (only the shape is used, and as the init).
        temporal_weight: lambda (0: frames independent); motion-scaled here as in ``fit``
            (``lambda * (pi / 200) / motion_scale(targets)``), differentiably.
    """
    prob = build_problem(skeleton, keypoints, targets, confidence, init=params.detach())
    # f is quadratic in the parameter differences (see above)
    prob = dataclasses.replace(prob, root_temporal="vector")
    if temporal_weight > 0 and keypoints.shape[1] > 1:
        prob = dataclasses.replace(prob, temporal_weight=temporal_weight * REFERENCE_SPEED
                                   / motion_scale(prob.target_local))
    return SmoothObjective(prob)


def free_mask(skeleton: Skeleton, theta: torch.Tensor) -> torch.Tensor:
    """Bool ``(..., P)``: parameters strictly inside their ROM (the LM projects active ones
    exactly onto the bound; the root is always free)."""
    lo, hi = skeleton.lower.to(theta), skeleton.upper.to(theta)
    return (theta > lo) & (theta < hi)


def implicit_solve(diag: torch.Tensor, upper: torch.Tensor, rhs: torch.Tensor,
                   free: torch.Tensor, ridge: float, retries: int = 3) -> torch.Tensor:
    """Solve ``(H_FF + ridge * mean(diag H) I) w_F = rhs_F``, ``w = 0`` off ``F``.

    Args:
        diag, upper: block-tridiagonal H, ``(nb, mp, P, P)``, ``(nb, mp-1, P, P)``.
        rhs: ``(nb, mp, P)``.
        free: ``(nb, mp, P)`` bool.
        ridge: relative ridge; a problem whose factorisation fails (H indefinite away from
            a strict minimum) is retried with a 100x larger ridge, ``retries`` times.
    Returns:
        ``w (nb, mp, P)``; zeros for a problem that still fails.
    """
    fr = free.to(diag.dtype)
    a = diag * (fr[..., :, None] * fr[..., None, :])
    u = upper * (fr[:, :-1, :, None] * fr[:, 1:, None, :])
    dg = diag.diagonal(dim1=-2, dim2=-1)
    scale = ((dg * fr).sum((-1, -2)) / fr.sum((-1, -2)).clamp_min(1)).clamp_min(1e-30)
    rhs = rhs * fr
    out = torch.zeros_like(rhs)
    todo = torch.ones(rhs.shape[0], dtype=torch.bool, device=rhs.device)
    for _ in range(retries + 1):
        idx = todo.nonzero()[:, 0]
        lam = (ridge * scale[idx])[:, None, None]
        w = blocktri_solve(a[idx] + torch.diag_embed(lam * fr[idx] + (1 - fr[idx])), u[idx],
                           rhs[idx])
        ok = torch.isfinite(w).all(-1).all(-1)
        out[idx[ok]] = w[ok]
        todo[idx[ok]] = False
        if not bool(todo.any()):
            break
        ridge *= 100.0
    return out


def newton_polish(obj: SmoothObjective, theta: torch.Tensor, steps: int, kind: str,
                  ridge: float) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor] | None]:
    """Newton steps on the free parameters from the LM's answer ``theta (B, M, P)``.

    The LM accepts steps by comparing costs, which stalls where the cost change is below its
    rounding (gradient ~ sqrt(eps)); Newton steps use the gradient and converge
    quadratically from there, to the stationary point the implicit gradient assumes. A
    step that crosses a bound is clamped onto it; a problem whose free gradient grew keeps
    its previous answer.

    Returns:
        The polished ``theta`` and the Hessian blocks of the last step (``None`` if
        ``steps == 0``), which the backward reuses.
    """
    sk = obj.skeleton
    lo, hi = sk.lower.to(theta), sk.upper.to(theta)
    hess = None

    def grad(th: torch.Tensor) -> torch.Tensor:
        with torch.enable_grad():
            th = th.detach().requires_grad_(True)
            return torch.autograd.grad(obj.value(th).sum(), th)[0]

    free = free_mask(sk, theta)
    g = grad(theta)
    for _ in range(steps):
        hess = obj.hessian(theta, kind)
        w = implicit_solve(*hess, g.reshape(obj.nb, obj.mp, -1), free.reshape(obj.nb, obj.mp, -1),
                           ridge)
        new = torch.maximum(torch.minimum(theta - w.reshape(theta.shape), hi), lo)
        g_new = grad(new)
        keep = _norm(g_new * free, obj.nb) <= _norm(g * free, obj.nb)
        keep = keep.repeat_interleave(obj.mp).reshape(theta.shape[:-1] + (1,))
        theta, g = torch.where(keep, new, theta), torch.where(keep, g_new, g)
        free = free_mask(sk, theta)
    return theta, hess


def _norm(x: torch.Tensor, n: int) -> torch.Tensor:
    return x.reshape(n, -1).norm(dim=-1)
