"""Descriptive statistics of a study's evaluation trials, keyed by condition name.

A study's participants meet every condition (several repetitions each).  Everything
here works on the participants' cell means: per participant and condition (by its
``name``: conditions sharing a controller, such as ``c`` and ``c+ff``, or the clock and
``phase = "hmm"``, are separate cells), the mean over repetitions.

* effect sizes of a paired comparison ``A - B`` of those means ``d_i``: Cohen's
  ``d_z = mean(d) / sd(d)`` (Cohen 1988, eq. 2.3.5) and Hedges' ``g_z = J d_z``,
  ``J = 1 - 3 / (4 (n - 1) - 1)`` (Hedges 1981), with 95 % percentile bootstrap
  intervals over participants (Efron and Tibshirani 1993; seeded), from
  :data:`MIN_BOOTSTRAP` participants on;
* Friedman's test across the conditions of one intent (Friedman 1937), its p by
  permutation up to :data:`FRIEDMAN_PERMUTATION_MAX` participants, then every pair by the signed-rank test,
  Holm-corrected (Holm 1979);
* within-participant 95 % intervals of the condition means (Cousineau 2005 with
  Morey's 2008 correction), none for a condition without spread;
* the smallest effect size of interest of a metric (:func:`sesoi`).

The table is a list of ``trials.csv`` rows (:func:`assistlab.trials.study.results.read_rows`);
only evaluation trials count.  The tests of the study's hypotheses are in
:mod:`assistlab.trials.analysis.hypothesis_tests`.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
from scipy import stats

from assistlab.trials.analysis.holm import holm
from assistlab.trials.analysis.hypotheses import Sesoi
from assistlab.trials.analysis.signed_rank import signed_rank

ALPHA = 0.05
BOOTSTRAP = 2000
#: the fewest participants a bootstrap interval is drawn from: n participants have C(2n - 1, n) distinct
#: resamples (3 give 10, 5 give 126, 6 give 462) and a percentile interval of n < 6 is as wide as the few
#: extreme resamples make it (3 participants gave d_z [2.06, 19.25]); the percentile interval's coverage
#: falls short of 95 % well into small n (Efron and Tibshirani 1993, sec. 13.3)
MIN_BOOTSTRAP = 6
#: up to this many participants Friedman's p is a permutation test's (within-participant permutations);
#: the chi-square approximation is off at small n (3 participants x 3 conditions, chi2 = 6: 0.0498 vs the
#: exact 0.028)
FRIEDMAN_PERMUTATION_MAX = 8
#: the permutations of Friedman's test up to :data:`FRIEDMAN_PERMUTATION_MAX` participants
PERMUTATIONS = 20000
UNASSISTED = "none"
FRAME_COLUMNS = ["participant", "group", "condition", "controller", "intent", "order", "value"]


def evaluation_frame(rows: list[dict], metric: str) -> pd.DataFrame:
    """The evaluation trials as a frame of :data:`FRAME_COLUMNS` (finite values only).

    ``order`` is the trial's place in the participant's sequence (NaN when the rows do not say).
    """
    data = [{"participant": r["participant"], "group": r.get("group") or "", "condition": r["condition"],
             "controller": r["controller"], "intent": r.get("intent") or "as-demonstrated",
             "order": float(r["order"]) if r.get("order") is not None else math.nan, "value": float(r[metric])}
            for r in rows if r["stage"] == "evaluation" and r.get(metric) is not None]
    df = pd.DataFrame(data, columns=FRAME_COLUMNS)
    return df[np.isfinite(df["value"].to_numpy(float))].reset_index(drop=True)


def cell_means(df: pd.DataFrame) -> pd.DataFrame:
    """Participants x condition names: the mean over repetitions (NaN where a participant lacks a condition)."""
    return df.pivot_table(index="participant", columns="condition", values="value", aggfunc="mean")


def participant_groups(df: pd.DataFrame) -> pd.Series:
    """participant -> group (``""`` for a participant named by id)."""
    return df.groupby("participant")["group"].first()


def paired(wide: pd.DataFrame, a: str, b: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The cell means of ``a`` and ``b`` of the participants who have both, and those participants."""
    if a not in wide.columns or b not in wide.columns:
        return np.empty(0), np.empty(0), []
    pair = wide[[a, b]].dropna()
    return pair[a].to_numpy(float), pair[b].to_numpy(float), list(pair.index)


