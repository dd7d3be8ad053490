"""Results: frozen, shapes for any leading dims, stop reasons and cost histories."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from solver_cases import make_problem

import kinepose_torch as kp
from kinepose_torch.core.pose import Pose
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.objective import problem_loss
from kinepose_torch.ik.options import FitOptions, LMOptions
from kinepose_torch.ik.result import (
    FittedPose,
    SolverResult,
    StopReason,
    build_fit_result,
    stop_reasons,
    tally_solves,
)
from kinepose_torch.ik.solvers import get_solver


@pytest.fixture(scope="module")
def data():
    sk = kp.load_skeleton(dtype=torch.float64)
    return sk, paper_sequences(sk, seed=4, frames=6).keypoints


def test_fit_result_frozen(data):
    sk, pts = data
    res = kp.KinePose(sk).fit(pts[0, :3], mode="frame", solver_options=LMOptions(max_iter=3))
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.params = res.params[None]  # type: ignore[misc]
    again = dataclasses.replace(res, time_s=0.0)
    assert again.time_s == 0.0 and again.params is res.params


def test_any_leading_dims(data):
    """(T, K, 3), (B, T, K, 3) and (B1, B2, T, K, 3) give the same per-sequence answers."""
    sk, pts = data
    model = kp.KinePose(sk)
    x = pts[:4, :3]  # (4, 3, 17, 3)
    short = LMOptions(max_iter=4)
    flat = model.fit(x, mode="frame", solver_options=short)
    nested = model.fit(x.reshape(2, 2, 3, 17, 3), mode="frame", solver_options=short,
                       confidence=torch.ones(2, 2, 3, 17))
    one = model.fit(x[3], mode="frame", solver_options=short)
    J, P = sk.num_joints, sk.num_params
    assert nested.batch_shape == (2, 2) and one.batch_shape == () and flat.batch_shape == (4,)
    want = {"params": (3, P), "angles": (3, J, 3), "local_rotations": (3, J, 3, 3),
            "global_rotations": (3, J, 3, 3), "positions": (3, J, 3), "frame_loss": (3,),
            "loss": (), "iterations": (), "converged": (), "stop_code": ()}
    for name, tail in want.items():
        assert tuple(getattr(nested, name).shape) == (2, 2) + tail, name
        assert tuple(getattr(one, name).shape) == tail, name
        a, b = getattr(nested, name).reshape((4,) + tail), getattr(flat, name)
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
        torch.testing.assert_close(getattr(one, name), b[3], rtol=1e-9, atol=1e-9, msg=name)
    assert isinstance(one.stop_reason, str)
    assert len(nested.stop_reason) == 2 and len(nested.stop_reason[0]) == 2
    with pytest.raises(ValueError, match="confidence"):
        model.fit(x.reshape(2, 2, 3, 17, 3), confidence=torch.ones(4, 3, 17))
    with pytest.raises(ValueError, match="sequence 1, 0 has no finite keypoint"):
        bad = x.reshape(2, 2, 3, 17, 3).clone()
        bad[1, 0] = float("nan")  # a whole sequence (an empty frame is bridged)
        model.fit(bad)


def test_solver_result_defaults_and_labels():
    out = SolverResult(params=torch.zeros(2, 1, 28), loss=torch.zeros(2),
                       iterations=torch.zeros(2, dtype=torch.long),
                       converged=torch.tensor([True, False]))
    assert out.stop_reason == ["converged", "max_iter"]
    assert not hasattr(kp, "SolverOutput")  # the former alias is gone (0.x)
    assert stop_reasons(torch.tensor(int(StopReason.MAX_DAMPING))) == "max_damping"
    assert str(StopReason.FAILED) == "failed"
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.loss = torch.ones(2)  # type: ignore[misc]


@pytest.mark.parametrize("method", ["lm", "lbfgs", "slsqp"])
def test_max_iter_one_stops_on_max_iter(method, skeleton):
    problem, _ = make_problem(skeleton, b=2, noise=0.4)
    # lbfgs: max_iter caps the paper-objective phase; its smooth first phase (one-frame
    # problems) is off here and counted on top of max_iter below
    kw = {"smooth_iter": 0} if method == "lbfgs" else {}
    out = get_solver(method)(problem, max_iter=1, **kw)
    assert out.stop_reason == ["max_iter", "max_iter"]
    rounds = 1 + (3 if method == "lm" else 0)  # lm: + its 3 robust rounds, 1 iteration each
    assert not bool(out.converged.any()) and bool((out.iterations == rounds).all())
    if method == "lbfgs":
        both = get_solver(method)(problem, max_iter=1, smooth_iter=3)
        assert both.stop_reason == ["max_iter", "max_iter"]
        assert bool((both.iterations >= 2).all()) and bool((both.iterations <= 4).all())


def test_converged_when_allowed_to(skeleton):
    problem, _ = make_problem(skeleton, b=2, noise=0.1)
    out = get_solver("lm")(problem, robust=0, max_iter=100)
    assert out.stop_reason == ["converged", "converged"]
    assert bool(out.converged.all()) and bool((out.iterations < 100).all())


@pytest.mark.slow
def test_slsqp_stop_reason_follows_scipy(skeleton):
    """scipy's success -> converged; its iteration limit -> max_iter (here the kinked loss
    keeps one problem iterating to the limit)."""
    problem, _ = make_problem(skeleton, b=2, noise=0.1)
    out = get_solver("slsqp")(problem, max_iter=60)
    for reason, it, ok in zip(out.stop_reason, out.iterations.tolist(), out.converged.tolist(),
                              strict=True):
        assert reason == ("converged" if ok else "max_iter")
        assert (it == 60) == (reason == "max_iter")


def test_lm_max_damping(skeleton):
    """A damping cap below the start damping stops every problem on it, not converged."""
    problem, _ = make_problem(skeleton, b=2, noise=0.4)
    out = get_solver("lm")(problem, robust=0, damping=1e-3, max_damping=1e-5)
    assert out.stop_reason == ["max_damping", "max_damping"]
    assert bool((out.iterations == 1).all()) and not bool(out.converged.any())


@pytest.mark.parametrize("method", ["lm", "lbfgs", "slsqp"])
def test_cost_history(method, skeleton):
    problem, _ = make_problem(skeleton, b=2, noise=0.3)
    solve = get_solver(method)
    # lm: no robust rounds; lbfgs: no smooth first phase (its history would come first)
    kw = {"lm": {"robust": 0}, "lbfgs": {"smooth_iter": 0}}.get(method, {})
    assert solve(problem, max_iter=5, **kw).cost_history is None
    out = solve(problem, max_iter=5, track_cost_history=True, **kw)
    h = out.cost_history
    assert h is not None and h.shape[0] == 2 and 2 <= h.shape[1] <= 6
    assert bool(torch.isfinite(h).all())
    if method == "slsqp":  # the paper's objective at the start, then at SLSQP's iterates
        torch.testing.assert_close(h[:, 0], problem_loss(problem, problem.init))
        assert bool((out.loss <= h[:, 0]).all())
    else:  # LM and the L-BFGS line search only accept decreases
        assert bool((h[:, 1:] <= h[:, :-1] + 1e-12).all())
        assert bool((h[:, -1] < h[:, 0]).all())


def test_lm_cost_history_split_frames_and_rounds(skeleton):
    """Split frame problems sum their frames' costs; robust rounds are concatenated."""
    problem, _ = make_problem(skeleton, b=2, m=3, noise=0.3)  # 3 independent frames each
    out = get_solver("lm")(problem, max_iter=4, robust=2, robust_iter=2,
                           track_cost_history=True)
    assert out.cost_history.shape[0] == 2
    assert out.cost_history.shape[1] <= (4 + 1) + 2 * (2 + 1)


