"""t-tests of chapter 2 against the published section 2.4 values and the textbook formulas."""

import numpy as np
import pytest
from scipy import stats as sps

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.stats import one_sample, two_sample


def sample_with(mean, sd, n=20, seed=0):
    """n values with exactly the given sample mean and standard deviation (ddof = 1)."""
    z = np.random.default_rng(seed).standard_normal(n)
    return (z - z.mean()) / z.std(ddof=1) * sd + mean


# Thesis section 2.4, relative steer delay (ms) per speed: M, SD, t(19), p.
DELAYS = [(-3.0, 25.89, -0.52, 0.6103), (-20.65, 25.93, -3.56, 0.0021),
          (-23.5, 20.88, -5.03, 0.0001), (-19.15, 18.19, -4.71, 0.0002)]


@pytest.mark.parametrize("mean, sd, t, p", DELAYS)
def test_one_sample_reproduces_section_2_4(mean, sd, t, p):
    res = one_sample(sample_with(mean, sd))
    assert res.dof == 19
    assert res.t == pytest.approx(t, abs=0.005)
    assert res.p == pytest.approx(p, abs=0.00005)
    assert res.samples[0].describe() == f"M = {mean:.2f}, SD = {sd:.2f}"
    assert res.describe().startswith(f"t(19) = {t:.2f}, p = ")


def test_two_sample_is_the_pooled_variance_t_test():
    a = sample_with(0.79, 0.08, seed=1)
    b = sample_with(0.76, 0.10, seed=2)
    res = two_sample(a, b)
    sp = np.sqrt((19 * 0.08**2 + 19 * 0.10**2) / 38)
    t = (0.79 - 0.76) / (sp * np.sqrt(2 / 20))
    assert res.dof == 38
    assert res.t == pytest.approx(t, rel=1e-10)
    assert res.p == pytest.approx(2 * sps.t.sf(abs(t), 38), rel=1e-10)
    assert not res.significant()
    assert res.describe() == f"t(38) = {t:.2f}, p = {2 * sps.t.sf(abs(t), 38):.4f}"


def test_two_sample_detects_a_real_difference():
    rng = np.random.default_rng(3)
    res = two_sample(rng.normal(1.0, 0.1, 20), rng.normal(0.8, 0.1, 20))
    assert res.t > 0 and res.significant()


def test_describe_prints_tiny_p_values_as_a_bound():
    res = one_sample(sample_with(-30.0, 5.0))
    assert res.p < 5e-5 and res.describe().endswith("p < 0.0001")


def test_rejects_single_value_groups():
    with pytest.raises(BikeoptInputError, match="at least 2"):
        two_sample([1.0], [1.0, 2.0])


def test_rejects_non_finite_values():
    with pytest.raises(BikeoptInputError, match="finite"):
        one_sample([1.0, np.nan, 2.0])