# --- effect sizes ---------------------------------------------------------------------------------

def cohens_dz(d: np.ndarray):
    """Cohen's d_z of paired differences along the last axis: mean / sample sd (NaN for n < 2 or sd 0)."""
    d = np.asarray(d, float)
    if d.shape[-1] < 2:
        return float("nan") if d.ndim == 1 else np.full(d.shape[:-1], np.nan)
    sd = d.std(axis=-1, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        dz = np.where(sd > 0, d.mean(axis=-1) / np.where(sd > 0, sd, 1.0), np.nan)
    return float(dz) if d.ndim == 1 else dz


def mean_ci(values) -> tuple[float, float, int]:
    """Mean, 95 % Student's t half-width (n - 1 degrees of freedom; NaN when n < 2) and n of ``values`` that are not NaN."""
    v = np.asarray([x for x in values if x == x], dtype=float)
    n = len(v)
    if n == 0:
        return float("nan"), float("nan"), 0
    if n == 1:
        return float(v[0]), float("nan"), 1
    half = stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)
    return float(v.mean()), float(half), n


def mean_of(d: np.ndarray):
    """Mean along the last axis (a bootstrap statistic)."""
    return np.mean(d, axis=-1)


def hedges_correction(n: int) -> float:
    """Hedges' small-sample factor J for n pairs (df = n - 1): ``1 - 3 / (4 df - 1)`` (NaN for n < 2)."""
    return 1.0 - 3.0 / (4.0 * (n - 1) - 1.0) if n >= 2 else float("nan")


