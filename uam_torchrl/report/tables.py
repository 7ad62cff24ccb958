"""The paper's result tables ①–④ with our measured values beside the paper's, an extra table of
safety and energy, and the headline claims checked one by one."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uam_torchrl.report import paper
from uam_torchrl.report.claims import RULE_SHARE_TARGET, Claim, learned_against_rule
from uam_torchrl.report.runs import Setting
from uam_torchrl.report.stats import Estimate, iqm_interval

FINAL_FRACTION = 0.1  # "reward convergence" = the mean episode reward over the last 10 % of training
# metrics.json per_agent_variance names of the quantities of the paper's Table ④, in the paper's
# counting (the start pad is one landing and one type: its DQN agents, never moving, show 1.000 and 1.000).
PAPER_FAIRNESS = {
    "services": "services",
    "landings": "landings_incl_start",
    "vertiport_types": "vertiport_types_incl_start",
}
START_PAD_NOTE = (
    "Landings and vertiport types count the pad each aircraft starts on as one landing and one type, "
    "as the paper does (its DQN agents, which never move, show 1.000 and 1.000)."
)


@dataclass
class Table:
    key: str
    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""

    def markdown(self) -> str:
        lines = [
            f"### {self.title}",
            "",
            "| " + " | ".join(self.header) + " |",
            "|" + "|".join("---" for _ in self.header) + "|",
        ]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines) + "\n"


def final_rewards(setting: Setting) -> np.ndarray:
    """Per seed: mean training episode reward over the last 10 % of iterations; algorithms that do
    not train contribute their evaluation reward (a trained run without a log contributes NaN)."""
    values = []
    for run in setting.runs:
        curve = run.train_log.get("episode_reward")
        if curve is not None and len(curve):
            tail = max(1, math.ceil(FINAL_FRACTION * len(curve)))
            values.append(float(np.nanmean(curve[-tail:])))
        elif not run.trains:
            values.append(float(run.metrics["reward_per_episode"]))
        else:
            values.append(math.nan)
    return np.asarray(values, dtype=float)


def final_reward(setting: Setting) -> Estimate:
    return Estimate.of(final_rewards(setting))


def ordered_labels(settings: dict[tuple[str, str], Setting], only: tuple[str, ...] | None = None) -> list[str]:
    labels = sorted({label for label, _ in settings})
    if only is not None:
        return [label for label in only if label in labels]
    known = [label for label in paper.PAPER_ORDER if label in labels]
    return known + [label for label in labels if label not in known]


def _paper(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _estimate(settings, label, obs, key) -> Estimate:
    setting = settings.get((label, obs))
    return Estimate.of(setting.values(key)) if setting else Estimate.of([])


def _seeds(settings, label, obs) -> str:
    setting = settings.get((label, obs))
    return str(len(setting.runs)) if setting else "0"


def reward_table(settings, key: str, number: str, group: tuple[str, ...], purpose: str) -> Table:
    rows = []
    for label in ordered_labels(settings, group):
        cells = [paper.display_name(label)]
        for obs in ("pomdp", "fomdp"):
            setting = settings.get((label, obs))
            cells += [final_reward(setting).format() if setting else "–", _paper(paper.REWARD.get(label, {}).get(obs))]
        cells.append(f"{_seeds(settings, label, 'pomdp')} / {_seeds(settings, label, 'fomdp')}")
        rows.append(cells)
    return Table(
        key,
        f"Table {number}: reward convergence in POMDP and FOMDP ({purpose})",
        ["Algorithm", "POMDP (ours)", "POMDP (paper)", "FOMDP (ours)", "FOMDP (paper)", "seeds"],
        rows,
        "Ours: each agent's episode reward averaged over the last 10 % of training iterations (algorithms "
        "that do not train: over the evaluation episodes), mean ± 95 % CI over seeds. The paper does not "
        "say how it normalises reward, so compare orderings, not magnitudes.",
    )


BOUND_HEADER = "share of bound, IQM [95 % CI]"
BOUND_NOTE = (
    " Share of bound: each seed's passengers delivered per evaluation episode over that episode's "
    "perfect-information upper bound (oracle.json), averaged over the episodes; IQM [bootstrap 95 % CI] "
    "over seeds (see the section on the bound)."
)


def _bound_cells(share_of_bound, label: str, obs: str) -> list[str]:
    """The share-of-bound cell of a row, or none without ``share_of_bound``."""
    if share_of_bound is None:
        return []
    share = share_of_bound(label, obs)
    return [share.format(3) if share is not None else "–"]


def service_table(settings, share_of_bound=None) -> Table:
    rows = []
    for label in ordered_labels(settings):
        if (label, "pomdp") not in settings:
            continue
        ref = paper.SERVICE.get(label, {})
        rows.append(
            [
                paper.display_name(label),
                _estimate(settings, label, "pomdp", "services_per_episode").format(),
                _paper(ref.get("services"), 2),
                _estimate(settings, label, "pomdp", "landings_per_agent_incl_start").format(3),
                _paper(ref.get("landings")),
                _estimate(settings, label, "pomdp", "vertiport_types_per_agent_incl_start").format(3),
                _paper(ref.get("vertiport_types")),
                *_bound_cells(share_of_bound, label, "pomdp"),
                _seeds(settings, label, "pomdp"),
            ]
        )
    return Table(
        "table3",
        "Table ③: transportation service quality in inference (POMDP)",
        [
            "Algorithm",
            "services / episode (ours)",
            "(paper)",
            "landings / agent, incl. start pad (ours)",
            "(paper)",
            "vertiport types / agent, incl. start pad (ours)",
            "(paper)",
            *([BOUND_HEADER] if share_of_bound is not None else []),
            "seeds",
        ],
        rows,
        "Each seed's value is the mean over its evaluation episodes (fixed evaluation seeds); mean ± 95 % "
        "CI over seeds. Services: passengers delivered by all agents in one episode. "
        + START_PAD_NOTE
        + " metrics.json keeps the counts after the start too (landings_per_agent, vertiport_types_per_agent)."
        + (BOUND_NOTE if share_of_bound is not None else ""),
    )


def variance_table(settings) -> Table:
    rows = []
    for label in ordered_labels(settings):
        setting = settings.get((label, "pomdp"))
        if setting is None:
            continue
        ref = paper.VARIANCE.get(label, {})
        cells = [paper.display_name(label)]
        for name, ours in PAPER_FAIRNESS.items():
            cells += [Estimate.of(setting.nested("per_agent_variance", ours)).format(3), _paper(ref.get(name))]
        cells.append(Estimate.of(setting.nested("jain_index", "services")).format(3))
        cells.append(str(len(setting.runs)))
        rows.append(cells)
    return Table(
        "table4",
        "Table ④: variance of service quality across agents (POMDP)",
        [
            "Algorithm",
            "services (ours)",
            "(paper)",
            "landings, incl. start pad (ours)",
            "(paper)",
            "types, incl. start pad (ours)",
            "(paper)",
            "Jain's index, services",
            "seeds",
        ],
        rows,
        "Variance across the 10 agents of each agent's mean over the evaluation episodes (lower = fairer); "
        "Jain's index (Σx)²/(n·Σx²) of the same per-agent services (1 = all equal; – when no one serves). "
        + START_PAD_NOTE
        + " That adds one to every agent's landings (their variance is unchanged) but not "
        "always to its types (landing back on the start pad adds none), so the variance of types changes.",
    )


def _setting_rows(settings, columns: tuple[tuple[str, int], ...]) -> list[list[str]]:
    """One row per (algorithm, observability) that ran: its name, obs, each metric of ``columns``
    (key, digits) as mean ± 95 % CI over seeds, and its seed count."""
    rows = []
    for label in ordered_labels(settings):
        for obs in ("pomdp", "fomdp"):
            if (label, obs) not in settings:
                continue
            cells = [_estimate(settings, label, obs, key).format(digits) for key, digits in columns]
            rows.append([paper.display_name(label), obs.upper(), *cells, _seeds(settings, label, obs)])
    return rows


def safety_table(settings) -> Table:
    rows = _setting_rows(
        settings,
        (
            ("share_of_demand_served", 3),
            ("passengers_served_per_episode", 2),
            ("reward_per_episode", 1),
            ("min_soc", 3),
            ("energy_used_kwh_per_agent", 1),
            ("aircraft_lost_per_episode", 2),
            ("collisions_per_episode", 2),
            ("separation_losses_per_episode", 2),
        ),
    )
    return Table(
        "table5",
        "Table ⑤ (beyond the paper): demand, energy and safety in inference",
        [
            "Algorithm",
            "obs",
            "share of demand served",
            "passengers served",
            "reward / agent",
            "min SoC",
            "energy used / agent (kWh)",
            "aircraft lost",
            "collisions",
            "separation losses",
            "seeds",
        ],
        rows,
        "Per episode, mean ± 95 % CI over seeds. Min SoC: the lowest agent's minimum state of "
        "charge in the episode. Reward here is the evaluation episode's (each agent's sum).",
    )


def iqm_table(settings, share_of_bound=None) -> Table:
    rows = []
    for label in ordered_labels(settings):
        for obs in ("pomdp", "fomdp"):
            setting = settings.get((label, obs))
            if setting is None:
                continue
            services = setting.values("services_per_episode")
            per_seed = ", ".join(f"{run.seed}: {value:.2f}" for run, value in zip(setting.runs, services))
            rows.append(
                [
                    paper.display_name(label),
                    obs.upper(),
                    iqm_interval(services).format(),
                    iqm_interval(final_rewards(setting)).format(),
                    *_bound_cells(share_of_bound, label, obs),
                    per_seed,
                    str(len(setting.runs)),
                ]
            )
    return Table(
        "table6",
        "Table ⑥ (the claims' statistics): interquartile means over seeds",
        [
            "Algorithm",
            "obs",
            "services / episode, IQM [95 % CI]",
            "final training reward, IQM [95 % CI]",
            *([BOUND_HEADER] if share_of_bound is not None else []),
            "services by seed",
            "seeds",
        ],
        rows,
        "The interquartile mean drops the lowest and highest quarter of the seeds (one of five; none of "
        "three) and averages the rest; the CI is a percentile bootstrap over seeds (TorchRL's "
        "bootstrap_estimate, 2 000 resamples, fixed generator)." + (BOUND_NOTE if share_of_bound is not None else ""),
    )


def claims_table(claims: list[Claim]) -> Table:
    return Table(
        "claims",
        "The paper's claims, each measured so that it can fail",
        ["Claim", "Verdict", "Evidence"],
        [[c.claim, f"**{c.verdict}**", c.evidence] for c in claims],
        "Values are interquartile means over seeds [bootstrap 95 % CI]. P is the probability of "
        "improvement: the chance that a seed of the first algorithm beats a seed of the second (ties "
        "count half), with a 95 % CI from resampling each algorithm's seeds on its own. A comparison "
        "holds when the whole CI of P lies above 1/2, does not hold when it lies at or below 1/2, and is "
        "inconclusive when it straddles 1/2 (the seeds cannot settle it).",
    )


def passenger_table(settings) -> Table:
    rows = _setting_rows(
        settings,
        (
            ("passengers_arrived_per_episode", 1),
            ("passengers_served_per_episode", 2),
            ("passengers_lost_per_episode", 2),
            ("share_boarded_within_patience", 3),
            ("wait_mean_min", 2),
            ("wait_p95_min", 2),
        ),
    )
    return Table(
        "table7",
        "Table ⑦ (beyond the paper): the passengers' side in inference",
        [
            "Algorithm",
            "obs",
            "passengers arrived",
            "served",
            "lost",
            "share boarded within patience",
            "wait, mean (min)",
            "wait, 95th percentile (min)",
            "seeds",
        ],
        rows,
        "Per episode, mean ± 95 % CI over seeds. Lost: turned away at a full queue, left after their "
        "patience, or aboard a lost aircraft. Waits are those of the passengers who boarded (from "
        "arrival to boarding; those still waiting at the end are not in them), each episode's mean and "
        "95th percentile averaged over the episodes; – for runs that predate the waiting-time counter.",
    )


def imitation_table(settings) -> Table | None:
    """Services after imitation alone and after RL, for the settings whose runs imitated a rule
    (``train.imitate``); None when none did."""
    rows = []
    for label in ordered_labels(settings):
        for obs in ("pomdp", "fomdp"):
            setting = settings.get((label, obs))
            imitated = [run.imitation for run in setting.runs] if setting else []
            if not any(imitated):
                continue
            alone = Estimate.of([m["services_per_episode"] if m else math.nan for m in imitated])
            rule = next(m["imitated"] for m in imitated if m)
            rows.append(
                [
                    paper.display_name(label),
                    obs.upper(),
                    rule,
                    alone.format(2),
                    _estimate(settings, label, obs, "services_per_episode").format(2),
                    _seeds(settings, label, obs),
                ]
            )
    if not rows:
        return None
    return Table(
        "table8",
        "Table ⑧ (beyond the paper): imitation of a rule, then RL",
        ["Algorithm", "obs", "imitated rule", "services after imitation alone", "after RL", "seeds"],
        rows,
        "Passengers served per evaluation episode, mean ± 95 % CI over seeds: the policy right after "
        "the imitation phase (train.imitate; its evaluation in <run>/imitation/), and the run's final "
        "policy after the RL updates, on the same evaluation episodes.",
    )


# Per episode, with the operations of env=operations (0 for every run without them).
OPERATIONS_COLUMNS = (
    ("diversions_per_episode", 2, "diversions"),
    ("reserve_breaches_per_episode", 2, "reserve breaches"),
    ("landing_refusals_per_episode", 2, "landings refused"),
    ("fato_waits_per_episode", 2, "take-offs that waited for a FATO"),
    ("charger_wait_min_per_episode", 1, "charger wait (aircraft-min)"),
    ("emergency_landings_per_episode", 2, "emergency landings"),
)


def operations_table(settings) -> Table | None:
    """Table ⑨: the energy reserve's and the vertiport capacity's counters, for sweeps where any run
    has one above 0 (env.reserve, env.capacity or the map's capacity); None otherwise."""
    keys = [key for key, _, _ in OPERATIONS_COLUMNS]
    if not any(np.nansum(setting.values(key)) > 0 for setting in settings.values() for key in keys):
        return None
    return Table(
        "table9",
        "Table ⑨ (beyond the paper): energy reserve and vertiport capacity in inference",
        ["Algorithm", "obs", *(name for _, _, name in OPERATIONS_COLUMNS), "seeds"],
        _setting_rows(settings, tuple((key, digits) for key, digits, _ in OPERATIONS_COLUMNS)),
        "Per episode, mean ± 95 % CI over seeds (docs/environment.md §3–4): diversions to the nearest pad "
        "on the energy reserve, steps ended in the air below it, landings refused for want of a stand "
        "or FATO, take-offs held for a FATO, minutes aircraft waited on a stand for a charger (summed "
        "over the fleet), diverted landings let in beyond a pad's stands or FATOs.",
    )


def rule_table(settings, share_of_bound=None) -> Table | None:
    """Table ⑩: each learned policy against the best rule with no more information than an actor
    (claims.reference_rule), POMDP; None when no rule or no learned policy ran."""
    rule, reference, comparisons = learned_against_rule(settings, final_rewards)
    if not comparisons:
        return None
    rows = [
        [
            paper.display_name(c.label),
            c.services.format(),
            c.share.format(2),
            c.p.format(),
            f"**{c.beats}**",
            f"**{c.reaches_target}**",
            *_bound_cells(share_of_bound, c.label, "pomdp"),
            str(c.seeds),
        ]
        for c in comparisons
    ]
    return Table(
        "table10",
        f"Table ⑩ (beyond the paper): learned policies against {rule} ({reference.format()} services), POMDP",
        [
            "Algorithm",
            "services / episode, IQM [95 % CI]",
            f"share of {rule}'s IQM",
            f"P(seed > {rule})",
            f"serves more than {rule}",
            f"reaches {RULE_SHARE_TARGET:.0%} of it",
            *([BOUND_HEADER] if share_of_bound is not None else []),
            "seeds",
        ],
        rows,
        f"{rule} is the best rule that reads no more than an actor observes (greedy reads every queue "
        "from the global state). Each learned setting is compared on its own, none chosen by its "
        "result. P is the probability of improvement over the rule's seeds (a deterministic rule gives "
        "every seed the same value), with its verdict as in the claims; the share's verdict holds when "
        f"its whole CI reaches {RULE_SHARE_TARGET:.0%}." + (BOUND_NOTE if share_of_bound is not None else ""),
    )


def all_tables(settings, share_of_bound=None) -> list[Table]:
    """Every table; with ``share_of_bound`` ((label, obs) -> Interval or None, report/bound.py),
    Tables ③, ⑥ and ⑩ gain a column of each setting's share of the perfect-information bound."""
    imitation, operations = imitation_table(settings), operations_table(settings)
    against_rule = rule_table(settings, share_of_bound)
    return [
        reward_table(settings, "table1", "①", paper.COMMNET_GROUP, "the effect of CommNet"),
        reward_table(settings, "table2", "②", paper.CTDE_GROUP, "the effect of CTDE"),
        service_table(settings, share_of_bound),
        variance_table(settings),
        safety_table(settings),
        iqm_table(settings, share_of_bound),
        passenger_table(settings),
        *([imitation] if imitation is not None else []),
        *([operations] if operations is not None else []),
        *([against_rule] if against_rule is not None else []),
    ]
