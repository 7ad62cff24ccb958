"""The paper's claims, each measured so that it can fail: holds, does not hold, or inconclusive.

A claim "A beats B" is read from the probability of improvement P(X_A > X_B) over the two
algorithms' seeds (report/stats.py): it **holds** when the whole 95 % CI lies above 1/2, **does not
hold** when the whole CI lies at or below 1/2 (B is at least as good), and is **inconclusive** when
the CI straddles 1/2, i.e. the seeds cannot settle it. A claim made of several comparisons holds when
every part holds, does not hold when any part does not, and is inconclusive otherwise. Every claim
names the setting it reads (algorithm labels, observability, metric) and the interquartile means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uam_torchrl.components import dispatch_rules
from uam_torchrl.report.runs import Setting
from uam_torchrl.report.stats import Interval, iqm_interval, iqm_ratio, probability_of_improvement, seeds_to_settle

HOLDS, FAILS, INCONCLUSIVE, NOT_CHECKED = "holds", "does not hold", "inconclusive", "not checked"
SERVICES = "services_per_episode"
FIVE_FOLD = 4.0  # "about 5× Monte Carlo" holds from 4× (the paper's own ratio is 12.51 / 2.48 = 5.0)
PER_SEED_FOLD = 5.0  # issue #8: the proposed method serves ≥ 5× Monte Carlo in each seed
RULE_SHARE_GOAL = 0.5
RULE_SHARE_TARGET = 0.9  # issue #28: the paper's architecture reaches >= 90 % of the reference rule
# Table ④'s quantities in the paper's counting (report/tables.py says why the start pad counts).
FAIRNESS_KEYS = {"services": "services", "landings": "landings_incl_start", "types": "vertiport_types_incl_start"}


@dataclass
class Claim:
    claim: str
    verdict: str  # holds | does not hold | inconclusive | not checked
    evidence: str
    compared: tuple[tuple[str, str], ...] = ()  # the (label, obs) settings it reads


def verdict_of(p: Interval) -> str:
    if p.n == 0 or math.isnan(p.low):
        return NOT_CHECKED
    if p.low > 0.5:
        return HOLDS
    if p.high <= 0.5:
        return FAILS
    return INCONCLUSIVE


def verdict_at_least(ratio: Interval, goal: float) -> str:
    """Holds when the whole CI of ``ratio`` reaches ``goal``, fails when all of it falls short."""
    if math.isnan(ratio.low):
        return NOT_CHECKED
    return HOLDS if ratio.low >= goal else FAILS if ratio.high < goal else INCONCLUSIVE


def combine(verdicts: list[str]) -> str:
    if not verdicts or NOT_CHECKED in verdicts:
        return NOT_CHECKED
    if FAILS in verdicts:
        return FAILS
    return HOLDS if all(v == HOLDS for v in verdicts) else INCONCLUSIVE


class Evidence:
    """Per-seed values of the settings a report holds, by (label, obs, metric)."""

    def __init__(self, settings: dict[tuple[str, str], Setting], final_rewards):
        self.settings = settings
        self.final_rewards = final_rewards  # Setting -> per-seed final training reward

    def values(self, label: str, obs: str, metric: str):
        setting = self.settings.get((label, obs))
        if setting is None:
            return None
        if metric == "final_reward":
            return self.final_rewards(setting)
        if metric.startswith("variance."):
            return setting.nested("per_agent_variance", metric.split(".", 1)[1])
        return setting.values(metric)

    def missing(self, needed: list[tuple[str, str]]) -> list[str]:
        return [f"{label} ({obs.upper()})" for label, obs in needed if (label, obs) not in self.settings]


def compare(
    evidence: Evidence, better: str, worse: str, obs: str, metric: str, *, lower_is_better: bool = False
) -> tuple[str, str]:
    """One "better beats worse" comparison: its verdict and a line of evidence."""
    a, b = evidence.values(better, obs, metric), evidence.values(worse, obs, metric)
    if a is None or b is None:
        return NOT_CHECKED, f"no {obs.upper()} runs of {better if a is None else worse}"
    p = probability_of_improvement(-a, -b) if lower_is_better else probability_of_improvement(a, b)
    relation = "<" if lower_is_better else ">"
    verdict = verdict_of(p)
    n_a, n_b = int(np.isfinite(a).sum()), int(np.isfinite(b).sum())  # the seeds P is computed over
    seeds = f"{n_a} and {n_b} seeds" if n_a != n_b else f"{n_a} seeds"
    line = (
        f"{better} {iqm_interval(a).format()} {relation} {worse} {iqm_interval(b).format()}: P = {p.format()}, " + seeds
    )
    if verdict == INCONCLUSIVE:
        needed = seeds_to_settle(p)
        line += (
            f"; about {needed} seeds each would settle it if P and its spread held"
            if needed is not None
            else "; no difference measured to settle"
        )
    return verdict, line


def pairwise_claim(
    text: str, evidence: Evidence, pairs: list[tuple[str, str]], obs: str, metric: str, *, lower_is_better: bool = False
) -> Claim:
    parts = [compare(evidence, a, b, obs, metric, lower_is_better=lower_is_better) for a, b in pairs]
    return Claim(text, combine([v for v, _ in parts]), join_parts(parts), _settings(pairs, obs))


def _settings(pairs, obs: str) -> tuple[tuple[str, str], ...]:
    """The (label, obs) settings of ``pairs`` of labels, each once, in order."""
    return tuple(dict.fromkeys((label, obs) for pair in pairs for label in pair))


def join_parts(parts: list[tuple[str, str]]) -> str:
    """Each comparison's line and verdict; a missing setting is named once."""
    lines = [line if verdict == NOT_CHECKED else f"{line} ({verdict})" for verdict, line in parts]
    return "; ".join(dict.fromkeys(lines))


