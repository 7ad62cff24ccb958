"""Where the headroom to the perfect-information bound lies: the rules played again on a setting's
evaluation episodes with the passenger ledger on, every passenger's fate beside each episode's bound
(oracle.json). Per policy and episode, mean over the episodes: what it delivered, the bound, and the
passengers it did not deliver by what became of them (never boarded: gave up waiting, turned away at
a full queue, still waiting at the end; boarded: still aboard at the end, or stranded).

    python docs/experiments/scripts/headroom.py --setting paper [--policies greedy_local greedy]

Settings: paper (docs/paper/oracle.json), operations (env=operations, docs/operations/oracle.json),
scale (dfw_metro, 100 aircraft, +experiment=scale's 20 evaluation episodes:
bench/results/oracle_scale/oracle.json). Writes docs/experiments/results/headroom_<setting>.{json,md}.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.cli import compose_config, composed_run
from uam_torchrl.env import UAMEnv
from uam_torchrl.env.ledger import OUTCOMES
from uam_torchrl.rollouts import evaluation_rollouts

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "docs" / "experiments" / "results"
SETTINGS = {
    "paper": ([], "docs/paper/oracle.json"),
    "operations": (["env=operations"], "docs/operations/oracle.json"),
    "scale": (
        ["env.map_file=dfw_metro", "env.num_agents=100", "eval.episodes=20", "eval.num_envs=20"],
        "bench/results/oracle_scale/oracle.json",
    ),
}
NEVER_BOARDED = ("gave_up", "turned_away", "waiting_at_end")
BOARDED_UNDELIVERED = ("aboard_at_end", "stranded")


def fates(policy_name: str, overrides: list[str], episodes: int) -> list[Counter]:
    run = composed_run(compose_config(overrides))
    policy = fixed_policy(policy_name, UAMEnv(run.env))
    counts: list[Counter] = []
    for env, _ in evaluation_rollouts(policy, run.env, run.eval, record_passengers=True):
        counts += [Counter(str(o) for o in episode["outcome"]) for episode in env.ledger.episodes()]
    return counts[:episodes]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--setting", choices=sorted(SETTINGS), default="paper")
    parser.add_argument("--policies", nargs="+", default=["greedy_local", "greedy"])
    args = parser.parse_args()
    overrides, oracle_file = SETTINGS[args.setting]
    oracle = json.loads((ROOT / oracle_file).read_text())
    bounds = np.array([e["upper_bound"] for e in oracle["episodes"]])
    arrivals = np.array([e["arrivals"] for e in oracle["episodes"]], dtype=float)
    rows = {}
    for name in args.policies:
        counts = fates(name, overrides, len(bounds))
        table = {outcome: float(np.mean([c[outcome] for c in counts])) for outcome in OUTCOMES}
        delivered = np.array([c["delivered"] for c in counts], dtype=float)
        rows[name] = {
            **table,
            "share_of_bound": float(np.mean(delivered / bounds)),
            "headroom": float(np.mean(bounds - delivered)),
            "never_boarded": sum(table[o] for o in NEVER_BOARDED),
            "boarded_undelivered": sum(table[o] for o in BOARDED_UNDELIVERED),
        }
    report = {
        "command": f"python docs/experiments/scripts/headroom.py --setting {args.setting} --policies "
        + " ".join(args.policies),
        "oracle": oracle_file,
        "episodes": len(bounds),
        "arrivals": float(arrivals.mean()),
        "upper_bound": float(bounds.mean()),
        "policies": rows,
    }
    lines = [
        f"# Where the headroom lies: {args.setting}",
        "",
        f"`{report['command']}`, against `{oracle_file}` ({len(bounds)} episodes: {arrivals.mean():.2f} arrivals "
        f"and a bound of {bounds.mean():.2f} per episode; "
        f"{arrivals.mean() - bounds.mean():.2f} no policy can deliver).",
        "",
        "| policy | delivered | share of bound | headroom | never boarded (gave up / turned away / waiting at end) | "
        "boarded, undelivered (aboard at end / stranded) |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['delivered']:.2f} | {r['share_of_bound']:.3f} | {r['headroom']:.2f} | "
            f"{r['never_boarded']:.2f} ({r['gave_up']:.2f} / {r['turned_away']:.2f} / {r['waiting_at_end']:.2f}) | "
            f"{r['boarded_undelivered']:.2f} ({r['aboard_at_end']:.2f} / {r['stranded']:.2f}) |"
        )
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"headroom_{args.setting}"
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
