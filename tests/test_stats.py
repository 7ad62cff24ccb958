"""The bootstrap 95 % intervals of report/stats.py (the claims' statistics: iqm_interval,
probability_of_improvement, iqm_ratio) against references computed here, not only
low <= estimate <= high: for a fixed sample, the percentile bootstrap by hand in numpy with the same
resamples (the same generator, seed and draws; the statistic and its quantiles computed here); the
exact bootstrap distribution, enumerated over every possible resample (no random draw at all); and
over synthetic samples of a known distribution, coverage of the true value in about 95 % of them.
scipy.stats.bootstrap is no reference here: SciPy is not installed, and its default (BCa) interval
is another method than the percentile interval these are."""

from __future__ import annotations

import itertools
import math
from collections import Counter

import numpy as np
import pytest
import torch

from uam_torchrl.report.stats import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    iqm_interval,
    iqm_ratio,
    probability_of_improvement,
)

# Fixed samples without ties, of sizes whose IQM drops int(n/4) = 1 value at each end.
X = np.array([3.1, 0.4, 7.7, 2.5, 5.0, 9.6, 4.2])
Y = np.array([1.9, 4.4, 0.8, 3.3, 6.1, 2.7])
LEVELS = (0.025, 0.975)  # a two-sided 95 % percentile interval


def _iqm(rows: np.ndarray) -> np.ndarray:
    """Interquartile mean of each row: the mean of what is left after dropping int(n/4) values at each end."""
    ordered = np.sort(rows, axis=-1)
    n = ordered.shape[-1]
    return ordered[..., n // 4 : n - n // 4].mean(-1)


def _win_rate(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) + P(X = Y) / 2 over all pairs, by counting each x's smaller and equal y in sorted y."""
    y = np.sort(y)
    below, upto = np.searchsorted(y, x, side="left"), np.searchsorted(y, x, side="right")
    return float((below + 0.5 * (upto - below)).sum() / (x.size * y.size))


def test_the_intervals_are_the_percentile_bootstrap_of_their_own_resamples():
    """The same resamples as the functions draw (TorchRL's bootstrap_estimate: torch.randint from a
    generator seeded BOOTSTRAP_SEED; the stratified ones: numpy's default_rng, each algorithm's seeds
    resampled on their own, first then second), the statistic and the 2.5 %/97.5 % quantiles
    (linear between order statistics, as numpy and torch both interpolate) computed here."""
    B = BOOTSTRAP_RESAMPLES
    draws = torch.randint(X.size, (B, X.size), generator=torch.Generator().manual_seed(BOOTSTRAP_SEED)).numpy()
    low, high = np.quantile(_iqm(X[draws]), LEVELS)
    got = iqm_interval(X)
    # bootstrap_estimate computes in torch's default dtype (float32): 1e-6 relative.
    assert (got.estimate, got.low, got.high) == pytest.approx((_iqm(X), low, high), rel=1e-6)
    assert got.n == X.size

    rng = np.random.default_rng(BOOTSTRAP_SEED)
    xs, ys = X[rng.integers(X.size, size=(B, X.size))], Y[rng.integers(Y.size, size=(B, Y.size))]
    low, high = np.quantile([_win_rate(a, b) for a, b in zip(xs, ys)], LEVELS)
    got = probability_of_improvement(X, Y)
    assert (got.estimate, got.low, got.high) == pytest.approx((_win_rate(X, Y), low, high), rel=1e-12)
    assert got.n == min(X.size, Y.size)

    rng = np.random.default_rng(BOOTSTRAP_SEED + 1)
    xs, ys = X[rng.integers(X.size, size=(B, X.size))], Y[rng.integers(Y.size, size=(B, Y.size))]
    low, high = np.quantile(_iqm(xs) / _iqm(ys), LEVELS)
    got = iqm_ratio(X, Y)
    assert (got.estimate, got.low, got.high) == pytest.approx((_iqm(X) / _iqm(Y), low, high), rel=1e-12)


def _resamples(values: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Every bootstrap resample of ``values`` (as a multiset: order does not change these
    statistics) and its probability, multinomial: n! / prod(counts!) / n**n."""
    n = values.size
    samples, weights = [], []
    for picks in itertools.combinations_with_replacement(range(n), n):
        counts = Counter(picks).values()
        samples.append(values[list(picks)])
        weights.append(math.factorial(n) / math.prod(math.factorial(c) for c in counts) / n**n)
    return samples, np.array(weights)


def _quantile(values: np.ndarray, weights: np.ndarray, level: float) -> float:
    """The exact distribution's quantile at ``level``: its smallest value with F(value) >= level."""
    order = np.argsort(values, kind="stable")
    cumulative = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cumulative, level - 1e-12)])


