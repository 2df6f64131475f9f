"""Student t-tests of chapter 2 (scipy.stats), reported as in thesis section 2.4.

- :func:`two_sample`: independent two-sample test with pooled variance (equal variances
  assumed, as 2.5 states), ``dof = n_a + n_b - 2`` (``t(38)`` for 20 + 20 riders).
- :func:`one_sample`: one-sample test against a population mean, ``dof = n - 1``.

Means and standard deviations are sample statistics (``ddof = 1``). A group without spread
(all values equal, e.g. identical delays) gives an infinite or undefined ``t``; scipy's
precision warning for that case is silenced, the value is reported as it is.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

from bikeopt.errors import BikeoptInputError


@dataclass(frozen=True)
class Sample:
    """Mean and sample standard deviation of one group.

    Attributes
    ----------
    n : int
        Number of values.
    mean : float
        Sample mean, in the unit of the values.
    sd : float
        Sample standard deviation (``ddof = 1``).
    """

    n: int
    mean: float
    sd: float

    def describe(self, digits: int = 2) -> str:
        """Mean and SD as section 2.4 prints them, e.g. ``"M = 0.79, SD = 0.08"``.

        Parameters
        ----------
        digits : int
            Decimals of both numbers.

        Returns
        -------
        str
        """
        return f"M = {self.mean:.{digits}f}, SD = {self.sd:.{digits}f}"


@dataclass(frozen=True)
class TTest:
    """Result of a t-test.

    Attributes
    ----------
    kind : {"two-sample", "one-sample"}
        Which test.
    samples : tuple of Sample
        Both groups (two-sample) or the one group (one-sample).
    t : float
        Statistic; for the two-sample test, positive when the first group's mean is larger.
    dof : float
        Degrees of freedom.
    p : float
        Two-sided p-value.
    """

    kind: str
    samples: tuple
    t: float
    dof: float
    p: float

    def significant(self, alpha: float = 0.05) -> bool:
        """Whether ``p < alpha`` (the thesis tests at 95 % confidence).

        Parameters
        ----------
        alpha : float
            Significance level.

        Returns
        -------
        bool
        """
        return self.p < alpha

    def describe(self, digits: int = 2) -> str:
        """The test as section 2.4 prints it, e.g. ``"t(38) = 1.00, p = 0.3222"``.

        The degrees of freedom are printed as an integer when they are one, ``p`` to the four
        decimals of section 2.4 (``p < 0.0001`` when that rounds to zero).

        Parameters
        ----------
        digits : int
            Decimals of ``t``.

        Returns
        -------
        str
        """
        dof = f"{self.dof:.0f}" if float(self.dof).is_integer() else f"{self.dof:.2f}"
        p = "p < 0.0001" if self.p < 0.00005 else f"p = {self.p:.4f}"
        return f"t({dof}) = {self.t:.{digits}f}, {p}"


def _sample(values, field, where) -> tuple[np.ndarray, Sample]:
    a = np.asarray(values, dtype=float)
    if a.ndim != 1 or a.shape[0] < 2:
        raise BikeoptInputError(field, a.shape, "at least 2 values in a 1-D sequence", where)
    if not np.all(np.isfinite(a)):
        raise BikeoptInputError(field, "non-finite values", "finite values", where)
    return a, Sample(n=int(a.shape[0]), mean=float(np.mean(a)), sd=float(np.std(a, ddof=1)))


def two_sample(a, b) -> TTest:
    """Independent two-sample t-test (pooled variance) of ``mean(a) = mean(b)``.

    Parameters
    ----------
    a, b : array_like, shape (n_a,), (n_b,)
        The two groups (e.g. PSC_x of haptics on and off at one speed), at least 2 finite
        values each.

    Returns
    -------
    TTest
    """
    where = "two-sample t-test"
    a, sa = _sample(a, "a", where)
    b, sb = _sample(b, "b", where)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.ttest_ind(a, b, equal_var=True)
    return TTest(kind="two-sample", samples=(sa, sb), t=float(res.statistic),
                 dof=float(sa.n + sb.n - 2), p=float(res.pvalue))


def one_sample(a, popmean: float = 0.0) -> TTest:
    """One-sample t-test of ``mean(a) = popmean``.

    Parameters
    ----------
    a : array_like, shape (n,)
        The sample (e.g. relative delays at one speed).
    popmean : float
        Hypothesised mean, default 0.

    Returns
    -------
    TTest
    """
    a, sa = _sample(a, "a", "one-sample t-test")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.ttest_1samp(a, popmean)
    return TTest(kind="one-sample", samples=(sa,), t=float(res.statistic), dof=float(sa.n - 1),
                 p=float(res.pvalue))
