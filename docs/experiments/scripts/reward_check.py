"""Does the reward rank behaviours the way the task does? Non-learned policies under both shapings.

    python docs/experiments/scripts/reward_check.py [--episodes 20]

Evaluates the greedy dispatcher, uniformly random valid actions (Monte Carlo) and standing still
(HOLD everywhere) on the same evaluation seeds with EnvConfig.reward.shaping "paper" and
"potential"; prints services and return per agent and writes docs/experiments/results/reward_check.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule

from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.config import EvalConfig
from uam_torchrl.env import EnvConfig, RewardWeights, UAMEnv
from uam_torchrl.evaluate import run_episodes, summarize

RESULTS = Path(__file__).resolve().parents[1] / "results" / "reward_check.json"


class _Hold(torch.nn.Module):
    def forward(self, mask: torch.Tensor) -> torch.Tensor:
        return torch.zeros(mask.shape[:-1], dtype=torch.long, device=mask.device)  # Action.HOLD


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    torch.manual_seed(0)
    env = UAMEnv(num_envs=1, seed=0)
    policies = {
        "greedy": fixed_policy("greedy", env),
        "monte_carlo": fixed_policy("random", env),
        "hold": TensorDictModule(_Hold(), in_keys=[("agents", "action_mask")], out_keys=[env.action_key]),
    }
    rows = []
    print(f"{'shaping':10s} {'policy':12s} {'services/episode':>17s} {'return/agent':>13s}")
    for shaping in ("paper", "potential"):
        config = EnvConfig(reward=RewardWeights(shaping=shaping))
        for name, policy in policies.items():
            raw = run_episodes(policy, config, EvalConfig(episodes=args.episodes, num_envs=args.episodes))
            m = summarize(raw, algo=name, obs=config.obs_mode, seed=0)
            rows.append(
                {
                    "shaping": shaping,
                    "policy": name,
                    "services_per_episode": m["services_per_episode"],
                    "reward_per_episode": m["reward_per_episode"],
                }
            )
            print(f"{shaping:10s} {name:12s} {m['services_per_episode']:17.2f} {m['reward_per_episode']:13.1f}")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"episodes": args.episodes, "rows": rows}, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