def fold_claim(evidence: Evidence, label: str = "commnet_ctde") -> Claim:
    text = (
        f"{label} serves about 5× Monte Carlo (POMDP services; holds when the 95 % CI of the IQM ratio is "
        f"≥ {FIVE_FOLD:g}×)"
    )
    a, b = evidence.values(label, "pomdp", SERVICES), evidence.values("monte_carlo", "pomdp", SERVICES)
    if a is None or b is None:
        return Claim(
            text,
            NOT_CHECKED,
            "needs POMDP runs of " + ", ".join(evidence.missing([(label, "pomdp"), ("monte_carlo", "pomdp")])),
        )
    ratio = iqm_ratio(a, b)
    return Claim(
        text,
        verdict_at_least(ratio, FIVE_FOLD),
        f"{label} {iqm_interval(a).format()} vs Monte Carlo {iqm_interval(b).format()} "
        f"services per episode: ratio of IQMs {ratio.format(1)}×",
        _settings([(label, "monte_carlo")], "pomdp"),
    )


def per_seed_fold_claim(evidence: Evidence, label: str = "commnet_ctde") -> Claim:
    """Issue #8's bar for the command users run: ≥ 5× Monte Carlo in every seed, and no more aircraft lost."""
    text = f"{label} serves ≥ {PER_SEED_FOLD:g}× Monte Carlo in each seed and loses no more aircraft (POMDP, same seed)"
    learned, random = evidence.settings.get((label, "pomdp")), evidence.settings.get(("monte_carlo", "pomdp"))
    if learned is None or random is None:
        return Claim(
            text,
            NOT_CHECKED,
            "needs POMDP runs of " + ", ".join(evidence.missing([(label, "pomdp"), ("monte_carlo", "pomdp")])),
        )
    by_seed = {run.seed: run.metrics for run in random.runs}
    rows, ok = [], True
    for run in sorted(learned.runs, key=lambda r: r.seed):
        other = by_seed.get(run.seed)
        if other is None:
            continue
        served, base = run.metrics[SERVICES], other[SERVICES]
        lost, base_lost = run.metrics["aircraft_lost_per_episode"], other["aircraft_lost_per_episode"]
        fold = served / base if base > 0 else math.inf
        ok &= fold >= PER_SEED_FOLD and lost <= base_lost
        rows.append(f"seed {run.seed}: {served:.2f} vs {base:.2f} ({fold:.1f}×), lost {lost:.2f} vs {base_lost:.2f}")
    if not rows:
        return Claim(text, NOT_CHECKED, "no seed run by both")
    return Claim(text, HOLDS if ok else FAILS, "; ".join(rows), _settings([(label, "monte_carlo")], "pomdp"))


