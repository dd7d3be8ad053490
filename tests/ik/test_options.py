"""Options dataclasses: every field validated, one error for a misspelled option per method,
frozen, fit's mode/method keywords mapped onto them and its removed keywords named, threads
restored on every path."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from solver_cases import make_problem

import kinepose_torch as kp
from kinepose_torch.core.errors import OptionsError
from kinepose_torch.eval.synthetic import paper_sequences
from kinepose_torch.ik.options import (
    SOLVER_OPTIONS,
    FitOptions,
    LBFGSOptions,
    LMOptions,
    SLSQPOptions,
    removed_keywords,
    solver_options,
    split_options,
)
from kinepose_torch.ik.solvers import METHODS, get_solver, options_class
from kinepose_torch.ik.threads import torch_threads

ALL = [FitOptions, LMOptions, LBFGSOptions, SLSQPOptions]


def _bad_values(spec: tuple) -> list:
    """Values a field of this spec must refuse."""
    if spec[0] == "bool":
        return [1, "yes", None]
    if spec[0] == "choice":
        return ["no-such-choice", 3, None]
    kind, minimum, strict, optional = spec
    bad = [float("nan"), float("inf"), -float("inf"), True, "3"]
    if minimum is not None:
        bad.append(minimum if strict else minimum - 1)
    if kind == "int":
        bad.append(2.5)
    if not optional:
        bad.append(None)
    return bad


CASES = [(cls, name, value) for cls in ALL for name, spec in cls._spec.items()
         for value in _bad_values(spec)]


@pytest.mark.parametrize(("cls", "name", "value"), CASES,
                         ids=[f"{c.__name__}.{n}={v!r}" for c, n, v in CASES])
def test_every_field_rejects_bad_values(cls, name, value):
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name}"):
        cls(**{name: value})


def test_every_field_is_checked():
    """No field escapes validation (FitOptions' method / preoptimize are checked by hand)."""
    for cls in ALL:
        unchecked = set(cls.names()) - set(cls._spec)
        assert unchecked <= {"method", "preoptimize"}, (cls, unchecked)
    with pytest.raises(ValueError, match="FitOptions.method"):
        FitOptions(method="adam")
    with pytest.raises(ValueError, match="FitOptions.preoptimize"):
        FitOptions(preoptimize=1)


def test_defaults_valid_and_normalised():
    for cls in ALL:
        cls()
    o = LMOptions(damping=1, tol=0)  # ints accepted for float options, stored as float
    assert isinstance(o.damping, float) and o.damping == 1.0 and isinstance(o.tol, float)
    assert LMOptions(max_iter=0).max_iter == 0  # lm: 0 iterations returns the start
    with pytest.raises(ValueError, match="LBFGSOptions.max_iter"):
        LBFGSOptions(max_iter=0)


def test_frozen_and_replace_validates():
    o = LMOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.max_iter = 3  # type: ignore[misc]
    assert dataclasses.replace(o, max_iter=3).max_iter == 3
    with pytest.raises(ValueError, match="LMOptions.max_iter"):
        dataclasses.replace(o, max_iter=-3)


@pytest.mark.parametrize("method", METHODS)
def test_misspelled_option_same_error_per_method(method, skeleton):
    cls = options_class(method)
    assert cls is SOLVER_OPTIONS[method]
    valid = str(list(cls.names()))
    with pytest.raises(ValueError, match="unknown option") as err:
        solver_options(method, maxiter=3)
    assert "'maxiter'" in str(err.value) and valid in str(err.value)
    problem, _ = make_problem(skeleton, b=1)
    with pytest.raises(ValueError, match="unknown option") as err:
        get_solver(method)(problem, maxiter=3)
    assert valid in str(err.value)
    ds_points = torch.zeros(2, 17, 3)
    with pytest.raises(ValueError, match="unknown option") as err:
        kp.KinePose(skeleton).fit(ds_points, method=method, solver_options={"maxiter": 3})
    assert valid in str(err.value)


def test_solver_options_objects_and_mappings():
    assert solver_options("lm") == LMOptions()
    assert solver_options("lm", {"robust": 0}, max_iter=4) == LMOptions(robust=0, max_iter=4)
    assert solver_options("lm", LMOptions(robust=1), max_iter=4) == LMOptions(robust=1,
                                                                              max_iter=4)
    with pytest.raises(ValueError, match="LBFGSOptions"):
        solver_options("lbfgs", LMOptions())
    with pytest.raises(ValueError, match="method"):
        solver_options("adam")


@pytest.fixture(scope="module")
def points():
    sk = kp.load_skeleton(dtype=torch.float64)
    return sk, paper_sequences(sk, seed=2, frames=6).keypoints[:2, :4]


@pytest.mark.slow
def test_mode_and_method_keywords_equal_option_objects(points):
    sk, pts = points
    model = kp.KinePose(sk)
    kw = model.fit(pts, mode="frame", method="lm", solver_options={"robust": 0, "max_iter": 5})
    new = model.fit(pts, options=FitOptions(mode="frame"),
                    solver_options=LMOptions(robust=0, max_iter=5))
    torch.testing.assert_close(kw.params, new.params, rtol=0, atol=0)
    assert new.options == FitOptions(mode="frame") == kw.options
    assert new.solver_options == LMOptions(robust=0, max_iter=5) == kw.solver_options
    # the keywords override the object's fields; the options' type picks the method
    mixed = model.fit(pts, options=FitOptions(mode="sequence"), mode="frame",
                      solver_options=LBFGSOptions(max_iter=3))
    assert mixed.mode == "frame" and mixed.method == "lbfgs"
    assert mixed.solver_options == LBFGSOptions(max_iter=3)
    with pytest.raises(ValueError, match="takes LMOptions"):
        model.fit(pts, method="lm", solver_options=LBFGSOptions())
    with pytest.raises(ValueError, match="options"):
        model.fit(pts, options=LMOptions())


@pytest.mark.parametrize("kwargs, needle", [
    (dict(warm_start=True), r"fit\(warm_start=\.\.\.\) was removed: pass "
                            r"options=FitOptions\(warm_start=\.\.\.\)"),
    (dict(max_iter=3), r"pass solver_options=LMOptions\(max_iter=\.\.\.\)"),
    (dict(method="lbfgs", max_iter=3), r"solver_options=LBFGSOptions\(max_iter"),
    (dict(backend="torch"), r"solver_options=LMOptions\(backend"),
    (dict(maxiter=3), r"unknown keyword\(s\) \['maxiter'\].*FitOptions"),
])
def test_removed_fit_keywords_name_their_options(points, kwargs, needle):
    sk, pts = points
    with pytest.raises(OptionsError, match=needle):
        kp.KinePose(sk).fit(pts, **kwargs)
    assert removed_keywords(["patch_size", "robust"]).args[0].count("was removed") == 2


def test_split_options_of_a_flat_mapping():
    fit, solver = split_options({"mode": "patch", "patch_size": 3, "max_iter": 7})
    assert fit == FitOptions(mode="patch", patch_size=3) and solver == LMOptions(max_iter=7)
    fit, solver = split_options({"method": "lbfgs", "smooth": True}, FitOptions(mode="frame"))
    assert fit == FitOptions(mode="frame", method="lbfgs")
    assert solver == LBFGSOptions(smooth=True)
    with pytest.raises(OptionsError, match="unknown option.*'nope'"):
        split_options({"nope": 1})


def test_preoptimize_is_a_fit_option(points):
    sk, pts = points
    model = kp.KinePose(sk)
    short = LMOptions(max_iter=3)
    res = model.fit(pts, options=FitOptions(mode="patch", patch_size=2, preoptimize=False),
                    solver_options=short)
    assert res.options.preoptimize is False and not res.options.resolved_preoptimize
    assert len(res.solves) == 2  # two patches, no frame pre-fit
    res = model.fit(pts, options=FitOptions(mode="patch", patch_size=2), solver_options=short)
    assert res.options.resolved_preoptimize and len(res.solves) == 3
    with pytest.raises(ValueError, match="unknown option"):
        get_solver("lm")(make_problem(sk, b=1)[0], preoptimize=True)


def test_fit_is_keyword_only(points):
    sk, pts = points
    with pytest.raises(TypeError):
        kp.KinePose(sk).fit(pts, "h36m17")  # type: ignore[misc]


def test_torch_threads_restored_on_exception():
    before = torch.get_num_threads()
    target = 1 if before != 1 else 2
    with pytest.raises(RuntimeError, match="boom"):
        with torch_threads(target):
            assert torch.get_num_threads() == target
            raise RuntimeError("boom")
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="num_threads"):
            with torch_threads(bad):  # type: ignore[arg-type]
                pass