def test_fit_stop_code_is_worst_over_solves(data):
    sk, pts = data
    res = kp.KinePose(sk).fit(pts[:2, :4], options=FitOptions(mode="frame", warm_start=True),
                              solver_options=LMOptions(max_iter=1))
    assert len(res.solves) == 4  # one solve per frame
    assert res.stop_reason == ["max_iter", "max_iter"]
    codes = torch.stack([s.stop_code for s in res.solves], 1).amax(1)
    torch.testing.assert_close(res.stop_code, codes)
    torch.testing.assert_close(res.iterations, torch.stack([s.iterations for s in res.solves],
                                                           1).sum(1))


def test_results_share_one_pose_base(data):
    """FK, a fit and a stream step are all a Pose; the fitted ones a FittedPose."""
    sk, pts = data
    fk = sk(torch.zeros(2, sk.num_params, dtype=torch.float64))
    res = kp.KinePose(sk).fit(pts[0, :3], mode="frame", solver_options=LMOptions(max_iter=2))
    step = kp.KinePoseStream(sk).step(pts[0, 0])
    assert isinstance(fk, Pose) and not isinstance(fk, FittedPose)
    assert isinstance(res, FittedPose) and isinstance(step, FittedPose)
    assert fk.num_joints == res.num_joints == step.num_joints == sk.num_joints
    with pytest.raises(dataclasses.FrozenInstanceError):
        step.frame = 3  # type: ignore[misc]


