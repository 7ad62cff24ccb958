# @package _global_
# The DNN baseline's actors + the centralized critic trained with PPO (beyond the paper):
# commnet_mappo's learner, only the actor differs.
defaults:
  - /trainer: ppo
  - /actor: mlp
  - /critic: centralized
algo:
  name: dnn_mappo
