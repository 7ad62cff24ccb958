# @package _global_
# The DNN baseline: MLP actors of CommNet's depth that do not talk + one centralized critic, with
# commnet_ctde's learner, so the comparison is of actors only.
defaults:
  - /trainer: td_ac
  - /actor: mlp
  - /critic: centralized
algo:
  name: dnn
