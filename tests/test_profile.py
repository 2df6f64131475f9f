"""Profile-cost intervals: Wald on a quadratic, brute-force grid on a nonlinear model, bounds."""

import numpy as np
import pytest
from scipy.optimize import least_squares, minimize_scalar

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.profile import profile_interval, profile_intervals

Z = 1.959964


class LinearLS:
    """``V_N = |X theta - y|^2 / N`` with exact derivatives."""

    def __init__(self, X, y):
        self.X, self.y, self.n = X, y, y.size

    def value(self, th):
        r = self.X @ th - self.y
        return float(r @ r / self.n)

    def gradient(self, th):
        return 2.0 / self.n * self.X.T @ (self.X @ th - self.y)

    def hessian(self, th):
        return 2.0 / self.n * self.X.T @ self.X


class Decay:
    """``V_N = mean (a exp(-b t) - y)^2``: nonlinear in ``b``."""

    def __init__(self, t, y):
        self.t, self.y, self.n = t, y, t.size

    def _r(self, th):
        e = np.exp(-th[1] * self.t)
        return th[0] * e - self.y, e

    def value(self, th):
        r, _ = self._r(th)
        return float(r @ r / self.n)

    def gradient(self, th):
        r, e = self._r(th)
        J = np.column_stack([e, -th[0] * self.t * e])
        return 2.0 / self.n * J.T @ r

    def hessian(self, th):
        r, e = self._r(th)
        J = np.column_stack([e, -th[0] * self.t * e])
        c = np.sum(-r * self.t * e)
        d2 = np.array([[0.0, c], [c, np.sum(r * th[0] * self.t**2 * e)]])
        return 2.0 / self.n * (J.T @ J + d2)


def linear_problem(seed=3, n=200):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 3))
    y = X @ np.array([1.0, -2.0, 0.5]) + 0.3 * rng.normal(size=n)
    f = LinearLS(X, y)
    theta = np.linalg.lstsq(X, y, rcond=None)[0]
    H = f.hessian(theta)
    cov = 2.0 * f.value(theta) / (n - 3) * np.linalg.inv(H)
    return f, theta, cov


def test_linear_profile_equals_wald():
    f, theta, cov = linear_problem()
    # A sandwich-like covariance unrelated to H: the calibration must follow it, not H.
    cov = cov @ np.diag([1.0, 4.0, 0.25]) @ cov / np.diag(cov).mean()
    sd = np.sqrt(np.diag(cov))
    res = profile_intervals(f, theta, np.full(3, -10.0), np.full(3, 10.0), cov)
    for r in res:
        i = r.index
        assert r.lower == pytest.approx(theta[i] - Z * sd[i], abs=1e-6 * sd[i])
        assert r.upper == pytest.approx(theta[i] + Z * sd[i], abs=1e-6 * sd[i])
        assert not (r.lower_at_bound or r.upper_at_bound or r.failures or r.better_optimum)
        assert np.all(np.diff(r.values) > 0) and r.converged.all()


def decay_problem():
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 4.0, 30)
    y = 2.0 * np.exp(-0.8 * t) + 0.25 * rng.normal(size=t.size)
    f = Decay(t, y)
    theta = least_squares(lambda x: f._r(x)[0], [2.0, 0.8], xtol=1e-15, ftol=1e-15,
                          gtol=1e-15).x
    cov = 2.0 * f.value(theta) / (t.size - 2) * np.linalg.inv(f.hessian(theta))
    return f, theta, cov


def grid_crossings(profile, centre, sd, level):
    """Crossings of ``profile(v) = level`` on a 4001-point grid, linearly interpolated."""
    grid = np.linspace(centre - 4 * sd, centre + 4 * sd, 4001)
    d = np.array([profile(v) for v in grid]) - level
    k = np.flatnonzero(np.diff(np.sign(d)))
    return grid[k] - d[k] * (grid[k + 1] - grid[k]) / (d[k + 1] - d[k])


def test_nonlinear_profile_matches_brute_force_grid():
    f, theta, cov = decay_problem()
    sd = np.sqrt(np.diag(cov))
    res = profile_intervals(f, theta, np.array([-10.0, -5.0]), np.array([10.0, 10.0]), cov)

    def over_b(v):  # a enters linearly: its minimum is closed-form
        e = np.exp(-v * f.t)
        return f.value([(f.y @ e) / (e @ e), v])

    def over_a(v):
        return minimize_scalar(lambda b: f.value([v, b]), bounds=(-5, 10), method="bounded",
                               options={"xatol": 1e-12}).fun

    v_hat = f.value(theta)
    for i, prof in ((0, over_a), (1, over_b)):
        r = res[i]
        ref = grid_crossings(prof, theta[i], sd[i], v_hat + r.delta)
        assert ref.size == 2
        np.testing.assert_allclose([r.lower, r.upper], ref, rtol=0, atol=1e-5 * sd[i])
    # The decay rate's interval is clearly asymmetric (measured: 0.45 sd longer above).
    b = res[1]
    assert (b.upper - theta[1]) - (theta[1] - b.lower) > 0.3 * sd[1]


