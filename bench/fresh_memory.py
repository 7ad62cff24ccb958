"""What fresh memory costs an iteration of seeds trained together, measured side by side:

    python bench/fresh_memory.py [--algo commnet_ctde] [--seeds 10] [--rounds 7] [--threads 1]

A tensor of tens of MB or more is memory that glibc maps anew (mmap) and the kernel zeroes page by
page on first touch (a minor page fault), every time it is allocated. Two such allocations per
iteration were measured, each against the way the code does it now, in alternating rounds in one
process (the machine's speed drifts by tens of % over minutes; alternating cancels the drift):

- **the update's replay draws**: all 640 steps' mini-batches of every seed gathered at once
  (20 480 transitions, 66 MB per seed) and then stacked 32 steps at a time, against gathering and
  stacking them 32 steps at a time (``TDActorCritic.replayed``, ``StackedTD.update``); with
  ``--seeds 1``, one seed's own update, the reference of the gains of seeds trained together;
- **the collection**: TorchRL's Collector returning a fresh copy of its batch (hundreds of MB at 10
  seeds), against its own buffer (``return_same_td=True``, as ``train`` runs it).

Each round times one update of S seeds on one collected batch of 64 episodes per seed, and one
collection of them, with the CPU time spent in the kernel and the page faults (getrusage). The
first round warms up and is not counted. Prints the table and writes
bench/results/fresh_memory.{json,md}.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

import torch
from _presets import run_preset
from _report import RESULTS, at_least, report_header, write_report

from uam_torchrl.algorithms.base import REPLAYED_STEPS


def update_all_at_once(stacked, batches, streams) -> None:
    """The stacked update as it was before 2026-12-23: every step's draws gathered at once per seed."""
    columns = []
    for algo, batch, stream in zip(stacked.algos, batches, streams):
        with stream:
            columns.append(algo.draws(batch))
    steps = len(next(iter(columns[0].values())))
    for start in range(0, steps, REPLAYED_STEPS):
        chunk = {key: torch.stack([c[key][start : start + REPLAYED_STEPS] for c in columns], 1) for key in columns[0]}
        for k in range(min(REPLAYED_STEPS, steps - start)):
            stacked._step({key: column[k] for key, column in chunk.items()})
    stacked._write_parameters()


def single_update_all_at_once(algo, batch) -> None:
    """One seed's replayed update as it was before 2026-12-23: every step's draws gathered at once."""
    columns = algo.draws(batch)
    for k in range(len(next(iter(columns.values())))):
        algo._step({key: column[k] for key, column in columns.items()})


def timed(work) -> dict:
    before, start = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    work()
    after = resource.getrusage(resource.RUSAGE_SELF)
    return {
        "wall_s": time.perf_counter() - start,
        "sys_s": after.ru_stime - before.ru_stime,
        "page_faults": after.ru_minflt - before.ru_minflt,
    }


def measure(algo_name: str, seeds: int, episodes: int, rounds: int) -> dict:
    from torchrl.collectors import Collector

    from uam_torchrl.algorithms import build_algorithm
    from uam_torchrl.algorithms.stacked_td import StackedTD
    from uam_torchrl.env import UAMEnv
    from uam_torchrl.seeds import Stream
    from uam_torchrl.train import seed_run

    run = run_preset([f"algo={algo_name}"])
    env = UAMEnv(run.env, num_envs=seeds * episodes, seed=list(range(seeds)))

    def seeds_algos():
        algos, streams = [], []
        for seed in range(seeds):
            torch.manual_seed(seed)
            algos.append(build_algorithm(seed_run(run, seed), env))
            streams.append(Stream.current())
        return StackedTD(algos), streams

    if seeds > 1:
        before, now = seeds_algos(), seeds_algos()
        policy = before[0].algos[0].policy
        updates = (update_all_at_once, StackedTD.update)
    else:  # one seed's own update (S = 1, the gains' reference)
        torch.manual_seed(0)
        before = (build_algorithm(run, env), None)
        torch.manual_seed(0)
        now = (build_algorithm(run, env), None)
        policy = before[0].policy
        updates = (
            lambda algo, batches, _: single_update_all_at_once(algo, batches[0]),
            lambda algo, batches, _: algo.update(batches[0]),
        )
    variants = {
        "update: all steps' draws at once": (before, updates[0]),
        f"update: {REPLAYED_STEPS} steps' draws at a time (now)": (now, updates[1]),
    }
    frames = seeds * episodes * env.num_steps
    kinds = {"collect: a fresh copy of the batch": False, "collect: the batch in the collector's buffer (now)": True}
    collectors = {
        name: iter(
            Collector(
                env,
                policy,
                frames_per_batch=frames,
                total_frames=frames * (rounds + 1),
                auto_register_policy_transforms=False,
                return_same_td=same,
            )
        )
        for name, same in kinds.items()
    }
    batches = next(next(iter(collectors.values()))).clone().split(episodes)
    rows: dict[str, list[dict]] = {name: [] for name in [*variants, *collectors]}
    for round_ in range(rounds):
        for name, ((stacked, streams), update) in variants.items():
            rows[name].append(timed(lambda: update(stacked, batches, streams)))
        for name, collector in collectors.items():
            rows[name].append(timed(lambda: next(collector)))
        print(f"round {round_ + 1}/{rounds}: " + ", ".join(f"{rows[n][-1]['wall_s']:.2f}" for n in rows), flush=True)
    counted = {name: values[1:] for name, values in rows.items()}
    return {
        name: {key: statistics.mean(v[key] for v in values) for key in values[0]} | {"rounds": len(values)}
        for name, values in counted.items()
    }


def table(report: dict) -> str:
    lines = [
        f"Fresh memory per iteration (`python bench/fresh_memory.py`, {report['date']}, {report['cpu']}, "
        f"torch {report['torch']}, {report['threads']} thread(s), {report['algo']}, S = {report['seeds']} "
        f"seeds of {report['episodes']} episodes, means over {report['rounds'] - 1} alternating rounds "
        "after the first):",
        "",
        "| phase of one iteration | wall s | of it in the kernel (sys s) | page faults |",
        "|---|---|---|---|",
    ]
    for name, row in report["phases"].items():
        lines.append(f"| {name} | {row['wall_s']:.2f} | {row['sys_s']:.2f} | {row['page_faults']:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="commnet_ctde")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=64, help="per seed and iteration (the paper's 64)")
    parser.add_argument("--rounds", type=int, default=7, help="the first is not counted")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=str(RESULTS / "fresh_memory"))
    args = parser.parse_args()
    at_least("--rounds", args.rounds, 2, "the first is not counted")
    at_least("--seeds", args.seeds, 1)
    torch.set_num_threads(args.threads)
    report = {
        **report_header("fresh_memory", args.threads),
        "algo": args.algo,
        "seeds": args.seeds,
        "episodes": args.episodes,
        "rounds": args.rounds,
        "phases": measure(args.algo, args.seeds, args.episodes, args.rounds),
    }
    write_report(args.out, report, table(report))


if __name__ == "__main__":
    main()
