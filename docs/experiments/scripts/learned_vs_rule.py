"""Issue #28's levers, one at a time, each over 5 seeds trained together: what brings a learned
dispatcher past the best rule with the same information (greedy_local).

    python docs/experiments/scripts/learned_vs_rule.py [--algos commnet_mappo commnet_ctde]
        [--levers NAME ...] [--seeds 0 1 2 3 4] [--jobs 2] [--out multirun/learned_vs_rule] [--dry-run]
        [--no-train] [--best-window W] [--results-name NAME]

Each (algorithm, lever) is one `python run.py algo=<algo> obs=pomdp seeds=[...] <lever's overrides>`
into ``--out/<algo>_<lever>/`` (two side by side, one torch thread each); a finished run of seeds is
read, not rerun (run.py's sweep continuation resumes a cut one: the same directory). The rule runs
once on the same evaluation episodes. Every run's evaluation is read twice: as evaluated (the
preset's action choice) and sampled (``evaluations/*_random``, written by eval_exploration.py's
helper when missing), so the table shows both; with ``--best-window W`` also the checkpoint that
ends the best W-iteration window of each seed's training services (what `train.keep_best=W` picks,
from the training log alone), evaluated as the run's own evaluation was.
Table: docs/experiments/results/learned_vs_rule.{json,md}:
lever x services (IQM [95 % CI] over seeds) x share of greedy_local's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "docs" / "experiments" / "results"

# (name, what it changes, overrides); "preset" is the algorithm as users get it.
LEVERS: list[tuple[str, str, list[str]]] = [
    ("preset", "the preset as it is", []),
    ("queues", "each seen pad's queue in the observation", ["env.observation.vertiport_queues=true"]),
    ("imitation", "behaviour cloning of greedy_local before RL", ["train.imitate=greedy_local"]),
    ("imitation_queues", "both", ["train.imitate=greedy_local", "env.observation.vertiport_queues=true"]),
    ("budget_x2", "twice the training episodes", ["train.episodes=11000"]),
    # The next two are +experiment=learned_vs_rule's presets (seeds 0-4 of its sweep, the same config).
    (
        "imitation_budget_x2",
        "imitation, then twice the RL episodes",
        ["train.imitate=greedy_local", "train.episodes=11000"],
    ),
    (
        "imitation_queues_budget_x2",
        "imitation with the queue observation, twice the RL episodes",
        ["train.imitate=greedy_local", "env.observation.vertiport_queues=true", "train.episodes=11000"],
    ),
    (
        "imitation_budget_x2_lr_actor_1e-5",
        "imitation, twice the RL episodes, the TD actor's lr 1e-5 (1e-4)",
        ["train.imitate=greedy_local", "train.episodes=11000", "trainer.lr_actor=1e-5"],
    ),
    (
        "imitation_kickstart_budget_x2",
        "imitation, twice the RL episodes, kickstarting (weight 1 falling to 0 over the first half)",
        [
            "train.imitate=greedy_local",
            "train.episodes=11000",
            "train.imitation.kickstart=1.0",
            "train.imitation.kickstart_iterations=86",
        ],
    ),
    ("entropy_003", "PPO's entropy coefficient 0.03", ["trainer.entropy_coeff=0.03"]),
]
RULE = "greedy_local"


def run_dir(out: Path, algo: str, lever: str) -> Path:
    return out / f"{algo}_{lever}"


def command(algo: str, overrides: list[str], seeds: list[int], directory: Path) -> list[str]:
    seeds_arg = "seeds=[" + ",".join(str(s) for s in seeds) + "]"
    return [
        sys.executable,
        str(ROOT / "run.py"),
        f"algo={algo}",
        "obs=pomdp",
        seeds_arg,
        "threads=1",
        "logger=csv",
        "eval.video=false",
        *overrides,
        f"hydra.run.dir={directory}",
    ]


def finished(directory: Path, seeds: list[int]) -> bool:
    from uam_torchrl.rundir import is_finished, seed_dir

    return all(is_finished(seed_dir(directory, s)) for s in seeds)


def services(directory: Path, seeds: list[int], *, sampled: bool, best_window: int | None = None) -> list[float]:
    """Each seed's services per evaluation episode, as evaluated or with sampled actions, or (with
    ``best_window``) at the checkpoint ending the best window of its training services."""
    from uam_torchrl.rundir import METRICS, seed_dir

    if best_window is not None:
        sys.path.insert(0, str(ROOT / "docs" / "experiments" / "scripts"))
        from scale_learning import _best_window, _train_log
    values = []
    for seed in seeds:
        run = seed_dir(directory, seed)
        if best_window is not None:
            own = json.loads((run / METRICS).read_text())
            values.append(_best_window(run, best_window, _train_log(run), own)["services"])
            continue
        if not sampled:
            values.append(json.loads((run / METRICS).read_text())["services_per_episode"])
            continue
        sys.path.insert(0, str(ROOT / "docs" / "experiments" / "scripts"))
        from eval_exploration import sampled_metrics

        values.append(sampled_metrics(run)["services_per_episode"])
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["commnet_mappo", "commnet_ctde"])
    parser.add_argument("--levers", nargs="+", default=[name for name, _, _ in LEVERS])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "multirun" / "learned_vs_rule")
    parser.add_argument(
        "--best-window",
        type=int,
        default=None,
        help="also evaluate each seed's checkpoint ending its best window of this many training iterations",
    )
    parser.add_argument(
        "--results-name",
        default="learned_vs_rule",
        help="the table's file name in docs/experiments/results (without .json/.md)",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    parser.add_argument(
        "--no-train",
        action="store_true",
        help="launch no run: the table of the (algorithm, lever) runs already finished",
    )
    args = parser.parse_args()
    levers = {name: (what, overrides) for name, what, overrides in LEVERS}
    unknown = sorted(set(args.levers) - set(levers))
    if unknown:
        raise SystemExit(f"unknown levers {unknown}; expected some of {sorted(levers)}")
    jobs = [(RULE, "rule", [], [0])] + [
        (algo, lever, levers[lever][1], args.seeds) for algo in args.algos for lever in args.levers
    ]
    todo = [] if args.no_train else [job for job in jobs if not finished(run_dir(args.out, job[0], job[1]), job[3])]
    for algo, lever, overrides, seeds in todo:
        print(" ".join(command(algo, overrides, seeds, run_dir(args.out, algo, lever))))
    if args.dry_run:
        return

    def launch(job) -> int:
        algo, lever, overrides, seeds = job
        directory = run_dir(args.out, algo, lever)
        log = args.out / f"{algo}_{lever}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        cmd = command(algo, overrides, seeds, directory)
        if directory.exists():  # continue a cut run of seeds from its own config and checkpoints
            cmd = [sys.executable, str(ROOT / "run.py"), f"resume={directory}", "threads=1"]
        with log.open("w") as f:
            return subprocess.run(cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT).returncode

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        codes = list(pool.map(launch, todo))
    if any(codes):
        print(f"{sum(1 for c in codes if c)} runs failed; see {args.out}/*.log")

    from uam_torchrl.report.stats import iqm_interval, iqm_ratio

    rule = services(run_dir(args.out, RULE, "rule"), [0], sampled=False)[0]
    rows = []
    for algo, lever, _, seeds in jobs[1:]:
        directory = run_dir(args.out, algo, lever)
        if not finished(directory, seeds):
            continue
        evaluations = [("as evaluated", {}), ("sampled", {"sampled": True})]
        if args.best_window:
            evaluations.append((f"best {args.best_window}-iteration window", {"best_window": args.best_window}))
        for evaluation, how in evaluations:
            values = services(directory, seeds, sampled=how.get("sampled", False), best_window=how.get("best_window"))
            interval, share = iqm_interval(values), iqm_ratio(values, [rule])
            rows.append(
                {
                    "algo": algo,
                    "lever": lever,
                    "what": levers[lever][0],
                    "evaluation": evaluation,
                    "services": values,
                    "iqm": [interval.estimate, interval.low, interval.high],
                    "share_of_rule": [share.estimate, share.low, share.high],
                }
            )
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{args.results_name}.json").write_text(
        json.dumps({"rule": RULE, "rule_services": rule, "rows": rows}, indent=1)
    )
    lines = [
        f"Services per evaluation episode (IQM [95 % CI] over seeds {args.seeds}) and share of {RULE}'s "
        f"{rule:.2f}: `python docs/experiments/scripts/learned_vs_rule.py`.",
        "",
        "| algorithm | lever | evaluation | services | share of the rule |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        (e, lo, hi), (s, slo, shi) = r["iqm"], r["share_of_rule"]
        lines.append(
            f"| {r['algo']} | {r['lever']}: {r['what']} | {r['evaluation']} | {e:.2f} [{lo:.2f}, {hi:.2f}] | "
            f"{s:.2f} [{slo:.2f}, {shi:.2f}] |"
        )
    (RESULTS / f"{args.results_name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
