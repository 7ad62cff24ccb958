"""The figures RL researchers read, after Agarwal et al. (2021), "Deep RL at the edge of the statistical
precipice" (NeurIPS), computed with their package, rliable: interval estimates of the median, the
interquartile mean (IQM), the mean and the optimality gap with stratified-bootstrap 95 % CIs, the
probability of improvement of one algorithm over another, and performance profiles.

Scores
------
A score is normalised so that 1 is the best any policy could do: here a run's passengers delivered in
an evaluation episode as a share of that episode's perfect-information upper bound (report/bound.py;
``python -m uam_torchrl.oracle`` writes the bounds). Every evaluation plays the same episodes
(eval.seed), so episode k is the same demand for every run and every algorithm.

rliable aggregates a (runs × tasks) matrix per algorithm. Our 100 evaluation episodes are not 100
tasks: they are draws of one task (one map, one observability), and treating them as tasks would
let the 100 episodes of one run count as 100 independent results. So, **per run first**:

- interval estimates and the probability of improvement read one score per run, the mean share
  over its evaluation episodes: a (runs × 1) matrix (tasks = 1). The bootstrap resamples runs
  (seeds), the unit that is repeated, as rliable's stratified bootstrap does with one stratum;
- the performance profile reads the per-episode shares, a (runs × episodes) matrix: the fraction
  of (run, episode) pairs whose share is above τ, for τ in [0, 1] (rliable's score distribution).
  Its CI resamples runs within each episode (rliable's stratified bootstrap, the episodes as strata).

With one task, rliable's ``aggregate_median`` (the median over tasks of each task's mean over runs)
is the mean over runs; the median here is the median over runs (all scores pooled, as
``aggregate_iqm`` pools them). The IQM, mean and optimality gap are rliable's
(``metrics.aggregate_iqm``: scipy's trim_mean, 25 % cut at each end; the optimality gap: 1 − the mean
of the scores clipped at 1, i.e. how far below the bound the runs are on average).

Bootstrap: percentile intervals over ``stats.BOOTSTRAP_RESAMPLES`` (2 000) resamples, as the claims'
statistics (report/stats.py) use. rliable's stratified bootstrap draws from NumPy's global generator;
it is seeded with ``stats.BOOTSTRAP_SEED`` for each estimate (and the caller's state restored), so the
same files give the same numbers. report/stats.py's IQM and probability of improvement give the same
point estimates (tests/test_precipice.py); their CIs come from other resamples and agree within the
bootstrap's own Monte Carlo error.

The bound report
----------------
How far the policies are from the most any policy could deliver, from committed files alone::

    python -m uam_torchrl.oracle ...          # oracle.json: each evaluation episode's upper bound
    python -m uam_torchrl.report.bound docs/paper/marl_eval.json oracle.json --task dallas_pomdp \\
        --out docs/paper/bound
    python -m uam_torchrl.report <multirun dirs> --bound oracle.json   # the same, in the full report

oracle.json must describe the evaluation the runs played (the same eval.seed and number of
episodes); the command refuses one that does not, naming both. marl_eval.json does not record the
evaluation seed: ``--eval-seed`` says it (default: the config's, 2023). bound.md holds a table per
algorithm: seeds, services per episode, the share of the bound (IQM [95 % CI] and mean ± 95 % CI
over seeds of each run's mean share), the headroom left (passengers per episode below the bound) and
the clairvoyant plan's share (``plan_services``: what a plan knowing every arrival delivers). An
episode whose bound is 0 has no share: it is left out of the shares, and bound.md says so. Its
figures (``figures/bound_*.png``; PDF too unless compact):

- ``bound_interval_estimates``: median, IQM, mean and optimality gap of the per-run shares, each
  algorithm's point estimate (black tick) and 95 % CI (bar). Higher is better except for the
  optimality gap (1 − mean share: the share of the bound left undelivered).
- ``bound_probability_of_improvement``: for each pair (X, Y), P(a run of X has a higher share than a
  run of Y), ties counting half, with its 95 % CI; the pairs are each algorithm against the reference
  rule (the best rule that reads no more than an actor observes, else the greedy dispatcher).
  A CI wholly above 0.5 says X is better.
- ``bound_performance_profiles``: the fraction of evaluation episodes (all runs pooled) in which the
  algorithm delivered more than τ of the bound, for τ from 0 to 1, with 95 % CI bands. A curve
  wholly above another's is better at every level of demand met.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uam_torchrl.report.figures import Figure
from uam_torchrl.report.stats import BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, Interval

METRIC_NAMES = ("Median", "IQM", "Mean", "Optimality gap")
TAUS = np.linspace(0.0, 1.0, 101)
PAIR_SEPARATOR = "\x1f"  # joins a pair's two names for rliable's plot (no label holds it)
XLABEL = "share of the episode's upper bound"
ROW_HEIGHT_IN = 0.45  # the interval-estimate plot's height per algorithm


def _rliable():
    """rliable's modules, imported when first needed (arch, scipy and seaborn are slow to import)."""
    import sys

    from absl import logging as absl_logging
    from rliable import library, metrics, plot_utils

    # absl (rliable's dependency) binds its log handler to sys.stderr as it is at its first import:
    # under a capture (pytest's, a notebook's) a stream closed later, which logging.config.dictConfig
    # (Hydra's, at every run) then flushes, failing "I/O operation on closed file". The process's own.
    absl_logging.get_absl_handler().python_handler.stream = sys.__stderr__
    return library, metrics, plot_utils


