"""Each setting's share of a reference rule on the cities it was evaluated on (issue #47's measure):
per seed, the mean over held-out cities of (its services / the rule's) on the same episodes, then
over seeds the IQM [95 % CI] and the probability of improvement over the rule (each seed's score
its mean share; the rule's is 1), and per city the share averaged over seeds.

    python docs/experiments/scripts/city_shares.py <multirun dir> [--reference greedy_local] --out <file stem>

Reads the runs' eval_episodes.csv (their city_seed column: runs with env=cities); writes
<stem>.json and <stem>.md.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import statistics
import sys
from collections import defaultdict
from pathlib import Path

from uam_torchrl.env.config import CitiesConfig
from uam_torchrl.env.world import city_draw
from uam_torchrl.report.stats import iqm_interval, probability_of_improvement


def episodes(path: Path) -> dict[int, tuple[int, float]]:
    """Episode -> (its city's seed, passengers served), from one run's eval_episodes.csv."""
    served, city = defaultdict(float), {}
    with path.open() as f:
        for row in csv.DictReader(f):
            if "city_seed" not in row:
                raise SystemExit(f"{path} has no city_seed column: not a run of env=cities")
            e = int(row["episode"])
            served[e] += float(row["services"])
            city[e] = int(float(row["city_seed"]))
    return {e: (city[e], served[e]) for e in served}


def settings(multirun: Path) -> dict[str, dict[int, dict]]:
    """Setting name (the run folder's, its job index dropped) -> seed -> its episodes."""
    found: dict[str, dict[int, dict]] = defaultdict(dict)
    for path in sorted(multirun.glob("*/seed_*/eval_episodes.csv")):
        name = re.sub(r"^\d+_", "", path.parent.parent.name)
        found[name][int(path.parent.name.split("_")[1])] = episodes(path)
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("multirun", type=Path)
    parser.add_argument("--reference", default="greedy_local")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    found = settings(args.multirun)
    reference = next((name for name in found if name.startswith(args.reference + "_")), None)
    if reference is None:
        raise SystemExit(f"no run of {args.reference!r} under {args.multirun}; found {sorted(found)}")
    rule = next(iter(found[reference].values()))  # a rule: every seed plays the same episodes alike
    rows, per_city = [], {}
    for name, seeds in found.items():
        shares_by_seed, by_city = [], defaultdict(list)
        for seed, played in sorted(seeds.items()):
            ratios = defaultdict(list)
            for e, (city, served) in played.items():
                ratios[city].append(served / rule[e][1])
                by_city[city].append(served / rule[e][1])
            shares_by_seed.append(statistics.mean(statistics.mean(r) for r in ratios.values()))
        services = [statistics.mean(s for _, s in played.values()) for played in seeds.values()]
        iqm, p = iqm_interval(shares_by_seed), probability_of_improvement(shares_by_seed, [1.0] * len(shares_by_seed))
        rows.append(
            {
                "setting": name,
                "seeds": len(seeds),
                "services_mean": round(statistics.mean(services), 2),
                "share_iqm": [round(iqm.estimate, 3), round(iqm.low, 3), round(iqm.high, 3)],
                "share_per_seed": [round(s, 3) for s in shares_by_seed],
                "p_improvement": [round(p.estimate, 2), round(p.low, 2), round(p.high, 2)],
                "above_rule": "holds" if p.low > 0.5 else "does not hold" if p.high <= 0.5 else "inconclusive",
            }
        )
        per_city[name] = {city: round(statistics.mean(v), 3) for city, v in sorted(by_city.items())}
    cities = sorted({city for city, _ in rule.values()})
    draws = {city: city_draw(city, CitiesConfig(enabled=True)) for city in cities}
    report = {"multirun": str(args.multirun), "reference": reference, "rows": rows, "per_city": per_city}
    lines = [
        f"# Share of {args.reference} on the held-out cities",
        "",
        f"`python docs/experiments/scripts/city_shares.py {args.multirun} --reference {args.reference} "
        f"--out {args.out}`: per seed, the mean over the {len(cities)} cities of services / {args.reference}'s on the "
        "same episodes; IQM [95 % CI] over seeds; P: probability that a seed's share beats the rule's 1.",
        "",
        "| setting | seeds | services / episode | share, IQM [95 % CI] | P(seed > rule) | serves more than the rule "
        "| shares per seed |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        iqm, p = row["share_iqm"], row["p_improvement"]
        per_seed = ", ".join(f"{s:.2f}" for s in row["share_per_seed"])
        lines.append(
            f"| {row['setting']} | {row['seeds']} | {row['services_mean']:.2f} "
            f"| {iqm[0]:.3f} [{iqm[1]:.3f}, {iqm[2]:.3f}] | {p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}] "
            f"| {row['above_rule']} | {per_seed} |"
        )
    names = list(per_city)
    lines += ["", "Per city (pads, mean arrivals per pad and hour), the share averaged over seeds:", ""]
    lines += [
        "| city seed | pads | arrivals / pad / h | " + " | ".join(names) + " |",
        "|---|---|---|" + "---|" * len(names),
    ]
    for city in cities:
        pads, rate = draws[city]
        lines.append(
            f"| {city} | {pads} | {rate:.1f} | " + " | ".join(f"{per_city[n][city]:.3f}" for n in names) + " |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
