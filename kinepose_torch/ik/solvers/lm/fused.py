"""The fused CPU hot path of the LM solver: :func:`solve_lm_fused`.

The same solver as the torch reference :mod:`.reference` (same residuals, Jacobian, damping rule,
active set, stopping test and IRLS schedule; tested against it to ~1e-10 in float64), compiled with
numba into one loop per problem (:mod:`kinepose_torch.kernels.lm_loop`): a structure of arrays per
frame, the ~200 nonzero Jacobian 3-vectors accumulated straight into ``J^T J``, and the
block-tridiagonal temporal system solved by block Thomas in one pass over time. It computes in
float64 whatever the input dtype (returned in the input's dtype) and runs on one CPU thread; CUDA
tensors, and autograd, stay with the torch reference (the solvers run under ``no_grad`` anyway).

numba is optional (``pip install "kinepose_torch[fast]"``):
:func:`~kinepose_torch.ik.solvers.lm.lm_backend` picks the torch path without it. The first
call compiles the kernels (cached on disk by numba, loaded afterwards).
"""

from __future__ import annotations

import numpy as np
import torch

from ....kernels.convert import from_np, to_np64
from ....kernels.support import kernels_enabled
from ....kernels.tables import chain_tables
from ...fast_eval import fast_eval_applies, frame_losses_nograd, positions_of_array
from ...objective import problem_loss
from ...options import LMOptions
from ...problem import IKProblem
from ...result import SolverResult, StopReason
from .jacobian import LMLayout
from .setup import LMSetup
from .temporal import robust_floor

__all__ = ["fused_cost", "fused_applies", "solve_lm_fused", "FusedLayout", "cached_lm_layout"]


def fused_applies(problem: IKProblem) -> bool:
    """Whether the fused kernels can take ``problem``, numba aside: a CPU problem and a root
    of type ``"root"``."""
    return problem.init.device.type == "cpu" and problem.skeleton.joint_types[0] == "root"


def cached_lm_layout(problem: IKProblem) -> LMLayout:
    """:class:`LMLayout` of ``problem``, cached on its skeleton (:meth:`LMLayout.of`)."""
    return LMLayout.of(problem)


class FusedLayout:
    """The kernels' constant tables for one chain and set of loss vectors (numpy).

    Args:
        problem: Any problem of the chain (skeleton and pairs used).
        lay: Its :class:`LMLayout`.
    """

    def __init__(self, problem: IKProblem, lay: LMLayout):
        sk = problem.skeleton

        def arr(t: torch.Tensor, **kw) -> np.ndarray:
            return np.ascontiguousarray(t.detach().cpu().numpy(), **kw)

        j_n, p_n = sk.num_joints, sk.num_params
        if any(p >= j for j, p in enumerate(sk.parents)):
            raise ValueError("solve_lm_fused: joints must be listed parents first")
        chain = chain_tables(sk)
        parents, rest, pidx = chain.parents, chain.rest_local, chain.param_index
        kv = arr(lay.pair_vector, dtype=np.int64)
        if np.any(np.diff(kv) < 0):
            raise ValueError("solve_lm_fused: Jacobian pairs must be grouped by loss vector")
        vs = np.searchsorted(kv, np.arange(lay.num_vectors + 1)).astype(np.int64)
        kcol = arr(lay.pair_axis, dtype=np.int64)
        kj, ka = kcol // 3, kcol % 3
        kpar = np.where(kj == 0, ka, pidx[kj, ka]).astype(np.int64)
        apar = pidx.reshape(-1).copy()
        apar[:3] = p_n
        kind = np.zeros(j_n, dtype=np.int64)
        for j in range(j_n):
            kind[j] = int(sk.euler_orders[j] == "xyz") + 2 * int(np.array_equal(rest[j],
                                                                                 np.eye(3)))
        dn_floor = float(torch.finfo(problem.init.dtype).tiny ** 0.25)
        uvs, upar, kslot = [0], [], np.zeros(len(kpar), dtype=np.int64)
        for v in range(lay.num_vectors):  # each vector's distinct parameters
            distinct = sorted(set(kpar[vs[v]:vs[v + 1]].tolist()))
            upar += distinct
            uvs.append(len(upar))
            for k in range(vs[v], vs[v + 1]):
                kslot[k] = distinct.index(int(kpar[k]))
        self.tables = (parents, rest, chain.offsets, pidx, chain.fixed, chain.euler_axes,
                       chain.intrinsic,
                       arr(lay.pairs, dtype=np.int64), vs, kcol, kpar,
                       arr(lay.pair_from, dtype=np.int64), arr(lay.pair_to, dtype=np.int64),
                       np.ascontiguousarray(rest[0]), bool(lay.root_identity), dn_floor,
                       kind, np.array(uvs, dtype=np.int64), np.array(upar, dtype=np.int64),
                       kslot)
        self.apar = apar
        self.max_pairs_per_vector = int(np.diff(vs).max(initial=0))

    @staticmethod
    def of(problem: IKProblem) -> FusedLayout:
        """Cached on the skeleton beside the :class:`LMLayout`."""
        lay = cached_lm_layout(problem)
        cache = lay.__dict__.setdefault("_fused", {})
        if "layout" not in cache:
            cache["layout"] = FusedLayout(problem, lay)
        return cache["layout"]