@contextmanager
def seeded(offset: int = 0):
    """NumPy's global generator, which rliable's bootstrap draws from, seeded with BOOTSTRAP_SEED
    (+ ``offset``) inside the block; the caller's state is restored after it."""
    state = np.random.get_state()
    np.random.seed(BOOTSTRAP_SEED + offset)
    try:
        yield
    finally:
        np.random.set_state(state)


def per_run(episode_scores: np.ndarray) -> np.ndarray:
    """(runs × episodes) -> (runs × 1): each run's mean score over its episodes."""
    episode_scores = np.asarray(episode_scores, dtype=float)
    return episode_scores.mean(axis=1, keepdims=True)


def aggregates(scores: np.ndarray) -> np.ndarray:
    """[median, IQM, mean, optimality gap] of a (runs × tasks) matrix (the median over all scores)."""
    _, metrics, _ = _rliable()
    return np.array(
        [
            float(np.median(scores)),
            float(metrics.aggregate_iqm(scores)),
            float(metrics.aggregate_mean(scores)),
            float(metrics.aggregate_optimality_gap(scores, 1.0)),
        ]
    )


def interval_estimates(
    scores: dict[str, np.ndarray], reps: int = BOOTSTRAP_RESAMPLES
) -> dict[str, dict[str, Interval]]:
    """For each algorithm's (runs × tasks) scores: {metric name: Interval} for METRIC_NAMES, with
    rliable's stratified-bootstrap percentile 95 % CI (n = runs)."""
    library, _, _ = _rliable()
    out = {}
    for name, matrix in scores.items():
        matrix = _matrix(name, matrix)
        with seeded():
            points, cis = library.get_interval_estimates({name: matrix}, aggregates, reps=reps)
        out[name] = {
            metric: Interval(float(points[name][k]), float(cis[name][0, k]), float(cis[name][1, k]), matrix.shape[0])
            for k, metric in enumerate(METRIC_NAMES)
        }
    return out


def improvement(
    scores: dict[str, np.ndarray], pairs: list[tuple[str, str]], reps: int = BOOTSTRAP_RESAMPLES
) -> dict[tuple[str, str], Interval]:
    """P(X > Y) for each pair (X, Y) of algorithms in ``scores`` (runs × tasks), rliable's
    probability of improvement (Mann-Whitney U / (n·m), ties counting half, averaged over tasks) with
    a CI from resampling each algorithm's runs on its own (n = the fewer runs of the two)."""
    library, metrics, _ = _rliable()
    out = {}
    for first, second in pairs:
        x, y = _matrix(first, scores[first]), _matrix(second, scores[second])
        key = f"{first}{PAIR_SEPARATOR}{second}"
        with seeded(1):
            points, cis = library.get_interval_estimates({key: [x, y]}, metrics.probability_of_improvement, reps=reps)
        low, high = np.ravel(cis[key])[:2]
        out[(first, second)] = Interval(float(points[key]), float(low), float(high), min(x.shape[0], y.shape[0]))
    return out


@dataclass(frozen=True)
class Profile:
    """A performance profile: the fraction of scores above each τ, with its 95 % CI band."""

    taus: np.ndarray
    fraction: np.ndarray
    low: np.ndarray
    high: np.ndarray


def _score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """rliable's score distribution (``library.score_distributions``), vectorised: the fraction of all
    (run, task) scores above each τ."""
    return (np.asarray(scores)[..., None] > np.asarray(taus)).reshape(-1, len(taus)).mean(0)