@pytest.mark.parametrize("statistic", ["iqm", "probability_of_improvement", "iqm_ratio"])
def test_the_intervals_agree_with_the_exact_bootstrap_distribution(statistic):
    """The bootstrap distribution of a 5-seed sample enumerated exactly (126 resamples of each
    algorithm, a product of both for the stratified ones), no random draw: each endpoint of the
    function's Monte Carlo interval lies between the exact distribution's quantiles at p - d and
    p + d. Derivation of d: with B resamples, the number of them below the exact quantile at a
    level q is Binomial(B, q); the empirical p-quantile falls below the exact (p - d)-quantile only
    if that count for q = p - d reaches p·B, 4 standard deviations above its mean for
    d = 4·sqrt(p(1 - p) / B) (0.014 at p = 0.025, B = 2000), and likewise above; linear
    interpolation moves it by one order statistic, 1/B in level, well inside d."""
    x, y = X[:5], Y[:5]
    xs, px = _resamples(x)
    if statistic == "iqm":
        values, weights, got = _iqm(np.array(xs)), px, iqm_interval(x)
    else:
        ys, py = _resamples(y)
        if statistic == "probability_of_improvement":
            table = np.array([[_win_rate(a, b) for b in ys] for a in xs])
            got = probability_of_improvement(x, y)
        else:
            table = _iqm(np.array(xs))[:, None] / _iqm(np.array(ys))[None, :]
            got = iqm_ratio(x, y)
        values, weights = table.ravel(), np.outer(px, py).ravel()
    assert weights.sum() == pytest.approx(1.0)
    slack = 1e-6 * np.abs(values).max()  # iqm_interval rounds to float32 on the way
    for endpoint, p in zip((got.low, got.high), LEVELS):
        d = 4 * math.sqrt(p * (1 - p) / BOOTSTRAP_RESAMPLES)
        assert _quantile(values, weights, p - d) - slack <= endpoint <= _quantile(values, weights, p + d) + slack, p


# Synthetic samples of known distributions: the interval's function, the size of each sample, a
# draw of them from rng, and the true value the interval estimates.
PHI = 0.5 * (1 + math.erf(0.5 / 2))  # P(X > Y) for X ~ N(0.5, 1), Y ~ N(0, 1): Phi(0.5 / sqrt(2))
COVERAGE_CASES = {
    # N(3, 1) is symmetric: its IQM (the mean of its middle half) is its mean, 3.
    "iqm": (lambda rng, n: (rng.normal(3.0, 1.0, n),), iqm_interval, 20, 3.0),
    "probability_of_improvement": (
        lambda rng, n: (rng.normal(0.5, 1.0, n), rng.normal(0.0, 1.0, n)),
        probability_of_improvement,
        12,
        PHI,
    ),
    # IQM(N(10, 1)) / IQM(N(5, 1)) = 10 / 5.
    "iqm_ratio": (lambda rng, n: (rng.normal(10.0, 1.0, n), rng.normal(5.0, 1.0, n)), iqm_ratio, 10, 2.0),
}
TRIALS = 400
SHORTFALL = 0.01  # the percentile bootstrap's undercoverage at these sizes, at most (measured 0.004-0.007)


@pytest.mark.parametrize("case", list(COVERAGE_CASES))
def test_the_95_percent_interval_covers_the_true_value_in_95_percent_of_samples(case):
    """TRIALS samples, each drawn afresh (the resamples are the same every call, fixed by
    BOOTSTRAP_SEED, and independent of the data): the number of intervals holding the true value is
    Binomial(TRIALS, c) for the interval's coverage c; for c = 0.95 its share has standard deviation
    sd = sqrt(0.95 · 0.05 / TRIALS) = 0.011. The percentile bootstrap covers a little less than its
    95 % with few seeds: measured over 20 000 samples with these draws, 0.943 (IQM, n = 20), 0.945
    (P(X > Y), n = 12), 0.946 (ratio, n = 10), and 0.90 at n = 5, which is why the sizes are not
    smaller. So the share must lie in [0.95 - SHORTFALL - 3 sd, 0.95 + 3 sd] = [0.907, 0.983], with
    SHORTFALL = 0.01 above those measured: a correct interval falls outside with a chance under
    0.3 %; an 80 % interval (about 0.79) or a 99.9 % one lies outside. The 95 % levels themselves
    are pinned by the tests above."""
    draw, interval, n, truth = COVERAGE_CASES[case]
    rng = np.random.default_rng(7)
    covered = 0
    for _ in range(TRIALS):
        got = interval(*draw(rng, n))
        covered += got.low <= truth <= got.high
    sd = math.sqrt(0.95 * 0.05 / TRIALS)
    assert 0.95 - SHORTFALL - 3 * sd <= covered / TRIALS <= 0.95 + 3 * sd, covered / TRIALS
