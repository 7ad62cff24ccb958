"""What an evaluation rollout takes in memory against uam_torchrl/memory.py's estimate: for each
fleet size and batch, in a process of its own, a whole episode rolled out with a random valid
policy that writes the outputs a learned one does (logits and log-probability), the rollout's own
``bytes()`` and the growth of the process's peak resident memory, beside the estimate
(``env_step_bytes`` × envs × steps) and the peak factor memory.py plans on (ROLLOUT_PEAK).

    python bench/rollout_memory.py [--points 100x40 300x10] [--out bench/results/rollout_memory]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from pathlib import Path

from _report import report_header, write_report

RESULTS = Path(__file__).resolve().parent / "results"


def measure(num_agents: int, num_envs: int) -> dict:
    import torch
    from tensordict.nn import TensorDictModule

    from uam_torchrl.env import EnvConfig, UAMEnv
    from uam_torchrl.env.actions import random_valid_action
    from uam_torchrl.memory import ROLLOUT_PEAK, env_step_bytes

    torch.set_num_threads(1)
    env = UAMEnv(EnvConfig(num_agents=num_agents), num_envs=num_envs, seed=0)

    def act(mask):
        return random_valid_action(mask), torch.zeros(mask.shape), torch.zeros(mask.shape[:-1])

    policy = TensorDictModule(
        act,
        in_keys=[("agents", "action_mask")],
        out_keys=[("agents", "action"), ("agents", "logits"), ("agents", "action_log_prob")],
    )
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    rollout = env.rollout(env.num_steps, policy=policy, break_when_any_done=False)
    peak_growth = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - before
    estimate = env_step_bytes(env) * num_envs * env.num_steps
    return {
        "num_agents": num_agents,
        "num_envs": num_envs,
        "steps": env.num_steps,
        "estimate_bytes": estimate,
        "rollout_bytes": rollout.bytes(),
        "peak_growth_bytes": peak_growth,
        "peak_over_rollout": peak_growth / rollout.bytes(),
        "planned_peak": ROLLOUT_PEAK,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", nargs="+", default=["100x40", "300x10"], help="AIRCRAFTxENVS")
    parser.add_argument("--out", type=Path, default=RESULTS / "rollout_memory")
    parser.add_argument("--point", nargs=2, type=int, help=argparse.SUPPRESS)  # J num_envs (internal)
    args = parser.parse_args()
    if args.point:
        print(json.dumps(measure(*args.point)))
        return
    rows = []
    for point in args.points:
        try:
            num_agents, num_envs = (int(part) for part in point.split("x"))
        except ValueError:
            raise SystemExit(f"--points {point}: expected AIRCRAFTxENVS, e.g. 100x40") from None
        done = subprocess.run(
            [sys.executable, __file__, "--point", str(num_agents), str(num_envs)],
            capture_output=True,
            text=True,
            check=True,
        )
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
    report = {**report_header("rollout_memory", 1), "points": rows}
    lines = [
        "| aircraft | envs | steps | estimate (GB) | rollout.bytes() (GB) | peak growth (GB) | peak / rollout |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        sizes = " | ".join(f"{row[key] / 1e9:.3f}" for key in ("estimate_bytes", "rollout_bytes", "peak_growth_bytes"))
        point = f"{row['num_agents']} | {row['num_envs']} | {row['steps']}"
        lines.append(f"| {point} | {sizes} | {row['peak_over_rollout']:.2f} |")
    lines.append(f"\nmemory.py plans on a peak of {rows[0]['planned_peak']}× the rollout.")
    write_report(args.out, report, "\n".join(lines))


if __name__ == "__main__":
    main()