def performance_profiles(
    episode_scores: dict[str, np.ndarray], taus: np.ndarray = TAUS, reps: int = BOOTSTRAP_RESAMPLES
) -> dict[str, Profile]:
    """Score distributions of each algorithm's (runs × episodes) scores over ``taus``, with rliable's
    stratified-bootstrap 95 % CI (runs resampled within each episode)."""
    library, _, _ = _rliable()
    out = {}
    for name, matrix in episode_scores.items():
        matrix = _matrix(name, matrix)
        with seeded(2):
            profiles, cis = library.create_performance_profile(
                {name: matrix}, taus, custom_profile_func=_score_distribution, reps=reps
            )
        out[name] = Profile(np.asarray(taus), np.asarray(profiles[name]), *np.asarray(cis[name]))
    return out


def _matrix(name: str, values) -> np.ndarray:
    matrix = np.asarray(values, dtype=float)
    if matrix.ndim == 1:
        matrix = matrix[:, None]
    if matrix.ndim != 2 or matrix.shape[0] == 0 or matrix.shape[1] == 0:
        raise ValueError(f"{name}: scores of shape {matrix.shape}; expected (runs, tasks) with at least one of each")
    if not np.isfinite(matrix).all():
        raise ValueError(f"{name}: scores hold NaN or infinity; leave such runs or episodes out first")
    return matrix


# ---------------------------------------------------------------- figures


def _colors(names: list[str]) -> dict[str, tuple]:
    import seaborn as sns

    palette = sns.color_palette("colorblind")  # 10 colours, repeated past 10 (_linestyles tells those apart)
    return {name: palette[k % len(palette)] for k, name in enumerate(names)}


