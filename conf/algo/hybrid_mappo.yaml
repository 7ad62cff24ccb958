# @package _global_
# The Hybrid baseline's actors + the centralized critic trained with PPO (beyond the paper):
# commnet_mappo's learner, only the actor differs.
defaults:
  - /trainer: ppo
  - /actor: hybrid
  - /critic: centralized
algo:
  name: hybrid_mappo
