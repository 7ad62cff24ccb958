"""The paper's result tables ①–④ with our measured values beside the paper's, an extra table of
safety and energy, and the headline claims checked one by one."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uam_torchrl.report import paper
from uam_torchrl.report.runs import Setting
from uam_torchrl.report.stats import Estimate

FINAL_FRACTION = 0.1  # "reward convergence" = the mean episode reward over the last 10 % of training
FIVE_FOLD = 4.0  # "about 5× Monte Carlo" holds from 4× (the paper's own ratio is 12.51 / 2.48 = 5.0)
# metrics.json per_agent_variance names of the quantities of the paper's Table ④, in the paper's
# counting (the start pad is one landing and one type: its DQN agents, never moving, show 1.000 and 1.000).
PAPER_FAIRNESS = {"services": "services", "landings": "landings_incl_start",
                  "vertiport_types": "vertiport_types_incl_start"}
START_PAD_NOTE = ("Landings and vertiport types count the pad each aircraft starts on as one landing and one type, "
                  "as the paper does (its DQN agents, which never move, show 1.000 and 1.000).")


@dataclass
class Table:
    key: str
    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""

    def markdown(self) -> str:
        lines = [f"### {self.title}", "", "| " + " | ".join(self.header) + " |",
                 "|" + "|".join("---" for _ in self.header) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines) + "\n"


@dataclass
class Claim:
    claim: str
    verdict: str  # holds | does not hold | not checked
    evidence: str


def final_reward(setting: Setting) -> Estimate:
    """Per seed: mean training episode reward over the last 10 % of iterations; algorithms that do
    not train contribute their evaluation reward (a trained run without a log contributes nothing)."""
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
    return Estimate.of(values)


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
    return Table(key, f"Table {number}: reward convergence in POMDP and FOMDP ({purpose})",
                 ["Algorithm", "POMDP (ours)", "POMDP (paper)", "FOMDP (ours)", "FOMDP (paper)", "seeds"], rows,
                 "Ours: each agent's episode reward averaged over the last 10 % of training iterations (algorithms "
                 "that do not train: over the evaluation episodes), mean ± 95 % CI over seeds. The paper does not "
                 "say how it normalises reward, so compare orderings, not magnitudes.")


def service_table(settings) -> Table:
    rows = []
    for label in ordered_labels(settings):
        if (label, "pomdp") not in settings:
            continue
        ref = paper.SERVICE.get(label, {})
        rows.append([paper.display_name(label),
                     _estimate(settings, label, "pomdp", "services_per_episode").format(), _paper(ref.get("services"), 2),
                     _estimate(settings, label, "pomdp", "landings_per_agent_incl_start").format(3),
                     _paper(ref.get("landings")),
                     _estimate(settings, label, "pomdp", "vertiport_types_per_agent_incl_start").format(3),
                     _paper(ref.get("vertiport_types")), _seeds(settings, label, "pomdp")])
    return Table("table3", "Table ③: transportation service quality in inference (POMDP)",
                 ["Algorithm", "services / episode (ours)", "(paper)", "landings / agent, incl. start pad (ours)",
                  "(paper)", "vertiport types / agent, incl. start pad (ours)", "(paper)", "seeds"], rows,
                 "Each seed's value is the mean over its evaluation episodes (fixed evaluation seeds); mean ± 95 % "
                 "CI over seeds. Services: passengers delivered by all agents in one episode. " + START_PAD_NOTE
                 + " metrics.json keeps the counts after the start too (landings_per_agent, vertiport_types_per_agent).")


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
    return Table("table4", "Table ④: variance of service quality across agents (POMDP)",
                 ["Algorithm", "services (ours)", "(paper)", "landings, incl. start pad (ours)", "(paper)",
                  "types, incl. start pad (ours)", "(paper)", "Jain's index, services", "seeds"], rows,
                 "Variance across the 10 agents of each agent's mean over the evaluation episodes (lower = fairer); "
                 "Jain's index (Σx)²/(n·Σx²) of the same per-agent services (1 = all equal; – when no one serves). "
                 + START_PAD_NOTE + " That adds one to every agent's landings (their variance is unchanged) but not "
                 "always to its types (landing back on the start pad adds none), so the variance of types changes.")


def safety_table(settings) -> Table:
    rows = []
    for label in ordered_labels(settings):
        for obs in ("pomdp", "fomdp"):
            if (label, obs) not in settings:
                continue
            rows.append([paper.display_name(label), obs.upper()] + [
                _estimate(settings, label, obs, key).format(digits) for key, digits in (
                    ("share_of_demand_served", 3), ("passengers_served_per_episode", 2), ("reward_per_episode", 1),
                    ("min_soc", 3), ("energy_used_kwh_per_agent", 1), ("aircraft_lost_per_episode", 2),
                    ("collisions_per_episode", 2), ("separation_losses_per_episode", 2))] + [_seeds(settings, label, obs)])
    return Table("table5", "Table ⑤ (beyond the paper): demand, energy and safety in inference",
                 ["Algorithm", "obs", "share of demand served", "passengers served", "reward / agent",
                  "min SoC", "energy used / agent (kWh)", "aircraft lost", "collisions", "separation losses", "seeds"],
                 rows, "Per episode, mean ± 95 % CI over seeds. Min SoC: the lowest agent's minimum state of "
                       "charge in the episode. Reward here is the evaluation episode's (each agent's sum).")


def _overlap_note(pairs: list[tuple[Estimate, Estimate]]) -> str:
    """Where means differ but the 95 % CIs overlap, the seeds do not settle the comparison: say so."""
    unsettled = [(a, b) for a, b in pairs if a.mean != b.mean and a.half_width is not None
                 and b.half_width is not None and a.low <= b.high and b.low <= a.high]
    return f" (the 95 % CIs overlap in {len(unsettled)} of {len(pairs)} comparisons)" if unsettled else ""


def check_claims(settings) -> list[Claim]:
    claims = []
    order = ("commnet_ctde", "iac", "hybrid", "monte_carlo")
    services = {label: _estimate(settings, label, "pomdp", "services_per_episode") for label in paper.PAPER_ORDER}
    missing = [label for label, value in services.items() if value.n == 0]
    text = "Ordering by services (POMDP): proposed > IAC > Hybrid > Monte Carlo > DNN, DQN"
    if missing:
        claims.append(Claim(text, "not checked", f"no POMDP runs of {', '.join(missing)}"))
    else:
        pairs = list(zip(order, order[1:])) + [("monte_carlo", "dnn"), ("monte_carlo", "dqn")]
        broken = [f"{a} {services[a].mean:.2f} ≤ {b} {services[b].mean:.2f}" for a, b in pairs
                  if not services[a].mean > services[b].mean]
        ranked = sorted(services, key=lambda k: -services[k].mean)
        measured = f"{ranked[0]} {services[ranked[0]].mean:.2f}" + "".join(
            f" {'=' if services[b].mean == services[a].mean else '>'} {b} {services[b].mean:.2f}"
            for a, b in zip(ranked, ranked[1:]))
        claims.append(Claim(text, "does not hold" if broken else "holds",
                            f"measured: {measured}" + (f"; broken: {'; '.join(broken)}" if broken else "")
                            + _overlap_note([(services[a], services[b]) for a, b in pairs])))

    text = f"The proposed method serves about 5× Monte Carlo (POMDP; holds from {FIVE_FOLD:g}×)"
    proposed, random = services["commnet_ctde"], services["monte_carlo"]
    if proposed.n == 0 or random.n == 0:
        claims.append(Claim(text, "not checked", "needs commnet_ctde and monte_carlo POMDP runs"))
    else:
        counts = f"{proposed.mean:.2f} vs {random.mean:.2f} services per episode"
        if random.mean > 0:
            ratio = proposed.mean / random.mean
            claims.append(Claim(text, "holds" if ratio >= FIVE_FOLD else "does not hold", f"{counts}: {ratio:.2f}×"))
        else:
            claims.append(Claim(text, "holds" if proposed.mean > 0 else "does not hold",
                                f"{counts}: the ratio is undefined, Monte Carlo serves no one"))

    rewards = {(label, obs): final_reward(settings[(label, obs)]) for (label, obs) in settings}
    text = "The proposed method earns more reward in POMDP than in FOMDP"
    if ("commnet_ctde", "pomdp") in rewards and ("commnet_ctde", "fomdp") in rewards:
        p, f = rewards[("commnet_ctde", "pomdp")], rewards[("commnet_ctde", "fomdp")]
        claims.append(Claim(text, "holds" if p.mean > f.mean else "does not hold",
                            f"final training reward POMDP {p.format()} vs FOMDP {f.format()}" + _overlap_note([(p, f)])))
    else:
        claims.append(Claim(text, "not checked", "needs commnet_ctde runs in both observabilities"))

    # The paper: "among DRL algorithms that successfully trained policies, only CTDE results in higher
    # reward values in POMDP than in FOMDP"; its DQN (0.131 vs 0.111) is the failed exception.
    text = "…and only it: Hybrid, DNN and IAC earn less in POMDP than in FOMDP"
    others = [label for label in ("hybrid", "dnn", "iac")
              if (label, "pomdp") in rewards and (label, "fomdp") in rewards]
    if not others:
        claims.append(Claim(text, "not checked", "no baseline has runs in both observabilities"))
    else:
        not_less = [label for label in others if not rewards[(label, "pomdp")].mean < rewards[(label, "fomdp")].mean]
        detail = "; ".join(f"{label} {rewards[(label, 'pomdp')].mean:.2f} vs {rewards[(label, 'fomdp')].mean:.2f}"
                           for label in others)
        detail += _overlap_note([(rewards[(label, "pomdp")], rewards[(label, "fomdp")]) for label in others])
        claims.append(Claim(text, "does not hold" if not_less else "holds", f"POMDP vs FOMDP: {detail}"
                            + (f"; not less in POMDP: {', '.join(not_less)}" if not_less else "")))

    text = "The proposed method has the lowest per-agent variance (services, landings, types) of proposed, Hybrid, IAC"
    present = [label for label in paper.FAIRNESS_GROUP if (label, "pomdp") in settings]
    if "commnet_ctde" not in present or len(present) < 2:
        claims.append(Claim(text, "not checked", "needs commnet_ctde and Hybrid or IAC POMDP runs"))
    else:
        variance = {label: {name: Estimate.of(settings[(label, "pomdp")].nested("per_agent_variance", name)).mean
                            for name in PAPER_FAIRNESS.values()} for label in present}
        lowest = all(variance["commnet_ctde"][name] <= variance[label][name]
                     for label in present for name in variance[label])
        detail = "; ".join(f"{label}: " + ", ".join(f"{v:.3f}" for v in variance[label].values()) for label in present)
        if lowest and services["commnet_ctde"].mean == 0:
            claims.append(Claim(text, "does not hold",
                                f"lowest only because the proposed method serves no one (variance 0); {detail}"))
        else:
            claims.append(Claim(text, "holds" if lowest else "does not hold", detail))

    ppo, ppo_random = settings.get(("commnet_mappo (potential)", "pomdp")), settings.get(("monte_carlo (potential)", "pomdp"))
    if ppo and ppo_random:
        text = "Beyond the paper: CommNet + CTDE trained with PPO serves ≥ 5× Monte Carlo in every seed (POMDP)"
        random_by_seed = {run.seed: run.metrics["services_per_episode"] for run in ppo_random.runs}
        pairs = {run.seed: (run.metrics["services_per_episode"], random_by_seed[run.seed])
                 for run in ppo.runs if run.seed in random_by_seed}
        ok = bool(pairs) and all(p > 0 and (r == 0 or p / r >= 5) for p, r in pairs.values())
        detail = "; ".join(f"seed {s}: {p:.2f} vs {r:.2f}" + (f" ({p / r:.1f}×)" if r > 0 else " (Monte Carlo serves 0)")
                           for s, (p, r) in sorted(pairs.items()))
        claims.append(Claim(text, "holds" if ok else "does not hold", detail or "no common seeds"))
    return claims


def claims_table(claims: list[Claim]) -> Table:
    return Table("claims", "The paper's headline claims, checked", ["Claim", "Verdict", "Evidence"],
                 [[c.claim, f"**{c.verdict}**", c.evidence] for c in claims],
                 "Comparisons use the means over seeds; the tables give the 95 % CIs.")


def all_tables(settings) -> list[Table]:
    return [reward_table(settings, "table1", "①", paper.COMMNET_GROUP, "the effect of CommNet"),
            reward_table(settings, "table2", "②", paper.CTDE_GROUP, "the effect of CTDE"),
            service_table(settings), variance_table(settings), safety_table(settings)]
