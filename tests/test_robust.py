"""HAC sandwich covariance: white limit, statsmodels oracle, Andrews's constants, runs, coverage."""

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import lfilter

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.longrun import andrews_alpha, kernel, long_run_covariance, select_bandwidth
from bikeopt.estimation.robust import (
    fixed_b_critical_value,
    hac_covariance,
    scores_from_residuals,
    scores_from_stacked,
)

sm = pytest.importorskip("statsmodels.api")
sw = pytest.importorskip("statsmodels.stats.sandwich_covariance")


def ols(X, y):
    """Estimate, residual (model minus data), scores 2 r x_t and Hessian of V_N."""
    n = y.size
    theta = np.linalg.lstsq(X, y, rcond=None)[0]
    r = X @ theta - y
    return theta, r, 2.0 * r[:, None] * X, 2.0 / n * X.T @ X


def ar1(rng, rho, shape):
    return lfilter([1.0], [1.0, -rho], rng.normal(size=shape), axis=0)


@pytest.mark.parametrize("kern", ["bartlett", "parzen", "qs"])
def test_white_residuals_give_the_white_formula(kern):
    # Issue 13's acceptance test: bandwidth 0, residuals sigma * random signs, one channel.
    rng = np.random.default_rng(11)
    n, p, sigma = 600, 3, 0.3
    s = rng.choice([-1.0, 1.0], size=n)
    X = rng.normal(size=(n, p))
    X -= np.outer(s, s @ X) / n  # residuals of the fit are then exactly sigma * s
    y = X @ np.array([1.0, -2.0, 0.5]) + sigma * s
    theta, r, g, H = ols(X, y)
    assert np.ptp(np.abs(r)) < 1e-12
    white = 2.0 * np.mean(r**2) / (n - p) * np.linalg.inv(H)
    hac = hac_covariance(g, H, kernel=kern, bandwidth=0)
    np.testing.assert_allclose(hac.cov, white, rtol=1e-8, atol=0)
    assert hac.n_effective == pytest.approx(n, rel=1e-12)


@pytest.mark.parametrize("lags", [0, 3, 40])
def test_bartlett_equals_statsmodels_newey_west(lags):
    rng = np.random.default_rng(5)
    n = 800
    X = np.column_stack([np.ones(n), ar1(rng, 0.7, n), rng.normal(size=n)])
    y = X @ np.array([0.5, 1.0, -1.0]) + ar1(rng, 0.8, n)
    _, _, g, H = ols(X, y)
    ref = sm.OLS(y, X).fit(cov_type="HAC", cov_kwds={"maxlags": lags, "use_correction": True})
    # statsmodels' lag truncation L is the Bartlett bandwidth S = L + 1.
    hac = hac_covariance(g, H, kernel="bartlett", bandwidth=lags + 1)
    np.testing.assert_allclose(hac.cov, ref.cov_params(), rtol=1e-10, atol=0)


@pytest.mark.parametrize("kern, bw", [("parzen", 60.0), ("qs", 25.0)])
def test_other_kernels_equal_statsmodels_with_the_same_weights(kern, bw):
    rng = np.random.default_rng(6)
    n = 400
    X = np.column_stack([np.ones(n), ar1(rng, 0.9, n)])
    y = X @ np.array([0.5, 1.0]) + ar1(rng, 0.9, n)
    res = sm.OLS(y, X).fit()
    _, _, g, H = ols(X, y)
    weights = lambda nlags: kernel(kern, np.arange(nlags + 1) / bw)  # noqa: E731
    ref = sw.cov_hac_simple(res, nlags=n - 1, weights_func=weights, use_correction=True)
    np.testing.assert_allclose(hac_covariance(g, H, kernel=kern, bandwidth=bw).cov, ref,
                               rtol=1e-10, atol=0)