@pytest.mark.parametrize("batch", [False, True])
def test_stream_run_reports_its_solves(data, batch, monkeypatch):
    """The stream's FitResult sums the iterations of every window solve, converges only
    where each did and keeps the worst stop code (it had reported 0 iterations and
    converged=True whatever ran)."""
    import kinepose_torch.ik.stream as stream_module

    sk, pts = data
    x = pts[:2, :5] if batch else pts[0, :5]
    seen = []
    solve = stream_module.solve_lm

    def spy(problem, options):
        seen.append(solve(problem, options))
        return seen[-1]

    monkeypatch.setattr(stream_module, "solve_lm", spy)
    st = kp.KinePoseStream(sk, kp.ik.options.StreamOptions(max_iter=1), lag=1)
    res = st.run(x)
    lead = (2,) if batch else ()
    assert res.iterations.shape == lead == res.converged.shape == res.stop_code.shape
    assert len(seen) >= 5  # at least one window solve per step
    iters = torch.stack([s.iterations for s in seen]).sum(0).reshape(lead)
    conv = torch.stack([s.converged for s in seen]).all(0).reshape(lead)
    code = torch.stack([s.stop_code for s in seen]).amax(0).reshape(lead)
    assert torch.equal(res.iterations, iters) and torch.equal(res.converged, conv)
    assert torch.equal(res.stop_code, code) and not bool(res.converged.any())
    assert res.solver_options == st.solver_options and res.mode == "online"


def test_build_fit_result_shapes_every_field(data):
    sk, _ = data
    b, t = 6, 3
    params = torch.zeros(b, t, sk.num_params, dtype=torch.float64)
    pose = sk(params)
    tally = tally_solves((), b, "cpu")
    res = build_fit_result(sk, params, pose, torch.zeros(b, t), torch.zeros(b), tally,
                           lead=(2, 3), started=0.0, method="lm", mode="frame",
                           observed=torch.ones(b, t, sk.num_joints, dtype=torch.bool),
                           local_minimum=torch.zeros(b, dtype=torch.bool))
    assert res.batch_shape == (2, 3) and res.angles.shape == (2, 3, t, sk.num_joints, 3)
    assert res.iterations.shape == (2, 3) and bool(res.converged.all())
    assert res.observed.shape == (2, 3, t, sk.num_joints) and res.outliers is None
    assert res.local_minimum.shape == (2, 3) and res.time_s > 0