def test_fit_restores_threads_on_error_and_success(points, monkeypatch):
    sk, pts = points
    model = kp.KinePose(sk)
    before = torch.get_num_threads()
    other = 1 if before != 1 else 2
    bad = pts.clone()
    bad[0] = float("nan")  # raises inside the fit, under num_threads=other
    with pytest.raises(ValueError, match="sequence 0 has no finite keypoint"):
        model.fit(bad, options=FitOptions(num_threads=other))
    assert torch.get_num_threads() == before
    model.fit(pts[:1, :2], options=FitOptions(mode="frame", num_threads=other),
              solver_options=LMOptions(max_iter=2))
    assert torch.get_num_threads() == before
    seen = []

    def spy(problem, options):
        seen.append(torch.get_num_threads())
        raise RuntimeError("solver failed")

    import kinepose_torch.ik.fitter as fitter

    monkeypatch.setattr(fitter, "get_solver", lambda method: spy)
    with pytest.raises(RuntimeError, match="solver failed"):
        model.fit(pts, options=FitOptions(mode="frame", num_threads=other))
    assert seen == [other] and torch.get_num_threads() == before
    with pytest.raises(ValueError, match="num_threads"):
        model.fit(pts, options=FitOptions(num_threads=0))


@pytest.mark.parametrize("kwargs, needle", [
    (dict(mode="sequence", warm_start=True), "warm_start: applies to mode='frame'"),
    (dict(mode="patch", init="previous"), "init: 'previous' applies to mode='frame'"),
    (dict(mode="frame", temporal_weight=0.3), "temporal_weight: mode='frame' has no temporal"),
    (dict(mode="frame", preoptimize=True), "preoptimize: the frame-mode pre-fit"),
])
def test_contradicting_fit_options_are_errors(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        FitOptions(**kwargs)
    # the mode keyword of fit overrides a valid object into the contradiction: refused too
    valid = FitOptions(**{**kwargs, "mode": "sequence" if kwargs["mode"] == "frame" else "frame"})
    sk = kp.load_skeleton()
    with pytest.raises(ValueError, match=needle):
        kp.KinePose(sk).fit(torch.zeros(2, 17, 3), options=valid, mode=kwargs["mode"])
