"""analysis.protocol: one model object (step, step_many, tangent(x, p)) accepted by every estimator
and by the continuation, next to the old callables. Checked on systems with known answers:
the Henon map's fixed points and their multipliers (closed forms), its largest exponent
(0.4192 per iteration, Sprott's table) and exponent sum (ln b exactly, det J = -b), the logistic
map's period doubling at r = 3 exactly; and against the old call shapes, which must give the very
same numbers (the adapters add calls, never arithmetic)."""

import math

import numpy as np
import pytest

from analysis.continuation import PERIOD_DOUBLING, continuation, shoot, switch_period_doubling
from analysis.exponents import lyapunov, lyapunov_many, lyapunovspectrum
from analysis.protocol import (LockstepSteps, Model, Stepper, TangentMap, Steps, Tangents, TangentSteps,
                               lockstep_function, step_function, tangent_function)
from analysis.results import Result
from analysis.validate import ParameterError

A, B = 1.4, 0.3


class Henon:
    """The Henon map (x, y) -> (1 - a x^2 + y, b x) as a model; the parameter p of tangent is a."""

    def __init__(self, a=A, b=B):
        self.a, self.b = a, b
        self.steps = 0

    def step(self, X):
        X = np.asarray(X, dtype=float)
        self.steps += 1
        return np.stack([1 - self.a * X[:, 0] ** 2 + X[:, 1], self.b * X[:, 0]], axis=1)

    def step_many(self, X, ids):
        X = np.asarray(X, dtype=float)
        self.steps += 1
        return np.stack([1 - self.a * X[..., 0] ** 2 + X[..., 1], self.b * X[..., 0]], axis=-1)

    def tangent(self, x, p):
        return (np.array([1 - p * x[0] ** 2 + x[1], self.b * x[0]]),
                np.array([[-2 * p * x[0], 1.0], [self.b, 0.0]]), np.array([-x[0] ** 2, 0.0]))


class Logistic:
    """x -> r x (1 - x), parameter r: only the tangent of the protocol."""

    def tangent(self, x, r):
        return r * x * (1 - x), np.array([[r * (1 - 2 * x[0])]]), x * (1 - x)


def henon_fixed_points(a, b):
    """Both fixed points x = y / b of a x^2 + (1 - b) x - 1 = 0, with the multipliers
    mu = -a x +- sqrt(a^2 x^2 + b) of the Jacobian [[-2 a x, 1], [b, 0]]."""
    out = []
    for s in (1.0, -1.0):
        x = (-(1 - b) + s * math.sqrt((1 - b) ** 2 + 4 * a)) / (2 * a)
        r = math.sqrt(a * a * x * x + b)
        out.append((np.array([x, b * x]), sorted([-a * x + r, -a * x - r], key=abs, reverse=True)))
    return out


def test_a_model_is_recognised_structurally():
    h = Henon()
    assert isinstance(h, Model) and isinstance(h, Stepper) and isinstance(h, TangentMap)
    assert not isinstance(Logistic(), Stepper) and isinstance(Logistic(), TangentMap)


def test_shoot_finds_the_henon_fixed_points_and_their_multipliers():
    for x_exact, mu_exact in henon_fixed_points(A, B):
        fp = shoot(Henon(), x_exact + [0.05, -0.02], A)
        assert fp.ok and isinstance(fp, Result)
        # |G| <= tol = 1e-10 bounds |x - x*| by about tol / sigma_min(M - I), and the multipliers
        # of the Jacobian at x by 2 a |x - x*| more
        assert np.allclose(fp.x, x_exact, rtol=0, atol=1e-10)
        assert np.allclose(fp.multipliers.real, mu_exact, rtol=0, atol=1e-9)
        assert np.all(fp.multipliers.imag == 0)


def test_shoot_period_two_of_henon_sums_to_the_closed_form():
    # a period-2 orbit of x_{n+1} = 1 - a x_n^2 + b x_{n-1} has x_1 + x_2 = (1 - b) / a
    a = 1.0   # beyond a = 3 (1 - b)^2 / 4 = 0.3675 the 2-cycle exists
    fp = shoot(Henon(b=B), [1.0, 0.0], a, period=2)
    assert fp.ok and fp.period == 2
    assert fp.orbit[0, 0] + fp.orbit[1, 0] == pytest.approx((1 - B) / a, abs=1e-12)
    assert abs(fp.orbit[0, 0] - fp.orbit[1, 0]) > 0.1   # a genuine 2-cycle, not the fixed point


def test_logistic_period_doubling_at_three_through_the_protocol():
    # x* = 1 - 1/r has the multiplier 2 - r: -1 exactly at r = 3
    model = Logistic()
    br = continuation(model, [0.6], 2.5, 3.4, ds_max=0.02)
    assert br.ok and br.stop_reason == "p_stop"
    pd, = br.special_of(PERIOD_DOUBLING)
    assert abs(pd.value - 3.0) <= pd.locate_tol
    assert pd.x[0] == pytest.approx(2 / 3, abs=1e-7)
    assert pd.critical.real == pytest.approx(-1.0, abs=1e-7)
    # the period-2 branch born there: x = ((r + 1) +- sqrt((r + 1)(r - 3))) / (2 r). Near r = 3 its
    # multiplier 4 + 2r - r^2 tends to +1 and |G| <= 1e-10 pins x only to 1e-10 / |1 - mu|: compare
    # from r = 3.05 on (|1 - mu| >= 0.2)
    two = switch_period_doubling(model, pd, 3.4)
    assert two.ok and two.period == 2 and two.stop_reason == "p_stop" and two.values[0] > 3.0
    r, x = two.values, two.x[:, 0]
    root = np.sqrt((r + 1) * np.maximum(r - 3, 0.0))
    near = np.minimum(np.abs(x - (r + 1 + root) / (2 * r)), np.abs(x - (r + 1 - root) / (2 * r)))
    assert np.count_nonzero(r >= 3.05) > 3 and np.all(near[r >= 3.05] < 1e-8)
    # the old callable gives the very same branch
    old = continuation(model.tangent, [0.6], 2.5, 3.4, ds_max=0.02)
    assert np.array_equal(old.values, br.values) and np.array_equal(old.x, br.x)
    assert old.tangent_calls == br.tangent_calls


