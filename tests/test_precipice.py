"""rliable's statistics (report/precipice.py) against the claims' own (report/stats.py), and the share
of the perfect-information bound (report/bound.py): hand-computed shares from a fixture marl_eval.json
and oracle.json, the refusal of an oracle.json for other episodes, the bound command's files, and the
full report's --bound on run directories written here by hand (no training).

What the agreement tests found: the IQM point estimates are the same statistic (rliable's
``aggregate_iqm`` is scipy's ``trim_mean(·, 0.25)``, which drops int(0.25·n) values at each end, as
TorchRL's ``bootstrap_estimate`` does: the cuts agree at every n, there is no size where they differ)
and agree to rounding (1e-12 when TorchRL computes in float64; 1e-6 in its default float32). The
probabilities of improvement are equal exactly (Mann-Whitney U / (n·m) counts ties half, as
``_pairwise_win_rate`` does; both are exact multiples of 1/(2nm)). The CIs come from different
resamples (torch's and NumPy's generators), so they agree within the Monte Carlo error of a
2 000-resample percentile endpoint, which the tests measure rather than assume.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
import torch
import yaml

from uam_torchrl.report import build_report, precipice
from uam_torchrl.report.bound import (
    BOUND_MD,
    BoundError,
    bound_report,
    entries_from_marl_eval,
    read_oracle,
)
from uam_torchrl.report.bound import main as bound_main
from uam_torchrl.report.stats import (
    BOOTSTRAP_RESAMPLES,
    Estimate,
    iqm_interval,
    probability_of_improvement,
)

# rliable as the report imports it (its absl logging bound to the process's own stderr).
rly, metrics, _ = precipice._rliable()
RNG = np.random.default_rng(7)
X = RNG.normal(0.4, 0.1, 10)  # ten seeds' scores, no ties
Y = RNG.normal(0.35, 0.1, 8)


# ---------------------------------------------------------------- (a) agreement with rliable


def test_the_iqm_cut_is_the_same_at_every_size():
    """scipy's trim_mean (rliable's IQM) cuts int(0.25·n) at each end; TorchRL's IQM cuts int(0.25·n):
    the same count at every n (0.25·n is exact in binary), e.g. 2 of 10, 1 of 7, 0 of 3."""
    for n in range(1, 400):
        values = np.arange(n, dtype=float) ** 1.5  # distinct and skewed: a wrong cut changes the mean
        cut = n // 4
        assert int(0.25 * n) == cut
        assert scipy.stats.trim_mean(values, 0.25) == pytest.approx(values[cut : n - cut].mean(), rel=1e-14), n


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 10, 11, 13, 20, 33])
def test_the_iqm_point_estimate_is_rliables(n):
    values = np.random.default_rng(n).lognormal(size=n)
    ours = iqm_interval(values).estimate  # TorchRL computes in torch's default dtype, float32
    assert ours == pytest.approx(metrics.aggregate_iqm(values[:, None]), rel=1e-6)
    previous = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        assert iqm_interval(values).estimate == pytest.approx(metrics.aggregate_iqm(values[:, None]), rel=1e-12)
    finally:
        torch.set_default_dtype(previous)
    estimate = precipice.interval_estimates({"x": values[:, None]}, reps=50)["x"]["IQM"]
    assert estimate.estimate == metrics.aggregate_iqm(values[:, None]) and estimate.n == n


@pytest.mark.parametrize(
    "x, y",
    [
        (X, Y),
        (np.array([1.0, 2.0, 2.0, 3.0]), np.array([2.0, 2.0, 1.0])),  # ties count half in both
        (np.array([5.0, 5.0, 5.0]), np.array([5.0, 5.0, 5.0])),  # identical: rliable's shortcut 0.5
        (np.array([1.0, 2.0]), np.array([3.0, 4.0, 5.0])),
    ],
)
def test_the_probability_of_improvement_is_rliables_exactly(x, y):
    ours = probability_of_improvement(x, y).estimate
    assert ours == metrics.probability_of_improvement(x[:, None], y[:, None])
    assert ours == precipice.improvement({"x": x, "y": y}, [("x", "y")], reps=50)[("x", "y")].estimate


def _endpoint_spread(statistic, samples: list[np.ndarray], seeds: int = 50) -> np.ndarray:
    """The standard deviation, over ``seeds`` generators, of the 2.5 % and 97.5 % percentile
    endpoints of a BOOTSTRAP_RESAMPLES-resample bootstrap of ``statistic`` (each sample resampled on
    its own): the Monte Carlo error any one such CI has, whatever generator drew it."""
    ends = []
    for seed in range(seeds):
        rng = np.random.default_rng(1000 + seed)
        draws = [s[rng.integers(s.size, size=(BOOTSTRAP_RESAMPLES, s.size))] for s in samples]
        ends.append(np.quantile(statistic(*draws), [0.025, 0.975]))
    return np.std(ends, axis=0, ddof=1)


def _iqm_rows(rows: np.ndarray) -> np.ndarray:
    ordered = np.sort(rows, -1)
    cut = ordered.shape[-1] // 4
    return ordered[..., cut : ordered.shape[-1] - cut].mean(-1)


def _win_rate_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    diff = x[:, :, None] - y[:, None, :]
    return ((diff > 0) + 0.5 * (diff == 0)).mean((1, 2))


def test_the_cis_agree_within_the_bootstraps_own_error():
    """Both are percentile bootstraps of the same statistic over the same samples, with 2 000 resamples
    from different generators (TorchRL: torch's; rliable: NumPy's global one). Each endpoint is a
    Monte Carlo estimate with standard deviation σ (measured here over 50 generators); two
    independent ones differ by N(0, 2σ²), so 4·√2·σ is a 4-sigma tolerance (a false alarm about once
    in 16 000), and an endpoint off by a real difference in method (another quantile rule, BCa, a
    cut of a different size) would sit many σ away."""
    ours = iqm_interval(X)
    with precipice.seeded():
        _, cis = rly.get_interval_estimates(
            {"x": X[:, None]}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=BOOTSTRAP_RESAMPLES
        )
    sigma = _endpoint_spread(_iqm_rows, [X])
    assert abs(ours.low - cis["x"][0, 0]) <= 4 * math.sqrt(2) * sigma[0]
    assert abs(ours.high - cis["x"][1, 0]) <= 4 * math.sqrt(2) * sigma[1]

    ours = probability_of_improvement(X, Y)
    theirs = precipice.improvement({"x": X, "y": Y}, [("x", "y")])[("x", "y")]
    sigma = _endpoint_spread(_win_rate_rows, [X, Y])
    assert abs(ours.low - theirs.low) <= 4 * math.sqrt(2) * sigma[0]
    assert abs(ours.high - theirs.high) <= 4 * math.sqrt(2) * sigma[1]


def test_the_interval_estimates_are_reproducible_and_leave_numpys_generator_alone():
    scores = {"x": X[:, None], "y": Y[:, None]}
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first = precipice.interval_estimates(scores)
    assert np.array_equal(np.random.get_state()[1], before)  # the caller's stream is restored
    assert first == precipice.interval_estimates(scores)
    x = first["x"]
    assert x["Mean"].estimate == pytest.approx(Estimate.of(X).mean, rel=1e-12)
    assert x["Median"].estimate == pytest.approx(np.median(X), rel=1e-12)
    assert x["Optimality gap"].estimate == pytest.approx(1 - np.minimum(X, 1).mean(), rel=1e-12)
    for interval in x.values():
        assert interval.low <= interval.estimate <= interval.high and interval.n == 10


def test_the_performance_profile_counts_the_episodes_above_each_threshold():
    episodes = np.array([[0.1, 0.5, 0.9, 0.3], [0.2, 0.6, 1.0, 0.0]])  # 2 runs × 4 episodes
    taus = np.array([0.0, 0.25, 0.55, 0.95])
    profile = precipice.performance_profiles({"a": episodes}, taus=taus, reps=200)["a"]
    assert profile.fraction.tolist() == [7 / 8, 5 / 8, 3 / 8, 1 / 8]
    assert profile.fraction.tolist() == rly.score_distributions(episodes, taus).tolist()  # rliable's own
    assert (profile.low <= profile.fraction).all() and (profile.fraction <= profile.high).all()


# ---------------------------------------------------------------- (b) bound.py on fixtures

BOUNDS = [10.0, 20.0, 0.0, 5.0]  # episode 2: nothing could be delivered
PLAN = [9, 16, 0, 5]
SERVICES = {  # algorithm -> seed -> per-episode services
    "greedy_local": {0: [5, 10, 0, 5], 1: [5, 10, 0, 5], 2: [5, 10, 0, 5]},
    "commnet_ctde": {0: [2, 4, 0, 1], 1: [4, 8, 0, 2], 2: [0, 0, 0, 0]},
}
# hand-computed: each seed's shares over episodes 0, 1, 3 (episode 2 has no share), their mean
SHARES = {
    "greedy_local": [(0.5 + 0.5 + 1.0) / 3] * 3,
    "commnet_ctde": [(0.2 + 0.2 + 0.2) / 3, (0.4 + 0.4 + 0.4) / 3, 0.0],
}


def write_oracle(path: Path, *, seed: int = 2023, episodes: list[dict] | None = None, count: int | None = None) -> Path:
    episodes = episodes or [
        {"episode": k, "arrivals": 12 + k, "upper_bound": b, "plan_services": p, "served": 0}
        for k, (b, p) in enumerate(zip(BOUNDS, PLAN))
    ]
    data = {
        "env": {"map_file": "dallas"},
        "eval": {"seed": seed, "episodes": len(episodes) if count is None else count, "num_envs": 4},
        "episodes": episodes,
        "summary": {},
    }
    path.write_text(json.dumps(data))
    return path


def write_marl_eval(path: Path) -> Path:
    data = {
        "uam_torchrl": {
            "dallas_pomdp": {
                algorithm: {
                    f"seed_{seed}": {"step_0": {"step_count": 0}, "absolute_metrics": {"services": values}}
                    for seed, values in seeds.items()
                }
                for algorithm, seeds in SERVICES.items()
            }
        }
    }
    path.write_text(json.dumps(data))
    return path


def test_the_shares_are_the_hand_computed_ones(tmp_path):
    oracle = read_oracle(write_oracle(tmp_path / "oracle.json"))
    assert oracle.skipped == [2] and oracle.plan_services.tolist() == PLAN
    data = json.loads(write_marl_eval(tmp_path / "marl_eval.json").read_text())
    entries, task = entries_from_marl_eval(data, oracle, eval_seed=2023)
    report = bound_report(entries, oracle, "fixture", task=task)
    assert task == "dallas_pomdp" and [r.entry.label for r in report.rows] == ["commnet_ctde", "greedy_local"]
    for row in report.rows:
        assert row.run_shares == pytest.approx(SHARES[row.entry.label], abs=1e-12)
        assert row.entry.seeds == [0, 1, 2]
        assert row.mean.mean == pytest.approx(np.mean(SHARES[row.entry.label]), abs=1e-12)
        assert row.iqm.estimate == pytest.approx(np.mean(SHARES[row.entry.label]), rel=1e-6)  # 3 seeds: nothing cut
    ctde = report.row("commnet_ctde", "pomdp")
    assert ctde.services.mean == pytest.approx(np.mean([7 / 4, 14 / 4, 0.0]))
    assert ctde.headroom.mean == pytest.approx(35 / 4 - np.mean([7 / 4, 14 / 4, 0.0]))
    assert report.interval("greedy_local", "pomdp").format(3) == "0.667 [0.667, 0.667]"
    assert report.interval("dnn", "pomdp") is None and report.format_share("dnn", "pomdp") == "–"
    table = report.table().markdown()
    plan_share = (0.9 + 0.8 + 1.0) / 3
    assert f"| Clairvoyant plan (oracle.json) | – | 7.50 | – | {plan_share:.3f} (one plan) | 1.25 |" in table
    assert "| Greedy dispatcher, an actor's information | 3 | 5.00 ± 0.00 | 0.667 [0.667, 0.667] |" in table
    assert any("upper bound of 0" in note and "episode 2." in note for note in report.notes)
    # the reference of the probability of improvement: the like-for-like rule
    assert report.pairs() == [("CommNet + CTDE (proposed)", "Greedy dispatcher, an actor's information")]


def test_a_run_above_the_bound_is_named(tmp_path):
    oracle = read_oracle(write_oracle(tmp_path / "oracle.json"))
    data = json.loads(write_marl_eval(tmp_path / "marl_eval.json").read_text())
    data["uam_torchrl"]["dallas_pomdp"]["commnet_ctde"]["seed_0"]["absolute_metrics"]["services"] = [12, 4, 1, 1]
    report = bound_report(entries_from_marl_eval(data, oracle, eval_seed=2023)[0], oracle, "fixture")
    assert any("commnet_ctde (POMDP) delivers more than the bound in 2 " in note for note in report.notes)


def test_an_oracle_for_other_episodes_is_refused_naming_both(tmp_path):
    data = json.loads(write_marl_eval(tmp_path / "marl_eval.json").read_text())
    other_seed = read_oracle(write_oracle(tmp_path / "seed.json", seed=7))
    with pytest.raises(BoundError, match=r"seed\.json is for eval\.seed=7 with 4 episodes, but .* eval\.seed=2023 "):
        entries_from_marl_eval(data, other_seed, eval_seed=2023)
    longer = [{"episode": k, "upper_bound": 10.0, "plan_services": 5} for k in range(5)]
    other_count = read_oracle(write_oracle(tmp_path / "five.json", episodes=longer))
    with pytest.raises(BoundError, match=r"five\.json is for eval\.seed=2023 with 5 episodes, but .* with 4 episodes"):
        entries_from_marl_eval(data, other_count, eval_seed=2023)


@pytest.mark.parametrize(
    "episodes, count, message",
    [
        ([{"episode": 1, "upper_bound": 1.0}, {"episode": 0, "upper_bound": 1.0}], None, "entry 0 is episode 1"),
        ([{"episode": 0, "upper_bound": 1.0}], 2, "lists 1 episodes but its eval.episodes is 2"),
        ([{"episode": 0, "upper_bound": float("nan")}], None, "upper_bound = nan"),
        ([{"episode": 0, "upper_bound": -1}], None, "upper_bound = -1"),
        ([{"episode": 0}], None, "episode 0 has no upper_bound"),
        (
            [{"episode": 0, "upper_bound": 1.0, "plan_services": 1}, {"episode": 1, "upper_bound": 1.0}],
            None,
            "have no plan_services but others do",
        ),
    ],
)
def test_a_malformed_oracle_is_refused(tmp_path, episodes, count, message):
    path = write_oracle(tmp_path / "oracle.json", episodes=episodes, count=count)
    with pytest.raises(BoundError, match=str(path) + ".*" + message.replace("(", r"\(").replace(".", r"\.")):
        read_oracle(path)


# ---------------------------------------------------------------- (c) the bound command


def test_the_bound_command_writes_bound_md_and_its_figures(tmp_path, capsys):
    marl, oracle = write_marl_eval(tmp_path / "marl_eval.json"), write_oracle(tmp_path / "oracle.json")
    out = tmp_path / "out"
    assert bound_main([str(marl), str(oracle), "--out", str(out), "--pdf"]) == 0
    text = (out / BOUND_MD).read_text()
    assert text.startswith("# Share of the perfect-information bound\n")
    assert f"Generated by `python -m uam_torchrl.report.bound {marl} {oracle} --out {out} --pdf` from 6 runs" in text
    assert "| CommNet + CTDE (proposed) | 3 |" in text and "taken to have played eval.seed=2023" in text
    for key in ("bound_interval_estimates", "bound_probability_of_improvement", "bound_performance_profiles"):
        png, pdf = out / "figures" / f"{key}.png", out / "figures" / f"{key}.pdf"
        assert f"](figures/{key}.png)" in text and f"([PDF](figures/{key}.pdf))" in text
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5_000
        assert pdf.read_bytes()[:5] == b"%PDF-"
    assert "3 figures" in capsys.readouterr().out
    # again without --pdf: the same numbers, and no PDF left behind
    assert bound_main([str(marl), str(oracle), "--out", str(out), "--task", "dallas_pomdp"]) == 0
    assert not list((out / "figures").glob("*.pdf"))
    table = "## Share of the perfect-information bound (dallas_pomdp)"
    assert text.split(table)[1].split("\n## ")[0] == (out / BOUND_MD).read_text().split(table)[1].split("\n## ")[0]
    # a mismatched oracle.json: exit status 2 and the message naming both evaluations
    assert bound_main([str(marl), str(oracle), "--out", str(out), "--eval-seed", "11"]) == 2
    assert "is for eval.seed=2023 with 4 episodes" in capsys.readouterr().err


# ---------------------------------------------------------------- (d) the full report with --bound

AGENTS = 2


def write_run(root: Path, algo: str, trainer: str, seed: int, services: list[int], eval_seed: int = 2023) -> Path:
    """A finished run directory as run.py leaves it, by hand: config.yaml, eval_episodes.csv, metrics.json."""
    run = root / f"{algo}_pomdp_seed{seed}"
    run.mkdir(parents=True)
    config = {
        "seed": seed,
        "algo": {"name": algo},
        "trainer": {"name": trainer},
        "env": {"map_file": "dallas", "obs_mode": "pomdp"},
        "eval": {"episodes": len(services), "seed": eval_seed, "num_envs": len(services)},
    }
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    with (run / "eval_episodes.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["episode", "agent", "services", "reward", "share_of_demand_served"])
        for episode, total in enumerate(services):
            for agent in range(AGENTS):  # the episode's services split over the agents
                share = total // AGENTS + (total % AGENTS if agent == 0 else 0)
                writer.writerow([episode, agent, share, float(total), total / 20])
    per_agent = {"services": [1.0] * AGENTS, "landings_incl_start": [2.0] * AGENTS}
    per_agent["vertiport_types_incl_start"] = [2.0] * AGENTS
    metrics = {
        "algo": algo,
        "obs": "pomdp",
        "seed": seed,
        "episodes": len(services),
        "services_per_episode": float(np.mean(services)),
        "reward_per_episode": float(np.mean(services)),
        "aircraft_lost_per_episode": 0.0,
        "landings_per_agent": 1.0,
        "vertiport_types_per_agent": 1.0,
        "landings_per_agent_incl_start": 2.0,
        "vertiport_types_per_agent_incl_start": 2.0,
        "per_agent": per_agent,
        "per_agent_variance": {key: 0.0 for key in per_agent},
    }
    (run / "metrics.json").write_text(json.dumps(metrics))
    return run


@pytest.fixture
def sweep(tmp_path) -> Path:
    root = tmp_path / "sweep"
    for algorithm, seeds in SERVICES.items():
        for seed, values in seeds.items():
            write_run(root, algorithm, "none" if algorithm == "greedy_local" else "td_ac", seed, values)
    return root


def test_the_full_report_with_bound_shows_the_share_beside_tables_and_claims(sweep, tmp_path):
    oracle = write_oracle(tmp_path / "oracle.json")
    report = build_report(sweep, tmp_path / "r", compact=True, bound=oracle)
    text = report.results_md.read_text()
    assert f"--bound {oracle} --compact`" in text.splitlines()[2]
    table3 = text.split("### Table ③")[1].split("### Table ④")[0]
    assert "share of bound, IQM [95 % CI]" in table3.splitlines()[2]
    ctde = np.mean(SHARES["commnet_ctde"])  # 3 seeds: the IQM is the mean
    assert f"| {ctde:.3f} [" in table3
    table6 = text.split("### Table ⑥")[1].split("\n### ")[0]
    assert "| Greedy dispatcher, an actor's information | POMDP |" in table6 and "| 0.667 [0.667, 0.667] |" in table6
    beats = next(c for c in report.claims if c.claim.startswith("The best learned policy serves more than"))
    ctde_share = report.bound.format_share("commnet_ctde", "pomdp")
    assert beats.evidence.endswith(
        f"share of the perfect-information bound, IQM [95 % CI]: commnet_ctde POMDP {ctde_share}, "
        "greedy_local POMDP 0.667 [0.667, 0.667]"
    )
    section = text.split("\n## The perfect-information bound\n")[1]
    for figure in report.bound_figures:
        assert f"(figures/{figure.png.name})" in section and figure.png.is_file() and figure.pdf is None
    page = report.index_html.read_text()
    claims_part = page.split("<h2 id='claims'>")[1].split("<h2 id='tables'>")[0]
    assert "Share of the perfect-information bound" in claims_part
    assert all(f"id='{figure.key}'" in claims_part for figure in report.bound_figures)
    assert "http://" not in page and "https://" not in page

    # without --bound: no column, no section, no bound figure, the claims' evidence as before
    plain = build_report(sweep, tmp_path / "r", compact=True)
    plain_text = plain.results_md.read_text()
    assert "share of bound" not in plain_text and "perfect-information" not in plain_text
    assert not list((tmp_path / "r" / "figures").glob("bound_*"))
    assert [c.evidence for c in plain.claims] == [
        c.evidence.split("; share of the perfect-information bound")[0] for c in report.claims
    ]


def test_the_full_report_refuses_an_oracle_for_other_episodes(sweep, tmp_path):
    oracle = write_oracle(tmp_path / "oracle.json", seed=99)
    with pytest.raises(BoundError, match=r"oracle\.json is for eval\.seed=99 with 4 episodes, but .* eval\.seed=2023"):
        build_report(sweep, tmp_path / "r", compact=True, bound=oracle)
    assert not (tmp_path / "r").exists()  # refused before anything is written
