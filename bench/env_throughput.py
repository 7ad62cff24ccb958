"""Agent-steps per second of UAMEnv alone, driven by uniformly random valid actions.

    python bench/env_throughput.py [--num-envs 1 64 1024 4096] [--steps 120] [--repeats 3]

Prints a table and writes bench/results/env_throughput.json. Two rates per row:
- "env": time spent inside ``env.step_and_maybe_reset`` only (the environment alone);
- "loop": the whole loop, including drawing the random valid actions from the mask.
Each figure is the best of ``--repeats`` runs of ``--steps`` steps after a warm-up, since the
machine is shared and noisy. Automatic resets (every 120 steps) are included.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import torch

from uam_torchrl.checkpoint import atomic_write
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

    def run(n: int) -> float:
        """Steps ``n`` times; returns the seconds spent inside the environment."""
        nonlocal td
        inside = 0.0
        for _ in range(n):
            td.set(action_key, random_valid_action(td.get(("agents", "action_mask")), generator))
            _sync(env.device)
            start = time.perf_counter()
            _, td = env.step_and_maybe_reset(td)
            _sync(env.device)
            inside += time.perf_counter() - start
        return inside

    run(10)  # warm-up: allocator, caches, first reset
    env_seconds, loop_seconds = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        env_seconds.append(run(steps))
        loop_seconds.append(time.perf_counter() - start)
    agent_steps = steps * num_envs * env.num_agents
    return {
        "device": str(env.device),
        "num_envs": num_envs,
        "num_agents": env.num_agents,
        "steps": steps,
        "env_seconds": env_seconds,
        "loop_seconds": loop_seconds,
        "agent_steps_per_s": agent_steps / min(env_seconds),
        "loop_agent_steps_per_s": agent_steps / min(loop_seconds),
        "ms_per_step": 1e3 * min(env_seconds) / steps,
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
    print(f"{'device':8s} {'num_envs':>9s} {'env agent-steps/s':>18s} {'env ms/step':>12s} "
          f"{'vs 1 env':>9s} {'loop agent-steps/s':>19s}")
    for row in rows:
        base = next((r for r in rows if r["device"] == row["device"] and r["num_envs"] == 1), None)
        speedup = row["agent_steps_per_s"] / base["agent_steps_per_s"] if base else float("nan")
        row["speedup_vs_1_env"] = speedup
        print(f"{row['device']:8s} {row['num_envs']:9d} {row['agent_steps_per_s']:18,.0f} "
              f"{row['ms_per_step']:12.2f} {speedup:8.0f}x {row['loop_agent_steps_per_s']:19,.0f}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "benchmark": "env_throughput",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "results": rows,
    }
    text = json.dumps(report, indent=2) + "\n"
    atomic_write(args.output, lambda f: f.write(text.encode()))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
