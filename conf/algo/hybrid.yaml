# @package _global_
# The Hybrid baseline: half CommNet, half MLP actors + one centralized critic, with commnet_ctde's
# learner, so the comparison is of actors only.
defaults:
  - /trainer: td_ac
  - /actor: hybrid
  - /critic: centralized
algo:
  name: hybrid