def _np(t: torch.Tensor | None, shape: tuple) -> np.ndarray:
    if t is None:
        return np.zeros(shape)
    return np.ascontiguousarray(t.detach().to("cpu", torch.float64).numpy().reshape(shape))


class _KernelInputs:
    """The arrays the kernels take for ``problem`` (float64 numpy): unit targets ``tl``
    and residual weights ``sw`` ``(nb, mp, V)``, the temporal coefficients and previous
    angles, the base temporal weights ``tw0``, the root-step form ``rel`` and ``soft`` =
    (weight / M, ROM lower, ROM upper)."""

    def __init__(self, problem: IKProblem, setup: LMSetup):
        nb, mp = setup.num_problems, setup.frames_per_problem
        p_n = problem.init.shape[-1]
        v_n = setup.targets.shape[1]
        a_n = 3 * problem.skeleton.num_joints
        self.tl = _np(setup.targets, (nb, mp, v_n, 3))
        self.sw = _np(setup.residual_weights, (nb, mp, v_n))
        self.temporal = temporal = bool(setup.temporal)
        self.c2 = _np(setup.step_coef, (nb,)) if temporal else np.zeros(nb)
        self.c2p = _np(setup.stitch_coef, (nb,)) if temporal else np.zeros(nb)
        self.prev = _np(setup.previous_angles, (nb, a_n))
        self.hasp = ((self.c2p > 0) if setup.previous_angles is not None
                     else np.zeros(nb, dtype=np.bool_))
        mt = max(mp - 1, 1)
        prior = setup.step_weights_prior
        self.tw0 = (_np(prior, (nb, mt, a_n)) if temporal and prior is not None and mp > 1
                    else np.ones((nb, mt, a_n)))
        self.rel = temporal and problem.root_temporal == "relative"
        sk = problem.skeleton
        self.soft = (float(problem.soft_rom) / mp if problem.soft_rom > 0 else 0.0,
                     _np(sk.lower, (p_n,)), _np(sk.upper, (p_n,)))


_NP_FLOAT: dict[torch.dtype, type[np.floating]] = {torch.float32: np.float32,
                                                   torch.float64: np.float64}


def _host(t: torch.Tensor, dtype: type) -> np.ndarray:
    """A CPU tensor as a numpy array cast to ``dtype`` (what ``.to(x0)`` does in torch)."""
    return t.detach().numpy().astype(dtype, copy=False)


def is_temporal(problem: IKProblem) -> bool:
    """Whether the frames of ``problem`` are coupled (:attr:`LMSetup.temporal`): a positive
    temporal weight and more than one frame or a previous frame."""
    lam = problem.temporal_weight
    if not bool((lam > 0).any()):
        return False
    has_prev = problem.previous is not None and (
        problem.previous_mask is None or bool(problem.previous_mask.any()))
    return problem.init.shape[1] > 1 or has_prev