def test_runs_equal_statsmodels_panel_and_do_not_cross():
    rng = np.random.default_rng(8)
    lengths = [300, 500, 200]
    n = sum(lengths)
    X = np.column_stack([np.ones(n), ar1(rng, 0.9, n)])
    y = X @ np.array([0.5, 1.0]) + ar1(rng, 0.9, n)
    res = sm.OLS(y, X).fit()
    _, _, g, H = ols(X, y)
    edges = np.cumsum([0] + lengths)
    runs = [g[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]
    ref = sw.cov_nw_panel(res, 20, list(zip(edges[:-1], edges[1:], strict=True)),
                          use_correction="hac")
    hac = hac_covariance(runs, H, kernel="bartlett", bandwidth=21)
    np.testing.assert_allclose(hac.cov, ref, rtol=1e-10, atol=0)
    # The same scores as one series differ: lags across the run boundaries would show here.
    joined = hac_covariance(g, H, kernel="bartlett", bandwidth=21)
    assert np.max(np.abs(joined.cov - hac.cov) / np.abs(hac.cov)) > 1e-3


def test_fft_equals_direct_sum_and_runs_add_up():
    rng = np.random.default_rng(9)
    runs = [ar1(rng, 0.95, (k, 3)) for k in (700, 1300)]
    for kern in ("bartlett", "parzen", "qs"):
        for bw in (5.0, 80.0, 650.0):
            d = long_run_covariance(runs, kern, bw, method="direct")
            f = long_run_covariance(runs, kern, bw, method="fft")
            np.testing.assert_allclose(f, d, rtol=1e-11, atol=1e-11 * np.abs(d).max())
            each = sum(r.shape[0] * long_run_covariance(r, kern, bw) for r in runs) / 2000
            np.testing.assert_allclose(d, each, rtol=1e-12, atol=1e-12 * np.abs(d).max())


@pytest.mark.parametrize("kern, q, kq, int_k2", [("bartlett", 1, 1.0, 2 / 3),
                                                 ("parzen", 2, 6.0, 0.539285),
                                                 ("qs", 2, 1.421223, 1.0)])
def test_kernels_have_andrews_constants(kern, q, kq, int_k2):
    # Andrews (1991), p. 825 and 830: k_q = lim (1 - k(x)) / |x|^q and the integral of k^2.
    x = 1e-4
    assert (1.0 - kernel(kern, x)) / x**q == pytest.approx(kq, rel=1e-3)
    upper = np.inf if kern == "qs" else 1.0
    val = 2.0 * quad(lambda u: float(kernel(kern, u)) ** 2, 0, upper, limit=400)[0]
    assert val == pytest.approx(int_k2, rel=1e-5)


def test_andrews_rule_recovers_the_ar1_bandwidth():
    # For one AR(1) score alpha(1) = 4 rho^2 / ((1 - rho)^2 (1 + rho)^2), alpha(2) =
    # 4 rho^2 / (1 - rho)^4 (Andrews 1991, eq. 6.4 with p = 1).
    rng = np.random.default_rng(12)
    rho, n = 0.9, 200_000
    g = ar1(rng, rho, n)
    a1, a2 = andrews_alpha(g)
    assert a1 == pytest.approx(4 * rho**2 / ((1 - rho) ** 2 * (1 + rho) ** 2), rel=0.05)
    assert a2 == pytest.approx(4 * rho**2 / (1 - rho) ** 4, rel=0.05)
    assert select_bandwidth(g, "bartlett") == pytest.approx(1.1447 * (a1 * n) ** (1 / 3))
    assert select_bandwidth(g, "qs") == pytest.approx(1.3221 * (a2 * n) ** (1 / 5))


def test_newey_west_rule_matches_its_formula_on_true_autocovariances():
    rng = np.random.default_rng(13)
    rho, n = 0.8, 200_000
    g = ar1(rng, rho, n)
    m = int(np.floor(4 * (n / 100) ** (2 / 9)))
    sig = rho ** np.arange(m + 1)  # autocorrelations (the rule is scale-free)
    j = np.arange(1, m + 1)
    expected = 1.1447 * (n * (2 * np.sum(j * sig[1:]) / (1 + 2 * np.sum(sig[1:]))) ** 2) ** (1 / 3)
    assert select_bandwidth(g, "bartlett", "newey-west") == pytest.approx(expected, rel=0.03)


def test_effective_samples_of_ar1_scores():
    # White formula's N over the true long-run inflation (1 + rho) / (1 - rho).
    rng = np.random.default_rng(14)
    rho, n = 0.9, 200_000
    g = ar1(rng, rho, (n, 2))
    hac = hac_covariance(g, np.eye(2), bandwidth="andrews")
    assert hac.n_effective == pytest.approx(n * (1 - rho) / (1 + rho), rel=0.1)
    np.testing.assert_allclose(hac.inflation, (1 + rho) / (1 - rho), rtol=0.1)


def test_monte_carlo_coverage_ar1():
    # y = b0 + b1 x + e, x and e AR(1) with rho 0.95, N = 4000, 300 realizations (seeded).
    # Measured with this seed: the white formula's 95 % intervals cover 0.26 (b0) and 0.34
    # (b1); the QS sandwich with Andrews's bandwidth covers 0.89 and 0.93 (other seeds:
    # 0.89-0.89 and 0.93-0.94). Tolerance: white below 0.5, HAC within 0.07 of 0.95.
    rng = np.random.default_rng(0)
    n, reps, rho = 4000, 300, 0.95
    truth = np.array([1.0, 2.0])
    white_hits, hac_hits = np.zeros(2), np.zeros(2)
    for _ in range(reps):
        X = np.column_stack([np.ones(n), ar1(rng, rho, n)])
        y = X @ truth + ar1(rng, rho, n)
        theta, r, g, H = ols(X, y)
        white = 2.0 * np.mean(r**2) / (n - 2) * np.linalg.inv(H)
        hac = hac_covariance(g, H)
        white_hits += np.abs(theta - truth) <= 1.959964 * np.sqrt(np.diag(white))
        hac_hits += np.abs(theta - truth) <= 1.959964 * hac.std
    assert np.all(white_hits / reps < 0.5)
    assert np.all(np.abs(hac_hits / reps - 0.95) <= 0.07)


def test_fixed_b_reproduces_kiefer_vogelsang_table_1():
    # Kiefer & Vogelsang (2005), Table 1, Bartlett, 97.5 % quantile of the t statistic:
    # cv(b) = 1.9600 + 2.9694 b + 0.4160 b^2 - 0.5324 b^3.
    for b in (0.1, 0.3, 0.5):
        kv = 1.96 + 2.9694 * b + 0.4160 * b**2 - 0.5324 * b**3
        assert fixed_b_critical_value([5000], "bartlett", b * 5000, 0.95) == pytest.approx(
            kv, abs=0.06)
    assert fixed_b_critical_value([5000], "qs", 0.0, 0.95) == pytest.approx(1.96, abs=0.03)


def test_fixed_b_restores_coverage_at_a_large_bandwidth():
    # Bartlett with b = S / N = 0.2 on the AR(1) regression above (300 realizations). Measured:
    # normal critical value covers 0.84 and 0.86; the fixed-b value 2.56 covers 0.92 and 0.92.
    rng = np.random.default_rng(0)
    n, reps, rho = 4000, 300, 0.95
    truth = np.array([1.0, 2.0])
    cv = fixed_b_critical_value([n], "bartlett", 0.2 * n, 0.95)
    normal, fixed = np.zeros(2), np.zeros(2)
    for _ in range(reps):
        X = np.column_stack([np.ones(n), ar1(rng, rho, n)])
        y = X @ truth + ar1(rng, rho, n)
        theta, _, g, H = ols(X, y)
        std = hac_covariance(g, H, kernel="bartlett", bandwidth=0.2 * n).std
        normal += np.abs(theta - truth) <= 1.959964 * std
        fixed += np.abs(theta - truth) <= cv * std
    assert np.all(normal / reps < 0.89)
    assert np.all(fixed / reps > 0.895)
    assert np.all(fixed - normal >= 0.05 * reps)


def model(theta, t):
    """Two channels of a nonlinear model and their Jacobians."""
    a, b = theta
    y1, y2 = a * np.exp(-b * t), np.sin(a * t) * b
    J1 = np.column_stack([np.exp(-b * t), -a * t * np.exp(-b * t)])
    J2 = np.column_stack([t * np.cos(a * t) * b, np.sin(a * t)])
    return (y1, y2), (J1, J2)


def test_scores_are_gradients_of_the_per_sample_loss():
    rng = np.random.default_rng(15)
    t = np.linspace(0, 3, 50)
    targets = (rng.normal(size=50), rng.normal(size=50))
    w, s = (0.8, 0.2), (0.4, 2.0)
    theta = np.array([1.3, 0.7])

    def loss(th):
        ys, _ = model(th, t)
        return sum(wc * ((y - tg) / sc) ** 2 for y, tg, wc, sc in zip(ys, targets, w, s,
                                                                      strict=True))

    ys, Js = model(theta, t)
    g = scores_from_residuals([y - tg for y, tg in zip(ys, targets, strict=True)], Js, w, s)
    h = 1e-6
    fd = np.column_stack([(loss(theta + h * e) - loss(theta - h * e)) / (2 * h)
                          for e in np.eye(2)])
    np.testing.assert_allclose(g, fd, rtol=1e-7, atol=1e-9)
    # Stacked weighted residuals (GrayBoxCost.jacobian's layout), two runs of 30 and 20.
    rows_e, rows_J = [], []
    for sl in (slice(0, 30), slice(30, 50)):
        for y, tg, J, wc, sc in zip(ys, targets, Js, w, s, strict=True):
            rows_e.append(np.sqrt(wc) * (y[sl] - tg[sl]) / sc)
            rows_J.append(np.sqrt(wc) * J[sl] / sc)
    runs = scores_from_stacked(np.concatenate(rows_e), np.vstack(rows_J), [30, 20], 2)
    np.testing.assert_allclose(np.vstack(runs), g, rtol=1e-12, atol=1e-14)


def test_parameter_at_a_bound_is_left_out():
    rng = np.random.default_rng(16)
    n = 500
    X = np.column_stack([np.ones(n), ar1(rng, 0.8, n), rng.normal(size=n)])
    _, _, g, H = ols(X, X @ np.array([1.0, 1.0, 1.0]) + ar1(rng, 0.8, n))
    full = hac_covariance(g, H, bandwidth=30.0, at_bound=[False, True, False])
    keep = [0, 2]
    red = hac_covariance(g[:, keep], H[np.ix_(keep, keep)], bandwidth=30.0, n_residuals=n)
    assert np.all(np.isnan(full.cov[1])) and np.all(np.isnan(full.cov[:, 1]))
    # The correction uses all p = 3 columns, the reduced call p = 2.
    np.testing.assert_allclose(full.cov[np.ix_(keep, keep)] * (n - 3), red.cov * (n - 2),
                               rtol=1e-12)


def test_a_mean_in_the_scores_is_a_bias_not_a_variance():
    # Scores that do not average to zero (another cost's, or a gain's at a bound) give the
    # covariance of the same scores centred: a constant shift must not change it.
    rng = np.random.default_rng(17)
    n = 800
    X = np.column_stack([np.ones(n), ar1(rng, 0.8, n), rng.normal(size=n)])
    _, _, g, H = ols(X, X @ np.array([1.0, 1.0, 1.0]) + ar1(rng, 0.8, n))
    shifted = g + np.array([0.3, -2.0, 1.0]) * np.abs(g).mean(axis=0)
    for bw in (0.0, 25.0):
        np.testing.assert_allclose(hac_covariance(shifted, H, bandwidth=bw).cov,
                                   hac_covariance(g, H, bandwidth=bw).cov, rtol=1e-10)


@pytest.mark.parametrize("kwargs, field", [({"kernel": "hann"}, "kernel"),
                                           ({"bandwidth": -1.0}, "bandwidth"),
                                           ({"bandwidth": "silverman"}, "bandwidth"),
                                           ({"n_residuals": 2}, "n_residuals")])
def test_bad_input_is_named(kwargs, field):
    g = np.random.default_rng(1).normal(size=(50, 2))
    with pytest.raises(BikeoptInputError) as err:
        hac_covariance(g, np.eye(2), **kwargs)
    assert err.value.field == field
    with pytest.raises(BikeoptInputError, match="hessian"):
        hac_covariance(g, np.eye(3))
    with pytest.raises(BikeoptInputError, match="same p columns"):
        hac_covariance([g, g[:, :1]], np.eye(2))


def test_scores_of_a_gray_box_cost_average_to_its_adjoint_gradient():
    # Forward sensitivities (GrayBoxCost.jacobian) against the adjoint gradient, with the
    # thesis's weights and scales and the effort term (eq. 3.12), over two runs.
    from bikeopt.estimation.cost import FitRun, GrayBoxCost
    from bikeopt.loop.closedloop import ClosedLoop
    from bikeopt.model import bicycle, riders
    from bikeopt.thesis.conditions import LATERAL_COST

    loop = ClosedLoop(bicycle.steer_by_wire("on"), 2.8, riders.zero_delay())
    truth = np.array([-77.17, 2.26, -164.88, 32.75, -63.22, 3.51])
    rng = np.random.default_rng(17)
    runs = []
    for k, n in enumerate((1200, 900)):
        w = np.where((np.arange(n) % 400) < 40, 100.0, 0.0)
        sim = loop.simulate(w, truth, remnant=2.0 * rng.normal(size=n))
        runs.append(FitRun(f"r{k}", w, {c: sim[c].copy() for c in ("delta", "psi")}))
    cost = GrayBoxCost(loop, runs, LATERAL_COST, loop.rider.free_gains)
    x = truth * np.array([1.05, 0.9, 0.97, 1.1, 1.03, 0.95])
    e, J = cost.jacobian(x)
    scores = scores_from_stacked(e, J, [r.w.size for r in runs], len(LATERAL_COST))
    grad = cost.gradient(x)
    np.testing.assert_allclose(np.vstack(scores).mean(axis=0), grad, rtol=1e-7,
                               atol=1e-9 * np.abs(grad).max())