def test_henon_largest_exponent_through_the_protocol():
    # 30000 iterations: stderr ~0.0016, tolerance 0.01 (as in test_lyapunov)
    h = Henon()
    r = lyapunov(h, [0.1, 0.1], 1.0, 30_000, transient=1000, rng=1)
    assert r.ok and r.lambda1 == pytest.approx(0.4192, abs=0.01)
    assert h.steps == 31_000            # one call of step per interval, both trajectories in it
    # the old callable gives the very same numbers
    new = lyapunov(Henon(), [0.1, 0.1], 1.0, 2000, rng=1)
    old = lyapunov(Henon().step, [0.1, 0.1], 1.0, 2000, rng=1)
    assert old.lambda1 == new.lambda1 and np.array_equal(old.running, new.running)


def test_lockstep_and_single_agree_through_the_protocol():
    X0 = np.array([[0.1, 0.1], [0.0, 0.2], [-0.1, 0.05]])
    many = lyapunov_many(Henon(), X0, 1.0, 4000, transient=100)
    assert np.all(many.ok)
    for i, x0 in enumerate(X0):
        one = lyapunov(Henon(), x0, 1.0, 4000, transient=100)
        assert many.lambda1[i] == pytest.approx(one.lambda1, rel=1e-12, abs=1e-14)
    # a model with step only: lyapunov_many advances the stacked pairs with it
    same = lyapunov_many(Stepped(Henon()), X0, 1.0, 4000, transient=100)
    assert np.allclose(same.lambda1, many.lambda1, rtol=1e-12, atol=1e-14)


class Stepped:
    """A model with nothing but step (rows independent)."""

    def __init__(self, model):
        self.model = model

    def step(self, X):
        return self.model.step(X)


def test_henon_spectrum_through_the_protocol():
    r = lyapunovspectrum(Henon(), [0.1, 0.1], 1.0, 30_000, transient=1000, p=A)
    assert r.ok
    assert r.exponents[0] == pytest.approx(0.4192, abs=0.01)
    assert r.sum == pytest.approx(math.log(B), rel=1e-9)     # det J = -b exactly
    # the parameter reaches the map: at a = 0.2 the attracting fixed point has exponents ln|mu|
    (x_fp, mu), _ = henon_fixed_points(0.2, B)
    low = lyapunovspectrum(Henon(), x_fp, 1.0, 2000, transient=200, p=0.2)
    assert np.allclose(low.exponents, np.log(np.abs(mu)), rtol=0, atol=1e-9)
    # the old tangent_step callable and TangentSteps give the very same numbers
    h = Henon()

    def tangent_step(x):
        y, J, _ = h.tangent(x, A)
        return y, J

    new = lyapunovspectrum(h, [0.1, 0.1], 1.0, 2000, p=A)
    old = lyapunovspectrum(tangent_step, [0.1, 0.1], 1.0, 2000)
    assert np.array_equal(old.exponents, new.exponents) and np.array_equal(old.running, new.running)
    wrapped = lyapunovspectrum(TangentSteps(tangent_step), [0.1, 0.1], 1.0, 2000, p=A)
    assert np.array_equal(wrapped.exponents, new.exponents)


def test_adapters_wrap_the_old_call_shapes():
    h = Henon()
    X = np.array([[0.1, 0.2], [0.3, -0.1]])
    assert np.array_equal(Steps(h.step).step(X), h.step(X))
    assert np.array_equal(Steps(h.step).step_many(X[None], np.array([0]))[0], h.step(X))
    assert np.array_equal(LockstepSteps(h.step_many).step(X), h.step(X))
    y, J, Jp = Tangents(h.tangent).tangent(X[0], A)
    assert np.array_equal(J, h.tangent(X[0], A)[1]) and np.array_equal(Jp, h.tangent(X[0], A)[2])
    # a callable is always the old shape, even with protocol methods (a counting wrapper counts)
    assert step_function(h.step) == h.step and lockstep_function(h.step_many) == h.step_many
    assert tangent_function(h.tangent) == h.tangent
    assert step_function(h) == h.step and lockstep_function(h) == h.step_many


def test_a_wrong_model_is_a_parameter_error():
    with pytest.raises(ParameterError) as e:
        lyapunov(object(), [0.1, 0.1], 1.0, 100)
    assert e.value.name == "step"
    with pytest.raises(ParameterError) as e:
        continuation(Stepped(Henon()), [0.1, 0.1], 1.0, 1.2)
    assert e.value.name == "tangent"
    with pytest.raises(ParameterError) as e:
        lyapunovspectrum(Henon(), [0.1, 0.1], 1.0, 100)      # a model needs p
    assert e.value.name == "p"
    with pytest.raises(ParameterError) as e:
        lyapunovspectrum(lambda x: (x, np.eye(2)), [0.1, 0.1], 1.0, 100, p=1.0)   # a callable has none
    assert e.value.name == "p"
