"""Milliseconds per gradient step of the replayed TD actor-critics (Algorithm 1 takes 55 000 of them
per run, so they set the length of `make paper`), and where one step spends them:

    python bench/profile_update.py [--algos commnet_ctde,iac,hybrid,dnn] [--steps 2000]

Fills each algorithm's replay from one rollout of 64 episodes, then times ``update`` (all of an
iteration's steps, like training does) with wall clocks, and one pass of torch.profiler for the
operator table (read its shares, not its milliseconds). Run it with nothing else on the machine.
Prints the figures and writes bench/results/update_profile.{json,txt}.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from _presets import algo_preset
from torch.profiler import ProfilerActivity, profile

from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.env import EnvConfig, UAMEnv

RESULTS = Path(__file__).parent / "results"


def filled(algo_name: str, num_envs: int, seed: int):
    torch.manual_seed(seed)
    env = UAMEnv(EnvConfig(), num_envs=num_envs, seed=seed)
    algo = build_algorithm(algo_preset(algo_name), env)
    batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    return algo, batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", default="commnet_ctde,iac,hybrid,dnn")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3, help="timed updates (each: J steps per episode)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_flush_denormal(True)  # as train() does

    results, tables = {}, []
    for name in args.algos.split(","):
        algo, batch = filled(name, args.num_envs, args.seed)
        algo.update(batch.clone())  # warm-up: fills the replay, first Adam steps
        steps_before, start = algo.updates, time.perf_counter()
        for _ in range(args.repeats):
            algo.update(batch.clone())
        wall = time.perf_counter() - start
        steps = algo.updates - steps_before
        results[name] = {
            "ms_per_step": 1e3 * wall / steps,
            "steps": steps,
            "wall_seconds": wall,
            "seconds_per_55040_steps": wall / steps * 55_040,
        }
        print(f"{name:14s} {1e3 * wall / steps:6.3f} ms/step ({steps} steps, {wall:.1f} s)", flush=True)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            algo.update(batch.clone())
        tables.append(f"## {name}\n" + prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=25))

    meta = {
        "benchmark": "update_profile",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "num_envs": args.num_envs,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "update_profile.json").write_text(json.dumps({**meta, "algorithms": results}, indent=2) + "\n")
    (RESULTS / "update_profile.txt").write_text("\n\n".join(tables) + "\n")
    print(f"wrote {RESULTS / 'update_profile.json'} and update_profile.txt")


if __name__ == "__main__":
    main()
