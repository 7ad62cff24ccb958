"""A stacked TD step inside real training against the same step repeated on one mini-batch, as the
profile of bench/seeds_throughput.py times it, measured in one process:

    python bench/step_in_training.py [--algo commnet_ctde] [--seeds 10] [--iterations 4] [--threads 1]

Trains S seeds together through ``train()`` as run.py does (64 episodes per seed and iteration).
Each iteration's update times every ``StackedTD._step`` it takes (640 at S = 10); right after it,
the same StackedTD steps 3 rounds of 40 times on that update's last mini-batch (the profile's
loop). The two are minutes apart in bench/seeds_throughput.py, and this machine's speed drifts by
tens of % over minutes; here they are seconds apart, so what differs between them is the step's
context (cold caches, fresh mini-batches), not the machine. The loop's steps are real Adam steps
that training keeps: from the second iteration on, the run is not the one run.py would train,
only timed like it. Prints a row per iteration and writes bench/results/step_in_training.{json,md}.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import torch
from _presets import run_preset
from _report import RESULTS, at_least, report_header, write_report

from uam_torchrl.config import EvalConfig, LoggerConfig, TrainConfig
from uam_torchrl.train import train

LOOP_ROUNDS, LOOP_STEPS = 3, 40


def measure(algo: str, seeds: int, iterations: int) -> list[dict]:
    from uam_torchrl.algorithms import stacked_td

    rows, step_ms, last = [], [], {}
    own_step, own_update = stacked_td.StackedTD._step, stacked_td.StackedTD.update

    def timed_step(self, sample):
        start = time.perf_counter()
        out = own_step(self, sample)
        step_ms.append((time.perf_counter() - start) * 1e3)
        last["sample"] = sample
        return out

    def update(self, batches, streams):
        step_ms.clear()
        logs = own_update(self, batches, streams)
        sample = {key: column.clone() for key, column in last["sample"].items()}
        loop = []
        for _ in range(LOOP_ROUNDS):
            start = time.perf_counter()
            for _ in range(LOOP_STEPS):
                own_step(self, sample)
            loop.append((time.perf_counter() - start) / LOOP_STEPS * 1e3)
        rows.append({"steps": len(step_ms), "in_training_ms": statistics.mean(step_ms), "loop_ms": loop})
        print(
            f"iteration {len(rows)}: in training {rows[-1]['in_training_ms']:.2f} ms per step; "
            f"on one mini-batch {', '.join(f'{ms:.2f}' for ms in loop)} ms",
            flush=True,
        )
        return logs

    stacked_td.StackedTD._step, stacked_td.StackedTD.update = timed_step, update
    try:
        run = run_preset([f"algo={algo}", f"seeds=[{','.join(map(str, range(seeds)))}]"])
        run.train = TrainConfig(episodes=iterations * 64, num_envs=64, checkpoint_every=10_000)
        run.logger, run.eval = LoggerConfig(), EvalConfig(episodes=2, num_envs=2, video=False)
        with tempfile.TemporaryDirectory() as run_dir:
            train(run, run_dir)
    finally:
        stacked_td.StackedTD._step, stacked_td.StackedTD.update = own_step, own_update
    if not rows:
        raise SystemExit(f"--algo {algo} updates its seeds one by one, not stacked: nothing to time")
    return rows


def table(report: dict) -> str:
    lines = [
        f"A stacked step in training and on one mini-batch (`python bench/step_in_training.py`, "
        f"{report['date']}, {report['cpu']}, torch {report['torch']}, {report['threads']} thread(s), "
        f"{report['algo']}, S = {report['seeds']}; ms per stacked step):",
        "",
        "| iteration | in training (mean of its steps) | on its last mini-batch, 3 rounds of 40 "
        "| in training / loop's median |",
        "|---|---|---|---|",
    ]
    for k, row in enumerate(report["iterations"], 1):
        loop = row["loop_ms"]
        ratio = row["in_training_ms"] / statistics.median(loop)
        lines.append(f"| {k} | {row['in_training_ms']:.2f} | {', '.join(f'{ms:.2f}' for ms in loop)} | {ratio:.2f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="commnet_ctde")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=str(RESULTS / "step_in_training"))
    args = parser.parse_args()
    at_least("--seeds", args.seeds, 2, "a stack has at least 2 seeds")
    at_least("--iterations", args.iterations, 1)
    torch.set_num_threads(args.threads)
    report = {
        **report_header("step_in_training", args.threads),
        "algo": args.algo,
        "seeds": args.seeds,
        "iterations": measure(args.algo, args.seeds, args.iterations),
    }
    write_report(args.out, report, table(report))


if __name__ == "__main__":
    main()
