"""Calibrate the simulator on the paper's Monte Carlo row (Table ③), the one result that depends on
the simulator alone.

    python docs/experiments/scripts/calibrate_monte_carlo.py [--episodes 100] [--seeds 0 1 2]

Each candidate rule set (a reading of a rule the paper leaves open: what 0 kWh in the air does,
hover in the air, landing back where a flight took off, the landing radius) is evaluated with the
project's Monte Carlo policy exactly as `python run.py algo=monte_carlo seed=<k>` evaluates it
(100 episodes on the evaluation seeds, the policy's draws seeded by the run seed). Prints the table
and writes docs/experiments/results/calibration_monte_carlo.{json,md}; docs/environment.md §12 quotes it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.config import EvalConfig
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.config import SPEC_V1_RULES
from uam_torchrl.evaluate import run_episodes, summarize

RESULTS = Path(__file__).resolve().parents[1] / "results"
# The paper's Monte Carlo row (Table ③, POMDP, 100 inference episodes) and the tolerances.
PAPER = {
    "services_per_episode": 2.48,
    "landings_per_agent_incl_start": 1.264,
    "vertiport_types_per_agent_incl_start": 1.245,
}
TOLERANCE = {
    "services_per_episode": ("relative", 0.30),
    "landings_per_agent_incl_start": ("absolute", 0.1),
    "vertiport_types_per_agent_incl_start": ("absolute", 0.1),
}
CALIBRATED = dict(landing_radius_m=4_000.0, depletion="none", airborne_hold=False, land_at_departure=False)

# One lever at a time from the first rules, then the landing radius under the paper's readings.
CANDIDATES: list[tuple[str, dict]] = [
    ("first rules (env=spec_v1)", dict(SPEC_V1_RULES)),
    ("first rules + no loss at 0 kWh", {**SPEC_V1_RULES, "depletion": "none"}),
    ("first rules + no hover in the air", {**SPEC_V1_RULES, "airborne_hold": False}),
    ("first rules + no landing at the departure pad", {**SPEC_V1_RULES, "land_at_departure": False}),
    ("first rules + landing radius 4 km", {**SPEC_V1_RULES, "landing_radius_m": 4_000.0}),
    *[
        (f"paper readings, landing radius {r / 1000:g} km", {**CALIBRATED, "landing_radius_m": r})
        for r in (1_600.0, 2_500.0, 3_000.0, 3_500.0, 4_000.0, 4_500.0, 5_000.0)
    ],
    ("paper readings, 4 km, aircraft lost at 0 kWh", {**CALIBRATED, "depletion": "lost"}),
    ("paper readings, 4 km, hover allowed", {**CALIBRATED, "airborne_hold": True}),
    ("paper readings, 4 km, landing at departure allowed", {**CALIBRATED, "land_at_departure": True}),
]


def misfit(name: str, value: float) -> float:
    """|measured − paper| in units of the tolerance: <= 1 is within it."""
    kind, width = TOLERANCE[name]
    allowed = width * PAPER[name] if kind == "relative" else width
    return abs(value - PAPER[name]) / allowed


def monte_carlo_metrics(config: EnvConfig, seed: int, episodes: int) -> dict:
    """The metrics.json of `run.py algo=monte_carlo seed=<seed>` on ``config``."""
    torch.manual_seed(seed)
    env = UAMEnv(config, num_envs=1, seed=seed)
    policy = fixed_policy("random", env)
    raw = run_episodes(policy, config, EvalConfig(episodes=episodes, num_envs=episodes))
    return summarize(raw, algo="monte_carlo", obs=config.obs_mode, seed=seed)


COLUMNS = (
    "services_per_episode",
    "landings_per_agent_incl_start",
    "vertiport_types_per_agent_incl_start",
    "aircraft_lost_per_episode",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    default_rules = {name: getattr(EnvConfig(), name) for name in CALIBRATED}
    rows = []
    for label, rules in CANDIDATES:
        per_seed = [monte_carlo_metrics(EnvConfig(**rules), seed, args.episodes) for seed in args.seeds]
        means = {name: sum(m[name] for m in per_seed) / len(per_seed) for name in COLUMNS}
        misfits = [misfit(name, means[name]) for name in PAPER]
        # The default is the fitting candidate with the smallest summed misfit.
        rows.append(
            {
                "candidate": label,
                "rules": rules,
                "default": rules == default_rules,
                "fits": max(misfits) <= 1.0,
                "misfit": sum(misfits),
                **means,
                "per_seed": {name: [m[name] for m in per_seed] for name in COLUMNS},
            }
        )
        print(
            f"{label:55s} "
            + " ".join(f"{means[n]:7.3f}" for n in COLUMNS)
            + f"  misfit {rows[-1]['misfit']:.2f}"
            + ("  fits" if rows[-1]["fits"] else ""),
            flush=True,
        )

    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "calibration_monte_carlo.json").write_text(
        json.dumps(
            {"paper": PAPER, "tolerance": TOLERANCE, "episodes": args.episodes, "seeds": args.seeds, "rows": rows},
            indent=2,
        )
        + "\n"
    )
    lines = [
        f"Monte Carlo, {args.episodes} evaluation episodes × seeds {', '.join(map(str, args.seeds))} (mean); "
        "landings and types count the start pad, as the paper does.",
        "",
        "| candidate rule set | landing radius | at 0 kWh | hover in the air | land at departure | services / episode "
        "| landings / agent | types / agent | aircraft lost / episode | within tolerance | summed misfit |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| **paper, Table ③** | | | | | {PAPER['services_per_episode']:.2f} (±30 %) "
        f"| {PAPER['landings_per_agent_incl_start']:.3f} (±0.1) "
        f"| {PAPER['vertiport_types_per_agent_incl_start']:.3f} (±0.1) | – | | |",
    ]
    for row in rows:
        rules = row["rules"]
        name = f"**{row['candidate']} (default)**" if row["default"] else row["candidate"]
        lines.append(
            f"| {name} | {rules['landing_radius_m'] / 1000:g} km | {rules['depletion']} "
            f"| {'yes' if rules['airborne_hold'] else 'no'} | {'yes' if rules['land_at_departure'] else 'no'} "
            f"| {row['services_per_episode']:.2f} | {row['landings_per_agent_incl_start']:.3f} "
            f"| {row['vertiport_types_per_agent_incl_start']:.3f} | {row['aircraft_lost_per_episode']:.1f} "
            f"| {'yes' if row['fits'] else 'no'} | {row['misfit']:.2f} |"
        )
    (RESULTS / "calibration_monte_carlo.md").write_text("\n".join(lines) + "\n")
    fitting = [row for row in rows if row["fits"]]
    best = min(fitting, key=lambda row: row["misfit"])["candidate"] if fitting else None
    print(f"best fitting candidate: {best}; the default: {[r['candidate'] for r in rows if r['default']]}")
    print(f"wrote {RESULTS / 'calibration_monte_carlo.md'}")


if __name__ == "__main__":
    main()