def bootstrap_ci(d: np.ndarray, statistic, seed: int, n_boot: int = BOOTSTRAP) -> tuple[float, float]:
    """95 % percentile interval of ``statistic`` over participants resampled with replacement (seeded).

    ``statistic`` maps an array ``(..., n)`` to ``(...)`` (it gets all resamples at once).
    NaN below :data:`MIN_BOOTSTRAP` participants (too few distinct resamples to take
    percentiles of).
    """
    d = np.asarray(d, float)
    if len(d) < MIN_BOOTSTRAP:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(d), size=(n_boot, len(d)))
    values = np.asarray(statistic(d[idx]), float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.percentile(values, [2.5, 97.5])
    return float(lo), float(hi)


# --- non-parametric checks across the conditions of an intent -------------------------------------

def friedman(wide: pd.DataFrame, seed: int = 0) -> tuple[float, float]:
    """Friedman's chi-square and p over the columns of a participants x conditions table (needs >= 3 columns).

    Up to :data:`FRIEDMAN_PERMUTATION_MAX` participants the p is the permutation test's
    (:func:`friedman_permutation`), beyond it scipy's chi-square approximation.
    """
    res = stats.friedmanchisquare(*[wide[c].to_numpy() for c in wide.columns])
    if len(wide) <= FRIEDMAN_PERMUTATION_MAX:
        return float(res.statistic), friedman_permutation(wide.to_numpy(float), seed)
    return float(res.statistic), float(res.pvalue)


def rank_sum_statistic(ranks: np.ndarray) -> np.ndarray:
    """``sum_j R_j^2`` of within-row ranks ``(..., n, k)``: Friedman's chi-square is an increasing linear function
    of it for a given table's ties (Friedman 1937; Conover 1999, sec. 5.8)."""
    R = ranks.sum(axis=-2)
    return np.sum(R * R, axis=-1)


def friedman_permutation(table: np.ndarray, seed: int = 0, draws: int = PERMUTATIONS) -> float:
    """Friedman's p by permutation: the share of ``draws`` tables, each participant's ranks shuffled among the
    conditions (the null: conditions exchangeable within a participant; ties kept as midranks), whose statistic
    is at least the observed one, counting the observed table (Phipson and Smyth 2010: never 0).  Seeded; the
    p's standard error at 0.05 is 0.0015."""
    ranks = stats.rankdata(table, axis=1)
    rng = np.random.default_rng(np.random.SeedSequence([seed, *table.shape]))
    order = np.argsort(rng.random((draws, *ranks.shape)), axis=-1)
    shuffled = np.take_along_axis(np.broadcast_to(ranks, order.shape), order, axis=-1)
    hits = np.count_nonzero(rank_sum_statistic(shuffled) >= rank_sum_statistic(ranks) - 1e-9)
    return float((hits + 1) / (draws + 1))


def pairwise(wide: pd.DataFrame, conditions: list[str]):
    """Friedman across ``conditions`` and every pair by the signed-rank test, Holm-corrected.

    Returns ``(n, chi2, p, [(A, B, p, p_holm), ...])`` on the participants with every one of
    them, or None with fewer than 3 conditions, 2 participants or no variation.
    """
    sub = wide[[c for c in conditions if c in wide.columns]].dropna()
    if sub.shape[1] < 3 or len(sub) < 2 or np.ptp(sub.to_numpy()) == 0:
        return None
    chi2, p = friedman(sub)
    pairs = list(itertools.combinations(sub.columns, 2))
    raw = [signed_rank(sub[a].to_numpy() - sub[b].to_numpy())[1] for a, b in pairs]
    return len(sub), chi2, p, [(a, b, float(r), float(q)) for (a, b), r, q in zip(pairs, raw, holm(raw))]


# --- intervals for figures ------------------------------------------------------------------------

def within_intervals(wide: pd.DataFrame, level: float = 0.95) -> tuple[pd.Series, pd.Series, int]:
    """Condition means and within-participant interval half-widths over the participants with every column.

    Cousineau (2005): each participant's values are centred on the grand mean
    (``y_ij - mean_i + mean``), which takes the spread between participants out; Morey
    (2008): the variance of those normalised values times ``J / (J - 1)`` for ``J``
    conditions; half-width ``t_{n-1} sd / sqrt(n)``.  A condition in which every
    participant has the same value (no robot: its effort 0) has no interval (NaN) and
    is left out of the others' normalisation and ``J``: centring would lend it the others'
    spread.  NaN half-widths for one participant or fewer than two conditions with spread.
    Returns ``(means, half_widths, n)``.
    """
    full = wide.dropna()
    n = len(full)
    means = full.mean(axis=0)
    half = means * np.nan
    varying = full.loc[:, np.ptp(full.to_numpy(float), axis=0) > 0] if n else full
    J = varying.shape[1]
    if n < 2 or J < 2:
        return means, half, n
    normalised = varying.sub(varying.mean(axis=1), axis=0) + varying.to_numpy().mean()
    sd = normalised.std(axis=0, ddof=1) * math.sqrt(J / (J - 1))
    half[varying.columns] = stats.t.ppf(0.5 + level / 2, n - 1) * sd / math.sqrt(n)
    return means, half, n


# --- the smallest effect size of interest ---------------------------------------------------------

def unassisted_mean(rows: list[dict], metric: str) -> tuple[float, str]:
    """The mean of ``metric`` without assistance, and where it comes from.

    The participants' means over the evaluation conditions with controller ``none``
    (all of them, whatever their intent); a study without one falls back on acquisition
    run 1, which is unassisted by the protocol (paper Sec. IV).  NaN when neither has trials.
    """
    for stage, pick, where in (("evaluation", lambda r: r["controller"] == UNASSISTED, "the unassisted conditions"),
                               ("acquisition", lambda r: r["condition"] == "run1", "acquisition run 1 (unassisted)")):
        per: dict = {}
        for r in rows:
            v = r.get(metric)
            if r["stage"] == stage and pick(r) and v is not None and math.isfinite(v):
                per.setdefault(r["participant"], []).append(v)
        if per:
            return float(np.mean([np.mean(v) for v in per.values()])), where
    return float("nan"), "no unassisted trials"


def sesoi(spec: Sesoi, rows: list[dict], metric: str) -> tuple[float, str, float]:
    """The SESOI of ``metric`` in its SI unit, a phrase saying where it comes from, and the unassisted mean.

    An absolute SESOI is the study file's number; a relative one is that fraction of
    :func:`unassisted_mean`.  NaN (no equivalence test) when the unassisted mean is
    missing, zero or not finite.
    """
    base, where = unassisted_mean(rows, metric)
    if not spec.relative:
        return spec.value, "declared in the study file", base
    if not (math.isfinite(base) and base != 0):
        why = "the study has no unassisted trials" if base != base else f"the mean of {where} is 0"
        return float("nan"), f"none: {spec.value:.0%} of the unassisted mean, but {why}", base
    return abs(base) * spec.value, f"{spec.value:.0%} of the mean of {where}", base
