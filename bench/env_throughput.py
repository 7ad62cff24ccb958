"""Agent-steps per second of UAMEnv alone, driven by uniformly random valid actions.

    python bench/env_throughput.py [--num-envs 1 64 1024 4096] [--steps 120] [--repeats 3]

Prints a table and writes bench/results/env_throughput.json. Each figure is the best of
``--repeats`` timed runs of ``--steps`` steps (after a warm-up), since the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import torch

from uam_torchrl.env import UAMEnv
from uam_torchrl.env.actions import random_valid_action

RESULTS = Path(__file__).parent / "results" / "env_throughput.json"


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def measure(num_envs: int, device: str, steps: int, repeats: int, seed: int = 0) -> dict:
    env = UAMEnv(num_envs=num_envs, device=device, seed=seed)
    generator = torch.Generator(device=env.device).manual_seed(seed)
    action_key = env.action_key
    td = env.reset()

    def run(n: int):
        nonlocal td
        for _ in range(n):
            td.set(action_key, random_valid_action(td.get(("agents", "action_mask")), generator))
            _, td = env.step_and_maybe_reset(td)

    run(10)  # warm-up: allocator, caches, first reset
    _sync(env.device)
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        run(steps)
        _sync(env.device)
        seconds.append(time.perf_counter() - start)
    best = min(seconds)
    agent_steps = steps * num_envs * env.num_agents
    return {
        "device": str(env.device),
        "num_envs": num_envs,
        "num_agents": env.num_agents,
        "steps": steps,
        "best_seconds": best,
        "all_seconds": seconds,
        "agent_steps_per_s": agent_steps / best,
        "env_steps_per_s": steps * num_envs / best,
        "ms_per_step": 1e3 * best / steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--steps", type=int, default=120)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--devices", nargs="+", default=None, help="default: cpu, plus cuda when present")
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    devices = args.devices or (["cpu", "cuda"] if torch.cuda.is_available() else ["cpu"])

    rows = [measure(n, d, args.steps, args.repeats) for d in devices for n in args.num_envs]
    print(f"{'device':8s} {'num_envs':>9s} {'agent-steps/s':>15s} {'ms/step':>9s} {'vs 1 env':>9s}")
    for row in rows:
        base = next((r for r in rows if r["device"] == row["device"] and r["num_envs"] == 1), None)
        speedup = row["agent_steps_per_s"] / base["agent_steps_per_s"] if base else float("nan")
        row["speedup_vs_1_env"] = speedup
        print(f"{row['device']:8s} {row['num_envs']:9d} {row['agent_steps_per_s']:15,.0f} "
              f"{row['ms_per_step']:9.2f} {speedup:8.0f}x")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "benchmark": "env_throughput",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "results": rows,
    }
    tmp = args.output.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    tmp.replace(args.output)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
