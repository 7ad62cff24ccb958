# @package _global_
# CommNet actors + one independent critic per agent on its own reward (IAC's), trained with PPO
# (beyond the paper): commnet_mappo's learner, only the critic and the reward differ.
defaults:
  - /trainer: ppo
  - /actor: commnet
  - /critic: independent
algo:
  name: commnet_ippo
trainer:
  reward: individual
