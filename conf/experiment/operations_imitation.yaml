# @package _global_
# The learned dispatchers started from the like-for-like rule under env=operations (issue #46 item 6,
# beyond the paper): +experiment=learned_vs_rule's imitation presets (behaviour cloning of
# greedy_local, then PPO, twice the paper's 5 500 episodes) with every operation on, 10 seeds
# trained together, against greedy_local on the same evaluation episodes. +experiment=operations
# holds the learners trained from scratch and the other baselines.
#   python run.py -m +experiment=operations_imitation threads=1
#   python -m uam_torchrl.report multirun/operations-imitation/<date> --out docs/operations_imitation --compact \
#     --bound docs/operations/oracle.json
defaults:
  - operations
  - _self_
train:
  episodes: 11000
hydra:
  sweeper:
    params:
      algo: greedy_local,commnet_mappo_imitation,commnet_mappo_imitation_queues
      obs: pomdp
      seeds: "[0,1,2,3,4,5,6,7,8,9]"
  sweep:
    dir: multirun/operations-imitation/${now:%Y-%m-%d_%H-%M-%S-%f}