def test_one_parameter_profile_is_the_cost_itself():
    f, theta, cov = decay_problem()

    class OnlyB:
        def value(self, th):
            return f.value([theta[0], th[0]])

        def gradient(self, th):
            return f.gradient([theta[0], th[0]])[1:]

        def hessian(self, th):
            return f.hessian([theta[0], th[0]])[1:, 1:]

    g = OnlyB()
    b = minimize_scalar(lambda v: g.value([v]), bounds=(0, 3), method="bounded",
                        options={"xatol": 1e-13}).x
    var = np.array([[cov[1, 1]]])
    r = profile_interval(g, [b], [-5.0], [10.0], 0, var)
    ref = grid_crossings(lambda v: g.value([v]), b, np.sqrt(var[0, 0]), g.value([b]) + r.delta)
    np.testing.assert_allclose([r.lower, r.upper], ref, atol=1e-5 * np.sqrt(var[0, 0]))


def test_near_a_bound_the_interval_is_one_sided():
    f, theta, cov = linear_problem()
    sd = np.sqrt(np.diag(cov))
    lower = np.full(3, -10.0)
    lower[0] = theta[0] - 1.0 * sd[0]
    r = profile_interval(f, theta, lower, np.full(3, 10.0), 0, cov)
    assert r.lower_at_bound and r.lower == lower[0] and not r.upper_at_bound
    assert r.upper == pytest.approx(theta[0] + Z * sd[0], abs=1e-6 * sd[0])


def test_at_a_bound_with_given_delta():
    f, theta_u, cov = linear_problem()
    sd = np.sqrt(np.diag(cov))
    lower = np.full(3, -10.0)
    lower[0] = theta_u[0] + 0.5 * sd[0]  # the unconstrained minimum lies below the bound
    rest = np.linalg.lstsq(f.X[:, 1:], f.y - f.X[:, 0] * lower[0], rcond=None)[0]
    theta = np.concatenate([[lower[0]], rest])
    cov_b = cov.copy()
    cov_b[0, :] = cov_b[:, 0] = np.nan  # as bikeopt.estimation.uncertainty reports it
    r = profile_interval(f, theta, lower, np.full(3, 10.0), 0, cov_b)
    assert np.isnan(r.upper) and "pass delta" in r.failures[0]
    delta = Z**2 * cov[0, 0] / 2.0 / np.linalg.inv(f.hessian(theta))[0, 0]
    r = profile_interval(f, theta, lower, np.full(3, 10.0), 0, cov_b, delta=delta)
    # Exact profile above the bound: p(v) = V_u + (v - theta_u)^2 / (2 [H^-1]_00).
    hinv = np.linalg.inv(f.hessian(theta))[0, 0]
    expected = theta_u[0] + np.sqrt((lower[0] - theta_u[0]) ** 2 + 2 * hinv * delta)
    assert r.lower_at_bound and r.lower == lower[0]
    assert r.upper == pytest.approx(expected, abs=1e-6 * sd[0])


def test_failed_inner_solves_are_recorded_not_raised():
    f, theta, cov = linear_problem()
    sd = np.sqrt(np.diag(cov))

    class Diverges(LinearLS):
        """NaN (a diverged loop) above theta_0 + 1.2 sd; raises below theta_1 - 1.2 sd."""

        def value(self, th):
            if th[1] < theta[1] - 1.2 * sd[1]:
                raise RuntimeError("simulation blew up")
            return super().value(th) if th[0] <= theta[0] + 1.2 * sd[0] else float("nan")

    g = Diverges(f.X, f.y)
    res = profile_intervals(g, theta, np.full(3, -10.0), np.full(3, 10.0), cov,
                            indices=[0, 1, 2])
    assert np.isnan(res[0].upper) and res[0].failures and not res[0].converged.all()
    assert res[0].lower == pytest.approx(theta[0] - Z * sd[0], abs=1e-6 * sd[0])
    assert np.isnan(res[1].lower) and "simulation blew up" in res[1].failures[0]
    assert res[1].upper == pytest.approx(theta[1] + Z * sd[1], abs=1e-6 * sd[1])
    assert res[2].upper == pytest.approx(theta[2] + Z * sd[2], abs=1e-6 * sd[2])


def test_bad_input_is_named():
    f, theta, cov = linear_problem()
    lo, hi = np.full(3, -10.0), np.full(3, 10.0)
    with pytest.raises(BikeoptInputError, match="index"):
        profile_interval(f, theta, lo, hi, 3, cov)
    with pytest.raises(BikeoptInputError, match="cov"):
        profile_interval(f, theta, lo, hi, 0, cov[:2, :2])
    with pytest.raises(BikeoptInputError, match="theta_hat"):
        profile_interval(f, theta, lo, np.full(3, 0.0), 0, cov)
