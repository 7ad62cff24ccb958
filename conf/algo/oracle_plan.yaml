# @package _global_
# The perfect-information plan (issue #46, beyond the paper): for each evaluation episode, an integer
# solution of the bound's model (uam_torchrl.oracle), knowing every arrival in advance, flown in the
# simulator under its own rules. It uses future information: a yardstick, never a like-for-like rule.
#   python run.py algo=oracle_plan     (python -m uam_torchrl.oracle also writes each episode's bound)
defaults:
  - /trainer: none
  - /actor: oracle_plan
  - /critic: none
algo:
  name: oracle_plan
actor:
  eval_seed: ${eval.seed}
  eval_episodes: ${eval.episodes}
  eval_num_envs: ${eval.num_envs}
