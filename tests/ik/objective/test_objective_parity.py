"""Every objective term in every implementation against its one torch definition
(:mod:`kinepose_torch.ik.objective`).

Terms: the frame term (Eq. 9), the temporal term (Eq. 8/10) with the root's step as a relative
rotation and as a rotation-vector difference, and the soft-ROM penalty. Each implementation
evaluates either the paper's objective (reference :mod:`~kinepose_torch.ik.objective.terms`)
or its least-squares counterpart (reference
:mod:`~kinepose_torch.ik.objective.least_squares`). A term's value in an implementation is
its cost with the term on minus its cost with every optional term off (the frame term: the
cost with every optional term off). Problems carry a previous frame for one of the two
sequences (stitching), per-step temporal weights and parameters past the ROM where the
implementation takes them; an implementation that does not take a feature must refuse it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import pytest
import torch

from kinepose_torch.ik.implicit import SmoothObjective
from kinepose_torch.ik.objective import (
    frame_losses,
    frame_residuals,
    least_squares_residuals,
    problem_loss,
    rom_excess,
    soft_rom_coefficient,
    soft_rom_penalty,
    temporal_term,
)
from kinepose_torch.ik.problem import IKProblem
from kinepose_torch.ik.solvers.lbfgs import _Objective
from kinepose_torch.ik.solvers.lm.fused import fused_cost
from kinepose_torch.ik.solvers.lm.setup import LMSetup
from kinepose_torch.kernels import numba_available, switched_off
from tests.solver_cases import make_problem

TERMS = ("frame", "temporal", "temporal_root_vector", "soft_rom")
#: Problem features beyond the frame term; an implementation lists those it refuses.
FEATURES = ("previous", "temporal_weights", "relative_root", "soft_rom")


@dataclasses.dataclass(frozen=True)
class Implementation:
    form: str  # "paper" or "least_squares"
    cost: Callable[[IKProblem, torch.Tensor], torch.Tensor]  # (B,) or (B * M,)
    refuses: tuple[str, ...] = ()
    needs_numba: bool = False


def _torch_paper(pr, x):
    with switched_off("setup"):
        return problem_loss(pr, x)


def _numba_paper(pr, x):
    with torch.no_grad():
        return problem_loss(pr, x)  # the fast_eval kernels (frame and temporal terms)


def _lbfgs(least_squares):
    def cost(pr, x):
        obj = _Objective(pr, margin=0.05, squared=False, penalty=10.0,
                         least_squares=least_squares)
        return obj(obj.to_u(x))[0]  # value and gradient, as the solver evaluates it
    return cost


def _lm_torch(pr, x):
    setup = LMSetup(pr)
    return setup.evaluate(x.reshape(-1, x.shape[-1])).cost


def _layer(pr, x):
    return SmoothObjective(pr).value(x)


IMPLEMENTATIONS = {
    "torch": Implementation("paper", _torch_paper),
    "numba_eval": Implementation("paper", _numba_paper, needs_numba=True),
    "lbfgs": Implementation("paper", _lbfgs(False)),
    "lbfgs_smooth": Implementation("least_squares", _lbfgs(True)),
    "lm_torch": Implementation("least_squares", _lm_torch),
    "lm_numba": Implementation("least_squares", fused_cost, needs_numba=True),
    "layer": Implementation("least_squares", _layer,
                            refuses=("previous", "temporal_weights", "relative_root",
                                     "soft_rom")),
}


@pytest.fixture(scope="module")
def case(skeleton64):
    """Two sequences of 5 frames, noisy parameters (some past the ROM), per-step weights."""
    sk = skeleton64
    pr, gt = make_problem(sk, b=2, m=5, seed=11, noise=0.2, lam=0.7, prev=True)
    g = torch.Generator().manual_seed(3)
    tw = 0.5 + torch.rand(2, 4, sk.num_joints, generator=g, dtype=torch.float64)
    x = gt + 0.15 * torch.randn(gt.shape, generator=g, dtype=torch.float64)
    x = torch.maximum(torch.minimum(x, sk.upper + 0.1), sk.lower - 0.1)  # some DOFs past
    pr = dataclasses.replace(pr, previous_mask=torch.tensor([True, False]),
                             temporal_weights=tw)
    return pr, x


def _variant(pr: IKProblem, term: str, refuses: tuple[str, ...]) -> IKProblem:
    """The problem with ``term`` on (and the frame term), without the features the
    implementation refuses."""
    base = dataclasses.replace(pr, temporal_weight=torch.zeros_like(pr.temporal_weight),
                               soft_rom=0.0, previous=None, previous_mask=None,
                               temporal_weights=None)
    if term == "frame":
        return base
    if term == "soft_rom":
        return dataclasses.replace(base, soft_rom=3.0)
    on = dataclasses.replace(
        base, temporal_weight=pr.temporal_weight,
        root_temporal="vector" if term == "temporal_root_vector" else "relative")
    if "previous" not in refuses:
        on = dataclasses.replace(on, previous=pr.previous, previous_mask=pr.previous_mask)
    if "temporal_weights" not in refuses:
        on = dataclasses.replace(on, temporal_weights=pr.temporal_weights)
    return on


def _reference(form: str, term: str, on: IKProblem, x: torch.Tensor) -> torch.Tensor:
    """The term by the one torch definition, per problem ``(B,)``."""
    with switched_off("setup"):
        if form == "paper":
            if term == "frame":
                return frame_losses(on, x).mean(-1)
            if term == "soft_rom":
                return soft_rom_penalty(on, x)
            return temporal_term(on, x)
        m = x.shape[1]
        if term == "frame":
            r = [frame_residuals(on.skeleton(x).positions, pairs, t, w, m) for pairs, t, w in
                 ((on.local_pairs, on.target_local, on.weight_local),
                  (on.global_pairs, on.target_global, on.weight_global))]
            return r[0].pow(2).sum((-1, -2)) + r[1].pow(2).sum((-1, -2))
        if term == "soft_rom":
            c = soft_rom_coefficient(on.soft_rom, m)
            return c * rom_excess(x, on.skeleton).pow(2).sum((-1, -2))
        temporal = least_squares_residuals(on, x)[1]
        assert temporal is not None
        return temporal.pow(2).sum((-1, -2))


@pytest.mark.parametrize("impl", list(IMPLEMENTATIONS))
@pytest.mark.parametrize("term", TERMS)
def test_term_matches_its_definition(case, term, impl):
    """The implementation's cost with ``term`` on equals the definitions' frame term plus
    ``term`` (the frame term's own parity is the ``frame`` case)."""
    spec = IMPLEMENTATIONS[impl]
    if spec.needs_numba and not numba_available():
        pytest.skip("numba not installed")
    if term == "soft_rom" and "soft_rom" in spec.refuses or \
            term == "temporal" and "relative_root" in spec.refuses:
        pytest.skip(f"{impl} refuses {term} (test_unsupported_features_are_refused)")
    pr, x = case
    on = _variant(pr, term, spec.refuses)
    x = torch.maximum(torch.minimum(x, on.upper), on.lower)  # the box the solvers enforce
    value = spec.cost(on, x)
    b, m, p_n = x.shape
    if value.numel() == b * m:  # the LM splits a problem without temporal term into frames
        on, x = on.as_frames(), x.reshape(b * m, 1, p_n)
    want = _reference(spec.form, "frame", on, x)
    if term != "frame":
        extra = _reference(spec.form, term, on, x)
        assert bool((extra.abs() > 1e-4).all()), "the case does not exercise the term"
        want = want + extra
    torch.testing.assert_close(value, want, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("impl", [n for n, s in IMPLEMENTATIONS.items() if s.refuses])
def test_unsupported_features_are_refused(case, impl):
    spec = IMPLEMENTATIONS[impl]
    pr, x = case
    base = _variant(pr, "temporal_root_vector", FEATURES)
    assert torch.isfinite(spec.cost(base, x)).all()
    for feature in spec.refuses:
        on = {"previous": dataclasses.replace(base, previous=pr.previous,
                                              previous_mask=pr.previous_mask),
              "temporal_weights": dataclasses.replace(base,
                                                      temporal_weights=pr.temporal_weights),
              "relative_root": dataclasses.replace(base, root_temporal="relative"),
              "soft_rom": dataclasses.replace(base, soft_rom=3.0)}[feature]
        with pytest.raises(ValueError, match="has no"):
            spec.cost(on, x)


def test_every_term_and_implementation_is_listed():
    # a new implementation or term is added to the tables above, not beside them
    assert set(TERMS) == {"frame", "temporal", "temporal_root_vector", "soft_rom"}
    assert {s.form for s in IMPLEMENTATIONS.values()} == {"paper", "least_squares"}
    assert all(set(s.refuses) <= set(FEATURES) for s in IMPLEMENTATIONS.values())