class _FrameInputs:
    """:class:`_KernelInputs` of independent one-frame problems, computed with numpy in the
    problem's dtype (the same formulas as :class:`LMSetup`, without its ~40 tensor
    operations: the per-call cost of a short fit). Also the residual weights ``sw`` and
    the robust rounds' chord floors ``reps`` ``(nb, 1, V)``."""

    def __init__(self, problem: IKProblem, lay: LMLayout, robust_eps: float):
        b, m, p_n = problem.init.shape
        nb = b * m
        dt = _NP_FLOAT[problem.init.dtype]
        a_n = 3 * problem.skeleton.num_joints
        tl = np.concatenate([_host(problem.target_local, dt),
                             _host(problem.target_global, dt)], 2)
        w = np.concatenate([_host(problem.weight_local, dt), _host(problem.weight_global, dt)],
                           2)
        w = np.maximum(np.nan_to_num(w, nan=0.0), dt(0))
        loc = lay.is_local.cpu().numpy()
        sums = np.where(loc, (w * loc).sum(-1, keepdims=True),
                        (w * ~loc).sum(-1, keepdims=True))
        tiny = dt(torch.finfo(problem.init.dtype).tiny)
        with np.errstate(divide="ignore", invalid="ignore"):
            sw = np.sqrt(np.where(sums > 0, w / np.maximum(sums, tiny), dt(0)))
        v_n = sw.shape[-1]
        self.num_residuals = 3 * v_n
        self.tl = np.ascontiguousarray(np.nan_to_num(tl, nan=0.0).reshape(nb, 1, v_n, 3),
                                       dtype=np.float64)
        self.sw = np.ascontiguousarray(sw.reshape(nb, 1, v_n), dtype=np.float64)
        self.temporal, self.rel = False, False
        self.c2, self.c2p, self.prev = np.zeros(nb), np.zeros(nb), np.zeros((nb, a_n))
        self.hasp = np.zeros(nb, dtype=np.bool_)
        self.tw0 = np.ones((nb, 1, a_n))
        sk = problem.skeleton
        self.soft = (float(problem.soft_rom) if problem.soft_rom > 0 else 0.0,
                     _np(sk.lower, (p_n,)), _np(sk.upper, (p_n,)))
        if problem.robust_eps is None:
            self.reps = np.full((nb, 1, v_n), float(dt(robust_eps)))
        else:
            base = torch.empty((nb, v_n), dtype=problem.init.dtype)
            self.reps = _np(robust_floor(problem, robust_eps, base), (nb, 1, v_n))


def fused_cost(problem: IKProblem, params: torch.Tensor) -> torch.Tensor:
    """The least-squares cost ``(nb,)`` the fused kernels minimise, at ``params (B, M, P)``
    (one evaluation by :func:`kinepose_torch.kernels.lm_loop.evaluate` per problem, float64;
    ``nb = B`` for a temporal problem, else ``B * M``): what the parity tests compare with
    :func:`~kinepose_torch.ik.objective.least_squares_cost`.

    Raises:
        ValueError: the kernels cannot take the problem (as :func:`solve_lm_fused`).
    """
    if not (fused_applies(problem) and kernels_enabled("lm")):
        raise ValueError("fused_cost: needs numba, a CPU problem and a root joint of type "
                         "'root'")
    from ....kernels.lm_loop import evaluate
    from ....kernels.rotations import rotvec_to_rotmat

    with torch.no_grad():
        setup = LMSetup(problem, cached_lm_layout(problem))
        k = _KernelInputs(problem, setup)
        lay = FusedLayout.of(problem).tables
        nb, mp = setup.num_problems, setup.frames_per_problem
        p_n = params.shape[-1]
        v_n, j_n = k.tl.shape[2], problem.skeleton.num_joints
        a_n, mt = 3 * j_n, max(mp - 1, 1)
        x = _np(params, (nb, mp, p_n))
        st = (np.zeros((mp, p_n)), np.zeros((mp, p_n, p_n)), np.zeros((mt, p_n)),
              np.zeros((mt, 3, 3)), np.zeros((mp, a_n)), np.zeros((mp, 3, 3)),
              np.zeros((mp, 3, 3)), np.zeros((mp, v_n, 3)))
        ws = (np.zeros((j_n, 3, 3)), np.zeros((j_n, 3)), np.zeros((a_n, 3)),
              *(np.zeros((3, 3)) for _ in range(6)), np.zeros((lay[9].shape[0], 3)))
        out = np.zeros(nb)
        lp = np.zeros((3, 3))
        for b in range(nb):
            rotvec_to_rotmat(k.prev[b, 0:3], lp)
            tem = (k.temporal, k.c2[b], k.c2p[b], k.prev[b], k.hasp[b], k.tw0[b].copy(),
                   np.ones(a_n), FusedLayout.of(problem).apar, k.rel, lp, *k.soft)
            out[b] = evaluate(x[b], k.tl[b], k.sw[b], tem, lay, st, ws)
    return torch.from_numpy(out).to(device=params.device, dtype=params.dtype)


