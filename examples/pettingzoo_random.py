"""A masked random agent through the PettingZoo API: one episode of the UAM simulator.

python examples/pettingzoo_random.py
"""

import numpy as np

from uam_torchrl.env import EnvConfig
from uam_torchrl.pettingzoo import parallel_env

env = parallel_env(EnvConfig())  # the paper's setting: 10 aircraft, 5 vertiports, one hour
observations, infos = env.reset(seed=0)
rng = np.random.default_rng(0)
total_reward = 0.0
while env.agents:  # empty once the hour is over (every agent truncated)
    actions = {agent: int(rng.choice(np.flatnonzero(observations[agent]["action_mask"]))) for agent in env.agents}
    observations, rewards, terminations, truncations, infos = env.step(actions)
    total_reward += sum(rewards.values())
served = sum(info["services"] for info in infos.values())
print(f"random valid actions: {served:.0f} passengers served, team reward {total_reward:.2f}")
env.close()
