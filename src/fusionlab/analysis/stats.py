"""Summary statistics and the paired tests used to compare estimators.

Every function takes plain numbers (one value per trial or repetition) and treats
NaN as a missing value rather than an error: an estimator that diverged on one
trial should not stop the comparison of the others.

* :func:`summarize` — n, mean, SD, median and quartiles of one sample;
  :func:`bootstrap_mean_ci` — a bootstrap confidence interval of its mean;
  :func:`describe` / :func:`describe_groups` — both at once, per group.
* :func:`paired_wilcoxon` — one two-sided Wilcoxon signed-rank test;
  :func:`pairwise_wilcoxon` — every pair of estimators (or every estimator against a
  baseline) across trials, with a multiple-comparison correction
  (:func:`adjust_p_values`: Holm–Bonferroni by default, Benjamini–Hochberg,
  Bonferroni) and an effect size (:func:`rank_biserial`).
* :func:`friedman_test` — the Friedman test across three or more conditions
  (estimators, or sources such as speeds) on the trials every condition has.
* :func:`wilcoxon_smallest_p`, :func:`friedman_smallest_p`, :func:`holm_smallest_p`
  — the smallest p-value a test (or a Holm-adjusted family) can give at all with so
  few trials, so that a table can say "too few to test" instead of printing p = 1.
* :func:`load_trial_groups`, :func:`load_group_definitions` — BROAD's
  ``trials.json``; :func:`group_means`, :func:`group_means_table` — the
  benchmark's per-group averages (the mean over the trials of each group).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputDataError, ParameterError
from ..validation import check_number


@dataclass(frozen=True)
class Summary:
    """Descriptive statistics of the finite values of a sample.

    Attributes
    ----------
    n:
        Number of non-NaN values used.
    mean, sd:
        Mean and sample standard deviation (``ddof=1``; NaN when ``n < 2``).
    median, q1, q3:
        Median and first/third quartiles (linear interpolation between order
        statistics, numpy's default, "type 7").
    n_nan:
        Number of NaN values left out.

    Every statistic is NaN when ``n == 0``.
    """

    n: int
    mean: float
    sd: float
    median: float
    q1: float
    q3: float
    n_nan: int = 0

    @property
    def iqr(self) -> float:
        """Interquartile range ``q3 − q1`` (NaN when ``n == 0``)."""
        return self.q3 - self.q1


@dataclass(frozen=True)
class WilcoxonResult:
    """Result of :func:`paired_wilcoxon`.

    Attributes
    ----------
    statistic:
        The signed-rank statistic as scipy reports it for a two-sided test (the
        smaller of the positive- and negative-rank sums).
    p_value:
        Two-sided p-value.
    n:
        Number of complete pairs (both values non-NaN), zero differences included.
    """

    statistic: float
    p_value: float
    n: int


def _vector(name: str, values: ArrayLike) -> np.ndarray:
    a = np.atleast_1d(np.asarray(values, dtype=float))
    if a.ndim != 1:
        raise InputDataError(f"{name} must be one-dimensional, got shape {a.shape}")
    return a


def summarize(values: ArrayLike) -> Summary:
    """Summarise a sample, ignoring (and counting) NaN values.

    Parameters
    ----------
    values:
        (n,) numbers. ``±inf`` is kept as a value (it is not missing).
    """
    a = _vector("values", values)
    nan = np.isnan(a)
    x = a[~nan]
    n = int(x.shape[0])
    if n == 0:
        return Summary(0, np.nan, np.nan, np.nan, np.nan, np.nan, int(nan.sum()))
    q1, med, q3 = np.percentile(x, [25.0, 50.0, 75.0])
    sd = float(np.std(x, ddof=1)) if n >= 2 else float("nan")
    return Summary(n, float(np.mean(x)), sd, float(med), float(q1), float(q3), int(nan.sum()))


def _paired_differences(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """``a - b`` over the pairs where neither is NaN; the lengths must agree."""
    x = _vector("a", a)
    y = _vector("b", b)
    if x.shape != y.shape:
        raise InputDataError(
            f"paired samples must have the same length, got {x.shape[0]} and {y.shape[0]}"
        )
    keep = ~(np.isnan(x) | np.isnan(y))
    return x[keep] - y[keep]


def paired_wilcoxon(a: ArrayLike, b: ArrayLike) -> WilcoxonResult:
    """Two-sided Wilcoxon signed-rank test of the paired differences ``a − b``.

    Pairs with a NaN on either side are dropped. The test is
    :func:`scipy.stats.wilcoxon` with its defaults (zero differences discarded,
    ``zero_method="wilcox"``; exact distribution for small samples without ties).
    Degenerate cases never raise:

    * no complete pair: statistic and p-value NaN (there is nothing to test);
    * every difference zero: statistic 0.0 and p-value 1.0 (the samples are
      identical, no evidence of a difference).

    With very few non-zero differences the exact p-value cannot be small (one
    difference gives p = 1.0, two give at least 0.5); that is reported as is.

    Above :data:`ASYMPTOTIC_MIN_N` pairs scipy's default is the normal
    approximation; that branch is computed here directly (:func:`_signed_rank_asymptotic`,
    the same formula, equal to scipy's result to round-off) because scipy's
    per-call overhead dominates for the thousands of per-sample tests of a sweep.

    Parameters
    ----------
    a, b:
        (n,) paired values (for example one estimator's RMS error per trial and the
        baseline's on the same trials).
    """
    d = _paired_differences(a, b)
    n = int(d.shape[0])
    if n == 0:
        return WilcoxonResult(float("nan"), float("nan"), 0)
    if np.all(d == 0.0):
        return WilcoxonResult(0.0, 1.0, n)
    if n > ASYMPTOTIC_MIN_N:
        statistic, p = _signed_rank_asymptotic(d)
        return WilcoxonResult(statistic, p, n)
    from scipy import stats

    with warnings.catch_warnings():
        # scipy warns when it falls back from the exact to the normal approximation
        # (ties or zeros); the fallback is the documented behaviour we want.
        warnings.simplefilter("ignore", UserWarning)
        res = stats.wilcoxon(d, alternative="two-sided")
    return WilcoxonResult(float(res.statistic), float(res.pvalue), n)


#: scipy's ``wilcoxon(method="auto")`` uses the normal approximation above this many pairs.
ASYMPTOTIC_MIN_N = 50


def _signed_rank_asymptotic(d: np.ndarray) -> tuple[float, float]:
    """Two-sided signed-rank test of the differences ``d`` by the normal approximation.

    As :func:`scipy.stats.wilcoxon` with its defaults (``zero_method="wilcox"``,
    no continuity correction) does for more than 50 pairs: zeros are dropped, the
    ``n`` remaining ``|d|`` ranked (ties get their average rank), ``R+`` is the sum
    of the positive differences' ranks, ``z = (R+ - n(n+1)/4) / σ`` with
    ``σ² = (n(n+1)(2n+1) - Σ(t³ - t)/2) / 24`` over the tie groups' sizes ``t``,
    and ``p = 2 Φ(-|z|)`` (at most 1). Returns ``(min(R+, R-), p)``.
    """
    from scipy.special import ndtr

    nz = d[d != 0.0]
    a = np.abs(nz)
    order = np.argsort(a, kind="mergesort")
    sorted_a = a[order]
    # tie groups of the sorted values: starts and sizes; ranks 1..n, averaged per group
    starts = np.flatnonzero(np.concatenate(([True], sorted_a[1:] != sorted_a[:-1])))
    sizes = np.diff(np.append(starts, sorted_a.shape[0])).astype(float)
    group_rank = starts + (sizes + 1.0) / 2.0
    ranks = np.empty(sorted_a.shape[0])
    ranks[order] = np.repeat(group_rank, sizes.astype(np.intp))
    count = float(nz.shape[0])
    r_plus = float(np.sum(ranks[nz > 0.0]))
    r_minus = count * (count + 1.0) / 2.0 - r_plus
    mn = count * (count + 1.0) * 0.25
    se = math.sqrt((count * (count + 1.0) * (2.0 * count + 1.0)
                    - float(np.sum(sizes**3 - sizes)) / 2.0) / 24.0)
    z = (r_plus - mn) / se
    p = min(1.0, 2.0 * float(ndtr(-abs(z))))
    return min(r_plus, r_minus), p


# -- bootstrap confidence interval of the mean ----------------------------------------

BootstrapMethod = Literal["BCa", "percentile", "basic"]
_BOOTSTRAP_METHODS: tuple[str, ...] = ("BCa", "percentile", "basic")

#: Smallest sample for which a bootstrap interval is computed.
MIN_BOOTSTRAP_N = 3


@dataclass(frozen=True)
class ConfidenceInterval:
    """A two-sided confidence interval of a sample mean.

    Attributes
    ----------
    low, high:
        Bounds, in the unit of the values (NaN when not defined, see
        :func:`bootstrap_mean_ci`).
    confidence:
        Confidence level in (0, 1), for example 0.95.
    method:
        ``"BCa"``, ``"percentile"`` or ``"basic"`` (scipy's names).
    n_resamples:
        Number of bootstrap resamples drawn.
    n:
        Number of values used (NaN values left out).
    """

    low: float
    high: float
    confidence: float
    method: str
    n_resamples: int
    n: int


def _check_bootstrap_args(
    confidence: float, n_resamples: int, method: str, rng: int | np.random.Generator
) -> tuple[float, int, np.random.Generator]:
    level = check_number("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True)
    integer = isinstance(n_resamples, (int, np.integer)) and not isinstance(n_resamples, bool)
    if not integer or n_resamples < 1:
        raise ParameterError(f"n_resamples must be a positive integer, got {n_resamples!r}")
    if method not in _BOOTSTRAP_METHODS:
        raise ParameterError(
            f"method must be one of {', '.join(map(repr, _BOOTSTRAP_METHODS))}, got {method!r}"
        )
    if isinstance(rng, np.random.Generator):
        gen = rng
    elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        gen = np.random.default_rng(int(rng))
    else:
        raise ParameterError(
            f"rng must be an integer seed or a numpy Generator, got {rng!r}",
            hint="bootstrap intervals are always seeded so that results can be reproduced",
        )
    return level, int(n_resamples), gen


def bootstrap_mean_ci(
    values: ArrayLike,
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
    method: BootstrapMethod = "BCa",
    rng: int | np.random.Generator = 0,
) -> ConfidenceInterval:
    """Bootstrap confidence interval of the mean of a sample, ignoring NaN values.

    The interval is :func:`scipy.stats.bootstrap` of ``numpy.mean`` (one-sample,
    two-sided). The default is the bias-corrected and accelerated (BCa) interval:
    per-trial RMS errors are positive and right-skewed, and BCa corrects the
    percentile interval for both bias and skew (Efron & Tibshirani, *An
    Introduction to the Bootstrap*, 1993, ch. 14); ``"percentile"`` and ``"basic"``
    are available for comparison.

    Well-defined in every case, never raising for the data:

    * fewer than :data:`MIN_BOOTSTRAP_N` (3) values: ``low`` and ``high`` are NaN —
      with one or two values the resampling distribution has at most three
      distinct means and says nothing useful about coverage;
    * every value equal: the interval collapses to that value (every resample
      has the same mean);
    * a non-finite (``±inf``) value, or an interval scipy cannot form: NaN.

    Parameters
    ----------
    values:
        (n,) numbers, for example one RMS error per trial.
    confidence:
        Confidence level in (0, 1); default 0.95 (a 95 % interval).
    n_resamples:
        Number of bootstrap resamples; default 9999.
    method:
        ``"BCa"`` (default), ``"percentile"`` or ``"basic"``.
    rng:
        Seed (int, default 0) or a :class:`numpy.random.Generator`. The same seed
        and data give the same interval; a Generator passed in is advanced.

    Returns
    -------
    ConfidenceInterval
    """
    level, resamples, gen = _check_bootstrap_args(confidence, n_resamples, method, rng)
    a = _vector("values", values)
    x = a[~np.isnan(a)]
    n = int(x.shape[0])
    nan = float("nan")

    def result(low: float, high: float) -> ConfidenceInterval:
        return ConfidenceInterval(low, high, level, method, resamples, n)

    if n < MIN_BOOTSTRAP_N or not np.all(np.isfinite(x)):
        return result(nan, nan)
    if np.all(x == x[0]):
        return result(float(x[0]), float(x[0]))
    from scipy import stats

    with warnings.catch_warnings():
        # DegenerateDataWarning (an interval scipy cannot form) becomes NaN below
        warnings.simplefilter("ignore")
        res = stats.bootstrap(
            (x,), np.mean, n_resamples=resamples, confidence_level=level,
            method=method, rng=gen, vectorized=True, axis=-1,
        )
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(low) and math.isfinite(high)):
        return result(nan, nan)
    return result(low, high)


@dataclass(frozen=True)
class Description(Summary):
    """A :class:`Summary` plus a bootstrap confidence interval of the mean.

    Attributes
    ----------
    ci:
        :func:`bootstrap_mean_ci` of the same values (NaN bounds when ``n < 3``).
    """

    ci: ConfidenceInterval | None = None

    @property
    def ci_low(self) -> float:
        """Lower bound of the confidence interval of the mean."""
        return float("nan") if self.ci is None else self.ci.low

    @property
    def ci_high(self) -> float:
        """Upper bound of the confidence interval of the mean."""
        return float("nan") if self.ci is None else self.ci.high


def describe(
    values: ArrayLike,
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
    method: BootstrapMethod = "BCa",
    rng: int | np.random.Generator = 0,
) -> Description:
    """Mean ± SD, median and quartiles, and a bootstrap CI of the mean of a sample.

    NaN values are left out and counted, as in :func:`summarize`; the interval is
    :func:`bootstrap_mean_ci` with the given arguments.
    """
    s = summarize(values)
    ci = bootstrap_mean_ci(values, confidence=confidence, n_resamples=n_resamples,
                           method=method, rng=rng)
    return Description(s.n, s.mean, s.sd, s.median, s.q1, s.q3, s.n_nan, ci)


def describe_groups(
    groups: Mapping[str, ArrayLike],
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
    method: BootstrapMethod = "BCa",
    rng: int | np.random.Generator = 0,
) -> dict[str, Description]:
    """:func:`describe` every group (for example every estimator) of a mapping.

    Parameters
    ----------
    groups:
        Group name → (n,) values (one per trial); the result keeps this order.
    rng:
        An int seeds every group's bootstrap with that same seed, so a group's
        interval does not depend on which other groups are present; a Generator is
        shared and advanced group after group.
    """
    return {
        name: describe(v, confidence=confidence, n_resamples=n_resamples, method=method, rng=rng)
        for name, v in groups.items()
    }


# -- multiple comparisons -------------------------------------------------------------

CorrectionMethod = Literal["holm", "bh", "bonferroni", "none"]
_CORRECTIONS: tuple[str, ...] = ("holm", "bh", "bonferroni", "none")


def adjust_p_values(p_values: ArrayLike, method: CorrectionMethod = "holm") -> NDArray[np.float64]:
    """Adjust a family of p-values for multiple comparisons.

    Parameters
    ----------
    p_values:
        (m,) raw p-values in [0, 1]. NaN entries (tests that could not be run) stay
        NaN and are not counted in the family size ``m``.
    method:
        * ``"holm"`` (default) — Holm–Bonferroni step-down, controls the
          family-wise error rate: with the p-values sorted ascending,
          ``p̃_(i) = max_{j ≤ i} min(1, (m − j + 1)·p_(j))`` (i, j from 1);
        * ``"bh"`` — Benjamini–Hochberg step-up, controls the false discovery rate
          (:func:`scipy.stats.false_discovery_control`);
        * ``"bonferroni"`` — ``min(1, m·p)``;
        * ``"none"`` — the raw values.

    Returns
    -------
    (m,) adjusted p-values, in the order given.
    """
    if method not in _CORRECTIONS:
        raise ParameterError(
            f"correction must be one of {', '.join(map(repr, _CORRECTIONS))}, got {method!r}"
        )
    p = _vector("p_values", p_values)
    finite = ~np.isnan(p)
    if np.any((p[finite] < 0.0) | (p[finite] > 1.0)):
        raise InputDataError("p-values must lie in [0, 1]")
    out = np.full(p.shape, np.nan)
    x = p[finite]
    m = x.shape[0]
    if m == 0:
        return out
    if method == "none":
        adj = x.copy()
    elif method == "bonferroni":
        adj = np.minimum(1.0, m * x)
    elif method == "holm":
        order = np.argsort(x, kind="stable")
        stepped = np.minimum(1.0, (m - np.arange(m)) * x[order])
        adj = np.empty(m)
        adj[order] = np.maximum.accumulate(stepped)
    else:
        from scipy import stats

        adj = np.asarray(stats.false_discovery_control(x, method="bh"), dtype=float)
    out[finite] = adj
    return out


def rank_biserial(a: ArrayLike, b: ArrayLike) -> float:
    """Matched-pairs rank-biserial correlation of the paired differences ``a − b``.

    With the non-zero differences ranked by magnitude (ties get their average
    rank; zero differences are discarded, as in :func:`paired_wilcoxon`), ``r =
    (R₊ − R₋) / (R₊ + R₋)`` where ``R₊`` and ``R₋`` are the rank sums of the positive
    and negative differences (Kerby, *Comprehensive Psychology* 3, 2014). ``r`` lies in
    [−1, 1]: +1 when ``a`` is larger on every pair, −1 when smaller, 0 when balanced.
    For an error metric a negative ``r`` means ``a`` has the smaller errors.

    Pairs with a NaN are dropped. Returns NaN without a complete pair and 0.0 when
    every difference is zero.
    """
    d = _paired_differences(a, b)
    if d.shape[0] == 0:
        return float("nan")
    d = d[d != 0.0]
    if d.shape[0] == 0:
        return 0.0
    from scipy import stats

    ranks = stats.rankdata(np.abs(d))
    plus = float(ranks[d > 0].sum())
    minus = float(ranks[d < 0].sum())
    return (plus - minus) / (plus + minus)


@dataclass(frozen=True)
class PairwiseResult:
    """One paired comparison of :func:`pairwise_wilcoxon`.

    Attributes
    ----------
    a, b:
        The two estimators; differences are ``a − b`` (with a baseline, ``b`` is
        the baseline).
    n:
        Number of trials with a value for both (zero differences included).
    statistic, p_value:
        Two-sided Wilcoxon signed-rank test (:func:`paired_wilcoxon`).
    p_adjusted:
        ``p_value`` adjusted over the family of comparisons of one call
        (:func:`adjust_p_values` with ``correction``).
    rank_biserial:
        Effect size, the matched-pairs rank-biserial correlation of ``a − b`` in
        [−1, 1] (:func:`rank_biserial`); negative when ``a`` is mostly smaller.
    median_difference:
        Median of the paired differences ``a − b``, in the unit of the values.
    correction:
        The correction method used for ``p_adjusted``.
    """

    a: str
    b: str
    n: int
    statistic: float
    p_value: float
    p_adjusted: float
    rank_biserial: float
    median_difference: float
    correction: str


def pairwise_wilcoxon(
    table: Mapping[str, Mapping[str, float]],
    *,
    baseline: str | None = None,
    correction: CorrectionMethod = "holm",
) -> list[PairwiseResult]:
    """Paired Wilcoxon signed-rank tests between estimators across trials.

    Parameters
    ----------
    table:
        Estimator → trial → value (for example the RMS inclination error, deg, of
        each estimator on each trial). Two estimators are paired on the trials both
        have; a NaN value is a missing value (the pair is dropped).
    baseline:
        ``None`` (default): every pair ``(a, b)`` of estimators, ``a`` before ``b``
        in the table's order. An estimator name: every other estimator against it,
        ``(estimator, baseline)``, in table order.
    correction:
        Multiple-comparison correction over all comparisons of this call:
        ``"holm"`` (default, Holm–Bonferroni), ``"bh"`` (Benjamini–Hochberg),
        ``"bonferroni"`` or ``"none"`` (see :func:`adjust_p_values`). Comparisons
        without any complete pair have NaN p-values and do not count.

    Returns
    -------
    list of PairwiseResult, in the order described under ``baseline``.
    """
    if correction not in _CORRECTIONS:
        raise ParameterError(
            f"correction must be one of {', '.join(map(repr, _CORRECTIONS))}, got {correction!r}"
        )
    names = list(table)
    if baseline is None:
        pairs = list(itertools.combinations(names, 2))
    else:
        if baseline not in table:
            raise ParameterError(
                f"baseline {baseline!r} is not one of the estimators",
                hint="estimators: " + ", ".join(map(repr, names)),
            )
        pairs = [(e, baseline) for e in names if e != baseline]
    raw = []
    for a, b in pairs:
        va, vb = table[a], table[b]
        trials = [t for t in va if t in vb]
        x = np.array([va[t] for t in trials], dtype=float)
        y = np.array([vb[t] for t in trials], dtype=float)
        w = paired_wilcoxon(x, y)
        keep = ~(np.isnan(x) | np.isnan(y))
        med = float(np.median(x[keep] - y[keep])) if np.any(keep) else float("nan")
        raw.append((a, b, w, rank_biserial(x, y), med))
    adjusted = adjust_p_values([r[2].p_value for r in raw], correction)
    return [
        PairwiseResult(a, b, w.n, w.statistic, w.p_value, float(p_adj), r, med, correction)
        for (a, b, w, r, med), p_adj in zip(raw, adjusted)
    ]


@dataclass(frozen=True)
class FriedmanResult:
    """Result of :func:`friedman_test`.

    Attributes
    ----------
    statistic:
        Friedman's chi-square statistic (tie-corrected, as scipy computes it).
    p_value:
        p-value from the chi-square distribution with ``k − 1`` degrees of freedom.
    n:
        Number of complete blocks (trials with a non-NaN value for every condition).
    k:
        Number of conditions compared.
    conditions:
        Their names, in table order.
    """

    statistic: float
    p_value: float
    n: int
    k: int
    conditions: tuple[str, ...]


def friedman_test(table: Mapping[str, Mapping[str, float]]) -> FriedmanResult:
    """Friedman test of ``k >= 3`` related samples: condition → trial → value.

    The blocks are the trials present, with a non-NaN value, in every condition
    (the others are left out); the test is :func:`scipy.stats.friedmanchisquare`
    on them. Degenerate cases never raise: fewer than two complete blocks give NaN
    statistic and p-value; blocks whose values are all tied within every block (no
    ranking information at all) give statistic 0.0 and p-value 1.0.

    Raises
    ------
    ParameterError
        Fewer than three conditions (use :func:`paired_wilcoxon` for two).
    """
    names = list(table)
    if len(names) < 3:
        raise ParameterError(f"the Friedman test needs at least three conditions, got {len(names)}",
                             hint="compare two conditions with paired_wilcoxon")
    common = [t for t in table[names[0]] if all(t in table[c] for c in names[1:])]
    data = np.array([[float(table[c][t]) for c in names] for t in common], dtype=float).reshape(-1, len(names))
    data = data[~np.any(np.isnan(data), axis=1)]
    n = int(data.shape[0])
    if n < 2:
        return FriedmanResult(float("nan"), float("nan"), n, len(names), tuple(names))
    if np.all(data == data[:, :1]):
        return FriedmanResult(0.0, 1.0, n, len(names), tuple(names))
    from scipy import stats

    res = stats.friedmanchisquare(*data.T)
    return FriedmanResult(float(res.statistic), float(res.pvalue), n, len(names), tuple(names))


# -- what a test can say at all ------------------------------------------------------


def wilcoxon_smallest_p(n: int) -> float:
    """The smallest two-sided p-value the exact signed-rank test can give on ``n`` pairs.

    It is reached when every difference has the same sign: ``2 / 2**n`` (``P(W = 0)``
    is ``1 / 2**n`` under the null, doubled for two sides), so with 5 pairs no
    result can be significant at 0.05 (0.0625) and with 6 the best is 0.031.
    Zero differences are discarded by the test, which only raises this floor, so
    for ``n`` complete pairs it is a lower bound. 1.0 when ``n < 2``.
    """
    if n < 2:
        return 1.0
    return min(1.0, 2.0 / 2.0 ** n)


def friedman_smallest_p(n: int, k: int) -> float:
    """The smallest p-value the Friedman test (chi-square approximation) can give
    with ``n`` blocks and ``k`` conditions.

    The statistic is largest, ``n (k − 1)``, when every block ranks the conditions
    the same way; its chi-square tail with ``k − 1`` degrees of freedom is the floor.
    1.0 when ``n < 2`` or ``k < 2``.
    """
    if n < 2 or k < 2:
        return 1.0
    from scipy import stats

    return float(stats.chi2.sf(n * (k - 1), k - 1))


def holm_smallest_p(smallest: Sequence[float]) -> float:
    """The smallest Holm-adjusted p-value a family of tests can reach.

    ``smallest`` holds each test's own floor (:func:`wilcoxon_smallest_p`); Holm
    multiplies the smallest raw p-value by the family size ``m``, and every other
    adjusted p-value is at least that, so no test of the family can go below
    ``min(1, m · min(smallest))``.
    """
    if not smallest:
        return 1.0
    return min(1.0, len(smallest) * min(smallest))


def wilcoxon_pairs_needed(alpha: float = 0.05, comparisons: int = 1) -> int:
    """The fewest pairs with which the exact two-sided signed-rank test can reach
    ``p < alpha`` after Holm's adjustment over ``comparisons`` tests (6 at 0.05 for
    one test, 8 for five)."""
    n = 2
    while comparisons * wilcoxon_smallest_p(n) >= alpha:
        n += 1
    return n


# -- trial groups (BROAD trials.json) -------------------------------------------------


@dataclass(frozen=True)
class TrialGroup:
    """One trial group declared in ``trials.json``.

    Attributes
    ----------
    name:
        Group name, for example ``"rotation"``.
    level:
        Depth in the benchmark's hierarchy: 0 ``all_trials``, 1 ``undisturbed`` /
        ``disturbed``, 2 the groups within those.
    category:
        What a level-2 group classifies (``"motion"``, ``"speed"``, ``"breaks"``,
        ``"disturbance"``); empty for levels 0 and 1.
    """

    name: str
    level: int
    category: str = ""


def _read_trials_json(path: str | os.PathLike[str] | None) -> tuple[dict, str]:
    if path is None:
        from ..data import broad_sample_dir

        file = broad_sample_dir() / "trials.json"
    else:
        file = Path(path)
    where = str(file)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputDataError("trial list not found", where=where) from None
    except OSError as exc:
        raise InputDataError(f"cannot read the trial list ({exc})", where=where) from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputDataError(f"invalid JSON: {exc.msg}", where=f"{where}:{exc.lineno}") from exc
    if not isinstance(doc, dict):
        raise InputDataError("the trial list must be a JSON object", where=where)
    return doc, where


def _group_definitions(doc: dict, where: str) -> list[TrialGroup]:
    raw = doc.get("groups")
    if not isinstance(raw, list):
        raise InputDataError("field 'groups' must be a list of group objects", where=where)
    out = []
    for i, g in enumerate(raw):
        field = f"groups[{i}]"
        if not isinstance(g, dict) or not isinstance(g.get("name"), str):
            raise InputDataError(f"{field} must be an object with a string 'name'", where=where)
        level = g.get("level", 0)
        if isinstance(level, bool) or not isinstance(level, int):
            raise InputDataError(f"{field}.level must be an integer, got {level!r}", where=where)
        category = g.get("category", "")
        if not isinstance(category, str):
            raise InputDataError(
                f"{field}.category must be a string, got {category!r}", where=where
            )
        out.append(TrialGroup(g["name"], level, category))
    return out


def load_group_definitions(path: str | os.PathLike[str] | None = None) -> list[TrialGroup]:
    """The trial groups declared in a BROAD ``trials.json``, in the file's order.

    The order is the benchmark's reporting order (``all_trials``, ``undisturbed``
    and its groups, ``disturbed`` and its groups).

    Parameters
    ----------
    path:
        The ``trials.json`` file; ``None`` (default) reads the one shipped with the
        BROAD sample (:func:`fusionlab.data.broad_sample_dir`).

    Raises
    ------
    InputDataError
        A missing or unreadable file, invalid JSON (the message names the line), or
        a malformed ``groups`` field (the message names the entry).
    """
    doc, where = _read_trials_json(path)
    return _group_definitions(doc, where)


def load_trial_groups(path: str | os.PathLike[str] | None = None) -> dict[str, list[str]]:
    """Trial → the groups it belongs to, from a BROAD ``trials.json``.

    Parameters
    ----------
    path:
        The ``trials.json`` file; ``None`` (default) reads the shipped one. Its
        ``trials`` object maps each trial name (the HDF5 file's stem, for example
        ``"02_undisturbed_slow_rotation_B"``) to an object with a ``groups`` list.

    Returns
    -------
    dict
        In the file's trial order; each list in the file's order. Use
        :func:`load_group_definitions` for the group order and levels.

    Raises
    ------
    InputDataError
        A missing or unreadable file, invalid JSON, a malformed ``trials`` entry, or
        (when the file declares ``groups``) a trial in an undeclared group; the
        message names the file and the field.
    """
    doc, where = _read_trials_json(path)
    trials = doc.get("trials")
    if not isinstance(trials, dict):
        raise InputDataError("field 'trials' must be an object of trial entries", where=where)
    declared = None
    if "groups" in doc:
        declared = {g.name for g in _group_definitions(doc, where)}
    out: dict[str, list[str]] = {}
    for name, entry in trials.items():
        field = f"trials.{name}.groups"
        groups = entry.get("groups") if isinstance(entry, dict) else None
        if not isinstance(groups, list) or not all(isinstance(g, str) for g in groups):
            raise InputDataError(f"{field} must be a list of group names", where=where)
        if declared is not None:
            unknown = [g for g in groups if g not in declared]
            if unknown:
                raise InputDataError(
                    f"{field} names undeclared group {unknown[0]!r}", where=where,
                    hint="declare it under 'groups'",
                )
        out[str(name)] = list(groups)
    return out


@dataclass(frozen=True)
class GroupMean:
    """The mean of one trial group (:func:`group_means`).

    Attributes
    ----------
    group:
        Group name.
    mean:
        Mean of the finite values of the group's trials (NaN when there are none).
    n:
        Number of trials averaged.
    n_nan:
        Number of the group's trials whose value was NaN (left out).
    trials:
        The trials averaged, in the order of ``values``.
    """

    group: str
    mean: float
    n: int
    n_nan: int
    trials: tuple[str, ...]


def group_means(
    values: Mapping[str, float],
    membership: Mapping[str, Sequence[str]],
    *,
    groups: Sequence[str] | None = None,
) -> dict[str, GroupMean]:
    """Average per-trial values over trial groups, the BROAD benchmark's rule.

    A group's value is the plain mean over the trials in the group (each trial
    counts once, whatever its length). Trials of the group missing from ``values``
    (for example the trials of the full dataset not in the shipped sample) do not
    take part; a NaN value is left out and counted in ``n_nan``. Compare
    estimators on a group only when their ``n`` agree.

    Parameters
    ----------
    values:
        Trial → value, for example one estimator's RMS error (deg) per trial.
    membership:
        Trial → its groups, as :func:`load_trial_groups` returns.
    groups:
        The groups to report, in this order; a group without any trial of
        ``values`` is reported with ``n == 0`` and a NaN mean. ``None`` (default):
        every group with at least one trial of ``values``, in order of first
        appearance in ``membership``. Pass ``[g.name for g in
        load_group_definitions()]`` for the benchmark's order.

    Raises
    ------
    InputDataError
        A trial of ``values`` that ``membership`` does not list.
    """
    import difflib

    for trial in values:
        if trial not in membership:
            close = difflib.get_close_matches(str(trial), [str(t) for t in membership], n=1)
            raise InputDataError(
                f"trial {trial!r} is not in the trial-group list",
                hint=f"did you mean {close[0]!r}?" if close else "trial names are file stems",
            )
    if groups is None:
        order: list[str] = []
        for trial, gs in membership.items():
            if trial in values:
                order.extend(g for g in gs if g not in order)
    else:
        order = list(groups)
    out = {}
    for g in order:
        members = [t for t in values if g in membership[t]]
        v = np.array([values[t] for t in members], dtype=float)
        ok = ~np.isnan(v)
        used = tuple(t for t, k in zip(members, ok) if k)
        mean = float(np.mean(v[ok])) if np.any(ok) else float("nan")
        out[g] = GroupMean(g, mean, len(used), int((~ok).sum()), used)
    return out


def group_means_table(
    table: Mapping[str, Mapping[str, float]],
    membership: Mapping[str, Sequence[str]],
    *,
    groups: Sequence[str] | None = None,
) -> dict[str, dict[str, GroupMean]]:
    """:func:`group_means` for every estimator of an estimator → trial → value table.

    With ``groups=None`` every estimator reports the groups found over all
    estimators' trials, in one common order, so the result is a full table.
    """
    if groups is None:
        seen = set().union(*(set(v) for v in table.values())) if table else set()
        order: list[str] = []
        for trial, gs in membership.items():
            if trial in seen:
                order.extend(g for g in gs if g not in order)
        groups = order
    return {est: group_means(vals, membership, groups=groups) for est, vals in table.items()}