def _linestyles(names: list[str]) -> dict[str, str]:
    """Solid for the first ten names, then dashed, dotted, dash-dotted: with _colors, no two curves alike."""
    styles = ("solid", "dashed", "dotted", "dashdot")
    return {name: styles[(k // 10) % len(styles)] for k, name in enumerate(names)}


def _save(fig, out_dir: Path, key: str, title: str, caption: str, pdf: bool) -> Figure:
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    png, pdf_path = out_dir / f"{key}.png", (out_dir / f"{key}.pdf" if pdf else None)
    fig.savefig(png, bbox_inches="tight")
    if pdf_path is not None:
        fig.savefig(pdf_path, bbox_inches="tight", metadata={"CreationDate": None})  # same runs, same bytes
    plt.close(fig)
    return Figure(key, title, caption, png, pdf_path)


def interval_figure(
    estimates: dict[str, dict[str, Interval]], out_dir: Path, *, key: str = "bound_interval_estimates", pdf: bool = True
) -> Figure:
    """rliable's interval-estimate plot: each algorithm's median, IQM, mean and optimality gap."""
    import matplotlib.pyplot as plt

    _, _, plot_utils = _rliable()
    names = list(estimates)[::-1]  # rliable draws the first at the bottom: the table's first on top
    points = {n: np.array([estimates[n][m].estimate for m in METRIC_NAMES]) for n in names}
    cis = {
        n: np.array([[estimates[n][m].low for m in METRIC_NAMES], [estimates[n][m].high for m in METRIC_NAMES]])
        for n in names
    }
    with plt.rc_context({"figure.constrained_layout.use": False}):
        fig, _ = plot_utils.plot_interval_estimates(
            points,
            cis,
            metric_names=list(METRIC_NAMES),
            algorithms=names,
            colors=_colors(list(estimates)),
            xlabel=XLABEL + " (per run: mean over its episodes)",
            row_height=ROW_HEIGHT_IN,
            subfigure_width=3.6,
            # the label 0.6 in below the axes (clear of the tick labels), in figure coordinates
            xlabel_y_coordinate=-0.6 / (ROW_HEIGHT_IN * max(len(names), 1)),
        )
        runs = ", ".join(f"{n}: {next(iter(estimates[n].values())).n}" for n in estimates)
        return _save(
            fig,
            out_dir,
            key,
            "Share of the bound: median, IQM, mean and optimality gap over runs",
            "Each run's score is its mean share of the per-episode upper bound over the evaluation episodes; "
            "bars: 95 % stratified-bootstrap CIs over runs (rliable, 2 000 resamples), ticks: point estimates. "
            f"Optimality gap: 1 − mean share (lower is better). Runs: {runs}.",
            pdf,
        )


def improvement_figure(
    probabilities: dict[tuple[str, str], Interval],
    out_dir: Path,
    *,
    colors: dict[str, tuple] | None = None,
    key: str = "bound_probability_of_improvement",
    pdf: bool = True,
) -> Figure:
    """rliable's probability-of-improvement plot, one bar per pair (X, Y)."""
    import matplotlib.pyplot as plt

    _, _, plot_utils = _rliable()
    pairs = list(probabilities)[::-1]  # rliable draws the first at the bottom: the first pair on top
    colors = colors or _colors(list(dict.fromkeys(x for x, _ in pairs[::-1])))
    with plt.rc_context({"figure.constrained_layout.use": False}):
        fig, ax = plt.subplots(figsize=(4.5, 0.5 * len(pairs) + 1.2))
        if pairs:
            plot_utils.plot_probability_of_improvement(
                {f"{x}{PAIR_SEPARATOR}{y}": probabilities[(x, y)].estimate for x, y in pairs},
                {f"{x}{PAIR_SEPARATOR}{y}": [probabilities[(x, y)].low, probabilities[(x, y)].high] for x, y in pairs},
                pair_separator=PAIR_SEPARATOR,
                ax=ax,
                colors=[colors.get(x, (0.5, 0.5, 0.5)) for x, _ in pairs],
                xticks=[0.0, 0.25, 0.5, 0.75, 1.0],
                xlabel="P(X > Y), share of the bound",
                ticklabelsize="medium",
                labelsize="medium",
            )
            ax.axvline(0.5, color="grey", ls=":", lw=1)
        else:
            ax.axis("off")
            ax.text(0.5, 0.5, "no pair to compare", ha="center", va="center")
        return _save(
            fig,
            out_dir,
            key,
            "Share of the bound: probability of improvement",
            "For each pair (X left, Y right): the probability that a run of X has a higher mean share of the "
            "bound than a run of Y (ties count half; rliable: Mann-Whitney U / (n·m)), with its 95 % CI from "
            "resampling each algorithm's runs on its own. A CI wholly above 0.5 (dotted) says X is better.",
            pdf,
        )


def profile_figure(
    profiles: dict[str, Profile],
    out_dir: Path,
    *,
    episodes: dict[str, tuple[int, int]] | None = None,
    key: str = "bound_performance_profiles",
    pdf: bool = True,
) -> Figure:
    """rliable's performance-profile plot over τ in [0, 1] of the per-episode shares."""
    import matplotlib.pyplot as plt

    _, _, plot_utils = _rliable()
    names = list(profiles)
    taus = profiles[names[0]].taus if names else TAUS
    with plt.rc_context({"figure.constrained_layout.use": False}):
        fig, ax = plt.subplots(figsize=(7, 4.2))
        plot_utils.plot_performance_profiles(
            {n: profiles[n].fraction for n in names},
            taus,
            performance_profile_cis={n: (profiles[n].low, profiles[n].high) for n in names},
            ax=ax,
            colors=_colors(names),
            linestyles=_linestyles(names),
            xticks=[0.0, 0.25, 0.5, 0.75, 1.0],
            xlabel=r"share of the episode's upper bound ($\tau$)",
            ylabel=r"fraction of episodes with share $> \tau$",
            labelsize="medium",
            ticklabelsize="medium",
        )
        if names:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
        shape = (
            "; ".join(f"{n}: {runs} runs × {count} episodes" for n, (runs, count) in episodes.items())
            if episodes
            else ""
        )
        return _save(
            fig,
            out_dir,
            key,
            "Share of the bound: performance profiles",
            "The fraction of evaluation episodes (every run's, pooled) in which the algorithm delivered more "
            "than τ of that episode's upper bound, with 95 % stratified-bootstrap CI bands (runs resampled "
            "within each episode; rliable's score distributions). A curve above another's is better at every "
            f"level. {shape}".rstrip(),
            pdf,
        )


def draw(
    episode_scores: dict[str, np.ndarray],
    pairs: list[tuple[str, str]],
    out_dir: Path,
    *,
    pdf: bool = True,
) -> tuple[list[Figure], dict[str, dict[str, Interval]], dict[tuple[str, str], Interval]]:
    """The three figures from each algorithm's (runs × episodes) scores, and the estimates they show:
    (figures, interval estimates of the per-run scores, probabilities of improvement of ``pairs``)."""
    run_scores = {name: per_run(matrix) for name, matrix in episode_scores.items()}
    estimates = interval_estimates(run_scores)
    probabilities = improvement(run_scores, pairs)
    profiles = performance_profiles(episode_scores)
    colors = _colors(list(episode_scores))
    figures = [
        interval_figure(estimates, out_dir, pdf=pdf),
        improvement_figure(probabilities, out_dir, colors=colors, pdf=pdf),
        profile_figure(profiles, out_dir, episodes={n: np.shape(m) for n, m in episode_scores.items()}, pdf=pdf),
    ]
    return figures, estimates, probabilities
