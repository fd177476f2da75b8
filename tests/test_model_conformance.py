"""Every model of the registry through the curve-model protocol (scikit-learn's ``check_estimator``
style): one suite of checks, run on each entry of ``models.MODELS``, so a new model is tested the
moment it is registered. The planted answers are the synthetic generator's truths (noise-free
points on the true curve)."""
import json
import math
import warnings

import numpy as np
import pytest

from deburr_lab.errors import DataError
from deburr_lab.models import (
    KERNEL_MODELS,
    MODEL_CHOICES,
    MODELS,
    ORDER,
    Capabilities,
    CurveModel,
    EstimateFailure,
    get_model,
)
from deburr_lab.models.base import KERNEL_CIRCLE, KERNEL_LINE, KERNEL_POLY
from deburr_lab.sim.synthetic import make_profile

NAMES = sorted(MODELS)


def _truth(name, seed=0, n_points=400):
    p = make_profile(name, n_points=n_points, noise=0.0, rng=seed)
    return p, get_model(name).from_params(**p.params)


@pytest.mark.parametrize("name", NAMES)
def test_class_declares_the_protocol(name):
    cls = MODELS[name]
    assert issubclass(cls, CurveModel) and cls.name == name and get_model(name) is cls
    assert int(cls.min_samples) >= 1 and int(cls.n_params) >= 1
    assert isinstance(cls.param_names, tuple) and len(set(cls.param_names)) == len(cls.param_names)
    assert cls.n_params <= len(cls.param_names)
    for method in ("from_sample", "from_estimate", "from_params", "residuals", "project",
                   "normal", "evaluate", "degeneracy"):
        assert callable(getattr(cls, method)), method


@pytest.mark.parametrize("name", NAMES)
def test_capabilities_are_declared_and_consistent(name):
    caps = MODELS[name].capabilities
    assert isinstance(caps, Capabilities)
    assert caps.cutter in ("offset", "corner")
    if caps.kernel is None:
        assert name not in KERNEL_MODELS
    else:
        code, degree = caps.kernel
        assert KERNEL_MODELS[name] == caps.kernel
        assert code in (KERNEL_LINE, KERNEL_POLY, KERNEL_CIRCLE)
        if code == KERNEL_POLY:
            assert degree == MODELS[name].degree and caps.graph
    assert not (caps.closed and caps.graph)
    assert name in MODEL_CHOICES and (name in ORDER or caps.sequential or name == "poly1")


@pytest.mark.parametrize("name", NAMES)
def test_params_round_trip_and_planted_curve_has_zero_residuals(name):
    prof, model = _truth(name)
    assert set(model.params) == set(model.param_names)
    again = type(model).from_params(**model.params)
    curve = prof.true_curve(300)
    r = np.asarray(model.residuals(curve), dtype=float)
    assert r.shape == (len(curve),) and np.all(np.isfinite(r))
    assert np.max(np.abs(r)) < 1e-6
    np.testing.assert_allclose(again.residuals(curve), r, atol=1e-12)
    json.dumps(model.to_dict())
    with pytest.raises(DataError):
        type(model).from_params(**{**model.params, "nope": 1.0})


@pytest.mark.parametrize("name", NAMES)
def test_project_normal_and_sign_convention(name):
    prof, model = _truth(name)
    curve = prof.true_curve(200)[20:-20]
    normal = np.asarray(model.normal(curve), dtype=float)
    assert normal.shape == curve.shape
    np.testing.assert_allclose(np.hypot(normal[:, 0], normal[:, 1]), 1.0, atol=1e-9)
    # a point moved a little along the normal has that much positive residual (own sign)
    moved = curve + 0.01 * normal
    np.testing.assert_allclose(model.residuals(moved), 0.01, atol=1e-6)
    feet = np.asarray(model.project(moved), dtype=float)
    assert feet.shape == curve.shape
    np.testing.assert_allclose(feet, curve, atol=1e-6)
    assert np.max(np.abs(model.residuals(feet))) < 1e-6
    pts = np.asarray(model.evaluate(n=50), dtype=float)
    assert pts.ndim == 2 and pts.shape[1] == 2 and np.all(np.isfinite(pts))


# (the superellipse's least-squares fit takes seconds: a long run)
SLOW_ESTIMATES = [pytest.param(n, marks=pytest.mark.slow) if n == "superellipse" else n
                  for n in NAMES]


@pytest.mark.parametrize("name", SLOW_ESTIMATES)
def test_estimates_recover_the_planted_curve(name):
    prof, model = _truth(name, seed=3)
    curve = prof.true_curve(400)
    fitted = type(model).from_estimate(curve)
    assert fitted, getattr(fitted, "message", "")
    assert np.max(np.abs(fitted.residuals(curve))) < 1e-5
    assert fitted.degeneracy(curve) is None
    rng = np.random.default_rng(0)
    sample = curve[np.sort(rng.choice(len(curve), type(model).min_samples, replace=False))]
    hyp = type(model).from_sample(sample)
    assert hyp or isinstance(hyp, EstimateFailure)


@pytest.mark.parametrize("name", NAMES)
def test_degenerate_input_is_a_falsy_failure_never_a_raise_or_a_warning(name):
    cls = MODELS[name]
    same = np.zeros((max(cls.min_samples, 2), 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for result in (cls.from_sample(same), cls.from_estimate(same)):
            assert not result
            assert isinstance(result, EstimateFailure) and result.message
        few = cls.from_estimate(np.zeros((1, 2)))
        assert not few
    with pytest.raises(DataError):
        cls.from_estimate(np.zeros((5, 3)))
    with pytest.raises(DataError):
        cls.from_estimate(np.array([[0.0, 1.0], [math.nan, 2.0]]))


@pytest.mark.parametrize("name", NAMES)
def test_degeneracy_says_none_or_why(name):
    prof, model = _truth(name)
    why = model.degeneracy(prof.true_curve(100))
    assert why is None or (isinstance(why, str) and why)