def solve_lm_fused(problem: IKProblem, options: LMOptions | None = None, *,
                   warm_chain: int = 0, **kwargs) -> SolverResult:
    """:func:`~kinepose_torch.ik.solvers.lm.solve_lm` through the fused numba kernels (same
    options and result; ``num_threads`` and ``compact`` have no effect here: one thread, one
    problem at a time; no ``cost_history``).

    Args:
        problem: The problems (CPU).
        options: :class:`~kinepose_torch.ik.options.LMOptions`; ``**kwargs`` override fields.
        warm_chain: ``T > 0`` (frame problems only): frame ``t`` of each run of ``T``
            consecutive problems starts from frame ``t - 1``'s answer, inside the kernel (the
            paper's 1b in one call; ``problem.init`` is used for each run's first frame).
    Raises:
        ValueError: unknown option or invalid value, a CUDA problem, numba missing,
            ``track_cost_history`` requested.
    """
    opt = LMOptions.from_kwargs(options, where="solve_lm", **kwargs)
    if not (fused_applies(problem) and kernels_enabled("lm")):
        raise ValueError("solve_lm_fused: needs numba (pip install 'kinepose_torch[fast]'), a "
                         "CPU problem and a root joint of type 'root'")
    if opt.track_cost_history:
        raise ValueError("solve_lm_fused: track_cost_history needs backend='torch'")
    from ....kernels.lm_loop import solve_all

    max_iter = opt.max_iter
    with torch.no_grad():
        problem.check_init()
        lay = cached_lm_layout(problem)
        fl = FusedLayout.of(problem)
        b, m, p_n = problem.init.shape
        dt = problem.init.dtype
        eps, tiny = torch.finfo(dt).eps, torch.finfo(dt).tiny
        k: _KernelInputs | _FrameInputs
        if is_temporal(problem) or dt not in _NP_FLOAT:
            setup = LMSetup(problem, lay)
            nb, mp = setup.num_problems, setup.frames_per_problem
            v_n = setup.targets.shape[1]
            k = _KernelInputs(problem, setup)
            floor = robust_floor(problem, float(opt.robust_eps), setup.residual_weights)
            reps = _np(floor.expand(setup.residual_weights.shape), (nb, mp, v_n))
            residuals = setup.num_residuals
        else:  # independent frames: the set-up in numpy
            nb, mp = b * m, 1
            k = _FrameInputs(problem, lay, float(opt.robust_eps))
            reps, residuals = k.reps, k.num_residuals
        x = _np(problem.skeleton.clamp_params(problem.init), (nb, mp, p_n)).copy()
        lower, upper = _np(problem.lower, (p_n,)), _np(problem.upper, (p_n,))
        tl, sw, temporal, c2, c2p, prev, hasp, tw0 = (k.tl, k.sw, k.temporal, k.c2, k.c2p,
                                                     k.prev, k.hasp, k.tw0)
        atol = opt.atol if opt.atol is not None else 3 * residuals * eps * eps
        cap = int(opt.robust_iter or max_iter)
        o = (int(max_iter), float(opt.tol), float(opt.damping), float(atol),
             float(opt.diag_floor), float(opt.max_damping), float(opt.min_accept), float(eps),
             float(tiny))
        iters = np.zeros(nb, dtype=np.int64)
        codes = np.ones(nb, dtype=np.int64)
        rel, soft = k.rel, k.soft
        solve_all(x, tl, sw, temporal, c2, c2p, prev, hasp, tw0, fl.apar, fl.tables,
                  (lower, upper), o, int(opt.robust), reps, float(opt.huber or 0.0), cap,
                  int(warm_chain) if not temporal else 0, iters, codes, rel, soft)
        params = from_np(x, dt, (b, m, p_n))
        if not temporal:
            iters, codes = iters.reshape(b, m).max(-1), codes.reshape(b, m).max(-1)
        it, code = torch.from_numpy(iters), torch.from_numpy(codes)
        frame_loss = None
        if fast_eval_applies(problem.skeleton, params):  # FK of the answer as it is returned
            pos = positions_of_array(problem.skeleton, to_np64(params, (b * m, p_n)))
            frame_loss = frame_losses_nograd(pos, problem.local_pairs, problem.global_pairs,
                                             problem.target_local, problem.target_global,
                                             problem.weight_local, problem.weight_global)
        return SolverResult(params=params, loss=problem_loss(problem, params,
                                                             frame_loss=frame_loss),
                            iterations=it, converged=code == int(StopReason.CONVERGED),
                            stop_code=code)