def observability_claims(evidence: Evidence) -> list[Claim]:
    text = "The proposed method earns more reward in POMDP than in FOMDP (final training reward)"
    verdict, line = compare_across_obs(evidence, "commnet_ctde")
    claims = [Claim(text, verdict, line, (("commnet_ctde", "pomdp"), ("commnet_ctde", "fomdp")))]
    # The paper: "among DRL algorithms that successfully trained policies, only CTDE results in higher
    # reward values in POMDP than in FOMDP"; its DQN (0.131 vs 0.111) is the failed exception.
    text = "…and only it: Hybrid, DNN and IAC earn less in POMDP than in FOMDP"
    labels = ("hybrid", "dnn", "iac")
    parts = [compare_across_obs(evidence, label, pomdp_better=False) for label in labels]
    compared = tuple((label, obs) for label in labels for obs in ("pomdp", "fomdp"))
    claims.append(Claim(text, combine([v for v, _ in parts]), join_parts(parts), compared))
    return claims


def compare_across_obs(evidence: Evidence, label: str, *, pomdp_better: bool = True) -> tuple[str, str]:
    pomdp, fomdp = evidence.values(label, "pomdp", "final_reward"), evidence.values(label, "fomdp", "final_reward")
    if pomdp is None or fomdp is None:
        return NOT_CHECKED, f"needs {label} runs in both observabilities"
    p = probability_of_improvement(pomdp, fomdp) if pomdp_better else probability_of_improvement(fomdp, pomdp)
    relation = ">" if pomdp_better else "<"
    return verdict_of(p), (
        f"{label} POMDP {iqm_interval(pomdp).format()} {relation} FOMDP "
        f"{iqm_interval(fomdp).format()}: P = {p.format()}"
    )


def fairness_claim(evidence: Evidence) -> Claim:
    text = (
        "The proposed method has the lowest per-agent variance of services, landings and types among "
        "proposed, Hybrid, IAC (POMDP)"
    )
    parts = [
        compare(evidence, "commnet_ctde", other, "pomdp", f"variance.{key}", lower_is_better=True)
        for other in ("hybrid", "iac")
        for key in FAIRNESS_KEYS.values()
    ]
    verdict = combine([v for v, _ in parts])
    served = evidence.values("commnet_ctde", "pomdp", SERVICES)
    evidence_text = join_parts(parts)
    compared = _settings([("commnet_ctde", "hybrid", "iac")], "pomdp")
    if verdict == HOLDS and served is not None and not (served > 0).any():
        return Claim(
            text,
            FAILS,
            "lowest only because the proposed method serves no one (variance 0); " + evidence_text,
            compared,
        )
    return Claim(text, verdict, evidence_text, compared)


# The hand-written rules that read no more than an actor's observation (issue #28), by their
# registry flags: the reference a learned policy is measured against (a rule's algo preset bears its
# actor's name). ``greedy`` reads every queue from the global state.
LIKE_FOR_LIKE_RULES = dispatch_rules(reads_global_state=False)


def _best_by_iqm(evidence: Evidence, labels) -> str | None:
    """The label among ``labels`` with the highest IQM of POMDP services, None if none ran."""
    ran = [label for label in labels if evidence.values(label, "pomdp", SERVICES) is not None]
    return max(ran, key=lambda label: iqm_interval(evidence.values(label, "pomdp", SERVICES)).estimate, default=None)


