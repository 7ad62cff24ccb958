# @package _global_
# CommNet actors + the centralized critic trained with PPO and GAE (beyond the paper).
defaults:
  - /trainer: ppo
  - /actor: commnet
  - /critic: centralized
algo:
  name: commnet_mappo
