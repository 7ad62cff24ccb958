"""Learning results: train and evaluate algorithms × observabilities × seeds, then tabulate them
beside the paper's numbers (SPEC §7).

    python bench/learning.py [--algos commnet_ctde monte_carlo ...] [--obs pomdp fomdp] [--seeds 0 1 2]
                             [--episodes 5500] [--shaping paper|potential] [--set algo.key=value ...]

Runs land in bench/results/learning/<tag>/<algo>_<obs>_seed<k>/ (a finished run is reused, so a
killed sweep continues); the table is printed and written to
bench/results/learning_<tag>_<obs...>.json/.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from _presets import algo_preset

from uam_torchrl.config import EvalConfig, LoggerConfig, RunConfig, TrainConfig
from uam_torchrl.env import EnvConfig, RewardWeights
from uam_torchrl.report.paper import SERVICE
from uam_torchrl.rundir import METRICS
from uam_torchrl.train import train

RESULTS = Path(__file__).parent / "results"


def parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        if not key.startswith("algo.") or not value:
            raise SystemExit(f"--set takes algo.<key>=<value>, got {item!r}")
        out[key[5:]] = json.loads(value) if value[0].isdigit() or value[0] in "-[{" else value
    return out


def mean_std(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), (statistics.pstdev(values) if len(values) > 1 else 0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--algos",
        nargs="+",
        default=["commnet_ctde", "hybrid", "dnn", "iac", "dqn", "monte_carlo", "greedy", "commnet_mappo"],
    )
    parser.add_argument("--obs", nargs="+", default=["pomdp"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=5_500)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--shaping", choices=["paper", "potential"], default="paper")
    parser.add_argument("--set", nargs="*", default=[], help="algo.key=value overrides for every learning algorithm")
    parser.add_argument("--tag", default=None, help="results sub-directory (default: the shaping)")
    args = parser.parse_args()
    tag = args.tag or args.shaping
    overrides = parse_sets(args.set)

    rows = []
    for algo in args.algos:
        for obs in args.obs:
            runs = []
            for seed in args.seeds:
                run_dir = RESULTS / "learning" / tag / f"{algo}_{obs}_seed{seed}"
                metrics_path = run_dir / METRICS
                if not metrics_path.exists():
                    extra = overrides if algo not in ("monte_carlo", "greedy") else {}
                    run = RunConfig(
                        env=EnvConfig(obs_mode=obs, reward=RewardWeights(shaping=args.shaping)),
                        algo=algo_preset(algo, **extra),
                        train=TrainConfig(episodes=args.episodes, num_envs=args.num_envs, checkpoint_every=20),
                        logger=LoggerConfig(),
                        eval=EvalConfig(episodes=args.eval_episodes),
                        seed=seed,
                    )
                    run_dir.mkdir(parents=True, exist_ok=True)
                    started = time.perf_counter()
                    train(run, run_dir)
                    print(f"{algo} {obs} seed {seed}: {time.perf_counter() - started:.0f} s", flush=True)
                runs.append(json.loads(metrics_path.read_text()))
            row = {
                "algo": algo,
                "obs": obs,
                "seeds": len(runs),
                "services_per_seed": [r["services_per_episode"] for r in runs],
            }
            for name, key in (
                ("services", "services_per_episode"),
                ("reward", "reward_per_episode"),
                ("landings", "landings_per_agent"),
                ("vertiport_types", "vertiport_types_per_agent"),
                ("aircraft_lost", "aircraft_lost_per_episode"),
            ):
                row[name], row[name + "_std"] = mean_std([r[key] for r in runs])
            for name in ("services", "landings", "vertiport_types"):
                row[f"variance_{name}"] = statistics.fmean(r["per_agent_variance"][name] for r in runs)
            rows.append(row)

    header = (
        "| algorithm | obs | seeds | services / episode | per seed | paper | reward / agent | landings / agent | "
        "vertiport types / agent | aircraft lost | variance services / landings / types |"
    )
    lines = [header, "|" + "---|" * 11]
    for r in rows:
        paper = SERVICE.get(r["algo"], {}).get("services")
        lines.append(
            f"| {r['algo']} | {r['obs']} | {r['seeds']} | {r['services']:.2f} ± {r['services_std']:.2f} | "
            f"{', '.join(f'{v:.2f}' for v in r['services_per_seed'])} | "
            f"{'–' if paper is None else f'{paper:.2f}'} | {r['reward']:.1f} ± {r['reward_std']:.1f} | "
            f"{r['landings']:.2f} | {r['vertiport_types']:.2f} | {r['aircraft_lost']:.1f} | "
            f"{r['variance_services']:.3f} / {r['variance_landings']:.3f} / {r['variance_vertiport_types']:.3f} |"
        )
    table = "\n".join(lines)
    print(table)
    RESULTS.mkdir(exist_ok=True)
    stem = f"learning_{tag}_{'_'.join(args.obs)}"
    (RESULTS / f"{stem}.json").write_text(
        json.dumps(
            {
                "benchmark": "learning",
                "date": time.strftime("%Y-%m-%d %H:%M:%S"),
                "shaping": args.shaping,
                "episodes": args.episodes,
                "overrides": overrides,
                "rows": rows,
            },
            indent=2,
        )
        + "\n"
    )
    (RESULTS / f"{stem}.md").write_text(table + "\n")


if __name__ == "__main__":
    main()