def reference_rule(evidence: Evidence) -> tuple[str | None, str]:
    """The best (highest IQM services, POMDP) rule with no more information than an actor, and how
    it was chosen; the centralized greedy dispatcher where no like-for-like rule ran."""
    best = _best_by_iqm(evidence, LIKE_FOR_LIKE_RULES)
    if best is not None:
        return best, f"the best rule with an actor's information ({best})"
    if evidence.values("greedy", "pomdp", SERVICES) is not None:
        return "greedy", "the greedy dispatcher (it reads the global state: no like-for-like rule ran)"
    return None, "a rule"


def _against_rule(evidence: Evidence, learned_labels: list[str], claim_text):
    """The claim's text (``claim_text`` of the reference rule's description) and (the best learned
    policy, the reference rule), or the claim's refusal when one of them did not run."""
    rule, described = reference_rule(evidence)
    text = claim_text(described)
    best = _best_by_iqm(evidence, learned_labels)
    if rule is None or best is None:
        return (
            text,
            None,
            Claim(text, NOT_CHECKED, "needs POMDP runs of a rule (greedy_local or greedy) and of a learned policy"),
        )
    return text, (best, rule), None


def rule_share(evidence: Evidence, learned_labels: list[str]) -> Claim:
    """How far the best learned policy (highest IQM services, POMDP) is from the reference rule."""
    text, pair, missing = _against_rule(
        evidence,
        learned_labels,
        lambda rule: f"The best learned policy serves ≥ {RULE_SHARE_GOAL:.0%} of the passengers of {rule} (POMDP)",
    )
    if missing:
        return missing
    best, rule = pair
    learned, reference = evidence.values(best, "pomdp", SERVICES), evidence.values(rule, "pomdp", SERVICES)
    share = iqm_ratio(learned, reference)
    return Claim(
        text,
        verdict_at_least(share, RULE_SHARE_GOAL),
        f"best: {best} {iqm_interval(learned).format()} vs {rule} "
        f"{iqm_interval(reference).format()}: share of IQMs {share.format(2)}",
        _settings([pair], "pomdp"),
    )


def beats_rule(evidence: Evidence, learned_labels: list[str]) -> Claim:
    """Issue #28's target: the best learned policy serves more than the reference rule (POMDP)."""
    text, pair, missing = _against_rule(
        evidence, learned_labels, lambda rule: f"The best learned policy serves more than {rule} (POMDP)"
    )
    return missing or pairwise_claim(text, evidence, [pair], "pomdp", SERVICES)


def learned_labels(settings: dict[tuple[str, str], Setting]) -> list[str]:
    """The labels of the settings whose runs all train (no fixed rule), sorted."""
    return sorted({label for (label, _), setting in settings.items() if all(run.trains for run in setting.runs)})


@dataclass
class AgainstRule:
    """One learned setting (POMDP) against the reference rule: its services, the share of the rule's
    IQM, the probability of improvement over it and the two verdicts."""

    label: str
    services: Interval
    share: Interval
    p: Interval
    beats: str  # verdict of P(learned > rule)
    reaches_target: str  # verdict of share >= RULE_SHARE_TARGET
    seeds: int


def learned_against_rule(
    settings: dict[tuple[str, str], Setting], final_rewards
) -> tuple[str | None, Interval | None, list[AgainstRule]]:
    """Every learned POMDP setting, each on its own, against the reference rule (reference_rule):
    (the rule, its services, the comparisons); (None, None, []) when no rule or no learner ran.
    Unlike beats_rule, which reads the best learned policy only, no setting is chosen by its result."""
    evidence = Evidence(settings, final_rewards)
    rule, _ = reference_rule(evidence)
    if rule is None:
        return None, None, []
    reference = evidence.values(rule, "pomdp", SERVICES)
    rows = []
    for label in learned_labels(settings):
        learned = evidence.values(label, "pomdp", SERVICES)
        if learned is None:
            continue
        share, p = iqm_ratio(learned, reference), probability_of_improvement(learned, reference)
        rows.append(
            AgainstRule(
                label,
                iqm_interval(learned),
                share,
                p,
                verdict_of(p),
                verdict_at_least(share, RULE_SHARE_TARGET),
                int(np.isfinite(learned).sum()),
            )
        )
    return rule, iqm_interval(reference), rows


