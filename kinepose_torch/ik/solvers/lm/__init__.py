"""Batched, bound-projected Gauss-Newton / Levenberg-Marquardt IK (the fast solver).

Least-squares counterpart of the paper's objective (Eq. 6-10). Per frame and loss vector
``v`` (local group, Eq. 6, and global group, Eq. 7, each normalised by its own weight sum):

    r_v = sqrt(w_v / (M_f * sum_group w)) * (u_v - t_v),   u_v = d_v / |d_v|

with ``d_v`` the chain vector, ``t_v`` the unit target; ``|u - t|^2 = 2 - 2 cos(angle)`` is
the chordal counterpart of the angle, ``M_f`` the number of frames of the problem (the mean
over frames of Eq. 10). Temporal residuals (Eq. 8, forward differences so that the normal
equations are block-tridiagonal), on the per-joint angles of
:meth:`~kinepose_torch.core.skeleton.Skeleton.params_to_angles`:

    r_m = sqrt(lambda / M') * (angles[m+1] - angles[m]),   m = 0 .. M-2

for the Euler angles, and ``sqrt(lambda / M') * log(L_{m+1} L_m^T)`` for the root (its
relative rotation, :func:`root_steps`: no jump where a rotation vector wraps at pi),
plus ``sqrt(lambda / M') * (angles[0] - angles(previous))`` where a previous frame is given
(patch stitching); ``M'`` is the number of differences. The cost is the sum of squares.

Each iteration: analytic geometric Jacobian from one FK pass (no autograd), normal equations
``J^T J`` (``(N, P, P)`` per frame, block-tridiagonal over frames when temporal), damped by
``mu * (diag(J^T J) + floor)``, solved in one batch (:mod:`.blocktri`), projected onto the ROM
box with an active set, and accepted or rejected per problem. The root is updated on the
manifold (``G_root <- exp([delta]_x) G_root``, delta in the global frame) and written back as a
rotation vector of norm <= pi.

Modules: :mod:`.jacobian` (FK and the analytic Jacobian, :class:`LMLayout`),
:mod:`.temporal` (the temporal blocks), :mod:`.setup` (:class:`LMSetup`, :class:`LMState`: the
set-up both backends share), :mod:`.reference` (the torch loop, the reference),
:mod:`.fused` (the same solver through the numba kernels of :mod:`kinepose_torch.kernels`),
:mod:`.solve` (:func:`solve_lm` and :func:`lm_backend`, the one place the backend is chosen).
"""

from __future__ import annotations

from ...options import LMOptions
from .jacobian import FrameEvaluation, LMLayout, evaluate_frames, lm_state
from .setup import LMSetup, LMState
from .solve import lm_backend, solve_lm
from .temporal import root_steps

__all__ = ["solve_lm", "lm_backend", "LMLayout", "LMSetup", "LMState", "FrameEvaluation",
           "evaluate_frames", "lm_state", "LMOptions", "root_steps"]
