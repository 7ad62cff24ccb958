"""Wall time and agent-frames per second of training (collection + updates), default the paper's
whole budget for commnet_ctde:

    python bench/train_throughput.py [--algo commnet_ctde] [--episodes 5500] [--num-envs 64]

Trains through the same code path as run.py (CSV logger only, evaluation on 10 episodes), prints
the figures and writes bench/results/train_throughput_<algo>.json. Target: the 5 500-episode
budget in at most 5 minutes on the project's 2-core machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
import time
from pathlib import Path

import torch
from _presets import run_preset

from uam_torchrl.config import EvalConfig, LoggerConfig, TrainConfig
from uam_torchrl.rundir import TRAIN_LOG
from uam_torchrl.train import train

RESULTS = Path(__file__).parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="commnet_ctde")
    parser.add_argument("--episodes", type=int, default=5_500)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    run = run_preset([f"algo={args.algo}", f"seed={args.seed}"])
    run.train = TrainConfig(episodes=args.episodes, num_envs=args.num_envs, checkpoint_every=10_000)
    run.logger, run.eval = LoggerConfig(), EvalConfig(episodes=10, num_envs=10)
    with tempfile.TemporaryDirectory() as run_dir:
        start = time.perf_counter()
        train(run, run_dir)
        seconds = time.perf_counter() - start
        with open(Path(run_dir) / TRAIN_LOG) as f:
            rows = list(csv.DictReader(f))
    iterations = len(rows)
    episodes = int(rows[-1]["episodes"])
    agent_frames = episodes * 120 * 10
    collect = sum(float(r["collect_s"]) for r in rows)
    update = sum(float(r["update_s"]) for r in rows)
    report = {
        "benchmark": "train_throughput",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "algo": args.algo,
        "episodes": episodes,
        "num_envs": args.num_envs,
        "iterations": iterations,
        "wall_seconds": seconds,
        "collect_seconds": collect,
        "update_seconds": update,
        "gradient_updates": int(rows[-1]["updates"]),
        "agent_frames_per_s": agent_frames / (collect + update),
        "target_seconds": 300.0,
        "meets_target": seconds <= 300.0 if episodes >= 5_500 else None,
    }
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / f"train_throughput_{args.algo}.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"{args.algo}: {episodes} episodes in {seconds:.1f} s wall ({collect:.1f} s collecting, {update:.1f} s "
        f"updating, {report['gradient_updates']} gradient updates), {report['agent_frames_per_s']:,.0f} "
        f"agent-frames/s -> {out}"
    )


if __name__ == "__main__":
    main()