def check_claims(settings: dict[tuple[str, str], Setting], final_rewards, share_of_bound=None) -> list[Claim]:
    """Every claim; with ``share_of_bound`` ((label, obs) -> Interval or None: report/bound.py's IQM
    share of the perfect-information bound), each decided claim's evidence ends with the share of
    the settings it compares."""
    evidence = Evidence(settings, final_rewards)
    claims = [
        pairwise_claim(
            "Ordering by services (POMDP): proposed > IAC > Hybrid > Monte Carlo > DNN, DQN",
            evidence,
            [
                ("commnet_ctde", "iac"),
                ("iac", "hybrid"),
                ("hybrid", "monte_carlo"),
                ("monte_carlo", "dnn"),
                ("monte_carlo", "dqn"),
            ],
            "pomdp",
            SERVICES,
        ),
        fold_claim(evidence),
        per_seed_fold_claim(evidence),
        *observability_claims(evidence),
        fairness_claim(evidence),
    ]
    # The architectural claims, under each learner, so that one learner's collapse cannot decide them.
    for learner, (commnet, hybrid, dnn, independent) in LEARNERS.items():
        claims.append(
            pairwise_claim(
                f"Communication helps, {learner}: CommNet > Hybrid > DNN (POMDP services)",
                evidence,
                [(commnet, hybrid), (hybrid, dnn)],
                "pomdp",
                SERVICES,
            )
        )
        claims.append(
            pairwise_claim(
                f"The centralized critic helps, {learner}: CommNet + centralized critic > "
                "CommNet + independent critics (POMDP services)",
                evidence,
                [(commnet, independent)],
                "pomdp",
                SERVICES,
            )
        )
    learned = learned_labels(settings)
    claims.append(rule_share(evidence, learned))
    claims.append(beats_rule(evidence, learned))
    if share_of_bound is not None:
        for claim in claims:
            with_bound(claim, share_of_bound)
    return claims


def with_bound(claim: Claim, share_of_bound) -> Claim:
    """``claim`` with the share of the bound of the settings it compares appended to its evidence
    (a claim not checked is left as it is: its evidence says what is missing)."""
    if claim.verdict == NOT_CHECKED:
        return claim
    shares = [(label, obs, share_of_bound(label, obs)) for label, obs in claim.compared]
    shares = [f"{label} {obs.upper()} {share.format(3)}" for label, obs, share in shares if share is not None]
    if shares:
        claim.evidence += "; share of the perfect-information bound, IQM [95 % CI]: " + ", ".join(shares)
    return claim


# learner -> (CommNet + centralized critic, Hybrid, DNN, CommNet + independent critics)
LEARNERS = {
    "TD actor-critic (the paper's)": ("commnet_ctde", "hybrid", "dnn", "iac"),
    "PPO (beyond the paper)": ("commnet_mappo", "hybrid_mappo", "dnn_mappo", "commnet_ippo"),
}


def split_claims(claims: list[Claim]) -> tuple[list[Claim], list[Claim]]:
    """The claims these runs decide (holds, does not hold, inconclusive), and those they cannot
    check (runs missing, as in a sweep beyond the paper, or too few seeds for a statistic)."""
    return [c for c in claims if c.verdict != NOT_CHECKED], [c for c in claims if c.verdict == NOT_CHECKED]


def unchecked_lines(unchecked: list[Claim]) -> list[str]:
    """The claims left unchecked, one line each with what it needs, under one heading line."""
    return [f"Not checked here ({len(unchecked)}):", *(f"{c.claim}: {c.evidence}" for c in unchecked)]
