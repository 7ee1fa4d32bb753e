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

from .errors import InputDataError, ParameterError
from .validation import check_number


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

    Parameters
    ----------
    a, b:
        (n,) paired values (for example one estimator's RMS error per trial and the
        baseline's on the same trials).
    """
    x = _vector("a", a)
    y = _vector("b", b)
    if x.shape != y.shape:
        raise InputDataError(
            f"paired samples must have the same length, got {x.shape[0]} and {y.shape[0]}"
        )
    keep = ~(np.isnan(x) | np.isnan(y))
    d = x[keep] - y[keep]
    n = int(d.shape[0])
    if n == 0:
        return WilcoxonResult(float("nan"), float("nan"), 0)
    if np.all(d == 0.0):
        return WilcoxonResult(0.0, 1.0, n)
    from scipy import stats

    with warnings.catch_warnings():
        # scipy warns when it falls back from the exact to the normal approximation
        # (ties or zeros); the fallback is the documented behaviour we want.
        warnings.simplefilter("ignore", UserWarning)
        res = stats.wilcoxon(d, alternative="two-sided")
    return WilcoxonResult(float(res.statistic), float(res.pvalue), n)
